"""secv: the SECV 8x8 vehicle-dynamics simulator from Python.

Offline, in this process (the same code and the same numbers as ``secv-server run``)::

    import secv
    data = secv.run("dlc-1kmh")                      # {column: numpy array}, one row per tick
    sim = secv.Sim("dlc-1kmh")                       # a shipped scenario (secv.scenarios()),
                                                     # or a path to a file, or TOML text
    sim.step(currents=[0.2] * 8)                     # one 1 ms tick, 0.2 A added on every motor
    print(sim.state().rate_radps[2])

Against a running daemon (``secv-server serve``), as a controller::

    class Tvc(secv.Controller):
        name = "py-tvc"
        def update(self, state):
            return secv.Command(currents=[0.1, -0.1] * 4)

    secv.run_controller(Tvc(), endpoint="tcp/127.0.0.1:7447", lockstep=True, period_ticks=5)

A Gymnasium environment is in ``secv.gym``.
"""

from __future__ import annotations

import json
import os
from typing import Callable, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _secv
from ._secv import COLUMNS, SCHEMA_VERSION, SENSOR_COLUMNS, VERSION, Command, State

__all__ = [
    "COLUMNS",
    "SENSOR_COLUMNS",
    "SCHEMA_VERSION",
    "VERSION",
    "Command",
    "Controller",
    "Fleet",
    "RustController",
    "Sim",
    "SingleTrack",
    "State",
    "VecSim",
    "Vehicle",
    "lqr",
    "run",
    "run_controller",
    "scenarios",
    "validate",
]

__version__ = VERSION

ScenarioLike = Union[str, "os.PathLike[str]"]


def _scenario(scenario) -> str:
    """A scenario argument as the extension takes it: a shipped scenario's name, a path (``str``
    or ``os.PathLike``) or TOML text."""
    if isinstance(scenario, os.PathLike):
        return os.fspath(scenario)
    if not isinstance(scenario, str):
        raise TypeError(
            f"scenario must be a shipped scenario's name, a path or TOML text, not {type(scenario).__name__}"
        )
    return scenario


def scenarios() -> List[str]:
    """The names of the scenarios shipped in the package (``secv.run("dlc-1kmh")``)."""
    return sorted(_secv.scenario_names())

#: Wheel names, in the order of every per-wheel list.
WHEELS = ("1l", "1r", "2l", "2r", "3l", "3r", "4l", "4r")


def _columns_dict(rows: np.ndarray):
    return {name: rows[:, i] for i, name in enumerate(COLUMNS)}


def run(scenario: ScenarioLike, as_frame: bool = False, sensors: bool = False, set: Optional[Dict[str, object]] = None):
    """Runs a scenario to its end with its built-in driver, as ``secv-server run`` does.

    ``scenario`` is a path to a scenario file or its TOML text. Returns a dict of NumPy arrays,
    one per CSV column (``COLUMNS``, SI units), one value per tick, equal value for value to
    ``secv-server run --csv``; with ``as_frame=True`` a pandas DataFrame instead (pandas must be
    installed). With ``sensors=True`` it returns ``(states, sensors)``: ``sensors`` maps each
    sensor the scenario fits (its ``[sensors]``) to a dict of arrays (or a DataFrame), one per
    column of ``secv-server run --sensors DIR``'s ``<name>.csv`` (``t_s``, ``t_pub_s``, ``seq``
    and the sensor's own), one value per measurement, at the sensor's own rate.

    ``set`` overrides keys of the scenario's files without editing them: a dotted key of the
    scenario (``{"road.mu": 0.3, "driver.speed_kmh": 2.0}``) or, after ``vehicle.``, of its
    vehicle file (``{"vehicle.mass.sprung_kg": 32.0}``); a value out of range is a
    ``ValueError`` naming the key, as the file would be. ``Sim``, ``VecSim`` and the Gymnasium
    environments take the same ``set``.
    """
    scenario = _scenario(scenario)
    if sensors:
        n, data, per_sensor = _secv.run_sensors_raw(scenario, set)
    else:
        n, data = _secv.run_raw(scenario, set)
        per_sensor = []
    # Owned, writable arrays (not views of the extension's bytes).
    rows = np.frombuffer(data, dtype="<f8").reshape(n, len(COLUMNS)).copy()

    def table(r, cols):
        if as_frame:
            import pandas as pd

            return pd.DataFrame(r, columns=list(cols))
        return {name: r[:, i] for i, name in enumerate(cols)}

    states = table(rows, COLUMNS)
    if not sensors:
        return states
    measured = {}
    for name, cols, k, raw in per_sensor:
        measured[name] = table(np.frombuffer(raw, dtype="<f8").reshape(k, len(cols)).copy(), cols)
    return states, measured


