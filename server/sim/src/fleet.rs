//! A fleet: many vehicles in one world, one ground and one clock, stepped together on a fixed
//! set of worker threads, meeting each other through their bodies.
//!
//! # A tick
//!
//! 1. The contacts between bodies, from the states the last tick left (one thread, in vehicle
//!    order): each pair of bodies that overlap in plan view pushes each other apart, and a
//!    pair that starts to overlap is a [`Collision`].
//! 2. Every vehicle's tick ([`Sim::step`]: its driver or its controllers' commands, its
//!    powertrain, its model), split over the workers in fixed contiguous ranges. A vehicle's
//!    tick reads only its own simulation, so the results are the same bits with any number of
//!    workers, and a vehicle nothing touches steps exactly as it would alone.
//!
//! # The contact between bodies, and its limits
//!
//! Each body is its box of the vehicle file (`body_size_m` long and wide, its front
//! `body_front_x_m` ahead of the mass centre) seen from above: an oriented rectangle at the
//! mass centre's position and the body's yaw. Two rectangles that overlap (the separating-axis
//! test over their four edge directions) touch along the axis of least overlap, at the deepest
//! corner. The normal force is a spring and a damper on that depth,
//! `F = max(0, k·d + c·ḋ)` with [`CONTACT_STIFFNESS_N_PER_M`] and [`CONTACT_DAMPING_NS_PER_M`],
//! applied as the impulse `F·dt` to both bodies (equal and opposite: momentum is conserved
//! exactly, to rounding) at that corner, in the plane of the mass centres.
//!
//! Its limits, stated: heights are ignored (the boxes meet as if both stood level at the same
//! height, whatever their pitch, roll or ground); one point of contact per pair; no friction
//! between bodies; wheels that stand out of the box do not touch; the force is explicit (from
//! the tick's start, stable while `ω·dt` ≪ 2: ω ≈ 74 rad/s, `ω·dt` ≈ 0.07 at 1 kHz); a
//! closing speed above about [`CONTACT_MAX_CLOSING_MPS`] can pass through a body in a tick.
//! Vehicles do not meet cones or anything else.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, AtomicUsize, Ordering};
use std::thread::{JoinHandle, Thread};

use anyhow::Context;
use secv_schemas::keys::VehicleId;
use secv_schemas::scenario::ScenarioFile;
use secv_schemas::tape::TapeWorld;

use crate::{Pose, Sim, StepConfig, StepEvents, params, world};

/// Stiffness of the contact between two bodies, N/m (chosen: a 1 m/s closing speed between
/// two SECVs, 18.45 kg of reduced mass, gives about 1.4 cm of depth; the bodies are plastic
/// shells on an aluminium frame, and no figure of the seed measures them).
pub const CONTACT_STIFFNESS_N_PER_M: f64 = 1.0e5;

/// Damping of that contact, N·s/m (chosen: a damping ratio of about 0.37 for two SECVs,
/// a partly plastic impact).
pub const CONTACT_DAMPING_NS_PER_M: f64 = 1.0e3;

/// Closing speed above which a contact may pass through a body in one tick, m/s (about the
/// narrower body's half width per tick at 1 kHz, for the SECV's 0.4 m: written down, not
/// enforced).
pub const CONTACT_MAX_CLOSING_MPS: f64 = 50.0;

/// Where an absent body is put, m (on both axes: farther than any course; only other daemons'
/// vehicles are put there, and their contacts with each other are not computed).
pub const ABSENT_M: f64 = 1.0e9;

/// Most collisions one tick reports (the rest are counted in [`Fleet::collisions_dropped`]).
pub const MAX_COLLISIONS_PER_TICK: usize = 64;

/// Two bodies that started to touch this tick, by their index in the fleet (`a < b`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Collision {
    /// The first vehicle's index.
    pub a: u32,
    /// The second's.
    pub b: u32,
}

/// A world of many vehicles: the scenario and every vehicle file its fleet names, read once.
#[derive(Debug, Clone)]
pub struct FleetWorld {
    /// The scenario and its own vehicle (as a single vehicle's world).
    pub world: TapeWorld,
    /// Each other vehicle file the fleet names, as (its name in the scenario, a world with it).
    pub vehicles: Vec<(String, TapeWorld)>,
}

/// Reads a scenario, its vehicle and every vehicle file its `[[fleet]]` names into memory.
pub fn fleet_world_of(scenario: &std::path::Path) -> anyhow::Result<FleetWorld> {
    let world = world::world_of(scenario)?;
    let (parsed, _, _) = world::parse_world(&world)?;
    let mut vehicles: Vec<(String, TapeWorld)> = Vec::new();
    for e in &parsed.fleet {
        let Some(file) = &e.file else { continue };
        let name = file.display().to_string();
        if vehicles.iter().any(|(n, _)| *n == name) {
            continue;
        }
        let w = world::with_vehicle(&world, &e.vehicle_path(&parsed))
            .with_context(|| format!("fleet vehicle `{}`", e.id))?;
        vehicles.push((name, w));
    }
    Ok(FleetWorld { world, vehicles })
}

/// The workers step simulations through pointers: a simulation must be safe to send.
const _: fn() = || {
    fn send<T: Send>() {}
    send::<Sim>();
};

/// A fleet's vehicles with their ids, in the scenario's order.
pub struct Fleet {
    ids: Vec<VehicleId>,
    sims: Vec<Sim>,
    /// Whether this fleet steps each vehicle (`false`: another daemon does, and its body
    /// comes from [`Fleet::set_remote_body`]).
    owned: Vec<bool>,
    events: Vec<StepEvents>,
    contacts: Contacts,
    pool: Pool,
    tick: u64,
    dt_s: f64,
}

impl std::fmt::Debug for Fleet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Fleet")
            .field("vehicles", &self.sims.len())
            .field("workers", &self.pool.workers())
            .field("tick", &self.tick)
            .finish()
    }
}

