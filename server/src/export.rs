//! `secv-server export F.tape|F.csv --mcap OUT`: a run as an MCAP file for Foxglove and the
//! ROS 2-era tools. Messages are JSON with JSON-schema schemas; the pose and the body's frame use
//! Foxglove's well-known schemas, so its 3D panel places the vehicle without configuration.
//!
//! | topic | schema | from | rate |
//! | --- | --- | --- | --- |
//! | `/secv/state` | `secv.State`: the CSV's columns, SI units | tape (replayed) or CSV | every tick |
//! | `/secv/pose` | `foxglove.PoseInFrame` (frame `world`) | tape or CSV | every tick |
//! | `/secv/tf` | `foxglove.FrameTransform` (`world` → `secv`) | tape or CSV | every tick |
//! | `/secv/cmd/driver` | `secv.DriverCommand` | tape | as applied |
//! | `/secv/cmd/wheels` | `secv.WheelsCommand` | tape | as applied |
//! | `/secv/event` | `secv.Event` | tape | as it happened |
//! | `/secv/diag` | `secv.Diagnostics` | tape (replayed) | 10 Hz |
//! | `/secv/sensor/imu` | `secv.Imu`, laid out as ROS 2's `sensor_msgs/Imu` (orientation unknown: its covariance's first element −1, as that message says) | tape of a run with `[sensors]` | the sensor's rate |
//! | `/secv/sensor/gps` | `secv.GpsFix`: a `sensor_msgs/NavSatFix`-like fix in the local east-north-up frame (metres, not degrees: the world has no geodetic origin), speed and course | tape | the sensor's rate |
//! | `/secv/sensor/encoders`, `/secv/sensor/steer_pots`, `/secv/sensor/currents` | `secv.JointState`, laid out as `sensor_msgs/JointState`: one name per wheel; encoders' `position` in counts and `velocity` in rad/s, the pots' `position` in rad, the currents in `effort` (A) | tape | the sensor's rate |
//!
//! A fleet's tape has these topics for each vehicle under `/secv/<id>/…` (`state`, `pose`,
//! `tf` with the body's frame named `<id>`, `cmd/driver`, `cmd/wheels`, `event`: its
//! controllers joining and leaving).
//!
//! A measurement's log time is when it was published (on the export's clock), its header's
//! stamp the instant it describes (on the run's).
//!
//! Log and publish times are the simulated time since the run began, ns; after a reset it goes
//! on counting, so it never runs backwards.

use std::collections::BTreeMap;
use std::io::{BufRead, BufWriter, Read};
use std::path::{Path, PathBuf};

use anyhow::{Context, anyhow};
use secv_schemas::tape::{TAPE_MAGIC, TapeCommand, TapeRecord};
use secv_schemas::wire::Watchdog;
use serde_json::{Value, json};

use crate::replay::{ReplayOptions, Seen, replay_observed};

/// What was written, per topic.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct ExportSummary {
    /// Messages per topic.
    pub messages: BTreeMap<String, u64>,
}

struct Out {
    w: mcap::Writer<BufWriter<std::fs::File>>,
    channels: BTreeMap<String, u16>,
    summary: ExportSummary,
}

const JSON: &str = "json";

impl Out {
    /// An MCAP file at `path` with no topics yet.
    fn empty(path: &Path) -> anyhow::Result<Self> {
        let f = std::fs::File::create(path)
            .with_context(|| format!("{}: cannot create", path.display()))?;
        Ok(Out {
            w: mcap::Writer::new(BufWriter::new(f))?,
            channels: BTreeMap::new(),
            summary: ExportSummary::default(),
        })
    }

