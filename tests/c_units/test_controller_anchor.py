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

from controller_core import Core, Outputs

R = 0.229
BAR = 1e5
DECEL = 12.0  # m/s^2


Run = tuple[np.ndarray, np.ndarray, np.ndarray, int, set[int], float]


def dumped(out: Outputs, i: int) -> bool:
    """The core empties wheel i's caliper: valve at full dump, pressure reference 0 (a release)."""
    return out.u_valve[i] <= -0.99 and out.p_ref[i] == 0.0


def biased_stop(bias: float, t_cruise: float = 0.0, starts: list[tuple[float, float, float]] | None = None,
                **params: float) -> Run:
    """Stop from 25 m/s at DECEL; every wheel sits at slip 0.12 *of the estimate*
    (a perfect slip controller following a wrong estimate), except a wheel the core
    dumps: its pressure falls at 2000 bar/s and once empty it rolls freely.
    Returns t, true speed, estimate, the number of times a rear wheel came free, the
    set of values the core's anchor_wheel output took and the time of the first release.
    `starts` collects (t, estimate, learned bias) of the tick before each release begins."""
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
        b_prev, anchor_prev = out.ax_bias, out.anchor_wheel
        out = core.step()
        if starts is not None and out.anchor_wheel >= 0 and anchor_prev < 0:
            starts.append((t, v_est, b_prev))
        v_est = out.v_ref
        anchor_seen.add(out.anchor_wheel)
        if out.anchor_wheel >= 0 and t_first == math.inf:
            t_first = t
        for i in range(4):
            dumping = dumped(out, i)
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


@pytest.mark.parametrize("trem", [0.0, None])
@pytest.mark.parametrize("bias", [0.5, 0.3])
def test_anchoring_bounds_the_error(bias: float, trem: float | None) -> None:
    """Every release the schedule asks for (est_anchor_trem = 0), and the default, which skips the
    late ones: the error stays bounded either way."""
    t, v, est, releases, seen, _ = biased_stop(bias, **({} if trem is None else {"est_anchor_trem": trem}))
    rel = np.abs(est - v) / v
    print(f"bias {bias}, trem {trem}: {releases} rear releases, max relative error {rel.max() * 100:.2f} %, "
          f"final {(est[-1] - v[-1]):.3f} m/s (unanchored would be {bias * t[-1]:.3f})")
    if trem == 0.0:
        assert releases >= 1 and seen == {-1, 2, 3}  # alternating rear wheels
    assert rel.max() < 0.035
    assert abs(est[-1] - v[-1]) < 0.3 * bias * t[-1]


def test_no_late_release_once_anchored() -> None:
    """After the first measurement of a stop, a release is skipped when less than est_anchor_trem
    of the stop is left at the deceleration the core integrates, v / (DECEL - bias + b_hat) (hand
    calculation from the inputs and the learned bias). The same stop with est_anchor_trem = 0 has
    such late releases, so the rule is what removes them."""
    trem, bias = Core().get("est_anchor_trem"), 0.5
    late: dict[float, list[tuple[float, float, float]]] = {}
    for tr in (0.0, trem):
        starts: list[tuple[float, float, float]] = []
        biased_stop(bias, starts=starts, est_anchor_trem=tr)
        late[tr] = [(t, ve, b) for t, ve, b in starts[1:] if ve < trem * (DECEL - bias + b)]
        print(f"est_anchor_trem {tr}: releases at t = {[round(x[0], 3) for x in starts]}, "
              f"estimate {[round(x[1], 2) for x in starts]} m/s; late {len(late[tr])}")
    assert late[0.0]
    assert late[trem] == []


