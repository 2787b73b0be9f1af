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
use std::sync::atomic::{AtomicBool, AtomicPtr, AtomicU64, AtomicUsize, Ordering};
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
        let heights = !scenario.fleet.is_empty()
            && !scenario.ground.is_flat()
            && crate::ground::ground_of(&scenario.ground, 1.0, 0.1).has_heights();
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
        let contacts = Contacts::new(&sims);
        Ok(Fleet {
            ids,
            events: vec![StepEvents::default(); n],
            sims,
            contacts,
            pool: Pool::new(workers.max(1)),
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
        self.contacts.apply(&mut self.sims, self.dt_s);
        self.pool.run(&mut self.sims, &mut self.events);
        self.tick += 1;
    }

    /// The vehicles' ids, in the fleet's order.
    pub fn ids(&self) -> &[VehicleId] {
        &self.ids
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

    /// Ticks taken since t = 0.
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Ticks the scenario lasts (its vehicles share the scenario's duration).
    pub fn duration_ticks(&self) -> u64 {
        self.sims.first().map_or(0, Sim::duration_ticks)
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

/// A body's footprint seen from above.
#[derive(Debug, Clone, Copy, Default)]
struct Footprint {
    centre: [f64; 2],
    /// Unit vectors of its length and its width.
    ax: [f64; 2],
    ay: [f64; 2],
    half: [f64; 2],
}

impl Footprint {
    fn of(sim: &Sim) -> Footprint {
        let p = sim.vehicle().params();
        let s = sim.vehicle().state();
        let (sy, cy) = s.attitude_rad.z.sin_cos();
        let [len, wid, _] = p.body_size_m;
        let off = p.body_front_x_m - 0.5 * len;
        Footprint {
            centre: [s.position_m.x + cy * off, s.position_m.y + sy * off],
            ax: [cy, sy],
            ay: [-sy, cy],
            half: [0.5 * len, 0.5 * wid],
        }
    }

    fn radius(&self) -> f64 {
        self.half[0].hypot(self.half[1])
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

/// The contact search: footprints hashed into a grid of cells one body across, so that each
/// body is tested against those in its own and the eight cells around. Every buffer is sized
/// when the fleet is built.
struct Contacts {
    prints: Vec<Footprint>,
    cell_m: f64,
    /// Each body's cell and its hash.
    cells: Vec<(i64, i64)>,
    hashes: Vec<u32>,
    /// Counting sort of the bodies by hash: `start[h]..start[h + 1]` in `order`.
    start: Vec<u32>,
    cursor: Vec<u32>,
    order: Vec<u32>,
    mask: u32,
    /// Pairs touching now and at the last tick, sorted.
    pairs: Vec<(u32, u32)>,
    last: Vec<(u32, u32)>,
    onsets: Vec<Collision>,
    total: u64,
    dropped: u64,
}

/// Most pairs tracked as touching at once, per vehicle (beyond it a pair's onset may be
/// reported again).
const PAIRS_PER_VEHICLE: usize = 4;

impl Contacts {
    fn new(sims: &[Sim]) -> Contacts {
        let n = sims.len();
        let radius = sims
            .iter()
            .map(|s| Footprint::of(s).radius())
            .fold(0.0, f64::max);
        let table = (2 * n).next_power_of_two().max(2);
        Contacts {
            prints: vec![Footprint::default(); n],
            cell_m: (2.0 * radius).max(1e-3),
            cells: vec![(0, 0); n],
            hashes: vec![0; n],
            start: vec![0; table + 1],
            cursor: vec![0; table],
            order: vec![0; n],
            mask: (table - 1) as u32,
            pairs: Vec::with_capacity(PAIRS_PER_VEHICLE * n),
            last: Vec::with_capacity(PAIRS_PER_VEHICLE * n),
            onsets: Vec::with_capacity(MAX_COLLISIONS_PER_TICK),
            total: 0,
            dropped: 0,
        }
    }

    fn hash(&self, (cx, cy): (i64, i64)) -> u32 {
        let h = (cx as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
            ^ (cy as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
        ((h >> 32) as u32) & self.mask
    }

    /// Finds the bodies that touch and applies their contact impulses.
    fn apply(&mut self, sims: &mut [Sim], dt_s: f64) {
        std::mem::swap(&mut self.pairs, &mut self.last);
        self.pairs.clear();
        self.onsets.clear();
        if sims.len() < 2 {
            return;
        }
        for (i, s) in sims.iter().enumerate() {
            let f = Footprint::of(s);
            let cell = (
                (f.centre[0] / self.cell_m).floor() as i64,
                (f.centre[1] / self.cell_m).floor() as i64,
            );
            self.prints[i] = f;
            self.cells[i] = cell;
            self.hashes[i] = self.hash(cell);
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
        for i in 0..sims.len() {
            let h = self.hashes[i] as usize;
            self.order[self.cursor[h] as usize] = i as u32;
            self.cursor[h] += 1;
        }
        for a in 0..sims.len() {
            let (cx, cy) = self.cells[a];
            for dx in -1..=1 {
                for dy in -1..=1 {
                    let cell = (cx + dx, cy + dy);
                    let h = self.hash(cell) as usize;
                    let (lo, hi) = (self.start[h] as usize, self.start[h + 1] as usize);
                    for k in lo..hi {
                        let b = self.order[k] as usize;
                        if b <= a || self.cells[b] != cell {
                            continue;
                        }
                        if let Some(hit) = touch(&self.prints[a], &self.prints[b]) {
                            push_impulse(sims, a, b, hit, dt_s);
                            if self.pairs.len() < self.pairs.capacity() {
                                self.pairs.push((a as u32, b as u32));
                            }
                        }
                    }
                }
            }
        }
        self.pairs.sort_unstable();
        // Onsets: pairs touching now that did not at the last tick (both lists sorted).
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

/// Applies the contact force between `a` and `b` over one tick.
fn push_impulse(
    sims: &mut [Sim],
    a: usize,
    b: usize,
    (n, depth, at): ([f64; 2], f64, [f64; 2]),
    dt_s: f64,
) {
    let va = sims[a].vehicle().point_velocity(at);
    let vb = sims[b].vehicle().point_velocity(at);
    // The depth grows as `a` closes on `b` along n.
    let closing = dot([va[0] - vb[0], va[1] - vb[1]], n);
    let force = (CONTACT_STIFFNESS_N_PER_M * depth + CONTACT_DAMPING_NS_PER_M * closing).max(0.0);
    let j = force * dt_s;
    sims[a].push_body([-j * n[0], -j * n[1]], at);
    sims[b].push_body([j * n[0], j * n[1]], at);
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
    stop: AtomicBool,
    sims: AtomicPtr<Sim>,
    events: AtomicPtr<StepEvents>,
    len: AtomicUsize,
}

/// Spins a worker makes for the next tick before it parks.
const SPINS: u32 = 20_000;

/// The range of `len` vehicles worker `k` of `workers` steps.
fn range(k: usize, workers: usize, len: usize) -> std::ops::Range<usize> {
    (k * len / workers)..((k + 1) * len / workers)
}

/// Steps vehicles `r` of the arrays at `sims` and `events`.
///
/// # Safety
///
/// `sims` and `events` point to arrays of at least `r.end` elements that nothing else reads
/// or writes in `r` while this runs.
unsafe fn step_range(sims: *mut Sim, events: *mut StepEvents, r: std::ops::Range<usize>) {
    for i in r {
        // SAFETY: as the function's contract says.
        unsafe {
            *events.add(i) = (*sims.add(i)).step();
        }
    }
}

impl Pool {
    fn new(workers: usize) -> Pool {
        let shared = Arc::new(Shared {
            workers,
            epoch: AtomicU64::new(0),
            remaining: AtomicUsize::new(0),
            stop: AtomicBool::new(false),
            sims: AtomicPtr::new(std::ptr::null_mut()),
            events: AtomicPtr::new(std::ptr::null_mut()),
            len: AtomicUsize::new(0),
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
        Pool {
            shared,
            threads,
            handles,
        }
    }

    fn workers(&self) -> usize {
        self.shared.workers
    }

    fn run(&mut self, sims: &mut [Sim], events: &mut [StepEvents]) {
        let len = sims.len().min(events.len());
        let workers = self.shared.workers;
        if self.handles.len() + 1 < workers {
            // A worker did not start: the calling thread steps every vehicle (the same bits).
            // SAFETY: both slices hold `len` elements and are borrowed mutably here.
            unsafe { step_range(sims.as_mut_ptr(), events.as_mut_ptr(), 0..len) };
            return;
        }
        let sh = &self.shared;
        sh.sims.store(sims.as_mut_ptr(), Ordering::Relaxed);
        sh.events.store(events.as_mut_ptr(), Ordering::Relaxed);
        sh.len.store(len, Ordering::Relaxed);
        sh.remaining.store(workers - 1, Ordering::Relaxed);
        sh.epoch.fetch_add(1, Ordering::Release);
        for t in &self.threads {
            t.unpark();
        }
        // SAFETY: range 0 is this thread's; the workers take the others, disjoint.
        unsafe {
            step_range(
                sims.as_mut_ptr(),
                events.as_mut_ptr(),
                range(0, workers, len),
            )
        };
        let mut spins = 0u32;
        while sh.remaining.load(Ordering::Acquire) != 0 {
            if spins < SPINS {
                std::hint::spin_loop();
                spins += 1;
            } else {
                std::thread::yield_now();
            }
        }
    }
}

fn worker(sh: &Shared, k: usize) {
    let mut seen = 0u64;
    loop {
        let mut spins = 0u32;
        loop {
            if sh.stop.load(Ordering::Acquire) {
                return;
            }
            let e = sh.epoch.load(Ordering::Acquire);
            if e != seen {
                seen = e;
                break;
            }
            if spins < SPINS {
                std::hint::spin_loop();
                spins += 1;
            } else {
                std::thread::park();
            }
        }
        let len = sh.len.load(Ordering::Relaxed);
        let (sims, events) = (
            sh.sims.load(Ordering::Relaxed),
            sh.events.load(Ordering::Relaxed),
        );
        // SAFETY: the caller of `Pool::run` holds both arrays borrowed until `remaining` is
        // zero, and worker k alone steps range k.
        unsafe { step_range(sims, events, range(k, sh.workers, len)) };
        sh.remaining.fetch_sub(1, Ordering::Release);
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
        let hit = touch(&Footprint::of(&sims[0]), &Footprint::of(&sims[1])).unwrap();
        assert!(hit.1 > 0.0);
        let (p0, l0) = momentum(&sims);
        push_impulse(&mut sims, 0, 1, hit, 1e-3);
        let (p1, l1) = momentum(&sims);
        for k in 0..2 {
            assert!(
                (p1[k] - p0[k]).abs() < 1e-12,
                "linear {k}: {p0:?} -> {p1:?}"
            );
        }
        assert!((l1 - l0).abs() < 1e-12, "angular {l0} -> {l1}");
        // b was pushed along the normal, away from a.
        let vb = sims[1].vehicle().point_velocity([0.3, 0.5]);
        assert!(dot(vb, hit.0) > 0.0);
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
        let (fa, fb) = (Footprint::of(&sim), Footprint::of(&b));
        assert!(touch(&fa, &fb).is_none(), "0.81 m apart, 0.80 m long");
        let mut c = sim.clone();
        c.place_at(Pose {
            x_m: 0.79,
            y_m: 0.0,
            yaw_rad: 0.0,
        })
        .unwrap();
        let (n, depth, _) = touch(&fa, &Footprint::of(&c)).unwrap();
        assert!((depth - 0.01).abs() < 1e-9, "depth {depth}");
        assert!(
            (n[0] - 1.0).abs() < 1e-12 && n[1].abs() < 1e-12,
            "normal {n:?}"
        );
    }
}
