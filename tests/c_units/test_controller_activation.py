"""ABS activation logic of the core: a truth table of driver pressure, slip, wheel
deceleration and speed against the resulting activity and valve command, including
the hand-back to the driver below v_min, release hysteresis, the exit once the
reference asks for full pressure, rear select-low and the front-axle partner of GMA
(yaw-moment build-up limitation: when one front wheel enters ABS the other front wheel
is modulated too, so its pressure can be held within the allowed difference).

Defaults used (read back from the core): act_p_on 5 bar, act_p_off 2 bar, act_slip 0.14,
act_decel 25 m/s^2 with act_slip_decel 0.06, v_min 2 m/s.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import pytest

from controller_core import Core

R = 0.229
BAR = 1e5


class Rig:
    """Four wheels at prescribed slips on a car at speed v; caliper pressures as the driver's."""

    def __init__(self, v: float, **params: float) -> None:
        self.core = Core(**params)
        self.ts = self.core.get("Ts")
        self.v = v
        self.t = 0.0
        self.core.set_inputs([v / R] * 4, 0.0, [0.0] * 4, 0.0)
        self.core.init()
        self.run(lambda t: (0.0, 0.0, 0.0, 0.0), 0.0, 0.5)  # rolling, unbraked: estimator settled

    def run(self, slips: Callable[[float], tuple[float, ...]], p_master: float, duration: float, decel: float = 0.0):
        t0 = self.t
        out = self.core.out
        for _ in range(int(round(duration / self.ts))):
            s = slips(self.t - t0)
            self.core.set_inputs([self.v * (1 - si) / R for si in s], -decel, [p_master] * 4, p_master)
            out = self.core.step()
            self.v = max(0.0, self.v - decel * self.ts)
            self.t += self.ts
        return out


def ramp(s_end: float, t_ramp: float, wheel: int = 0) -> Callable[[float], tuple[float, ...]]:
    """Slip of one wheel ramped from 0.02 to s_end in t_ramp (others roll freely)."""

    def f(t: float) -> tuple[float, ...]:
        s = [0.0] * 4
        s[wheel] = 0.02 + (s_end - 0.02) * min(1.0, t / t_ramp)
        return tuple(s)

    return f


# (case, abs_enabled, speed m/s, driver bar, final slip, ramp time s, expect active)
# ramp time sets the wheel deceleration: slip 0.10 in 0.04 s at 20 m/s is about 40 m/s^2
TABLE = [
    ("no driver braking", 1, 20.0, 0.0, 0.30, 0.05, 0),
    ("braking, small slip", 1, 20.0, 50.0, 0.05, 0.5, 0),
    ("braking, slip over threshold", 1, 20.0, 50.0, 0.30, 0.05, 1),
    ("braking, slip over threshold, ABS off", 0, 20.0, 50.0, 0.30, 0.05, 0),
    ("slip 0.10 reached slowly (low deceleration)", 1, 20.0, 50.0, 0.10, 0.5, 0),
    ("slip 0.10 reached fast (deceleration 40 m/s2)", 1, 20.0, 50.0, 0.10, 0.04, 1),
    ("deceleration 80 m/s2 but slip 0.05 < act_slip_decel", 1, 20.0, 50.0, 0.05, 0.0075, 0),
    ("driver pressure between off and on thresholds", 1, 20.0, 4.0, 0.30, 0.05, 0),
    ("below v_min", 1, 1.5, 50.0, 0.60, 0.05, 0),
]


@pytest.mark.parametrize(("case", "enabled", "v", "pm", "slip", "t_ramp", "active"), TABLE, ids=[r[0] for r in TABLE])
def test_truth_table(case: str, enabled: int, v: float, pm: float, slip: float, t_ramp: float, active: int) -> None:
    rig = Rig(v, abs_enabled=enabled)
    out = rig.run(ramp(slip, t_ramp), pm * BAR, t_ramp + 0.003)
    assert out.active[0] == active, case
    # GMA (default on) takes the other front wheel along; the rears stay out
    assert out.active[1] == (active if rig.core.get("gma") else 0)
    assert all(out.active[i] == 0 for i in (2, 3))
    if active:
        assert out.p_ref[0] <= pm * BAR
        if slip > rig.core.get("slip_target"):
            # slip above target: the reference is below the caliper pressure, the valve dumps
            assert out.p_ref[0] < pm * BAR
            assert out.u_valve[0] < 0.0
    else:
        assert out.u_valve[0] == 1.0 and out.p_ref[0] == pm * BAR
    assert all(out.u_valve[i] == 1.0 for i in (2, 3))
    if active:
        # the partner's reference may exceed the ABS wheel's only by gma_dp0 (+ growth so far)
        t_active = t_ramp + 0.003
        assert out.p_ref[1] <= out.p_ref[0] + rig.core.get("gma_dp0") + rig.core.get("gma_rate") * t_active + 1e-6


def test_release_hysteresis_and_driver_release() -> None:
    rig = Rig(20.0)
    out = rig.run(ramp(0.3, 0.05), 50 * BAR, 0.06)
    assert out.active[0] == 1
    out = rig.run(lambda t: (0.3, 0, 0, 0), 4 * BAR, 0.05)  # between act_p_off and act_p_on: stays
    assert out.active[0] == 1
    out = rig.run(lambda t: (0.3, 0, 0, 0), 1 * BAR, 0.002)  # driver lets go
    assert out.active[0] == 0 and out.u_valve[0] == 1.0


