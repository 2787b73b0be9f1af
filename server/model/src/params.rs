//! The vehicle's parameters in SI: positions relative to the sprung-mass centre, per-wheel
//! springs, the motor and its table, the tire model. (`secv-server`'s `sim::params_of` derives
//! them from a vehicle file.)

use crate::WHEELS;

use super::motor::{DcMotor, MotorTable};
use super::steering::{Actuators, SteeringGeometry};
use super::tire::TireModel;

/// Standard gravity, m/s².
pub const GRAVITY_MPS2: f64 = 9.80665;

/// Everything the model needs to know about the vehicle, in SI.
#[derive(Debug, Clone)]
pub struct Params {
    /// Name of the parameter set.
    pub name: String,
    /// Sprung mass, kg.
    pub sprung_kg: f64,
    /// Unsprung mass of each wheel (half its axle's), kg.
    pub unsprung_kg: [f64; WHEELS],
    /// Sprung plus unsprung mass, kg.
    pub total_kg: f64,
    /// Roll and pitch inertias of the sprung mass, and yaw inertia of the whole vehicle (the
    /// unsprung masses turn with the body in yaw), kg·m².
    pub inertia_kgm2: [f64; 3],
    /// Sprung-mass centre height at rest, m.
    pub cg_height_m: f64,
    /// Wheel positions ahead of (x) and left of (y) the sprung-mass centre, m.
    pub wheel_x_m: [f64; WHEELS],
    /// See `wheel_x_m`.
    pub wheel_y_m: [f64; WHEELS],
    /// Height of each wheel's roll centre above the ground, m. The wheel's link carries the
    /// tire's lateral force along the line from the contact patch through the roll centre (on
    /// the vehicle's centre line), so a lateral force moves load between the wheel and the body
    /// through the link itself: the geometric load transfer.
    pub roll_centre_height_m: [f64; WHEELS],
    /// Inverse of each contact patch's lateral distance from the vehicle's centre line (positive
    /// on the left), 1/m: the lever of the link's vertical reaction in roll.
    pub inv_patch_y_m: [f64; WHEELS],
    /// Slope of each wheel's link in pitch (vertical reaction on the body per newton of
    /// longitudinal force through the link): `-anti_dive · h_cg / wheelbase` ahead of the
    /// sprung-mass centre, `anti_squat · h_cg / wheelbase` behind it, 0 by default.
    pub pitch_link_slope: [f64; WHEELS],
    /// Spring rate at each wheel, N/m.
    pub spring_n_per_m: [f64; WHEELS],
    /// Damper rate at each wheel, N·s/m.
    pub damper_n_s_per_m: [f64; WHEELS],
    /// Suspension travel to the bump stop from static, m.
    pub bump_travel_m: f64,
    /// Suspension travel to the rebound stop from static, m.
    pub rebound_travel_m: f64,
    /// Free length of each suspension: vertical distance from the body attachment (at the
    /// sprung-mass centre's height) to the wheel centre with the spring unloaded, m.
    pub free_length_m: [f64; WHEELS],
    /// Static length of each suspension under its share of the sprung weight, m.
    pub static_length_m: [f64; WHEELS],
    /// Tire vertical stiffness, N/m.
    pub tire_k_n_per_m: f64,
    /// Tire vertical damping, N·s/m.
    pub tire_c_n_s_per_m: f64,
    /// Unloaded tire radius, m.
    pub tire_radius_m: f64,
    /// Tread width, m.
    pub tire_width_m: f64,
    /// Relaxation lengths (longitudinal, lateral), m.
    pub relaxation_m: [f64; 2],
    /// Carcass damping time of the transient slip, s.
    pub carcass_damping_s: f64,
    /// Rolling-resistance coefficient.
    pub rolling_resistance: f64,
    /// Horizontal tire force law.
    pub tire: TireModel,
    /// Motor constants.
    pub motor: DcMotor,
    /// The seed's torque(current, speed) table.
    pub motor_table: MotorTable,
    /// Motor turns per wheel turn.
    pub gear_ratio: f64,
    /// Spin inertia seen at the wheel: wheel plus gear-reflected rotor, kg·m².
    pub spin_inertia_kgm2: f64,
    /// Steering geometry.
    pub steering: SteeringGeometry,
    /// Steering actuators.
    pub actuators: Actuators,
    /// Body outer size (length, width, height), m, and front of the body ahead of the
    /// sprung-mass centre, m.
    pub body_size_m: [f64; 3],
    /// See `body_size_m`.
    pub body_front_x_m: f64,
}

impl Params {
    /// Static load on each tire at rest, N: its share of the sprung weight plus its own weight.
    pub fn static_wheel_loads_n(&self) -> [f64; WHEELS] {
        let s = static_corner_loads(
            &self.wheel_x_m,
            &self.spring_n_per_m,
            self.sprung_kg * GRAVITY_MPS2,
        );
        std::array::from_fn(|w| s[w] + self.unsprung_kg[w] * GRAVITY_MPS2)
    }

    /// Largest motor current the drive accepts, A.
    pub fn max_current_a(&self) -> f64 {
        self.motor.max_current_a
    }
}

/// Loads on springs in parallel under a rigid body of weight `weight_n` whose centre is at x = 0:
/// heave `z` and pitch `θ` with `F_i = k_i·(z − x_i·θ)`, `ΣF = W`, `Σ F_i·x_i = 0`.
pub fn static_corner_loads(x: &[f64; WHEELS], k: &[f64; WHEELS], weight_n: f64) -> [f64; WHEELS] {
    let (mut s0, mut s1, mut s2) = (0.0, 0.0, 0.0);
    for w in 0..WHEELS {
        s0 += k[w];
        s1 += k[w] * x[w];
        s2 += k[w] * x[w] * x[w];
    }
    // [s0 -s1; s1 -s2] [z; θ] = [W; 0]
    let det = -s0 * s2 + s1 * s1;
    let z = (-s2 * weight_n) / det;
    let th = (-s1 * weight_n) / det;
    std::array::from_fn(|w| k[w] * (z - x[w] * th))
}