impl Fleet {
    /// The fleet of a world on `workers` threads (the calling thread is one of them; at least
    /// one). A scenario without `[[fleet]]` is a fleet of one: its vehicle, id `secv`.
    pub fn from_world(
        world: &FleetWorld,
        config: StepConfig,
        workers: usize,
    ) -> anyhow::Result<Fleet> {
        let (scenario, _, _) = world::parse_world(&world.world)?;
        let mut ids = Vec::new();
        let mut sims = Vec::new();
        if scenario.fleet.is_empty() {
            ids.push(VehicleId::new("secv").map_err(anyhow::Error::msg)?);
            sims.push(Sim::from_world(&world.world, config)?);
        }
        // Vehicles of one file and one manoeuvre on a ground without heights are copies of one
        // simulation built at the origin, placed: a column of a thousand builds one path.
        let mut templates: Vec<(usize, Sim)> = Vec::new();
        let heights = scenario.ground.has_heights();
        for (i, e) in scenario.fleet.iter().enumerate() {
            ids.push(VehicleId::new(&e.id).map_err(anyhow::Error::msg)?);
            let start = Pose {
                x_m: e.start[0],
                y_m: e.start[1],
                yaw_rad: e.start[2].to_radians(),
            };
            let own = e.driver.is_some() || e.maneuver.is_some();
            let source = match &e.file {
                Some(f) => {
                    let name = f.display().to_string();
                    &world
                        .vehicles
                        .iter()
                        .find(|(n, _)| *n == name)
                        .with_context(|| format!("the world has no vehicle file {name}"))?
                        .1
                }
                None => &world.world,
            };
            let mut sim = if own || heights {
                build(&scenario, source, e, config, start)?
            } else {
                let shared = scenario.fleet[..i]
                    .iter()
                    .position(|p| p.file == e.file && p.driver.is_none() && p.maneuver.is_none());
                let template = match shared.and_then(|j| templates.iter().find(|(k, _)| *k == j)) {
                    Some((_, t)) => t.clone(),
                    None => {
                        let t = build(&scenario, source, e, config, Pose::default())?;
                        templates.push((i, t.clone()));
                        t
                    }
                };
                let mut sim = template;
                sim.place_at(start).map_err(anyhow::Error::msg)?;
                sim
            };
            sim.set_external_only(e.external);
            sims.push(sim);
        }
        let n = sims.len();
        let workers = workers.max(1);
        let contacts = Contacts::new(&sims, workers);
        Ok(Fleet {
            ids,
            owned: vec![true; n],
            events: vec![StepEvents::default(); n],
            sims,
            contacts,
            pool: Pool::new(workers),
            tick: 0,
            dt_s: config.dt_s(),
        })
    }

    /// Loads a scenario (with its fleet's vehicle files) and builds its fleet.
    pub fn load(
        path: &std::path::Path,
        config: StepConfig,
        workers: usize,
    ) -> anyhow::Result<Fleet> {
        Fleet::from_world(&fleet_world_of(path)?, config, workers)
    }

    /// Advances every vehicle one tick (see the module's documentation). Allocates nothing.
    pub fn step(&mut self) {
        let workers = self.pool.workers();
        self.contacts.build_grid();
        let c = &mut self.contacts;
        let next = 1 - c.current;
        let job = Job {
            sims: self.sims.as_mut_ptr(),
            owned: self.owned.as_ptr(),
            events: self.events.as_mut_ptr(),
            next_prints: c.prints[next].as_mut_ptr(),
            found: c.found.as_mut_ptr(),
            found_len: c.found_len.as_mut_ptr(),
            contacts: c as *const Contacts,
            len: self.sims.len(),
            dt_s: self.dt_s,
        };
        self.pool.run(job);
        self.contacts.gather(workers);
        self.contacts.current = next;
        self.tick += 1;
    }

    /// The vehicles' ids, in the fleet's order.
    pub fn ids(&self) -> &[VehicleId] {
        &self.ids
    }

    /// Which vehicles this fleet steps, by index (all of them unless [`Fleet::set_owned`]).
    pub fn owned(&self) -> &[bool] {
        &self.owned
    }

    /// Steps only the vehicles marked `true` (one flag per vehicle, in the fleet's order): the
    /// others belong to other daemons of the same world, and what this fleet knows of them is
    /// the body each last reported ([`Fleet::set_remote_body`]; until then, where it starts).
    /// Their contacts with this fleet's vehicles are computed here from those bodies exactly
    /// as one daemon of the whole world computes them, so that a world split over daemons
    /// that exchange every tick's bodies gives the same bits as one.
    pub fn set_owned(&mut self, owned: &[bool]) -> Result<(), String> {
        if owned.len() != self.sims.len() {
            return Err(format!(
                "{} ownership flags for a fleet of {}",
                owned.len(),
                self.sims.len()
            ));
        }
        self.owned.copy_from_slice(owned);
        Ok(())
    }

