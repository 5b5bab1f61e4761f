"""The heading deviation logic of the core (split friction, steering held straight), against hand calculations.

The core integrates the heading deviation psi = sum of (r - v steer / L) Ts over the braking ticks
(reset when the driver releases or the car turns). Two things act on it:

* GMA's heading cap: the allowed front pressure-reference difference grows by gma_rate Ts per tick,
  and by (gma_rate - gma_k_psi min(gma_psi_lim, psi_p - gma_psi_lim)) Ts once the heading towards the
  high-mu front wheel, predicted gma_t_psi ahead (psi_p = psi + gma_t_psi r), exceeds gma_psi_lim;
  it may then shrink below gma_dp0, down to 0 (select-low on the front axle).
* the rear slip-target reduction: the rear targets are multiplied by
  1 - stab_psi_rear min(1, (|psi| - stab_psi0) / stab_psi_ref) min(1, r_away / stab_psi_r), r_away the
  yaw rate in the direction of psi (> 0 only while the heading still grows).
"""

from __future__ import annotations

import math

import pytest

from controller_core import Core

R = 0.229
BAR = 1e5


class Rig:
    """A car at speed v with a prescribed yaw rate (and lateral acceleration); wheel slips as given."""

    def __init__(self, v: float, **params: float) -> None:
        self.core = Core(**params)
        self.ts = self.core.get("Ts")
        self.v = v
        self.core.set_inputs([v / R] * 4, 0.0, [0.0] * 4, 0.0)
        self.core.init()
        self.step_n(50, (0.0, 0.0, 0.0, 0.0), 0.0, 0.0)  # rolling, unbraked

    def step_n(self, n: int, slips: tuple[float, ...], p_master: float, yaw_rate: float, steer: float = 0.0,
               a_y: float = 0.0):
        out = []
        for _ in range(n):
            self.core.set_inputs([self.v * (1 - s) / R for s in slips], 0.0, [p_master] * 4, p_master)
            self.core.inp.yaw_rate = yaw_rate
            self.core.inp.steer = steer
            self.core.inp.a_y = a_y
            o = self.core.step()
            out.append((o.gma_dp, o.p_ref[0], o.p_ref[1], o.active[0], o.active[1], list(o.s_tgt)))
        return out


@pytest.mark.parametrize("towards_high", [True, False])
def test_gma_heading_cap_rate(towards_high: bool) -> None:
    """FR slips (low-mu), FL is taken along by GMA and held at FR's reference + the allowance. Yawing
    towards the high side (left, r > 0) at 0.5 rad/s, the predicted heading exceeds 2 gma_psi_lim after
    (2 lim / r - t_psi) s: from then on the allowance falls by (gma_rate - gma_k_psi gma_psi_lim) Ts per
    tick to 0 (FL at FR's reference); yawing towards the low side it grows by gma_rate Ts per tick."""
    rig = Rig(20.0)
    c = rig.core
    ts, rate, k = c.get("Ts"), c.get("gma_rate"), c.get("gma_k_psi")
    lim, t_psi = c.get("gma_psi_lim"), c.get("gma_t_psi")
    assert k > 0.0
    r = 0.5 if towards_high else -0.5
    # a_y = r v: the path turns with the body (no oversteer), so the stability logic leaves FR's target alone
    rows = rig.step_n(400, (0.0, 0.3, 0.0, 0.0), 50 * BAR, r, a_y=r * rig.v)
    n_sat = int((2 * lim / abs(r) - t_psi) / ts) + 2  # braking ticks until the excess is clamped at lim
    checked = 0
    for n in range(n_sat, len(rows)):
        dp_prev, (dp, p_fl, p_fr, a_fl, a_fr, _) = rows[n - 1][0], rows[n]
        assert a_fl and a_fr
        limited = p_fl == pytest.approx(p_fr + dp, abs=1e-6) and p_fl > p_fr
        if towards_high:
            expect = max(0.0, dp_prev + (rate - k * lim) * ts)
            if dp_prev > 0.0:
                assert dp == pytest.approx(expect, abs=1e-6)
                checked += 1
        elif limited:
            assert dp == pytest.approx(dp_prev + rate * ts, abs=1e-6)
            checked += 1
    assert checked > 20
    last = rows[-1]
    if towards_high:
        # select-low on the front axle: FL no higher than FR
        assert last[0] == 0.0 and last[1] <= last[2] + 1e-9
    else:
        assert last[0] > c.get("gma_dp0")


