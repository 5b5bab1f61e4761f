"""Vehicle speed estimator of the ABS core (complementary filter), run through abs_step.

The true vehicle speed and every sensor signal are synthesised here: an ABS-style
stop in which all four wheels cycle between 2 % and 25 % slip out of phase (often
all four at once well above the target), with accelerometer bias and noise and
wheel-speed quantisation. The cut-off is measured from the frequency response of
the estimate to a small wheel-speed oscillation and compared with est_fc.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from controller_core import Core

R = 0.229
BAR = 1e5


def abs_slip(t: float, period: float, phase: float) -> float:
    """Sawtooth of an ABS cycle: slip builds 0.02 -> 0.25 over 75 % of the cycle, then recovers."""
    x = ((t / period) + phase) % 1.0
    if x < 0.75:
        return 0.02 + 0.23 * (x / 0.75)
    return 0.25 - 0.23 * ((x - 0.75) / 0.25)


def run_stop(
    bias: float = 0.0,
    noise: float = 0.0,
    omega_step: float = 0.0,
    t_cruise: float = 0.0,
    bias_in_braking_only: bool = False,
    seed: int = 3,
    **params: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Cruise at 25 m/s for t_cruise, then an ABS stop.

    Returns t, true speed, estimate, fastest wheel's road speed, flag "every wheel slips > 8 %"."""
    core = Core(**params)
    ts = core.get("Ts")
    rng = np.random.default_rng(seed)
    v = 25.0
    periods = (0.11, 0.13, 0.15, 0.12)
    phases = (0.0, 0.3, 0.55, 0.8)

    def wheel(vv: float, s: float) -> float:
        w = vv * (1.0 - s) / R
        return round(w / omega_step) * omega_step if omega_step > 0 else w

    core.set_inputs([v / R] * 4, 0.0, [0.0] * 4, 0.0)
    core.init()
    n_cruise = int(round(t_cruise / ts))
    for _ in range(n_cruise):
        b = 0.0 if bias_in_braking_only else bias
        core.set_inputs([wheel(v, 0.0)] * 4, b + noise * rng.standard_normal(), [0.0] * 4, 0.0)
        core.step()
    t_hist, v_hist, e_hist, fast_hist, all_slip = [], [], [], [], []
    t = 0.0
    while v > 2.5:
        a = -12.0 + 2.0 * math.sin(2 * math.pi * 1.5 * t)  # varying deceleration, like a pitching car
        slips = [abs_slip(t, periods[i], phases[i]) for i in range(4)]
        p_m = min(1.0, t / 0.05) * 100 * BAR
        omegas = [wheel(v, s) for s in slips]
        core.set_inputs(
            omegas,
            a + bias + noise * rng.standard_normal(),
            [p_m * 0.5] * 4,
            p_m,
        )
        out = core.step()
        t_hist.append(t)
        v_hist.append(v)
        e_hist.append(out.v_ref)
        fast_hist.append(max(omegas) * R)
        all_slip.append(min(slips) > 0.08)
        v += a * ts
        t += ts
    return np.array(t_hist), np.array(v_hist), np.array(e_hist), np.array(fast_hist), np.array(all_slip)


CASES = {
    "clean": {},
    "bias_plus": {"bias": 0.3, "t_cruise": 60.0},
    "bias_minus": {"bias": -0.3, "t_cruise": 60.0},
    "noise_quantised": {"noise": 0.5, "omega_step": 0.25},
    "all": {"bias": 0.3, "noise": 0.5, "omega_step": 0.25, "t_cruise": 60.0},
}


@pytest.mark.parametrize("case", list(CASES))
def test_estimate_within_2_percent_during_abs_on_all_wheels(case: str) -> None:
    t, v, est, fastest, all_slip = run_stop(**CASES[case])
    assert all_slip.mean() > 0.2  # often every wheel is far from free rolling at once
    rel = np.abs(est - v) / v
    sel = v > 3.0
    print(f"{case}: max relative error {rel[sel].max() * 100:.2f} %, rms {np.sqrt(np.mean(rel[sel] ** 2)) * 100:.2f} %")
    assert rel[sel].max() < 0.02
    # the naive reference (fastest wheel) is far off: the sequence really needs the fusion
    assert (np.abs(fastest - v) / v)[sel].max() > 0.08