def test_hand_back_below_v_min() -> None:
    """Active in a stop at 10 m/s^2; once a conservative (upper-bound) speed falls below
    v_min the wheel is handed back (u = +1, p_ref = p_master) and does not re-enter
    although it slips. The bound is the largest of v_ref (1 + v_min_margin), v_ref plus
    the drift the accelerometer-bias uncertainty allows since the estimate was last
    anchored (est_bias_unc times the time in ABS: no rear wheel is in ABS here, so there
    is no re-anchoring), and the fastest wheel's road speed; it is recomputed here.
    (Changed: the hand-back used to be decided on v_ref itself; a v_ref reading low
    then handed a car still above v_min back to the driver, who locked the wheels.)"""
    rig = Rig(4.0)
    v_min, margin, unc = rig.core.get("v_min"), rig.core.get("v_min_margin"), rig.core.get("est_bias_unc")
    out = rig.run(ramp(0.3, 0.03), 50 * BAR, 0.04, decel=10.0)
    assert out.active[0] == 1
    # time in ABS before this tick; entry came during the 0.04 s ramp (at most 0.03 s
    # too much: 0.015 m/s of drift bound, inside the 0.02 m/s tolerance below)
    t_abs = 0.04
    handed_back_at, bound_prev = None, None
    for _ in range(300):
        v_true = rig.v
        out = rig.run(lambda t: (0.3, 0, 0, 0), 50 * BAR, rig.ts, decel=10.0)
        bound = max(out.v_ref * (1 + margin), out.v_ref + unc * t_abs, v_true)
        if handed_back_at is None:
            if out.active[0]:
                assert bound > v_min - 0.02
            else:
                handed_back_at = out.v_ref
                assert bound < v_min + 0.02 and bound_prev is not None and bound_prev > v_min - 0.02
            t_abs += rig.ts
        else:
            assert out.active[0] == 0 and out.u_valve[0] == 1.0 and out.p_ref[0] == 50 * BAR
        bound_prev = bound
    assert handed_back_at is not None and handed_back_at < v_min / (1 + margin)


def test_exit_when_reference_wants_full_pressure() -> None:
    """The wheel recovers and the driver pressure is below what locks it: the fuzzy
    integrator climbs to p_master and after act_exit_time the wheel leaves ABS."""
    rig = Rig(20.0)
    t_exit = rig.core.get("act_exit_time")
    out = rig.run(ramp(0.3, 0.05), 30 * BAR, 0.06)
    assert out.active[0] == 1
    t_full = None
    for k in range(2000):
        out = rig.run(lambda t: (0.03, 0, 0, 0), 30 * BAR, rig.ts)
        if out.active[0] and out.p_ref[0] >= 30 * BAR and t_full is None:
            t_full = k * rig.ts
        if not out.active[0]:
            break
    assert t_full is not None and not out.active[0]
    assert k * rig.ts - t_full == pytest.approx(t_exit, abs=2 * rig.ts)


@pytest.mark.parametrize("select_low", [0, 1])
def test_rear_select_low(select_low: int) -> None:
    rig = Rig(20.0, select_low_rear=select_low)
    out = rig.run(ramp(0.3, 0.05, wheel=2), 50 * BAR, 0.06)
    assert out.active[2] == 1 and out.active[0] == 0 and out.active[1] == 0
    assert out.active[3] == select_low
    if select_low:
        assert out.p_ref[3] == out.p_ref[2] < 50 * BAR
        assert out.u_valve[3] < 1.0
    else:
        assert out.p_ref[3] == 50 * BAR and out.u_valve[3] == 1.0


def test_select_low_leaves_the_low_wheel_its_own_controller() -> None:
    """Rear select-low gives both rear wheels the lower reference; the low wheel gets what its own
    controller asks for, so its reference is the same tick by tick as with select-low off (its
    memory is not clamped: clamping it to its reference folded every negative PD term into it)."""
    def slips(t: float) -> tuple[float, ...]:
        # the rear left runs into lock, is dumped and swings about the target; the rear right rolls
        s_rl = 0.02 + 0.28 * min(1.0, t / 0.05) if t < 0.1 else 0.12 + 0.05 * math.sin(2 * math.pi * 8 * t)
        return (0.0, 0.0, s_rl, 0.0)

    refs = {}
    for sl in (0, 1):
        rig = Rig(20.0, select_low_rear=sl, algorithm=1)
        rows = []
        for k in range(400):
            s_k = slips(k * rig.ts)
            rig.run(lambda t, s_k=s_k: s_k, 50 * BAR, rig.ts)
            out = rig.core.out
            rows.append((out.p_ref[2], out.p_ref[3], out.active[2], out.active[3]))
        refs[sl] = rows
    n_active = 0
    for (p_rl0, p_rr0, a_rl0, _), (p_rl1, p_rr1, a_rl1, a_rr1) in zip(refs[0], refs[1], strict=True):
        assert a_rl0 == a_rl1
        assert p_rl1 == pytest.approx(p_rl0, rel=1e-12, abs=1e-6)
        assert p_rr0 == 50 * BAR    # without select-low the rolling wheel keeps the driver's pressure
        if a_rl1:
            n_active += 1
            assert a_rr1 and p_rr1 == p_rl1   # with it, the lower reference
    assert n_active > 300
