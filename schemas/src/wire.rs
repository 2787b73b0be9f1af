//! Wire messages: postcard-encoded, each starting with the schema version.
//!
//! Decoding checks the version before anything else, so a peer of another version gets a clear
//! [`WireError::Version`] instead of a garbled message, and refuses trailing bytes.

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::SCHEMA_VERSION;
use crate::vehicle::WHEELS;

/// Why bytes did not decode.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum WireError {
    /// Not a postcard message of the expected type.
    #[error("does not decode: {0}")]
    Decode(String),
    /// A message of another schema version.
    #[error("schema version {found}, expected {expected}")]
    Version {
        /// Version in the message.
        found: u16,
        /// Version of this build.
        expected: u16,
    },
    /// Bytes left over after the message.
    #[error("{0} trailing bytes after the message")]
    Trailing(usize),
}

/// Encodes a message (its first field must be the schema version).
pub fn encode<T: Serialize>(msg: &T) -> Vec<u8> {
    // Serialising plain data into a Vec cannot fail; an empty payload would be refused by peers.
    postcard::to_allocvec(msg).unwrap_or_default()
}

/// Encodes a message into a buffer made with room for `capacity` bytes (a large message's last
/// size: grown from nothing by doubling, a megabyte is copied over again many times).
pub fn encode_sized<T: Serialize>(msg: &T, capacity: usize) -> Vec<u8> {
    postcard::to_extend(msg, Vec::with_capacity(capacity)).unwrap_or_default()
}

/// Decodes a message, checking the schema version first.
pub fn decode<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, WireError> {
    let (version, _) =
        postcard::take_from_bytes::<u16>(bytes).map_err(|e| WireError::Decode(e.to_string()))?;
    if version != SCHEMA_VERSION {
        return Err(WireError::Version {
            found: version,
            expected: SCHEMA_VERSION,
        });
    }
    let (msg, rest) =
        postcard::take_from_bytes::<T>(bytes).map_err(|e| WireError::Decode(e.to_string()))?;
    if !rest.is_empty() {
        return Err(WireError::Trailing(rest.len()));
    }
    Ok(msg)
}

/// One wheel in a state message.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct WheelState {
    /// Wheel angle, rad (left positive).
    pub steer_rad: f64,
    /// Spin rate, rad/s.
    pub spin_radps: f64,
    /// Transient slip ratio.
    pub slip_ratio: f64,
    /// Transient slip angle, rad.
    pub slip_angle_rad: f64,
    /// Tire longitudinal force, N (wheel frame).
    pub fx_n: f64,
    /// Tire lateral force, N (wheel frame).
    pub fy_n: f64,
    /// Tire load, N.
    pub fz_n: f64,
    /// Aligning moment, N·m.
    pub mz_nm: f64,
    /// Motor current, A.
    pub current_a: f64,
    /// Drive torque at the wheel, N·m.
    pub torque_nm: f64,
    /// Suspension travel from static (bump positive), m.
    pub travel_m: f64,
    /// The ground's height under the contact patch above the ground's base plane (the frame of
    /// `position_m`), m: 0 on a plane.
    pub ground_z_m: f64,
    /// The friction coefficient under the contact patch.
    pub mu: f64,
}

/// Watchdog state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Watchdog {
    /// No command stream has started: the built-in driver drives.
    #[default]
    Idle,
    /// Commands arrive in time.
    Fed,
    /// The command stream went silent: the vehicle is being brought to a stop.
    Tripped,
}

/// One vehicle in [`FleetPosesMsg`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FleetPose {
    /// The vehicle's id.
    pub id: String,
    /// Sprung-mass centre in the world, m.
    pub position_m: [f64; 3],
    /// Yaw, rad.
    pub yaw_rad: f64,
    /// Velocity in the body frame, m/s.
    pub velocity_mps: [f64; 3],
    /// Yaw rate, rad/s.
    pub yaw_rate_radps: f64,
}

