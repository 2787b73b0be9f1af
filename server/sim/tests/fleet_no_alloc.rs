//! A fleet's tick allocates nothing, on any of its threads: a counting global allocator over
//! every thread of this program (it holds this one test, so nothing else runs beside it)
//! around a thousand ticks of 24 vehicles on 2 workers, some of them colliding.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use secv_sim::StepConfig;
use secv_sim::fleet::{Fleet, FleetWorld};

static COUNTING: AtomicBool = AtomicBool::new(false);
static COUNT: AtomicU64 = AtomicU64::new(0);

/// Counts allocations, reallocations and frees on every thread while counting is on.
struct Counting;

// SAFETY: forwards to the system allocator; the counters are atomics.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            COUNT.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        if COUNTING.load(Ordering::Relaxed) {
            COUNT.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            COUNT.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static ALLOC: Counting = Counting;

fn counted<T>(f: impl FnOnce() -> T) -> (T, u64) {
    COUNT.store(0, Ordering::SeqCst);
    COUNTING.store(true, Ordering::SeqCst);
    let r = f();
    COUNTING.store(false, Ordering::SeqCst);
    (r, COUNT.load(Ordering::SeqCst))
}

#[test]
fn a_fleets_tick_allocates_nothing_on_any_thread() {
    let scenarios = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scenarios");
    // Rows of six 1 m apart, every other one standing braked: the driven ones run into them.
    let mut text = std::fs::read_to_string(scenarios.join("straight-2kmh.toml")).unwrap();
    for i in 0..24 {
        text.push_str(&format!(
            "\n[[fleet]]\nid = \"v{i}\"\nstart = [{}, {}, {}]\nexternal = {}\n",
            -f64::from(i % 6),
            2.0 * f64::from(i / 6),
            10.0 * f64::from(i % 3) - 10.0,
            i % 2 == 1
        ));
    }
    let world = FleetWorld {
        world: secv_sim::world::world_of_text(&scenarios.join("fleet-test.toml"), text).unwrap(),
        vehicles: Vec::new(),
    };
    let mut fleet = Fleet::from_world(&world, StepConfig::SECV_1KHZ, 2).unwrap();
    assert_eq!(fleet.workers(), 2);
    // The counter counts: a vector's allocation and free are two.
    let (_, probe) = counted(|| drop(std::hint::black_box(vec![1u8; 64])));
    assert_eq!(probe, 2);
    let ((), n) = counted(|| {
        for _ in 0..4000 {
            fleet.step();
        }
    });
    assert!(
        fleet.collisions_total() > 0,
        "no contact: the contact path went unmeasured"
    );
    assert_eq!(n, 0, "{n} allocations in 4000 ticks of a fleet");
}
