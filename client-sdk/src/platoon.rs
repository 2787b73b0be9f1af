//! A platoon follower: cooperative adaptive cruise control with a constant time-gap spacing
//! policy along the longitudinal axis, and a follower of the leader's trail along the lateral
//! one. It reads its own state, its predecessor's and the leader's (over Zenoh, their
//! `secv/<id>/state`) and answers with a driver command: a target speed and a steering-wheel
//! angle. Nothing here touches the network: the same follower is stepped offline and online.
//!
//! # Longitudinal: CACC as Ploeg et al. write it
//!
//! The spacing policy asks for `d_r = r + h·v` between the predecessor's rear and the
//! follower's front (standstill distance `r`, time gap `h`), measured along the leader's trail
//! (below) that both drive: in a lane change the straight line between two vehicles is a
//! chord, shorter than the road between them. With the spacing error
//! `e = d − d_r` and its rate `ė = v_{i−1} − v − h·a`, the controller's state `u` (the desired
//! acceleration) follows `h·u̇ = −u + k_p·e + k_d·ė + u_{i−1}` (J. Ploeg, B. Scheepers, E. van
//! Nunen, N. van de Wouw, H. Nijmeijer, "Design and experimental evaluation of cooperative
//! adaptive cruise control", IEEE ITSC 2011, eq. 6-8). The feed-forward `u_{i−1}` is the
//! predecessor's measured longitudinal acceleration (its state's `accel_mps2[0]`): the state
//! message is all a vehicle publishes, not its controller's input. The SECV's powertrain takes
//! a speed, so the follower integrates `u` into the target speed it sends. String stability
//! of this loop holds for `h` above a bound set by the vehicle's driveline lag (Ploeg et al.
//! find `h ≥ 0.25 s` for a lag of 0.1 s with these gains' ratio); the report measures it.
//!
//! # Lateral: the leader's trail
//!
//! The follower keeps the points the platoon's leader passed (one every [`TRAIL_STEP_M`], the
//! last [`TRAIL_POINTS`]: 200 m) and steers by pure pursuit at a point of that trail `preview`
//! ahead of itself: the curvature `2·y/ℓ²` to it (`y` across, `ℓ` the distance), turned into a
//! steering-wheel angle by the steering layout's lever (`VehicleSummary`). It follows the
//! leader's trail, not its predecessor's: pure pursuit cuts a corner by a little, and a column
//! in which each follows the one ahead cuts it by more at every vehicle (a column of 100 on the
//! 2 km/h double lane change, each on its predecessor's trail, struck 645 cones from the 13th
//! follower on; see the convoy's report).

use secv_schemas::wire::{StateMsg, VehicleSummary};

/// Spacing between the trail's points, m.
pub const TRAIL_STEP_M: f64 = 0.02;
/// Points the trail keeps (200 m at [`TRAIL_STEP_M`]: a column of 100 SECVs at 2 km/h is
/// 142 m long).
pub const TRAIL_POINTS: usize = 10_000;
/// Trail points searched behind and ahead of the last nearest one (2 m ahead: a follower at
/// 5 m/s moves 2.5 cm between two looks at 200 Hz).
const SEARCH_BACK: usize = 10;
const SEARCH_AHEAD: usize = 100;
/// How old a state may be before the follower stops trusting what it says of motion, s: the
/// daemon's default command watchdog (`secv_sim::DEFAULT_WATCHDOG_S`, 0.1 s; a test of
/// secv-server holds the two equal). A vehicle whose controller has not reached it for that
/// long is braked by its watchdog, so a predecessor last heard longer ago than that may have
/// stopped since, and a follower that has not answered for that long has itself been braked.
pub const STALE_AFTER_S: f64 = 0.1;

/// The follower's gains and policy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlatoonGains {
    /// Standstill distance `r`, bumper to bumper, m.
    pub standstill_m: f64,
    /// Time gap `h`, s.
    pub time_gap_s: f64,
    /// Gain on the spacing error, 1/s².
    pub kp: f64,
    /// Gain on its rate, 1/s.
    pub kd: f64,
    /// Pure pursuit's preview: the least distance, m, and the time at speed, s.
    pub preview_min_m: f64,
    /// See `preview_min_m`.
    pub preview_time_s: f64,
    /// The highest speed it asks for, m/s.
    pub max_speed_mps: f64,
}

