//! Real-time scheduling for the tick thread, and the shutdown signals.

use std::sync::atomic::{AtomicI32, Ordering};

use secv_schemas::wire::RtStatus;

/// What `--rt` asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum RtMode {
    /// Try SCHED_FIFO, mlockall and CPU affinity; warn once where refused.
    Auto,
    /// Require them: refusal is an error.
    On,
    /// Ordinary scheduling.
    Off,
}

/// SCHED_FIFO priority of the tick thread (below the kernel's own threaded IRQs at 50 would be
/// wrong for a 1 kHz loop; 80 leaves room above for watchdogs).
/// (Public: a fleet's workers run at the tick's priority, `Fleet::make_workers_realtime`.)
pub const FIFO_PRIORITY: libc::c_int = 80;

/// Locks memory and puts the calling thread under SCHED_FIFO on the last CPU.
/// Returns what is in force, or the reason it was refused.
pub fn make_realtime() -> Result<RtStatus, String> {
    // SAFETY: plain syscalls on the calling thread / process with valid arguments.
    unsafe {
        if libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) != 0 {
            return Err(format!("mlockall: {}", std::io::Error::last_os_error()));
        }
        let param = libc::sched_param {
            sched_priority: FIFO_PRIORITY,
        };
        let rc = libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param);
        if rc != 0 {
            libc::munlockall();
            return Err(format!(
                "SCHED_FIFO: {}",
                std::io::Error::from_raw_os_error(rc)
            ));
        }
        let cpus = libc::sysconf(libc::_SC_NPROCESSORS_ONLN);
        if cpus > 1 {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET((cpus - 1) as usize, &mut set);
            // Affinity is a refinement: a refusal leaves the thread where it is.
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
        }
    }
    Ok(RtStatus::Fifo)
}

/// The write end of the pipe the signal handler wakes the stop thread through (-1: none yet).
static WAKE_FD: AtomicI32 = AtomicI32::new(-1);

extern "C" fn on_signal(_: libc::c_int) {
    let fd = WAKE_FD.load(Ordering::SeqCst);
    if fd >= 0 {
        let byte = 1u8;
        // SAFETY: write(2) is async-signal-safe; the buffer is a live byte. A full pipe means
        // a wake is already pending, so a failed write loses nothing.
        unsafe {
            libc::write(fd, (&raw const byte).cast(), 1);
        }
    }
}

/// Calls `on_stop` (once, on a thread of its own, `secv-signal`) when SIGINT or SIGTERM
/// arrives. The handler only writes a byte to a pipe, which is async-signal-safe; the thread
/// blocks reading it, so nothing polls for the signal.
pub fn on_stop_signal(on_stop: impl FnOnce() + Send + 'static) -> std::io::Result<()> {
    let mut fds = [0 as libc::c_int; 2];
    // SAFETY: pipe2 fills the two-element array on success.
    if unsafe { libc::pipe2(fds.as_mut_ptr(), libc::O_CLOEXEC) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    let [read_fd, write_fd] = fds;
    std::thread::Builder::new()
        .name("secv-signal".into())
        .spawn(move || {
            let mut byte = 0u8;
            loop {
                // SAFETY: reads one byte into a live buffer from the pipe this thread owns.
                let n = unsafe { libc::read(read_fd, (&raw mut byte).cast(), 1) };
                if n == 1 {
                    break;
                }
                if n < 0
                    && std::io::Error::last_os_error().kind() == std::io::ErrorKind::Interrupted
                {
                    continue;
                }
                // The pipe failed or closed: no signal can arrive through it any more.
                return;
            }
            on_stop();
        })?;
    let old = WAKE_FD.swap(write_fd, Ordering::SeqCst);
    if old >= 0 {
        // SAFETY: an earlier call's write end, no longer used by the handler.
        unsafe { libc::close(old) };
    }
    let handler: extern "C" fn(libc::c_int) = on_signal;
    // SAFETY: the handler only loads an atomic and calls write(2).
    unsafe {
        libc::signal(libc::SIGINT, handler as libc::sighandler_t);
        libc::signal(libc::SIGTERM, handler as libc::sighandler_t);
    }
    Ok(())
}

/// The CPU this process runs on, as the benches name it: /proc/cpuinfo's model name with its
/// family and model numbers, e.g. "AMD EPYC (family 25, model 1)" (a VM's model name alone does
/// not tell the first-generation EPYC from a Zen 3, whose steps differ twofold). Empty where
/// there is no /proc/cpuinfo; the model name alone where it gives no family.
pub fn cpu_name() -> String {
    let info = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let field = |name: &str| {
        info.lines()
            .find(|l| l.split(':').next().is_some_and(|k| k.trim() == name))
            .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
            .unwrap_or_default()
    };
    let (name, family, model) = (field("model name"), field("cpu family"), field("model"));
    if family.is_empty() {
        name
    } else {
        format!("{name} (family {family}, model {model})")
    }
}
