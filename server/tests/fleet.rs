//! A fleet in one world: a lone vehicle steps as it would alone, the workers change no bit, the
//! bodies meet with a collision and a push that conserves momentum, and a broken fleet entry is
//! named.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use secv_server::sim::fleet::{Fleet, FleetWorld, RemoteBody};
use secv_server::sim::world::world_of_text;
use secv_server::sim::{Sim, StepConfig};

use crate::common::scenarios_dir;

fn world(text: &str) -> FleetWorld {
    FleetWorld {
        world: world_of_text(&scenarios_dir().join("fleet-test.toml"), text.to_string()).unwrap(),
        vehicles: Vec::new(),
    }
}

const STRAIGHT: &str = r#"
vehicle = "vehicles/secv-corrected.toml"
duration_s = 3.0
[road]
mu = 0.8
[maneuver]
kind = "straight"
length_m = 30.0
[driver]
speed_kmh = 4.0
"#;

/// Every bit of a state message's values (the CSV row's, which is all of them).
fn bits(sim: &Sim) -> Vec<u64> {
    secv_server::sim::csv::row_values(&sim.state_msg())
        .iter()
        .map(|v| v.to_bits())
        .collect()
}

fn run(fleet: &mut Fleet) {
    for _ in 0..fleet.duration_ticks() {
        fleet.step();
    }
}

#[test]
fn a_fleet_of_one_at_the_origin_is_the_single_vehicle() {
    let text = format!("{STRAIGHT}\n[[fleet]]\nid = \"car1\"\n");
    let mut fleet = Fleet::from_world(&world(&text), StepConfig::SECV_1KHZ, 1).unwrap();
    let mut single = Sim::from_world(&world(STRAIGHT).world, StepConfig::SECV_1KHZ).unwrap();
    for _ in 0..fleet.duration_ticks() {
        fleet.step();
        single.step();
        assert_eq!(
            bits(&fleet.sims()[0]),
            bits(&single),
            "tick {}",
            single.tick()
        );
    }
    assert!(single.vehicle().state().position_m.x > 2.0);
}

#[test]
fn a_scenario_without_a_fleet_is_a_fleet_of_one_called_secv() {
    let fleet = Fleet::from_world(&world(STRAIGHT), StepConfig::SECV_1KHZ, 1).unwrap();
    assert_eq!(fleet.ids().len(), 1);
    assert_eq!(fleet.ids()[0].as_str(), "secv");
}

/// Three vehicles side by side, 3 m apart, and one turned: none touches another.
fn three() -> String {
    format!(
        "{STRAIGHT}
[[fleet]]
id = \"a\"
start = [0.0, 0.0, 0.0]
[[fleet]]
id = \"b\"
start = [1.5, 3.0, 0.0]
[[fleet]]
id = \"c\"
start = [-2.0, -3.0, 30.0]
"
    )
}

#[test]
fn a_vehicle_nothing_touches_steps_as_it_does_alone() {
    let mut fleet = Fleet::from_world(&world(&three()), StepConfig::SECV_1KHZ, 2).unwrap();
    run(&mut fleet);
    assert_eq!(fleet.collisions_total(), 0);
    for (k, start) in ["[1.5, 3.0, 0.0]", "[-2.0, -3.0, 30.0]"].iter().enumerate() {
        let alone = format!("{STRAIGHT}\n[[fleet]]\nid = \"x\"\nstart = {start}\n");
        let mut one = Fleet::from_world(&world(&alone), StepConfig::SECV_1KHZ, 1).unwrap();
        run(&mut one);
        assert_eq!(
            bits(&fleet.sims()[k + 1]),
            bits(&one.sims()[0]),
            "vehicle {k}"
        );
    }
    // Each drove its own straight from its own start, along its own heading.
    let c = fleet.sims()[2].vehicle().state();
    let along = (c.position_m.x + 2.0) * 30f64.to_radians().cos()
        + (c.position_m.y + 3.0) * 30f64.to_radians().sin();
    let across = -(c.position_m.x + 2.0) * 30f64.to_radians().sin()
        + (c.position_m.y + 3.0) * 30f64.to_radians().cos();
    assert!(along > 2.0, "along its heading {along} m");
    assert!(across.abs() < 0.05, "off its line {across} m");
}