def release_on_road(decel: float, bias: float, p_res: float, held: bool = True, p_slow: float = 0.0,
                    partner: float = 0.0, **params: float) -> tuple[float, float, float]:
    """A stop from 25 m/s at `decel` with an accelerometer reading `bias` too little deceleration;
    every wheel runs at slip 0.12 of the estimate. A wheel the core dumps loses its pressure at
    2000 bar/s (20 bar/s below p_slow: a caliper drains its last bars slowly) down to p_res. A
    `held` wheel rolls at the car's speed below 0.5 bar and above stays at its slip (a caliper
    that never empties, as on ice). Otherwise below 5 bar it rolls at the slip a linear tyre of
    stiffness est_anchor_cx gives it for its residual brake torque and its inertia decelerating
    with the car, (kb p r - J decel) / (r^2 cx). A free rear-right wheel reads `partner` [m/s]
    faster still. Returns the estimate's error just before the first release began and just after
    it ended, and the release's length [s]."""
    core = Core(**params)
    ts, kb, cx, J = core.get("Ts"), core.get("smc_kb_rear"), core.get("est_anchor_cx"), core.get("smc_J")
    v = 25.0
    p = [60 * BAR] * 4
    core.set_inputs([v / R] * 4, 0.0, [0.0] * 4, 0.0)
    out = core.init()
    v_est, t, t0, err0 = v, 0.0, -1.0, 0.0
    while v > 3.0:
        omegas = []
        for i in range(4):
            if not held and p[i] < 5 * BAR:
                omegas.append(v * (1 - (kb * p[i] * R - J * decel) / (R * R * cx)) / R)
            elif p[i] < 0.5 * BAR:
                omegas.append(v / R)
            else:
                omegas.append(v_est * (1 - 0.12) / R)
        if p[3] < 0.5 * BAR:
            omegas[3] += partner / R
        core.set_inputs(omegas, -decel + bias, p, 100 * BAR)
        was = out.anchor_wheel
        out = core.step()
        if was < 0 and out.anchor_wheel >= 0 and t0 < 0:
            t0, err0 = t, v_est - v
        if was >= 0 and out.anchor_wheel < 0 and t0 >= 0:
            return err0, out.v_ref - (v - decel * ts), t - t0
        v_est = out.v_ref
        for i in range(4):
            dumping = dumped(out, i)
            if not dumping:
                p[i] = 60 * BAR
            elif p[i] > p_slow:
                p[i] = max(p_slow, p_res, p[i] - 2000 * BAR * ts)
            else:
                p[i] = max(p_res, p[i] - 20 * BAR * ts)
        v -= decel * ts
        t += ts
    raise AssertionError("no release")


def test_release_measures_before_the_caliper_is_empty() -> None:
    """A caliper that drains its last 4 bar at 20 bar/s on a road braking the car at 12 m/s2. The
    released wheel counts as free below est_anchor_free of a quarter of the car's braking force:
    0.08 * 280 kg * 12 m/s2 / 4 = 67 N of brake force, 67 N * 0.229 m / 3.2e-5 N.m/Pa = 4.8 bar
    (hand calculation), and its residual slip is accounted for. Waiting for est_anchor_p (1.5 bar)
    instead takes (4 - 1.5) bar / 20 bar/s = 125 ms longer; both measure the speed."""
    core = Core()
    free_p = core.get("est_anchor_free") * core.get("mass") * DECEL / 4 * core.get("r_wheel") / core.get("smc_kb_rear")
    assert free_p == pytest.approx(4.8 * BAR, rel=0.01)
    eps = core.get("est_anchor_eps")
    e0, e1, dt = release_on_road(DECEL, 0.0, 0.0, held=False, p_slow=4 * BAR)
    f0, f1, dt_wait = release_on_road(DECEL, 0.0, 0.0, held=False, p_slow=4 * BAR, est_anchor_free=0.0)
    print(f"release {dt * 1e3:.0f} ms (waiting for 1.5 bar: {dt_wait * 1e3:.0f} ms); "
          f"error after {e1:.4f} / {f1:.4f} m/s")
    assert abs(e1) < eps and abs(f1) < eps
    assert dt_wait - dt == pytest.approx(0.125, abs=0.01)


def test_release_measures_an_estimate_reading_high() -> None:
    """An estimate reading high by more than half the wheels' slip gap: an accelerometer reading
    0.7 m/s2 too little deceleration, and a bias uncertainty of 0.2 m/s2 that lets it drift until
    the first release (1.34 s, at 8.9 m/s: about 0.9 m/s against the wheels' gap of 0.12 v_est).
    The released wheel then gains less than half its gap, most of which was the estimate's error.
    Its caliper is empty on a road braking the car at 12 m/s2, so no residual torque can hold it
    back: the measurement counts and the error is gone."""
    err0, err1, dt = release_on_road(DECEL, 0.7, 0.0, held=False, est_bias_unc=0.2)
    print(f"high estimate: error {err0:.3f} m/s before, {err1:.3f} after a {dt * 1e3:.0f} ms release")
    assert err0 > 0.5 * 0.12 * (err0 + 8.9)
    assert abs(err1) < Core().get("est_anchor_eps")


def test_released_partner_reading_higher_is_no_braked_wheel() -> None:
    """Both rear wheels are released; the measured one (rear left) is free, and its partner reads
    0.05 m/s faster still (on the other side of a split it settles later). The check that no braked
    wheel reads above the measured one leaves the partner out: it is not braked. The measurement
    counts (before, it was thrown away and a second release followed)."""
    err0, err1, dt = release_on_road(DECEL, 0.5, 0.0, held=False, partner=0.05)
    print(f"partner 0.05 m/s faster: error {err0:.3f} m/s before, {err1:.3f} after a {dt * 1e3:.0f} ms release")
    assert err0 > 0.3
    assert abs(err1) < Core().get("est_anchor_eps")


