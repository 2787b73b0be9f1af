//! The Rerun recording of a run.
//!
//! # What is logged where
//!
//! | entity | what | rate |
//! | --- | --- | --- |
//! | `world` | view coordinates (right-handed, z up) | static |
//! | `world/road`, `world/ground`, `world/course/cones`, `world/course/lanes`, `world/course/reference_path` | the road (its outline on a ground), the ground as a mesh coloured by friction, the manoeuvre's cones, the lane edges and the path the driver follows | at the start, and again when a scenario is loaded |
//! | `world/vehicle` | the body's pose (position, roll-pitch-yaw as a quaternion) | 100 Hz |
//! | `world/vehicle/body` | a box of the vehicle's length, width and height | with the world |
//! | `world/vehicle/wheel_<w>` | each wheel's pose on the body: travel, steer and spin | 100 Hz |
//! | `world/vehicle/wheel_<w>/tire`, `.../spoke` | a cylinder of the tire's radius and width, and a bar across it that shows it turn | with the world |
//! | `world/vehicle/tire_forces` | the eight horizontal tire forces as arrows at the contact patches, 5 mm per N | 100 Hz |
//! | `world/trajectory/<k>` | the path driven, a line strip that grows at 10 Hz; a new strip every 10 s | 10 Hz |
//! | `signals/speed_kmh`, `signals/yaw_rate_degps`, `signals/lateral_accel_mps2`, `signals/roll_deg`, `signals/pitch_deg` | body signals | 1 kHz |
//! | `wheels/steer_deg`, `wheels/current_a`, `wheels/torque_nm`, `wheels/slip_ratio`, `wheels/slip_angle_deg`, `wheels/load_n` | one series per wheel (1l … 4r) | 1 kHz |
//! | `loop/lateness_us`, `loop/overruns` | the tick's start lateness and the overruns so far | 1 kHz |
//! | `events` | watchdog, rejected commands, cone strikes, controller joins and leaves, scenario start and end | as they happen |
//! | `sensors/imu/{gyro_z_degps,accel_x_mps2,accel_y_mps2,mag_heading_deg}`, `sensors/gps/speed_kmh`, `sensors/encoders/speed_kmh` (mean wheel speed × tire radius), `sensors/steer_pots/steer_deg`, `sensors/currents/current_a`, `world/gps_fixes` | what the sensors measured, at the instant each measurement describes, in the truth's units (a scenario with `[sensors]`; a tab each beside the truth) | each sensor's rate |
//!
//! Two timelines: `tick` (sequence) and `sim_time` (duration).
//!
//! # Decimation policy
//!
//! By default every scalar of every tick is kept: they are gathered into columns of
//! [`BATCH_TICKS`] ticks and sent as one chunk per entity (`send_columns`), which costs little per
//! sample. The 3D scene is posed every [`POSE_EVERY_TICKS`] ticks (100 Hz, more than a screen
//! shows), its poses gathered the same way, [`BATCH_TICKS`] poses per chunk, and the trajectory
//! gains a point every [`TRAIL_EVERY_TICKS`] (10 Hz: 3 mm apart at 1 km/h). So a file's size is
//! set by what was simulated, not by how fast the machine ran it. With a live viewer
//! (`--rerun-connect`) the chunks are [`LIVE_CHUNK_S`] of simulated time long instead, so that
//! the viewer follows within that.
//!
//! `--record-hz HZ` ([`RrdOptions::record_hz`]) keeps the signals of every `rate/HZ`-th tick
//! only (a sample, not a mean: the value a viewer shows at that tick is the simulation's), and
//! poses the scene at the lower of 100 Hz and `HZ`, the trajectory at the lower of 10 Hz and
//! `HZ`. Events are kept as they happen, and the CSV and the tape keep every tick whatever the
//! rate: they are what a replay is checked against.

use anyhow::{Context, anyhow};
use rerun::blueprint::components::PlayState;
use rerun::blueprint::{
    Blueprint, Horizontal, Spatial3DView, Tabs, TextLogView, TimePanel, TimeSeriesView, Vertical,
};
use rerun::log::ChunkBatcherConfig;
use rerun::sink::{FileSink, FileSinkOptions, GrpcSink, LogSink};
use rerun::{
    Arrows3D, Boxes3D, Color, Cylinders3D, FillMode, LineStrips3D, Points3D, Quaternion, Radius,
    RecordingStream, RecordingStreamBuilder, RotationAxisAngle, Scalars, SeriesLines, TextLog,
    TimeColumn, Transform3D, ViewCoordinates,
};
use secv_schemas::vehicle::{WHEEL_NAMES, WHEELS};
use secv_schemas::wire::{EventKind, EventMsg};

