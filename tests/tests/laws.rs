//! The textbook laws a vehicle-dynamics reviewer checks on a new model, each against a
//! prediction made without the model: the step-steer yaw-rate gain against the linear n-axle
//! single-track model (`secv_client::control::SingleTrack`, from the vehicle's summary), the
//! friction limit on a slippery road, and each steering mode's turn centre against its geometry.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use secv_client::control::{self, SingleTrack};
use secv_schemas::scenario::ScenarioFile;
use secv_schemas::wire::StateMsg;
use secv_server::model::SteeringMode;
use secv_server::serve::vehicle_summary;
use secv_server::sim::{Sim, StepConfig, params_of};
use secv_tests::scenarios_dir;

const G: f64 = 9.80665;

/// A step steer of `steering_wheel_deg` at 2 s, held for `duration_s`, at `speed_kmh` on `mu`,
/// in `mode`; returns the states from `from_s` on and the vehicle's single-track model.
fn step_steer(
    steering_wheel_deg: f64,
    speed_kmh: f64,
    mu: f64,
    mode: &str,
    duration_s: f64,
    from_s: f64,
) -> (Vec<StateMsg>, SingleTrack, Sim) {
    let text = format!(
        "vehicle = \"vehicles/secv-corrected.toml\"\nduration_s = {duration_s}\n[road]\nmu = {mu}\n\
         [maneuver]\nkind = \"step-steer\"\nsteering_wheel_deg = {steering_wheel_deg}\nat_s = 2.0\n\
         [driver]\nspeed_kmh = {speed_kmh}\n[steering]\nmode = \"{mode}\"\n"
    );
    let s = ScenarioFile::parse(&scenarios_dir().join("laws.toml"), &text).unwrap();
    let p = params_of(&s.load_vehicle().unwrap()).unwrap();
    let model = SingleTrack::of(&vehicle_summary(&p, mu, 1000.0));
    let mut sim = Sim::new(&s, p, StepConfig::SECV_1KHZ);
    let mut out = Vec::new();
    for _ in 0..sim.duration_ticks() {
        sim.step();
        if sim.time_s() >= from_s {
            out.push(sim.state_msg());
        }
    }
    (out, model, sim)
}

fn mean(states: &[StateMsg], f: impl Fn(&StateMsg) -> f64) -> f64 {
    states.iter().map(f).sum::<f64>() / states.len() as f64
}

/// Small steady step steers at 3, 6 and 10 km/h (a_y up to 0.23 m/s², the range of the seed's
/// lane changes): the yaw rate the model settles to is the one the linear single-track model
/// predicts for the speed and the axle angles reached, within 3 % (measured: 0.15, 0.61 and
/// 1.67 %), so the model's yaw gain, and with it its understeer gradient, is the textbook one.
/// The difference grows with v², as an understeer term does: the single-track model leaves out
/// the tires' aligning moment (6.5 mm of pneumatic trail), the rolling resistance that lateral
/// load transfer moves outward, and the combined slip of the driven wheels. At 15 km/h it is
/// 4.6 %, of which removing the trail takes away 1.7 points.
#[test]
fn steady_yaw_rate_gain_is_the_linear_single_tracks() {
    let mut gains = Vec::new();
    for speed_kmh in [3.0, 6.0, 10.0] {
        let (states, model, _) = step_steer(20.0, speed_kmh, 0.8, "front-two-axle", 8.0, 6.0);
        let v = mean(&states, |s| s.velocity_mps[0]);
        let r = mean(&states, |s| s.rate_radps[2]);
        let d = mean(&states, |s| control::axle_angles(s)[0]);
        let d2 = mean(&states, |s| control::axle_angles(s)[1]);
        let expect = model.steady_state(v, &[d, d2, 0.0, 0.0])[1];
        let err = (r - expect).abs() / expect;
        eprintln!(
            "{speed_kmh} km/h: yaw rate {r:.5} rad/s, single track {expect:.5} ({:.2} %), a_y {:.3} m/s²",
            err * 100.0,
            r * v
        );
        assert!(
            err < 0.03,
            "{speed_kmh} km/h: steady yaw rate {r:.5} rad/s against the single-track model's \
             {expect:.5} ({:.2} % off)",
            err * 100.0
        );
        gains.push((v, r / d));
    }
    // The SECV understeers: its yaw gain per unit of axle-1 angle rises less than in proportion
    // to the speed.
    let (first, last) = (gains[0], gains[gains.len() - 1]);
    assert!(
        last.1 / first.1 < last.0 / first.0,
        "yaw gain {:.3} at {:.2} m/s against {:.3} at {:.2} m/s: no understeer",
        last.1,
        last.0,
        first.1,
        first.0
    );
}