    /// Registers a schema and a topic of it for each of `topics`.
    fn add(&mut self, name: &str, schema: &Value, topics: &[String]) -> anyhow::Result<()> {
        let sid = self
            .w
            .add_schema(name, "jsonschema", schema.to_string().as_bytes())?;
        for topic in topics {
            let ch = self.w.add_channel(sid, topic, JSON, &BTreeMap::new())?;
            self.channels.insert(topic.clone(), ch);
            self.summary.messages.insert(topic.clone(), 0);
        }
        Ok(())
    }

    /// The topics of one vehicle's run: its state, pose and frame, and from a tape its
    /// commands, events and diagnostics.
    fn create(path: &Path, tape: bool) -> anyhow::Result<Self> {
        let mut o = Out::empty(path)?;
        let mut topics: Vec<(&'static str, &str, Value)> = vec![
            ("/secv/state", "secv.State", state_schema()),
            ("/secv/pose", "foxglove.PoseInFrame", pose_schema()),
            ("/secv/tf", "foxglove.FrameTransform", transform_schema()),
        ];
        if tape {
            topics.extend([
                ("/secv/cmd/driver", "secv.DriverCommand", driver_schema()),
                ("/secv/cmd/wheels", "secv.WheelsCommand", wheels_schema()),
                ("/secv/event", "secv.Event", event_schema()),
                ("/secv/diag", "secv.Diagnostics", diag_schema()),
            ]);
        }
        for (topic, name, schema) in topics {
            o.add(name, &schema, &[topic.to_string()])?;
        }
        Ok(o)
    }

    /// The topics of a fleet's tape: each vehicle's state, pose, frame, commands and events under
    /// `/secv/<id>/…` (its frame `<id>`), one schema for each kind.
    fn create_fleet(path: &Path, ids: &[String]) -> anyhow::Result<Self> {
        let mut o = Out::empty(path)?;
        let kinds: [(&str, &str, Value); 6] = [
            ("state", "secv.State", state_schema()),
            ("pose", "foxglove.PoseInFrame", pose_schema()),
            ("tf", "foxglove.FrameTransform", transform_schema()),
            ("cmd/driver", "secv.DriverCommand", driver_schema()),
            ("cmd/wheels", "secv.WheelsCommand", wheels_schema()),
            ("event", "secv.Event", event_schema()),
        ];
        for (kind, name, schema) in kinds {
            let topics: Vec<String> = ids.iter().map(|id| format!("/secv/{id}/{kind}")).collect();
            o.add(name, &schema, &topics)?;
        }
        Ok(o)
    }

    /// Writes to a topic registered on its first message (the sensors', which a run without
    /// them leaves out).
    fn put_new(
        &mut self,
        topic: &str,
        schema_name: &str,
        schema: fn() -> Value,
        time_ns: u64,
        msg: &Value,
    ) -> anyhow::Result<()> {
        if !self.channels.contains_key(topic) {
            let id =
                self.w
                    .add_schema(schema_name, "jsonschema", schema().to_string().as_bytes())?;
            let ch = self.w.add_channel(id, topic, JSON, &BTreeMap::new())?;
            self.channels.insert(topic.to_string(), ch);
        }
        self.put(topic, time_ns, msg)
    }

