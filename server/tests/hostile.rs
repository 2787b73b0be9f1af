//! The daemon in a process of its own, under the shipped user-name-and-password access control,
//! attacked by an authenticated observer: an oversized put, and a flood of declarations the
//! access control denies. What is asserted is counted: the daemon's resident memory
//! (`/proc/<pid>/status`), the lines it wrote to its log, and `diag`'s counters.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use secv_schemas::keys::VehicleId;
use secv_schemas::wire::{self, Denial, DiagMsg, StateMsg};
use zenoh::Wait;

fn ops() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../ops/zenoh")
}

/// A daemon under `ops/zenoh/daemon-usrpwd.json5` (with a test dictionary) on `port`, its
/// standard error's lines counted.
struct Daemon {
    child: Child,
    lines: Arc<AtomicU64>,
    endpoint: String,
    dir: PathBuf,
}

impl Daemon {
    fn start(name: &str, port: u16) -> Daemon {
        let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let dict = dir.join("credentials.txt");
        std::fs::write(&dict, "observer:pw-observer\ndriver:pw-driver\n").unwrap();
        let cfg = dir.join("daemon.json5");
        std::fs::write(
            &cfg,
            std::fs::read_to_string(ops().join("daemon-usrpwd.json5"))
                .unwrap()
                .replace("/etc/secv/credentials.txt", dict.to_str().unwrap()),
        )
        .unwrap();
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let mut child = Command::new(env!("CARGO_BIN_EXE_secv-server"))
            .args([
                "serve",
                "--rt",
                "off",
                "--listen",
                &endpoint,
                "--zenoh-config",
            ])
            .arg(&cfg)
            .arg("--scenario")
            .arg(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/straight-2kmh.toml"))
            .args(["--duration-s", "600"])
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let lines = Arc::new(AtomicU64::new(0));
        let err = child.stderr.take().unwrap();
        let counted = lines.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(err).lines() {
                let Ok(line) = line else { break };
                eprintln!("daemon: {line}");
                counted.fetch_add(1, Ordering::Relaxed);
            }
        });
        Daemon {
            child,
            lines,
            endpoint,
            dir,
        }
    }

    /// A session of `user`, with the shipped peer configuration.
    fn session(&self, user: &str) -> zenoh::Session {
        zenoh::open(self.config(user, &format!("pw-{user}")))
            .wait()
            .unwrap()
    }

    /// The shipped peer configuration for `user` and `password`, connecting to this daemon.
    fn config(&self, user: &str, password: &str) -> zenoh::Config {
        let f = self.dir.join(format!("{user}.json5"));
        std::fs::write(
            &f,
            std::fs::read_to_string(ops().join("peer-usrpwd.json5"))
                .unwrap()
                .replace("CHANGE-ME-user", user)
                .replace("CHANGE-ME-password", password),
        )
        .unwrap();
        let mut c = zenoh::Config::from_file(&f).unwrap();
        c.insert_json5("connect/endpoints", &format!("[\"{}\"]", self.endpoint))
            .unwrap();
        c.insert_json5("connect/timeout_ms", "10000").unwrap();
        c
    }

    fn rss_kb(&self) -> u64 {
        rss_kb_of(self.child.id())
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn rss_kb_of(pid: u32) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|v| v.parse().ok())
        })
        .unwrap_or(0)
}

/// A subscription that keeps the newest samples and drops the oldest: one the test does not
/// read for a while must not hold up its session (a full FIFO would block Zenoh's receiving
/// thread, and every other subscription of the session with it).
type Ring = zenoh::pubsub::Subscriber<zenoh::handlers::RingChannelHandler<zenoh::sample::Sample>>;

fn ring(s: &zenoh::Session, key: String) -> Ring {
    s.declare_subscriber(key)
        .with(zenoh::handlers::RingChannel::new(8192))
        .wait()
        .unwrap()
}

/// The first diag for which `done` holds, within `within` (a guard against a hang).
fn diag_until(sub: &Ring, done: impl Fn(&DiagMsg) -> bool, within: Duration) -> Option<DiagMsg> {
    let deadline = std::time::Instant::now() + within;
    let mut last = None;
    while std::time::Instant::now() < deadline {
        if let Ok(Some(s)) = sub.recv_timeout(Duration::from_millis(200))
            && let Ok(m) = wire::decode::<DiagMsg>(&s.payload().to_bytes())
        {
            let ok = done(&m);
            last = Some(m);
            if ok {
                break;
            }
        }
    }
    last
}

/// States a subscriber saw over `ticks` ticks of the daemon (counted by tick, not by clock;
/// the rate per wall-clock second is printed, not asserted).
fn states_over(sub: &Ring, ticks: u64) -> (u64, u64) {
    let t0 = std::time::Instant::now();
    let (seen, span) = states_counted(sub, ticks);
    eprintln!(
        "{seen} states over {span} ticks, {:.0} states/s",
        seen as f64 / t0.elapsed().as_secs_f64()
    );
    (seen, span)
}