impl Default for PlatoonGains {
    /// Ploeg et al.'s gains (`k_p = 0.2`, `k_d = 0.7`) and a time gap of 0.6 s; a standstill
    /// distance of 0.3 m (the SECV is a 1:6 model: 1.8 m at full size) and the built-in
    /// driver's preview (0.5 m, 1 s).
    fn default() -> Self {
        PlatoonGains {
            standstill_m: 0.3,
            time_gap_s: 0.6,
            kp: 0.2,
            kd: 0.7,
            preview_min_m: 0.5,
            preview_time_s: 1.0,
            max_speed_mps: 5.0,
        }
    }
}

/// What the follower asks for, and what it measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlatoonCommand {
    /// Target speed, m/s.
    pub speed_mps: f64,
    /// Steering-wheel angle, rad.
    pub steering_wheel_rad: f64,
    /// Bumper-to-bumper distance to the predecessor, m.
    pub distance_m: f64,
    /// The spacing error `d − d_r`, m (negative: too close).
    pub spacing_error_m: f64,
}

/// One follower of a platoon.
#[derive(Debug, Clone)]
pub struct Follower {
    gains: PlatoonGains,
    body_length_m: f64,
    gear_ratio: f64,
    lever_m: f64,
    u_mps2: f64,
    target_mps: f64,
    trail: Vec<[f64; 2]>,
    /// The arc length along the trail at each of its points, m.
    arc: Vec<f64>,
    /// Index of the newest point in `trail` (a ring once full).
    head: usize,
    /// Points pushed since the start, and the number of the one nearest the follower at the
    /// last look (the search starts there).
    pushed: u64,
    nearest: u64,
    /// The same for the predecessor.
    nearest_pred: u64,
    started: bool,
}

impl Follower {
    /// A follower of a vehicle of `summary`, steering in the front-two-axle layout (the
    /// convoy's), its body `body_length_m` long.
    pub fn new(gains: PlatoonGains, summary: &VehicleSummary, body_length_m: f64) -> Self {
        // The layout of front-two-axle steering: axles 1 and 2 steer about the middle of 3
        // and 4 (`SteeringGeometry::layout`), the lever the farthest steered axle's.
        let centre = 0.5 * (summary.axle_x_m[2] + summary.axle_x_m[3]);
        let lever = (summary.axle_x_m[0] - centre)
            .abs()
            .max((summary.axle_x_m[1] - centre).abs())
            .max(1e-3);
        Follower {
            gains,
            body_length_m,
            gear_ratio: summary.steering_gear_ratio,
            lever_m: lever,
            u_mps2: 0.0,
            target_mps: 0.0,
            trail: Vec::with_capacity(TRAIL_POINTS),
            arc: Vec::with_capacity(TRAIL_POINTS),
            head: 0,
            pushed: 0,
            nearest: 0,
            nearest_pred: 0,
            started: false,
        }
    }

    /// The gains.
    pub fn gains(&self) -> &PlatoonGains {
        &self.gains
    }

    fn push_trail(&mut self, p: [f64; 2]) {
        let arc = match self.trail.get(self.head) {
            Some(q) => self.arc[self.head] + (p[0] - q[0]).hypot(p[1] - q[1]),
            None => 0.0,
        };
        self.pushed += 1;
        if self.trail.len() < TRAIL_POINTS {
            self.trail.push(p);
            self.arc.push(arc);
            self.head = self.trail.len() - 1;
        } else {
            self.head = (self.head + 1) % TRAIL_POINTS;
            self.trail[self.head] = p;
            self.arc[self.head] = arc;
        }
    }

    /// The ring's index of the trail's `k`-th point, oldest first.
    fn ring(&self, k: usize) -> usize {
        (self.head + 1 + k) % self.trail.len()
    }

    /// The trail's points, oldest first.
    fn trail_at(&self, k: usize) -> [f64; 2] {
        self.trail[self.ring(k)]
    }

