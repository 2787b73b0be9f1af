"""A platoon controller in Python: a convoy of SECVs behind a leader on the built-in driver.

Each follower runs cooperative adaptive cruise control with a constant time-gap spacing policy
(Ploeg et al., "Design and experimental evaluation of cooperative adaptive cruise control",
IEEE ITSC 2011: h * du/dt = -u + kp * e + kd * de/dt + u_prev, the predecessor's measured
acceleration as u_prev) and pure pursuit on the leader's trail; the spacing is measured along
that trail. It is the law of ``secv_client::platoon::Follower``, written again here in Python.
The fleet is simulated in this process (``secv.Fleet``), its commands checked as the daemon
checks a controller's, at 200 Hz.

    python examples/platoon.py convoy-4-dlc-2kmh
"""

import argparse
import math

import numpy as np

import secv

#: The controller's period, ticks of 1 ms (200 Hz).
PERIOD_TICKS = 5
#: Spacing of the leader's trail, m.
TRAIL_STEP_M = 0.02


class Follower:
    """One follower: its CACC state and the leader's trail it steers along."""

    def __init__(self, summary, standstill_m=0.3, time_gap_s=0.6, kp=0.2, kd=0.7, preview_min_m=0.5, preview_time_s=1.0):
        self.r, self.h, self.kp, self.kd = standstill_m, time_gap_s, kp, kd
        self.preview_min_m, self.preview_time_s = preview_min_m, preview_time_s
        self.length_m = summary["body_length_m"]
        self.gear_ratio = summary["steering_gear_ratio"]
        ax = summary["axle_x_m"]
        centre = 0.5 * (ax[2] + ax[3])  # front-two-axle steering turns about axles 3 and 4
        self.lever_m = max(abs(ax[0] - centre), abs(ax[1] - centre), 1e-3)
        self.u = 0.0
        self.target = 0.0
        self.trail = []  # (x, y, arc length)
        self.near = 0
        self.near_pred = 0

    def _push(self, p):
        if not self.trail:
            self.trail.append((p[0], p[1], 0.0))
            return
        x, y, s = self.trail[-1]
        d = math.hypot(p[0] - x, p[1] - y)
        if d >= TRAIL_STEP_M:
            self.trail.append((p[0], p[1], s + d))

    def _locate(self, p, hint):
        lo, hi = max(0, hint - 10), min(len(self.trail), hint + 100)
        best, k = min((math.hypot(x - p[0], y - p[1]), k) for k, (x, y, _) in enumerate(self.trail[lo:hi], lo))
        a, b = (k, k + 1) if k + 1 < len(self.trail) else (max(k - 1, 0), k)
        (xa, ya, _), (xb, yb, _) = self.trail[a], self.trail[b]
        tx, ty = xb - xa, yb - ya
        n = max(math.hypot(tx, ty), 1e-9)
        x, y, s = self.trail[k]
        return k, s + ((p[0] - x) * tx + (p[1] - y) * ty) / n

    def update(self, own, pred, leader, dt):
        """The command (target speed m/s, steering-wheel angle rad) and the spacing error."""
        o, p, lead = own.position_m[:2], pred.position_m[:2], leader.position_m[:2]
        if not self.trail:
            d = math.hypot(lead[0] - o[0], lead[1] - o[1])
            n = max(int(d / TRAIL_STEP_M), 1)
            for k in range(n + 1):
                f = k / n
                self.trail.append((o[0] + f * (lead[0] - o[0]), o[1] + f * (lead[1] - o[1]), f * d))
            self.near_pred = int(math.hypot(p[0] - o[0], p[1] - o[1]) / max(d, 1e-9) * n)
        self._push(lead)
        self.near, s_own = self._locate(o, self.near)
        self.near_pred, s_pred = self._locate(p, self.near_pred)
        v, a = own.velocity_mps[0], own.accel_mps2[0]
        distance = s_pred - s_own - self.length_m
        e = distance - (self.r + self.h * v)
        e_rate = pred.velocity_mps[0] - v - self.h * a
        self.u += (-self.u + self.kp * e + self.kd * e_rate + pred.accel_mps2[0]) / self.h * dt
        self.target = min(max(self.target + self.u * dt, 0.0), 5.0)
        if distance < 0.5 * self.r and pred.velocity_mps[0] < 0.05:
            self.target, self.u = 0.0, min(self.u, 0.0)
        return self.target, self._steer(own), distance, e

    def _steer(self, own):
        x, y = own.position_m[:2]
        yaw = own.attitude_rad[2]
        preview = max(self.preview_time_s * abs(own.velocity_mps[0]), self.preview_min_m)
        tx, ty, _ = self.trail[-1]
        for px, py, _ in self.trail[self.near:]:
            if math.hypot(px - x, py - y) >= preview:
                tx, ty = px, py
                break
        dx, dy = tx - x, ty - y
        c, s = math.cos(yaw), math.sin(yaw)
        lx, ly = c * dx + s * dy, -s * dx + c * dy
        curvature = 2.0 * ly / max(lx * lx + ly * ly, 1e-6)
        return self.gear_ratio * math.atan(curvature * self.lever_m)


def run(scenario, workers=1):
    """Runs the convoy to its end: each follower's peak spacing error (m), least gap (m),
    distance driven along x (m), and the collisions."""
    fleet = secv.Fleet(scenario, workers)
    n = len(fleet)
    if n < 2 or fleet.external(0) or not all(fleet.external(i) for i in range(1, n)):
        raise ValueError("a convoy is a driven leader and external followers")
    followers = [Follower(fleet.summary(i)) for i in range(1, n)]
    start_x = [s.position_m[0] for s in fleet.states()]
    peak = np.zeros(n - 1)
    gap = np.full(n - 1, np.inf)
    collisions = []
    dt = PERIOD_TICKS * 1e-3
    while fleet.tick < fleet.duration_ticks:
        states = fleet.states()
        for i in range(1, n):
            speed, steer, distance, e = followers[i - 1].update(states[i], states[i - 1], states[0], dt)
            peak[i - 1] = max(peak[i - 1], abs(e))
            gap[i - 1] = min(gap[i - 1], distance)
            fleet.drive(i, speed, steer)
        collisions += fleet.step(PERIOD_TICKS)
    end_x = [s.position_m[0] for s in fleet.states()]
    driven = np.array(end_x[1:]) - np.array(start_x[1:])
    return {"ids": fleet.ids[1:], "peak_spacing_error_m": peak, "least_gap_m": gap, "driven_m": driven, "collisions": collisions}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scenario", nargs="?", default="convoy-4-dlc-2kmh")
    ap.add_argument("--workers", type=int, default=1)
    a = ap.parse_args()
    r = run(a.scenario, a.workers)
    print(f"collisions: {len(r['collisions'])}")
    for k, i in enumerate(r["ids"]):
        print(f"{i}: peak spacing error {1e3 * r['peak_spacing_error_m'][k]:.1f} mm, least gap {1e3 * r['least_gap_m'][k]:.0f} mm, drove {r['driven_m'][k]:.2f} m")


if __name__ == "__main__":
    main()