    fn put(&mut self, topic: &str, time_ns: u64, msg: &Value) -> anyhow::Result<()> {
        let ch = *self
            .channels
            .get(topic)
            .ok_or_else(|| anyhow!("no channel {topic}"))?;
        let n = self.summary.messages.entry(topic.to_string()).or_default();
        self.w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch,
                sequence: *n as u32,
                log_time: time_ns,
                publish_time: time_ns,
            },
            msg.to_string().as_bytes(),
        )?;
        *n += 1;
        Ok(())
    }

    /// The state row and the pose and frame derived from it.
    fn state(&mut self, cols: &[String], row: &[f64], time_ns: u64) -> anyhow::Result<()> {
        self.state_of("/secv", "secv", cols, row, time_ns)
    }

    /// The state row and the pose and frame derived from it, on `<prefix>/state|pose|tf`, the
    /// body's frame named `frame`.
    fn state_of(
        &mut self,
        prefix: &str,
        frame: &str,
        cols: &[String],
        row: &[f64],
        time_ns: u64,
    ) -> anyhow::Result<()> {
        let obj: serde_json::Map<String, Value> = cols
            .iter()
            .zip(row)
            .map(|(c, v)| (c.clone(), json!(v)))
            .collect();
        let get = |name: &str| obj.get(name).and_then(Value::as_f64).unwrap_or(0.0);
        let stamp = json!({ "sec": time_ns / 1_000_000_000, "nsec": time_ns % 1_000_000_000 });
        let position = json!({ "x": get("x_m"), "y": get("y_m"), "z": get("z_m") });
        let q = quaternion(get("roll_rad"), get("pitch_rad"), get("yaw_rad"));
        let orientation = json!({ "x": q[0], "y": q[1], "z": q[2], "w": q[3] });
        self.put(
            &format!("{prefix}/pose"),
            time_ns,
            &json!({
                "timestamp": stamp,
                "frame_id": "world",
                "pose": { "position": position, "orientation": orientation },
            }),
        )?;
        self.put(
            &format!("{prefix}/tf"),
            time_ns,
            &json!({
                "timestamp": stamp,
                "parent_frame_id": "world",
                "child_frame_id": frame,
                "translation": position,
                "rotation": orientation,
            }),
        )?;
        self.put(&format!("{prefix}/state"), time_ns, &Value::Object(obj))
    }

    fn finish(mut self) -> anyhow::Result<ExportSummary> {
        self.w.finish()?;
        Ok(self.summary)
    }
}

/// Roll-pitch-yaw (ZYX) as a quaternion `[x, y, z, w]`.
fn quaternion(roll: f64, pitch: f64, yaw: f64) -> [f64; 4] {
    let (sr, cr) = (roll / 2.0).sin_cos();
    let (sp, cp) = (pitch / 2.0).sin_cos();
    let (sy, cy) = (yaw / 2.0).sin_cos();
    [
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    ]
}

/// Exports a tape (replayed) or a CSV to MCAP.
pub fn export_mcap(input: &Path, out: &Path) -> anyhow::Result<ExportSummary> {
    let mut magic = [0u8; 8];
    let is_tape = std::fs::File::open(input)
        .with_context(|| format!("{}: cannot open", input.display()))?
        .read(&mut magic)
        .map(|n| n == 8 && magic == TAPE_MAGIC)
        .unwrap_or(false);
    if is_tape {
        from_tape(input, out)
    } else {
        from_csv(input, out)
    }
}

fn from_csv(input: &Path, out: &Path) -> anyhow::Result<ExportSummary> {
    let f =
        std::fs::File::open(input).with_context(|| format!("{}: cannot open", input.display()))?;
    let mut lines = std::io::BufReader::new(f).lines();
    let header = lines
        .next()
        .transpose()?
        .ok_or_else(|| anyhow!("{}: empty", input.display()))?;
    let cols: Vec<String> = header.split(',').map(str::to_string).collect();
    if cols.first().map(String::as_str) != Some("t_s") || !cols.iter().any(|c| c == "x_m") {
        return Err(anyhow!(
            "{}: neither a secv tape nor a secv CSV (its header does not start with t_s)",
            input.display()
        ));
    }
    let mut o = Out::create(out, false)?;
    let (mut offset_ns, mut last_ns) = (0u64, None::<u64>);
    for (i, line) in lines.enumerate() {
        let line = line?;
        let row: Vec<f64> = line
            .split(',')
            .map(str::parse)
            .collect::<Result<_, _>>()
            .map_err(|e| anyhow!("{}: row {}: {e}", input.display(), i + 2))?;
        if row.len() != cols.len() {
            return Err(anyhow!(
                "{}: row {} has {} values for {} columns",
                input.display(),
                i + 2,
                row.len(),
                cols.len()
            ));
        }
        let t_ns = (row[0] * 1e9).round().max(0.0) as u64;
        // A reset starts the time again: count on from where it was.
        if let Some(last) = last_ns
            && t_ns + offset_ns <= last
        {
            offset_ns = last + 1_000_000 - t_ns;
        }
        let time = t_ns + offset_ns;
        last_ns = Some(time);
        o.state(&cols, &row, time)?;
    }
    o.finish()
}

