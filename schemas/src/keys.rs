//! The Zenoh key space of CONTRACT.md, built in this one place: no other code spells a key.
//!
//! | key | direction |
//! | --- | --- |
//! | `secv/<id>/state` | server → every tick |
//! | `secv/<id>/cmd/<controller>/driver`, `secv/<id>/cmd/<controller>/wheels` | → server |
//! | `secv/<id>/diag` (10 Hz), `secv/<id>/event` | server → |
//! | `secv/<id>/sensor/{imu,gps,encoders,steer_pots,currents}` | server → at each sensor's rate |
//! | `secv/<id>/srv/{info,params,reset,scenario,step}` | queryables |
//! | `secv/<id>/alive/server`, `secv/<id>/alive/{ctl,lockstep}/<name>/<session>` | liveliness |
//!
//! A command's sender is the `<controller>` of its key: the shipped access-control
//! configurations let each user write only its own `cmd/<name>/*` and hold only its own
//! `alive/*/<name>/*` token, so the key is the sender's identity as the transport
//! authenticated it. The keys `cmd/driver` and `cmd/wheels` of schema 2 named no sender; the
//! daemon refuses what arrives on them (`RejectReason::OldKey`).

use std::fmt;

/// Root of every key.
pub const ROOT: &str = "secv";

/// The key segment of a fleet's own keys, `secv/fleet/…`: not a vehicle id.
pub const FLEET: &str = "fleet";

/// A vehicle id: non-empty, of ASCII letters, digits, `-` and `_` (no key-expression syntax).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct VehicleId(String);

/// A vehicle id or controller name that cannot be used in a key.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{0}` is not a valid name: use ASCII letters, digits, `-` and `_`")]
pub struct BadName(pub String);

fn check_name(s: &str) -> Result<(), BadName> {
    if s.is_empty()
        || s.len() > 64
        || !s
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
    {
        Err(BadName(s.to_string()))
    } else {
        Ok(())
    }
}

impl VehicleId {
    /// Checks and wraps an id.
    pub fn new(id: &str) -> Result<Self, BadName> {
        check_name(id)?;
        if id == FLEET {
            return Err(BadName(id.to_string()));
        }
        Ok(VehicleId(id.to_string()))
    }

    /// The id as written.
    pub fn as_str(&self) -> &str {
        &self.0
    }

    fn key(&self, rest: &str) -> String {
        format!("{ROOT}/{}/{rest}", self.0)
    }

    /// `secv/fleet/poses`: every vehicle of a served fleet, its pose and velocity, in one
    /// message (`fleet` is refused as a vehicle id so that no vehicle's keys meet it).
    pub fn fleet_poses() -> String {
        format!("{ROOT}/{FLEET}/poses")
    }

    /// `secv/fleet/states`: every vehicle of a served fleet, its whole state, in one message
    /// per state period.
    pub fn fleet_states() -> String {
        format!("{ROOT}/{FLEET}/states")
    }

    /// `secv/<id>/state`.
    pub fn state(&self) -> String {
        self.key("state")
    }
    /// `secv/<id>/cmd/<controller>/driver`: the driver commands of one controller.
    pub fn cmd_driver(&self, controller: &str) -> Result<String, BadName> {
        check_name(controller)?;
        Ok(self.key(&format!("cmd/{controller}/driver")))
    }
    /// `secv/<id>/cmd/<controller>/wheels`: the wheels commands of one controller.
    pub fn cmd_wheels(&self, controller: &str) -> Result<String, BadName> {
        check_name(controller)?;
        Ok(self.key(&format!("cmd/{controller}/wheels")))
    }
    /// `secv/<id>/cmd/*/driver` or `secv/<id>/cmd/*/wheels`: what the daemon subscribes to.
    pub fn cmd_any(&self, driver: bool) -> String {
        self.key(if driver {
            "cmd/*/driver"
        } else {
            "cmd/*/wheels"
        })
    }
    /// `secv/<id>/cmd/driver` or `secv/<id>/cmd/wheels`, schema 2's keys that named no sender
    /// (refused with `OldKey`).
    pub fn cmd_old(&self, driver: bool) -> String {
        self.key(if driver { "cmd/driver" } else { "cmd/wheels" })
    }
    /// The controller a `cmd/<controller>/{driver,wheels}` key of this vehicle names.
    pub fn sender_of(&self, key: &str) -> Option<String> {
        let rest = key.strip_prefix(&self.key("cmd/"))?;
        let name = rest
            .strip_suffix("/driver")
            .or_else(|| rest.strip_suffix("/wheels"))?;
        check_name(name).ok()?;
        Some(name.to_string())
    }
    /// `secv/<id>/diag`.
    pub fn diag(&self) -> String {
        self.key("diag")
    }
    /// `secv/<id>/event`.
    pub fn event(&self) -> String {
        self.key("event")
    }
    /// `secv/<id>/sensor/<name>`, `name` one of `sensors::SENSOR_NAMES`.
    pub fn sensor(&self, name: &str) -> String {
        self.key(&format!("sensor/{name}"))
    }
    /// `secv/<id>/srv/<service>`.
    pub fn srv(&self, service: Service) -> String {
        self.key(&format!("srv/{service}"))
    }
    /// `secv/<id>/alive/server`.
    pub fn alive_server(&self) -> String {
        self.key("alive/server")
    }
    /// `secv/<id>/alive/ctl/<name>/<session>` for a real-time controller,
    /// `secv/<id>/alive/lockstep/<name>/<session>` for one that takes part in lockstep; the
    /// session nonce as 16 lower-case hex digits.
    pub fn alive_controller(
        &self,
        name: &str,
        lockstep: bool,
        session: u64,
    ) -> Result<String, BadName> {
        check_name(name)?;
        let kind = if lockstep { "lockstep" } else { "ctl" };
        Ok(self.key(&format!("alive/{kind}/{name}/{session:016x}")))
    }
    /// `secv/<id>/alive/**`: everything alive on this vehicle.
    pub fn alive_all(&self) -> String {
        self.key("alive/**")
    }
    /// The controller of an `alive/ctl/<name>/<session>` or `alive/lockstep/<name>/<session>`
    /// key of this vehicle.
    pub fn controller_of(&self, key: &str) -> Option<Alive> {
        let (rest, lockstep) = match key.strip_prefix(&self.key("alive/ctl/")) {
            Some(r) => (r, false),
            None => (key.strip_prefix(&self.key("alive/lockstep/"))?, true),
        };
        let (name, session) = rest.split_once('/')?;
        check_name(name).ok()?;
        if session.len() != 16
            || !session
                .bytes()
                .all(|b| matches!(b, b'0'..=b'9' | b'a'..=b'f'))
        {
            return None;
        }
        Some(Alive {
            name: name.to_string(),
            lockstep,
            session: u64::from_str_radix(session, 16).ok()?,
        })
    }
}