def validate(scenario: str, out: str = "validation", measured: Optional[str] = None) -> dict:
    """Validates a scenario file as ``secv-server validate`` does: runs it, compares it with the
    seed's figures in its ``[seed]`` section (and with a measured log CSV when given), writes
    report.md and metrics.json into ``out``, and returns the metrics. The PNG plots are the
    command line's (``secv-server validate``): the package is built without the plotting crates."""
    return json.loads(_secv.validate_json(str(scenario), str(out), None if measured is None else str(measured)))


class Sim:
    """A scenario simulated in this process, one 1 ms tick at a time.

    Without commands its built-in driver drives, exactly as in ``secv-server run``. ``step``
    takes per-wheel ``currents`` (A) and ``steer`` angles (rad), added to the driver's (or, with
    ``combine="override"``, replacing them), or a ``driver`` command ``(speed m/s,
    steering-wheel angle rad)`` in place of the built-in driver. Commands go through the same
    arbiter as the daemon's: they hold until replaced and are released after 100 ms without one.
    """

    def __init__(self, scenario: ScenarioLike, set: Optional[Dict[str, object]] = None):
        self._sim = _secv.Sim(_scenario(scenario), set)

    def __deepcopy__(self, memo) -> "Sim":
        """A copy as it is now, stepping on to the same bytes (``copy.copy`` alike; a ``Sim``
        does not pickle)."""
        new = Sim.__new__(Sim)
        new._sim = self._sim.copy()
        return new

    def __copy__(self) -> "Sim":
        return self.__deepcopy__({})

    def step(
        self,
        currents: Optional[Sequence[float]] = None,
        steer: Optional[Sequence[float]] = None,
        driver: Optional[Tuple[float, float]] = None,
        mode: str = "front-two-axle",
        combine: str = "add",
    ) -> None:
        """One tick, with the given commands (see the class)."""
        self._sim.step(_floats("currents", currents), _floats("steer", steer), _pair("driver", driver), mode, combine)

    def run_ticks(self, n: int) -> None:
        """``n`` ticks with the built-in driver (and any command still in force)."""
        self._sim.run_ticks(int(n))

    def state(self) -> State:
        """The current state."""
        return self._sim.state()

    def observation(self) -> np.ndarray:
        """The current state's CSV row as a float64 array (``COLUMNS`` order)."""
        return np.asarray(self._sim.row(), dtype=np.float64)

    def sensors(self) -> dict:
        """What the scenario's sensors published at the last tick: sensor name to a dict of its
        CSV columns (``t_s``, ``t_pub_s``, ``seq`` and the sensor's own: see ``SENSOR_COLUMNS``),
        for each sensor that published; empty without ``[sensors]``."""
        return {name: dict(zip(SENSOR_COLUMNS[name], row)) for name, row in self._sim.sensors()}

    def reset(self, vary: Optional[Tuple[float, float, float, float]] = None) -> None:
        """Back to the scenario's start; with ``vary = (dy_m, dyaw_rad, speed_mps, mu)`` to a
        start moved across by ``dy_m``, turned by ``dyaw_rad``, already rolling at
        ``speed_mps``, on a road of friction ``mu`` (not on a ground with heights)."""
        self._sim.reset(None if vary is None else tuple(float(x) for x in vary))

    @property
    def tick(self) -> int:
        """Ticks taken."""
        return self._sim.tick

    @property
    def time_s(self) -> float:
        """Simulated time, s."""
        return self._sim.time_s

    @property
    def duration_ticks(self) -> int:
        """The scenario's length, ticks."""
        return self._sim.duration_ticks

    @property
    def done(self) -> bool:
        """Whether the scenario's time has run out."""
        return self._sim.done

    @property
    def distance_from_path_m(self) -> float:
        """How far the mass centre lies from the path the scenario's driver follows, m (for an
        open-loop manoeuvre, the straight line it starts on)."""
        return self._sim.distance_from_path_m

    @property
    def has_course(self) -> bool:
        """Whether the scenario lays out a course of cones (a lane change, a slalom)."""
        return self._sim.has_course

    @property
    def cones_struck(self) -> int:
        """Cones struck so far."""
        return self._sim.cones_struck

    def summary(self) -> dict:
        """The vehicle's summary, as ``Vehicle.params()['summary']`` gives it: masses, axles,
        cornering stiffnesses, motor and steering limits."""
        return json.loads(self._sim.summary_json())


