//! Physics a vehicle engineer would check on the SECV model: static loads, standstill, speed
//! holding, top speed, the slow circle, mirror symmetry, the motor against its datasheet.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use crate::common;

use common::{Sample, mean, params, run, scenario, settled};
use secv_schemas::vehicle::WHEELS;
use secv_server::model::params::GRAVITY_MPS2;
use secv_server::model::{Inputs, StepIsa, Vehicle};
use secv_server::sim::StepConfig;

const DT: f64 = 0.001;

#[test]
fn at_rest_tire_loads_carry_the_weight_and_the_vehicle_stands_still() {
    for file in ["secv.toml", "secv-corrected.toml"] {
        let mut v = settled(file);
        let start = v.state().position_m;
        for _ in 0..10_000 {
            v.step(&Inputs::ZERO, DT);
        }
        let sum_fz: f64 = v.outputs().fz_n.iter().sum();
        let weight = v.params().total_kg * GRAVITY_MPS2;
        let err = (sum_fz - weight).abs() / weight;
        assert!(
            err < 0.005,
            "{file}: tire loads sum to {sum_fz:.3} N against m·g = {weight:.3} N ({:.3} %)",
            err * 100.0
        );
        // Each wheel's load: its share of the sprung weight on equal springs under a body whose
        // mass centre is where Table 1 puts it (307 mm behind axle 1), plus its own weight; the
        // loads' moment about the mass centre vanishes, and left equals right.
        let p = v.params();
        let expect = p.static_wheel_loads_n();
        let fz = v.outputs().fz_n;
        for w in 0..WHEELS {
            let err = (fz[w] - expect[w]).abs() / expect[w];
            assert!(
                err < 0.005,
                "{file}: wheel {w} carries {:.3} N, its static share is {:.3} N",
                fz[w],
                expect[w]
            );
            if w % 2 == 0 {
                assert!(
                    (fz[w] - fz[w + 1]).abs() < 1e-6 * fz[w],
                    "{file}: axle {} left {} N, right {} N",
                    w / 2 + 1,
                    fz[w],
                    fz[w + 1]
                );
            }
        }
        let pitch_moment: f64 = (0..WHEELS).map(|w| fz[w] * p.wheel_x_m[w]).sum();
        assert!(
            pitch_moment.abs() < 1e-3 * weight * 0.614,
            "{file}: the loads' moment about the mass centre is {pitch_moment:.4} N·m"
        );
        let yawed = v.state().attitude_rad.z;
        assert!(
            yawed.abs() < 1e-6,
            "{file}: yawed {yawed:.2e} rad in 10 s at rest"
        );
        let moved = (v.state().position_m - start).xy().norm();
        assert!(
            moved < 1e-3,
            "{file}: crept {:.4} mm in 10 s at rest",
            moved * 1e3
        );
        assert_eq!(v.health().nonfinite_steps, 0);
    }
}

#[test]
fn holds_two_kmh_on_a_straight_within_one_percent() {
    let s = run(&scenario(
        r#"vehicle = "vehicles/secv.toml"
duration_s = 20.0
[maneuver]
kind = "straight"
length_m = 30.0
[driver]
speed_kmh = 2.0
"#,
    ));
    let target = 2.0 / 3.6;
    let v = mean(&s, 5.0, 20.0, |x| x.vx_mps);
    assert!(
        (v - target).abs() / target < 0.01,
        "mean speed {v:.5} m/s against {target:.5} m/s"
    );
    let drift = s.iter().map(|x| x.y_m.abs()).fold(0.0, f64::max);
    assert!(drift < 1e-3, "a straight run strays {drift} m sideways");
}

#[test]
fn full_throttle_top_speed_sits_just_below_the_no_load_limit() {
    let p = params("secv.toml");
    let s = run(&scenario(
        r#"vehicle = "vehicles/secv.toml"
duration_s = 6.0
[maneuver]
kind = "straight"
length_m = 100.0
[driver]
throttle = 1.0
"#,
    ));
    let top = s.iter().map(|x| x.vx_mps).fold(0.0, f64::max);
    // The no-load limit: motor no-load speed through the gear at the unloaded radius.
    let limit = p.motor.no_load_speed_radps / p.gear_ratio * p.tire_radius_m;
    assert!(
        top < limit,
        "top speed {top:.3} m/s beats the no-load limit {limit:.3} m/s"
    );
    assert!(
        top > 0.85 * limit,
        "top speed {top:.3} m/s is more than 15 % below the no-load limit {limit:.3} m/s"
    );
    // And it is reached: the last second is steady.
    let late = mean(&s, 5.0, 6.0, |x| x.vx_mps);
    assert!(
        (late - top).abs() < 0.01 * top,
        "not settled at top speed: {late} against {top}"
    );
}