fn from_tape(input: &Path, out: &Path) -> anyhow::Result<ExportSummary> {
    if let Some(ids) = crate::replay::fleet_ids(input)? {
        return from_fleet_tape(input, out, &ids);
    }
    let mut o = Out::create(out, true)?;
    let cols: Vec<String> = crate::csv::header(true)
        .split(',')
        .map(str::to_string)
        .collect();
    let mut names: [Option<String>; 256] = std::array::from_fn(|_| None);
    let mut dt_ns = 1_000_000u64;
    let mut cones = 0u64;
    let mut observe = |seen: Seen<'_>| -> anyhow::Result<()> {
        match seen {
            Seen::State { state, ticks } => {
                let values = crate::csv::row_values(state);
                if let Some(dt) = state.sim_time_ns.checked_div(state.tick) {
                    dt_ns = dt;
                }
                let time = ticks * dt_ns;
                o.state(&cols, &values, time)?;
                if ticks.is_multiple_of(100) {
                    o.put(
                        "/secv/diag",
                        time,
                        &json!({
                            "tick": state.tick,
                            "watchdog": match state.watchdog {
                                Watchdog::Idle => "idle",
                                Watchdog::Fed => "fed",
                                Watchdog::Tripped => "tripped",
                            },
                            "scenario_done": state.scenario_done,
                            "cones_struck": cones,
                        }),
                    )?;
                }
            }
            Seen::Sensors { published, ticks } => sensors(&mut o, published, ticks * dt_ns)?,
            Seen::Event { tick, kind, ticks } => {
                if matches!(kind, secv_schemas::wire::EventKind::ConeHit { .. }) {
                    cones += 1;
                }
                o.put(
                    "/secv/event",
                    ticks * dt_ns,
                    &json!({ "tick": tick, "kind": format!("{kind:?}") }),
                )?;
            }
            Seen::Record { record, ticks } => {
                let time = ticks * dt_ns;
                if controller_record(&mut o, "/secv", &mut names, record, time)? {
                    return Ok(());
                }
                match record {
                    TapeRecord::World { tick, world } => o.put(
                        "/secv/event",
                        time,
                        &json!({ "tick": tick, "kind": "World", "scenario": world.scenario_name }),
                    )?,
                    TapeRecord::Watchdog { tick, tripped } => o.put(
                        "/secv/event",
                        time,
                        &json!({ "tick": tick,
                                 "kind": if *tripped { "WatchdogTrip" } else { "WatchdogRecovered" } }),
                    )?,
                    // (A fleet's tape is refused before its replay starts; the controllers'
                    // records went out above.)
                    TapeRecord::Step { .. }
                    | TapeRecord::Progress { .. }
                    | TapeRecord::End { .. }
                    | TapeRecord::Of { .. }
                    | TapeRecord::Command { .. }
                    | TapeRecord::Join { .. }
                    | TapeRecord::Leave { .. }
                    | TapeRecord::Placement { .. }
                    | TapeRecord::Body { .. } => {}
                }
            }
        }
        Ok(())
    };
    replay_observed(
        &ReplayOptions {
            tape: PathBuf::from(input),
            ..ReplayOptions::default()
        },
        &mut observe,
    )?;
    o.finish()
}

