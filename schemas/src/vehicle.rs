//! The vehicle file (`scenarios/vehicles/*.toml`): every measured and chosen parameter of the SECV,
//! with the unit in each key's name, and its loader.
//!
//! These are the file's own units (mm, N/mm, rpm, deg) so that the file reads like the seed's
//! Table 1 and Table 2; the server converts them to SI once, at load time.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::error::{Checker, LoadError, read_toml};

/// Number of axles of the SECV.
pub const AXLES: usize = 4;
/// Number of wheels of the SECV.
pub const WHEELS: usize = 8;
/// Wheel names in the order used everywhere: axle 1 is the front axle, `l` is left.
pub const WHEEL_NAMES: [&str; WHEELS] = ["1l", "1r", "2l", "2r", "3l", "3r", "4l", "4r"];

/// A whole vehicle file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleFile {
    /// Human-readable name of this parameter set.
    pub name: String,
    /// Masses, inertias and centre of mass.
    pub mass: MassSection,
    /// Outer dimensions of the body.
    pub body: BodySection,
    /// Axle positions and per-axle geometry.
    pub axles: AxleSection,
    /// Springs and dampers.
    pub suspension: SuspensionSection,
    /// Tires.
    pub tire: TireSection,
    /// The eight DC motors (all alike).
    pub motor: MotorSection,
    /// Gearbox and wheel rotation.
    pub drivetrain: DrivetrainSection,
    /// Steering gear and actuators.
    pub steering: SteeringSection,
    /// Folder of the file, to resolve relative paths inside it (tire tables).
    #[serde(skip)]
    pub folder: PathBuf,
    /// The file itself.
    #[serde(skip)]
    pub path: PathBuf,
}

/// Masses, inertias and the sprung mass's centre (Table 1).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MassSection {
    /// Total mass including axles and wheels, kg.
    pub total_kg: f64,
    /// Sprung mass, kg.
    pub sprung_kg: f64,
    /// Per axle, the sum of the left and right wheels' and the axle's mass, kg.
    pub axle_unsprung_kg: [f64; AXLES],
    /// Sprung-mass roll inertia about its centre, kg·m².
    pub roll_inertia_kgm2: f64,
    /// Sprung-mass pitch inertia about its centre, kg·m².
    pub pitch_inertia_kgm2: f64,
    /// Sprung-mass yaw inertia about its centre, kg·m².
    pub yaw_inertia_kgm2: f64,
    /// Sprung-mass centre behind the first axle, mm.
    pub cg_x_from_axle1_mm: f64,
    /// Sprung-mass centre lateral offset (left positive), mm.
    pub cg_y_mm: f64,
    /// Sprung-mass centre height above the ground at rest, mm.
    pub cg_height_mm: f64,
}

/// Outer dimensions of the body, used for drawing, cone strikes and plausibility checks.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodySection {
    /// Overall length, mm.
    pub length_mm: f64,
    /// Overall width, mm.
    pub width_mm: f64,
    /// Overall height, mm.
    pub height_mm: f64,
    /// Front of the body ahead of the first axle, mm.
    pub front_overhang_mm: f64,
}

/// Axle positions and per-axle geometry (Table 1).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxleSection {
    /// Axle positions behind the first axle, mm.
    pub x_from_axle1_mm: [f64; AXLES],
    /// Track width per axle, mm.
    pub track_mm: [f64; AXLES],
    /// Wheel-centre height at rest per axle, mm.
    pub wheel_center_height_mm: [f64; AXLES],
    /// Roll-centre height per axle, mm.
    pub roll_center_height_mm: [f64; AXLES],
}