    /// Takes vehicle `i`, which another daemon steps, out of this fleet's contacts until its
    /// next [`Fleet::set_remote_body`] (its daemon is lost: where it is now is not known, and a
    /// body frozen where it was last seen would be run into). Its body is put beyond any
    /// other's reach. Refused for a vehicle this fleet steps or an index out of range.
    pub fn set_remote_absent(&mut self, i: usize) -> Result<(), &'static str> {
        match self.owned.get(i) {
            None => return Err("no such vehicle"),
            Some(true) => return Err("a vehicle this fleet steps"),
            Some(false) => {}
        }
        let s = &mut self.contacts.prints[self.contacts.current][i];
        s.cg = [ABSENT_M, ABSENT_M];
        s.uv = [0.0, 0.0];
        s.r = 0.0;
        Ok(())
    }

    /// The body of vehicle `i`, which another daemon steps, as that daemon's tick left it: it
    /// meets this fleet's vehicles there at the next tick. Refused for a vehicle this fleet
    /// steps itself, an index out of range, or a value that is not finite.
    pub fn set_remote_body(&mut self, i: usize, body: &RemoteBody) -> Result<(), &'static str> {
        match self.owned.get(i) {
            None => return Err("no such vehicle"),
            Some(true) => return Err("a vehicle this fleet steps"),
            Some(false) => {}
        }
        let values = [
            body.position_m[0],
            body.position_m[1],
            body.yaw_rad,
            body.velocity_mps[0],
            body.velocity_mps[1],
            body.yaw_rate_radps,
        ];
        if !values.iter().all(|v| v.is_finite()) {
            return Err("a value that is not finite");
        }
        let s = &mut self.contacts.prints[self.contacts.current][i];
        s.cg = body.position_m;
        s.yaw = body.yaw_rad;
        s.uv = body.velocity_mps;
        s.r = body.yaw_rate_radps;
        Ok(())
    }

    /// The vehicles' simulations, in the fleet's order.
    pub fn sims(&self) -> &[Sim] {
        &self.sims
    }

    /// One vehicle's simulation, to command it ([`Sim::accept`]) between ticks.
    pub fn sim_mut(&mut self, i: usize) -> Option<&mut Sim> {
        self.sims.get_mut(i)
    }

    /// What each vehicle's last tick reported.
    pub fn events(&self) -> &[StepEvents] {
        &self.events
    }

    /// The pairs of bodies that started to touch at the last tick.
    pub fn collisions(&self) -> &[Collision] {
        &self.contacts.onsets
    }

    /// Every pair that has started to touch since the start.
    pub fn collisions_total(&self) -> u64 {
        self.contacts.total
    }

    /// Collisions that did not fit a tick's report ([`MAX_COLLISIONS_PER_TICK`]).
    pub fn collisions_dropped(&self) -> u64 {
        self.contacts.dropped
    }

    /// Pairs of bodies touching now.
    pub fn touching(&self) -> usize {
        self.contacts.pairs.len()
    }

    /// The worker threads (the calling one included).
    pub fn workers(&self) -> usize {
        self.pool.workers()
    }

    /// How long, in ns, a worker spins for the next tick and the calling thread for the
    /// workers before they park ([`SPIN_NS`] by default, for ticks run back to back). A daemon
    /// whose ticks are a period apart sets 0: a worker that spins out the rest of each period
    /// takes the CPU its publisher needs (`secv-bench fleet --serve 1000`).
    pub fn set_worker_spin_ns(&self, ns: u32) {
        self.pool.shared.spin_ns.store(ns, Ordering::Relaxed);
    }

    /// Puts the other workers under SCHED_FIFO at `priority`, each on a CPU of its own other
    /// than the last (where the real-time tick runs: `serve::rt::make_realtime` pins it there).
    /// Without it a worker the scheduler leaves on the tick's CPU waits behind the tick, which
    /// spins for it: 500 SECVs took 1.4 ms a tick instead of 0.1 (`secv-bench fleet
    /// --realtime`). `Err` says what was refused; the workers run on as they were.
    pub fn make_workers_realtime(&self, priority: i32) -> Result<(), String> {
        use std::os::unix::thread::JoinHandleExt;
        // SAFETY: sysconf has no preconditions.
        let cpus = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) }.max(1) as usize;
        for (k, h) in self.pool.handles.iter().enumerate() {
            let t = h.as_pthread_t();
            // SAFETY: `t` is a live thread of this pool (joined only when the pool drops);
            // the set and the parameters are valid values.
            unsafe {
                if cpus > 1 {
                    let mut set: libc::cpu_set_t = std::mem::zeroed();
                    libc::CPU_SET(k % (cpus - 1), &mut set);
                    let rc = libc::pthread_setaffinity_np(
                        t,
                        std::mem::size_of::<libc::cpu_set_t>(),
                        &set,
                    );
                    if rc != 0 {
                        return Err(format!(
                            "worker {}: affinity: {}",
                            k + 1,
                            std::io::Error::from_raw_os_error(rc)
                        ));
                    }
                }
                let param = libc::sched_param {
                    sched_priority: priority,
                };
                let rc = libc::pthread_setschedparam(t, libc::SCHED_FIFO, &param);
                if rc != 0 {
                    return Err(format!(
                        "worker {}: SCHED_FIFO: {}",
                        k + 1,
                        std::io::Error::from_raw_os_error(rc)
                    ));
                }
            }
        }
        Ok(())
    }

    /// Ticks taken since t = 0.
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Ticks the scenario lasts (its vehicles share the scenario's duration).
    pub fn duration_ticks(&self) -> u64 {
        self.sims.first().map_or(0, Sim::duration_ticks)
    }
}

/// What the contacts read of a vehicle another daemon steps: its mass centre in plan view, its
/// heading and its velocities, at the end of a tick (the fields of its `StateMsg` of that tick,
/// bit for bit). Its box is its vehicle file's, which every daemon of the world reads.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RemoteBody {
    /// Mass-centre position in the world, x and y, m.
    pub position_m: [f64; 2],
    /// Heading, rad.
    pub yaw_rad: f64,
    /// Body-frame velocity, forward and left, m/s.
    pub velocity_mps: [f64; 2],
    /// Yaw rate, rad/s.
    pub yaw_rate_radps: f64,
}

impl RemoteBody {
    /// The body a state message describes.
    pub fn of(m: &secv_schemas::wire::StateMsg) -> RemoteBody {
        RemoteBody {
            position_m: [m.position_m[0], m.position_m[1]],
            yaw_rad: m.attitude_rad[2],
            velocity_mps: [m.velocity_mps[0], m.velocity_mps[1]],
            yaw_rate_radps: m.rate_radps[2],
        }
    }
}

