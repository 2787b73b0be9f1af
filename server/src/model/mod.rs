//! The vehicle model: pure, no I/O, no clock, no allocation inside a step, cannot fail.

mod lanes;
pub mod motor;
pub mod params;
mod reference;
pub mod steering;
pub mod tire;
pub mod vehicle;

pub use params::Params;
pub use vehicle::{Drive, Health, Inputs, Outputs, State, StepIsa, Vehicle};