/// Springs and dampers, one per wheel, given per axle (Table 1).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuspensionSection {
    /// Spring rate at the wheel per axle, N/mm.
    pub spring_n_per_mm: [f64; AXLES],
    /// Damping coefficient at the wheel per axle, kN·s/m.
    pub damper_kn_s_per_m: [f64; AXLES],
    /// Travel from the static position to the bump stop (compression), mm.
    pub bump_travel_mm: f64,
    /// Travel from the static position to the rebound stop (extension), mm.
    pub rebound_travel_mm: f64,
    /// Anti-dive of the axles ahead of the sprung-mass centre, as a fraction in the two-axle
    /// convention: each such wheel's link carries its longitudinal force along a line sloping at
    /// `anti_dive · h_cg / wheelbase`, so that a braking force lifts the body there instead of
    /// compressing the spring. 0 (the default) sends the whole pitch moment through the springs.
    #[serde(default)]
    pub anti_dive: f64,
    /// Anti-squat of the axles behind the sprung-mass centre, as `anti_dive` for a driving force.
    #[serde(default)]
    pub anti_squat: f64,
}

/// Which horizontal tire model to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TireKind {
    /// Pacejka Magic Formula with the coefficients of `[tire.magic_formula]`.
    MagicFormula,
    /// Force-against-slip tables at several loads, read from the CSV files of `[tire.table]`.
    Table,
}

/// Tire vertical, transient and horizontal properties.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TireSection {
    /// Vertical spring rate of the scaled tire, N/mm (Table 1).
    pub vertical_stiffness_n_per_mm: f64,
    /// Vertical spring rate of the full-size tire, N/mm (Table 1; recorded, not used by the model).
    pub full_size_vertical_stiffness_n_per_mm: f64,
    /// Vertical damping of the tire, N·s/m.
    pub vertical_damping_n_s_per_m: f64,
    /// Unloaded radius, mm.
    pub unloaded_radius_mm: f64,
    /// Width of the tread, mm (drawing and contact length).
    pub width_mm: f64,
    /// Longitudinal relaxation length, mm.
    pub relaxation_length_x_mm: f64,
    /// Lateral relaxation length, mm.
    pub relaxation_length_y_mm: f64,
    /// Carcass damping time of the transient slip states, s.
    pub carcass_damping_s: f64,
    /// Rolling-resistance coefficient (resisting force over load).
    pub rolling_resistance: f64,
    /// Nominal load at which the coefficients hold, N.
    pub nominal_load_n: f64,
    /// Which horizontal model to use.
    pub kind: TireKind,
    /// Magic Formula coefficients (required when `kind = "magic-formula"`).
    pub magic_formula: Option<MagicFormulaSection>,
    /// Table files (required when `kind = "table"`).
    pub table: Option<TireTableSection>,
}

/// Magic Formula coefficients of the scaled tire.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MagicFormulaSection {
    /// Peak friction of the tire on a road of mu 1 at nominal load (scaled by the road's mu).
    pub peak_friction: f64,
    /// Fractional drop of peak friction per unit of (Fz − Fz0)/Fz0.
    pub load_sensitivity: f64,
    /// Longitudinal slip stiffness over load (dFx/dκ per N of load).
    pub slip_stiffness_per_load: f64,
    /// Cornering stiffness over load at nominal load (dFy/dα per N, per rad).
    pub cornering_stiffness_per_load_per_rad: f64,
    /// Longitudinal shape factor C.
    pub shape_x: f64,
    /// Longitudinal curvature factor E.
    pub curvature_x: f64,
    /// Lateral shape factor C.
    pub shape_y: f64,
    /// Lateral curvature factor E.
    pub curvature_y: f64,
    /// Pneumatic trail at zero slip angle, mm.
    pub pneumatic_trail_mm: f64,
    /// Slip angle at which the pneumatic trail has fallen to zero, deg.
    pub trail_zero_slip_angle_deg: f64,
}

/// TruckSim-style tire tables.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TireTableSection {
    /// Longitudinal force against slip ratio at several loads (CSV, see [`crate::tire_table`]).
    pub fx_csv: PathBuf,
    /// Lateral force against slip angle in degrees at several loads (CSV).
    pub fy_csv: PathBuf,
    /// Aligning moment against slip angle in degrees at several loads (CSV), optional.
    pub mz_csv: Option<PathBuf>,
    /// Friction of the road on which the tables were measured; forces scale by road mu over this.
    pub measured_mu: f64,
}