/// A body as a split world's tape holds it (`TapeRecord::Body`).
impl From<RemoteBody> for secv_schemas::tape::TapeBody {
    fn from(b: RemoteBody) -> Self {
        secv_schemas::tape::TapeBody {
            position_m: b.position_m,
            yaw_rad: b.yaw_rad,
            velocity_mps: b.velocity_mps,
            yaw_rate_radps: b.yaw_rate_radps,
        }
    }
}

/// A body from a split world's tape, as the contacts met it.
impl From<secv_schemas::tape::TapeBody> for RemoteBody {
    fn from(b: secv_schemas::tape::TapeBody) -> Self {
        RemoteBody {
            position_m: b.position_m,
            yaw_rad: b.yaw_rad,
            velocity_mps: b.velocity_mps,
            yaw_rate_radps: b.yaw_rate_radps,
        }
    }
}

/// One fleet entry's simulation, built where it starts.
fn build(
    scenario: &ScenarioFile,
    source: &TapeWorld,
    entry: &secv_schemas::scenario::FleetEntry,
    config: StepConfig,
    start: Pose,
) -> anyhow::Result<Sim> {
    let (_, vehicle, tables) = world::parse_world(source)?;
    let p = params::params_from(&vehicle, tables).map_err(anyhow::Error::msg)?;
    let own = scenario.for_entry(entry);
    let mut sim = Sim::new_at(&own, p, config, start);
    world::fit_sensors(&mut sim, source, &own)?;
    Ok(sim)
}

/// What the contacts read of a body, a snapshot taken at the end of each tick so that every
/// worker reads the same one: its mass centre, heading and velocities, and its box's
/// dimensions. The box itself ([`Footprint`]) is worked out only for bodies near another.
#[derive(Debug, Clone, Copy, Default)]
struct Snapshot {
    cg: [f64; 2],
    yaw: f64,
    /// Velocity in the body frame, and the yaw rate.
    uv: [f64; 2],
    r: f64,
    /// The box's centre ahead of the mass centre, and its half length and half width.
    offset: f64,
    half: [f64; 2],
}

impl Snapshot {
    fn of(sim: &Sim) -> Snapshot {
        let p = sim.vehicle().params();
        let s = sim.vehicle().state();
        let [len, wid, _] = p.body_size_m;
        Snapshot {
            cg: [s.position_m.x, s.position_m.y],
            yaw: s.attitude_rad.z,
            uv: [s.velocity_mps.x, s.velocity_mps.y],
            r: s.rate_radps.z,
            offset: p.body_front_x_m - 0.5 * len,
            half: [0.5 * len, 0.5 * wid],
        }
    }

    /// How far its box reaches from its mass centre, m.
    fn radius(&self) -> f64 {
        self.offset.abs() + self.half[0].hypot(self.half[1])
    }
}

/// A body's box seen from above, and its motion.
#[derive(Debug, Clone, Copy)]
struct Footprint {
    centre: [f64; 2],
    /// Unit vectors of its length and its width.
    ax: [f64; 2],
    ay: [f64; 2],
    half: [f64; 2],
    cg: [f64; 2],
    uv: [f64; 2],
    r: f64,
}

impl Footprint {
    fn of(s: &Snapshot) -> Footprint {
        let (sy, cy) = s.yaw.sin_cos();
        Footprint {
            centre: [s.cg[0] + cy * s.offset, s.cg[1] + sy * s.offset],
            ax: [cy, sy],
            ay: [-sy, cy],
            half: s.half,
            cg: s.cg,
            uv: s.uv,
            r: s.r,
        }
    }

    /// Its half extent along unit vector `n`.
    fn reach(&self, n: [f64; 2]) -> f64 {
        self.half[0] * dot(self.ax, n).abs() + self.half[1] * dot(self.ay, n).abs()
    }

    /// Its corner farthest along `n`.
    fn support(&self, n: [f64; 2]) -> [f64; 2] {
        let sx = self.half[0] * dot(self.ax, n).signum();
        let sy = self.half[1] * dot(self.ay, n).signum();
        [
            self.centre[0] + sx * self.ax[0] + sy * self.ay[0],
            self.centre[1] + sx * self.ax[1] + sy * self.ay[1],
        ]
    }

    /// The body's velocity at world point `at` (as [`Vehicle::point_velocity`] computes it).
    fn velocity_at(&self, at: [f64; 2]) -> [f64; 2] {
        let [cy, sy] = self.ax;
        let [u, v] = self.uv;
        let (rx, ry) = (at[0] - self.cg[0], at[1] - self.cg[1]);
        [cy * u - sy * v - self.r * ry, sy * u + cy * v + self.r * rx]
    }
}

fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

/// Where two footprints touch: the normal from `a` to `b`, the depth along it, and the point.
fn touch(a: &Footprint, b: &Footprint) -> Option<([f64; 2], f64, [f64; 2])> {
    let d = [b.centre[0] - a.centre[0], b.centre[1] - a.centre[1]];
    let mut best: Option<([f64; 2], f64, bool)> = None;
    for (axis, of_a) in [(a.ax, true), (a.ay, true), (b.ax, false), (b.ay, false)] {
        let sep = dot(d, axis);
        let depth = a.reach(axis) + b.reach(axis) - sep.abs();
        if depth <= 0.0 {
            return None;
        }
        if best.is_none_or(|(_, dd, _)| depth < dd) {
            let n = if sep < 0.0 {
                [-axis[0], -axis[1]]
            } else {
                axis
            };
            best = Some((n, depth, of_a));
        }
    }
    let (n, depth, of_a) = best?;
    // An edge of `a` was crossed: `b`'s corner deepest toward `a`; else `a`'s toward `b`.
    let at = if of_a {
        b.support([-n[0], -n[1]])
    } else {
        a.support(n)
    };
    Some((n, depth, at))
}

