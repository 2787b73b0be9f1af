//! `secv-server`: the SECV vehicle model and the programs around it.
//!
//! [`model`] (the crate `secv-model`, re-exported) is the vehicle, a pure function of state,
//! parameters and inputs. [`sim`] builds a
//! model from a scenario and drives it with the scenario's built-in driver; [`csv`] writes its
//! signals; [`serve`] is the 1 kHz daemon and its Zenoh front. The binary `secv-server` puts these behind the command line of CONTRACT.md.

pub use secv_model as model;
pub use secv_sensors as sensors;

pub mod check;
pub use secv_sim::csv;
#[cfg(feature = "mcap")]
pub mod export;
pub mod fleet_run;
#[cfg(feature = "plots")]
pub use secv_report::plot;
pub mod record;
pub mod replay;
pub use secv_report::platoon;
pub use secv_report::sensor_loop;
pub use secv_sim::sensor_csv;
pub mod serve;
pub use secv_report::validate;
pub use secv_sim as sim;