/// A controller's record (a command as applied, its joining or leaving) on `<prefix>/cmd/…` or
/// `<prefix>/event`, naming the controller by its slot's name (`names`, kept up to date here);
/// `false` for a record of another kind.
fn controller_record(
    o: &mut Out,
    prefix: &str,
    names: &mut [Option<String>; 256],
    record: &TapeRecord,
    time: u64,
) -> anyhow::Result<bool> {
    match record {
        TapeRecord::Command { tick, slot, cmd } => {
            let controller = names[*slot as usize].clone().unwrap_or_default();
            match cmd {
                TapeCommand::Driver {
                    speed,
                    steering_wheel_rad,
                    mode,
                } => o.put(
                    &format!("{prefix}/cmd/driver"),
                    time,
                    &json!({
                        "tick": tick, "slot": slot, "controller": controller,
                        "speed": serde_json::to_value(speed)?,
                        "steering_wheel_rad": steering_wheel_rad,
                        "mode": format!("{mode:?}"),
                    }),
                )?,
                TapeCommand::Wheels(w) => o.put(
                    &format!("{prefix}/cmd/wheels"),
                    time,
                    &json!({
                        "tick": tick, "slot": slot, "controller": controller,
                        "wheels": serde_json::to_value(w)?,
                    }),
                )?,
            }
        }
        TapeRecord::Join {
            tick,
            slot,
            name,
            lockstep,
        } => {
            names[*slot as usize] = Some(name.clone());
            o.put(
                &format!("{prefix}/event"),
                time,
                &json!({ "tick": tick, "kind": "ControllerJoined",
                         "controller": name, "slot": slot, "lockstep": lockstep }),
            )?;
        }
        TapeRecord::Leave { tick, slot } => o.put(
            &format!("{prefix}/event"),
            time,
            &json!({ "tick": tick, "kind": "ControllerLeft", "slot": slot,
                     "controller": names[*slot as usize].take().unwrap_or_default() }),
        )?,
        _ => return Ok(false),
    }
    Ok(true)
}

/// A fleet's tape, replayed: each vehicle's state, pose and frame every tick, its commands as
/// applied and its controllers' joining and leaving, under `/secv/<id>/…`.
fn from_fleet_tape(input: &Path, out: &Path, ids: &[String]) -> anyhow::Result<ExportSummary> {
    use crate::replay::{FleetSeen, replay_fleet_observed};
    let mut o = Out::create_fleet(out, ids)?;
    let cols: Vec<String> = crate::csv::header(true)
        .split(',')
        .map(str::to_string)
        .collect();
    let mut names: Vec<[Option<String>; 256]> =
        ids.iter().map(|_| std::array::from_fn(|_| None)).collect();
    let mut dt_ns = 1_000_000u64;
    let mut observe = |seen: FleetSeen<'_>| -> anyhow::Result<()> {
        match seen {
            FleetSeen::Stepped { fleet, ticks } => {
                // (A daemon of a split world's tape steps its own vehicles alone.)
                let own = ids.iter().zip(fleet.sims()).zip(fleet.owned());
                for ((id, sim), _) in own.filter(|(_, o)| **o) {
                    let state = sim.state_msg();
                    if let Some(dt) = state.sim_time_ns.checked_div(state.tick) {
                        dt_ns = dt;
                    }
                    let values = crate::csv::row_values(&state);
                    o.state_of(&format!("/secv/{id}"), id, &cols, &values, ticks * dt_ns)?;
                }
            }
            FleetSeen::Record {
                vehicle,
                record,
                ticks,
            } => {
                let (Some(id), Some(names)) = (ids.get(vehicle), names.get_mut(vehicle)) else {
                    return Ok(());
                };
                let time = ticks * dt_ns;
                controller_record(&mut o, &format!("/secv/{id}"), names, record, time)?;
            }
        }
        Ok(())
    };
    replay_fleet_observed(
        &ReplayOptions {
            tape: PathBuf::from(input),
            ..ReplayOptions::default()
        },
        &mut observe,
    )?;
    o.finish()
}