/// The impulse on `b` (on `a`, its negative) of the contact between footprints `a` and `b`
/// over one tick, and where it acts; `None` when they do not touch.
fn contact(a: &Snapshot, b: &Snapshot, dt_s: f64) -> Option<([f64; 2], [f64; 2])> {
    let (ra, rb) = (a.radius(), b.radius());
    let (dx, dy) = (b.cg[0] - a.cg[0], b.cg[1] - a.cg[1]);
    if dx * dx + dy * dy > (ra + rb) * (ra + rb) {
        return None;
    }
    let (a, b) = (Footprint::of(a), Footprint::of(b));
    let (n, depth, at) = touch(&a, &b)?;
    let (va, vb) = (a.velocity_at(at), b.velocity_at(at));
    // The depth grows as `a` closes on `b` along n.
    let closing = dot([va[0] - vb[0], va[1] - vb[1]], n);
    let force = (CONTACT_STIFFNESS_N_PER_M * depth + CONTACT_DAMPING_NS_PER_M * closing).max(0.0);
    let j = force * dt_s;
    Some(([j * n[0], j * n[1]], at))
}

/// Most pairs a worker records as touching per vehicle of its range (beyond, a pair's onset
/// may be reported again; its push is never lost).
const PAIRS_PER_VEHICLE: usize = 4;

/// The contact search: footprints hashed into a grid of square cells two bodies across (four
/// of the largest footprint's radii), so that each body is tested against those in the four
/// cells its own reach can overlap. Every buffer is sized
/// when the fleet is built.
struct Contacts {
    /// The snapshots of the tick's start, and the buffer the tick's end writes.
    prints: [Vec<Snapshot>; 2],
    current: usize,
    cell_m: f64,
    /// Each body's cell and its hash.
    cells: Vec<(i64, i64)>,
    hashes: Vec<u32>,
    /// Counting sort of the bodies by hash: `start[h]..start[h + 1]` in `order`.
    start: Vec<u32>,
    cursor: Vec<u32>,
    order: Vec<u32>,
    mask: u32,
    /// The pairs (a < b) the owner of `a` found touching: its range's own slots, and how many
    /// it filled, per worker.
    found: Vec<(u32, u32)>,
    found_len: Vec<usize>,
    /// Pairs touching now and at the last tick, sorted.
    pairs: Vec<(u32, u32)>,
    last: Vec<(u32, u32)>,
    onsets: Vec<Collision>,
    total: u64,
    dropped: u64,
}

impl Contacts {
    fn new(sims: &[Sim], workers: usize) -> Contacts {
        let n = sims.len();
        let prints: Vec<Snapshot> = sims.iter().map(Snapshot::of).collect();
        let radius = prints.iter().map(Snapshot::radius).fold(0.0, f64::max);
        let table = (2 * n).next_power_of_two().max(2);
        Contacts {
            prints: [prints.clone(), prints],
            current: 0,
            cell_m: (4.0 * radius).max(1e-3),
            cells: vec![(0, 0); n],
            hashes: vec![0; n],
            start: vec![0; table + 1],
            cursor: vec![0; table],
            order: vec![0; n],
            mask: (table - 1) as u32,
            found: vec![(0, 0); PAIRS_PER_VEHICLE * n],
            found_len: vec![0; workers],
            pairs: Vec::with_capacity(PAIRS_PER_VEHICLE * n),
            last: Vec::with_capacity(PAIRS_PER_VEHICLE * n),
            onsets: Vec::with_capacity(MAX_COLLISIONS_PER_TICK),
            total: 0,
            dropped: 0,
        }
    }

