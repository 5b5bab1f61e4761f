"""The threshold algorithm's two ways off a falling curve: the dump that goes on below its floor
while the tyre carries clearly less than at the dump's onset (thr_floor_hold), and the slip target
that drops to where a front wheel's run up the curve peaked (thr_sweep).

The yardsticks are hand calculations from the definitions (the spin balance p + J (a_w - a_car) /
(r kb), the exponential dump of time constant 0.1 s), the peak of a Magic-Formula-shaped curve
D sin(C atan(B s)) at tan(pi / (2 C)) / B, and the Burckhardt snow peak ln(c1 c2 / c3) / c2 on the
quarter car of test_controller_algorithms, which the controller does not know.
"""

from __future__ import annotations

import ctypes
import math

import numpy as np
import pytest
from test_controller_algorithms import simulate_wheel
from test_controller_fuzzy import DUMP, PeakWheel, WheelState, threshold_tick

from controller_core import Core

SNOW = (0.1946, 94.129, 0.0646)  # Burckhardt snow (Kiencke & Nielsen), peak at slip 0.060


class PeakSweep(ctypes.Structure):
    _fields_ = [(n, ctypes.c_double) for n in ("t_f", "s_f", "f", "f_max", "s_max")] + [("fresh", ctypes.c_int)]


def balance(core: Core, p_filt: float, a_w: float, a_car: float) -> float:
    return p_filt + core.get("smc_J") * (a_w - a_car) / (core.get("r_wheel") * core.get("smc_kb_front"))


@pytest.mark.parametrize("a_w, dumps_on", [(-5.0, True), (5.0, False)])
def test_dump_goes_on_below_its_floor_while_the_tyre_carries_less(a_w: float, dumps_on: bool) -> None:
    """At the floor (10 bar, onset balance pressure 11 bar, thr_floor_hold 0.941 -> 10.35 bar): a wheel
    still decelerating faster than the car (-5 against -2.5 m/s2: 10 - 0.62 = 9.38 bar) has fallen
    off the curve, and the dump goes on, p (1 - Ts / 0.1) per tick; one re-accelerating on it
    (+5 m/s2: 10 + 1.85 = 11.85 bar) holds at the floor. Slip 0.10 is past the dump threshold
    0.05 x 1.197 + 0.0087 = 0.069, short of twice it (the deep dump)."""
    core = Core(algorithm=3)
    ts, hold = core.get("Ts"), core.get("thr_floor_hold")
    assert hold == pytest.approx(0.941)
    p_flr, p_bon, a_car = 10e5, 11e5, -2.5
    p_bal = balance(core, 10e5, a_w, a_car)
    assert (p_bal < hold * p_bon) == dumps_on
    assert p_bal == pytest.approx(9.382e5 if dumps_on else 11.854e5, rel=1e-3)
    # p_meas = p_filt: the tick's filter update leaves p_filt where it is
    w = WheelState(slip=0.10, a_w=a_w, s_tgt=0.05, p_int=p_flr, p_filt=10e5, p_flr=p_flr, p_bon=p_bon,
                   active=1, phase=DUMP)
    threshold_tick(core, w, a_car, 10e5)
    assert w.phase == DUMP
    assert w.p_int == pytest.approx(p_flr * (1 - ts / 0.1) if dumps_on else p_flr, rel=1e-12)
    # with thr_floor_hold = 0 the floor holds either way
    core0 = Core(algorithm=3, thr_floor_hold=0.0)
    w0 = WheelState(slip=0.10, a_w=a_w, s_tgt=0.05, p_int=p_flr, p_filt=10e5, p_flr=p_flr, p_bon=p_bon,
                    active=1, phase=DUMP)
    threshold_tick(core0, w0, a_car, 10e5)
    assert w0.p_int == pytest.approx(p_flr, rel=1e-12)


def mf_force(s: float, fz: float = 1000.0, b: float = 30.0, c: float = 1.6, d: float = 0.3) -> float:
    return fz * d * math.sin(c * math.atan(b * s))