class Fleet:
    """Many SECVs in one world (a scenario's ``[[fleet]]``), one ground, one clock, stepped on
    ``workers`` threads with the GIL released; bodies that meet push each other apart.

    ``step(n)`` returns the collisions the ``n`` ticks began, as ``(id, id, tick)``.
    ``states()`` gives every vehicle's ``State``; ``drive(i, speed_mps, steering_wheel_rad)``
    commands vehicle ``i`` (an ``external`` one stands braked without), checked and held as the
    daemon holds a controller's command (released after 100 ms without one).
    """

    def __init__(self, scenario: ScenarioLike, workers: int = 1):
        self._f = _secv.Fleet(_scenario(scenario), int(workers))

    @property
    def ids(self) -> List[str]:
        return self._f.ids

    def __len__(self) -> int:
        return len(self._f)

    def step(self, n: int = 1) -> List[Tuple[str, str, int]]:
        return self._f.step(int(n))

    def states(self) -> List[State]:
        return self._f.states()

    def drive(self, i: int, speed_mps: float, steering_wheel_rad: float, mode: str = "front-two-axle") -> None:
        self._f.drive(int(i), float(speed_mps), float(steering_wheel_rad), mode)

    def external(self, i: int) -> bool:
        return self._f.external(int(i))

    def summary(self, i: int) -> dict:
        """Vehicle ``i``'s figures (as ``Vehicle.params()`` gives them) and ``body_length_m``."""
        return json.loads(self._f.summary_json(int(i)))

    @property
    def tick(self) -> int:
        return self._f.tick

    @property
    def duration_ticks(self) -> int:
        return self._f.duration_ticks

    @property
    def collisions_total(self) -> int:
        return self._f.collisions_total

    @property
    def workers(self) -> int:
        return self._f.workers


class VecSim:
    """``n`` simulations of one scenario stepped in one call, the GIL released.

    An action per simulation is sixteen numbers: eight motor currents (A) then eight wheel
    angles (rad), replacing the built-in driver's (the driver keeps only its speed controller's
    state). ``step`` returns the new rows, shape ``(n, len(COLUMNS))``.
    """

    def __init__(
        self, scenario: ScenarioLike, n: int, set: Optional[Dict[str, object]] = None, threads: Optional[int] = None
    ):
        """``threads``: how many threads a step spreads the simulations over (default: the
        machine's cores, never more than ``n``): a fixed pool, started here and ended with the
        ``VecSim``, the calling thread one of them. Each thread always steps the same run of the
        simulations, so the rows are the same bytes with any number."""
        self._v = _secv.VecSim(_scenario(scenario), int(n), set, None if threads is None else int(threads))
        self.n = int(n)

    def step(self, actions: np.ndarray, ticks: int = 1, skip: Optional[Sequence[bool]] = None) -> np.ndarray:
        """Every simulation ``ticks`` ticks with its action held (one whose scenario time has
        run out, no further; one that ``skip`` marks, not at all); the new rows."""
        a = np.ascontiguousarray(actions, dtype="<f8")
        if a.shape != (self.n, 16):
            raise ValueError(f"actions has shape {a.shape}: expected ({self.n}, 16)")
        out = self._v.step(a.tobytes(), int(ticks), None if skip is None else [bool(x) for x in skip])
        return np.frombuffer(out, dtype="<f8").reshape(self.n, len(COLUMNS)).copy()

    def rows(self) -> np.ndarray:
        return np.frombuffer(self._v.rows(), dtype="<f8").reshape(self.n, len(COLUMNS)).copy()

    def reset(self, i: int, vary: Optional[Tuple[float, float, float, float]] = None) -> None:
        """Simulation ``i`` back to its start (``vary`` as in ``Sim.reset``)."""
        self._v.reset(int(i), None if vary is None else tuple(float(x) for x in vary))

    def cones_struck(self) -> List[int]:
        return self._v.cones_struck()

    def distance_from_path_m(self) -> List[float]:
        return self._v.distance_from_path_m()

    @property
    def threads(self) -> int:
        return self._v.threads

    def ticks(self) -> List[int]:
        return self._v.ticks()

    def done(self) -> List[bool]:
        return self._v.done()

    def __len__(self) -> int:
        return self.n


def _floats(name: str, v) -> Optional[List[float]]:
    if v is None:
        return None
    try:
        out = [float(x) for x in v]
    except (TypeError, ValueError) as e:
        raise TypeError(f"{name} must be eight numbers, one per wheel: {e}") from None
    return out