def test_no_measurement_from_a_wheel_held_on_ice() -> None:
    """The same wheel on ice (1 m/s2) keeping 1.4 bar: its brake force kb p / r (3.2e-5 N.m/Pa *
    1.4e5 Pa / 0.229 m = 19.6 N) is above a quarter of a quarter of the car's braking force
    (280 kg * 1 m/s2 / 16 = 17.5 N), so it may be what holds the wheel back: a wheel that does not
    gain is no measurement, and the estimate stays as it was."""
    core = Core()
    kb, r, m = core.get("smc_kb_rear"), core.get("r_wheel"), core.get("mass")
    assert kb * 1.4 * BAR / r > m * 1.0 / 16
    err0, err1, dt = release_on_road(1.0, 0.0, 1.4 * BAR)
    print(f"ice, 1.4 bar left: error {err0:.3f} m/s before, {err1:.3f} after a {dt * 1e3:.0f} ms release")
    assert abs(err1 - err0) < 0.02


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
    # every release the schedule asks for (est_anchor_trem = 0: none skipped near the end)
    *_, rel_cold, _, t_cold = biased_stop(0.0, est_anchor_trem=0.0)
    *_, rel_warm, _, t_warm = biased_stop(0.0, t_cruise=60.0, est_anchor_trem=0.0)
    exp_cold = first_release_time(unc)  # 0.1 s of cruise at init is negligible
    exp_warm = first_release_time(max(floor, unc * math.exp(-60.0 / tau)))
    print(f"first release: cold {t_cold:.3f} s (hand {exp_cold:.3f}), after 60 s cruise {t_warm:.3f} s "
          f"(hand {exp_warm:.3f}); releases {rel_cold} vs {rel_warm}")
    assert t_cold == pytest.approx(exp_cold, abs=0.02)
    assert t_warm == pytest.approx(exp_warm, abs=0.02)
    assert rel_warm < rel_cold


def overshoot_lift(t_o: float, **params: float) -> tuple[float, float]:
    """The synthetic stop of biased_stop without bias; from t_o, for 60 ms, the front-left wheel
    reads 0.6 m/s above the car (a wheel spinning back up overshoots: its tyre force lags by the
    relaxation length). Returns how far the estimate's error rose over the next 0.1 s and the time
    the first release ended."""
    core = Core(**params)
    ts = core.get("Ts")
    v, t, t_end, lift, err_o = 25.0, 0.0, math.inf, 0.0, math.nan
    p = [60 * BAR] * 4
    core.set_inputs([v / R] * 4, 0.0, [0.0] * 4, 0.0)
    out = core.init()
    v_est = v
    while t < t_o + 0.1:
        omegas = [v / R if p[i] < 0.5 * BAR else v_est * (1 - 0.12) / R for i in range(4)]
        if t_o <= t < t_o + 0.06:
            omegas[0] = (v + 0.6) / R
        core.set_inputs(omegas, -DECEL, p, 100 * BAR)
        was = out.anchor_wheel
        out = core.step()
        if was >= 0 and out.anchor_wheel < 0 and t_end == math.inf:
            t_end = t
        if t >= t_o:
            err_o = v_est - v if math.isnan(err_o) else err_o
            lift = max(lift, out.v_ref - (v - DECEL * ts) - err_o)
        v_est = out.v_ref
        for i in range(4):
            dumping = dumped(out, i)
            p[i] = max(0.0, p[i] - 2000 * BAR * ts) if dumping else 60 * BAR
        v -= DECEL * ts
        t += ts
    return lift, t_end


def test_overshooting_wheel_cannot_lift_an_anchored_estimate() -> None:
    """Once a release has measured the speed, the wheels may lift the estimate above the integrated
    accelerometer by no more than the drift the bias uncertainty allows since, sig_b t_since +
    est_anchor_eps; sig_b after the measurement is est_bias_unc (1 - est_anchor_gain) (hand: 0.5 *
    0.3 = 0.15 m/s2). At 4.6 m/s (t = 1.7 s) the wheels' slip gap is small enough for the
    overshoot to reach the estimate; without re-anchoring the same overshoot lifts it further."""
    core = Core()
    sig_b = core.get("est_bias_unc") * (1 - core.get("est_anchor_gain"))
    eps = core.get("est_anchor_eps")
    lift, t_end = overshoot_lift(1.7)
    lift_free, _ = overshoot_lift(1.7, est_anchor=0)
    bound = sig_b * (1.7 + 0.1 - t_end) + eps
    print(f"lift after the release that ended at {t_end:.3f} s: {lift:.3f} m/s (bound {bound:.3f}); "
          f"without re-anchoring {lift_free:.3f} m/s")
    assert t_end < 1.7
    assert lift <= bound + 1e-9
    assert lift_free > 2 * bound
