//! The program's log, bounded, and the denials it counts.
//!
//! A peer can make the daemon (or Zenoh inside it) log: every refused declaration, every failed
//! login, every token beyond the last free slot. A line per event would make the log a second
//! flood target (measured before this module: 2000 denied declarations wrote 2000 ERROR lines,
//! 20 000 tokens 19 984 WARN lines). So every line passes a gate that lets through at most
//! [`LINES_PER_WINDOW`] lines of one call site per [`WINDOW`], and counts the rest
//! ([`suppressed`], in `diag`); the first line of a call site after a window that held lines
//! back is preceded by one line saying how many.
//!
//! Zenoh has no interface through which the program learns what its access control refused or
//! which logins failed; it says so only in its log, at levels below the default. The gate
//! counts those lines by kind ([`denied`], in `diag`) and drops them:
//! - `zenoh::net::routing::interceptor::access_control` at TRACE, "… is unauthorized to …"
//!   outside its permission-cache computation ([`acl_denial`]): one message or declaration
//!   refused by the ACL;
//! - `zenoh_transport::unicast::establishment` at ERROR or (`::accept`) at DEBUG, and
//!   `zenoh_link_tls` at DEBUG
//!   "Can not accept TLS connection" or at WARN "… fatal alert …": a session that failed to
//!   open (bad password, certificate or handshake).
//!
//! Nothing here runs on the tick, which never logs.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use secv_schemas::wire::Denial;
use tracing::{Event, Level, Subscriber, callsite::Identifier, field::Field};
use tracing_subscriber::layer::{Context, Layer, SubscriberExt};
use tracing_subscriber::util::SubscriberInitExt;

/// Lines of one call site let through per [`WINDOW`].
pub const LINES_PER_WINDOW: u32 = 10;

/// The rate limit's interval.
pub const WINDOW: Duration = Duration::from_secs(10);

static DENIED: [AtomicU64; Denial::ALL.len()] = [const { AtomicU64::new(0) }; Denial::ALL.len()];
static SUPPRESSED: AtomicU64 = AtomicU64::new(0);

/// Counts a denial.
pub fn count(d: Denial) {
    DENIED[d.index()].fetch_add(1, Ordering::Relaxed);
}

/// Denials counted since the process started, in the order of [`Denial::ALL`].
pub fn denied() -> [u64; Denial::ALL.len()] {
    std::array::from_fn(|i| DENIED[i].load(Ordering::Relaxed))
}

/// Log lines the gate held back since the process started.
pub fn suppressed() -> u64 {
    SUPPRESSED.load(Ordering::Relaxed)
}

/// The targets and levels the gate needs on top of the user's directives (`RUST_LOG`, default
/// `info`): where and how verbosely Zenoh reports denials. Their lines below INFO are counted,
/// never written.
const RAISED: [(&str, &str); 3] = [
    ("zenoh::net::routing::interceptor::access_control", "trace"),
    ("zenoh_link_tls", "debug"),
    ("zenoh_transport::unicast::establishment::accept", "debug"),
];

/// Installs the program's log: `RUST_LOG` (default `info`) to standard error, through the gate.
pub fn init() {
    let user = std::env::var("RUST_LOG").unwrap_or_else(|_| "info".into());
    let counted: Vec<String> = RAISED.iter().map(|(t, l)| format!("{t}={l}")).collect();
    let counted = counted.join(",");
    let filter = tracing_subscriber::EnvFilter::try_new(format!("{user},{counted}"))
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(format!("info,{counted}")));
    let _ = tracing_subscriber::registry()
        .with(filter)
        .with(Gate::default())
        .with(
            tracing_subscriber::fmt::layer()
                .with_writer(std::io::stderr)
                // Colours for a terminal only: a log written to a file is read by grep.
                .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr())),
        )
        .try_init();
}

/// Which denial a log event reports, if it is one of those Zenoh reports denials with.
fn denial_of(event: &Event<'_>) -> Option<Denial> {
    let m = event.metadata();
    let target = m.target();
    if target.starts_with("zenoh::net::routing::interceptor::access_control") {
        if *m.level() == Level::TRACE {
            return acl_denial(event).then_some(Denial::Acl);
        }
    } else if target.starts_with("zenoh_transport::unicast::establishment") {
        // A handshake that fails (a wrong password, a broken exchange) ends in one DEBUG line
        // of the accepting side's error; its success and a peer's own close over its link limit
        // are DEBUG lines too, and not denials.
        if *m.level() == Level::ERROR
            || (*m.level() == Level::DEBUG
                && target.ends_with("::accept")
                && !message_contains(event, "New transport link accepted")
                && !message_contains(event, "MAX_LINKS"))
        {
            return Some(Denial::Handshake);
        }
    } else if target.starts_with("zenoh_link_tls")
        && ((*m.level() == Level::DEBUG && message_contains(event, "Can not accept"))
            || (*m.level() == Level::WARN && message_contains(event, "fatal alert")))
    {
        return Some(Denial::Handshake);
    }
    None
}

