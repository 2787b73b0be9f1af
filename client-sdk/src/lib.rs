//! `secv-client`: the SDK through which controllers join a running `secv-server`.
//!
//! A controller connects to the daemon over Zenoh, reads the vehicle's state every tick, and
//! sends driver commands (speed, steering-wheel angle, steering mode) and per-wheel commands
//! (currents or torques added to or overriding the powertrain's, wheel-angle overrides). It
//! announces itself with a liveliness token; in lockstep it answers every state it receives and
//! the daemon waits for it.
//!
//! ```no_run
//! use secv_client::{Config, Vehicle};
//! use secv_schemas::wire::{SpeedCmd, WireSteeringMode};
//!
//! # fn main() -> Result<(), secv_client::Error> {
//! let car = Vehicle::connect(&Config::new("my-driver"), "secv")?;
//! loop {
//!     let s = car.recv_state(std::time::Duration::from_secs(1))?;
//!     // Hold 1 km/h and steer gently left.
//!     car.send_driver(SpeedCmd::TargetMps(1.0 / 3.6), 0.2, WireSteeringMode::FrontTwoAxle, Some(s.tick))?;
//! }
//! # }
//! ```
#![deny(missing_docs)]

pub mod control;
pub mod estimate;
pub mod platoon;

use std::path::PathBuf;
use std::time::{Duration, Instant};

use secv_schemas::SCHEMA_VERSION;
use secv_schemas::keys::{Service, VehicleId};
use secv_schemas::vehicle::WHEELS;
use secv_schemas::wire::{
    self, AckReply, DriverCmd, InfoReply, ParamsReply, ScenarioRequest, SpeedCmd, StateMsg,
    StepRequest, WheelCmd, WheelsCmd, WireError, WireSteeringMode,
};
use zenoh::Wait;
use zenoh::handlers::{RingChannel, RingChannelHandler};
use zenoh::qos::{CongestionControl, Priority};
use zenoh::sample::Sample;

