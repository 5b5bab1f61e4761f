"""Inner loop of the ABS core: PD on caliper pressure error -> modulator valve command.

Hydraulics written here: inlet/outlet valve openings follow the command through a 3 ms
first-order magnetic lag (inlet u > 0, outlet u < 0), the caliper fills towards the
master pressure and dumps towards zero with a 7 ms time constant (0 -> 95 % in about
20 ms), optionally with a valve dead-band. Stated bound: overshoot at most 2 % of the
step or the hold band (0.2 bar), whichever is larger; settled (within 2 % of the step
or the hold band) in 100 ms. The hold band is a dead zone continuous at its edge, which the
pressure approaches from outside: settled there means within 1 % of the band beyond it.
"""

from __future__ import annotations

import numpy as np
import pytest

from controller_core import Core, InnerState

BAR = 1e5


def step_response(
    core: Core,
    p0: float,
    p1: float,
    p_master: float = 120 * BAR,
    tau: float = 0.007,
    tau_valve: float = 0.003,
    valve_deadband: float = 0.0,
    t_end: float = 0.15,
    substeps: int = 20,
) -> tuple[np.ndarray, np.ndarray]:
    ts = core.get("Ts")
    dt = ts / substeps
    st = InnerState(fresh=1)
    p, x_in, x_out = p0, 0.0, 0.0

    def opening(d: float) -> float:
        return max(0.0, (d - valve_deadband) / (1.0 - valve_deadband))

    ps, us = [], []
    for _ in range(int(round(t_end / ts))):
        u = core.inner_step(st, p1, p, p_master)
        for _ in range(substeps):
            x_in += (opening(max(u, 0.0)) - x_in) * dt / tau_valve
            x_out += (opening(max(-u, 0.0)) - x_out) * dt / tau_valve
            p += (x_in * (p_master - p) - x_out * p) * dt / tau
        ps.append(p)
        us.append(u)
    return np.array(ps), np.array(us)


STEPS = [(20, 50), (50, 20), (40, 42), (42, 40), (30, 31), (60, 5), (5, 100), (0, 60)]


@pytest.mark.parametrize(("p0", "p1"), STEPS)
def test_step_settles_without_overshoot(p0: float, p1: float) -> None:
    core = Core()
    band = core.get("pd_hold_band")
    ps, us = step_response(core, p0 * BAR, p1 * BAR)
    d = (p1 - p0) * BAR
    overshoot = max(0.0, float(np.max((ps - p1 * BAR) * np.sign(d))))
    tol = max(0.02 * abs(d), 1.01 * band)
    outside = np.flatnonzero(np.abs(ps - p1 * BAR) > tol)
    t_settle = (outside[-1] + 1) * core.get("Ts") if outside.size else 0.0
    print(
        f"{p0} -> {p1} bar: overshoot {overshoot / BAR:.3f} bar, settled in {t_settle * 1e3:.0f} ms, "
        f"final error {(ps[-1] - p1 * BAR) / BAR:+.3f} bar"
    )
    assert overshoot <= tol
    assert t_settle < 0.1
    assert abs(ps[-1] - p1 * BAR) <= tol
    assert np.all(np.abs(us) <= 1.0)


def test_pd_law_by_hand() -> None:
    """u = kp (v - band sign v) for the PD signal v = e + td de/dt (derivative low-pass) outside the
    dead zone |v| <= band, hold inside it, saturation."""
    band = 0.3 * BAR
    core = Core(pd_kp=4e-7, pd_td=0.003, pd_tau_d=0.002, pd_hold_band=band)
    kp, td, tau, ts = 4e-7, 0.003, 0.002, core.get("Ts")
    a = 1.0 - np.exp(-ts / tau)
    st = InnerState(fresh=1)
    pm = 100 * BAR
    # first tick after entry: no derivative sample, v = e = 2 bar
    assert core.inner_step(st, 40 * BAR, 38 * BAR, pm) == pytest.approx(kp * (2 * BAR - band))
    # second tick: e goes 2 bar -> 1.9 bar, d_raw = -0.1 bar / Ts, filtered once
    d = a * (-0.1 * BAR / ts)
    assert core.inner_step(st, 40 * BAR, 38.1 * BAR, pm) == pytest.approx(kp * (1.9 * BAR + td * d - band))
    # third: 1.9 bar -> 1 bar closes so fast that v = 1 bar + td d is inside the band: hold ahead of it
    d = d + a * (-0.9 * BAR / ts - d)
    assert abs(1 * BAR + td * d) < band
    assert core.inner_step(st, 40 * BAR, 39 * BAR, pm) == 0.0
    # large errors saturate; dumping is the mirror image
    assert core.inner_step(st, 90 * BAR, 10 * BAR, pm) == 1.0
    assert core.inner_step(st, 5 * BAR, 95 * BAR, pm) == -1.0
    # a reference at driver pressure is pass-through
    assert core.inner_step(st, pm, 99.9 * BAR, pm) == 1.0


def test_dead_zone_is_continuous_at_its_edge() -> None:
    """Just outside the dead zone the command is kp times the excess, on either side: a reference a
    few Pa different (the float ECU against the double build) moves it by kp times that, it does
    not switch between hold and kp band (1 % duty at the defaults)."""
    core = Core()
    kp, band, pm = core.get("pd_kp"), core.get("pd_hold_band"), 100 * BAR
    for sign in (1.0, -1.0):
        for excess in (-10.0, 10.0, 100.0):
            st = InnerState(fresh=1)   # no derivative sample: v = e
            u = core.inner_step(st, 50 * BAR + sign * (band + excess), 50 * BAR, pm)
            assert u == pytest.approx(sign * kp * max(excess, 0.0), abs=1e-15), (sign, excess, u)
    assert kp * band == pytest.approx(0.01)   # the jump the old law made at the edge


def test_valve_deadband_compensation() -> None:
    """With a valve that ignores duty below 0.1, compensating pd_deadband = 0.1 gives back
    exactly the response of an ideal valve; without it the small step stalls short."""
    ideal, _ = step_response(Core(), 40 * BAR, 43 * BAR)
    comp, u_comp = step_response(Core(pd_deadband=0.1), 40 * BAR, 43 * BAR, valve_deadband=0.1)
    raw, _ = step_response(Core(), 40 * BAR, 43 * BAR, valve_deadband=0.1)
    np.testing.assert_allclose(comp, ideal, rtol=0, atol=1e-6 * BAR)
    nonzero = u_comp[u_comp != 0.0]
    assert np.all(np.abs(nonzero) >= 0.1)
    err_comp, err_raw = abs(comp[-1] - 43 * BAR), abs(raw[-1] - 43 * BAR)
    print(f"dead-band 0.1: final error {err_comp / BAR:.3f} bar compensated, {err_raw / BAR:.3f} bar not")
    assert err_raw > 2 * max(err_comp, 0.05 * BAR)