use super::Recorded;
pub use super::RrdOptions;
use super::world::extent;
pub use super::world::{GroundMesh, World};

/// Ticks of scalars gathered per chunk.
pub const BATCH_TICKS: usize = 500;
/// Longest a chunk gathers for a live viewer, simulated s.
pub const LIVE_CHUNK_S: f64 = 0.1;
/// Ticks between poses of the 3D scene.
pub const POSE_EVERY_TICKS: u64 = 10;
/// Ticks between points of the trajectory.
pub const TRAIL_EVERY_TICKS: u64 = 100;
/// Points per trajectory strip before a new one starts.
const TRAIL_POINTS: usize = 100;
/// Length of a force arrow per newton, m.
const ARROW_M_PER_N: f64 = 0.005;

/// The scalar series of the body, in the order [`Batch::body`] holds them.
pub const BODY_SERIES: [&str; 5] = [
    "signals/speed_kmh",
    "signals/yaw_rate_degps",
    "signals/lateral_accel_mps2",
    "signals/roll_deg",
    "signals/pitch_deg",
];
/// The per-wheel series, in the order [`Batch::wheels`] holds them.
pub const WHEEL_SERIES: [&str; 6] = [
    "wheels/steer_deg",
    "wheels/current_a",
    "wheels/torque_nm",
    "wheels/slip_ratio",
    "wheels/slip_angle_deg",
    "wheels/load_n",
];
/// The loop's series.
pub const LOOP_SERIES: [&str; 2] = ["loop/lateness_us", "loop/overruns"];

/// Scalars of up to [`BATCH_TICKS`] ticks, column by column.
#[derive(Debug, Default)]
struct Batch {
    ticks: Vec<i64>,
    times_s: Vec<f64>,
    body: [Vec<f64>; BODY_SERIES.len()],
    /// Eight values per tick.
    wheels: [Vec<f64>; WHEEL_SERIES.len()],
    looped: [Vec<f64>; LOOP_SERIES.len()],
    /// The scene's poses, at their own ticks and sent on their own (they fill more slowly).
    poses: Poses,
}

impl Batch {
    fn clear(&mut self) {
        self.ticks.clear();
        self.times_s.clear();
        self.body.iter_mut().for_each(Vec::clear);
        self.wheels.iter_mut().for_each(Vec::clear);
        self.looped.iter_mut().for_each(Vec::clear);
    }
}

/// The 3D scene's poses since the last chunk, column by column: sent like the scalars, one
/// chunk per entity, rather than one row per log call.
#[derive(Debug, Default)]
struct Poses {
    ticks: Vec<i64>,
    times_s: Vec<f64>,
    body_at: Vec<[f32; 3]>,
    body_q: Vec<Quaternion>,
    wheel_at: [Vec<[f32; 3]>; WHEELS],
    wheel_q: [Vec<Quaternion>; WHEELS],
    /// Eight arrows per pose.
    arrow_from: Vec<[f32; 3]>,
    arrow: Vec<[f32; 3]>,
}

impl Poses {
    fn clear(&mut self) {
        self.ticks.clear();
        self.times_s.clear();
        self.body_at.clear();
        self.body_q.clear();
        self.wheel_at.iter_mut().for_each(Vec::clear);
        self.wheel_q.iter_mut().for_each(Vec::clear);
        self.arrow_from.clear();
        self.arrow.clear();
    }
}

/// A live Rerun recording.
pub struct RrdLog {
    rec: RecordingStream,
    world: World,
    batch: Batch,
    spin_rad: [f64; WHEELS],
    /// The recording's last tick; a scenario loaded or reset starts again at tick 0, and its
    /// ticks are shifted by `offset` to follow on, so the timelines never run backwards.
    last_tick: Option<u64>,
    offset: u64,
    trail: Vec<[f32; 3]>,
    trail_strip: u32,
    /// Ticks between the signals kept, the poses, the trajectory's points.
    signal_every: u64,
    pose_every: u64,
    trail_every: u64,
    /// Rows of signals, and of poses, per chunk.
    signal_rows: usize,
    pose_rows: usize,
}

fn rerr(e: impl std::fmt::Display) -> anyhow::Error {
    anyhow!("rerun: {e}")
}

