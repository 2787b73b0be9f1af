//! Absolute-deadline timing on `CLOCK_MONOTONIC`, and a lock-free lateness histogram.

use std::sync::atomic::{AtomicU64, Ordering};

/// Nanoseconds on `CLOCK_MONOTONIC`.
pub fn now_ns() -> u64 {
    clock_ns(libc::CLOCK_MONOTONIC)
}

/// Nanoseconds since the Unix epoch on `CLOCK_REALTIME` (the one clock daemons on several
/// hosts share, as well as their clocks are set).
pub fn unix_ns() -> u64 {
    clock_ns(libc::CLOCK_REALTIME)
}

fn clock_ns(clock: libc::clockid_t) -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; both clocks this module reads exist on Linux.
    unsafe { libc::clock_gettime(clock, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until `deadline_ns` on `CLOCK_MONOTONIC` with `clock_nanosleep(TIMER_ABSTIME)`, waking
/// `spin_ns` early and spinning the rest. An absolute deadline does not drift: a late wake-up
/// delays one tick, never the schedule.
pub fn sleep_until_ns(deadline_ns: u64, spin_ns: u64) {
    let wake = deadline_ns.saturating_sub(spin_ns);
    if now_ns() < wake {
        let ts = libc::timespec {
            tv_sec: (wake / 1_000_000_000) as libc::time_t,
            tv_nsec: (wake % 1_000_000_000) as libc::c_long,
        };
        // SAFETY: `ts` is a valid timespec; the remainder pointer may be null with TIMER_ABSTIME.
        // EINTR just ends the sleep early: the spin below (or the caller) copes.
        unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            );
        }
    }
    while now_ns() < deadline_ns {
        std::hint::spin_loop();
    }
}

/// Buckets of one microsecond; lateness beyond the last bucket lands in it (the maximum is kept
/// exactly beside).
pub const HISTOGRAM_BUCKETS: usize = 20_000;

/// Lateness histogram: 1 µs buckets up to 20 ms, exact maximum, exact count. Recording is a few
/// relaxed atomic adds, safe from the tick thread while another thread reads.
pub struct Histogram {
    buckets: Box<[AtomicU64]>,
    max_ns: AtomicU64,
    count: AtomicU64,
    over_ns: AtomicU64,
}

/// Percentiles of a histogram, ns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Percentiles {
    /// Samples.
    pub count: u64,
    /// Median.
    pub p50_ns: u64,
    /// 99th percentile.
    pub p99_ns: u64,
    /// 99.9th percentile.
    pub p999_ns: u64,
    /// Largest.
    pub max_ns: u64,
    /// Samples above the threshold given to [`Histogram::percentiles`].
    pub over: u64,
}

impl Histogram {
    /// An empty histogram; counts samples later than `over_ns` separately.
    pub fn new(over_ns: u64) -> Self {
        Histogram {
            buckets: (0..HISTOGRAM_BUCKETS).map(|_| AtomicU64::new(0)).collect(),
            max_ns: AtomicU64::new(0),
            count: AtomicU64::new(0),
            over_ns: AtomicU64::new(over_ns),
        }
    }

    /// Records one sample (no allocation, no lock).
    pub fn record(&self, ns: u64) {
        let i = ((ns / 1000) as usize).min(HISTOGRAM_BUCKETS - 1);
        self.buckets[i].fetch_add(1, Ordering::Relaxed);
        self.max_ns.fetch_max(ns, Ordering::Relaxed);
        self.count.fetch_add(1, Ordering::Relaxed);
    }

    /// Percentiles at the bucket's upper edge (so never optimistic by more than 1 µs).
    pub fn percentiles(&self) -> Percentiles {
        let counts: Vec<u64> = self
            .buckets
            .iter()
            .map(|b| b.load(Ordering::Relaxed))
            .collect();
        let total: u64 = counts.iter().sum();
        let max_ns = self.max_ns.load(Ordering::Relaxed);
        let over_bucket = (self.over_ns.load(Ordering::Relaxed) / 1000) as usize;
        let at = |q: f64| -> u64 {
            if total == 0 {
                return 0;
            }
            let rank = ((q * total as f64).ceil() as u64).max(1);
            let mut seen = 0;
            for (i, c) in counts.iter().enumerate() {
                seen += c;
                if seen >= rank {
                    return ((i as u64 + 1) * 1000).min(max_ns);
                }
            }
            max_ns
        };
        Percentiles {
            count: total,
            p50_ns: at(0.50),
            p99_ns: at(0.99),
            p999_ns: at(0.999),
            max_ns,
            over: counts.iter().skip(over_bucket.min(HISTOGRAM_BUCKETS)).sum(),
        }
    }
}

