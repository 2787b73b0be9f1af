//! The tick path does not allocate: a counting global allocator around thousands of ticks,
//! with commands, joins, leaves, lockstep steps and a simulation swap going through the inbox.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::Arc;

use secv_schemas::vehicle::WHEELS;
use secv_schemas::wire::{Combine, WheelCmd, WheelDrive};
use secv_server::serve::tick::{Inbound, Queues, Shared, SlotName, TapeEvent, TickCore};
use secv_server::sim::arbiter::External;
use secv_server::sim::driver::{DriverCommand, SpeedDemand};
use secv_server::sim::{Sim, StepConfig};

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static COUNT: Cell<u64> = const { Cell::new(0) };
}

/// Counts allocations (and reallocations and frees) made by a thread while it has counting on.
struct Counting;

// SAFETY: forwards to the system allocator; the counters are thread-local cells.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if COUNTING.with(Cell::get) {
            COUNT.with(|c| c.set(c.get() + 1));
        }
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        if COUNTING.with(Cell::get) {
            COUNT.with(|c| c.set(c.get() + 1));
        }
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        if COUNTING.with(Cell::get) {
            COUNT.with(|c| c.set(c.get() + 1));
        }
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static ALLOC: Counting = Counting;

fn counted<T>(f: impl FnOnce() -> T) -> (T, u64) {
    COUNT.with(|c| c.set(0));
    COUNTING.with(|c| c.set(true));
    let r = f();
    COUNTING.with(|c| c.set(false));
    (r, COUNT.with(Cell::get))
}

#[test]
fn the_tick_neither_allocates_nor_frees() {
    let dlc = common::scenarios_dir().join("dlc-1kmh.toml");
    let sim = Box::new(Sim::load(&dlc, StepConfig::SECV_1KHZ).unwrap());
    let mut spare = Box::new(Sim::load(&dlc, StepConfig::SECV_1KHZ).unwrap());
    // A swapped-in simulation carries its world for the tape: the tick only clones the count.
    spare.set_source(Arc::new(secv_server::record::tape::world_of(&dlc).unwrap()));
    let queues = Queues::new(true, true);
    let shared = Arc::new(Shared::new(1_000_000));
    let mut core = TickCore::new(
        sim,
        queues.clone(),
        shared.clone(),
        Some(std::thread::current()),
    );
    // Warm up outside the count (first-touch paths of the model).
    core.step();
    let add = WheelCmd {
        drive: WheelDrive::CurrentA(0.5, Combine::Add),
        steer_rad: Some(0.05),
    };
    let drive = DriverCommand {
        speed: SpeedDemand::TargetMps(0.3),
        steering_wheel_rad: 0.2,
        mode: Default::default(),
    };
    let mut spare = Some(spare);
    let mut taped = (0u64, 0u64);
    let (_, n) = counted(|| {
        for k in 0..5000u64 {
            // What other threads would push, pushed here (ArrayQueue push does not allocate).
            let _ = queues.inbox.push(Inbound::Command {
                slot: 1,
                answers: Some(k),
                period_ticks: 1,
                cmd: External::Wheels([add; WHEELS]),
            });
            if k % 7 == 0 {
                let _ = queues.inbox.push(Inbound::Command {
                    slot: 2,
                    answers: None,
                    period_ticks: 1,
                    cmd: External::Driver(drive),
                });
            }
            if k == 100 {
                let _ = queues.inbox.push(Inbound::Join {
                    slot: 3,
                    lockstep: true,
                    name: SlotName::new("ars"),
                });
                let _ = queues.inbox.push(Inbound::Step(10));
            }
            if k == 200 {
                let _ = queues.inbox.push(Inbound::Leave { slot: 3 });
            }
            if k == 2500 {
                let _ = queues.inbox.push(Inbound::Swap(spare.take().unwrap()));
            }
            core.drain_inbox();
            let _ = core.lockstep_ready();
            core.step();
            // Drain the rings as the publisher and recorder would (pop does not allocate);
            // the states are plain data, dropped without freeing.
            while queues.states.pop().is_some() {}
            if let Some(r) = &queues.record {
                while r.pop().is_some() {}
            }
            while queues.events.pop().is_some() {}
            // The tape's inputs, as the recorder takes them (a world's count drops, it is not
            // the last: the simulation holds the other).
            if let Some(t) = &queues.tape {
                while let Some(e) = t.pop() {
                    match e {
                        TapeEvent::Command { .. } => taped.0 += 1,
                        TapeEvent::World { world, .. } => taped.1 += u64::from(world.is_some()),
                        _ => {}
                    }
                }
            }
        }
    });
    // Every command was taped (5000 wheels commands, one driver command in seven ticks), and
    // the swap with its world.
    assert_eq!(taped, (5000 + 715, 1));
    assert_eq!(n, 0, "the tick allocated or freed {n} times in 5000 ticks");
    // The swapped-out simulation left through the graveyard, to be freed elsewhere.
    assert_eq!(queues.graveyard.len(), 1);
    assert!(core.sim().tick() > 2000);
    // The real-time loop itself (deadline sleep, lateness histogram, waking the publisher).
    core.set_end_tick(Some(core.sim().tick() + 300));
    let (_, n) = counted(|| core.run_realtime(1_000_000, 0));
    assert_eq!(
        n, 0,
        "the real-time loop allocated or freed {n} times in 300 ticks"
    );
    assert_eq!(shared.lateness.percentiles().count, 300);
}