impl RrdLog {
    /// Opens the sinks, sends the blueprint and logs the world.
    pub fn create(o: &RrdOptions, world: &World) -> anyhow::Result<Self> {
        let rate_hz = 1.0 / world.dt_s;
        let signal_every = match o.record_hz {
            None => 1,
            Some(hz) if hz.is_finite() && hz > 0.0 && hz <= rate_hz => {
                (rate_hz / hz).round().max(1.0) as u64
            }
            Some(hz) => {
                return Err(anyhow!(
                    "--record-hz {hz}: must lie in (0, {rate_hz}], the tick rate"
                ));
            }
        };
        let pose_every = POSE_EVERY_TICKS.max(signal_every);
        let live_ticks = (LIVE_CHUNK_S / world.dt_s).round();
        let rows = |every: u64| match o.connect {
            Some(_) => ((live_ticks / every as f64) as usize).clamp(1, BATCH_TICKS),
            None => BATCH_TICKS,
        };
        let mut sinks: Vec<Box<dyn LogSink>> = Vec::new();
        if let Some(f) = &o.file {
            let sink = FileSink::with_options(
                f.clone(),
                FileSinkOptions {
                    write_footer: o.footer,
                },
            )
            .with_context(|| format!("{}: cannot create the recording", f.display()))?;
            sinks.push(Box::new(sink));
        }
        if let Some(addr) = &o.connect {
            let uri = addr.parse().map_err(|e| {
                anyhow!("--rerun-connect {addr}: {e} (expected rerun+http://HOST:PORT/proxy)")
            })?;
            let sink = GrpcSink::new(uri);
            wait_connected(&sink, addr)?;
            sinks.push(Box::new(sink));
        }
        let rec = RecordingStreamBuilder::new("secv")
            .recording_name(o.name.clone())
            .batcher_config(ChunkBatcherConfig {
                // At most this long in the batcher before it goes to the file writer.
                flush_tick: std::time::Duration::from_millis(200),
                max_bytes_in_flight: 32 * 1024 * 1024,
                ..ChunkBatcherConfig::DEFAULT
            })
            .with_blueprint(blueprint(world.sensors.is_some()))
            .set_sinks(sinks)
            .map_err(rerr)?;
        rec.set_log_time_enabled(false);
        rec.set_log_tick_enabled(false);
        let log = RrdLog {
            rec,
            world: world.clone(),
            batch: Batch::default(),
            spin_rad: [0.0; WHEELS],
            last_tick: None,
            offset: 0,
            trail: Vec::with_capacity(TRAIL_POINTS + 1),
            trail_strip: 0,
            signal_every,
            pose_every,
            trail_every: TRAIL_EVERY_TICKS.max(signal_every),
            signal_rows: rows(signal_every),
            pose_rows: rows(pose_every),
        };
        log.rec
            .log_static("world", &ViewCoordinates::RIGHT_HAND_Z_UP())
            .map_err(rerr)?;
        // The arrows' colour, once: their vectors and origins come in columns.
        log.rec
            .log_static(
                "world/vehicle/tire_forces",
                &Arrows3D::update_fields().with_colors([Color::from_rgb(255, 60, 60)]),
            )
            .map_err(rerr)?;
        for series in WHEEL_SERIES {
            log.rec
                .log_static(series, &SeriesLines::new().with_names(WHEEL_NAMES))
                .map_err(rerr)?;
        }
        log.log_world(0)?;
        Ok(log)
    }

    /// Replaces the world (a new scenario) from the next tick on: the scene is logged again and
    /// the trajectory starts a new strip.
    pub fn world(&mut self, w: &World) -> anyhow::Result<()> {
        self.flush_batch()?;
        self.world = w.clone();
        self.trail.clear();
        self.trail_strip += 1;
        self.log_world(self.last_tick.map_or(0, |t| t + 1))
    }