/// The tick schedule: tick k is due at `t0 + k·period` (absolute, so it never drifts).
///
/// A tick that starts more than a period late is an overrun. After one, the ticks that fell
/// behind are not run back to back: each starts at least half a period after the one before, so
/// the loop catches up at no more than twice its rate and sim time rejoins wall time within a
/// few periods of a stall. A backlog beyond `max_backlog` ticks (a stall of more than 100 ms at
/// 1 kHz: the machine was suspended, say) is not worth catching up: those slots are skipped and
/// counted, and the schedule resumes from now.
#[derive(Debug, Clone, Copy)]
pub struct Schedule {
    t0_ns: u64,
    period_ns: u64,
    next: u64,
    last_start_ns: u64,
    max_backlog: u64,
}

/// What [`Schedule::wait`] found when the tick started.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Start {
    /// How late against the tick's own deadline, ns.
    pub late_ns: u64,
    /// Whether that was more than a period.
    pub overrun: bool,
    /// Slots given up before this tick because the backlog was too long.
    pub skipped: u64,
}

impl Schedule {
    /// A schedule whose first tick is due one period from now.
    pub fn new(period_ns: u64) -> Self {
        Self::starting_at(now_ns() + period_ns, period_ns)
    }

    /// A schedule whose first tick is due at `t0_ns`.
    pub fn starting_at(t0_ns: u64, period_ns: u64) -> Self {
        Schedule {
            t0_ns,
            period_ns,
            next: 0,
            last_start_ns: 0,
            max_backlog: 100,
        }
    }

    /// When the next tick may start, given the time now: its deadline, or half a period after
    /// the last start when catching up; first dropping a backlog beyond `max_backlog`.
    pub fn plan(&mut self, now: u64) -> (u64, u64) {
        let mut skipped = 0;
        let due = self.t0_ns + self.next * self.period_ns;
        if now > due + self.max_backlog * self.period_ns {
            let resume = (now - self.t0_ns) / self.period_ns + 1;
            skipped = resume - self.next;
            self.next = resume;
        }
        let due = self.t0_ns + self.next * self.period_ns;
        (due.max(self.last_start_ns + self.period_ns / 2), skipped)
    }

    /// Sleeps until the next tick may start and accounts for it.
    pub fn wait(&mut self, spin_ns: u64) -> Start {
        let (start, skipped) = self.plan(now_ns());
        sleep_until_ns(start, spin_ns);
        let now = now_ns();
        let due = self.t0_ns + self.next * self.period_ns;
        self.last_start_ns = now;
        self.next += 1;
        let late_ns = now.saturating_sub(due);
        Start {
            late_ns,
            overrun: late_ns > self.period_ns,
            skipped,
        }
    }
}

/// A bare absolute-deadline loop doing no work, on the daemon's [`Schedule`], for the machine's
/// floor: `ticks` periods of `period_ns`, lateness recorded as the daemon's loop records it.
pub fn bare_loop(period_ns: u64, ticks: u64, spin_ns: u64) -> Percentiles {
    let h = Histogram::new(period_ns);
    let mut schedule = Schedule::new(period_ns);
    for _ in 0..ticks {
        h.record(schedule.wait(spin_ns).late_ns);
    }
    h.percentiles()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_of_a_known_spread() {
        let h = Histogram::new(1_000_000);
        for us in 1..=1000u64 {
            h.record(us * 1000 - 500);
        }
        h.record(5_000_000);
        let p = h.percentiles();
        assert_eq!(p.count, 1001);
        assert_eq!(p.p50_ns, 501_000);
        assert_eq!(p.p99_ns, 991_000);
        assert_eq!(p.max_ns, 5_000_000);
        assert_eq!(p.over, 1);
    }

    #[test]
    fn late_ticks_catch_up_at_half_a_period_and_long_stalls_resync() {
        let p = 1_000_000;
        let mut s = Schedule::starting_at(10 * p, p);
        // On time: each tick at its deadline.
        assert_eq!(s.plan(0), (10 * p, 0));
        s.last_start_ns = 10 * p;
        s.next = 1;
        // A 3.2 ms stall: the next tick (due at 11 ms) starts now, then every half period.
        s.last_start_ns = 10 * p;
        assert_eq!(s.plan(14_200_000).0, 11 * p);
        s.last_start_ns = 14_200_000;
        s.next = 2;
        assert_eq!(s.plan(14_250_000).0, 14_700_000);
        // Caught up: back on the deadlines.
        s.last_start_ns = 20 * p;
        s.next = 21;
        assert_eq!(s.plan(20_100_000).0, 31 * p);
        // A 500 ms stall: the backlog is dropped, counted, and the schedule resumes from now.
        let (start, skipped) = s.plan(600 * p + 300_000);
        // Slot 591 (due at t0 + 591 ms = 601 ms) is the first still ahead of 600.3 ms.
        assert_eq!(skipped, 591 - 21);
        assert_eq!(start, 601 * p);
    }
}