#[test]
fn the_counting_allocator_counts() {
    let (v, n) = counted(|| vec![1u8; 64]);
    assert!(n >= 1 && v.len() == 64);
}

/// A scenario's simulation after one warm-up tick and 3000 counted ones, and what those
/// allocated or freed.
fn ticks_counted(s: &secv_schemas::scenario::ScenarioFile) -> (Sim, u64) {
    let p = secv_server::sim::params_of(&s.load_vehicle().unwrap()).unwrap();
    let mut sim = Sim::new(s, p, StepConfig::SECV_1KHZ);
    sim.step();
    let (_, n) = counted(|| {
        for _ in 0..3000 {
            sim.step();
        }
    });
    (sim, n)
}

/// The real vehicle's drive architecture, eight speed loops, on the tick: no allocation either.
#[test]
fn the_per_wheel_speed_loops_do_not_allocate() {
    let s = common::scenario(
        r#"
vehicle = "vehicles/secv-corrected.toml"
duration_s = 10.0
[maneuver]
kind = "constant-radius"
radius_m = 3.0
direction = "left"
[driver]
speed_kmh = 5.0
powertrain = "per-wheel-speed"
"#,
    );
    let (sim, n) = ticks_counted(&s);
    assert_eq!(
        n, 0,
        "3000 per-wheel-speed ticks allocated or freed {n} times"
    );
    assert!(sim.vehicle().speed_mps() > 0.5, "the loops did not drive");
}

/// A tick on a ground (grade, bump, ISO 8608 road, friction patch) allocates nothing either:
/// the ground is data the step reads.
#[test]
fn a_tick_on_a_ground_does_not_allocate() {
    let s = common::scenario(
        r#"
vehicle = "vehicles/secv-corrected.toml"
duration_s = 10.0
[ground]
grade_pct = 10.0
[[ground.feature]]
kind = "bump"
x_m = 0.5
length_m = 0.2
height_m = 0.01
[ground.roughness]
class = "C"
length_m = 20.0
[[ground.patch]]
mu = 0.4
y_min_m = 0.0
[maneuver]
kind = "straight"
length_m = 100.0
[driver]
speed_kmh = 2.0
"#,
    );
    let (sim, n) = ticks_counted(&s);
    assert_eq!(n, 0, "3000 ticks on a ground allocated or freed {n} times");
    assert!(
        sim.vehicle().state().position_m.x > 0.5,
        "the vehicle did not cross the bump"
    );
}