fn states_counted(sub: &Ring, ticks: u64) -> (u64, u64) {
    let tick_of = |s: zenoh::sample::Sample| {
        wire::decode::<StateMsg>(&s.payload().to_bytes())
            .unwrap()
            .tick
    };
    while sub.try_recv().ok().flatten().is_some() {}
    let first = tick_of(sub.recv_timeout(Duration::from_secs(5)).unwrap().unwrap());
    let mut seen = 1;
    loop {
        let t = tick_of(sub.recv_timeout(Duration::from_secs(5)).unwrap().unwrap());
        seen += 1;
        if t >= first + ticks {
            return (seen, t - first + 1);
        }
    }
}

/// An authenticated observer's oversized put, which the access control denies and the transport
/// must not reassemble: the daemon's resident memory grows by less than 10 MB, and its state
/// stream never misses a tick. `SECV_PUT_MB` sets the size (default 64; the README's figure is
/// of 400).
#[test]
fn an_observers_oversized_put_costs_the_daemon_no_memory() {
    let mb: usize = std::env::var("SECV_PUT_MB")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(64);
    let d = Daemon::start("hostile-put", 17611);
    let observer = d.session("observer");
    let id = VehicleId::new("secv").unwrap();
    let states = ring(&observer, id.state());
    let (seen, span) = states_over(&states, 500);
    assert_eq!(
        seen, span,
        "the state stream missed ticks before the attack"
    );
    let before = d.rss_kb();
    let payload = vec![0x5au8; mb << 20];
    let big = std::thread::spawn({
        let s = observer.clone();
        let key = id.cmd_wheels("observer").unwrap();
        move || s.put(key, payload).wait()
    });
    // The stream while the put travels.
    let (seen, span) = states_over(&states, 2000);
    big.join().unwrap().unwrap();
    let after = d.rss_kb();
    let grew = after.saturating_sub(before);
    eprintln!("{mb} MB put: daemon RSS {before} -> {after} kB; {seen} states over {span} ticks");
    assert!(grew < 10 * 1024, "the daemon grew by {grew} kB");
    assert_eq!(
        seen, span,
        "the state stream missed ticks during the attack"
    );
}

/// Declarations the access control denies (tokens under names the observer may not hold), then
/// their undeclarations (which Zenoh answers with an ERROR line each): the daemon's log grows by
/// at most a few dozen lines, `diag` counts the denials and the lines held back, and the state
/// stream keeps every tick. `SECV_DENIED_N` sets the number (default 2000; the README's figure
/// is of 20 000).
#[test]
fn denied_declarations_are_counted_not_logged_line_by_line() {
    let d = Daemon::start("hostile-flood", 17612);
    let observer = d.session("observer");
    // Another peer watches: what the flood costs the others.
    let watch = d.session("observer");
    let id = VehicleId::new("secv").unwrap();
    let diag = ring(&watch, id.diag());
    let states = ring(&watch, id.state());
    let before = diag_until(&diag, |_| true, Duration::from_secs(10)).unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let lines_before = d.lines.load(Ordering::Relaxed);
    let n: u64 = std::env::var("SECV_DENIED_N")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2_000);
    let mut tokens = Vec::new();
    for i in 0..n {
        let key = id.alive_controller(&format!("x{i}"), false, i).unwrap();
        tokens.push(observer.liveliness().declare_token(key).wait().unwrap());
    }
    let acl = |m: &DiagMsg| m.denied[Denial::Acl.index()];
    let after = diag_until(
        &diag,
        |m| acl(m) >= acl(&before) + n,
        Duration::from_secs(60),
    )
    .unwrap();
    // Undeclaring what was refused makes Zenoh write an ERROR line each ("Unknown token").
    drop(tokens);
    let undeclared = diag_until(
        &diag,
        |m| m.log_suppressed >= after.log_suppressed + n - 20,
        Duration::from_secs(30),
    )
    .unwrap();
    let (seen, span) = states_over(&states, 1000);
    let lines = d.lines.load(Ordering::Relaxed) - lines_before;
    eprintln!(
        "{n} denied tokens, declared and undeclared: {lines} log lines, denied {:?} -> {:?}, log_suppressed {}; {seen} states over {span} ticks",
        before.denied, after.denied, undeclared.log_suppressed
    );
    assert!(
        acl(&after) >= acl(&before) + n,
        "denials not counted: {:?}",
        after.denied
    );
    assert!(lines <= 60, "{lines} log lines for {n} denials");
    assert_eq!(seen, span, "the state stream missed ticks");
}

/// A login with a wrong password fails, and the daemon counts it in `diag` (`Handshake`).
#[test]
fn a_failed_login_is_counted() {
    let d = Daemon::start("hostile-login", 17614);
    let watch = d.session("observer");
    let id = VehicleId::new("secv").unwrap();
    let diag = ring(&watch, id.diag());
    let before = diag_until(&diag, |_| true, Duration::from_secs(10)).unwrap();
    let mut bad = d.config("driver", "not-the-password");
    bad.insert_json5("connect/timeout_ms", "1000").unwrap();
    bad.insert_json5("connect/exit_on_failure", "true").unwrap();
    assert!(
        zenoh::open(bad).wait().is_err(),
        "a wrong password opened a session"
    );
    let login = |m: &DiagMsg| m.denied[Denial::Handshake.index()];
    let after = diag_until(
        &diag,
        |m| login(m) > login(&before),
        Duration::from_secs(10),
    )
    .unwrap();
    eprintln!("failed logins: {:?} -> {:?}", before.denied, after.denied);
    assert!(
        login(&after) > login(&before),
        "the failed login was not counted"
    );
}