/// `secv/fleet/poses`: every vehicle of a served fleet, for observers of many (10 Hz).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FleetPosesMsg {
    /// Schema version.
    pub schema: u16,
    /// The latest tick among the poses.
    pub tick: u64,
    /// Its simulated time, ns.
    pub sim_time_ns: u64,
    /// The vehicles, in the fleet's order.
    pub poses: Vec<FleetPose>,
}

/// `secv/fleet/states`: every vehicle's full state of one tick in one message, at the fleet's
/// `--state-hz`, for observers of many (a wildcard subscriber to `secv/*/state` of a large
/// fleet pays for each vehicle's message apart; this is one).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FleetStatesMsg {
    /// Schema version.
    pub schema: u16,
    /// The tick of every state.
    pub tick: u64,
    /// Its simulated time, ns.
    pub sim_time_ns: u64,
    /// The vehicles' ids, in the fleet's order.
    pub ids: Vec<String>,
    /// Their states, in the same order.
    pub states: Vec<StateMsg>,
}

/// `secv/fleet/host/<host>/states`: every tick, the states of the vehicles one daemon of a
/// world split over several steps, for the others (their contacts with its vehicles, and the
/// lockstep barrier: a daemon takes tick t + 1 once it has every other vehicle's state of t).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HostStatesMsg {
    /// Schema version.
    pub schema: u16,
    /// The tick of every state.
    pub tick: u64,
    /// In real time, when this daemon proposes the world's tick 0 to start, ns since the Unix
    /// epoch (0: not yet, it has not heard every other daemon). The world starts at the latest
    /// proposal of all. 0 in lockstep.
    pub epoch_unix_ns: u64,
    /// In real time, whether its clock is running (a daemon that finds the others' clocks
    /// running does not join: it cannot start a world that has already started); in lockstep,
    /// whether it has heard every other daemon (the world leaves tick 0 once all have).
    pub started: bool,
    /// In lockstep, whether a lockstep controller of one of its vehicles is a member now (a
    /// split world, like one daemon, waits at its tick until some member somewhere answers).
    pub members: bool,
    /// The vehicles' ids.
    pub ids: Vec<String>,
    /// Their states, in the same order.
    pub states: Vec<StateMsg>,
}

/// `secv/fleet/host/<host>/diag` at 1 Hz: one daemon of a split world, its loop and how old the
/// other daemons' states were when its tick used them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HostDiagMsg {
    /// Schema version.
    pub schema: u16,
    /// The daemon.
    pub host: String,
    /// Its tick.
    pub tick: u64,
    /// Its ticks' start lateness, ns: p50, p99, max.
    pub lateness_ns: [u64; 3],
    /// Ticks that started more than a period late.
    pub overruns: u64,
    /// How late another daemon's state arrived, ns (real time): its arrival on this host's
    /// clock minus the start of the tick that made it on the world's schedule: p50, p99, max.
    pub remote_age_ns: [u64; 3],
    /// How many ticks old the other vehicles' bodies were when a tick met them: p50, p99, max.
    pub remote_age_ticks: [u64; 3],
    /// Other daemons' messages refused (undecodable, a vehicle it does not step, not finite).
    pub remote_rejected: u64,
    /// The daemons lost now.
    pub lost: Vec<String>,
}

/// `secv/<id>/state`: the full vehicle state of one tick.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StateMsg {
    /// Schema version.
    pub schema: u16,
    /// Tick number since the scenario started.
    pub tick: u64,
    /// Simulated time, ns (tick × period).
    pub sim_time_ns: u64,
    /// Mass-centre position in the world, m.
    pub position_m: [f64; 3],
    /// Roll, pitch, yaw, rad.
    pub attitude_rad: [f64; 3],
    /// Body-frame velocity, m/s.
    pub velocity_mps: [f64; 3],
    /// Body angular velocity, rad/s.
    pub rate_radps: [f64; 3],
    /// Body-frame acceleration (gravity excluded), m/s².
    pub accel_mps2: [f64; 3],
    /// The eight wheels, in the order 1l 1r 2l 2r 3l 3r 4l 4r.
    pub wheels: [WheelState; WHEELS],
    /// Steering-wheel angle in force, rad.
    pub steering_wheel_rad: f64,
    /// Command watchdog.
    pub watchdog: Watchdog,
    /// Whether the scenario has ended (the vehicle is held at rest).
    pub scenario_done: bool,
}