    /// Logs the scene (road, course, body and wheel shapes) as of `tick`: temporal rather than
    /// static, so that a recording spanning several scenarios shows each one's course in its time.
    fn log_world(&self, tick: u64) -> anyhow::Result<()> {
        self.set_time(tick);
        let r = &self.rec;
        let w = &self.world;
        // The road: the course's extent with a margin; on a ground, its mesh.
        let (lo, hi) = extent(&w.path, &w.cones);
        if let Some(g) = &w.ground {
            r.log(
                "world/ground",
                &rerun::Mesh3D::new(g.positions.iter().copied())
                    .with_triangle_indices(g.triangles.iter().copied())
                    .with_vertex_colors(g.colors.iter().map(|c| Color::from_rgb(c[0], c[1], c[2]))),
            )
            .map_err(rerr)?;
        }
        r.log(
            "world/road",
            &Boxes3D::from_mins_and_sizes(
                [[lo[0] as f32, lo[1] as f32, -0.002]],
                [[(hi[0] - lo[0]) as f32, (hi[1] - lo[1]) as f32, 0.001]],
            )
            .with_colors([Color::from_rgb(70, 70, 76)])
            .with_fill_mode(if w.ground.is_some() {
                FillMode::MajorWireframe
            } else {
                FillMode::Solid
            }),
        )
        .map_err(rerr)?;
        r.log(
            "world/course/cones",
            &Points3D::new(w.cones.iter().map(|c| [c[0] as f32, c[1] as f32, 0.03]))
                // Drawn at a fixed size on screen: a 3 cm cone is a speck over a 30 m course.
                .with_radii([Radius::new_ui_points(4.0)])
                .with_colors([Color::from_rgb(255, 120, 0)]),
        )
        .map_err(rerr)?;
        let edges: Vec<Vec<[f32; 3]>> = w
            .lanes
            .iter()
            .flat_map(|l| {
                [-0.5, 0.5].map(|side| {
                    let y = (l.y_m + side * l.width_m) as f32;
                    vec![[l.x0_m as f32, y, 0.001], [l.x1_m as f32, y, 0.001]]
                })
            })
            .collect();
        r.log(
            "world/course/lanes",
            &LineStrips3D::new(edges)
                .with_radii([Radius::new_ui_points(0.75)])
                .with_colors([Color::from_rgb(240, 240, 240)]),
        )
        .map_err(rerr)?;
        r.log(
            "world/course/reference_path",
            &LineStrips3D::new([w.path.iter().map(|p| [p[0] as f32, p[1] as f32, 0.002])])
                .with_radii([Radius::new_ui_points(0.75)])
                .with_colors([Color::from_rgb(90, 200, 255)]),
        )
        .map_err(rerr)?;
        let [l, wd, h] = w.body_size_m.map(|v| v as f32);
        let [cx, cy, cz] = w.body_centre_m.map(|v| v as f32);
        r.log(
            "world/vehicle/body",
            &Boxes3D::from_centers_and_sizes([[cx, cy, cz]], [[l, wd, h]])
                .with_colors([Color::from_unmultiplied_rgba(80, 110, 60, 200)])
                .with_fill_mode(FillMode::Solid),
        )
        .map_err(rerr)?;
        let (radius, width) = (w.tire_radius_m as f32, w.tire_width_m as f32);
        for name in WHEEL_NAMES {
            r.log(
                format!("world/vehicle/wheel_{name}/tire"),
                &Cylinders3D::from_lengths_and_radii([width], [radius])
                    .with_rotation_axis_angles([RotationAxisAngle::new(
                        [1.0, 0.0, 0.0],
                        rerun::Angle::from_degrees(90.0),
                    )])
                    .with_colors([Color::from_rgb(25, 25, 25)])
                    .with_fill_mode(FillMode::Solid),
            )
            .map_err(rerr)?;
            r.log(
                format!("world/vehicle/wheel_{name}/spoke"),
                &Boxes3D::from_centers_and_sizes(
                    [[0.0, 0.0, 0.0]],
                    [[2.0 * radius * 0.95, width * 1.05, radius * 0.2]],
                )
                .with_colors([Color::from_rgb(230, 200, 40)])
                .with_fill_mode(FillMode::Solid),
            )
            .map_err(rerr)?;
        }
        Ok(())
    }