/// One DC motor (Table 2); all eight are alike.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotorSection {
    /// Datasheet designation.
    pub model: String,
    /// No-load speed at nominal voltage, rpm.
    pub no_load_speed_rpm: f64,
    /// No-load current, A.
    pub no_load_current_a: f64,
    /// Nominal (supply) voltage, V.
    pub nominal_voltage_v: f64,
    /// Nominal continuous current, A.
    pub nominal_current_a: f64,
    /// Maximum efficiency, 0..1.
    pub max_efficiency: f64,
    /// Nominal torque, mN·m.
    pub nominal_torque_mnm: f64,
    /// Maximum power, W.
    pub max_power_w: f64,
    /// Rotor inertia, kg·m².
    pub rotor_inertia_kgm2: f64,
    /// Largest current the motor controller delivers, A.
    pub max_current_a: f64,
    /// Current-table resolution: number of current points from −max to +max.
    pub table_current_points: usize,
    /// Speed-table resolution: number of speed points from −2·no-load to +2·no-load.
    pub table_speed_points: usize,
}

/// Gearbox and wheel.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DrivetrainSection {
    /// Motor turns per wheel turn.
    pub gear_ratio: f64,
    /// Inertia of the wheel and the gear's output side about the spin axis, kg·m².
    pub wheel_inertia_kgm2: f64,
}

/// Steering gear and the eight linear actuators.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SteeringSection {
    /// Steering-wheel angle over the reference wheel angle (Table 1).
    pub gear_ratio: f64,
    /// Actuator first-order time constant, s.
    pub actuator_time_constant_s: f64,
    /// Actuator rate limit at the wheel, deg/s.
    pub actuator_rate_limit_deg_s: f64,
    /// Largest wheel angle either way, deg.
    pub max_wheel_angle_deg: f64,
}

impl VehicleFile {
    /// Reads and checks a vehicle file.
    pub fn load(path: &Path) -> Result<Self, LoadError> {
        let mut v: VehicleFile = read_toml(path)?;
        v.path = path.to_path_buf();
        v.folder = path.parent().map(Path::to_path_buf).unwrap_or_default();
        v.check()?;
        Ok(v)
    }

    /// Parses and checks vehicle-file text that came from `path` (which names it in errors; a
    /// tire-table path in it is relative to `path`'s folder).
    pub fn parse(path: &Path, text: &str) -> Result<Self, LoadError> {
        let mut v: VehicleFile = crate::error::parse_toml(path, text)?;
        v.path = path.to_path_buf();
        v.folder = path.parent().map(Path::to_path_buf).unwrap_or_default();
        v.check()?;
        Ok(v)
    }

