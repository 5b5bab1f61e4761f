"""Closed-loop robustness of the ABS controller (plant + controller FMUs from the SSP).

The three weaknesses the scenario matrix showed, checked on the raw recorded
signals (path length, heading and lateral offset recomputed here from x, y, psi
and the body velocities, not taken from co_sim.kpi):
- accelerometer bias +0.5 m/s^2 with noise: the stop must stay within 3 % of the
  unbiased one, and the speed estimate within 6 % of the true speed above 3 m/s
  (reference-wheel re-anchoring, abs_estimator.c);
- split friction, steering held straight: rear select-low plus front yaw-moment
  build-up limitation keep the heading change below 45 deg (3600+ deg without ABS);
- checkerboard: the ABS stop is shorter than the locked one and drifts < 3 m sideways.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from co_sim.master import run
from co_sim.scenario import load_scenario
from co_sim.system import default_system_path, load_system

ROOT = Path(__file__).resolve().parents[2]
SCEN = ROOT / "scenarios"
RUNS = {
    "dry": ("dry_asphalt.toml", True),
    "bias": ("accel_bias_noise.toml", True),
    "split": ("split_mu.toml", True),
    "split_off": ("split_mu.toml", False),
    "cb": ("checkerboard.toml", True),
    "cb_off": ("checkerboard.toml", False),
}


@pytest.fixture(scope="module")
def sig() -> dict[str, dict[str, np.ndarray]]:
    system = load_system(default_system_path())
    out = {}
    for key, (fname, on) in RUNS.items():
        r = run(load_scenario(SCEN / fname, overrides={"abs.enabled": on}, system=system))
        out[key] = {n: np.asarray(r.data[n], dtype=float) for n in r.data.dtype.names}
    return out


def path_to_stop(s: dict[str, np.ndarray], v_stop: float = 0.1) -> tuple[float, bool]:
    """Distance travelled (trapezoid of the ground speed) from the driver's first brake
    pressure until the speed first falls below v_stop."""
    t, v = s["time"], np.hypot(s["plant.v_x"], s["plant.v_y"])
    k0 = int(np.flatnonzero(s["plant.p_master"] > 0.0)[0])
    below = np.flatnonzero((v < v_stop) & (np.arange(len(t)) > k0))
    k = int(below[0]) if below.size else len(t) - 1
    d = float(np.sum(0.5 * (v[k0 + 1:k + 1] + v[k0:k]) * np.diff(t[k0:k + 1])))
    return d, bool(below.size)


def test_accelerometer_bias_costs_at_most_3_percent(sig) -> None:
    d0, stopped0 = path_to_stop(sig["dry"])
    d1, stopped1 = path_to_stop(sig["bias"])
    print(f"dry {d0:.2f} m, with bias +0.5 m/s2 and noise {d1:.2f} m ({(d1 / d0 - 1) * 100:+.2f} %)")
    assert stopped0 and stopped1
    assert abs(d1 / d0 - 1.0) < 0.03


def test_speed_estimate_tracks_with_bias(sig) -> None:
    s = sig["bias"]
    v, est = np.hypot(s["plant.v_x"], s["plant.v_y"]), s["abs.v_ref"]
    sel = v > 3.0
    rel = np.abs(est[sel] - v[sel]) / v[sel]
    print(f"bias run: max |v_ref - v| / v above 3 m/s {rel.max() * 100:.2f} %")
    assert rel.max() < 0.06


def test_no_lock_above_v_min_in_the_bias_stop(sig) -> None:
    s = sig["bias"]
    v = np.hypot(s["plant.v_x"], s["plant.v_y"])
    dt = np.diff(s["time"])
    for w in ("fl", "fr", "rl", "rr"):
        lock = (s[f"plant.slip_{w}"][:-1] > 0.95) & (v[:-1] > 2.0)
        assert float(np.sum(dt[lock])) < 0.005, w


def heading_change_deg(s: dict[str, np.ndarray]) -> float:
    return math.degrees(float(np.max(np.abs(s["plant.psi"] - s["plant.psi"][0]))))


def test_split_friction_heading_stays_small(sig) -> None:
    on, off = heading_change_deg(sig["split"]), heading_change_deg(sig["split_off"])
    d_on, stopped = path_to_stop(sig["split"])
    d_off, _ = path_to_stop(sig["split_off"])
    print(f"split mu: heading change {on:.1f} deg with ABS, {off:.1f} deg without; stop {d_on:.1f} m vs {d_off:.1f} m")
    assert stopped
    assert on < 45.0
    assert on < 0.05 * off
    assert d_on < d_off


def test_checkerboard_stops_shorter_and_straight(sig) -> None:
    d_on, stopped = path_to_stop(sig["cb"])
    d_off, _ = path_to_stop(sig["cb_off"])
    y = sig["cb"]["plant.y"]
    lat = float(np.max(np.abs(y - y[0])))
    print(f"checkerboard: ABS {d_on:.1f} m, no ABS {d_off:.1f} m, lateral drift {lat:.2f} m, "
          f"heading {heading_change_deg(sig['cb']):.1f} deg")
    assert stopped
    assert d_on < d_off
    assert lat < 3.0