/// A controller's liveliness token, read off its key.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Alive {
    /// Its name.
    pub name: String,
    /// Whether it takes part in lockstep.
    pub lockstep: bool,
    /// Its session nonce, which its commands carry.
    pub session: u64,
}

/// A daemon's name in a world split over several (`serve --own`): the key segment of its
/// `secv/fleet/host/<host>/…` keys, which the access control lets only that daemon write.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct HostName(String);

impl HostName {
    /// Checks and wraps a host name (the characters of a vehicle id).
    pub fn new(name: &str) -> Result<Self, BadName> {
        check_name(name)?;
        Ok(HostName(name.to_string()))
    }

    /// The name as written.
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// `secv/fleet/host/<host>/states`: the states of every vehicle this daemon steps, every
    /// tick, for the other daemons of its world.
    pub fn states(&self) -> String {
        format!("{ROOT}/{FLEET}/host/{}/states", self.0)
    }

    /// `secv/fleet/host/<host>/alive`: the daemon's liveliness token.
    pub fn alive(&self) -> String {
        format!("{ROOT}/{FLEET}/host/{}/alive", self.0)
    }

    /// `secv/fleet/host/<host>/diag`: its loop timing and the age of the others' states.
    pub fn diag(&self) -> String {
        format!("{ROOT}/{FLEET}/host/{}/diag", self.0)
    }

    /// Every host's states.
    pub fn all_states() -> String {
        format!("{ROOT}/{FLEET}/host/*/states")
    }

    /// Every host's diag.
    pub fn all_diag() -> String {
        format!("{ROOT}/{FLEET}/host/*/diag")
    }

    /// Every host's liveliness token.
    pub fn all_alive() -> String {
        format!("{ROOT}/{FLEET}/host/*/alive")
    }

    /// The host a key of [`HostName::all_states`] or [`HostName::all_alive`] names, if it is
    /// one of them and the name is valid.
    pub fn of_key(key: &str) -> Option<HostName> {
        let rest = key.strip_prefix(&format!("{ROOT}/{FLEET}/host/"))?;
        let (name, tail) = rest.split_once('/')?;
        if tail != "states" && tail != "alive" {
            return None;
        }
        HostName::new(name).ok()
    }
}

impl fmt::Display for HostName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

/// Checks a controller name for use in keys and messages.
pub fn check_controller_name(name: &str) -> Result<(), BadName> {
    check_name(name)
}

impl fmt::Display for VehicleId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

/// The server's queryables.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Service {
    /// Schema version, rate, clock, vehicle.
    Info,
    /// Vehicle parameters.
    Params,
    /// Back to the start of the scenario.
    Reset,
    /// Load a scenario.
    Scenario,
    /// Advance N ticks in lockstep.
    Step,
}

impl fmt::Display for Service {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Service::Info => "info",
            Service::Params => "params",
            Service::Reset => "reset",
            Service::Scenario => "scenario",
            Service::Step => "step",
        })
    }
}