thread_local! {
    /// Where this thread is in a block of the access control's cache computation: 0 outside,
    /// 1 inside, 2 past its last action (which the next other line ends).
    static PRECOMPUTING: std::cell::Cell<u8> = const { std::cell::Cell::new(0) };
}

/// Whether an access-control TRACE line reports a refused message or declaration.
///
/// Zenoh writes "… is unauthorized to …" both for a real refusal and while it computes a key
/// expression's permissions ahead of use: "ACL (ingress|egress): caching permissions for `K`",
/// then one line per message kind, the last "Declare Liveliness Subscriber", all on the same
/// thread. Those lines are not refusals. A refusal is a "Using cached result: … is
/// unauthorized" line, or an "is unauthorized" line outside such a block.
fn acl_denial(event: &Event<'_>) -> bool {
    if message_contains(event, "caching permissions") {
        PRECOMPUTING.with(|p| p.set(1));
        return false;
    }
    if message_contains(event, "Using cached result") {
        PRECOMPUTING.with(|p| p.set(0));
        return message_contains(event, "is unauthorized");
    }
    let last = message_contains(event, "Declare Liveliness Subscriber (");
    let inside = PRECOMPUTING.with(|p| match (p.get(), last) {
        (0, _) => false,
        (_, true) => {
            p.set(2);
            true
        }
        (1, false) => true,
        _ => {
            p.set(0);
            false
        }
    });
    !inside && message_contains(event, "is unauthorized")
}

/// Whether the event's message holds `needle` (looked for in its first 256 bytes, formatted
/// into a buffer on the stack).
fn message_contains(event: &Event<'_>, needle: &str) -> bool {
    struct Find<'a> {
        buf: [u8; 256],
        len: usize,
        needle: &'a str,
        found: bool,
    }
    impl std::fmt::Write for Find<'_> {
        fn write_str(&mut self, s: &str) -> std::fmt::Result {
            let take = s.len().min(self.buf.len() - self.len);
            self.buf[self.len..self.len + take].copy_from_slice(&s.as_bytes()[..take]);
            self.len += take;
            Ok(())
        }
    }
    impl tracing::field::Visit for Find<'_> {
        fn record_debug(&mut self, field: &Field, value: &dyn std::fmt::Debug) {
            if field.name() == "message" {
                self.len = 0;
                let _ = write!(self, "{value:?}");
                let n = self.needle.as_bytes();
                self.found = self.buf[..self.len].windows(n.len()).any(|w| w == n);
            }
        }
    }
    let mut f = Find {
        buf: [0; 256],
        len: 0,
        needle,
        found: false,
    };
    event.record(&mut f);
    f.found
}

/// One call site's window.
struct Window {
    start: Instant,
    lines: u32,
    held: u64,
}

/// The gate of the module's header.
#[derive(Default)]
struct Gate {
    sites: Mutex<HashMap<Identifier, Window>>,
}

impl Gate {
    /// Whether a line of this call site may be written now.
    fn admit(&self, event: &Event<'_>) -> bool {
        let m = event.metadata();
        let now = Instant::now();
        let mut sites = self.sites.lock().unwrap_or_else(|p| p.into_inner());
        // A peer cannot grow this map: it has one entry per call site compiled into the program.
        let w = sites.entry(m.callsite()).or_insert(Window {
            start: now,
            lines: 0,
            held: 0,
        });
        if now.duration_since(w.start) >= WINDOW {
            if w.held > 0 {
                eprintln!(
                    "{} log lines of {} ({}:{}) were held back in {} s (at most {LINES_PER_WINDOW} per {} s are written)",
                    w.held,
                    m.target(),
                    m.file().unwrap_or("?"),
                    m.line().unwrap_or(0),
                    now.duration_since(w.start).as_secs(),
                    WINDOW.as_secs()
                );
            }
            *w = Window {
                start: now,
                lines: 0,
                held: 0,
            };
        }
        if w.lines < LINES_PER_WINDOW {
            w.lines += 1;
            true
        } else {
            w.held += 1;
            SUPPRESSED.fetch_add(1, Ordering::Relaxed);
            false
        }
    }
}

impl<S: Subscriber> Layer<S> for Gate {
    fn event_enabled(&self, event: &Event<'_>, _cx: Context<'_, S>) -> bool {
        if let Some(d) = denial_of(event) {
            count(d);
            // Counted, not written: they come at levels the user did not ask for.
            return *event.metadata().level() <= Level::INFO && self.admit(event);
        }
        // The levels raised for counting let through other lines of those targets: drop them.
        let m = event.metadata();
        if *m.level() > Level::INFO && RAISED.iter().any(|(t, _)| m.target().starts_with(t)) {
            return false;
        }
        self.admit(event)
    }
}