/// The multi-axle Ackermann angles, written out here independently of the model: the turn
/// centre sits on the line through the middle of the unsteered axles 3-4, at the radius the
/// steering-wheel angle sets for axle 1's centre through the 20.4 gear.
fn ackermann_front_two_axle(steering_wheel_rad: f64) -> [f64; WHEELS] {
    let axle_x = [0.0, 0.199, 0.410, 0.614]; // behind axle 1, m (Table 1)
    let half_track = 0.525 / 2.0;
    let centre = 0.5 * (axle_x[2] + axle_x[3]);
    let radius = (centre - axle_x[0]) / (steering_wheel_rad / 20.4).tan();
    let mut out = [0.0; WHEELS];
    for w in 0..4 {
        let lever = centre - axle_x[w / 2];
        let y = if w % 2 == 0 { half_track } else { -half_track };
        out[w] = (lever / (radius - y)).atan();
    }
    out
}

#[test]
fn slow_circle_yaw_rate_is_v_over_r_and_the_wheels_keep_ackermann() {
    let radius: f64 = 3.0;
    let s = run(&scenario(
        r#"vehicle = "vehicles/secv.toml"
duration_s = 40.0
[maneuver]
kind = "constant-radius"
radius_m = 3.0
direction = "left"
[driver]
speed_kmh = 1.0
"#,
    ));
    let steady: Vec<Sample> = s.iter().copied().filter(|x| x.t_s >= 20.0).collect();
    let v = mean(&steady, 20.0, 40.0, |x| x.vx_mps.hypot(x.vy_mps));
    let r = mean(&steady, 20.0, 40.0, |x| x.yaw_rate_radps);
    // The path is followed by the steering reference point, 0.205 m behind the mass centre.
    let centre_radius = radius.hypot(0.205);
    let err = (r - v / centre_radius).abs() / (v / centre_radius);
    assert!(
        err < 0.03,
        "yaw rate {r:.5} rad/s against v/R = {:.5} rad/s ({:.2} %)",
        v / centre_radius,
        err * 100.0
    );
    let last = steady[steady.len() - 1];
    let expect = ackermann_front_two_axle(last.steering_wheel_rad);
    for w in 0..WHEELS {
        let d = (last.steer_rad[w] - expect[w]).to_degrees().abs();
        assert!(
            d < 0.3,
            "wheel {w}: {:.3} deg against Ackermann {:.3} deg",
            last.steer_rad[w].to_degrees(),
            expect[w].to_degrees()
        );
    }
    // The eight-wheeler needs more steer than the geometric radius: its unsteered tandem scrubs.
    // The path radius the steering asks for stays within 15 % of the circle's.
    let asked = (0.512 / (last.steering_wheel_rad / 20.4).tan()).abs();
    assert!(
        asked < radius && asked > 0.85 * radius,
        "steering asks for a {asked:.3} m radius on a {radius} m circle"
    );
}

fn mirrored(kind_left: &str, kind_right: &str, duration: f64) -> (Vec<Sample>, Vec<Sample>) {
    let text = |m: &str| {
        format!(
            "vehicle = \"vehicles/secv-corrected.toml\"\nduration_s = {duration}\n[maneuver]\n{m}\n[driver]\nspeed_kmh = 4.0\n"
        )
    };
    (
        run(&scenario(&text(kind_left))),
        run(&scenario(&text(kind_right))),
    )
}

fn check_mirror(l: &[Sample], r: &[Sample]) {
    let tol = |a: f64| 1e-9 + 1e-6 * a.abs();
    let mut worst: f64 = 0.0;
    for (a, b) in l.iter().zip(r) {
        let pairs = [
            (a.x_m, b.x_m),
            (a.y_m, -b.y_m),
            (a.yaw_rate_radps, -b.yaw_rate_radps),
            (a.vx_mps, b.vx_mps),
            (a.vy_mps, -b.vy_mps),
        ];
        for (p, q) in pairs {
            assert!(
                (p - q).abs() <= tol(p),
                "at {} s: {p} against mirrored {q}",
                a.t_s
            );
            worst = worst.max((p - q).abs());
        }
        for w in 0..WHEELS {
            let m = w ^ 1; // the wheel on the other side
            assert!(
                (a.steer_rad[w] + b.steer_rad[m]).abs() <= tol(a.steer_rad[w]),
                "wheel {w} at {} s",
                a.t_s
            );
            assert!(
                (a.fz_n[w] - b.fz_n[m]).abs() <= tol(a.fz_n[w]),
                "load of wheel {w} at {} s",
                a.t_s
            );
        }
    }
    let peak = l.iter().map(|s| s.yaw_rate_radps.abs()).fold(0.0, f64::max);
    assert!(
        peak > 0.05,
        "the manoeuvre hardly turned (peak yaw rate {peak})"
    );
}