    fn hash(mask: u32, (cx, cy): (i64, i64)) -> u32 {
        let h = (cx as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
            ^ (cy as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
        ((h >> 32) as u32) & mask
    }

    /// Hashes the tick's footprints into the grid (one thread).
    fn build_grid(&mut self) {
        let prints = &self.prints[self.current];
        for (i, f) in prints.iter().enumerate() {
            let cell = (
                floor_i64(f.cg[0] / self.cell_m),
                floor_i64(f.cg[1] / self.cell_m),
            );
            self.cells[i] = cell;
            self.hashes[i] = Self::hash(self.mask, cell);
        }
        self.start.fill(0);
        for &h in &self.hashes {
            self.start[h as usize + 1] += 1;
        }
        for k in 1..self.start.len() {
            self.start[k] += self.start[k - 1];
        }
        // `start[h]..start[h + 1]` bounds bucket h; placing in vehicle order keeps each
        // bucket in vehicle order.
        let buckets = self.cursor.len();
        self.cursor.copy_from_slice(&self.start[..buckets]);
        for i in 0..self.hashes.len() {
            let h = self.hashes[i] as usize;
            self.order[self.cursor[h] as usize] = i as u32;
            self.cursor[h] += 1;
        }
    }

    /// The pairs touching now from the workers' findings, and the onsets among them.
    fn gather(&mut self, workers: usize) {
        std::mem::swap(&mut self.pairs, &mut self.last);
        self.pairs.clear();
        self.onsets.clear();
        let n = self.cells.len();
        for k in 0..workers {
            let lo = range(k, workers, n).start * PAIRS_PER_VEHICLE;
            let len = self.found_len[k];
            self.pairs.extend_from_slice(&self.found[lo..lo + len]);
        }
        // (Each worker's pairs come in order of `a`, the workers in order of their ranges;
        // within one `a` the grid's order: sorted here.)
        self.pairs.sort_unstable();
        let mut j = 0;
        for &pair in &self.pairs {
            while j < self.last.len() && self.last[j] < pair {
                j += 1;
            }
            if j < self.last.len() && self.last[j] == pair {
                continue;
            }
            self.total += 1;
            if self.onsets.len() < MAX_COLLISIONS_PER_TICK {
                self.onsets.push(Collision {
                    a: pair.0,
                    b: pair.1,
                });
            } else {
                self.dropped += 1;
            }
        }
    }
}

/// `x.floor() as i64` for every `x` (saturating, NaN to 0, as `as` casts), inline: `floor`
/// is a libm call on the baseline x86-64 this crate is built for (it has no rounding
/// instruction before SSE4.1), and the grid took two for each vehicle on the tick's one
/// thread. Truncation toward zero is below `x` only for a negative `x` with a fraction.
#[inline(always)]
fn floor_i64(x: f64) -> i64 {
    let t = x as i64;
    if (t as f64) > x {
        t.saturating_sub(1)
    } else {
        t
    }
}

/// What a worker's part of a tick reads and writes, as raw parts: built on the calling thread
/// for each tick, valid until every worker has finished it.
#[derive(Clone, Copy)]
struct Job {
    sims: *mut Sim,
    owned: *const bool,
    events: *mut StepEvents,
    contacts: *const Contacts,
    /// The footprints the tick's end writes (the other buffer of `Contacts::prints`).
    next_prints: *mut Snapshot,
    found: *mut (u32, u32),
    found_len: *mut usize,
    len: usize,
    dt_s: f64,
}

/// Worker `k`'s part of a tick: for each vehicle of its range, the pushes of every body it
/// touches (each pair's computed alike by both owners from the same footprints, so that the
/// two pushes are exactly opposite), its tick, and its new footprint.
///
/// # Safety
///
/// `job`'s pointers are valid for `job.len` vehicles; the grid and the footprints of
/// `contacts` are not written while this runs; worker `k` alone writes the vehicles, events,
/// next footprints and `found` slots of its range, and `found_len[k]`.
unsafe fn part(job: &Job, k: usize, workers: usize) {
    let r = range(k, workers, job.len);
    // SAFETY: the function's contract.
    let c = unsafe { &*job.contacts };
    let prints = &c.prints[c.current];
    let found_lo = r.start * PAIRS_PER_VEHICLE;
    let found_hi = r.end * PAIRS_PER_VEHICLE;
    let mut found = found_lo;
    // SAFETY: the function's contract (`owned` is read-only during the tick).
    let owned = unsafe { std::slice::from_raw_parts(job.owned, job.len) };
    for a in r {
        if !owned[a] {
            // Another daemon's vehicle: it stays as it last reported until it reports again.
            // SAFETY: vehicle `a` is in this worker's range.
            unsafe {
                *job.events.add(a) = StepEvents::default();
                *job.next_prints.add(a) = prints[a];
            }
            continue;
        }
        // SAFETY: vehicle `a` is in this worker's range.
        let sim = unsafe { &mut *job.sims.add(a) };
        if job.len > 1 {
            // Cells are two bodies across: a body within reach of this one lies in its cell or
            // in the neighbours on the side of the cell's middle where this one lies.
            let (cx, cy) = c.cells[a];
            let f = &prints[a];
            let side = |v: f64, cell: i64| {
                if v - (cell as f64 + 0.5) * c.cell_m >= 0.0 {
                    [0, 1]
                } else {
                    [-1, 0]
                }
            };
            for dx in side(f.cg[0], cx) {
                for dy in side(f.cg[1], cy) {
                    let cell = (cx + dx, cy + dy);
                    let h = Contacts::hash(c.mask, cell) as usize;
                    for &b in &c.order[c.start[h] as usize..c.start[h + 1] as usize] {
                        let b = b as usize;
                        if b == a || c.cells[b] != cell {
                            continue;
                        }
                        let (lo, hi) = (a.min(b), a.max(b));
                        let Some((j, at)) = contact(&prints[lo], &prints[hi], job.dt_s) else {
                            continue;
                        };
                        if a == lo {
                            sim.push_body([-j[0], -j[1]], at);
                        } else {
                            sim.push_body(j, at);
                        }
                        // The pair is reported by the owner of its first vehicle, or of its
                        // second where another daemon steps the first.
                        if (a == lo || !owned[lo]) && found < found_hi {
                            // SAFETY: slot `found` is in this worker's part of `found`.
                            unsafe { *job.found.add(found) = (lo as u32, hi as u32) };
                            found += 1;
                        }
                    }
                }
            }
        }
        // SAFETY: vehicle `a` is in this worker's range.
        unsafe {
            *job.events.add(a) = sim.step();
            *job.next_prints.add(a) = Snapshot::of(sim);
        }
    }
    // SAFETY: `found_len[k]` is this worker's.
    unsafe { *job.found_len.add(k) = found - found_lo };
}

/// The worker threads: prepared with the fleet, woken once a tick, each stepping its fixed
/// range of the vehicles. Nothing is allocated or locked on a tick: the work is published
/// through atomics, and a worker spins a while for the next tick before it parks.
struct Pool {
    shared: Arc<Shared>,
    threads: Vec<Thread>,
    handles: Vec<JoinHandle<()>>,
}

struct Shared {
    workers: usize,
    epoch: AtomicU64,
    remaining: AtomicUsize,
    /// A worker's part panicked (a bug in a vehicle's step): the calling thread panics too
    /// instead of waiting for it for ever.
    poisoned: AtomicBool,
    /// Workers that have started (the pool is ready when all have: a thread's start-up
    /// allocates, and that belongs to the fleet's build, not to its first ticks).
    ready: AtomicUsize,
    stop: AtomicBool,
    /// How long a waiting thread spins before it parks, ns ([`Fleet::set_worker_spin_ns`]).
    spin_ns: AtomicU32,
    /// The tick's job: written by the calling thread before `epoch` moves on (release), read
    /// by the workers after they see it move (acquire).
    job: std::cell::UnsafeCell<Option<Job>>,
    /// The thread that runs the ticks, which the last worker to finish wakes: written, as
    /// `job`, before `epoch` moves on, and only when another thread calls.
    caller: std::cell::UnsafeCell<Option<Thread>>,
}

// SAFETY: `job` is written only while no worker reads it (between ticks, before the epoch's
// release) and read only after the epoch's acquire; the pointers it holds are used only as
// `part` allows.
unsafe impl Sync for Shared {}
// SAFETY: as above; the pointers are used only while the tick that made them runs.
unsafe impl Send for Shared {}

/// How long a waiting thread (a worker for the next tick, the calling thread for the workers)
/// spins before it parks, by default, ns: ticks run back to back offline, and a parked
/// thread's wake-up would cost each one a few microseconds. Bounded in time, not in spins: a
/// `pause` takes 26 ns on the first-generation EPYC VM (20 000 of them, this bound's first
/// form, lasted 530 µs there) and longer on recent Intel cores.
pub const SPIN_NS: u32 = 200_000;

/// Spins between two looks at the clock.
const SPINS_PER_LOOK: u32 = 64;

/// How long a waiting thread spins before it first offers its core to any other thread ready
/// to run, ns (it then does so at each look at the clock): where there are more busy threads
/// than cores (two fleets' workers on two cores), a spinner that holds its core keeps out the
/// thread it waits for; where there are not, most waits end sooner.
const SPIN_ALONE_NS: u32 = 20_000;

/// Returns once `done()`: spins for up to `spin_ns` (offering its core to others after
/// [`SPIN_ALONE_NS`]), then parks until it is so (woken by an unpark; a spurious wake looks
/// again). With `spin_ns` 0 it parks at once, without a yield: under SCHED_FIFO a yield
/// gives the core to no thread of lower priority, and four daemons of the multi-host lab,
/// each waiting so for a worker queued behind another's waiting tick on two cores, all ran
/// 15-20 ms late for seconds together (ops/hosts.sh realtime with the platoon: 1600 overruns
/// in 30 000 ticks); the daemon's fleet spins 0.
#[inline]
fn wait_until(spin_ns: u32, done: impl Fn() -> bool) {
    // (Done already: no look at the clock.)
    if spin_ns > 0 && !done() {
        let start = std::time::Instant::now();
        let mut spins = 0u32;
        while !done() {
            std::hint::spin_loop();
            spins += 1;
            if spins == SPINS_PER_LOOK {
                spins = 0;
                let spun = start.elapsed().as_nanos();
                if spun >= u128::from(spin_ns) {
                    break;
                }
                if spun >= u128::from(SPIN_ALONE_NS) {
                    std::thread::yield_now();
                }
            }
        }
    }
    while !done() {
        std::thread::park();
    }
}

/// The range of `len` vehicles worker `k` of `workers` steps.
fn range(k: usize, workers: usize, len: usize) -> std::ops::Range<usize> {
    (k * len / workers)..((k + 1) * len / workers)
}

impl Pool {
    fn new(workers: usize) -> Pool {
        let shared = Arc::new(Shared {
            workers,
            epoch: AtomicU64::new(0),
            remaining: AtomicUsize::new(0),
            poisoned: AtomicBool::new(false),
            ready: AtomicUsize::new(0),
            stop: AtomicBool::new(false),
            spin_ns: AtomicU32::new(SPIN_NS),
            job: std::cell::UnsafeCell::new(None),
            caller: std::cell::UnsafeCell::new(None),
        });
        let mut handles = Vec::new();
        for k in 1..workers {
            let shared = shared.clone();
            let spawned = std::thread::Builder::new()
                .name(format!("secv-fleet-{k}"))
                .spawn(move || worker(&shared, k));
            match spawned {
                Ok(h) => handles.push(h),
                Err(e) => tracing::warn!("fleet worker {k} not started ({e}): fewer workers"),
            }
        }
        let threads = handles.iter().map(|h| h.thread().clone()).collect();
        while shared.ready.load(Ordering::Acquire) < handles.len() {
            std::thread::yield_now();
        }
        Pool {
            shared,
            threads,
            handles,
        }
    }

    fn workers(&self) -> usize {
        self.shared.workers
    }

    /// Runs one tick's job on every worker, this thread taking part 0, and returns when all
    /// have finished.
    fn run(&mut self, job: Job) {
        let workers = self.shared.workers;
        if workers == 1 {
            // This thread alone: no one to wake or to wait for (a replay's fleet, and any of
            // one worker; the rendezvous below cost it about 60 ns a tick).
            // SAFETY: the one part, on this thread.
            unsafe { part(&job, 0, 1) };
            return;
        }
        if self.handles.len() + 1 < workers {
            // A worker did not start: this thread does every part, in order (the same bits).
            for k in 0..workers {
                // SAFETY: one part at a time, on this thread.
                unsafe { part(&job, k, workers) };
            }
            return;
        }
        let sh = &self.shared;
        // SAFETY: no worker reads `job` or `caller` until the epoch moves on below.
        unsafe {
            *sh.job.get() = Some(job);
            let caller = &mut *sh.caller.get();
            let me = std::thread::current();
            if caller.as_ref().map(Thread::id) != Some(me.id()) {
                *caller = Some(me);
            }
        }
        sh.remaining.store(workers - 1, Ordering::Relaxed);
        sh.epoch.fetch_add(1, Ordering::Release);
        for t in &self.threads {
            t.unpark();
        }
        // SAFETY: part 0 is this thread's; the workers take the others.
        unsafe { part(&job, 0, workers) };
        // Spin as the workers do, then sleep until the last of them wakes this thread.
        wait_until(sh.spin_ns.load(Ordering::Relaxed), || {
            sh.remaining.load(Ordering::Acquire) == 0
        });
        if sh.poisoned.load(Ordering::Acquire) {
            #[allow(clippy::panic)]
            {
                panic!("a fleet worker panicked stepping its vehicles");
            }
        }
    }
}

/// Counts a worker's part as done when it ends, also when it ends by a panic (marking the
/// pool poisoned), so that the calling thread never waits for a part that will not finish.
struct PartDone<'a>(&'a Shared);

impl Drop for PartDone<'_> {
    fn drop(&mut self) {
        if std::thread::panicking() {
            self.0.poisoned.store(true, Ordering::Release);
        }
        // SAFETY: `caller` is not written again before `remaining` reaches zero, so it is read
        // (and its handle cloned) before this part counts as done.
        let caller = unsafe { (*self.0.caller.get()).clone() };
        if self.0.remaining.fetch_sub(1, Ordering::AcqRel) == 1
            && let Some(t) = caller
        {
            t.unpark();
        }
    }
}