    /// The trail's point nearest `p` (as its number since the start), searched from the one
    /// numbered `hint` onward, and the arc length along the trail where `p` projects.
    fn locate(&self, p: [f64; 2], hint: u64) -> (u64, f64) {
        let n = self.trail.len();
        let oldest = self.pushed - n as u64;
        let from = (hint.max(oldest) - oldest) as usize;
        let mut nearest = from.min(n - 1);
        let mut best = f64::INFINITY;
        for k in from.saturating_sub(SEARCH_BACK)..(from + SEARCH_AHEAD).min(n) {
            let q = self.trail_at(k);
            let d2 = (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2);
            if d2 < best {
                best = d2;
                nearest = k;
            }
        }
        // Along the trail's direction there, from the nearest point.
        let (a, b) = if nearest + 1 < n {
            (nearest, nearest + 1)
        } else {
            (nearest.saturating_sub(1), nearest)
        };
        let (qa, qb) = (self.trail_at(a), self.trail_at(b));
        let (tx, ty) = (qb[0] - qa[0], qb[1] - qa[1]);
        let len = tx.hypot(ty).max(1e-9);
        let q = self.trail_at(nearest);
        let along = ((p[0] - q[0]) * tx + (p[1] - q[1]) * ty) / len;
        (
            oldest + nearest as u64,
            self.arc[self.ring(nearest)] + along,
        )
    }

    /// The command for `own` behind `pred` in the platoon of `leader` (the predecessor itself
    /// for the first follower), `dt_s` after the last.
    pub fn update(
        &mut self,
        own: &StateMsg,
        pred: &StateMsg,
        leader: &StateMsg,
        dt_s: f64,
    ) -> PlatoonCommand {
        let g = self.gains;
        let p = [pred.position_m[0], pred.position_m[1]];
        let lead = [leader.position_m[0], leader.position_m[1]];
        if !self.started {
            // The trail starts at the follower and runs straight to the leader.
            let o = [own.position_m[0], own.position_m[1]];
            let d = (lead[0] - o[0]).hypot(lead[1] - o[1]);
            let n = ((d / TRAIL_STEP_M) as usize).min(TRAIL_POINTS - 1);
            for k in 0..=n {
                let f = k as f64 / n.max(1) as f64;
                self.push_trail([o[0] + f * (lead[0] - o[0]), o[1] + f * (lead[1] - o[1])]);
            }
            // The predecessor lies on that line, as far along it as it is from the follower.
            let to_pred = (p[0] - o[0]).hypot(p[1] - o[1]);
            self.nearest_pred = ((to_pred / d.max(1e-9)) * n as f64) as u64;
            self.started = true;
        }
        let last = self.trail[self.head];
        if (lead[0] - last[0]).hypot(lead[1] - last[1]) >= TRAIL_STEP_M {
            self.push_trail(lead);
        }
        let v = own.velocity_mps[0];
        // A predecessor not heard for longer than a watchdog's time (a cut link) is taken as
        // standing where it was last heard: moving on as it last moved would run the follower
        // into it if its watchdog has stopped it meanwhile.
        let pred_age_s = own.sim_time_ns.saturating_sub(pred.sim_time_ns) as f64 * 1e-9;
        let (v_pred, a_pred) = if pred_age_s > STALE_AFTER_S {
            (0.0, 0.0)
        } else {
            (pred.velocity_mps[0], pred.accel_mps2[0])
        };
        let a = own.accel_mps2[0];
        // The gap along the trail (the road both drive), not across a lane change's chord.
        let (own_at, own_s) = self.locate([own.position_m[0], own.position_m[1]], self.nearest);
        let (pred_at, pred_s) = self.locate(p, self.nearest_pred);
        self.nearest = own_at;
        self.nearest_pred = pred_at;
        let distance = pred_s - own_s - self.body_length_m;
        let e = distance - (g.standstill_m + g.time_gap_s * v);
        let e_rate = v_pred - v - g.time_gap_s * a;
        if dt_s > STALE_AFTER_S {
            // Not answered for longer than a watchdog's time (its own state did not come: a
            // cut link): its watchdog has braked it, and integrating the whole gap in one step
            // would wind the controller up (the spacing error that grew meanwhile, times the
            // gap, twice over). It starts again from what it measures, as at a bumpless
            // transfer.
            self.u_mps2 = 0.0;
            self.target_mps = v.clamp(0.0, g.max_speed_mps);
        } else {
            let u_dot = (-self.u_mps2 + g.kp * e + g.kd * e_rate + a_pred) / g.time_gap_s;
            self.u_mps2 += u_dot * dt_s;
            self.target_mps = (self.target_mps + self.u_mps2 * dt_s).clamp(0.0, g.max_speed_mps);
        }
        // Too close at a standstill: no creeping on.
        if distance < 0.5 * g.standstill_m && v_pred < 0.05 {
            self.target_mps = 0.0;
            self.u_mps2 = self.u_mps2.min(0.0);
        }
        PlatoonCommand {
            speed_mps: self.target_mps,
            steering_wheel_rad: self.steer(own),
            distance_m: distance,
            spacing_error_m: e,
        }
    }