    /// Checks that every value can describe a vehicle: signs, ranges, and the masses adding up.
    pub fn check(&self) -> Result<(), LoadError> {
        let mut c = Checker::new(&self.path);
        let m = &self.mass;
        c.positive("mass.total_kg", m.total_kg);
        c.positive("mass.sprung_kg", m.sprung_kg);
        for (i, v) in m.axle_unsprung_kg.iter().enumerate() {
            c.positive(&format!("mass.axle_unsprung_kg[{i}]"), *v);
        }
        c.positive("mass.roll_inertia_kgm2", m.roll_inertia_kgm2);
        c.positive("mass.pitch_inertia_kgm2", m.pitch_inertia_kgm2);
        c.positive("mass.yaw_inertia_kgm2", m.yaw_inertia_kgm2);
        c.finite("mass.cg_x_from_axle1_mm", m.cg_x_from_axle1_mm);
        c.finite("mass.cg_y_mm", m.cg_y_mm);
        c.positive("mass.cg_height_mm", m.cg_height_mm);
        let sum = m.sprung_kg + m.axle_unsprung_kg.iter().sum::<f64>();
        if m.total_kg.is_finite() && (sum - m.total_kg).abs() > 0.01 * m.total_kg {
            c.fail(
                "mass.total_kg",
                format!(
                    "{} kg differs by more than 1 % from sprung plus unsprung masses ({sum:.3} kg)",
                    m.total_kg
                ),
            );
        }
        let b = &self.body;
        c.positive("body.length_mm", b.length_mm);
        c.positive("body.width_mm", b.width_mm);
        c.positive("body.height_mm", b.height_mm);
        c.non_negative("body.front_overhang_mm", b.front_overhang_mm);
        let a = &self.axles;
        for i in 0..AXLES {
            c.finite(&format!("axles.x_from_axle1_mm[{i}]"), a.x_from_axle1_mm[i]);
            c.positive(&format!("axles.track_mm[{i}]"), a.track_mm[i]);
            c.positive(
                &format!("axles.wheel_center_height_mm[{i}]"),
                a.wheel_center_height_mm[i],
            );
            c.non_negative(
                &format!("axles.roll_center_height_mm[{i}]"),
                a.roll_center_height_mm[i],
            );
            if i > 0 && a.x_from_axle1_mm[i] <= a.x_from_axle1_mm[i - 1] {
                c.fail(
                    &format!("axles.x_from_axle1_mm[{i}]"),
                    "axles must be listed front to back".into(),
                );
            }
            if a.track_mm[i] > b.width_mm {
                c.fail(
                    &format!("axles.track_mm[{i}]"),
                    format!("wider than the body ({} mm)", b.width_mm),
                );
            }
        }
        let s = &self.suspension;
        for i in 0..AXLES {
            c.positive(
                &format!("suspension.spring_n_per_mm[{i}]"),
                s.spring_n_per_mm[i],
            );
            c.non_negative(
                &format!("suspension.damper_kn_s_per_m[{i}]"),
                s.damper_kn_s_per_m[i],
            );
        }
        c.within("suspension.anti_dive", s.anti_dive, 0.0, 1.5);
        c.within("suspension.anti_squat", s.anti_squat, 0.0, 1.5);
        c.positive("suspension.bump_travel_mm", s.bump_travel_mm);
        c.positive("suspension.rebound_travel_mm", s.rebound_travel_mm);
        let t = &self.tire;
        c.positive(
            "tire.vertical_stiffness_n_per_mm",
            t.vertical_stiffness_n_per_mm,
        );
        c.positive(
            "tire.full_size_vertical_stiffness_n_per_mm",
            t.full_size_vertical_stiffness_n_per_mm,
        );
        c.non_negative(
            "tire.vertical_damping_n_s_per_m",
            t.vertical_damping_n_s_per_m,
        );
        c.positive("tire.unloaded_radius_mm", t.unloaded_radius_mm);
        c.positive("tire.width_mm", t.width_mm);
        c.positive("tire.relaxation_length_x_mm", t.relaxation_length_x_mm);
        c.positive("tire.relaxation_length_y_mm", t.relaxation_length_y_mm);
        c.within("tire.carcass_damping_s", t.carcass_damping_s, 0.0, 0.1);
        c.within("tire.rolling_resistance", t.rolling_resistance, 0.0, 0.2);
        c.positive("tire.nominal_load_n", t.nominal_load_n);
        match t.kind {
            TireKind::MagicFormula => match &t.magic_formula {
                None => c.fail(
                    "tire.magic_formula",
                    "required when tire.kind = \"magic-formula\"".into(),
                ),
                Some(mf) => {
                    c.within(
                        "tire.magic_formula.peak_friction",
                        mf.peak_friction,
                        0.05,
                        3.0,
                    );
                    c.within(
                        "tire.magic_formula.load_sensitivity",
                        mf.load_sensitivity,
                        0.0,
                        0.9,
                    );
                    c.positive(
                        "tire.magic_formula.slip_stiffness_per_load",
                        mf.slip_stiffness_per_load,
                    );
                    c.positive(
                        "tire.magic_formula.cornering_stiffness_per_load_per_rad",
                        mf.cornering_stiffness_per_load_per_rad,
                    );
                    c.within("tire.magic_formula.shape_x", mf.shape_x, 1.0, 2.0);
                    c.within("tire.magic_formula.shape_y", mf.shape_y, 1.0, 2.0);
                    c.within("tire.magic_formula.curvature_x", mf.curvature_x, -5.0, 1.0);
                    c.within("tire.magic_formula.curvature_y", mf.curvature_y, -5.0, 1.0);
                    c.non_negative(
                        "tire.magic_formula.pneumatic_trail_mm",
                        mf.pneumatic_trail_mm,
                    );
                    c.within(
                        "tire.magic_formula.trail_zero_slip_angle_deg",
                        mf.trail_zero_slip_angle_deg,
                        0.5,
                        45.0,
                    );
                }
            },
            TireKind::Table => match &t.table {
                None => c.fail("tire.table", "required when tire.kind = \"table\"".into()),
                Some(tt) => c.within("tire.table.measured_mu", tt.measured_mu, 0.05, 3.0),
            },
        }
        let mo = &self.motor;
        c.positive("motor.no_load_speed_rpm", mo.no_load_speed_rpm);
        c.positive("motor.no_load_current_a", mo.no_load_current_a);
        c.positive("motor.nominal_voltage_v", mo.nominal_voltage_v);
        c.positive("motor.nominal_current_a", mo.nominal_current_a);
        c.within("motor.max_efficiency", mo.max_efficiency, 0.01, 0.99);
        c.positive("motor.nominal_torque_mnm", mo.nominal_torque_mnm);
        c.positive("motor.max_power_w", mo.max_power_w);
        c.positive("motor.rotor_inertia_kgm2", mo.rotor_inertia_kgm2);
        c.positive("motor.max_current_a", mo.max_current_a);
        if mo.table_current_points < 3 {
            c.fail(
                "motor.table_current_points",
                "needs at least 3 points".into(),
            );
        }
        if mo.table_speed_points < 3 {
            c.fail("motor.table_speed_points", "needs at least 3 points".into());
        }
        if mo.no_load_current_a >= mo.nominal_current_a {
            c.fail(
                "motor.no_load_current_a",
                "must be below motor.nominal_current_a".into(),
            );
        }
        c.positive("drivetrain.gear_ratio", self.drivetrain.gear_ratio);
        c.positive(
            "drivetrain.wheel_inertia_kgm2",
            self.drivetrain.wheel_inertia_kgm2,
        );
        let st = &self.steering;
        c.positive("steering.gear_ratio", st.gear_ratio);
        c.positive(
            "steering.actuator_time_constant_s",
            st.actuator_time_constant_s,
        );
        c.positive(
            "steering.actuator_rate_limit_deg_s",
            st.actuator_rate_limit_deg_s,
        );
        c.within(
            "steering.max_wheel_angle_deg",
            st.max_wheel_angle_deg,
            1.0,
            89.0,
        );
        c.finish()
    }