#[test]
fn left_and_right_circles_mirror() {
    let (l, r) = mirrored(
        "kind = \"constant-radius\"\nradius_m = 2.0\ndirection = \"left\"",
        "kind = \"constant-radius\"\nradius_m = 2.0\ndirection = \"right\"",
        12.0,
    );
    check_mirror(&l, &r);
}

#[test]
fn left_and_right_step_steers_mirror() {
    let (l, r) = mirrored(
        "kind = \"step-steer\"\nsteering_wheel_deg = 120.0\nat_s = 3.0",
        "kind = \"step-steer\"\nsteering_wheel_deg = -120.0\nat_s = 3.0",
        6.0,
    );
    check_mirror(&l, &r);
}

#[test]
fn motor_reproduces_table_2() {
    let p = params("secv.toml");
    let m = &p.motor;
    // A free shaft under full command spins up to the no-load speed that 15 V allows.
    let mut w = 0.0;
    for _ in 0..200_000 {
        let t = p.motor_table.torque_nm(m.max_current_a, w);
        w += t / m.rotor_inertia_kgm2 * 1e-5;
    }
    let rpm = w * 30.0 / std::f64::consts::PI;
    assert!(
        (rpm - 7200.0).abs() < 0.01 * 7200.0,
        "free speed {rpm:.0} rpm against 7200 rpm"
    );
    // 4 A at a working speed gives about the nominal 74.2 mN·m.
    let t = p
        .motor_table
        .torque_nm(4.0, 3000.0 * std::f64::consts::PI / 30.0)
        * 1e3;
    assert!(
        (t - 74.2).abs() < 0.03 * 74.2,
        "{t:.1} mN·m at 4 A against 74.2"
    );
    // Negative currents brake, and the voltage limit caps the current near no-load speed.
    assert!(p.motor_table.torque_nm(-4.0, 300.0) < -0.07);
    assert!(m.current_a(10.0, 0.95 * m.no_load_speed_radps) < 2.0);
}

#[test]
fn non_finite_commands_are_neutralised_and_counted() {
    let mut v = settled("secv.toml");
    let mut bad = Inputs::ZERO;
    bad.steer_rad[3] = f64::NAN;
    bad.drive[0] = secv_server::model::Drive::CurrentA(f64::INFINITY);
    for _ in 0..100 {
        v.step(&bad, DT);
    }
    assert_eq!(v.health().nonfinite_inputs, 200);
    let s = v.state();
    assert!(
        s.position_m
            .iter()
            .chain(s.velocity_mps.iter())
            .all(|x| x.is_finite())
    );
    assert!(
        s.spin_radps.iter().all(|x| x.abs() < 1e-3),
        "a neutralised command still drove a wheel"
    );
}

/// The step runs four wheels per instruction where the CPU has AVX2 and one at a time
/// elsewhere; the two must give the same bits, so that a run is reproducible on any machine.
/// Every instruction set this CPU has is checked against the scalar step. (On a CPU without AVX2
/// there is only the scalar one, and the test proves nothing more than determinism.)
#[test]
fn vectorised_and_scalar_steps_give_identical_bits() {
    let isas = StepIsa::available();
    eprintln!(
        "instruction sets checked against scalar: {:?}",
        isas.iter().map(|i| i.name()).collect::<Vec<_>>()
    );
    for isa in isas {
        vector_step_matches_scalar(isa);
    }
}

