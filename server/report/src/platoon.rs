//! A convoy's report: a fleet scenario whose first vehicle is driven (by the built-in driver)
//! and whose others are external, each of these followed by a [`secv_client::platoon::Follower`]
//! of the vehicle ahead of it in the fleet's order. The followers are stepped in process at
//! the shipped controllers' 200 Hz, and their commands go through the daemon's own checks
//! (`check::driver_within`) and arbiter, as a controller's over Zenoh would. The report gives
//! each follower's spacing error and its peak along the column: a column is string stable when
//! the peaks do not grow from one follower to the next.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Context;
use secv_client::control::CONTROL_PERIOD_TICKS;
use secv_client::platoon::{Follower, PlatoonGains};
use secv_schemas::wire::SpeedCmd;

use crate::sim::arbiter::External;
use crate::sim::check::{self, Limits};
use crate::sim::course::footprint_hits;
use crate::sim::driver::DriverCommand;
use crate::sim::fleet::{Fleet, FleetWorld};
use crate::sim::{StepConfig, vehicle_summary};

/// The controller slot the followers command through.
const SLOT: usize = 0;

/// One follower's figures.
#[derive(Debug, Clone, serde::Serialize)]
pub struct FollowerFigures {
    /// Its id.
    pub id: String,
    /// Its predecessor's.
    pub follows: String,
    /// The largest spacing error, m (absolute value).
    pub peak_spacing_error_m: f64,
    /// The largest over the straight start (until the leader reaches the end of the course's
    /// first lane, where the lane change's steering begins, and no vehicle has steered): the
    /// leader's speed ramp passed on.
    pub peak_start_spacing_error_m: f64,
    /// The root mean square of the spacing error, m.
    pub rms_spacing_error_m: f64,
    /// The least bumper-to-bumper distance, m.
    pub min_distance_m: f64,
    /// How far it came along x from its start, m.
    pub distance_driven_m: f64,
    /// Cones of the leader's course it struck.
    pub cones_struck: u32,
}

/// A convoy's figures.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ConvoyFigures {
    /// The scenario.
    pub scenario: String,
    /// Vehicles, the leader included.
    pub vehicles: usize,
    /// Simulated time, s.
    pub duration_s: f64,
    /// The gains the followers ran.
    pub time_gap_s: f64,
    /// See `time_gap_s`.
    pub standstill_m: f64,
    /// See `time_gap_s`.
    pub kp: f64,
    /// See `time_gap_s`.
    pub kd: f64,
    /// Pairs of bodies that started to touch.
    pub collisions: u64,
    /// Cones of the leader's course struck: by the leader, and by its followers together.
    pub leader_cones_struck: u32,
    /// See `leader_cones_struck`.
    pub followers_cones_struck: u32,
    /// Commands the daemon's checks refused.
    pub refused: u64,
    /// Each follower, in column order.
    pub followers: Vec<FollowerFigures>,
    /// Whether the peak spacing error never grows from one follower to the next (by more than
    /// 1 mm, a tolerance for the integration's noise).
    pub string_stable: bool,
    /// The largest ratio of one follower's peak to its predecessor's.
    pub max_peak_ratio: f64,
    /// The same two over the straight start alone.
    pub string_stable_start: bool,
    /// See `string_stable_start`.
    pub max_start_peak_ratio: f64,
}

/// One follower's spacing error over time, (t s, e m).
pub type SpacingSeries = Vec<(f64, f64)>;

/// Spacing errors sampled for the plot, per second.
const PLOT_HZ: f64 = 20.0;

/// Runs the convoy of `world` with `gains` on `workers` threads; returns its figures and, per
/// follower, its spacing error sampled at [`PLOT_HZ`] as (t, e).
pub fn run(
    world: &FleetWorld,
    gains: PlatoonGains,
    workers: usize,
) -> anyhow::Result<(ConvoyFigures, Vec<SpacingSeries>)> {
    run_with_outage(world, gains, workers, None)
}

/// Some vehicles out of reach of their controllers for a while, as a cut link makes them (the
/// multi-host lab's: `ops/hosts.sh`, host 3's link down for 2 s): none of their commands arrive
/// (their watchdogs brake them), and their controllers hear none of their states, so each
/// follower of one sees its predecessor as it was last heard, and its own controller, once its
/// state comes again, answers after the whole gap at once.
#[derive(Debug, Clone, PartialEq)]
pub struct Outage {
    /// The vehicles cut off, by their index in the fleet (not the leader, 0).
    pub vehicles: Vec<usize>,
    /// The first tick without them.
    pub from_tick: u64,
    /// How many ticks.
    pub ticks: u64,
}

impl Outage {
    fn holds(&self, i: usize, tick: u64) -> bool {
        self.vehicles.contains(&i) && tick >= self.from_tick && tick - self.from_tick < self.ticks
    }
}