    /// Resolves a path written in the file relative to the file's folder.
    pub fn resolve(&self, p: &Path) -> PathBuf {
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.folder.join(p)
        }
    }
}

/// The tables a table tire reads, loaded.
#[derive(Debug, Clone)]
pub struct TireTables {
    /// Fx against slip ratio.
    pub fx: crate::tire_table::TireTable,
    /// Fy against slip angle (deg).
    pub fy: crate::tire_table::TireTable,
    /// Mz against slip angle (deg), when given.
    pub mz: Option<crate::tire_table::TireTable>,
}

impl VehicleFile {
    /// Loads the tire tables when `tire.kind = "table"`; `None` for the Magic Formula.
    pub fn load_tire_tables(&self) -> Result<Option<TireTables>, LoadError> {
        use crate::tire_table::TireTable;
        let Some(t) = (self.tire.kind == TireKind::Table)
            .then_some(self.tire.table.as_ref())
            .flatten()
        else {
            return Ok(None);
        };
        Ok(Some(TireTables {
            fx: TireTable::load(&self.resolve(&t.fx_csv), "slip_ratio")?,
            fy: TireTable::load(&self.resolve(&t.fy_csv), "slip_angle_deg")?,
            mz: match &t.mz_csv {
                Some(p) => Some(TireTable::load(&self.resolve(p), "slip_angle_deg")?),
                None => None,
            },
        }))
    }
}
