//! `secv-model`: the SECV vehicle model. Pure: no I/O, no clock, no serialisation, no
//! allocation inside a step, and it cannot fail. It depends on nalgebra alone, so that "the
//! model knows nothing of zenoh, files or clocks" is a fact the compiler keeps; the conversion
//! from a vehicle file lives in `secv-server`'s `sim`.
//!
//! [`vehicle::Vehicle`] is the model and its fast step; `reference.rs` the same physics written
//! for a reader; [`params::Params`] what the model knows about the vehicle, in SI.
#![deny(missing_docs)]

/// Wheels of the SECV, numbered front to back, left before right (1l 1r 2l 2r ...).
pub const WHEELS: usize = 8;
/// Axles of the SECV.
pub const AXLES: usize = 4;

pub mod ground;
mod lanes;
pub mod motor;
pub mod params;
mod reference;
pub mod steering;
mod step;
pub mod tire;
pub mod vehicle;

pub use ground::Ground;
pub use params::Params;
pub use steering::SteeringMode;
pub use vehicle::{Drive, Health, Inputs, Outputs, State, StepIsa, Vehicle};
