//! The Rerun recording of a fleet's run.
//!
//! | entity | what | rate |
//! | --- | --- | --- |
//! | `world` | view coordinates (right-handed, z up) | static |
//! | `world/courses/<id>/cones`, `.../path` | the cones and the path of each vehicle that drives a course of its own, in the world | static |
//! | `world/fleet/<id>` | each vehicle's pose (position, roll-pitch-yaw) | see below |
//! | `world/fleet/<id>/body` | a box of its body's length, width and height | static |
//! | `signals/<id>/speed_kmh`, `signals/<id>/yaw_rate_degps` | each vehicle's speed and yaw rate | as the poses |
//! | `events` | the collisions, with both ids | as they happen |
//!
//! Two timelines, as a single vehicle's recording: `tick` and `sim_time`. The scene is posed
//! every `pose_every` ticks: 10 (100 Hz) for up to 50 vehicles, fewer for more, so that the
//! file gets at most [`POSES_PER_S`] poses per simulated second (a column of 100 at 50 Hz:
//! 1.7 million poses in its 340 s); `--record-hz` lowers it further. Poses are gathered into
//! chunks of [`BATCH_ROWS`] rows per vehicle.

use anyhow::{Context, anyhow};
use rerun::log::ChunkBatcherConfig;
use rerun::sink::{FileSink, FileSinkOptions, LogSink};
use rerun::{
    Boxes3D, Color, FillMode, LineStrips3D, Points3D, Quaternion, Radius, RecordingStream,
    RecordingStreamBuilder, Scalars, TextLog, TimeColumn, Transform3D, ViewCoordinates,
};

use super::rrd::euler_zyx;
use crate::sim::fleet::Fleet;

/// The most poses a simulated second of a fleet's recording holds.
pub const POSES_PER_S: u64 = 5_000;
/// Poses gathered per vehicle before they are sent as one chunk.
pub const BATCH_ROWS: usize = 500;
/// The scene's finest pose interval, ticks (100 Hz at 1 kHz).
const POSE_EVERY_MIN: u64 = 10;

fn rerr(e: impl std::fmt::Display) -> anyhow::Error {
    anyhow!("rerun: {e}")
}

/// One vehicle's gathered rows.
#[derive(Debug, Default)]
struct Rows {
    at: Vec<[f32; 3]>,
    q: Vec<Quaternion>,
    speed_kmh: Vec<f64>,
    yaw_rate_degps: Vec<f64>,
}

/// A fleet's recording, being written.
pub struct FleetRrd {
    rec: RecordingStream,
    /// Every vehicle's id, in the fleet's order (a collision names two).
    ids: Vec<String>,
    /// The ids of the vehicles recorded, in the fleet's order: the fleet's own
    /// ([`Fleet::owned`]; in a world split over daemons, another daemon records the others).
    recorded: Vec<String>,
    pose_every: u64,
    ticks: Vec<i64>,
    times_s: Vec<f64>,
    rows: Vec<Rows>,
}

/// What the recording draws of one vehicle at one tick.
struct Pose {
    position_m: [f64; 3],
    attitude_rad: [f64; 3],
    velocity_x_mps: f64,
    yaw_rate_radps: f64,
}

