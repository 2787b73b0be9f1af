"""Gymnasium environments of the SECV (the package's ``[gym]`` extra brings gymnasium).

``SecvEnv``: one simulation. An observation is the state's CSV row (``secv.COLUMNS``, SI units,
float64). An action is sixteen numbers in [-1, 1]: eight motor currents as fractions of the
motor's maximum, then eight wheel angles as fractions of the actuators' limit (wheels in
``secv.WHEELS`` order); with ``action="driver"`` it is two: the target speed as a fraction of
``max_speed_mps`` and the steering-wheel angle as a fraction of its limit. One step holds the
action for ``frame_skip`` ticks of 1 ms (10: a 100 Hz agent).

The reward and the termination are pluggable: ``reward(prev_row, row, action) -> float`` and
``terminated(row) -> bool`` over the rows (NumPy arrays indexed by ``secv.COLUMNS``). The defaults
reward distance driven along the vehicle's heading and end an episode when the body rolls or
pitches past 45 degrees; it is truncated when the scenario's time runs out.

Resets take a seed and ``options={"scenario": path}``; given ``scenarios=[...]``, a seeded reset
picks one of them with the environment's random generator.

``SecvVectorEnv``: ``n`` simulations stepped in one call with the GIL released (``secv.VecSim``),
as a ``gymnasium.vector.VectorEnv``; a finished simulation is reset in the same step
(``info["final_observation"]`` keeps its last row).
"""

from __future__ import annotations

from typing import Callable, Optional, Sequence

import gymnasium
import numpy as np
from gymnasium import spaces

from . import COLUMNS, Sim, VecSim

_IDX = {name: i for i, name in enumerate(COLUMNS)}


def default_reward(prev: np.ndarray, row: np.ndarray, action: np.ndarray) -> float:
    """Distance driven since the last step, m (along the heading)."""
    dx = row[_IDX["x_m"]] - prev[_IDX["x_m"]]
    dy = row[_IDX["y_m"]] - prev[_IDX["y_m"]]
    yaw = row[_IDX["yaw_rad"]]
    return float(dx * np.cos(yaw) + dy * np.sin(yaw))


def default_terminated(row: np.ndarray) -> bool:
    """The body rolled or pitched past 45 degrees, or the state is no longer finite."""
    if not np.all(np.isfinite(row)):
        return True
    return bool(abs(row[_IDX["roll_rad"]]) > np.pi / 4 or abs(row[_IDX["pitch_rad"]]) > np.pi / 4)


def _obs_space() -> spaces.Box:
    return spaces.Box(-np.inf, np.inf, shape=(len(COLUMNS),), dtype=np.float64)


class SecvEnv(gymnasium.Env):
    """One SECV simulation as a Gymnasium environment (see the module)."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        scenario: str,
        scenarios: Optional[Sequence[str]] = None,
        action: str = "wheels",
        frame_skip: int = 10,
        max_speed_mps: float = 1.0,
        reward: Callable[[np.ndarray, np.ndarray, np.ndarray], float] = default_reward,
        terminated: Callable[[np.ndarray], bool] = default_terminated,
    ):
        if action not in ("wheels", "driver"):
            raise ValueError(f"action {action!r}: 'wheels' or 'driver'")
        if int(frame_skip) < 1:
            raise ValueError("frame_skip must be at least 1")
        self.scenario = scenario
        self.scenarios = list(scenarios) if scenarios else None
        self.action_kind = action
        self.frame_skip = int(frame_skip)
        self.max_speed_mps = float(max_speed_mps)
        self.reward_fn = reward
        self.terminated_fn = terminated
        self._sim = Sim(scenario)
        s = self._sim.summary()
        self._max_a = s["max_current_a"]
        self._max_angle = s["max_wheel_angle_rad"]
        self._max_sw = s["max_wheel_angle_rad"] * s["steering_gear_ratio"]
        self.observation_space = _obs_space()
        n = 16 if action == "wheels" else 2
        self.action_space = spaces.Box(-1.0, 1.0, shape=(n,), dtype=np.float32)
        self._row = self._sim.observation()

    def _apply(self, a: np.ndarray) -> None:
        a = np.clip(np.asarray(a, dtype=np.float64), -1.0, 1.0)
        if self.action_kind == "wheels":
            self._sim.step(
                currents=(a[:8] * self._max_a).tolist(),
                steer=(a[8:] * self._max_angle).tolist(),
                combine="override",
            )
        else:
            self._sim.step(driver=(float(a[0]) * self.max_speed_mps, float(a[1]) * self._max_sw))

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        scenario = (options or {}).get("scenario")
        if scenario is None and self.scenarios and seed is not None:
            scenario = self.scenarios[int(self.np_random.integers(len(self.scenarios)))]
        if scenario is not None and scenario != self.scenario:
            self.scenario = scenario
            self._sim = Sim(scenario)
        else:
            self._sim.reset()
        self._row = self._sim.observation()
        return self._row.copy(), {"tick": self._sim.tick, "scenario": self.scenario}

    def step(self, action):
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action has shape {a.shape}: expected {self.action_space.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError("action holds a non-finite value")
        prev = self._row
        for _ in range(self.frame_skip):
            self._apply(a)
            if self._sim.done:
                break
        self._row = self._sim.observation()
        reward = float(self.reward_fn(prev, self._row, a))
        terminated = bool(self.terminated_fn(self._row))
        truncated = bool(self._sim.done) and not terminated
        info = {"tick": self._sim.tick, "cones_struck": self._sim.cones_struck}
        return self._row.copy(), reward, terminated, truncated, info


class SecvVectorEnv(gymnasium.vector.VectorEnv):
    """``n`` SECV simulations of one scenario stepped in one call (see the module). Actions are
    the wheels kind: sixteen numbers in [-1, 1] per simulation."""

    metadata = {"autoreset_mode": "SameStep"}

    def __init__(
        self,
        scenario: str,
        num_envs: int,
        frame_skip: int = 10,
        reward: Callable[[np.ndarray, np.ndarray, np.ndarray], float] = default_reward,
        terminated: Callable[[np.ndarray], bool] = default_terminated,
    ):
        self.scenario = scenario
        self.num_envs = int(num_envs)
        self.frame_skip = int(frame_skip)
        self.reward_fn = reward
        self.terminated_fn = terminated
        self._v = VecSim(scenario, self.num_envs)
        s = Sim(scenario).summary()
        self._scale = np.concatenate([np.full(8, s["max_current_a"]), np.full(8, s["max_wheel_angle_rad"])])
        self.single_observation_space = _obs_space()
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(16,), dtype=np.float32)
        self.observation_space = gymnasium.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self.action_space = gymnasium.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self._rows = self._v.rows()

    def reset(self, *, seed=None, options=None):
        for i in range(self.num_envs):
            self._v.reset(i)
        self._rows = self._v.rows()
        return self._rows.copy(), {}

    def step(self, actions):
        a = np.clip(np.asarray(actions, dtype=np.float64), -1.0, 1.0) * self._scale
        prev = self._rows
        for _ in range(self.frame_skip):
            rows = self._v.step(a)
        rewards = np.array([self.reward_fn(p, r, x) for p, r, x in zip(prev, rows, a)])
        terminated = np.array([self.terminated_fn(r) for r in rows])
        truncated = np.array(self._v.done()) & ~terminated
        info = {}
        ended = terminated | truncated
        if ended.any():
            info["final_observation"] = rows.copy()
            for i in np.flatnonzero(ended):
                self._v.reset(int(i))
            rows = self._v.rows()
        self._rows = rows
        return rows.copy(), rewards, terminated, truncated, info
