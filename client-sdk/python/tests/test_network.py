"""Against a daemon over loopback: a Python lockstep controller gives the same states, to the
byte, as the Rust TVC example given the same commands; the services answer; bad input raises an
exception that names it, and what reaches the daemon out of range is rejected and counted."""

import os
import pathlib
import subprocess
import time

import pytest

import secv

EXAMPLES = pathlib.Path(os.environ.get("SECV_SERVER", "target/debug/secv-server")).parent / "examples"


class PyTvc(secv.Controller):
    """A Python controller whose commands are the shipped TVC's (stepped through secv)."""

    name = "py-tvc"

    def __init__(self, summary):
        self.inner = secv.RustController("tvc", summary)
        self.seen = []

    def update(self, state):
        self.seen.append(state.tick)
        return self.inner.update(state)


def test_a_python_lockstep_controller_matches_the_rust_example(daemon_factory, scenarios, tmp_path):
    scenario = str(scenarios / "sine-with-dwell-mu03.toml")
    args = ["--clock", "lockstep", "--scenario", scenario, "--duration-s", "4"]
    py_csv, rust_csv = tmp_path / "python.csv", tmp_path / "rust.csv"

    a = daemon_factory(17541, *args, "--csv", str(py_csv))
    v = secv.Vehicle.connect("py-tvc", endpoint=a.endpoint, lockstep=True, period_ticks=5)
    v.wait_for_server(30.0)
    ctl = PyTvc(v.params()["summary"])
    answered = secv.run_controller(ctl, vehicle=v, timeout_s=3.0)
    v.close()
    assert a.proc.wait(timeout=60) == 0
    assert answered >= 799, f"{answered} states answered of 800"

    b = daemon_factory(17542, *args, "--csv", str(rust_csv))
    tvc = subprocess.Popen(
        [str(EXAMPLES / "tvc"), "--connect", b.endpoint, "--lockstep"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        assert b.proc.wait(timeout=120) == 0
    finally:
        tvc.terminate()
        tvc.wait(timeout=30)
    py, rust = py_csv.read_bytes(), rust_csv.read_bytes()
    assert py.count(b"\n") == 4001
    assert py == rust, "the Python controller's run differs from the Rust example's"


def test_services_answer(daemon_factory, scenarios):
    d = daemon_factory(17543, "--clock", "lockstep", "--scenario", str(scenarios / "step-steer.toml"))
    v = d.operator()
    info = v.info()
    assert info["vehicle_id"] == "secv" and info["rate_hz"] == 1000.0
    assert info["vehicles"] == ["secv"], "a single daemon serves one vehicle"
    p = v.params()
    assert p["summary"]["mass_kg"] > 30 and "[mass]" in p["vehicle_toml"]
    assert v.step(200) >= 200
    s = v.latest_state(5.0)
    assert s.tick >= 200
    assert v.reset() == 0
    assert v.load_scenario("straight-2kmh.toml") == 0
    with pytest.raises(RuntimeError, match="refused"):
        v.load_scenario("../../etc/passwd")
    v.close()
    with pytest.raises(RuntimeError, match="closed"):
        v.info()


def test_bad_input_raises_and_the_daemon_counts_rejections(daemon_factory, scenarios):
    d = daemon_factory(17544, "--scenario", str(scenarios / "straight-2kmh.toml"))
    v = d.operator("py-bad")
    with pytest.raises(ValueError, match="speed_mps is NaN"):
        v.send_driver(speed_mps=float("nan"))
    with pytest.raises(TypeError, match="speed_mps must be a number, not str"):
        v.send_driver(speed_mps="fast")
    with pytest.raises(ValueError, match="give one of speed_mps and throttle"):
        v.send_driver()
    with pytest.raises(ValueError, match="currents has 3 values"):
        v.send_wheels(currents=[1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match=r"steer\[4\] \(3l\) is inf"):
        v.send_wheels(steer=[0.0] * 4 + [float("inf")] + [0.0] * 3)
    with pytest.raises(ValueError, match="answers -1"):
        v.send_wheels(currents=[0.0] * 8, answers=-1)
    # Finite but beyond the vehicle: it reaches the daemon, which rejects and counts it.
    diag = v.diag_reader()
    for _ in range(5):
        v.send_driver(speed_mps=1000.0)
        v.send_wheels(steer=[3.0] * 8)
    deadline = time.monotonic() + 20
    while True:
        m = diag.next(5.0)
        r = m["rejected_by_reason"]
        if r["SpeedRange"] >= 5 and r["SteerRange"] >= 5:
            break
        assert time.monotonic() < deadline, f"rejections not counted: {r}"
    assert d.proc.poll() is None, "the daemon keeps running"
    v.close()