def test_unlearned_bias_during_braking() -> None:
    """A bias that appears only while braking (e.g. pitch tilting the sensor) cannot be
    learned beforehand. Reading too much deceleration (b < 0) is corrected by wheels that
    read above the estimate, so the estimate rides on the envelope of the recovering wheels
    (which still slip 2 % at best in this sequence): stated bound 5.5 % (4.9 % with re-anchoring
    every 2 % of drift, est_anchor_dv = 0.02; 5.0 % at the default 3 %, chosen to halve the
    releases' cost in distance). Reading too little (b > 0) cannot be told from
    slip while every wheel is in ABS: the estimate is the integrated accelerometer, so its
    error grows at most like b t (a known limitation, stated in the report)."""
    t, v, est, _, _ = run_stop(bias=-0.3, bias_in_braking_only=True)
    rel = np.abs(est - v) / v
    print(f"bias -0.3 m/s^2 only while braking: max relative error {rel[v > 3.0].max() * 100:.2f} %")
    assert rel[v > 3.0].max() < 0.055
    assert np.all(est < v + 0.05)
    t, v, est, _, _ = run_stop(bias=0.3, bias_in_braking_only=True)
    err = est - v
    print(f"bias +0.3 m/s^2 only while braking: error at the end {err[-1]:.3f} m/s after {t[-1]:.2f} s")
    assert np.all(err > -0.05)
    assert np.all(err < 0.3 * t + 0.05)


def test_bias_learned_while_cruising() -> None:
    """The PI observer learns a constant accelerometer bias while the car is not braking."""
    core = Core()
    v = 20.0
    core.set_inputs([v / R] * 4, 0.4, [0.0] * 4, 0.0)
    core.init()
    for _ in range(60000):
        out = core.step()
    assert out.ax_bias == pytest.approx(0.4, abs=0.01)
    assert out.v_ref == pytest.approx(v, abs=1e-3)


def gain_at(freq: float, core_params: dict[str, float], amp: float = 0.005) -> float:
    """Amplitude ratio of v_ref to a small wheel-speed oscillation (accelerometer silent, no braking).

    The amplitude keeps the wheel-speed rate below the reference rate limits, where the filter is linear."""
    core = Core(**core_params)
    ts = core.get("Ts")
    v0 = 20.0
    core.set_inputs([v0 / R] * 4, 0.0, [0.0] * 4, 0.0)
    core.init()
    n_settle = int(round(3.0 / ts))
    n_meas = int(round(max(4.0, 10.0 / freq) / ts))
    t_meas, y = [], []
    for k in range(n_settle + n_meas):
        t = k * ts
        core.set_inputs([(v0 + amp * math.sin(2 * math.pi * freq * t)) / R] * 4, 0.0, [0.0] * 4, 0.0)
        out = core.step()
        if k >= n_settle:
            t_meas.append(t)
            y.append(out.v_ref - v0)
    tt = np.array(t_meas)
    w = 2 * math.pi * freq
    # sine, cosine, offset and drift (the slow bias mode) fitted by least squares
    basis = np.column_stack([np.sin(w * tt), np.cos(w * tt), np.ones_like(tt), tt - tt.mean()])
    coef, *_ = np.linalg.lstsq(basis, np.array(y), rcond=None)
    return float(math.hypot(coef[0], coef[1]) / amp)


@pytest.mark.parametrize(("fc", "bias_tau"), [(1.0, 10.0), (1.0, 0.0), (3.0, 10.0)])
def test_measured_cutoff_matches_parameter(fc: float, bias_tau: float) -> None:
    params = {"est_fc": fc, "est_bias_tau": bias_tau}
    f3db = brentq(lambda f: gain_at(f, params) - 1 / math.sqrt(2), 0.3 * fc, 3.0 * fc, xtol=1e-3 * fc)
    print(f"est_fc {fc} Hz, bias tau {bias_tau} s: measured -3 dB at {f3db:.4f} Hz ({(f3db / fc - 1) * 100:+.2f} %)")
    assert f3db == pytest.approx(fc, rel=0.05)
    # well below the cut-off the wheel speed passes, well above it is rejected (first order)
    assert gain_at(0.1 * fc, params) > 0.99
    assert gain_at(10 * fc, params) == pytest.approx(1 / math.sqrt(1 + 100), rel=0.08)