/// What can go wrong talking to the daemon.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The Zenoh session failed.
    #[error("zenoh: {0}")]
    Zenoh(String),
    /// A name that cannot be used in a key.
    #[error(transparent)]
    Name(#[from] secv_schemas::keys::BadName),
    /// A message from the daemon that does not decode.
    #[error("message from the daemon: {0}")]
    Wire(#[from] WireError),
    /// Nothing arrived in time.
    #[error("timed out waiting for {0}")]
    Timeout(&'static str),
    /// The daemon refused a request.
    #[error("refused: {0}")]
    Refused(String),
}

fn zerr(e: zenoh::Error) -> Error {
    Error::Zenoh(e.to_string())
}

/// Result of the SDK.
pub type Result<T> = std::result::Result<T, Error>;

/// How to connect.
#[derive(Debug, Clone)]
pub struct Config {
    /// Controller name: its liveliness token and the `controller` field of its commands.
    pub name: String,
    /// Zenoh endpoint of the daemon (default `tcp/127.0.0.1:7447`).
    pub connect: String,
    /// A Zenoh configuration file (JSON5) instead of the built-in one; `connect` still applies.
    pub zenoh_config: Option<PathBuf>,
    /// Take part in lockstep: the daemon waits for this controller's answer to every state.
    pub lockstep: bool,
    /// States kept when the controller reads slower than they come (oldest dropped first).
    pub state_buffer: usize,
    /// Lockstep: the controller answers every `period_ticks`-th state and the daemon runs that
    /// many ticks per answer (1: every tick; 5: a 200 Hz controller on the 1 kHz daemon).
    pub period_ticks: u32,
}

impl Config {
    /// A real-time controller named `name` connecting to the daemon's default endpoint.
    pub fn new(name: &str) -> Self {
        Config {
            name: name.to_string(),
            connect: "tcp/127.0.0.1:7447".into(),
            zenoh_config: None,
            lockstep: false,
            state_buffer: 4096,
            period_ticks: 1,
        }
    }

    /// The Zenoh configuration: a peer that connects to `connect`, retrying quickly so that a
    /// restarted daemon is found again within a second. Without a configuration file it also
    /// listens on nothing and scouts for nothing (multicast and gossip off), like the shipped
    /// `ops/zenoh/peer-*.json5`: a controller talks to the daemon only, opens no port on its
    /// machine, and has no direct link to other controllers, so that one that stops reading
    /// cannot hold up another (measured: with gossip's peer-to-peer links, a stopped
    /// subscriber's lease expiry stalled another subscriber's session for 40-48 ms).
    pub fn zenoh(&self) -> Result<zenoh::Config> {
        let mut c = match &self.zenoh_config {
            Some(f) => zenoh::Config::from_file(f).map_err(zerr)?,
            None => {
                let mut c = zenoh::Config::default();
                for (k, v) in [
                    ("scouting/multicast/enabled", "false"),
                    ("scouting/gossip/enabled", "false"),
                    ("listen/endpoints", "[]"),
                ] {
                    c.insert_json5(k, v).map_err(zerr)?;
                }
                c
            }
        };
        let set = |c: &mut zenoh::Config, k: &str, v: &str| c.insert_json5(k, v).map_err(zerr);
        set(
            &mut c,
            "connect/endpoints",
            &format!("[\"{}\"]", self.connect),
        )?;
        set(&mut c, "connect/timeout_ms", "5000")?;
        set(&mut c, "connect/exit_on_failure", "false")?;
        set(
            &mut c,
            "connect/retry",
            "{ period_init_ms: 100, period_max_ms: 500, period_increase_factor: 2 }",
        )?;
        Ok(c)
    }
}

/// A sensor's message type and the name of its key (`secv/<id>/sensor/<name>`).
pub trait SensorMessage: serde::de::DeserializeOwned {
    /// The sensor's name.
    const NAME: &'static str;
}

impl SensorMessage for secv_schemas::wire::ImuMsg {
    const NAME: &'static str = "imu";
}
impl SensorMessage for secv_schemas::wire::GpsMsg {
    const NAME: &'static str = "gps";
}
impl SensorMessage for secv_schemas::wire::EncodersMsg {
    const NAME: &'static str = "encoders";
}
impl SensorMessage for secv_schemas::wire::SteerPotsMsg {
    const NAME: &'static str = "steer_pots";
}
impl SensorMessage for secv_schemas::wire::CurrentsMsg {
    const NAME: &'static str = "currents";
}

/// One sensor's measurements as the daemon publishes them, newest kept when the buffer fills.
pub struct SensorStream<M> {
    sub: zenoh::pubsub::Subscriber<RingChannelHandler<Sample>>,
    _message: std::marker::PhantomData<M>,
}

impl<M: SensorMessage> SensorStream<M> {
    /// The next measurement, waiting at most `timeout`.
    pub fn recv(&self, timeout: Duration) -> Result<M> {
        match self.sub.recv_timeout(timeout).map_err(zerr)? {
            Some(s) => Ok(wire::decode(&s.payload().to_bytes())?),
            None => Err(Error::Timeout("a sensor measurement")),
        }
    }

    /// A measurement already received, if any.
    pub fn try_recv(&self) -> Result<Option<M>> {
        match self.sub.try_recv().map_err(zerr)? {
            Some(s) => Ok(Some(wire::decode(&s.payload().to_bytes())?)),
            None => Ok(None),
        }
    }
}

/// A connection to one vehicle of a running daemon.
pub struct Vehicle {
    session: zenoh::Session,
    id: VehicleId,
    name: String,
    lockstep: bool,
    period_ticks: u32,
    states: zenoh::pubsub::Subscriber<RingChannelHandler<Sample>>,
    driver: zenoh::pubsub::Publisher<'static>,
    wheels: zenoh::pubsub::Publisher<'static>,
    token: Option<zenoh::liveliness::LivelinessToken>,
    /// This connection's session nonce, which its token and every command carry.
    nonce: u64,
    /// The last command's sequence number.
    seq: std::sync::atomic::AtomicU64,
}

impl Vehicle {
    /// Connects to vehicle `id` and announces the controller.
    pub fn connect(config: &Config, id: &str) -> Result<Self> {
        let id = VehicleId::new(id)?;
        let session = zenoh::open(config.zenoh()?).wait().map_err(zerr)?;
        // The session's nonce is its Zenoh id's first 64 bits: random, and new with every
        // session, so that the daemon tells this connection's commands from bytes recorded in
        // another (it is an identifier, not a secret: who may write the keys is the ACL's).
        let zid = session.zid().to_le_bytes();
        let nonce = u64::from_le_bytes(std::array::from_fn(|i| zid[i]));
        let key = id.alive_controller(&config.name, config.lockstep, nonce)?;
        let states = session
            .declare_subscriber(id.state())
            .with(RingChannel::new(config.state_buffer.max(1)))
            .wait()
            .map_err(zerr)?;
        // Commands: a stale command is worth less than a fresh one, so drop under congestion;
        // RealTime priority and express to get through ahead of bulk traffic without batching.
        let cmd_pub = |k: String| {
            session
                .declare_publisher(k)
                .congestion_control(CongestionControl::Drop)
                .priority(Priority::RealTime)
                .express(true)
                .wait()
                .map_err(zerr)
        };
        let driver = cmd_pub(id.cmd_driver(&config.name)?)?;
        let wheels = cmd_pub(id.cmd_wheels(&config.name)?)?;
        let token = Some(
            session
                .liveliness()
                .declare_token(key)
                .wait()
                .map_err(zerr)?,
        );
        Ok(Vehicle {
            session,
            id,
            name: config.name.clone(),
            lockstep: config.lockstep,
            period_ticks: config.period_ticks.max(1),
            states,
            driver,
            wheels,
            token,
            nonce,
            seq: std::sync::atomic::AtomicU64::new(0),
        })
    }

    /// This connection's session nonce (its liveliness token's last chunk).
    pub fn session_nonce(&self) -> u64 {
        self.nonce
    }

    fn next_seq(&self) -> u64 {
        self.seq.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1
    }

    /// The controller's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The controller's period, ticks.
    pub fn period_ticks(&self) -> u32 {
        self.period_ticks
    }

    /// Whether this controller takes part in lockstep.
    pub fn is_lockstep(&self) -> bool {
        self.lockstep
    }

    /// Waits for the daemon's liveliness token (it is serving this vehicle).
    pub fn wait_for_server(&self, timeout: Duration) -> Result<()> {
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            let replies = self
                .session
                .liveliness()
                .get(self.id.alive_server())
                .timeout(Duration::from_millis(500))
                .wait()
                .map_err(zerr)?;
            if replies
                .recv_timeout(Duration::from_millis(600))
                .ok()
                .flatten()
                .is_some()
            {
                return Ok(());
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        Err(Error::Timeout("the server's liveliness token"))
    }

    /// Subscribes to one of the vehicle's sensors (`vehicle.recv_sensor::<ImuMsg>(64)`),
    /// keeping the newest `buffer` measurements; the scenario must fit it (`[sensors]`).
    pub fn recv_sensor<M: SensorMessage>(&self, buffer: usize) -> Result<SensorStream<M>> {
        let sub = self
            .session
            .declare_subscriber(self.id.sensor(M::NAME))
            .with(RingChannel::new(buffer.max(1)))
            .wait()
            .map_err(zerr)?;
        Ok(SensorStream {
            sub,
            _message: std::marker::PhantomData,
        })
    }

    /// The next state, waiting at most `timeout`.
    pub fn recv_state(&self, timeout: Duration) -> Result<StateMsg> {
        match self.states.recv_timeout(timeout).map_err(zerr)? {
            Some(s) => Ok(wire::decode(&s.payload().to_bytes())?),
            None => Err(Error::Timeout("a state")),
        }
    }

    /// The next state as raw bytes (as published), waiting at most `timeout`.
    pub fn recv_state_bytes(&self, timeout: Duration) -> Result<Vec<u8>> {
        match self.states.recv_timeout(timeout).map_err(zerr)? {
            Some(s) => Ok(s.payload().to_bytes().into_owned()),
            None => Err(Error::Timeout("a state")),
        }
    }

    /// The next state (async).
    pub async fn next_state(&self) -> Result<StateMsg> {
        let s = self.states.recv_async().await.map_err(zerr)?;
        Ok(wire::decode(&s.payload().to_bytes())?)
    }

    /// A state already received, if any.
    pub fn try_state(&self) -> Result<Option<StateMsg>> {
        match self.states.try_recv().map_err(zerr)? {
            Some(s) => Ok(Some(wire::decode(&s.payload().to_bytes())?)),
            None => Ok(None),
        }
    }

    /// The newest state received, skipping older ones, waiting at most `timeout` for one.
    pub fn latest_state(&self, timeout: Duration) -> Result<StateMsg> {
        let mut s = self.recv_state(timeout)?;
        while let Some(newer) = self.try_state()? {
            s = newer;
        }
        Ok(s)
    }

    /// Sends a driver command; `answers` is the tick of the state it answers (lockstep).
    pub fn send_driver(
        &self,
        speed: SpeedCmd,
        steering_wheel_rad: f64,
        mode: WireSteeringMode,
        answers: Option<u64>,
    ) -> Result<()> {
        let m = DriverCmd {
            schema: SCHEMA_VERSION,
            session: self.nonce,
            seq: self.next_seq(),
            answers_tick: answers,
            period_ticks: self.period_ticks,
            speed,
            steering_wheel_rad,
            mode,
        };
        self.driver.put(wire::encode(&m)).wait().map_err(zerr)
    }

    /// Sends a wheels command; `answers` is the tick of the state it answers (lockstep).
    pub fn send_wheels(&self, wheels: [WheelCmd; WHEELS], answers: Option<u64>) -> Result<()> {
        let m = WheelsCmd {
            schema: SCHEMA_VERSION,
            session: self.nonce,
            seq: self.next_seq(),
            answers_tick: answers,
            period_ticks: self.period_ticks,
            wheels,
        };
        self.wheels.put(wire::encode(&m)).wait().map_err(zerr)
    }

    /// Answers the state of `tick` without commanding anything (lockstep).
    pub fn answer(&self, tick: u64) -> Result<()> {
        self.send_wheels([WheelCmd::NONE; WHEELS], Some(tick))
    }

    fn query(
        &self,
        service: Service,
        payload: Option<Vec<u8>>,
        timeout: Duration,
    ) -> Result<Vec<u8>> {
        let mut get = self.session.get(self.id.srv(service)).timeout(timeout);
        if let Some(p) = payload {
            get = get.payload(p);
        }
        let replies = get.wait().map_err(zerr)?;
        match replies
            .recv_timeout(timeout + Duration::from_millis(100))
            .map_err(zerr)?
        {
            Some(r) => match r.into_result() {
                Ok(sample) => Ok(sample.payload().to_bytes().into_owned()),
                Err(e) => Err(Error::Refused(
                    String::from_utf8_lossy(&e.payload().to_bytes()).into_owned(),
                )),
            },
            None => Err(Error::Timeout("a reply")),
        }
    }

    fn ack(&self, service: Service, payload: Option<Vec<u8>>, timeout: Duration) -> Result<u64> {
        let a: AckReply = wire::decode(&self.query(service, payload, timeout)?)?;
        match a.error {
            Some(e) => Err(Error::Refused(e)),
            None => Ok(a.tick),
        }
    }

    /// Schema version, rate, clock, scenario and tick of the daemon.
    pub fn info(&self) -> Result<InfoReply> {
        Ok(wire::decode(&self.query(
            Service::Info,
            None,
            Duration::from_secs(5),
        )?)?)
    }

    /// The vehicle file in force.
    pub fn params(&self) -> Result<ParamsReply> {
        Ok(wire::decode(&self.query(
            Service::Params,
            None,
            Duration::from_secs(5),
        )?)?)
    }

    /// Back to the start of the scenario; returns the tick after the reset.
    pub fn reset(&self) -> Result<u64> {
        self.ack(Service::Reset, None, Duration::from_secs(10))
    }

    /// Loads a scenario of the daemon's scenario root by name (`"dlc-2kmh"` or
    /// `"dlc-2kmh.toml"`; the daemon's `--scenario-root`, by default the folder of its
    /// `--scenario`); returns the tick after the swap. The daemon reads nothing outside its root
    /// and says only that a request was refused, not why: that is in its log.
    pub fn load_scenario(&self, name: &str) -> Result<u64> {
        let req = ScenarioRequest {
            schema: SCHEMA_VERSION,
            path: name.to_string(),
        };
        self.ack(
            Service::Scenario,
            Some(wire::encode(&req)),
            Duration::from_secs(10),
        )
    }

    /// Advances a lockstep daemon `ticks` ticks; returns the tick reached.
    pub fn step(&self, ticks: u32) -> Result<u64> {
        let req = StepRequest {
            schema: SCHEMA_VERSION,
            ticks,
        };
        self.ack(
            Service::Step,
            Some(wire::encode(&req)),
            Duration::from_secs(30),
        )
    }

    /// Withdraws the liveliness token and closes the session.
    pub fn close(mut self) -> Result<()> {
        if let Some(t) = self.token.take() {
            t.undeclare().wait().map_err(zerr)?;
        }
        self.session.close().wait().map_err(zerr)
    }
}
