"""Braking in a steady turn: 100 km/h on dry asphalt, MF tyre, 100 bar, the steering held from t = 0
at a few degrees (the car near or beyond its lateral limit when the brake comes on at 0.1 s).

The reference is the same stop without ABS (every wheel locks and the car slides on with the yaw it had).
With ABS the stop must be no more than 0.5 % longer, the yaw deviation from the steering's neutral-steer
yaw reference (co_sim.kpi) no more than 1 degree larger, no wheel may lock above 2 m/s, and the
plausibility monitor must stay quiet. An earlier controller spun the car with every algorithm at 2 and 3 degrees
(130-190 degrees of yaw, 62-83 m); the threshold algorithm held only up to 1 degree until its build rate
and -a threshold learnt about the car's own deceleration and a raised slip target.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from co_sim.master import run
from co_sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
DRY = ROOT / "scenarios" / "dry_asphalt.toml"
ALGS = ("fuzzy", "pid", "threshold", "sliding_mode")


def _stop(steer: float, enabled: bool, alg: str = "fuzzy"):
    res = run(load_scenario(DRY, {"driver.steer_deg": steer, "abs.enabled": enabled, "abs.algorithm": alg}))
    return res.kpis, res.data


@pytest.fixture(scope="module")
def plain() -> dict[float, dict]:
    return {s: _stop(s, False)[0] for s in (0.5, 1.0, 2.0, 3.0)}


CASES = [(s, a) for s in (0.5, 1.0, 2.0, 3.0) for a in ALGS]


@pytest.mark.parametrize(("steer", "alg"), CASES, ids=[f"{s}deg-{a}" for s, a in CASES])
def test_abs_in_a_turn_never_worse_than_plain_braking(plain, steer: float, alg: str):
    k, d = _stop(steer, True, alg)
    ref = plain[steer]
    assert k["stopped"] and ref["stopped"]
    assert k["stopping_distance_m"] <= 1.005 * ref["stopping_distance_m"], (k["stopping_distance_m"], ref)
    assert k["yaw_deviation_deg"] <= ref["yaw_deviation_deg"] + 1.0, (k["yaw_deviation_deg"],
                                                                    ref["yaw_deviation_deg"])
    assert k["wheel_lock_time_s"] == 0.0
    assert not d["abs.abs_fault"].any()
    assert k["sideslip_max_deg"] < 10.0  # no spin


def test_stability_logic_acts_on_oversteer():
    """At 2 degrees the car starts to oversteer once the brake moves load forward: the outer front wheel
    gets a higher slip target (stab_ds > 0, on the right wheel in this left turn), and with the logic off
    the same stop spins the car."""
    k_on, d_on = _stop(2.0, True)
    assert d_on["abs.stab_ds"].max() > 0.0
    off = run(load_scenario(DRY, {"driver.steer_deg": 2.0, "parameters.abs.stab": False}))
    assert off.kpis["sideslip_max_deg"] > 2.0 * k_on["sideslip_max_deg"]
    assert off.kpis["stopping_distance_m"] > k_on["stopping_distance_m"]