impl FleetRrd {
    /// Creates `file` and logs the fleet's static scene, of the vehicles the fleet owns
    /// ([`Fleet::owned`]: all but in a world split over daemons); `record_hz` lowers the pose
    /// rate.
    pub fn create(
        file: &std::path::Path,
        name: &str,
        fleet: &Fleet,
        record_hz: Option<f64>,
    ) -> anyhow::Result<FleetRrd> {
        let rate_hz = fleet.sims().first().map_or(1000.0, |s| s.config().rate_hz);
        let n = fleet.owned().iter().filter(|&&o| o).count().max(1) as u64;
        let mut pose_every = POSE_EVERY_MIN.max((n * rate_hz as u64).div_ceil(POSES_PER_S));
        if let Some(hz) = record_hz {
            if !(hz.is_finite() && hz > 0.0 && hz <= rate_hz) {
                return Err(anyhow!(
                    "--record-hz {hz}: must lie in (0, {rate_hz}], the tick rate"
                ));
            }
            pose_every = pose_every.max((rate_hz / hz).round().max(1.0) as u64);
        }
        let sink =
            FileSink::with_options(file.to_path_buf(), FileSinkOptions { write_footer: true })
                .with_context(|| format!("{}: cannot create the recording", file.display()))?;
        let sinks: Vec<Box<dyn LogSink>> = vec![Box::new(sink)];
        let rec = RecordingStreamBuilder::new("secv")
            .recording_name(name)
            .batcher_config(ChunkBatcherConfig {
                flush_tick: std::time::Duration::from_millis(200),
                max_bytes_in_flight: 32 * 1024 * 1024,
                ..ChunkBatcherConfig::DEFAULT
            })
            .set_sinks(sinks)
            .map_err(rerr)?;
        rec.set_log_time_enabled(false);
        rec.set_log_tick_enabled(false);
        rec.log_static("world", &ViewCoordinates::RIGHT_HAND_Z_UP())
            .map_err(rerr)?;
        let ids: Vec<String> = fleet.ids().iter().map(|i| i.as_str().to_string()).collect();
        let own = || {
            ids.iter()
                .zip(fleet.sims())
                .zip(fleet.owned())
                .filter(|(_, o)| **o)
                .map(|(v, _)| v)
        };
        let recorded: Vec<String> = own().map(|(id, _)| id.clone()).collect();
        for (id, sim) in own() {
            let p = sim.vehicle().params();
            let [l, w, h] = p.body_size_m.map(|v| v as f32);
            let cx = (p.body_front_x_m - 0.5 * p.body_size_m[0]) as f32;
            rec.log_static(
                format!("world/fleet/{id}/body"),
                &Boxes3D::from_centers_and_sizes([[cx, 0.0, 0.0]], [[l, w, h]])
                    .with_colors([if sim.external_only() {
                        Color::from_unmultiplied_rgba(60, 90, 160, 200)
                    } else {
                        Color::from_unmultiplied_rgba(80, 110, 60, 200)
                    }])
                    .with_fill_mode(FillMode::Solid),
            )
            .map_err(rerr)?;
            if sim.external_only() {
                continue;
            }
            let Some(course) = sim.course() else { continue };
            let frame = sim.driver().frame().unwrap_or_default();
            let world = |p: [f64; 2]| {
                let [x, y] = frame.to_world(p);
                [x as f32, y as f32]
            };
            rec.log_static(
                format!("world/courses/{id}/cones"),
                &Points3D::new(course.cones.iter().map(|&c| {
                    let [x, y] = world(c);
                    [x, y, 0.03]
                }))
                .with_radii([0.03])
                .with_colors([Color::from_rgb(255, 140, 0)]),
            )
            .map_err(rerr)?;
            rec.log_static(
                format!("world/courses/{id}/path"),
                &LineStrips3D::new([course.path.points().iter().map(|&p| {
                    let [x, y] = world(p);
                    [x, y, 0.002]
                })])
                .with_radii([Radius::new_ui_points(0.75)])
                .with_colors([Color::from_rgb(90, 200, 255)]),
            )
            .map_err(rerr)?;
        }
        let rows = recorded
            .iter()
            .map(|_| Rows {
                at: Vec::with_capacity(BATCH_ROWS),
                q: Vec::with_capacity(BATCH_ROWS),
                speed_kmh: Vec::with_capacity(BATCH_ROWS),
                yaw_rate_degps: Vec::with_capacity(BATCH_ROWS),
            })
            .collect();
        Ok(FleetRrd {
            rec,
            ids,
            recorded,
            pose_every,
            ticks: Vec::with_capacity(BATCH_ROWS),
            times_s: Vec::with_capacity(BATCH_ROWS),
            rows,
        })
    }

    /// The ticks between two poses.
    pub fn pose_every(&self) -> u64 {
        self.pose_every
    }

    /// Takes the fleet as its last tick left it (a pose every `pose_every` ticks) and the
    /// collisions that tick began.
    pub fn push(&mut self, fleet: &Fleet) -> anyhow::Result<()> {
        let dt = fleet.sims().first().map_or(1e-3, |s| s.config().dt_s());
        let own = fleet.sims().iter().zip(fleet.owned()).filter(|(_, o)| **o);
        let poses = own.map(|(sim, _)| {
            let s = sim.vehicle().state();
            Pose {
                position_m: s.position_m.into(),
                attitude_rad: s.attitude_rad.into(),
                velocity_x_mps: s.velocity_mps.x,
                yaw_rate_radps: s.rate_radps.z,
            }
        });
        let collisions = fleet.collisions().iter().map(|c| (c.a, c.b));
        self.push_parts(fleet.tick(), dt, collisions, poses)
    }