fn worker(sh: &Shared, k: usize) {
    sh.ready.fetch_add(1, Ordering::Release);
    let mut seen = 0u64;
    loop {
        wait_until(sh.spin_ns.load(Ordering::Relaxed), || {
            sh.stop.load(Ordering::Acquire) || sh.epoch.load(Ordering::Acquire) != seen
        });
        if sh.stop.load(Ordering::Acquire) {
            return;
        }
        seen = sh.epoch.load(Ordering::Acquire);
        let _done = PartDone(sh);
        // SAFETY: the epoch's acquire above orders this read after the job's write, and the
        // job is not written again until `remaining` reaches zero.
        if let Some(job) = unsafe { *sh.job.get() } {
            // SAFETY: the caller of `Pool::run` holds everything the job points to until
            // `remaining` is zero, and worker k alone takes part k.
            unsafe { part(&job, k, sh.workers) };
        }
    }
}

impl Drop for Pool {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Release);
        for t in &self.threads {
            t.unpark();
        }
        for h in self.handles.drain(..) {
            let _ = h.join();
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn floor_i64_is_floor_as_i64_everywhere() {
        let edges = [
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            2.5,
            -2.5,
            1e-300,
            -1e-300,
            4503599627370495.5,
            -4503599627370495.5,
            9.3e18,
            -9.3e18,
            1e300,
            -1e300,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            f64::MAX,
            f64::MIN,
            ABSENT_M,
            -ABSENT_M,
        ];
        let mut rng = 0x2545_f491_4f6c_dd1d_u64;
        let random = (0..100_000).map(|_| {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            // Any bit pattern, and numbers near the cell sizes' range.
            let any = f64::from_bits(rng);
            if rng.is_multiple_of(2) {
                any
            } else {
                (rng as i64 as f64) * 1e-15
            }
        });
        for x in edges.into_iter().chain(random) {
            assert_eq!(floor_i64(x), x.floor() as i64, "{x:e}");
        }
    }

    fn momentum(sims: &[Sim]) -> ([f64; 2], f64) {
        let mut p = [0.0; 2];
        let mut l = 0.0;
        for s in sims {
            let v = s.vehicle();
            let m = v.params().total_kg;
            let at = [v.state().position_m.x, v.state().position_m.y];
            let vel = v.point_velocity(at);
            p[0] += m * vel[0];
            p[1] += m * vel[1];
            // Angular momentum about the origin: the mass centre's and the spin's.
            l += m * (at[0] * vel[1] - at[1] * vel[0])
                + v.params().inertia_kgm2[2] * v.state().rate_radps.z;
        }
        (p, l)
    }

    #[test]
    fn a_contact_conserves_momentum_and_pushes_apart() {
        let sim = Sim::from_world(&world::default_world(), StepConfig::SECV_1KHZ).unwrap();
        let mut a = sim.clone();
        let mut b = sim;
        a.place_at(Pose::default()).unwrap();
        b.place_at(Pose {
            x_m: 0.3,
            y_m: 0.5,
            yaw_rad: 1.2,
        })
        .unwrap();
        let mut sims = vec![a, b];
        let (fa, fb) = (Snapshot::of(&sims[0]), Snapshot::of(&sims[1]));
        let (j, at) = contact(&fa, &fb, 1e-3).unwrap();
        let (p0, l0) = momentum(&sims);
        sims[0].push_body([-j[0], -j[1]], at);
        sims[1].push_body(j, at);
        let (p1, l1) = momentum(&sims);
        assert!(j[0].hypot(j[1]) > 1e-3, "impulse {j:?}");
        for k in 0..2 {
            assert!(
                (p1[k] - p0[k]).abs() < 1e-12,
                "linear {k}: {p0:?} -> {p1:?}"
            );
        }
        assert!((l1 - l0).abs() < 1e-12, "angular {l0} -> {l1}");
        // b was pushed away from a, and its footprint's velocity reads as the vehicle's.
        let vb = sims[1].vehicle().point_velocity(at);
        assert!(dot(vb, j) > 0.0);
        let fb = Footprint::of(&Snapshot::of(&sims[1]));
        assert_eq!(fb.velocity_at(at), vb);
    }

    #[test]
    fn boxes_apart_do_not_touch_and_overlapping_ones_do() {
        let sim = Sim::from_world(&world::default_world(), StepConfig::SECV_1KHZ).unwrap();
        let mut b = sim.clone();
        b.place_at(Pose {
            x_m: 0.81,
            y_m: 0.0,
            yaw_rad: 0.0,
        })
        .unwrap();
        let print = |s: &Sim| Footprint::of(&Snapshot::of(s));
        let (fa, fb) = (print(&sim), print(&b));
        assert!(touch(&fa, &fb).is_none(), "0.81 m apart, 0.80 m long");
        let mut c = sim.clone();
        c.place_at(Pose {
            x_m: 0.79,
            y_m: 0.0,
            yaw_rad: 0.0,
        })
        .unwrap();
        let (n, depth, _) = touch(&fa, &print(&c)).unwrap();
        assert!((depth - 0.01).abs() < 1e-9, "depth {depth}");
        assert!(
            (n[0] - 1.0).abs() < 1e-12 && n[1].abs() < 1e-12,
            "normal {n:?}"
        );
    }
}