    /// Pure pursuit on the trail.
    fn steer(&self, own: &StateMsg) -> f64 {
        let g = self.gains;
        let (x, y, yaw) = (own.position_m[0], own.position_m[1], own.attitude_rad[2]);
        let preview = (g.preview_time_s * own.velocity_mps[0].abs()).max(g.preview_min_m);
        // From the trail's point nearest the follower (located by `update`), the first one
        // `preview` from it.
        let n = self.trail.len();
        let oldest = self.pushed - n as u64;
        let nearest = (self.nearest.max(oldest) - oldest) as usize;
        let mut target = self.trail_at(n - 1);
        for k in nearest..n {
            let q = self.trail_at(k);
            if (q[0] - x).hypot(q[1] - y) >= preview {
                target = q;
                break;
            }
        }
        let (dx, dy) = (target[0] - x, target[1] - y);
        let (s, c) = yaw.sin_cos();
        let lx = c * dx + s * dy;
        let ly = -s * dx + c * dy;
        let d2 = (lx * lx + ly * ly).max(1e-6);
        let curvature = 2.0 * ly / d2;
        self.gear_ratio * (curvature * self.lever_m).atan()
    }
}

/// A platoon to run over Zenoh: a leader (driven by the daemon's built-in driver) and its
/// followers in column order, each commanded by a [`Follower`] under the controller name
/// `platoon-<id>`.
#[derive(Debug, Clone)]
pub struct PlatoonRun {
    /// The daemon's endpoint.
    pub connect: String,
    /// A Zenoh configuration file (the shipped `peer-*.json5` of each follower's user).
    pub zenoh_config: Option<std::path::PathBuf>,
    /// The leader's id.
    pub leader: String,
    /// The followers' ids, front to back.
    pub followers: Vec<String>,
    /// The followers' gains.
    pub gains: PlatoonGains,
    /// Stop once the leader's state reaches this tick (`None`: when states stop coming).
    pub until_tick: Option<u64>,
    /// How long to wait for the daemon, and for a state, before giving up.
    pub timeout: std::time::Duration,
}

/// What a platoon's run measured, per follower.
#[derive(Debug, Clone, Default)]
pub struct PlatoonResult {
    /// The largest spacing error, m.
    pub peak_spacing_error_m: Vec<f64>,
    /// The least bumper-to-bumper distance, m.
    pub min_distance_m: Vec<f64>,
    /// How far each came along x, m.
    pub driven_m: Vec<f64>,
    /// Commands sent, over every follower.
    pub commands: u64,
    /// The leader's last tick seen.
    pub last_tick: u64,
}

