"""Reference-wheel re-anchoring of the speed estimate and front-axle yaw-moment
build-up limitation (GMA) of the ABS core, on synthetic wheels written here.

Anchoring: an accelerometer bias that appears only while braking cannot be learned
beforehand, and while every wheel runs at controlled slip the wheel speeds do not
show it (they follow the estimate). Without re-anchoring the estimate error grows
like b t (hand calculation); with it, the core releases one rear wheel now and then,
and the synthetic wheel model below lets a released wheel (valve dumping) lose its
caliper pressure and roll at the car's speed. The error must then stay bounded.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller_core import Core

R = 0.229
BAR = 1e5
DECEL = 12.0  # m/s^2


Run = tuple[np.ndarray, np.ndarray, np.ndarray, int, set[int], float]


def biased_stop(bias: float, t_cruise: float = 0.0, **params: float) -> Run:
    """Stop from 25 m/s at DECEL; every wheel sits at slip 0.12 *of the estimate*
    (a perfect slip controller following a wrong estimate), except a wheel the core
    dumps: its pressure falls at 2000 bar/s and once empty it rolls freely.
    Returns t, true speed, estimate, the number of times a rear wheel came free, the
    set of values the core's anchor_wheel output took and the time of the first release."""
    core = Core(**params)
    ts = core.get("Ts")
    v, t = 25.0, 0.0
    p = [60 * BAR] * 4
    core.set_inputs([v / R] * 4, 0.0, [0.0] * 4, 0.0)
    out = core.init()
    for _ in range(int(round(t_cruise / ts))):  # unbiased cruise: the observer learns "no bias"
        out = core.step()
    v_est = v
    hist_t, hist_v, hist_e = [], [], []
    releases, dumping_prev = 0, [False] * 4  # dumping_prev: wheel free last tick
    anchor_seen: set[int] = set()
    t_first = math.inf
    while v > 3.0:
        omegas = []
        for i in range(4):
            free = p[i] < 0.5 * BAR
            omegas.append(v / R if free else v_est * (1 - 0.12) / R)
        core.set_inputs(omegas, -DECEL + bias, p, 100 * BAR)
        out = core.step()
        v_est = out.v_ref
        anchor_seen.add(out.anchor_wheel)
        if out.anchor_wheel >= 0 and t_first == math.inf:
            t_first = t
        for i in range(4):
            dumping = out.u_valve[i] <= -0.99 and out.p_ref[i] == 0.0
            p[i] = max(0.0, p[i] - 2000 * BAR * ts) if dumping else 60 * BAR
            free = p[i] < 0.5 * BAR
            if i >= 2 and free and not dumping_prev[i]:
                releases += 1
            dumping_prev[i] = free
        hist_t.append(t)
        hist_v.append(v)
        hist_e.append(v_est)
        v -= DECEL * ts
        t += ts
    return np.array(hist_t), np.array(hist_v), np.array(hist_e), releases, anchor_seen, t_first


def test_without_anchoring_the_bias_integrates() -> None:
    t, v, est, releases, seen, _ = biased_stop(0.5, est_anchor=0)
    err = est - v
    print(f"no anchoring: error {err[-1]:.3f} m/s after {t[-1]:.2f} s (b t = {0.5 * t[-1]:.3f})")
    assert releases == 0 and seen == {-1}
    # error grows like b t: the estimate integrates the bias unseen (within 10 %)
    assert err[-1] == pytest.approx(0.5 * t[-1], rel=0.1)


@pytest.mark.parametrize("bias", [0.5, 0.3])
def test_anchoring_bounds_the_error(bias: float) -> None:
    t, v, est, releases, seen, _ = biased_stop(bias)
    rel = np.abs(est - v) / v
    print(f"bias {bias}: {releases} rear releases, max relative error {rel.max() * 100:.2f} %, "
          f"final {(est[-1] - v[-1]):.3f} m/s (unanchored would be {bias * t[-1]:.3f})")
    assert releases >= 1 and seen == {-1, 2, 3}  # alternating rear wheels
    assert rel.max() < 0.035
    assert abs(est[-1] - v[-1]) < 0.3 * bias * t[-1]