    /// Records one state.
    pub fn push(&mut self, r: &Recorded) -> anyhow::Result<()> {
        let m = &r.state;
        let mut tick = m.tick + self.offset;
        if let Some(last) = self.last_tick
            && tick <= last
        {
            self.offset += last + 1 - tick;
            tick = last + 1;
        }
        // Wheel spin angles integrate the spin rates over the ticks since the last state.
        let dt = match self.last_tick {
            Some(t) => (tick - t) as f64 * self.world.dt_s,
            None => 0.0,
        };
        self.last_tick = Some(tick);
        for (a, w) in self.spin_rad.iter_mut().zip(&m.wheels) {
            *a = (*a + w.spin_radps * dt) % std::f64::consts::TAU;
        }

        if tick.is_multiple_of(self.pose_every) {
            self.pose(r, tick);
            if self.batch.poses.ticks.len() >= self.pose_rows {
                self.flush_poses()?;
            }
        }
        if tick.is_multiple_of(self.trail_every) {
            self.trail_point(r, tick)?;
        }
        if !r.sensors.is_empty() {
            self.sensors(&r.sensors, tick - m.tick)?;
        }
        if !tick.is_multiple_of(self.signal_every) {
            return Ok(());
        }
        let b = &mut self.batch;
        b.ticks.push(tick as i64);
        b.times_s.push(tick as f64 * self.world.dt_s);
        let speed = (m.velocity_mps[0].powi(2) + m.velocity_mps[1].powi(2)).sqrt();
        let body = [
            speed * 3.6,
            m.rate_radps[2].to_degrees(),
            m.accel_mps2[1],
            m.attitude_rad[0].to_degrees(),
            m.attitude_rad[1].to_degrees(),
        ];
        for (col, v) in b.body.iter_mut().zip(body) {
            col.push(v);
        }
        for w in &m.wheels {
            let vals = [
                w.steer_rad.to_degrees(),
                w.current_a,
                w.torque_nm,
                w.slip_ratio,
                w.slip_angle_rad.to_degrees(),
                w.fz_n,
            ];
            for (col, v) in b.wheels.iter_mut().zip(vals) {
                col.push(v);
            }
        }
        b.looped[0].push(r.late_ns as f64 * 1e-3);
        b.looped[1].push(r.overruns as f64);
        if self.batch.ticks.len() >= self.signal_rows {
            self.flush_signals()?;
        }
        Ok(())
    }

    fn set_time(&self, tick: u64) {
        self.rec.set_time_sequence("tick", tick as i64);
        self.rec
            .set_duration_secs("sim_time", tick as f64 * self.world.dt_s);
    }

    fn pose(&mut self, r: &Recorded, tick: u64) {
        let m = &r.state;
        let p = &mut self.batch.poses;
        p.ticks.push(tick as i64);
        p.times_s.push(tick as f64 * self.world.dt_s);
        p.body_at.push(m.position_m.map(|v| v as f32));
        let [roll, pitch, yaw] = m.attitude_rad;
        p.body_q.push(euler_zyx(roll, pitch, yaw));
        for (i, w) in m.wheels.iter().enumerate() {
            let [wx, wy, wz] = self.world.wheel_m[i];
            let at = [wx as f32, wy as f32, (wz + w.travel_m) as f32];
            p.wheel_at[i].push(at);
            // Steer about the body's z, then spin about the wheel's axle (y).
            p.wheel_q[i].push(mul(
                axis_angle_z(w.steer_rad),
                axis_angle_y(self.spin_rad[i]),
            ));
            let (s, c) = w.steer_rad.sin_cos();
            let (fx, fy) = (c * w.fx_n - s * w.fy_n, s * w.fx_n + c * w.fy_n);
            p.arrow_from
                .push([at[0], at[1], at[2] - self.world.tire_radius_m as f32]);
            p.arrow.push([
                (fx * ARROW_M_PER_N) as f32,
                (fy * ARROW_M_PER_N) as f32,
                0.0,
            ]);
        }
    }

    fn trail_point(&mut self, r: &Recorded, tick: u64) -> anyhow::Result<()> {
        let m = &r.state;
        let p = [m.position_m[0] as f32, m.position_m[1] as f32, 0.004];
        if self.trail.len() >= TRAIL_POINTS {
            // A new strip, starting where the last one ended so the line stays unbroken.
            let last = self.trail[self.trail.len() - 1];
            self.trail.clear();
            self.trail.push(last);
            self.trail_strip += 1;
        }
        self.trail.push(p);
        self.set_time(tick);
        self.rec
            .log(
                format!("world/trajectory/{}", self.trail_strip),
                &LineStrips3D::new([self.trail.iter().copied()])
                    .with_radii([Radius::new_ui_points(1.5)])
                    .with_colors([Color::from_rgb(255, 230, 0)]),
            )
            .map_err(rerr)
    }