/// Steering modes on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum WireSteeringMode {
    /// Axles 1-2, Ackermann.
    FrontTwoAxle,
    /// All wheels counter-steering.
    AllWheelCounter,
    /// All wheels parallel.
    Crab,
    /// Axles 1, 2, 4 about axle 3.
    FixedThirdAxle,
    /// Axle 4 only.
    FourthAxle,
}

/// Speed demand of a driver command.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum SpeedCmd {
    /// Target speed for the built-in speed controller, m/s.
    TargetMps(f64),
    /// Open-loop throttle, −1..1 of the maximum motor current.
    Throttle(f64),
}

/// `secv/<id>/cmd/<controller>/driver`: what a driver asks. Who sent it is the key's
/// `<controller>` (which the daemon's access control lets only that controller write), never a
/// field of the message.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DriverCmd {
    /// Schema version.
    pub schema: u16,
    /// The sender's session: the nonce its liveliness token carries
    /// (`alive/{ctl,lockstep}/<controller>/<session as 16 hex digits>`). Bytes of another
    /// session (an earlier run, a recording) are refused.
    pub session: u64,
    /// Increases with every command of the session (driver and wheels commands share it); one
    /// not above the last accepted is refused as a replay.
    pub seq: u64,
    /// The state tick this answers (lockstep), if any.
    pub answers_tick: Option<u64>,
    /// Lockstep: ticks the daemon may run past `answers_tick` before it waits for this
    /// controller again — 1 for a controller that answers every tick, 5 for one at 200 Hz
    /// (0 counts as 1; more than 1000 as 1000).
    pub period_ticks: u32,
    /// Speed demand.
    pub speed: SpeedCmd,
    /// Steering-wheel angle, rad (positive turns left).
    pub steering_wheel_rad: f64,
    /// Steering mode.
    pub mode: WireSteeringMode,
}

/// How a wheel's drive command combines with the driver's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Combine {
    /// Added to the powertrain controller's current (torque vectoring).
    Add,
    /// Replaces it.
    Override,
}

/// A wheel's drive command.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum WheelDrive {
    /// Leave the wheel's drive alone.
    None,
    /// Motor current, A.
    CurrentA(f64, Combine),
    /// Torque at the wheel, N·m.
    TorqueNm(f64, Combine),
}

/// One wheel of a wheels command.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WheelCmd {
    /// Drive.
    pub drive: WheelDrive,
    /// Wheel-angle override, rad.
    pub steer_rad: Option<f64>,
}

impl WheelCmd {
    /// A command that changes nothing.
    pub const NONE: WheelCmd = WheelCmd {
        drive: WheelDrive::None,
        steer_rad: None,
    };
}

/// `secv/<id>/cmd/<controller>/wheels`: per-wheel drive and steering.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WheelsCmd {
    /// Schema version.
    pub schema: u16,
    /// The sender's session, as in [`DriverCmd::session`].
    pub session: u64,
    /// Sequence number, as in [`DriverCmd::seq`].
    pub seq: u64,
    /// The state tick this answers (lockstep), if any.
    pub answers_tick: Option<u64>,
    /// Lockstep period, as in [`DriverCmd::period_ticks`].
    pub period_ticks: u32,
    /// The eight wheels.
    pub wheels: [WheelCmd; WHEELS],
}

/// Why an incoming message was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum RejectReason {
    /// It did not decode.
    Decode,
    /// Another schema version.
    Version,
    /// A NaN or infinite value.
    NonFinite,
    /// A current beyond what the motor driver delivers.
    CurrentRange,
    /// A torque beyond what the motor can give.
    TorqueRange,
    /// A wheel or steering-wheel angle beyond the actuators.
    SteerRange,
    /// A speed or throttle out of range.
    SpeedRange,
    /// A controller name that cannot be used: without a live liveliness token, or with no free
    /// slot.
    Name,
    /// A driver command while another controller owns the driver.
    Owner,
    /// An `answers_tick` the daemon has not published yet, or one too old to answer.
    Tick,
    /// A command on a key that names no sender (`cmd/driver`, `cmd/wheels` of schema 2).
    OldKey,
    /// Another session's nonce, or a sequence number not above the last accepted.
    Replay,
    /// More commands from one controller in one tick than [`MAX_COMMANDS_PER_TICK`].
    Rate,
}

