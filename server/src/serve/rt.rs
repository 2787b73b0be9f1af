//! Real-time scheduling for the tick thread, and the shutdown signals.

use std::sync::atomic::{AtomicBool, Ordering};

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
const FIFO_PRIORITY: libc::c_int = 80;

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

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    // Only an atomic store: async-signal-safe.
    STOP.store(true, Ordering::SeqCst);
}

/// Installs SIGINT and SIGTERM handlers that set the stop flag.
pub fn install_stop_signals() {
    let handler: extern "C" fn(libc::c_int) = on_signal;
    // SAFETY: the handler only stores to an atomic.
    unsafe {
        libc::signal(libc::SIGINT, handler as libc::sighandler_t);
        libc::signal(libc::SIGTERM, handler as libc::sighandler_t);
    }
}

/// Whether SIGINT or SIGTERM has arrived.
pub fn stop_requested() -> bool {
    STOP.load(Ordering::SeqCst)
}