/// A served fleet's tick (`serve::fleet::FleetTick`), in real time and in lockstep: the
/// vehicles' inboxes with joins, commands and a leave, the step, the states handed to the
/// publisher and (every tick) to the CSV writer, the tape's inputs, counted over thousands of
/// ticks on this thread (the fleet on one worker, which is this thread).
#[test]
fn a_served_fleets_tick_neither_allocates_nor_frees() {
    use crossbeam_queue::ArrayQueue;
    use secv_server::serve::Stopper;
    use secv_server::serve::fleet::{Batches, FleetTick};
    use secv_server::sim::fleet::Fleet;
    let convoy = common::scenarios_dir().join("convoy-4-dlc-2kmh.toml");
    let drive = DriverCommand {
        speed: SpeedDemand::TargetMps(0.3),
        steering_wheel_rad: 0.2,
        mode: Default::default(),
    };
    for lockstep in [false, true] {
        let mut fleet = Fleet::load(&convoy, StepConfig::SECV_1KHZ, 1).unwrap();
        let n = fleet.ids().len();
        let inboxes: Vec<Arc<ArrayQueue<Inbound>>> =
            (0..n).map(|_| Arc::new(ArrayQueue::new(64))).collect();
        let rings: Vec<_> = (0..n).map(|_| Arc::new(ArrayQueue::new(16))).collect();
        let shared = Shared::new(1_000_000);
        let (batches, records) = (Batches::new(n, 8), Batches::new(n, 8));
        let (tape, collisions) = (ArrayQueue::new(1 << 12), ArrayQueue::new(256));
        let stopper = Stopper::polled();
        let silence = lockstep.then_some(u64::MAX);
        let mut tick = FleetTick::new(
            &mut fleet,
            inboxes.clone(),
            rings,
            &shared,
            &batches,
            &collisions,
            &stopper,
            silence,
        );
        tick.records = Some(&records);
        tick.tape = Some(&tape);
        tick.state_every = 10;
        // Warm up outside the count (first-touch paths of the model).
        tick.step();
        let (mut allocations, mut taped, mut steps) = (0u64, 0u64, 0u64);
        for k in 1..3000u64 {
            // What the fronts would push, the publisher and the writers take (not counted).
            let now = tick.fleet.tick();
            if k == 10 {
                let name = SlotName::new("f1-controller");
                let _ = inboxes[1].push(Inbound::Join {
                    slot: 0,
                    lockstep,
                    name,
                });
            }
            if (10..2000).contains(&k) {
                let _ = inboxes[1].push(Inbound::Command {
                    slot: 0,
                    answers: Some(now),
                    period_ticks: 1,
                    cmd: External::Driver(drive),
                });
            }
            if k == 2000 {
                let _ = inboxes[1].push(Inbound::Leave { slot: 0 });
            }
            let ((), c) = counted(|| {
                tick.drain_inboxes();
                let may = !tick.lockstep || tick.lockstep_allows(k * 1_000_000);
                if may {
                    tick.step();
                }
            });
            allocations += c;
            steps += u64::from(now != tick.fleet.tick());
            for b in [&batches, &records] {
                while let Some(x) = b.full.pop() {
                    let _ = b.free.push(x);
                }
            }
            while tape.pop().is_some() {
                taped += 1;
            }
            while collisions.pop().is_some() {}
        }
        assert_eq!(
            allocations, 0,
            "lockstep {lockstep}: allocations on the tick"
        );
        assert_eq!(tick.dropped, Default::default(), "lockstep {lockstep}");
        // Every command, the join and the leave went onto the tape, and a progress mark every
        // thousand ticks.
        let marks = tick.fleet.tick() / 1000;
        assert_eq!(taped, 1990 + 2 + marks, "lockstep {lockstep}");
        // In lockstep the fleet waited for its member's first answer, then stepped with it,
        // and ran on once it left (a fleet without members waits: here it stops at 2000).
        if lockstep {
            assert_eq!(steps, 2000 - 10, "lockstep steps");
        } else {
            assert_eq!(steps, 2999);
        }
    }
}