/// How the followers hear the column, as a network makes them hear it: each answers every
/// `period_ticks` (the shipped controllers' 200 Hz in process; a served fleet's states come at
/// its `--state-hz`, 100 Hz by default, and a follower answers each), from states
/// `delay_ticks` old (the time a state takes to reach its controller and the command to come
/// back, lumped into the states' age).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Hearing {
    /// Ticks between two answers of a follower.
    pub period_ticks: u32,
    /// How old the states a follower answers are, ticks.
    pub delay_ticks: u32,
}

impl Hearing {
    /// In process: the shipped controllers' period, no delay.
    pub const IN_PROCESS: Hearing = Hearing {
        period_ticks: CONTROL_PERIOD_TICKS,
        delay_ticks: 0,
    };
}

/// [`run`], with `outage`'s vehicles out of reach for its while.
pub fn run_with_outage(
    world: &FleetWorld,
    gains: PlatoonGains,
    workers: usize,
    outage: Option<&Outage>,
) -> anyhow::Result<(ConvoyFigures, Vec<SpacingSeries>)> {
    run_heard(world, gains, workers, outage, Hearing::IN_PROCESS)
}

/// [`run_with_outage`], the followers hearing the column as `hearing` says.
pub fn run_heard(
    world: &FleetWorld,
    gains: PlatoonGains,
    workers: usize,
    outage: Option<&Outage>,
    hearing: Hearing,
) -> anyhow::Result<(ConvoyFigures, Vec<SpacingSeries>)> {
    anyhow::ensure!(
        hearing.period_ticks > 0,
        "a follower answers at some period"
    );
    let config = StepConfig::SECV_1KHZ;
    let mut fleet = Fleet::from_world(world, config, workers)?;
    let n = fleet.sims().len();
    anyhow::ensure!(n >= 2, "a convoy has a leader and at least one follower");
    for (i, s) in fleet.sims().iter().enumerate() {
        anyhow::ensure!(
            (i == 0) != s.external_only(),
            "a convoy's first vehicle is driven and the others are external (vehicle {} is not)",
            fleet.ids()[i].as_str()
        );
    }
    let dt = config.dt_s();
    let control_dt = dt * f64::from(hearing.period_ticks);
    let mut followers: Vec<Follower> = fleet.sims()[1..]
        .iter()
        .map(|s| {
            let p = s.vehicle().params();
            Follower::new(
                gains,
                &vehicle_summary(p, s.vehicle().mu(), config.rate_hz),
                p.body_size_m[0],
            )
        })
        .collect();
    let limits: Vec<Limits> = fleet
        .sims()
        .iter()
        .map(|s| Limits::of(s.vehicle().params()))
        .collect();
    let mode = fleet.sims()[0].last_command().mode;
    let mut peak = vec![0.0f64; n - 1];
    let mut sum2 = vec![0.0f64; n - 1];
    let mut samples = 0u64;
    let mut min_distance = vec![f64::INFINITY; n - 1];
    let mut series: Vec<SpacingSeries> = vec![Vec::new(); n - 1];
    let plot_every = (config.rate_hz / PLOT_HZ).round().max(1.0) as u64;
    let mut refused = 0u64;
    // The leader's cones, in the world: the course its followers drive through too (their own
    // courses, laid out from their starts, are not the column's).
    let cones: Vec<[f64; 2]> = {
        let lead = &fleet.sims()[0];
        let frame = lead.driver().frame().unwrap_or_default();
        lead.course()
            .map(|c| c.cones.iter().map(|&k| frame.to_world(k)).collect())
            .unwrap_or_default()
    };
    let mut struck = vec![vec![false; cones.len()]; n - 1];
    // Where the lane change's steering begins: the end of the course's first lane.
    let first_lane_end_x = {
        let lead = &fleet.sims()[0];
        let frame = lead.driver().frame().unwrap_or_default();
        lead.course()
            .and_then(|c| c.lanes.first())
            .map_or(f64::INFINITY, |l| frame.to_world([l.x1_m, l.y_m])[0])
    };
    let mut peak_start = vec![0.0f64; n - 1];
    let ticks = fleet.duration_ticks();
    // What the controllers last heard of each vehicle, and the tick each follower last
    // answered at.
    let mut heard: Vec<_> = fleet.sims().iter().map(|s| s.state_msg()).collect();
    let mut answered: Vec<Option<u64>> = vec![None; n];
    // The states of this tick and the `delay_ticks` before it, oldest first, so that the front
    // is the one heard (with no delay, none: the tick's own are heard). The oldest row's
    // buffer is reused for the newest.
    let delay = hearing.delay_ticks as usize;
    let mut past: std::collections::VecDeque<Vec<_>> = std::collections::VecDeque::new();
    for _ in 0..ticks {
        if delay > 0 {
            let mut row = if past.len() > delay {
                past.pop_front().unwrap_or_default()
            } else {
                Vec::with_capacity(n)
            };
            row.clear();
            row.extend(fleet.sims().iter().map(|s| s.state_msg()));
            past.push_back(row);
        }
        if fleet.tick().is_multiple_of(u64::from(hearing.period_ticks)) {
            let now = fleet.tick();
            // A state is heard when it arrives: a vehicle cut off when its state would have
            // arrived is not heard.
            let cut = |i: usize| outage.is_some_and(|o| o.holds(i, now));
            for (i, s) in fleet.sims().iter().enumerate() {
                if !cut(i) {
                    heard[i] = match past.front() {
                        Some(old) => old[i],
                        None => s.state_msg(),
                    };
                }
            }
            let states = &heard;
            let t = fleet.tick() as f64 * dt;
            for i in 1..n {
                if cut(i) {
                    continue;
                }
                // The time since this follower last answered: the control period, or the
                // whole gap after an outage.
                let since = match answered[i] {
                    Some(at) => dt * (now - at) as f64,
                    None => control_dt,
                };
                answered[i] = Some(now);
                let p = fleet.sims()[i].vehicle().params();
                let pose = [
                    states[i].position_m[0],
                    states[i].position_m[1],
                    states[i].attitude_rad[2],
                ];
                for (k, cone) in cones.iter().enumerate() {
                    let [len, wid, _] = p.body_size_m;
                    if !struck[i - 1][k] && footprint_hits(pose, p.body_front_x_m, len, wid, *cone)
                    {
                        struck[i - 1][k] = true;
                    }
                }
                let c = followers[i - 1].update(&states[i], &states[i - 1], &states[0], since);
                let e = c.spacing_error_m;
                peak[i - 1] = peak[i - 1].max(e.abs());
                if states[0].position_m[0] < first_lane_end_x {
                    peak_start[i - 1] = peak_start[i - 1].max(e.abs());
                }
                sum2[i - 1] += e * e;
                min_distance[i - 1] = min_distance[i - 1].min(c.distance_m);
                if fleet.tick().is_multiple_of(plot_every) {
                    series[i - 1].push((t, e));
                }
                match check::driver_within(
                    SpeedCmd::TargetMps(c.speed_mps),
                    c.steering_wheel_rad,
                    &limits[i],
                ) {
                    Ok((speed, steering_wheel_rad)) => {
                        let cmd = External::Driver(DriverCommand {
                            speed,
                            steering_wheel_rad,
                            mode,
                        });
                        if let Some(sim) = fleet.sim_mut(i) {
                            sim.accept(SLOT, &cmd);
                        }
                    }
                    Err(_) => refused += 1,
                }
            }
            samples += 1;
        }
        fleet.step();
    }
    let ids: Vec<String> = fleet.ids().iter().map(|i| i.as_str().to_string()).collect();
    let figures: Vec<FollowerFigures> = (1..n)
        .map(|i| FollowerFigures {
            id: ids[i].clone(),
            follows: ids[i - 1].clone(),
            peak_spacing_error_m: peak[i - 1],
            peak_start_spacing_error_m: peak_start[i - 1],
            rms_spacing_error_m: (sum2[i - 1] / samples.max(1) as f64).sqrt(),
            min_distance_m: min_distance[i - 1],
            distance_driven_m: fleet.sims()[i].vehicle().state().position_m.x
                - world_start_x(&fleet, i),
            cones_struck: struck[i - 1].iter().filter(|&&b| b).count() as u32,
        })
        .collect();
    let stability = |peak: fn(&FollowerFigures) -> f64| {
        let mut max_ratio: f64 = 0.0;
        let mut stable = true;
        for w in figures.windows(2) {
            let (a, b) = (peak(&w[0]), peak(&w[1]));
            max_ratio = max_ratio.max(b / a.max(1e-9));
            stable &= b <= a + 1e-3;
        }
        (stable, max_ratio)
    };
    let (stable, max_ratio) = stability(|f| f.peak_spacing_error_m);
    let (stable_start, max_start_ratio) = stability(|f| f.peak_start_spacing_error_m);
    Ok((
        ConvoyFigures {
            scenario: world.world.scenario_name.clone(),
            vehicles: n,
            duration_s: ticks as f64 * dt,
            time_gap_s: gains.time_gap_s,
            standstill_m: gains.standstill_m,
            kp: gains.kp,
            kd: gains.kd,
            collisions: fleet.collisions_total(),
            leader_cones_struck: fleet.sims()[0].cones_struck(),
            followers_cones_struck: figures.iter().map(|f| f.cones_struck).sum(),
            refused,
            followers: figures,
            string_stable: stable,
            max_peak_ratio: max_ratio,
            string_stable_start: stable_start,
            max_start_peak_ratio: max_start_ratio,
        },
        series,
    ))
}