    /// Records the measurements published at a tick, each at the instant it describes (the
    /// recording's ticks are the state's shifted by `offset`), in the truth's units: the
    /// receiver's fixes also as points in the world.
    fn sensors(&mut self, p: &crate::sensors::Published, offset: u64) -> anyhow::Result<()> {
        let dt_ns = (self.world.dt_s * 1e9).round().max(1.0) as u64;
        let at = |t_ns: u64| t_ns / dt_ns + offset;
        let scalar =
            |this: &Self, name: &str, v: f64| this.rec.log(name, &Scalars::single(v)).map_err(rerr);
        if let Some(m) = p.imu {
            self.set_time(at(m.stamp.t_ns));
            scalar(
                self,
                "sensors/imu/gyro_z_degps",
                m.gyro_radps[2].to_degrees(),
            )?;
            scalar(self, "sensors/imu/accel_x_mps2", m.accel_mps2[0])?;
            scalar(self, "sensors/imu/accel_y_mps2", m.accel_mps2[1])?;
            scalar(
                self,
                "sensors/imu/mag_heading_deg",
                m.mag_heading_rad.to_degrees(),
            )?;
        }
        if let Some(m) = p.gps {
            self.set_time(at(m.stamp.t_ns));
            scalar(self, "sensors/gps/speed_kmh", m.speed_mps * 3.6)?;
            self.rec
                .log(
                    "world/gps_fixes",
                    &Points3D::new([[m.enu_m[0] as f32, m.enu_m[1] as f32, 0.01]])
                        .with_radii([Radius::new_ui_points(3.0)])
                        .with_colors([Color::from_rgb(255, 80, 200)]),
                )
                .map_err(rerr)?;
        }
        if let Some(m) = p.encoders {
            self.set_time(at(m.stamp.t_ns));
            let mean = m.speed_radps.iter().sum::<f64>() / WHEELS as f64;
            scalar(
                self,
                "sensors/encoders/speed_kmh",
                mean * self.world.tire_radius_m * 3.6,
            )?;
        }
        if let Some(m) = p.steer_pots {
            self.set_time(at(m.stamp.t_ns));
            self.rec
                .log(
                    "sensors/steer_pots/steer_deg",
                    &Scalars::new(m.steer_rad.map(f64::to_degrees)),
                )
                .map_err(rerr)?;
        }
        if let Some(m) = p.currents {
            self.set_time(at(m.stamp.t_ns));
            self.rec
                .log("sensors/currents/current_a", &Scalars::new(m.current_a))
                .map_err(rerr)?;
        }
        Ok(())
    }

    /// Records an event as a text-log entry at its tick.
    pub fn event(&self, e: &EventMsg) {
        let (level, text) = describe(&e.kind);
        self.set_time(e.tick + self.offset);
        if let Err(err) = self
            .rec
            .log("events", &TextLog::new(text).with_level(level))
        {
            tracing::warn!("rerun: event not recorded: {err}");
        }
    }

    /// Sends the gathered signals and poses.
    fn flush_batch(&mut self) -> anyhow::Result<()> {
        self.flush_poses()?;
        self.flush_signals()
    }

    fn flush_signals(&mut self) -> anyhow::Result<()> {
        let b = &mut self.batch;
        let n = b.ticks.len();
        if n == 0 {
            return Ok(());
        }
        let times = || time_columns(&b.ticks, &b.times_s);
        // One chunk per entity: `per_row` values per tick (one series, or one per wheel).
        let send = |name: &str, col: &[f64], per_row: usize| -> anyhow::Result<()> {
            let scalars = Scalars::new(col.iter().copied())
                .columns(std::iter::repeat_n(per_row, n))
                .map_err(rerr)?;
            self.rec.send_columns(name, times(), scalars).map_err(rerr)
        };
        for (name, col) in BODY_SERIES.iter().zip(&b.body) {
            send(name, col, 1)?;
        }
        for (name, col) in WHEEL_SERIES.iter().zip(&b.wheels) {
            send(name, col, WHEELS)?;
        }
        for (name, col) in LOOP_SERIES.iter().zip(&b.looped) {
            send(name, col, 1)?;
        }
        b.clear();
        Ok(())
    }

    /// Sends the gathered poses: the body's and each wheel's transform, and the force arrows.
    fn flush_poses(&mut self) -> anyhow::Result<()> {
        let p = &mut self.batch.poses;
        let n = p.ticks.len();
        if n == 0 {
            return Ok(());
        }
        let times = || time_columns(&p.ticks, &p.times_s);
        let rec = &self.rec;
        let transforms = |at: &[[f32; 3]], q: &[Quaternion]| {
            Transform3D::update_fields()
                .with_many_translation(at.iter().copied())
                .with_many_quaternion(q.iter().copied())
                .columns_of_unit_batches()
                .map_err(rerr)
        };
        rec.send_columns("world/vehicle", times(), transforms(&p.body_at, &p.body_q)?)
            .map_err(rerr)?;
        for (i, name) in WHEEL_NAMES.iter().enumerate() {
            rec.send_columns(
                format!("world/vehicle/wheel_{name}"),
                times(),
                transforms(&p.wheel_at[i], &p.wheel_q[i])?,
            )
            .map_err(rerr)?;
        }
        let arrows = Arrows3D::update_fields()
            .with_vectors(p.arrow.iter().copied())
            .with_origins(p.arrow_from.iter().copied())
            .columns(std::iter::repeat_n(WHEELS, n))
            .map_err(rerr)?;
        rec.send_columns("world/vehicle/tire_forces", times(), arrows)
            .map_err(rerr)?;
        p.clear();
        Ok(())
    }