/// Rows of six, 1 m apart along x (0.2 m between bodies), every other one standing braked
/// and some turned by 10 degrees: the driven ones run into the standing ones, at angles.
fn colliding_rows() -> String {
    let column: String = (0..24)
        .map(|i| {
            format!(
                "[[fleet]]\nid = \"v{i}\"\nstart = [{}, {}, {}]\nexternal = {}\n",
                -f64::from(i % 6),
                2.0 * f64::from(i / 6),
                10.0 * f64::from(i % 3) - 10.0,
                i % 2 == 1
            )
        })
        .collect();
    format!("{STRAIGHT}\n{column}")
}

#[test]
fn one_worker_and_two_give_the_same_bits() {
    let text = colliding_rows();
    let mut one = Fleet::from_world(&world(&text), StepConfig::SECV_1KHZ, 1).unwrap();
    let mut two = Fleet::from_world(&world(&text), StepConfig::SECV_1KHZ, 2).unwrap();
    assert_eq!(two.workers(), 2);
    for _ in 0..one.duration_ticks() {
        one.step();
        two.step();
    }
    assert!(
        one.collisions_total() > 0,
        "no contact: the test would show nothing"
    );
    assert_eq!(one.collisions_total(), two.collisions_total());
    for (a, b) in one.sims().iter().zip(two.sims()) {
        assert_eq!(bits(a), bits(b));
    }
}

#[test]
fn a_world_split_over_two_fleets_that_trade_bodies_gives_the_same_bits() {
    // The colliding rows above, every driven vehicle in one fleet and every standing one in
    // the other: each contact is between the two. Each tick both step, then each tells the
    // other its vehicles' bodies from their state messages, as two daemons do over Zenoh.
    let text = colliding_rows();
    let mut whole = Fleet::from_world(&world(&text), StepConfig::SECV_1KHZ, 2).unwrap();
    let mine: Vec<bool> = (0..24).map(|i| i % 2 == 0).collect();
    let theirs: Vec<bool> = mine.iter().map(|m| !m).collect();
    let mut a = Fleet::from_world(&world(&text), StepConfig::SECV_1KHZ, 1).unwrap();
    let mut b = Fleet::from_world(&world(&text), StepConfig::SECV_1KHZ, 2).unwrap();
    a.set_owned(&mine).unwrap();
    b.set_owned(&theirs).unwrap();
    let mut onsets = 0;
    for _ in 0..whole.duration_ticks() {
        whole.step();
        a.step();
        b.step();
        for i in 0..24 {
            let (owner, other) = if mine[i] { (&a, &mut b) } else { (&b, &mut a) };
            assert_eq!(
                bits(&owner.sims()[i]),
                bits(&whole.sims()[i]),
                "v{i} at tick {}",
                whole.tick()
            );
            let body = RemoteBody::of(&owner.sims()[i].state_msg());
            other.set_remote_body(i, &body).unwrap();
        }
        // Each daemon reports the onsets its vehicles take part in.
        let mut split: Vec<(u32, u32)> = a
            .collisions()
            .iter()
            .chain(b.collisions())
            .map(|c| (c.a, c.b))
            .collect();
        split.sort_unstable();
        split.dedup();
        let one: Vec<(u32, u32)> = whole.collisions().iter().map(|c| (c.a, c.b)).collect();
        assert_eq!(split, one, "tick {}", whole.tick());
        onsets += one.len();
    }
    assert!(onsets > 0, "no contact: the test would show nothing");
    // A vehicle's own body is not another daemon's to set; nor is a body that is not finite.
    assert!(a.set_remote_body(0, &RemoteBody::default()).is_err());
    let nan = RemoteBody {
        yaw_rad: f64::NAN,
        ..RemoteBody::default()
    };
    assert!(a.set_remote_body(1, &nan).is_err());
    assert!(a.set_owned(&[true]).is_err());
}