/// Runs the platoon in real time: every follower answers each new state of its own at the
/// daemon's state rate with a driver command, from the latest states of itself, its
/// predecessor and the leader (all subscribed on one session).
pub fn run_platoon(run: &PlatoonRun) -> crate::Result<PlatoonResult> {
    use std::sync::{Arc, Mutex};
    use std::time::Instant;

    use secv_schemas::keys::VehicleId;
    use secv_schemas::vehicle::VehicleFile;
    use secv_schemas::wire::{self, SpeedCmd, WireSteeringMode};
    use zenoh::Wait;

    let config = |name: &str| {
        let mut c = crate::Config::new(name);
        c.connect = run.connect.clone();
        c.zenoh_config = run.zenoh_config.clone();
        c
    };
    let mut vehicles = Vec::new();
    let mut followers = Vec::new();
    for id in &run.followers {
        let v = crate::Vehicle::connect(&config(&format!("platoon-{id}")), id)?;
        v.wait_for_server(run.timeout)?;
        let params = v.params()?;
        let file = VehicleFile::parse(std::path::Path::new("vehicle.toml"), &params.vehicle_toml)
            .map_err(|e| crate::Error::Refused(format!("{id}'s vehicle file: {e}")))?;
        followers.push(Follower::new(
            run.gains,
            &params.summary,
            file.body.length_mm / 1000.0,
        ));
        vehicles.push(v);
    }
    // Every vehicle's latest state: the leader first, then the followers.
    let ids: Vec<&String> = std::iter::once(&run.leader).chain(&run.followers).collect();
    let latest: Arc<Mutex<Vec<Option<StateMsg>>>> = Arc::new(Mutex::new(vec![None; ids.len()]));
    let watch = zenoh::open(config("platoon-watch").zenoh()?)
        .wait()
        .map_err(crate::zerr)?;
    let mut subs = Vec::new();
    for (k, id) in ids.iter().enumerate() {
        let latest = latest.clone();
        let key = VehicleId::new(id)?.state();
        subs.push(
            watch
                .declare_subscriber(key)
                .callback(move |sample| {
                    if let Ok(m) = wire::decode::<StateMsg>(&sample.payload().to_bytes()) {
                        let mut l = latest.lock().unwrap_or_else(|p| p.into_inner());
                        l[k] = Some(m);
                    }
                })
                .wait()
                .map_err(crate::zerr)?,
        );
    }
    let n = run.followers.len();
    let mut out = PlatoonResult {
        peak_spacing_error_m: vec![0.0; n],
        min_distance_m: vec![f64::INFINITY; n],
        driven_m: vec![0.0; n],
        ..PlatoonResult::default()
    };
    let mut answered: Vec<Option<u64>> = vec![None; n];
    let mut start_x: Vec<Option<f64>> = vec![None; n];
    let mut last_new = Instant::now();
    loop {
        let states = latest.lock().unwrap_or_else(|p| p.into_inner()).clone();
        let Some(leader) = states[0] else {
            if last_new.elapsed() > run.timeout {
                return Err(crate::Error::Timeout("the leader's state"));
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
            continue;
        };
        out.last_tick = leader.tick;
        if run.until_tick.is_some_and(|t| leader.tick >= t) {
            break;
        }
        let mut any = false;
        for i in 0..n {
            let (Some(own), Some(pred)) = (states[i + 1], states[i]) else {
                continue;
            };
            let dt = match answered[i] {
                Some(t) if own.tick <= t => continue,
                Some(t) => (own.tick - t) as f64 * 1e-3,
                None => 1e-3,
            };
            answered[i] = Some(own.tick);
            any = true;
            let c = followers[i].update(&own, &pred, &leader, dt);
            out.peak_spacing_error_m[i] = out.peak_spacing_error_m[i].max(c.spacing_error_m.abs());
            out.min_distance_m[i] = out.min_distance_m[i].min(c.distance_m);
            let x0 = *start_x[i].get_or_insert(own.position_m[0]);
            out.driven_m[i] = own.position_m[0] - x0;
            vehicles[i].send_driver(
                SpeedCmd::TargetMps(c.speed_mps),
                c.steering_wheel_rad,
                WireSteeringMode::FrontTwoAxle,
                None,
            )?;
            out.commands += 1;
        }
        if any {
            last_new = Instant::now();
        } else if last_new.elapsed() > run.timeout {
            break;
        } else {
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
    }
    drop(subs);
    for v in vehicles {
        v.close()?;
    }
    Ok(out)
}