    /// Sends the gathered columns and hands everything logged to the writer.
    pub fn flush(&mut self) -> anyhow::Result<()> {
        self.flush_batch()?;
        self.rec.flush_async().map_err(rerr)
    }

    /// Writes everything and closes the sinks (the file gets its footer), waiting at most
    /// [`FINISH_TIMEOUT`] for them (a stopped viewer must not hold the daemon's shutdown past the
    /// unit's stop timeout).
    pub fn finish(mut self) -> anyhow::Result<()> {
        self.flush_batch()?;
        self.rec.flush_with_timeout(FINISH_TIMEOUT).map_err(rerr)?;
        self.rec.disconnect();
        Ok(())
    }
}

/// The two timelines of a chunk's rows.
fn time_columns(ticks: &[i64], times_s: &[f64]) -> [TimeColumn; 2] {
    [
        TimeColumn::new_sequence("tick", ticks.iter().copied()),
        TimeColumn::new_duration_secs("sim_time", times_s.iter().copied()),
    ]
}

/// Longest the recording's sinks may take to finish, after SIGTERM too.
pub const FINISH_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(10);

/// Waits until the viewer at `addr` has accepted the connection, so that a wrong address is an
/// error at start rather than a recording that blocks once the sink's buffer is full.
fn wait_connected(sink: &GrpcSink, addr: &str) -> anyhow::Result<()> {
    use rerun::sink::GrpcSinkConnectionState as State;
    let deadline = std::time::Instant::now() + CONNECT_TIMEOUT;
    loop {
        match sink.status() {
            State::Connected => return Ok(()),
            State::Disconnected(Err(e)) => {
                return Err(anyhow!("--rerun-connect {addr}: {e}"));
            }
            State::Disconnected(Ok(())) => {
                return Err(anyhow!(
                    "--rerun-connect {addr}: the viewer closed the connection"
                ));
            }
            State::Connecting { .. } if std::time::Instant::now() > deadline => {
                return Err(anyhow!(
                    "--rerun-connect {addr}: no Rerun viewer answered within {} s (start one with `rerun`)",
                    CONNECT_TIMEOUT.as_secs()
                ));
            }
            State::Connecting { .. } => std::thread::sleep(std::time::Duration::from_millis(20)),
        }
    }
}

/// How long `--rerun-connect` waits for the viewer.
const CONNECT_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(3);

/// How the viewer opens: the course in 3D over a close-up of the vehicle in its own frame (the
/// camera rides with it: wheels steering and spinning, tire forces), beside the seed's plots
/// (speed, yaw rate, wheel angles) and tabs with the other signals and the event log; the time
/// cursor follows the newest data.
fn blueprint(sensors: bool) -> Blueprint {
    let plot = |name: &str, origin: &str| TimeSeriesView::new(name).with_origin(origin);
    // Each measurement over the truth it came from.
    let beside = |name: &str, truth: &str, measured: &[&str]| {
        let mut contents = vec![truth.to_string()];
        contents.extend(measured.iter().map(|m| m.to_string()));
        TimeSeriesView::new(name)
            .with_origin("/")
            .with_contents(contents)
    };
    let mut right_tabs = vec![
        plot("lateral acceleration (m/s2)", "/signals/lateral_accel_mps2").into(),
        plot("roll (deg)", "/signals/roll_deg").into(),
        plot("pitch (deg)", "/signals/pitch_deg").into(),
        plot("motor currents (A)", "/wheels/current_a").into(),
        plot("wheel torques (N m)", "/wheels/torque_nm").into(),
        plot("slip ratios", "/wheels/slip_ratio").into(),
        plot("slip angles (deg)", "/wheels/slip_angle_deg").into(),
        plot("wheel loads (N)", "/wheels/load_n").into(),
    ];
    if sensors {
        right_tabs.splice(
            0..0,
            [
                beside(
                    "gyro z vs yaw rate (deg/s)",
                    "/signals/yaw_rate_degps",
                    &["/sensors/imu/gyro_z_degps"],
                )
                .into(),
                beside(
                    "GPS and encoder speed vs speed (km/h)",
                    "/signals/speed_kmh",
                    &["/sensors/gps/speed_kmh", "/sensors/encoders/speed_kmh"],
                )
                .into(),
                beside(
                    "accelerometer y vs lateral acceleration (m/s2)",
                    "/signals/lateral_accel_mps2",
                    &["/sensors/imu/accel_y_mps2"],
                )
                .into(),
                beside(
                    "potentiometers vs wheel angles (deg)",
                    "/wheels/steer_deg",
                    &["/sensors/steer_pots/steer_deg"],
                )
                .into(),
                beside(
                    "current readings vs currents (A)",
                    "/wheels/current_a",
                    &["/sensors/currents/current_a"],
                )
                .into(),
            ],
        );
    }
    Blueprint::new(Horizontal::new([
        Vertical::new([
            Spatial3DView::new("course").with_origin("/world").into(),
            Spatial3DView::new("vehicle close-up")
                .with_origin("/world/vehicle")
                .with_contents(["/world/vehicle/**"])
                .into(),
            Tabs::new([
                TextLogView::new("events").with_origin("/events").into(),
                plot("loop lateness (us)", "/loop/lateness_us").into(),
                plot("overruns", "/loop/overruns").into(),
            ])
            .into(),
        ])
        .into(),
        Vertical::new([
            plot("speed (km/h)", "/signals/speed_kmh").into(),
            plot("yaw rate (deg/s)", "/signals/yaw_rate_degps").into(),
            plot("wheel angles (deg)", "/wheels/steer_deg").into(),
            Tabs::new(right_tabs).into(),
        ])
        .into(),
    ]))
    .with_time_panel(
        TimePanel::new()
            .with_timeline("sim_time")
            .with_play_state(PlayState::Following),
    )
}