/// A vehicle driven into one that stands braked, 1.5 m ahead of it.
fn rear_end() -> String {
    format!(
        "{STRAIGHT}
[[fleet]]
id = \"hitter\"
start = [0.0, 0.0, 0.0]
[[fleet]]
id = \"standing\"
start = [1.5, 0.0, 0.0]
external = true
"
    )
}

#[test]
fn a_rear_end_collision_is_reported_once_and_pushes_the_other_on() {
    let mut fleet = Fleet::from_world(&world(&rear_end()), StepConfig::SECV_1KHZ, 1).unwrap();
    let len = fleet.sims()[0].vehicle().params().body_size_m[0];
    let mass = fleet.sims()[0].vehicle().params().total_kg;
    let mut onset = None;
    let mut least_gap = f64::INFINITY;
    for _ in 0..fleet.duration_ticks() {
        fleet.step();
        for c in fleet.collisions() {
            assert_eq!((c.a, c.b), (0, 1));
            assert!(onset.is_none(), "a second onset at tick {}", fleet.tick());
            onset = Some(fleet.tick());
        }
        let gap = fleet.sims()[1].vehicle().state().position_m.x
            - fleet.sims()[0].vehicle().state().position_m.x
            - len;
        least_gap = least_gap.min(gap);
    }
    let onset = onset.expect("they collided");

    assert!(
        onset > 500,
        "collided at tick {onset}, before the hitter reached it"
    );
    // The stiff contact: at most a few centimetres of overlap at 4 km/h.
    assert!(least_gap > -0.03, "the bodies overlapped {} m", -least_gap);
    // The standing vehicle was pushed forward (its brakes hold it back).
    let standing = fleet.sims()[1].vehicle().state();
    assert!(
        standing.position_m.x > 1.5 + 0.01,
        "the standing vehicle moved {} m",
        standing.position_m.x - 1.5
    );
    // Neither left its line: the push is along the column.
    assert!(standing.position_m.y.abs() < 0.01);
    assert!(mass > 30.0);
}

#[test]
fn broken_fleet_entries_are_named() {
    for (entry, key) in [
        ("id = \"car 1\"", "fleet[0].id"),
        ("id = \"a\"\n[[fleet]]\nid = \"a\"", "fleet[1].id"),
        ("id = \"a\"\nstart = [0.0, nan, 0.0]", "fleet[0].start[1]"),
        (
            "id = \"a\"\n[fleet.maneuver]\nkind = \"straight\"\nlength_m = -1.0",
            "fleet[0].maneuver.length_m",
        ),
        (
            "id = \"a\"\n[fleet.driver]\nspeed_kmh = 2.0\nlane_use = 3.0",
            "fleet[0].driver.lane_use",
        ),
        ("id = \"a\"\ncolour = \"red\"", "fleet"),
    ] {
        let text = format!("{STRAIGHT}\n[[fleet]]\n{entry}\n");
        let err = world_of_text(&scenarios_dir().join("fleet-test.toml"), text)
            .err()
            .unwrap_or_else(|| panic!("{entry} was accepted"));
        let msg = format!("{err:#}");
        assert!(msg.contains(key), "{entry}: {msg}");
    }
}

