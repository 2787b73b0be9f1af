//! The vehicle's parameters in SI, derived once from a vehicle file: positions relative to the
//! sprung-mass centre, per-wheel springs, the motor and its table, the tire model.

use secv_schemas::vehicle::{AXLES, TireKind, TireTables, VehicleFile, WHEELS};

use super::motor::{DcMotor, MotorTable};
use super::steering::{AXLE_OF, Actuators, SteeringGeometry};
use super::tire::{MagicFormula, TableTire, TireModel};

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
    /// Derives the parameters from a vehicle file and, for a table tire, its loaded tables.
    ///
    /// # Errors
    /// A table tire without its tables.
    pub fn new(v: &VehicleFile, tables: Option<TireTables>) -> Result<Self, String> {
        let mm = 1e-3;
        let g = GRAVITY_MPS2;
        let cg_x = v.mass.cg_x_from_axle1_mm * mm;
        let cg_y = v.mass.cg_y_mm * mm;
        let cg_h = v.mass.cg_height_mm * mm;
        let axle_x_m: [f64; AXLES] =
            std::array::from_fn(|a| cg_x - v.axles.x_from_axle1_mm[a] * mm);
        let mut wheel_x_m = [0.0; WHEELS];
        let mut wheel_y_m = [0.0; WHEELS];
        let mut roll_centre_height_m = [0.0; WHEELS];
        let mut inv_patch_y_m = [0.0; WHEELS];
        let mut pitch_link_slope = [0.0; WHEELS];
        let wheelbase_m = (v.axles.x_from_axle1_mm[AXLES - 1] - v.axles.x_from_axle1_mm[0]) * mm;
        let mut unsprung_kg = [0.0; WHEELS];
        let mut spring_n_per_m = [0.0; WHEELS];
        let mut damper_n_s_per_m = [0.0; WHEELS];
        for w in 0..WHEELS {
            let a = AXLE_OF[w];
            let side = if w % 2 == 0 { 1.0 } else { -1.0 };
            wheel_x_m[w] = axle_x_m[a];
            wheel_y_m[w] = side * 0.5 * v.axles.track_mm[a] * mm - cg_y;
            roll_centre_height_m[w] = v.axles.roll_center_height_mm[a] * mm;
            inv_patch_y_m[w] = 1.0 / (side * 0.5 * v.axles.track_mm[a] * mm);
            let anti = if axle_x_m[a] > 0.0 {
                -v.suspension.anti_dive
            } else if axle_x_m[a] < 0.0 {
                v.suspension.anti_squat
            } else {
                0.0
            };
            pitch_link_slope[w] = anti * cg_h / wheelbase_m;
            unsprung_kg[w] = 0.5 * v.mass.axle_unsprung_kg[a];
            spring_n_per_m[w] = v.suspension.spring_n_per_mm[a] * 1e3;
            damper_n_s_per_m[w] = v.suspension.damper_kn_s_per_m[a] * 1e3;
        }
        let sprung_kg = v.mass.sprung_kg;
        let total_kg = sprung_kg + unsprung_kg.iter().sum::<f64>();
        // Static share of the sprung weight on each corner: a rigid body on eight equal springs
        // carries heave and pitch; solve the two equations for the corner loads.
        let loads = static_corner_loads(&wheel_x_m, &spring_n_per_m, sprung_kg * g);
        let mut free_length_m = [0.0; WHEELS];
        let mut static_length_m = [0.0; WHEELS];
        for w in 0..WHEELS {
            static_length_m[w] = cg_h - v.axles.wheel_center_height_mm[AXLE_OF[w]] * mm;
            free_length_m[w] = static_length_m[w] + loads[w] / spring_n_per_m[w];
        }
        let yaw_unsprung: f64 = (0..WHEELS)
            .map(|w| unsprung_kg[w] * (wheel_x_m[w].powi(2) + wheel_y_m[w].powi(2)))
            .sum();
        let tire =
            match (v.tire.kind, &v.tire.magic_formula, tables, &v.tire.table) {
                (TireKind::MagicFormula, Some(mf), _, _) => {
                    TireModel::MagicFormula(MagicFormula::new(mf, v.tire.nominal_load_n))
                }
                (TireKind::Table, _, Some(t), Some(sec)) => TireModel::Table(Box::new(
                    TableTire::new(t.fx, t.fy, t.mz, sec, v.tire.nominal_load_n),
                )),
                _ => return Err(format!("{}: tire tables are not loaded", v.path.display())),
            };
        let motor = DcMotor::from_datasheet(&v.motor);
        let motor_table = MotorTable::generate(
            &motor,
            v.motor.table_current_points,
            v.motor.table_speed_points,
        );
        let n = v.drivetrain.gear_ratio;
        let max_wheel_angle_rad = v.steering.max_wheel_angle_deg.to_radians();
        Ok(Params {
            name: v.name.clone(),
            sprung_kg,
            unsprung_kg,
            total_kg,
            inertia_kgm2: [
                v.mass.roll_inertia_kgm2,
                v.mass.pitch_inertia_kgm2,
                v.mass.yaw_inertia_kgm2 + yaw_unsprung,
            ],
            cg_height_m: cg_h,
            wheel_x_m,
            wheel_y_m,
            roll_centre_height_m,
            inv_patch_y_m,
            pitch_link_slope,
            spring_n_per_m,
            damper_n_s_per_m,
            bump_travel_m: v.suspension.bump_travel_mm * mm,
            rebound_travel_m: v.suspension.rebound_travel_mm * mm,
            free_length_m,
            static_length_m,
            tire_k_n_per_m: v.tire.vertical_stiffness_n_per_mm * 1e3,
            tire_c_n_s_per_m: v.tire.vertical_damping_n_s_per_m,
            tire_radius_m: v.tire.unloaded_radius_mm * mm,
            tire_width_m: v.tire.width_mm * mm,
            relaxation_m: [
                v.tire.relaxation_length_x_mm * mm,
                v.tire.relaxation_length_y_mm * mm,
            ],
            carcass_damping_s: v.tire.carcass_damping_s,
            rolling_resistance: v.tire.rolling_resistance,
            tire,
            motor,
            motor_table,
            gear_ratio: n,
            spin_inertia_kgm2: v.drivetrain.wheel_inertia_kgm2 + n * n * v.motor.rotor_inertia_kgm2,
            steering: SteeringGeometry {
                wheel_x_m,
                wheel_y_m,
                axle_x_m,
                gear_ratio: v.steering.gear_ratio,
                max_wheel_angle_rad,
            },
            actuators: Actuators {
                time_constant_s: v.steering.actuator_time_constant_s,
                rate_limit_radps: v.steering.actuator_rate_limit_deg_s.to_radians(),
                max_angle_rad: max_wheel_angle_rad,
            },
            body_size_m: [
                v.body.length_mm * mm,
                v.body.width_mm * mm,
                v.body.height_mm * mm,
            ],
            body_front_x_m: cg_x + v.body.front_overhang_mm * mm,
        })
    }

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
fn static_corner_loads(x: &[f64; WHEELS], k: &[f64; WHEELS], weight_n: f64) -> [f64; WHEELS] {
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