def _rear_factor(c: Core, psi: float, r_away: float) -> float:
    def clamp01(x: float) -> float:
        return min(1.0, max(0.0, x))

    return 1.0 - c.get("stab_psi_rear") * clamp01((abs(psi) - c.get("stab_psi0")) / c.get("stab_psi_ref")) * clamp01(
        r_away / c.get("stab_psi_r"))


def test_rear_target_reduction_hand_calculation() -> None:
    """No wheel in ABS (the rear targets are slip_target x the factor): a constant yaw rate of
    0.05 rad/s with the steering straight builds psi = n r Ts over n braking ticks; the rear targets
    follow the factor tick by tick (r_away / stab_psi_r = 0.5 here), the fronts stay at slip_target.
    Once the yaw turns back (r < 0 while psi > 0) the reduction decays though |psi| is still large."""
    rig = Rig(20.0)
    c = rig.core
    ts, s0 = c.get("Ts"), c.get("slip_target")
    r = 0.05
    rows = rig.step_n(1500, (0.0, 0.0, 0.0, 0.0), 50 * BAR, r)
    reduced = 0
    for n, row in enumerate(rows, start=1):
        s_tgt = row[5]
        assert not row[3] and not row[4]
        f = _rear_factor(c, n * r * ts, r)
        assert s_tgt[2] == pytest.approx(s0 * f, rel=1e-9, abs=1e-12)
        assert s_tgt[3] == pytest.approx(s0 * f, rel=1e-9, abs=1e-12)
        reduced += f < 1.0
    assert reduced > 100
    assert rows[-1][5][2] == pytest.approx(s0 * (1.0 - c.get("stab_psi_rear") * 0.5))  # psi 0.075 rad: full term
    # the yaw turns back (r < 0 while psi > 0): the reduction is no longer asked for and decays with
    # stab_psi_tau (following the yaw rate's every swing made the rear targets chatter)
    red = c.get("stab_psi_rear") * 0.5
    back = rig.step_n(10, (0.0, 0.0, 0.0, 0.0), 50 * BAR, -0.02)
    for k, row in enumerate(back, start=1):
        want = s0 * (1.0 - red * math.exp(-k * ts / c.get("stab_psi_tau")))
        assert row[5][2] == pytest.approx(want, rel=1e-9) and row[5][3] == pytest.approx(want, rel=1e-9)
    late = rig.step_n(1000, (0.0, 0.0, 0.0, 0.0), 50 * BAR, -0.02)[-1][5][2]
    assert late == pytest.approx(s0 * (1.0 - red * math.exp(-1010 * ts / c.get("stab_psi_tau"))), rel=1e-9)


def test_heading_follows_the_steering_and_resets() -> None:
    """A yaw rate the steering asks for (r = v steer / L, neutral steer) is no deviation: no reduction;
    releasing the pedal resets the heading."""
    rig = Rig(20.0)
    c = rig.core
    s0, L = c.get("slip_target"), c.get("wheelbase")
    r = 0.05
    steer = r * L / rig.v  # v_hat is the car's speed here (free-rolling wheels)
    rows = rig.step_n(1500, (0.0, 0.0, 0.0, 0.0), 50 * BAR, r, steer)
    assert rows[-1][5][2] == pytest.approx(s0, rel=1e-6)
    # unwanted yaw, released pedal, brake again: the heading starts from 0 (no reduction for psi0 / r)
    rig.step_n(1000, (0.0, 0.0, 0.0, 0.0), 50 * BAR, r)
    rig.step_n(5, (0.0, 0.0, 0.0, 0.0), 0.0, r)
    n0 = int(c.get("stab_psi0") / r / c.get("Ts")) - 5
    rows = rig.step_n(n0, (0.0, 0.0, 0.0, 0.0), 50 * BAR, r)
    assert rows[-1][5][2] == pytest.approx(s0)