/// The same on a ground with every piece (a grade and a cross slope, a bump and a step, a wavy
/// height map, a road profile and friction patches whose edges the wheels cross): the ground's
/// query and general contact have code of their own in each instruction set (the map's samples
/// are read as vectors in AVX2's).
#[test]
fn vectorised_and_scalar_steps_give_identical_bits_on_a_ground() {
    use secv_server::model::ground::{Feature, Ground, HeightMap, Patch, Span, Tracks};
    let c = StepConfig::SECV_1KHZ;
    let n = 200;
    let ground = std::sync::Arc::new(Ground {
        slope: [0.05, -0.03],
        features: vec![
            Feature::Bump {
                x_m: 1.5,
                length_m: 0.4,
                height_m: 0.02,
                span: Span::ALL,
            },
            Feature::Step {
                x_m: 2.5,
                height_m: 0.015,
                rounding_m: 0.01,
                wheel_radius_m: 0.1,
                span: Span {
                    y_min_m: 0.0,
                    y_max_m: 5.0,
                },
            },
        ],
        heightmap: Some(HeightMap {
            origin_m: [-2.0, -2.0],
            cell_m: 0.03,
            nx: n,
            ny: n,
            heights_m: (0..n * n)
                .map(|k| 0.004 * ((k % n) as f64 * 0.4).sin() * ((k / n) as f64 * 0.25).cos())
                .collect(),
        }),
        tracks: Some(Tracks {
            x0_m: -2.0,
            dx_m: 0.05,
            left_m: (0..200).map(|k| 0.002 * (k as f64 * 0.7).sin()).collect(),
            right_m: (0..200).map(|k| 0.002 * (k as f64 * 0.5).cos()).collect(),
            blend_m: 0.3,
        }),
        patches: vec![
            Patch {
                x_min_m: 0.5,
                x_max_m: 1.2,
                y_min_m: -5.0,
                y_max_m: 0.1,
                mu: 0.3,
            },
            Patch {
                x_min_m: 1.0,
                x_max_m: 3.0,
                y_min_m: -0.2,
                y_max_m: 5.0,
                mu: 0.5,
            },
        ],
    });
    let settle = Vehicle::settled(params("secv.toml"), 0.8, c.substeps, c.dt_s(), c.settle_s);
    let mut scalar = settle.clone();
    scalar.put_on_ground(ground.clone(), c.dt_s(), 0.2);
    scalar.use_isa(StepIsa::Scalar);
    for isa in StepIsa::available() {
        let mut vector = settle.clone();
        vector.put_on_ground(ground.clone(), c.dt_s(), 0.2);
        vector.use_isa(isa);
        let mut scalar = scalar.clone();
        // Driven along x across the pieces, steered to and fro, for 4 s (about 2.5 m).
        for k in 0..4000 {
            let t = f64::from(k) * c.dt_s();
            let mut i = Inputs::ZERO;
            for w in 0..WHEELS {
                i.drive[w] = secv_server::model::Drive::CurrentA(3.0 + 2.0 * (0.7 * t).sin());
                i.steer_rad[w] = 0.2 * (1.3 * t).sin() * if w < 4 { 1.0 } else { -0.5 };
            }
            step_alike(&mut vector, &mut scalar, &i, c.dt_s(), || {
                format!("{isa:?}, step {k}")
            });
        }
        let x = vector.state().position_m.x;
        assert!(x > 1.6, "{isa:?}: the vehicle reached x = {x:.2} m only");
        assert_eq!(vector.health(), scalar.health());
    }
}

/// Steps both vehicles by `inputs` and asserts that their states and outputs are the same; `at`
/// names the step in a failure's message (written only then).
fn step_alike(
    vector: &mut Vehicle,
    scalar: &mut Vehicle,
    inputs: &Inputs,
    dt_s: f64,
    at: impl Fn() -> String,
) {
    vector.step(inputs, dt_s);
    scalar.step(inputs, dt_s);
    assert_eq!(vector.state(), scalar.state(), "{}: states differ", at());
    assert_eq!(
        vector.outputs(),
        scalar.outputs(),
        "{}: outputs differ",
        at()
    );
}

fn vector_step_matches_scalar(isa: StepIsa) {
    let c = StepConfig::SECV_1KHZ;
    // Wheels driven hard, half by current and half by torque, with the steering swept to its
    // stops, on a grippy and a slippery road: the rate and angle limits are reached and slip
    // angles pass the short path of the arctangent. (The tire's own rare path, slips past its
    // tables' end, is checked in tire.rs.)
    for mu in [0.8, 0.1] {
        let mut vector =
            Vehicle::settled(params("secv.toml"), mu, c.substeps, c.dt_s(), c.settle_s);
        vector.use_isa(isa);
        assert_eq!(vector.isa(), isa);
        let mut scalar = vector.clone();
        scalar.use_isa(StepIsa::Scalar);
        for k in 0..4000 {
            let t = f64::from(k) * c.dt_s();
            let mut i = Inputs::ZERO;
            for w in 0..WHEELS {
                i.drive[w] = if w % 2 == 0 {
                    secv_server::model::Drive::CurrentA(8.0 * (1.5 * t).sin())
                } else {
                    secv_server::model::Drive::WheelTorqueNm(1.5 * (1.1 * t).cos())
                };
                i.steer_rad[w] = 0.7 * (2.0 * t).sin() * if w < 4 { 1.0 } else { -0.5 };
            }
            step_alike(&mut vector, &mut scalar, &i, c.dt_s(), || {
                format!("{isa:?}, mu {mu}, step {k}")
            });
        }
        assert_eq!(vector.health(), scalar.health());
    }
}