/// Most commands one controller may have accepted per tick (a driver and a wheels command each
/// tick, twice over for a period that jitter squeezed): beyond it, commands are rejected
/// (`Rate`), so that one source cannot grow the tape or the inbox faster than this.
pub const MAX_COMMANDS_PER_TICK: u32 = 4;

impl RejectReason {
    /// Every reason, in the order of [`DiagMsg::rejected`].
    pub const ALL: [RejectReason; 13] = [
        RejectReason::Decode,
        RejectReason::Version,
        RejectReason::NonFinite,
        RejectReason::CurrentRange,
        RejectReason::TorqueRange,
        RejectReason::SteerRange,
        RejectReason::SpeedRange,
        RejectReason::Name,
        RejectReason::Owner,
        RejectReason::Tick,
        RejectReason::OldKey,
        RejectReason::Replay,
        RejectReason::Rate,
    ];

    /// Index into [`RejectReason::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }
}

/// What the daemon refused before a message reached its checks, counted in
/// [`DiagMsg::denied`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Denial {
    /// A message or declaration the access control refused.
    Acl,
    /// A session that failed to open: a bad password or certificate, or a broken handshake.
    Handshake,
    /// A `srv/scenario` request refused.
    Scenario,
}

impl Denial {
    /// Every kind, in the order of [`DiagMsg::denied`].
    pub const ALL: [Denial; 3] = [Denial::Acl, Denial::Handshake, Denial::Scenario];

    /// Index into [`Denial::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }
}

/// Real-time scheduling status.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum RtStatus {
    /// SCHED_FIFO and mlockall in force.
    Fifo,
    /// Refused (or not asked for): ordinary scheduling.
    Normal,
}

/// `secv/<id>/diag` at 10 Hz: loop timing and rejections.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiagMsg {
    /// Schema version.
    pub schema: u16,
    /// Tick at the time of the report.
    pub tick: u64,
    /// Nominal period, ns.
    pub period_ns: u64,
    /// Tick-start lateness percentiles since start, ns: p50, p99, max.
    pub lateness_p50_ns: u64,
    /// See `lateness_p50_ns`.
    pub lateness_p99_ns: u64,
    /// See `lateness_p50_ns`.
    pub lateness_max_ns: u64,
    /// Ticks that started more than one period late.
    pub overruns: u64,
    /// Rejected messages by reason, in the order of [`RejectReason::ALL`].
    pub rejected: [u64; RejectReason::ALL.len()],
    /// Watchdog state.
    pub watchdog: Watchdog,
    /// Real-time status.
    pub rt: RtStatus,
    /// State messages dropped because the publisher fell behind.
    pub state_dropped: u64,
    /// Round trip from a state leaving the tick to the arrival of a command answering it
    /// (`answers_tick`), ns: p50 and p99 since start (0 before any answer).
    pub roundtrip_p50_ns: u64,
    /// See `roundtrip_p50_ns`.
    pub roundtrip_p99_ns: u64,
    /// States the recorder could not take (its ring was full, or it had failed).
    pub record_dropped: u64,
    /// Commands and service requests the tick's inbox had no room for.
    pub inbox_dropped: u64,
    /// Events the tick's event ring had no room for.
    pub event_dropped: u64,
    /// Ticks skipped after a stall longer than the catch-up allows.
    pub skipped: u64,
    /// Queries the service queue had no room for.
    pub srv_dropped: u64,
    /// The recorder failed to write (a full disk): what it had written is finished, nothing
    /// more is recorded, and the daemon exits non-zero when it stops.
    pub recorder_failed: bool,
    /// Denials by kind, in the order of [`Denial::ALL`] (since the process started).
    pub denied: [u64; Denial::ALL.len()],
    /// Log lines held back by the log's rate limit (a count per interval instead of a line per
    /// event), since the process started.
    pub log_suppressed: u64,
}

