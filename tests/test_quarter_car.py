"""examples/quarter_car.py: the one-wheel rig closing the loop with AbsController.fmu alone,
checked against hand calculations that do not use the rig's code."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import read_model_description

from examples.quarter_car import CONTROLLER_FMU, RigParams, RigResult, hand_calc, main, run

G = 9.81
# Dry asphalt, Burckhardt (Kiencke and Nielsen): c1 = 1.2801, c2 = 23.99, c3 = 0.52.
C1, C2, C3 = 1.2801, 23.99, 0.52
MU_SLIDE = C1 * (1.0 - math.exp(-C2)) - C3                       # mu(1)
S_PEAK = math.log(C1 * C2 / C3) / C2                            # d mu / d s = 0
MU_PEAK = C1 * (1.0 - math.exp(-C2 * S_PEAK)) - C3 * S_PEAK
V0 = 100.0 / 3.6
D_LOCKED = V0**2 / (2 * G * MU_SLIDE)                           # 51.7 m
D_PEAK = V0**2 / (2 * G * MU_PEAK)                              # 33.6 m
# The driver's pressure ramps linearly over t_ramp: a car whose deceleration followed it would
# lose v0 t_ramp / 2 against one that decelerated fully from the start of the ramp.
RAMP_ALLOWANCE = V0 * RigParams().t_ramp / 2


@pytest.fixture(scope="module")
def abs_dry() -> RigResult:
    return run(RigParams())


@pytest.fixture(scope="module")
def no_abs_dry() -> RigResult:
    return run(RigParams(abs_enabled=False))


def test_hand_calc_helper_agrees():
    hc = hand_calc("dry_asphalt", V0)
    assert hc["mu_slide"] == pytest.approx(MU_SLIDE, rel=1e-9)
    assert hc["mu_peak"] == pytest.approx(MU_PEAK, rel=1e-9)
    assert hc["d_locked"] == pytest.approx(D_LOCKED, rel=1e-9)
    assert hc["d_peak"] == pytest.approx(D_PEAK, rel=1e-9)


def test_modulator_rates_as_documented():
    """Full apply 0 -> 100 bar takes ~40 ms, full dump 100 -> 0 bar ~30 ms (the rig's assumption)."""
    from examples.quarter_car import _pressure_step

    prm = RigParams()
    h = 1e-4
    p, t = 0.0, 0.0
    while p < 0.999 * 100e5:
        p, t = _pressure_step(p, 100e5, 1.0, prm, h), t + h
    assert 0.030 <= t <= 0.050
    p, t = 100e5, 0.0
    while p > 0.001 * 100e5:
        p, t = _pressure_step(p, 100e5, -1.0, prm, h), t + h
    assert 0.025 <= t <= 0.035
    assert _pressure_step(42e5, 100e5, 0.0, prm, h) == 42e5  # hold
    # a duty of 0.5 halves the flow
    assert 100e5 - _pressure_step(50e5, 100e5, 0.5, prm, h) == pytest.approx(
        (100e5 - _pressure_step(50e5, 100e5, 1.0, prm, h / 2)), rel=1e-12)


def test_rig_alone_locked_stop_matches_hand_calc():
    """No FMU at all (u = +1): the wheel locks and the car slides at mu(1)."""
    res = run(RigParams(use_controller=False))
    k = res.kpi
    assert k["stopped"] and k["locked"]
    # whole stop within 3 % of v0^2 / (2 g mu_slide): the ramp (later deceleration) and the
    # short pass over the friction peak before the wheel locks (stronger deceleration) nearly cancel
    assert k["stop_distance"] == pytest.approx(D_LOCKED, rel=0.03)
    # from the moment of lock on, the slide is exactly the hand calculation from the speed at lock
    i = int((res.slip > 0.999).argmax())
    assert res.x[-1] - res.x[i] == pytest.approx(res.v[i] ** 2 / (2 * G * MU_SLIDE), rel=0.005)
    # sliding deceleration is g mu_slide
    slide = (res.slip > 0.999) & (res.v > 1.0)
    assert -res.a_x[slide].mean() == pytest.approx(G * MU_SLIDE, rel=1e-3)


def test_no_abs_through_fmu(no_abs_dry: RigResult):
    """abs_enabled = false: every command is +1, the same stop as the rig without controller."""
    k = no_abs_dry.kpi
    assert (no_abs_dry.u_all == 1.0).all()
    assert k["stopped"] and k["locked"]
    assert k["stop_distance"] == pytest.approx(D_LOCKED, rel=0.03)
    alone = run(RigParams(use_controller=False, t_max=5.0))
    assert k["stop_distance"] == pytest.approx(alone.kpi["stop_distance"], abs=1e-9)


def test_abs_dry_no_lock_and_near_ideal(abs_dry: RigResult, no_abs_dry: RigResult):
    k = abs_dry.kpi
    assert k["stopped"]
    assert k["lock_time"] == 0.0 and not k["locked"]
    assert k["max_slip"] < 0.3
    assert k["stop_distance"] < no_abs_dry.kpi["stop_distance"]
    # no stop can beat the friction peak; within 10 % of the ideal plus the ramp
    assert D_PEAK < k["stop_distance"] < 1.10 * (D_PEAK + RAMP_ALLOWANCE)


def test_abs_dry_speed_estimate_tracks(abs_dry: RigResult):
    moving = abs_dry.v > 2.0
    assert abs(abs_dry.v_ref[moving] - abs_dry.v[moving]).max() < 0.2


def test_abs_fault_recorded_iff_the_model_has_it(abs_dry: RigResult):
    names = {v.name for v in read_model_description(str(CONTROLLER_FMU)).modelVariables}
    assert (abs_dry.abs_fault is not None) == ("abs_fault" in names)
    if abs_dry.abs_fault is not None:
        assert not abs_dry.abs_fault.any()  # healthy sensors: no fault


def test_accelerometer_bias_falls_back_to_plain_braking(no_abs_dry: RigResult):
    """+0.5 m/s2 of accelerometer bias and a rig that cannot release a rear wheel for re-anchoring: the
    estimate drifts high and the controller would keep the brake released (an earlier controller:
    78.5 m, not stopped after 8 s). The plausibility monitor must see it within 0.5 s of the brake being released
    below 10 % of the driver's demand, and the stop must then be within 10 % of plain braking."""
    res = run(RigParams(ax_bias=0.5, t_max=8.0))
    k = res.kpi
    assert k["stopped"]
    assert k["stop_distance"] <= 1.10 * no_abs_dry.kpi["stop_distance"]
    assert k.get("abs_fault") is True
    full = res.p_master >= 0.999 * res.params.p_max
    released = np.flatnonzero(full & (res.p < 0.1 * res.p_master))
    assert released.size, "the brake was never released below 10 % of demand"
    t_released = res.time[released[0]]
    assert 0.0 <= k["t_abs_fault"] - t_released <= 0.5, (t_released, k["t_abs_fault"])


def test_negative_bias_no_fault():
    res = run(RigParams(ax_bias=-0.5, t_max=8.0))
    assert res.kpi["stopped"] and not res.kpi["locked"]
    assert not res.abs_fault.any()


def test_main_prints_kpis(capsys: pytest.CaptureFixture[str]):
    assert main(["--no-abs"]) == 0
    out = capsys.readouterr().out
    assert "no ABS" in out and "distance" in out and "wheel locked: yes" in out


def test_zero_first_step_seeds_on_the_first_real_sample(abs_dry: RigResult):
    """Zeros at initialization and on the first step (what fmpy's simulate_ssp feeds): the estimate is seeded
    on the first real sample and the stop is the same as with real inputs from the start (before: the
    estimate crawled up from 0, ABS never saw slip, the wheel locked: 51.3 m)."""
    res = run(RigParams(zero_first=True))
    assert res.v_ref[0] == 0.0 and res.v_ref[1] == pytest.approx(V0, rel=1e-9)
    assert not res.kpi["locked"]
    assert res.kpi["stop_distance"] == pytest.approx(abs_dry.kpi["stop_distance"], rel=0.01)


def test_rear_wheel_lets_re_anchoring_correct_a_bias(no_abs_dry: RigResult):
    """The same +0.5 m/s2 bias on a rig with a rear wheel that follows u_valve_rl: the controller releases it
    (anchor_wheel), its caliper empties and it spins up to the car's speed (slip near 0), the estimate is
    re-anchored, no fault, no lock, and the stop stays within 3 % of the unbiased one with that rig."""
    clean = run(RigParams(rear_wheel=True))
    res = run(RigParams(rear_wheel=True, ax_bias=0.5))
    for r in (clean, res):
        k = r.kpi
        assert k["stopped"] and not k["locked"] and not k["abs_fault"]
        assert k["anchor_releases"] >= 1
        released = r.rear["anchor"] >= 0
        assert r.rear["p"][released].min() < 1.5e5 and abs(r.rear["slip"][released]).min() < 0.01
    assert D_PEAK < clean.kpi["stop_distance"] < 1.10 * (D_PEAK + RAMP_ALLOWANCE)
    assert res.kpi["stop_distance"] <= 1.03 * clean.kpi["stop_distance"]
    assert res.kpi["stop_distance"] < 0.95 * run(RigParams(ax_bias=0.5)).kpi["stop_distance"]  # one wheel: faults
    assert res.kpi["v_ref_err_max"] < 1.0
