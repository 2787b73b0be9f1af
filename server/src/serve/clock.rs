//! Absolute-deadline timing on `CLOCK_MONOTONIC`, and a lock-free lateness histogram.

use std::sync::atomic::{AtomicU64, Ordering};

/// Nanoseconds on `CLOCK_MONOTONIC`.
pub fn now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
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

/// A bare absolute-deadline loop doing no work, for the machine's floor: `ticks` periods of
/// `period_ns`, lateness recorded as the daemon's loop records it.
pub fn bare_loop(period_ns: u64, ticks: u64, spin_ns: u64) -> Percentiles {
    let h = Histogram::new(period_ns);
    let t0 = now_ns() + period_ns;
    let mut slot = 0u64;
    let mut done = 0u64;
    while done < ticks {
        let deadline = t0 + slot * period_ns;
        sleep_until_ns(deadline, spin_ns);
        let now = now_ns();
        h.record(now - deadline);
        done += 1;
        slot = next_slot(t0, period_ns, slot, now_ns());
    }
    h.percentiles()
}

/// The slot after `slot`, or, when its deadline has already passed at `now`, the first slot
/// still ahead: an overrun skips slots instead of bursting catch-up ticks.
pub fn next_slot(t0: u64, period_ns: u64, slot: u64, now: u64) -> u64 {
    let next = slot + 1;
    if t0 + next * period_ns >= now {
        next
    } else {
        (now - t0) / period_ns + 1
    }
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
    fn late_ticks_skip_slots_instead_of_bursting() {
        assert_eq!(next_slot(0, 1000, 5, 5_500), 6);
        assert_eq!(next_slot(0, 1000, 5, 6_000), 6);
        assert_eq!(next_slot(0, 1000, 5, 9_300), 10);
    }
}