/// What happened.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum EventKind {
    /// A scenario started.
    ScenarioStart {
        /// Scenario file.
        scenario: String,
    },
    /// The scenario's time ran out or its course was done.
    ScenarioEnd,
    /// The body touched a cone.
    ConeHit {
        /// Cone index.
        cone: u32,
    },
    /// The command stream went silent: controlled stop.
    WatchdogTrip,
    /// Commands arrive again after a trip.
    WatchdogRecovered,
    /// A command was rejected (reported once per reason).
    CommandRejected {
        /// Why.
        reason: RejectReason,
    },
    /// A controller announced itself.
    ControllerJoined {
        /// Its name.
        name: String,
        /// Whether it takes part in lockstep.
        lockstep: bool,
    },
    /// A controller's token went away.
    ControllerLeft {
        /// Its name.
        name: String,
    },
    /// A lockstep member kept the others waiting past the lockstep silence limit: it no longer
    /// holds the world back (its commands still act; a new token makes it a member again).
    LockstepLeft {
        /// Its name.
        name: String,
    },
    /// The server was reset to the start of its scenario.
    Reset,
    /// The recorder could not write (see `DiagMsg::recorder_failed`).
    RecorderFailed {
        /// The error.
        error: String,
    },
    /// A fleet's vehicle started to touch another (on both vehicles' `event` keys).
    Collision {
        /// The other vehicle's id.
        with: String,
    },
    /// In a world split over daemons: the daemon `host` that steps this vehicle went away
    /// (its liveliness token went, or its link was cut); `by`, the daemon that noticed, goes
    /// on with the vehicle where it last reported it.
    VehicleLost {
        /// The daemon that stepped it.
        host: String,
        /// The daemon that says so.
        by: String,
    },
    /// The daemon `host` is back and its states arrive again: `by` meets the vehicle where it
    /// now is.
    VehicleBack {
        /// The daemon that steps it.
        host: String,
        /// The daemon that says so.
        by: String,
    },
}

/// `secv/<id>/event`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EventMsg {
    /// Schema version.
    pub schema: u16,
    /// Tick at which it happened.
    pub tick: u64,
    /// What happened.
    pub kind: EventKind,
}

/// Clock of the daemon.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ClockMode {
    /// Fixed rate against the wall clock.
    Realtime,
    /// Advances only when told.
    Lockstep,
}

/// Reply of `srv/info`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InfoReply {
    /// Schema version.
    pub schema: u16,
    /// Vehicle id.
    pub vehicle_id: String,
    /// Tick rate, Hz.
    pub rate_hz: f64,
    /// Clock.
    pub clock: ClockMode,
    /// Scenario in force.
    pub scenario: String,
    /// Its ground, in a line ([`crate::scenario::GroundSection::describe`]): `flat` for the
    /// flat plane.
    pub ground: String,
    /// Current tick.
    pub tick: u64,
    /// Every vehicle this daemon serves, in its fleet's order (one for a single vehicle): each
    /// answers on its own `secv/<id>/…`.
    pub vehicles: Vec<String>,
}

/// Reply of `srv/params`: the vehicle file in force, as TOML text, its name, and the figures a
/// controller designer needs, derived by the server's own model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParamsReply {
    /// Schema version.
    pub schema: u16,
    /// Parameter set name.
    pub name: String,
    /// The vehicle file's text.
    pub vehicle_toml: String,
    /// Derived figures.
    pub summary: VehicleSummary,
}