def test_no_measurement_from_a_wheel_that_stays_braked() -> None:
    """The estimator test's synthetic wheels never lose pressure: releases time out
    without a measurement, and the estimate is not disturbed by them."""
    core = Core()
    ts = core.get("Ts")
    v = 25.0
    core.set_inputs([v / R] * 4, 0.0, [0.0] * 4, 0.0)
    core.init()
    errs = []
    for _ in range(int(1.5 / ts)):
        core.set_inputs([v * 0.85 / R] * 4, -DECEL, [50 * BAR] * 4, 100 * BAR)
        out = core.step()
        errs.append(out.v_ref - v)
        v -= DECEL * ts
    assert max(abs(e) for e in errs) < 0.02


def test_gma_limits_the_front_pressure_difference() -> None:
    """Split friction at the front: the left wheel slips (low mu), the right one grips.
    The right reference may exceed the left by at most gma_dp0 + gma_rate t, and it does
    rise towards the driver pressure at that rate."""
    core = Core()
    ts, dp0, rate = core.get("Ts"), core.get("gma_dp0"), core.get("gma_rate")
    v = 20.0
    core.set_inputs([v / R] * 4, 0.0, [0.0] * 4, 0.0)
    core.init()
    t_on, diffs = None, []
    for k in range(int(1.0 / ts)):
        t = k * ts
        slip_l = min(0.3, 0.3 * t / 0.05)
        omegas = [v * (1 - slip_l) / R, v * 0.98 / R, v * 0.98 / R, v * 0.98 / R]
        out = core.set_inputs(omegas, -3.0, [40 * BAR] * 4, 100 * BAR) or core.step()
        v -= 3.0 * ts
        if out.active[0] and t_on is None:
            t_on = t
            assert out.active[1]  # taken along as the GMA partner
        if t_on is not None:
            allowed = dp0 + rate * (t - t_on + ts)
            diffs.append((t - t_on, out.p_ref[1] - out.p_ref[0], allowed))
    assert t_on is not None
    for tt, d, allowed in diffs:
        assert d <= allowed + 1.0, tt
    # left wheel stays deep in slip: its reference sits at 0; the right builds at the rate
    tt, d, allowed = diffs[int(0.5 / ts)]
    assert d == pytest.approx(allowed, rel=0.05)


def test_gma_off_leaves_the_front_wheels_independent() -> None:
    core = Core(gma=0)
    ts = core.get("Ts")
    v = 20.0
    core.set_inputs([v / R] * 4, 0.0, [0.0] * 4, 0.0)
    core.init()
    for k in range(int(0.3 / ts)):
        slip_l = min(0.3, 0.3 * k * ts / 0.05)
        core.set_inputs([v * (1 - slip_l) / R] + [v * 0.98 / R] * 3, -3.0, [40 * BAR] * 4, 100 * BAR)
        out = core.step()
    assert out.active[0] and not out.active[1]
    assert out.u_valve[1] == 1.0 and out.p_ref[1] == 100 * BAR


def first_release_time(sig_b: float, dv: float | None = None, v0: float = 25.0) -> float:
    """Hand calculation of the schedule: the first release is due when the drift the bias
    uncertainty allows, sig_b t, reaches est_anchor_dv v(t) = dv (v0 - DECEL t)."""
    dv = Core().get("est_anchor_dv") if dv is None else dv
    return dv * v0 / (sig_b + dv * DECEL)


def test_release_schedule_follows_the_bias_uncertainty() -> None:
    """Without prior learning the uncertainty is est_bias_unc; after a long cruise the
    observer has converged (uncertainty exp(-t/est_bias_tau) est_bias_unc, floored at
    est_bias_floor), so the first release comes later, as the hand calculation says."""
    core = Core()
    unc, floor, tau = core.get("est_bias_unc"), core.get("est_bias_floor"), core.get("est_bias_tau")
    *_, rel_cold, _, t_cold = biased_stop(0.0)
    *_, rel_warm, _, t_warm = biased_stop(0.0, t_cruise=60.0)
    exp_cold = first_release_time(unc)  # 0.1 s of cruise at init is negligible
    exp_warm = first_release_time(max(floor, unc * math.exp(-60.0 / tau)))
    print(f"first release: cold {t_cold:.3f} s (hand {exp_cold:.3f}), after 60 s cruise {t_warm:.3f} s "
          f"(hand {exp_warm:.3f}); releases {rel_cold} vs {rel_warm}")
    assert t_cold == pytest.approx(exp_cold, abs=0.02)
    assert t_warm == pytest.approx(exp_warm, abs=0.02)
    assert rel_warm < rel_cold