/// A ROS-style header: the instant the measurement describes, and its frame.
fn header(t_ns: u64, frame: &str) -> Value {
    json!({
        "stamp": { "sec": t_ns / 1_000_000_000, "nanosec": t_ns % 1_000_000_000 },
        "frame_id": frame,
    })
}

fn xyz(v: [f64; 3]) -> Value {
    json!({ "x": v[0], "y": v[1], "z": v[2] })
}

/// The sensors' measurements of one step, each on its topic at the step's time (when they were
/// published, on the export's clock, which goes on counting through resets).
fn sensors(o: &mut Out, p: &crate::sensors::Published, time_ns: u64) -> anyhow::Result<()> {
    let names: Vec<&str> = secv_schemas::vehicle::WHEEL_NAMES.to_vec();
    let joint = |stamp: &secv_schemas::wire::SensorStamp,
                 frame: &str,
                 position: &[f64],
                 velocity: &[f64],
                 effort: &[f64]| {
        json!({
            "header": header(stamp.t_ns, frame), "seq": stamp.seq, "name": names,
            "position": position, "velocity": velocity, "effort": effort,
        })
    };
    if let Some(m) = p.imu {
        let mut orientation_covariance = [0.0; 9];
        orientation_covariance[0] = -1.0;
        let unknown = [0.0; 9];
        o.put_new(
            "/secv/sensor/imu",
            "secv.Imu",
            imu_schema,
            time_ns,
            &json!({
                "header": header(m.stamp.t_ns, "imu"), "seq": m.stamp.seq,
                "orientation": { "x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0 },
                "orientation_covariance": orientation_covariance,
                "angular_velocity": xyz(m.gyro_radps),
                "angular_velocity_covariance": unknown,
                "linear_acceleration": xyz(m.accel_mps2),
                "linear_acceleration_covariance": unknown,
                "magnetic_heading": m.mag_heading_rad,
            }),
        )?;
    }
    if let Some(m) = p.gps {
        o.put_new(
            "/secv/sensor/gps",
            "secv.GpsFix",
            gps_schema,
            time_ns,
            &json!({
                "header": header(m.stamp.t_ns, "gps"), "seq": m.stamp.seq,
                "status": { "status": 0, "service": 1 },
                "east": m.enu_m[0], "north": m.enu_m[1], "up": m.enu_m[2],
                "speed": m.speed_mps, "course": m.course_rad,
            }),
        )?;
    }
    if let Some(m) = p.encoders {
        let counts = m.counts.map(|c| c as f64);
        o.put_new(
            "/secv/sensor/encoders",
            "secv.JointState",
            joint_schema,
            time_ns,
            &joint(&m.stamp, "encoders", &counts, &m.speed_radps, &[]),
        )?;
    }
    if let Some(m) = p.steer_pots {
        o.put_new(
            "/secv/sensor/steer_pots",
            "secv.JointState",
            joint_schema,
            time_ns,
            &joint(&m.stamp, "steer_pots", &m.steer_rad, &[], &[]),
        )?;
    }
    if let Some(m) = p.currents {
        o.put_new(
            "/secv/sensor/currents",
            "secv.JointState",
            joint_schema,
            time_ns,
            &joint(&m.stamp, "currents", &[], &[], &m.current_a),
        )?;
    }
    Ok(())
}

fn header_schema() -> Value {
    object(json!({
        "stamp": object(json!({ "sec": { "type": "integer" }, "nanosec": { "type": "integer" } })),
        "frame_id": { "type": "string" },
    }))
}

fn numbers() -> Value {
    json!({ "type": "array", "items": { "type": "number" } })
}

fn imu_schema() -> Value {
    json!({
        "title": "secv.Imu",
        "description": "The inertial sensor, laid out as sensor_msgs/Imu: rad/s, m/s² (specific force), the magnetometer's heading in rad",
        "type": "object",
        "properties": {
            "header": header_schema(), "seq": { "type": "integer" },
            "orientation": quaternion_schema(), "orientation_covariance": numbers(),
            "angular_velocity": vector3(), "angular_velocity_covariance": numbers(),
            "linear_acceleration": vector3(), "linear_acceleration_covariance": numbers(),
            "magnetic_heading": { "type": "number" },
        },
    })
}

fn gps_schema() -> Value {
    json!({
        "title": "secv.GpsFix",
        "description": "A fix like sensor_msgs/NavSatFix, in the local east-north-up frame (m), with speed (m/s) and course over ground (rad, clockwise from north)",
        "type": "object",
        "properties": {
            "header": header_schema(), "seq": { "type": "integer" },
            "status": object(json!({ "status": { "type": "integer" }, "service": { "type": "integer" } })),
            "east": { "type": "number" }, "north": { "type": "number" }, "up": { "type": "number" },
            "speed": { "type": "number" }, "course": { "type": "number" },
        },
    })
}

fn joint_schema() -> Value {
    json!({
        "title": "secv.JointState",
        "description": "One value per wheel (1l … 4r), laid out as sensor_msgs/JointState",
        "type": "object",
        "properties": {
            "header": header_schema(), "seq": { "type": "integer" },
            "name": { "type": "array", "items": { "type": "string" } },
            "position": numbers(), "velocity": numbers(), "effort": numbers(),
        },
    })
}

fn object(props: Value) -> Value {
    json!({ "type": "object", "properties": props })
}

fn state_schema() -> Value {
    let props: serde_json::Map<String, Value> = crate::csv::header(true)
        .split(',')
        .map(|c| (c.to_string(), json!({ "type": "number" })))
        .collect();
    json!({
        "title": "secv.State",
        "description": "One tick of the SECV: the columns of secv's CSV, SI units (the unit ends each name)",
        "type": "object",
        "properties": props,
    })
}

fn time_schema() -> Value {
    object(json!({ "sec": { "type": "integer" }, "nsec": { "type": "integer" } }))
}

fn vector3() -> Value {
    object(
        json!({ "x": { "type": "number" }, "y": { "type": "number" }, "z": { "type": "number" } }),
    )
}

fn quaternion_schema() -> Value {
    object(json!({
        "x": { "type": "number" }, "y": { "type": "number" },
        "z": { "type": "number" }, "w": { "type": "number" },
    }))
}

fn pose_schema() -> Value {
    let mut s = object(json!({
        "timestamp": time_schema(),
        "frame_id": { "type": "string" },
        "pose": object(json!({ "position": vector3(), "orientation": quaternion_schema() })),
    }));
    s["title"] = json!("foxglove.PoseInFrame");
    s
}

fn transform_schema() -> Value {
    let mut s = object(json!({
        "timestamp": time_schema(),
        "parent_frame_id": { "type": "string" },
        "child_frame_id": { "type": "string" },
        "translation": vector3(),
        "rotation": quaternion_schema(),
    }));
    s["title"] = json!("foxglove.FrameTransform");
    s
}

fn driver_schema() -> Value {
    object(json!({
        "tick": { "type": "integer" }, "slot": { "type": "integer" },
        "controller": { "type": "string" }, "speed": { "type": "object" },
        "steering_wheel_rad": { "type": "number" }, "mode": { "type": "string" },
    }))
}

fn wheels_schema() -> Value {
    object(json!({
        "tick": { "type": "integer" }, "slot": { "type": "integer" },
        "controller": { "type": "string" }, "wheels": { "type": "array" },
    }))
}

fn event_schema() -> Value {
    object(json!({ "tick": { "type": "integer" }, "kind": { "type": "string" } }))
}

fn diag_schema() -> Value {
    object(json!({
        "tick": { "type": "integer" }, "watchdog": { "type": "string" },
        "scenario_done": { "type": "boolean" }, "cones_struck": { "type": "integer" },
    }))
}
