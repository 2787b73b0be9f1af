"""A fleet from Python: a fleet of one is the single vehicle, workers change no value, bodies
collide, and the Python platoon controller drives the convoy through the lane change."""

import importlib.util
import pathlib

import numpy as np
import pytest

import secv

EXAMPLES = pathlib.Path(__file__).resolve().parents[1] / "examples"

STRAIGHT = """
vehicle = "{vehicle}"
duration_s = 3.0
[road]
mu = 0.8
[maneuver]
kind = "straight"
length_m = 30.0
[driver]
speed_kmh = 4.0
"""


def straight(scenarios, fleet=""):
    return STRAIGHT.format(vehicle=scenarios / "vehicles" / "secv-corrected.toml") + fleet


def test_a_fleet_of_one_is_the_single_vehicle(scenarios):
    text = straight(scenarios)
    fleet = secv.Fleet(straight(scenarios, '[[fleet]]\nid = "car1"\n'))
    sim = secv.Sim(text)
    assert fleet.ids == ["car1"] and len(fleet) == 1
    for _ in range(300):
        fleet.step(10)
        for _ in range(10):
            sim.step()
        assert fleet.states()[0].row() == sim.state().row()


def test_workers_change_no_value_and_bodies_collide(scenarios):
    entries = "".join(
        f'[[fleet]]\nid = "v{i}"\nstart = [{-1.0 * (i % 6)}, {2.0 * (i // 6)}, {10.0 * (i % 3) - 10.0}]\nexternal = {"true" if i % 2 else "false"}\n'
        for i in range(12)
    )
    one, two = secv.Fleet(straight(scenarios, entries), 1), secv.Fleet(straight(scenarios, entries), 2)
    assert two.workers == 2
    hits_one, hits_two = one.step(3000), two.step(3000)
    assert hits_one and hits_one == hits_two
    assert all(len(h) == 3 and h[0] != h[1] for h in hits_one)
    assert [s.row() for s in one.states()] == [s.row() for s in two.states()]


def test_bad_fleets_and_commands_are_refused(scenarios):
    with pytest.raises(ValueError, match=r"fleet\[1\]\.id"):
        secv.Fleet(straight(scenarios, '[[fleet]]\nid = "a"\n[[fleet]]\nid = "a"\n'))
    with pytest.raises(ValueError, match="workers"):
        secv.Fleet(straight(scenarios, '[[fleet]]\nid = "a"\n'), 0)
    f = secv.Fleet(straight(scenarios, '[[fleet]]\nid = "a"\n'))
    with pytest.raises(ValueError, match="refused"):
        f.drive(0, 1e6, 0.0)
    with pytest.raises(ValueError, match="fewer"):
        f.drive(3, 0.5, 0.0)


def test_the_python_platoon_drives_the_convoy_through_the_lane_change():
    spec = importlib.util.spec_from_file_location("platoon", EXAMPLES / "platoon.py")
    platoon = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(platoon)
    r = platoon.run("convoy-4-dlc-2kmh")
    assert r["ids"] == ["f1", "f2", "f3"]
    assert r["collisions"] == []
    assert np.all(r["driven_m"] > 28.0), r["driven_m"]
    assert np.all(r["least_gap_m"] > 0.25), r["least_gap_m"]
    assert np.all((r["peak_spacing_error_m"] > 0.005) & (r["peak_spacing_error_m"] < 0.1)), r["peak_spacing_error_m"]