/// A hard step steer on mu 0.3 asks for more lateral acceleration than the road gives: the
/// model reaches close to mu·g and no more. The tires' peak is mu·Fz (the formula's
/// peak_friction is 1), a little less at uneven loads (load sensitivity), so the whole vehicle's
/// horizontal force is at most mu·m·g but for the vertical dynamics' brief excess of load.
#[test]
fn a_hard_step_steer_on_low_mu_reaches_mu_g_and_no_more() {
    let mu = 0.3;
    let (states, _, sim) = step_steer(400.0, 10.0, mu, "front-two-axle", 6.0, 2.0);
    let p = sim.vehicle().params();
    // The horizontal acceleration every mass shares: the tires' horizontal forces over the mass.
    let horizontal = |s: &StateMsg| {
        let (mut fx, mut fy) = (0.0, 0.0);
        for w in &s.wheels {
            let (sd, cd) = w.steer_rad.sin_cos();
            fx += cd * w.fx_n - sd * w.fy_n;
            fy += sd * w.fx_n + cd * w.fy_n;
        }
        fx.hypot(fy) / p.total_kg
    };
    let peak = states.iter().map(horizontal).fold(0.0, f64::max);
    let asked = {
        let last = states.last().unwrap();
        let k = p
            .steering
            .curvature_for(SteeringMode::FrontTwoAxle, last.steering_wheel_rad);
        last.velocity_mps[0].powi(2) * k
    };
    eprintln!(
        "peak horizontal acceleration {peak:.3} m/s², mu·g {:.3}, kinematically asked {asked:.3}",
        mu * G
    );
    assert!(
        asked > 1.2 * mu * G,
        "the step asks for only {asked:.3} m/s²"
    );
    assert!(
        peak <= 1.02 * mu * G,
        "{peak:.3} m/s² beyond mu·g = {:.3}",
        mu * G
    );
    assert!(
        peak >= 0.9 * mu * G,
        "only {peak:.3} m/s² of mu·g = {:.3}",
        mu * G
    );
}

/// Where a multi-axle vehicle turns at low speed, from the balance of its axles' lateral forces
/// (the textbook analysis of unsteered tandems): with equal cornering stiffness `C` on every
/// axle, a steered axle at `x` takes the slip angle `(x − x_g)·κ_g − (x − x_c)·κ` (its geometry
/// aims at `x_g` with curvature `κ_g`; the body turns about `x_c` with curvature `κ`), an unsteered
/// one `−(x − x_c)·κ`. At low speed the forces and their moments about the mass centre sum to
/// zero, which fixes `x_c`:
/// `x_c = (A·Σx² − B·Σx) / (A·Σx − n·B)`, `A = Σ_steered (x − x_g)`, `B = Σ_steered (x − x_g)·x`.
fn force_balance_centre(axle_x: &[f64; 4], steered: &[bool; 4], x_g: f64) -> f64 {
    let (mut a, mut b) = (0.0, 0.0);
    for i in 0..4 {
        if steered[i] {
            a += axle_x[i] - x_g;
            b += (axle_x[i] - x_g) * axle_x[i];
        }
    }
    let x1: f64 = axle_x.iter().sum();
    let x2: f64 = axle_x.iter().map(|x| x * x).sum();
    (a * x2 - b * x1) / (a * x1 - 4.0 * b)
}

/// At 1 km/h each steering mode turns the body about the point its axles' force balance puts
/// the turn centre at: the point of the body that does not move, `x = −v_y / r` from the mass
/// centre, lies within 5 mm of it (measured: within 1.3 mm; the prediction leaves out the
/// aligning moments and the 1 % spread of the static loads). Where one axle is unsteered, or
/// all steer about the middle, that is the geometry's own centre; with two or three unsteered
/// axles it is not their centroid, which the geometry aims at: 2.2 cm behind it with axles 3-4
/// unsteered, 7 cm ahead with axles 1-3. Crab steering does not yaw, and the body travels at
/// the wheels' angle.
#[test]
fn each_steering_mode_turns_about_its_force_balance_centre() {
    for (mode, m) in [
        ("front-two-axle", SteeringMode::FrontTwoAxle),
        ("fixed-third-axle", SteeringMode::FixedThirdAxle),
        ("fourth-axle", SteeringMode::FourthAxle),
        ("all-wheel-counter", SteeringMode::AllWheelCounter),
    ] {
        let (states, _, sim) = step_steer(100.0, 1.0, 0.8, mode, 14.0, 10.0);
        let geometry = sim.vehicle().params().steering;
        let layout = geometry.layout(m);
        let expect = force_balance_centre(&geometry.axle_x_m, &layout.steered, layout.centre_x_m);
        let r = mean(&states, |s| s.rate_radps[2]);
        let vy = mean(&states, |s| s.velocity_mps[1]);
        let centre = -vy / r;
        eprintln!(
            "{mode}: turns about x = {centre:.4} m, force balance {expect:.4} m, geometry's aim \
             {:.4} m (yaw rate {r:.4} rad/s)",
            layout.centre_x_m
        );
        assert!(r.abs() > 0.01, "{mode}: hardly turned ({r} rad/s)");
        assert!(
            (centre - expect).abs() < 0.005,
            "{mode}: turns about x = {centre:.4} m, its axles' force balance puts it at {expect:.4} m"
        );
    }
    let (states, _, _) = step_steer(100.0, 1.0, 0.8, "crab", 14.0, 10.0);
    let r = mean(&states, |s| s.rate_radps[2]);
    let course = mean(&states, |s| s.velocity_mps[1].atan2(s.velocity_mps[0]));
    let wheels = mean(&states, |s| control::axle_angles(s)[0]);
    eprintln!("crab: yaw rate {r:.2e} rad/s, course {course:.5} rad, wheels {wheels:.5} rad");
    assert!(r.abs() < 1e-4, "crab steering yaws at {r} rad/s");
    assert!(
        (course - wheels).abs() < 0.002,
        "crab: travels at {course:.5} rad with the wheels at {wheels:.5} rad"
    );
}
