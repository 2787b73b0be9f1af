//! `secv-report`: the validation report of a scenario ([`validate`]), the sensor loop it
//! includes ([`sensor_loop`]) and, with the `plots` feature, its PNG charts ([`plot`]). Built on
//! `secv-sim` alone, so that the command line and the Python package write the same report.

pub use secv_sim as sim;
pub use secv_sim::model;

pub mod platoon;
#[cfg(feature = "plots")]
pub mod plot;
pub mod sensor_loop;
pub mod validate;