/// Where vehicle `i` started along x (its driver's frame, or the origin).
fn world_start_x(fleet: &Fleet, i: usize) -> f64 {
    fleet.sims()[i].driver().frame().map_or(0.0, |f| f.x_m)
}

/// The report's Markdown.
pub fn markdown(f: &ConvoyFigures, plot: Option<&str>) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Convoy: {}\n", f.scenario);
    let _ = writeln!(
        s,
        "{} SECVs: the leader on the built-in driver, {} followers under external control, each \
         followed by the CACC platoon controller of `secv_client::platoon` (constant time gap \
         h = {} s, standstill r = {} m, k_p = {}, k_d = {}) at 200 Hz, its commands checked and \
         arbitrated as a network controller's are. {:.1} s simulated.\n",
        f.vehicles,
        f.vehicles - 1,
        f.time_gap_s,
        f.standstill_m,
        f.kp,
        f.kd,
        f.duration_s
    );
    let _ = writeln!(
        s,
        "- Collisions between bodies: **{}**; cones of the course struck: {} by the leader, {} \
         by its followers; commands refused: {}.",
        f.collisions, f.leader_cones_struck, f.followers_cones_struck, f.refused
    );
    let yes = |b: bool| if b { "yes" } else { "no" };
    let _ = writeln!(
        s,
        "- String stability, read as: the peak spacing error never grows from one follower to \
         the next (within 1 mm). On the straight start, where the only disturbance is the \
         leader's speed ramp passed down the column: **{}** (the largest ratio of a follower's \
         peak to its predecessor's {:.3}). Over the whole run, the lane change and the stop \
         included: **{}** (largest ratio {:.3}); in the lane change every follower's own \
         steering disturbs its own spacing, besides what its predecessor passes on.\n",
        yes(f.string_stable_start),
        f.max_start_peak_ratio,
        yes(f.string_stable),
        f.max_peak_ratio
    );
    let _ = writeln!(
        s,
        "| follower | follows | peak \\|e\\|, start (mm) | peak \\|e\\| (mm) | rms e (mm) | least gap (mm) | driven (m) | cones |"
    );
    let _ = writeln!(s, "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |");
    for x in &f.followers {
        let _ = writeln!(
            s,
            "| {} | {} | {:.1} | {:.1} | {:.1} | {:.0} | {:.2} | {} |",
            x.id,
            x.follows,
            1e3 * x.peak_start_spacing_error_m,
            1e3 * x.peak_spacing_error_m,
            1e3 * x.rms_spacing_error_m,
            1e3 * x.min_distance_m,
            x.distance_driven_m,
            x.cones_struck
        );
    }
    if let Some(p) = plot {
        let _ = writeln!(s, "\n![spacing errors]({p})");
    }
    s
}