#[test]
fn same_inputs_give_identical_states() {
    let c = StepConfig::SECV_1KHZ;
    let drive = |v: &mut Vehicle| {
        let mut i = Inputs::ZERO;
        i.drive = [secv_server::model::Drive::CurrentA(3.0); WHEELS];
        i.steer_rad[0] = 0.2;
        i.steer_rad[1] = 0.15;
        for _ in 0..3000 {
            v.step(&i, c.dt_s());
        }
        *v.state()
    };
    let mut a = Vehicle::settled(params("secv.toml"), 0.8, c.substeps, c.dt_s(), c.settle_s);
    let mut b = Vehicle::settled(params("secv.toml"), 0.8, c.substeps, c.dt_s(), c.settle_s);
    assert_eq!(drive(&mut a), drive(&mut b));
}

#[test]
fn a_table_tire_made_from_the_formula_drives_like_the_formula() {
    use secv_server::model::tire::{TireModel, tabulate};
    use secv_server::sim::params::table_file;
    let p = params("secv-corrected.toml");
    let TireModel::MagicFormula(mf) = &p.tire else {
        panic!("the corrected vehicle uses the Magic Formula")
    };
    let (fx, fy, mz) = tabulate(mf, &[10.0, 25.0, 45.0, 70.0, 100.0], 1.0);
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("table-tire");
    std::fs::create_dir_all(&dir).unwrap();
    for (name, t, slip) in [
        ("fx.csv", &fx, "slip_ratio"),
        ("fy.csv", &fy, "slip_angle_deg"),
        ("mz.csv", &mz, "slip_angle_deg"),
    ] {
        std::fs::write(dir.join(name), table_file(t, slip).to_csv()).unwrap();
    }
    let text =
        std::fs::read_to_string(common::scenarios_dir().join("vehicles/secv-corrected.toml"))
            .unwrap();
    let text = text.replace("kind = \"magic-formula\"", "kind = \"table\"")
        + "\n[tire.table]\nfx_csv = \"fx.csv\"\nfy_csv = \"fy.csv\"\nmz_csv = \"mz.csv\"\nmeasured_mu = 1.0\n";
    std::fs::write(dir.join("vehicle.toml"), text).unwrap();
    let run_with = |vehicle: &str| {
        run(&scenario(&format!(
            "vehicle = \"{vehicle}\"\nduration_s = 6.0\n[maneuver]\nkind = \"step-steer\"\nsteering_wheel_deg = 150.0\nat_s = 3.0\n[driver]\nspeed_kmh = 6.0\n"
        )))
    };
    let formula = run_with("vehicles/secv-corrected.toml");
    let table = run_with(dir.join("vehicle.toml").to_str().unwrap());
    let r_formula = mean(&formula, 5.0, 6.0, |s| s.yaw_rate_radps);
    let r_table = mean(&table, 5.0, 6.0, |s| s.yaw_rate_radps);
    assert!(r_formula > 0.1, "the step steer hardly turned: {r_formula}");
    let err = (r_table - r_formula).abs() / r_formula;
    assert!(
        err < 0.02,
        "table tire yaw rate {r_table:.4} against formula {r_formula:.4} ({:.2} %)",
        err * 100.0
    );
}

/// The model's unit tests use the shipped vehicle files' Magic Formula written out
/// (`secv_model::tire::SHIPPED_FORMULA`, since the model reads no files): it must be the files'.
#[test]
fn the_models_tire_fixture_is_the_shipped_formula() {
    for file in ["secv.toml", "secv-corrected.toml"] {
        let v = common::vehicle_file(file);
        let mf = secv_server::sim::params::coefficients(v.tire.magic_formula.as_ref().unwrap());
        assert_eq!(mf, secv_server::model::tire::SHIPPED_FORMULA, "{file}");
        assert_eq!(v.tire.nominal_load_n, 45.3, "{file}");
    }
}