def _pair(name: str, v) -> Optional[Tuple[float, float]]:
    if v is None:
        return None
    try:
        a, b = v
        return float(a), float(b)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be (speed_mps, steering_wheel_rad)") from None


class Vehicle:
    """A connection to one vehicle of a running daemon (``secv-client``'s ``Vehicle``).

    ``Vehicle.connect(name, vehicle_id, endpoint=..., lockstep=False, period_ticks=1)`` joins as
    controller ``name`` (a liveliness token announces it; the daemon acts only on commands from
    named controllers with a live token). Waits release the GIL.
    """

    def __init__(self, inner):
        self._v = inner

    @classmethod
    def connect(
        cls,
        name: str,
        vehicle_id: str = "secv",
        endpoint: str = "tcp/127.0.0.1:7447",
        lockstep: bool = False,
        period_ticks: int = 1,
        zenoh_config: Optional[str] = None,
        state_buffer: int = 4096,
    ) -> "Vehicle":
        return cls(_secv.Vehicle.connect(name, vehicle_id, endpoint, lockstep, int(period_ticks), zenoh_config, int(state_buffer)))

    def wait_for_server(self, timeout_s: float = 10.0) -> None:
        """Waits until the daemon answers (``TimeoutError`` otherwise)."""
        self._v.wait_for_server(float(timeout_s))

    def recv_state(self, timeout_s: float = 1.0) -> State:
        """The next state, oldest first (``TimeoutError`` when none comes)."""
        return self._v.recv_state(float(timeout_s))

    def latest_state(self, timeout_s: float = 1.0) -> State:
        """The newest state, older ones dropped."""
        return self._v.latest_state(float(timeout_s))

    def send_driver(
        self,
        speed_mps: Optional[float] = None,
        steering_wheel_rad: float = 0.0,
        throttle: Optional[float] = None,
        mode: str = "front-two-axle",
        answers: Optional[int] = None,
    ) -> None:
        """A driver command: a target speed (m/s) or a throttle (-1..1), a steering-wheel angle
        (rad, positive left). A non-finite value raises ``ValueError``; one out of the vehicle's
        range reaches the daemon, which rejects and counts it (``diag_reader``)."""
        self._v.send_driver(_opt_float("speed_mps", speed_mps), float(steering_wheel_rad), _opt_float("throttle", throttle), mode, answers)

    def send_wheels(
        self,
        currents: Optional[Sequence[float]] = None,
        steer: Optional[Sequence[float]] = None,
        combine: str = "add",
        answers: Optional[int] = None,
    ) -> None:
        """A wheels command: eight currents (A) and/or eight wheel angles (rad)."""
        self._v.send_wheels(_floats("currents", currents), _floats("steer", steer), combine, answers)

    def send_command(self, command: Optional[Command], answers: Optional[int] = None) -> None:
        """A controller's command (``None``: a plain answer in lockstep)."""
        self._v.send_command(command if command is not None else Command(), answers)

    def answer(self, tick: int) -> None:
        """Answers the state of ``tick`` without commanding (lockstep)."""
        self._v.answer(int(tick))

    def info(self) -> dict:
        """``srv/info``: schema, vehicle id, rate, clock, scenario, tick."""
        return json.loads(self._v.info_json())

    def params(self) -> dict:
        """``srv/params``: the vehicle file in force and its ``summary`` (what ``SingleTrack``
        and ``RustController`` take)."""
        return json.loads(self._v.params_json())

    def reset(self) -> int:
        """``srv/reset``: the scenario again from its start."""
        return self._v.reset()

    def load_scenario(self, name: str) -> int:
        """``srv/scenario``: a scenario of the daemon's scenario root, by name."""
        return self._v.load_scenario(name)

    def step(self, ticks: int) -> int:
        """``srv/step``: run ``ticks`` ticks (lockstep, no lockstep controller)."""
        return self._v.step(int(ticks))

    def diag_reader(self) -> "DiagReader":
        """A reader of the daemon's ``diag`` (counters, rejections by reason)."""
        return DiagReader(self._v.diag_reader())

    @property
    def name(self) -> str:
        return self._v.name

    @property
    def period_ticks(self) -> int:
        return self._v.period_ticks

    @property
    def lockstep(self) -> bool:
        return self._v.lockstep

    def close(self) -> None:
        """Withdraws the token and closes the session."""
        self._v.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class DiagReader:
    """The daemon's ``diag`` messages (10 Hz), as dicts."""

    def __init__(self, inner):
        self._r = inner

    def next(self, timeout_s: float = 1.0) -> dict:
        return json.loads(self._r.next_json(float(timeout_s)))