fn describe(k: &EventKind) -> (&'static str, String) {
    match k {
        EventKind::ScenarioStart { scenario } => ("INFO", format!("scenario started: {scenario}")),
        EventKind::ScenarioEnd => ("INFO", "scenario ended".into()),
        EventKind::ConeHit { cone } => ("WARN", format!("cone {cone} struck")),
        EventKind::WatchdogTrip => (
            "WARN",
            "watchdog tripped: a controller's commands released".into(),
        ),
        EventKind::WatchdogRecovered => ("INFO", "watchdog recovered: commands again".into()),
        EventKind::CommandRejected { reason } => ("WARN", format!("command rejected: {reason:?}")),
        EventKind::ControllerJoined { name, lockstep } => (
            "INFO",
            format!(
                "controller joined: {name}{}",
                if *lockstep { " (lockstep)" } else { "" }
            ),
        ),
        EventKind::ControllerLeft { name } => ("INFO", format!("controller left: {name}")),
        EventKind::LockstepLeft { name } => (
            "WARN",
            format!("lockstep member kept the others waiting and left lockstep: {name}"),
        ),
        EventKind::Reset => ("INFO", "reset / new scenario".into()),
        EventKind::RecorderFailed { error } => ("ERROR", format!("recording failed: {error}")),
        EventKind::Collision { with } => ("WARN", format!("collision with {with}")),
        EventKind::VehicleLost { host, by } => {
            ("WARN", format!("daemon {host} lost (noticed by {by})"))
        }
        EventKind::VehicleBack { host, by } => {
            ("INFO", format!("daemon {host} back (noticed by {by})"))
        }
    }
}

type Quat = [f64; 4];

/// Quaternion `[x, y, z, w]` of a rotation about z.
fn axis_angle_z(a: f64) -> Quat {
    let (s, c) = (0.5 * a).sin_cos();
    [0.0, 0.0, s, c]
}

/// Quaternion of a rotation about y.
fn axis_angle_y(a: f64) -> Quat {
    let (s, c) = (0.5 * a).sin_cos();
    [0.0, s, 0.0, c]
}

/// Hamilton product `a·b` (b applied first).
fn mul(a: Quat, b: Quat) -> Quaternion {
    let [ax, ay, az, aw] = a;
    let [bx, by, bz, bw] = b;
    Quaternion::from_xyzw(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ]
        .map(|v| v as f32),
    )
}

/// The body's Z-Y-X (yaw, pitch, roll) attitude as a quaternion.
pub(super) fn euler_zyx(roll: f64, pitch: f64, yaw: f64) -> Quaternion {
    let (sr, cr) = (0.5 * roll).sin_cos();
    let (sp, cp) = (0.5 * pitch).sin_cos();
    let (sy, cy) = (0.5 * yaw).sin_cos();
    Quaternion::from_xyzw(
        [
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        ]
        .map(|v| v as f32),
    )
}