#[test]
fn the_convoy_passes_the_double_lane_change_untouched_and_damps_the_start() {
    let world =
        secv_server::sim::fleet::fleet_world_of(&scenarios_dir().join("convoy-4-dlc-2kmh.toml"))
            .unwrap();
    let (f, series) =
        secv_server::platoon::run(&world, secv_client::platoon::PlatoonGains::default(), 2)
            .unwrap();
    assert_eq!(f.vehicles, 4);
    assert_eq!(f.collisions, 0);
    assert_eq!(f.refused, 0);
    assert_eq!(f.leader_cones_struck + f.followers_cones_struck, 0);
    drove_the_course(&f);
    for x in &f.followers {
        // Never closer than most of its standstill distance.
        assert!(x.min_distance_m > 0.25, "{}: {} m", x.id, x.min_distance_m);
        // The lane change and the stop move the spacing by centimetres, not by nothing.
        assert!(
            (0.005..0.1).contains(&x.peak_spacing_error_m),
            "{}: {} m",
            x.id,
            x.peak_spacing_error_m
        );
    }
    // The leader's speed ramp on the straight start shrinks down the column.
    assert!(f.string_stable_start, "start peaks {:?}", f.followers);
    for w in f.followers.windows(2) {
        assert!(w[1].peak_start_spacing_error_m < w[0].peak_start_spacing_error_m);
    }
    assert_eq!(series.len(), 3);
}

#[test]
fn a_vehicle_turned_on_a_ramp_stands_rolled_not_pitched() {
    // A ramp rising 0.4 m over 4 m (10 %) along x, across the whole width: a vehicle heading +x
    // stands on it pitched nose up, one heading +y (turned 90 degrees) rolled, its right side
    // (toward +x) up.
    let text = format!(
        "{STRAIGHT}
[[ground.feature]]
kind = \"ramp\"
x_m = 0.0
length_m = 4.0
height_m = 0.4
[[fleet]]
id = \"along\"
start = [2.0, 0.0, 0.0]
external = true
[[fleet]]
id = \"across\"
start = [2.0, 3.0, 90.0]
external = true
"
    );
    let fleet = Fleet::from_world(&world(&text), StepConfig::SECV_1KHZ, 1).unwrap();
    let slope = 0.1f64.atan();
    let along = fleet.sims()[0].vehicle().state();
    let across = fleet.sims()[1].vehicle().state();
    // ISO 8855 (x forward, y left, z up): nose up is a negative pitch, left side up a positive
    // roll, so right side up a negative one.
    assert!(
        (along.attitude_rad.y + slope).abs() < 0.01,
        "pitch {}",
        along.attitude_rad.y
    );
    assert!(
        along.attitude_rad.x.abs() < 0.005,
        "roll {}",
        along.attitude_rad.x
    );
    assert!(
        (across.attitude_rad.x + slope).abs() < 0.01,
        "roll {}",
        across.attitude_rad.x
    );
    assert!(
        across.attitude_rad.y.abs() < 0.005,
        "pitch {}",
        across.attitude_rad.y
    );
    // Both stand where they were put, on all eight tires.
    for (sim, y) in fleet.sims().iter().zip([0.0, 3.0]) {
        let s = sim.vehicle().state();
        assert!((s.position_m.x - 2.0).abs() < 0.01 && (s.position_m.y - y).abs() < 0.01);
        assert!(sim.vehicle().outputs().fz_n.iter().all(|&f| f > 10.0));
    }
}

