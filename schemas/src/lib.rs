//! `secv-schemas`: the types that cross a boundary of secv — vehicle files, scenario files and tire
//! tables today, wire messages and key expressions as the daemon grows.
//!
//! Every loader refuses what cannot be right and says where: the file, the key and the reason.
//!
//! ```no_run
//! use std::path::Path;
//! use secv_schemas::scenario::ScenarioFile;
//!
//! let scenario = ScenarioFile::load(Path::new("scenarios/dlc-1kmh.toml"))?;
//! let vehicle = scenario.load_vehicle()?;
//! println!("{} on mu {}", vehicle.name, scenario.road.mu);
//! # Ok::<(), secv_schemas::LoadError>(())
//! ```
#![deny(missing_docs)]

mod error;
pub mod keys;
pub mod measured;
pub mod report;
pub mod scenario;
pub mod sensors;
pub mod tape;
pub mod tire_table;
pub mod vehicle;
pub mod wire;

pub use error::{LoadError, Problem};

/// Version of the file formats and wire messages; bumped on any incompatible change.
/// 3: commands name their sender by key (`cmd/<controller>/…`), carry the session nonce of its
/// token and a sequence number; diag counts denials. 4: a tape's world carries the bytes of the
/// height map its scenario's ground names. 5: each wheel's state carries the ground's height
/// and friction under it; a tape's world carries the sensors' preset; sensor messages. 6:
/// `srv/info` lists the vehicles served; a fleet's states in one message (a split world's
/// messages and events since are additions: what version 6 wrote decodes the same).
pub const SCHEMA_VERSION: u16 = 6;