    /// Takes the state of tick `tick` (`dt_s` a tick) of every vehicle recorded, in the fleet's
    /// order, as a served fleet's recorder has them (its collisions are events on the network).
    pub fn push_states(
        &mut self,
        tick: u64,
        dt_s: f64,
        states: &[secv_schemas::wire::StateMsg],
    ) -> anyhow::Result<()> {
        let poses = states.iter().map(|m| Pose {
            position_m: m.position_m,
            attitude_rad: m.attitude_rad,
            velocity_x_mps: m.velocity_mps[0],
            yaw_rate_radps: m.rate_radps[2],
        });
        self.push_parts(tick, dt_s, std::iter::empty(), poses)
    }

    fn push_parts(
        &mut self,
        tick: u64,
        dt: f64,
        collisions: impl Iterator<Item = (u32, u32)>,
        poses: impl Iterator<Item = Pose>,
    ) -> anyhow::Result<()> {
        for (a, b) in collisions {
            let id = |i: u32| self.ids.get(i as usize).map_or("?", String::as_str);
            let line = format!("collision: {} and {}", id(a), id(b));
            self.rec.set_time_sequence("tick", tick as i64);
            self.rec.set_duration_secs("sim_time", tick as f64 * dt);
            self.rec
                .log("events", &TextLog::new(line).with_level("WARN"))
                .map_err(rerr)?;
        }
        if !tick.is_multiple_of(self.pose_every) {
            return Ok(());
        }
        self.ticks.push(tick as i64);
        self.times_s.push(tick as f64 * dt);
        for (r, p) in self.rows.iter_mut().zip(poses) {
            let [x, y, z] = p.position_m;
            r.at.push([x as f32, y as f32, z as f32]);
            let [roll, pitch, yaw] = p.attitude_rad;
            r.q.push(euler_zyx(roll, pitch, yaw));
            r.speed_kmh.push(3.6 * p.velocity_x_mps);
            r.yaw_rate_degps.push(p.yaw_rate_radps.to_degrees());
        }
        if self.ticks.len() >= BATCH_ROWS {
            self.flush()?;
        }
        Ok(())
    }

    fn flush(&mut self) -> anyhow::Result<()> {
        let n = self.ticks.len();
        if n == 0 {
            return Ok(());
        }
        let times = || {
            [
                TimeColumn::new_sequence("tick", self.ticks.iter().copied()),
                TimeColumn::new_duration_secs("sim_time", self.times_s.iter().copied()),
            ]
        };
        for (id, r) in self.recorded.iter().zip(&self.rows) {
            let transforms = Transform3D::update_fields()
                .with_many_translation(r.at.iter().copied())
                .with_many_quaternion(r.q.iter().copied())
                .columns_of_unit_batches()
                .map_err(rerr)?;
            self.rec
                .send_columns(format!("world/fleet/{id}"), times(), transforms)
                .map_err(rerr)?;
            for (series, col) in [
                ("speed_kmh", &r.speed_kmh),
                ("yaw_rate_degps", &r.yaw_rate_degps),
            ] {
                let scalars = Scalars::new(col.iter().copied())
                    .columns(std::iter::repeat_n(1, n))
                    .map_err(rerr)?;
                self.rec
                    .send_columns(format!("signals/{id}/{series}"), times(), scalars)
                    .map_err(rerr)?;
            }
        }
        self.ticks.clear();
        self.times_s.clear();
        for r in &mut self.rows {
            r.at.clear();
            r.q.clear();
            r.speed_kmh.clear();
            r.yaw_rate_degps.clear();
        }
        Ok(())
    }

    /// Writes everything and closes the file (with its footer).
    pub fn finish(mut self) -> anyhow::Result<()> {
        self.flush()?;
        self.rec
            .flush_with_timeout(super::rrd::FINISH_TIMEOUT)
            .map_err(rerr)?;
        self.rec.disconnect();
        Ok(())
    }
}