/// The multi-host lab's cut link, offline: host 3's vehicles (f2, f6, f10, f14; `ops/hosts.sh`
/// gives host k every fourth vehicle from the (k − 1)th) out of their controllers' reach for
/// 2 s, 12 s into the 16-vehicle convoy: their watchdogs brake them, their followers see them
/// where they were last heard, and their controllers answer after the whole gap at once when
/// their states come again. The column closes up again without one collision: no follower's
/// body ever reaches its predecessor's. (Before the follower knew stale states and long gaps,
/// f3 ran 0.21 m into f2 here; now its least gap is 0.13 m, under the 0.3 m standstill distance:
/// not asserted as more than a gap.)
#[test]
fn the_platoon_closes_up_after_a_two_second_outage_without_a_collision() {
    let (world, gains, outage) = lab_cut_offline();
    // The follower's rules for stale states are the daemon's watchdog's time.
    assert_eq!(
        secv_client::platoon::STALE_AFTER_S,
        secv_server::sim::DEFAULT_WATCHDOG_S
    );
    let (f, _) = secv_server::platoon::run_with_outage(&world, gains, 1, Some(&outage)).unwrap();
    assert_eq!(f.vehicles, 16);
    let least = f
        .followers
        .iter()
        .map(|x| (x.min_distance_m, x.id.as_str()))
        .fold((f64::INFINITY, ""), |a, b| if b.0 < a.0 { b } else { a });
    assert_eq!(f.collisions, 0, "least gap {least:?}");
    assert!(least.0 > 0.0, "least gap {least:?}");
    // The cut-off vehicles moved on again and drove the course with the others.
    drove_the_course(&f);
    // The outage did disturb the column: behind each cut-off vehicle the spacing error grew
    // beyond the same convoy's without it.
    let (calm, _) = secv_server::platoon::run(&world, gains, 1).unwrap();
    for &i in &outage.vehicles {
        let (behind, undisturbed) = (&f.followers[i], &calm.followers[i]);
        assert!(
            behind.peak_spacing_error_m > undisturbed.peak_spacing_error_m,
            "{}: {} m against {} m",
            behind.id,
            behind.peak_spacing_error_m,
            undisturbed.peak_spacing_error_m
        );
    }
}

/// The same outage heard as a network makes the followers hear the column: each answers its
/// own state at a served fleet's 100 Hz, from states 40 ms old (the lab's states and commands
/// crossed two routers each way in 2-20 ms). The column still closes up without a collision,
/// and the delay shows: the least gap is smaller than in process.
#[test]
fn the_platoon_closes_up_after_the_outage_heard_late_and_at_100_hz() {
    let (world, gains, outage) = lab_cut_offline();
    let least = |f: &secv_server::platoon::ConvoyFigures| {
        f.followers
            .iter()
            .map(|x| x.min_distance_m)
            .fold(f64::INFINITY, f64::min)
    };
    let heard = secv_server::platoon::Hearing {
        period_ticks: 10,
        delay_ticks: 40,
    };
    let (late, _) =
        secv_server::platoon::run_heard(&world, gains, 2, Some(&outage), heard).unwrap();
    assert_eq!(late.collisions, 0, "least gap {}", least(&late));
    assert!(least(&late) > 0.0, "least gap {}", least(&late));
    drove_the_course(&late);
    let (prompt, _) =
        secv_server::platoon::run_with_outage(&world, gains, 2, Some(&outage)).unwrap();
    assert!(
        least(&late) < least(&prompt),
        "{} m late against {} m in process",
        least(&late),
        least(&prompt)
    );
}

/// The 16-vehicle convoy, the shipped follower's gains, and the lab's cut offline: host 3's
/// vehicles out of reach for 2 s from 12 s.
fn lab_cut_offline() -> (
    secv_server::sim::fleet::FleetWorld,
    secv_client::platoon::PlatoonGains,
    secv_server::platoon::Outage,
) {
    let world =
        secv_server::sim::fleet::fleet_world_of(&scenarios_dir().join("convoy-16-dlc-2kmh.toml"))
            .unwrap();
    let gains = secv_client::platoon::PlatoonGains::default();
    let outage = secv_server::platoon::Outage {
        vehicles: vec![2, 6, 10, 14],
        from_tick: 12_000,
        ticks: 2_000,
    };
    (world, gains, outage)
}

/// Each follower drove the course and its run-out behind the leader.
fn drove_the_course(f: &secv_server::platoon::ConvoyFigures) {
    for x in &f.followers {
        assert!(
            x.distance_driven_m > 28.0,
            "{}: {} m",
            x.id,
            x.distance_driven_m
        );
    }
}