/// What a linear single-track model of the vehicle needs, from the server's model at rest.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct VehicleSummary {
    /// Total mass, kg.
    pub mass_kg: f64,
    /// Yaw inertia of the whole vehicle about its mass centre, kg·m².
    pub yaw_inertia_kgm2: f64,
    /// Axle positions ahead of the mass centre (negative behind), m; axle 1 first.
    pub axle_x_m: [f64; 4],
    /// Track of each axle, m.
    pub track_m: [f64; 4],
    /// Static load on each axle (both tires), N.
    pub static_axle_load_n: [f64; 4],
    /// Cornering stiffness of each axle (both tires) at its static load and the road's mu, N/rad.
    pub axle_cornering_stiffness_n_per_rad: [f64; 4],
    /// Road friction of the scenario in force.
    pub mu: f64,
    /// Effective rolling radius at static load, m.
    pub rolling_radius_m: f64,
    /// Motor torque constant, N·m/A.
    pub torque_constant_nm_per_a: f64,
    /// Gear reduction from motor to wheel.
    pub gear_ratio: f64,
    /// Largest motor current, A.
    pub max_current_a: f64,
    /// Steering-wheel angle over the reference wheel angle.
    pub steering_gear_ratio: f64,
    /// Largest wheel angle, rad.
    pub max_wheel_angle_rad: f64,
    /// Tick rate, Hz.
    pub rate_hz: f64,
}

/// Request of `srv/step`: advance `ticks` ticks (lockstep clock only).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct StepRequest {
    /// Schema version.
    pub schema: u16,
    /// Ticks to advance.
    pub ticks: u32,
}

/// Request of `srv/scenario`: load a scenario file (a path on the server's machine).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ScenarioRequest {
    /// Schema version.
    pub schema: u16,
    /// Name of a scenario in the daemon's scenario root (one plain path component, `.toml`
    /// optional); never a path.
    pub path: String,
}

/// Reply of `srv/step`, `srv/reset` and `srv/scenario`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AckReply {
    /// Schema version.
    pub schema: u16,
    /// Tick after the request was carried out.
    pub tick: u64,
    /// Error text when the request was refused.
    pub error: Option<String>,
}

/// When a sensor's measurement was taken and published, and its place in the sensor's stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct SensorStamp {
    /// Schema version.
    pub schema: u16,
    /// The sensor's samples so far, this one included (a lost sample counts: a gap in `seq`
    /// is a dropout).
    pub seq: u64,
    /// Simulated time of the instant the measurement describes, ns.
    pub t_ns: u64,
    /// Simulated time it was published, ns (`t_ns` plus the sensor's lag, on a tick).
    pub t_pub_ns: u64,
}

/// `secv/<id>/sensor/imu`: the inertial sensor in its own axes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct ImuMsg {
    /// When.
    pub stamp: SensorStamp,
    /// Angular rates about the sensor's x, y, z, rad/s.
    pub gyro_radps: [f64; 3],
    /// Specific force (what an accelerometer reads: gravity's reaction included) along the
    /// sensor's x, y, z, m/s².
    pub accel_mps2: [f64; 3],
    /// The magnetometer's heading, rad, in (−π, π], counter-clockwise from the world's x
    /// (east), as the model's yaw.
    pub mag_heading_rad: f64,
}

/// `secv/<id>/sensor/gps`: a fix.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct GpsMsg {
    /// When.
    pub stamp: SensorStamp,
    /// The antenna's position east, north, up in the local frame (the world's x, y, z), m.
    pub enu_m: [f64; 3],
    /// Speed over ground, m/s.
    pub speed_mps: f64,
    /// Course over ground, rad, clockwise from north in [0, 2π), as receivers report it.
    pub course_rad: f64,
}

/// `secv/<id>/sensor/encoders`: the eight wheels' shaft encoders.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct EncodersMsg {
    /// When.
    pub stamp: SensorStamp,
    /// Counts since the run began, wheels in the order 1l 1r … 4r.
    pub counts: [i64; WHEELS],
    /// The speed the counts give over the last period, rad/s: Δcount · 2π / (counts per
    /// revolution · period).
    pub speed_radps: [f64; WHEELS],
}

/// `secv/<id>/sensor/steer_pots`: the steering actuators' potentiometers.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct SteerPotsMsg {
    /// When.
    pub stamp: SensorStamp,
    /// Wheel angles, rad (left positive).
    pub steer_rad: [f64; WHEELS],
}

/// `secv/<id>/sensor/currents`: the motor controllers' current readings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct CurrentsMsg {
    /// When.
    pub stamp: SensorStamp,
    /// Motor currents, A.
    pub current_a: [f64; WHEELS],
}