/// Runs the convoy and writes `out/report.md`, `out/metrics.json` and (with plots) the
/// spacing errors' chart.
pub fn write(world: &FleetWorld, out: &Path, workers: usize) -> anyhow::Result<ConvoyFigures> {
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create", out.display()))?;
    let (figures, series) = run(world, PlatoonGains::default(), workers)?;
    #[cfg(feature = "plots")]
    let plot = {
        // The first and last three followers, and every tenth between (a legend of eight).
        let n = series.len();
        let mut pick: Vec<usize> = (0..n).filter(|&i| i < 3 || i + 3 >= n).collect();
        pick.extend((10..n.saturating_sub(3)).step_by(10));
        pick.sort_unstable();
        pick.dedup();
        pick.truncate(8);
        let labels: Vec<String> = pick
            .iter()
            .map(|&i| figures.followers[i].id.clone())
            .collect();
        let lines: Vec<crate::plot::Series> = pick
            .iter()
            .zip(&labels)
            .enumerate()
            .map(|(k, (&i, label))| crate::plot::Series {
                label,
                points: series[i].clone(),
                color: crate::plot::PALETTE[k % crate::plot::PALETTE.len()],
                dots: false,
            })
            .collect();
        crate::plot::line_chart(
            &out.join("spacing_error.png"),
            "Spacing error along the column",
            "t (s)",
            "e = d - (r + h v) (m)",
            &lines,
        )?;
        Some("spacing_error.png")
    };
    #[cfg(not(feature = "plots"))]
    let plot = {
        let _ = &series;
        None
    };
    let md = markdown(&figures, plot);
    let file = out.join("report.md");
    std::fs::write(&file, md).with_context(|| format!("{}: cannot write", file.display()))?;
    let file = out.join("metrics.json");
    std::fs::write(&file, serde_json::to_string_pretty(&figures)?)
        .with_context(|| format!("{}: cannot write", file.display()))?;
    Ok(figures)
}
