"""Masters that add up 1 ms steps in floating point (OMSimulator, many hand-written loops) reach a stop time
of 2 s or 3 s with a last step of round-off size (2.2e-13 s at 3 s). Every FMU must accept it; the controller
runs the whole ticks a step covers (possibly none) and carries the rest, so the summing master gets exactly
the ticks of a master that steps at k * Ts."""

from __future__ import annotations

import pytest
from fmpy.fmi1 import FMICallException
from test_controller_fmu import OUTPUTS, sensors

from fmi_helpers import LoggedSlave
from project_fmus import FMUS as PROJECT_FMUS

FMUS = {f.identifier: f.path for f in PROJECT_FMUS}
TS = 1e-3


def summed_times(stop: float, h: float = TS) -> list[tuple[float, float]]:
    """(t, step) of a master that adds h to t until it reaches stop, the last step being what is left."""
    steps, t = [], 0.0
    while t < stop:
        step = min(h, stop - t)
        steps.append((t, step))
        t += step
    return steps


def test_summing_master_leaves_a_round_off_step() -> None:
    """The premise, worked out independently of any FMU: the last step is round-off, not a period."""
    for stop in (2.0, 3.0):
        t, last = summed_times(stop)[-1]
        assert 0.0 < last < 1e-12 and t + last == stop
    assert summed_times(3.0)[-1][1] == pytest.approx(2.1938006966593093e-13, rel=1e-12)


@pytest.mark.parametrize("stop", [2.0, 3.0])
@pytest.mark.parametrize("model", list(FMUS))
def test_round_off_last_step_accepted(model: str, stop: float) -> None:
    inst = LoggedSlave(FMUS[model], name=f"{model}-{stop}")
    inst.initialize(**(sensors(0) if model == "AbsController" else {}))
    for k, (t, h) in enumerate(summed_times(stop)):
        if model == "AbsController":
            inst.set(**sensors(k))
        inst.slave.doStep(t, h)  # raises on error
    assert inst.slave.getRealStatus(2) == stop  # fmi2LastSuccessfulTime
    assert "not a whole multiple" not in inst.log_text()
    inst.slave.terminate()
    inst.slave.freeInstance()


def _controller_rows(steps: list[tuple[float, float]], tick_of) -> list[list[float]]:
    """Outputs after each step; inputs of the tick the step starts in (tick_of(t))."""
    inst = LoggedSlave(FMUS["AbsController"], name="ctl")
    inst.initialize(**sensors(0))
    rows = []
    for t, h in steps:
        inst.set(**sensors(tick_of(t)))
        inst.slave.doStep(t, h)
        rows.append(inst.real(*OUTPUTS))
    inst.slave.freeInstance()
    return rows


def test_controller_summing_master_gets_the_exact_ticks() -> None:
    """A summing master up to 0.2 s, a round-off step (4e-15 s: a few ulps of t) that runs no tick, one that
    makes it up and runs one, then exact steps: the outputs equal, bit for bit, those of a master stepping
    exactly k * 1 ms while ABS is working."""
    n = 400
    exact = _controller_rows([(k * TS, TS) for k in range(n)], lambda t: round(t / TS))
    r = 4e-15
    steps = summed_times(0.2) + [(0.2, r), (0.2 + r, TS - r)] + [(k * TS, TS) for k in range(201, n)]
    mixed = _controller_rows(steps, lambda t: int(t / TS + 1e-6))
    assert len(summed_times(0.2)) == 200
    assert mixed[:200] == exact[:200]
    assert mixed[200] == exact[199]            # the round-off step: no tick, outputs unchanged
    assert mixed[201] == exact[200]            # the step that makes it up: one tick
    assert mixed[-1] == exact[-1]
    assert exact[199] != exact[200]            # the comparison sees a tick (ABS is working there)


def test_controller_round_off_carried_not_forgotten() -> None:
    """Steps each 0.6 ns short of 1 ms are round-off one by one (accepted while the master's time is
    small) but add up: the carried shortfall is checked, so the steps are refused once it exceeds what
    round-off explains, instead of the controller drifting from the master's clock unseen."""
    inst = LoggedSlave(FMUS["AbsController"], name="drift")
    inst.initialize(**sensors(0))
    h, t = TS - 6e-13, 0.0
    inst.slave.doStep(t, h)  # accepted: 0.6 ps is within 1e-9 of the step
    with pytest.raises(FMICallException):
        for _ in range(10):
            t += h
            inst.slave.doStep(t, h)
    assert "not a whole multiple" in inst.log_text()
    inst.slave.freeInstance()


@pytest.mark.parametrize("model", ["VehiclePlant", "Driver"])
def test_tiny_step_after_input_change(model: str) -> None:
    """A round-off step right after new inputs (the plant then re-initialises CVODE): accepted, and the run
    continues as it would have without it."""
    inputs = {"VehiclePlant": {"p_master": 50e5, "u_valve_fl": -1.0}, "Driver": {"v_x": 20.0, "s": 5.0}}[model]
    watch = {"VehiclePlant": ["v_x", "omega_fl", "omega_rl"], "Driver": ["p_master", "steer"]}[model]
    ends = []
    for tiny in (None, 2.2e-13, 1e-15, 1e-300):
        inst = LoggedSlave(FMUS[model], name="tiny")
        inst.initialize()
        t = 0.0
        for _ in range(300):
            inst.slave.doStep(t, TS)
            t += TS
        inst.set(**inputs)
        if tiny is not None:
            inst.slave.doStep(t, tiny)
            t += tiny
        for _ in range(20):
            inst.slave.doStep(t, TS)
            t += TS
        ends.append(inst.real(*watch))
        inst.slave.freeInstance()
    # the plant's CVODE then starts its history 2e-13 s earlier: equal within its rtol (1e-4 by default)
    for e in ends[1:]:
        assert e == pytest.approx(ends[0], rel=1e-4, abs=1e-9)
