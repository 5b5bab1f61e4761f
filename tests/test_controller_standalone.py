"""AbsController.fmu fed like another team's rig or importer would feed it: zeros before the first real sample
(fmpy's simulate_ssp feeds 0 on the first step) and a car pulling away from rest, checked against the true
speed the test itself sets."""

from __future__ import annotations

import pytest

from co_sim.signals import WHEELS
from fmi_helpers import LoggedSlave
from fmu_build import ROOT

FMU = ROOT / "fmus" / "AbsController.fmu"
R = 0.229  # the controller's r_wheel
V0 = 100.0 / 3.6


def inputs(v_front: float, v_rear: float | None = None, a_x: float = 0.0, p_master: float = 0.0) -> dict:
    v_rear = v_front if v_rear is None else v_rear
    vals = {f"omega_{w}": (v_front if w in ("fl", "fr") else v_rear) / R for w in WHEELS}
    vals.update({f"p_{w}": p_master for w in WHEELS}, a_x=a_x, p_master=p_master)
    return vals


def v_ref_trace(feed, n: int, init: dict) -> list[float]:
    inst = LoggedSlave(FMU, name="standalone")
    inst.initialize(**init)
    out = []
    for k in range(n):
        inst.set(**feed(k))
        inst.slave.doStep(k * 1e-3, 1e-3)
        out.append(inst.real("v_ref")[0])
    inst.slave.freeInstance()
    return out


def test_zero_first_step_then_real_speeds() -> None:
    """The issue's case: 0 at initialization and on the first step, then 27.8 m/s coasting. Before: 17.6 m/s
    after 1 s; now the estimate is seeded on the first real sample."""
    zero = inputs(0.0)
    trace = v_ref_trace(lambda k: zero if k == 0 else inputs(V0), 1000, zero)
    assert trace[0] == 0.0
    assert trace[1] == pytest.approx(V0, rel=1e-12)
    assert trace[-1] == pytest.approx(V0, rel=1e-9)


def test_zero_first_step_then_braking() -> None:
    """The same with the driver already braking on the first real sample (wheels slipping 5 %): seeded on the
    least-braked wheel like a seed at initialization."""
    zero = inputs(0.0)
    real = inputs(0.95 * V0, 0.97 * V0, a_x=-9.0, p_master=40e5)
    seeded = v_ref_trace(lambda k: zero if k == 0 else real, 200, zero)
    direct = v_ref_trace(lambda k: real, 199, real)
    assert seeded[1] == pytest.approx(0.97 * V0 - 9.0 * 1e-3, abs=1e-6)  # seeded, then one tick at a_x
    assert seeded[-1] == pytest.approx(direct[-1], rel=1e-3)


def test_pulling_away_from_rest_is_tracked_not_reseeded() -> None:
    """At rest (all zeros) for 0.5 s, then a launch at 4 m/s2 with the driven rear wheels spinning 30 % fast:
    the estimate follows the undriven fronts, the car's speed, and never jumps to the spinning rears."""
    a = 4.0

    def feed(k: int) -> dict:
        t = max(k - 500, 0) * 1e-3
        v = a * t
        return inputs(v, 1.3 * v + (0.5 if v > 0 else 0.0), a_x=a if k >= 500 else 0.0)

    trace = v_ref_trace(feed, 1500, inputs(0.0))
    for k in (500, 501, 510, 600, 1000, 1499):
        v_true = a * max(k - 499, 0) * 1e-3  # the inputs of step k hold from k ms on
        assert abs(trace[k] - v_true) < 0.05, (k, trace[k], v_true)
