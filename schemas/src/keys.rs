//! The Zenoh key space of CONTRACT.md, built in this one place: no other code spells a key.
//!
//! | key | direction |
//! | --- | --- |
//! | `secv/<id>/state` | server → every tick |
//! | `secv/<id>/cmd/driver`, `secv/<id>/cmd/wheels` | → server |
//! | `secv/<id>/diag` (10 Hz), `secv/<id>/event` | server → |
//! | `secv/<id>/srv/{info,params,reset,scenario,step}` | queryables |
//! | `secv/<id>/alive/server`, `secv/<id>/alive/{ctl,lockstep}/<name>` | liveliness |

use std::fmt;

/// Root of every key.
pub const ROOT: &str = "secv";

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
        Ok(VehicleId(id.to_string()))
    }

    /// The id as written.
    pub fn as_str(&self) -> &str {
        &self.0
    }

    fn key(&self, rest: &str) -> String {
        format!("{ROOT}/{}/{rest}", self.0)
    }

    /// `secv/<id>/state`.
    pub fn state(&self) -> String {
        self.key("state")
    }
    /// `secv/<id>/cmd/driver`.
    pub fn cmd_driver(&self) -> String {
        self.key("cmd/driver")
    }
    /// `secv/<id>/cmd/wheels`.
    pub fn cmd_wheels(&self) -> String {
        self.key("cmd/wheels")
    }
    /// `secv/<id>/diag`.
    pub fn diag(&self) -> String {
        self.key("diag")
    }
    /// `secv/<id>/event`.
    pub fn event(&self) -> String {
        self.key("event")
    }
    /// `secv/<id>/srv/<service>`.
    pub fn srv(&self, service: Service) -> String {
        self.key(&format!("srv/{service}"))
    }
    /// `secv/<id>/alive/server`.
    pub fn alive_server(&self) -> String {
        self.key("alive/server")
    }
    /// `secv/<id>/alive/ctl/<name>` for a real-time controller, `secv/<id>/alive/lockstep/<name>`
    /// for one that takes part in lockstep.
    pub fn alive_controller(&self, name: &str, lockstep: bool) -> Result<String, BadName> {
        check_name(name)?;
        let kind = if lockstep { "lockstep" } else { "ctl" };
        Ok(self.key(&format!("alive/{kind}/{name}")))
    }
    /// `secv/<id>/alive/**`: everything alive on this vehicle.
    pub fn alive_all(&self) -> String {
        self.key("alive/**")
    }
    /// The controller of an `alive/ctl/<name>` or `alive/lockstep/<name>` key of this vehicle:
    /// its name, and whether it takes part in lockstep.
    pub fn controller_of(&self, key: &str) -> Option<(String, bool)> {
        let (rest, lockstep) = match key.strip_prefix(&self.key("alive/ctl/")) {
            Some(r) => (r, false),
            None => (key.strip_prefix(&self.key("alive/lockstep/"))?, true),
        };
        check_name(rest).ok()?;
        Some((rest.to_string(), lockstep))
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