def _opt_float(name: str, v) -> Optional[float]:
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
        raise TypeError(f"{name} must be a number, not {type(v).__name__}")
    return float(v)


class Controller:
    """A controller: subclass, set ``name``, implement ``update(state) -> Command | None``.

    Runs under ``run_controller``, in real time or in lockstep, unchanged.
    """

    name: str = "python"

    def update(self, state: State) -> Optional[Command]:  # pragma: no cover - abstract
        raise NotImplementedError


class RustController(Controller):
    """One of the shipped Rust controllers (``tvc``, ``lqr-yaw``, ``ars-lqr``, ``ars-zss``),
    stepped from Python: the commands are the Rust example's."""

    def __init__(self, name: str, summary: dict):
        self._c = _secv.RustController(name, json.dumps(summary))
        self.name = name

    def update(self, state: State) -> Optional[Command]:
        return self._c.update(state)


def run_controller(
    controller: Controller,
    vehicle: Optional[Vehicle] = None,
    vehicle_id: str = "secv",
    endpoint: str = "tcp/127.0.0.1:7447",
    lockstep: bool = False,
    period_ticks: int = 1,
    timeout_s: float = 3.0,
    until: Optional[Callable[[State], bool]] = None,
) -> int:
    """Runs ``controller`` against the daemon until ``until(state)`` holds or states stop
    coming for ``timeout_s``; returns the number of states answered.

    As ``secv_client::control::run``: every ``period_ticks``-th state is answered once (in
    lockstep the daemon runs that many ticks per answer), a state published again while the
    daemon waits is skipped, and a reset daemon is followed from its new tick. Given a
    ``vehicle``, uses it; otherwise connects as ``controller.name``.
    """
    own = vehicle is None
    if vehicle is None:
        vehicle = Vehicle.connect(controller.name, vehicle_id, endpoint, lockstep, period_ticks)
    try:
        period = vehicle.period_ticks
        last = None
        next_due = None
        answered = 0
        while True:
            try:
                s = vehicle.recv_state(timeout_s)
            except TimeoutError:
                return answered
            if last == s.tick:
                continue
            if last is not None and s.tick < last:
                next_due = None
            last = s.tick
            if until is not None and until(s):
                return answered
            if next_due is not None and s.tick < next_due:
                continue
            next_due = s.tick + period
            vehicle.send_command(controller.update(s), s.tick)
            answered += 1
    finally:
        if own:
            vehicle.close()


class SingleTrack:
    """The linear n-axle single-track model of the vehicle in force (from ``params()['summary']``):
    state [side slip rad, yaw rate rad/s]."""

    def __init__(self, summary: dict):
        self._m = _secv.SingleTrack(json.dumps(summary))

    def a(self, v: float) -> np.ndarray:
        return np.array(self._m.a(float(v)))

    def b_moment(self) -> np.ndarray:
        return np.array(self._m.b_moment())

    def b_steer(self, v: float, axles: Sequence[int]) -> np.ndarray:
        return np.array(self._m.b_steer(float(v), [int(a) for a in axles]))

    def steady_state(self, v: float, delta: Sequence[float]) -> np.ndarray:
        return np.array(self._m.steady_state(float(v), [float(d) for d in delta]))

    def reference_yaw_rate(self, v: float, front_delta: Sequence[float]) -> float:
        return self._m.reference_yaw_rate(float(v), [float(d) for d in front_delta])


def lqr(a, b, q, r: float, dt: float) -> Dict[str, object]:
    """LQR for ``x' = A x + b u`` sampled at ``dt``: ``{"k": gain (u = -k x), "residual":
    Riccati residual, "eigenvalues": closed-loop eigenvalues}``."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float).reshape(2)
    q = np.asarray(q, dtype=float)
    k, res, ev = _secv.lqr(a.tolist(), b.tolist(), q.tolist(), float(r), float(dt))
    return {"k": np.array(k), "residual": res, "eigenvalues": [complex(re, im) for re, im in ev]}


# With gymnasium installed, its ids (``gymnasium.make("secv/DoubleLaneChange-v0")``) are
# registered as the package is imported.
def _register_gym() -> None:
    import importlib.util

    if importlib.util.find_spec("gymnasium") is not None:
        from . import gym  # noqa: F401  (registers)


_register_gym()