def run_up(core: Core, s_end: float, s_pk: float = 0.12, rate: float = 1.0) -> float:
    """A front wheel's run up mf_force at `rate` slip per second (a_w = 0: the brake torque carries the
    whole tyre force), then the run's end; returns the search's target afterwards."""
    lib = core.lib
    lib.abs_sweep_step.restype = None
    lib.abs_sweep_step.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int] + [ctypes.c_double] * 3
    lib.abs_sweep_end.restype = None
    lib.abs_sweep_end.argtypes = [ctypes.c_void_p] * 3
    lib.abs_sweep_restart.argtypes = [ctypes.c_void_p]
    ts, r, kb = core.get("Ts"), core.get("r_wheel"), core.get("smc_kb_front")
    sw, pk = PeakSweep(), PeakWheel(s_pk=s_pk)
    lib.abs_sweep_restart(ctypes.byref(sw))
    for k in range(int(round(s_end / (rate * ts))) + 1):
        s = k * rate * ts
        lib.abs_sweep_step(core.params, ctypes.byref(sw), 0, s, 0.0, mf_force(s) * r / kb)
    lib.abs_sweep_end(core.params, ctypes.byref(sw), ctypes.byref(pk))
    assert sw.f_max == 0.0  # the next run starts afresh
    return pk.s_pk


def test_run_past_the_peak_sets_the_target_there() -> None:
    """D sin(C atan(B s)) with B = 30, C = 1.6 peaks at tan(pi / 3.2) / 30 = 0.0499; by slip 0.10 its
    force has fallen 9 %: the target drops to the peak. Torque and slip pass the same 5 ms lag, which
    shifts the pair along the curve, not off it, to second order: the lagged force peaks once the
    force itself has fallen back to it, a little past the peak. Within 1 % at 0.3 slip per second,
    above the peak and within 5 % at 1 per second."""
    s_peak = math.tan(math.pi / 3.2) / 30.0
    assert s_peak == pytest.approx(0.0499, abs=1e-4)
    assert 1 - mf_force(0.10) / mf_force(s_peak) == pytest.approx(0.090, abs=0.002)
    core = Core(algorithm=3)
    assert core.get("est_wacc_tau") == 0.005
    assert run_up(core, 0.10, rate=0.3) == pytest.approx(s_peak, rel=0.01)
    assert s_peak < run_up(core, 0.10, s_pk=0.2, rate=1.0) < 1.05 * s_peak


@pytest.mark.parametrize("s_end, why", [
    (0.045, "the run ended short of the peak: the force never fell"),
    (0.060, "0.8 % below the highest force and 1.2 x its slip: not clearly past it"),
])
def test_run_short_of_the_peak_leaves_the_target(s_end: float, why: str) -> None:
    core = Core(algorithm=3)
    assert run_up(core, s_end) == 0.12, why


def test_sweep_off_and_only_lowering() -> None:
    """thr_sweep = 0 leaves the target to the window; a target already below the run's peak stays."""
    assert run_up(Core(algorithm=3, thr_sweep=0.0), 0.10) == 0.12
    assert run_up(Core(algorithm=3), 0.10, s_pk=0.04) == 0.04


def test_first_cycle_on_snow_moves_the_target_to_the_peak() -> None:
    """The quarter car braked from 25 m/s with 100 bar on Burckhardt snow (peak at slip 0.060): a
    quarter of a second into ABS the threshold algorithm's slip target (mean over 50 ms, the dither
    averaged out) is within 25 % of the peak; without the run's evidence the window has not got there
    yet (above 1.5 x the peak). The stop is shorter with it."""
    c1, c2, c3 = SNOW
    s_peak = math.log(c1 * c2 / c3) / c2
    assert s_peak == pytest.approx(0.060, abs=5e-4)
    runs = {}
    for sweep in (core_default := Core(algorithm=3, tgt_peak=1, est_anchor=0).get("thr_sweep"), 0.0):
        run = simulate_wheel(Core(algorithm=3, tgt_peak=1, est_anchor=0, thr_sweep=sweep), road=SNOW, t_end=8.0)
        on = np.flatnonzero(run.active > 0)
        t0 = run.t[on[0]]
        sel = (run.t >= t0 + 0.25) & (run.t < t0 + 0.30)
        runs[sweep] = (float(np.mean(run.s_tgt[sel])), run.distance)
    with_sweep, without = runs[core_default], runs[0.0]
    assert with_sweep[0] == pytest.approx(s_peak, rel=0.25)
    assert without[0] > 1.5 * s_peak
    assert with_sweep[1] < without[1]
