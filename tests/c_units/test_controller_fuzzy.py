"""TSK fuzzy slip controller of the ABS core: memberships, inference and the PID-type stage.

The reference values are computed here in Python from the definitions (triangular
strong-partition memberships, product t-norm, first-order consequents, weighted
average; incremental + direct output stage), independently of the C code.
"""

from __future__ import annotations

import ctypes
import math

import numpy as np
import pytest

from controller_core import TERMS, Core, InnerState


class PeakWheel(ctypes.Structure):
    _fields_ = [(n, ctypes.c_double) for n in ("t_f", "s_f", "ms", "mf", "f_ref", "vss", "vsf", "s_pk", "elast")] + [
        (n, ctypes.c_int) for n in ("n_on", "n_gap", "n_dith", "fresh", "valid")]


class WheelState(ctypes.Structure):
    _fields_ = [
        ("omega_prev", ctypes.c_double),
        ("a_w", ctypes.c_double),
        ("slip", ctypes.c_double),
        ("e_prev", ctypes.c_double),
        ("de", ctypes.c_double),
        ("s_tgt", ctypes.c_double),
        ("active", ctypes.c_int),
        ("phase", ctypes.c_int),
        ("n_full", ctypes.c_int),
        ("p_int", ctypes.c_double),
        ("p_lo", ctypes.c_double),
        ("smc_int", ctypes.c_double),
        ("p_filt", ctypes.c_double),
        ("p_ref", ctypes.c_double),
        ("p_flr", ctypes.c_double),
        ("inner", InnerState),
        ("pk", PeakWheel),
        ("p_bon", ctypes.c_double),
    ]


def tri_memberships(c: list[float], x: float) -> list[float]:
    """Reference: shoulders outside, linear interpolation between neighbouring peaks."""
    if x <= c[0]:
        return [1.0, 0, 0, 0, 0]
    if x >= c[4]:
        return [0, 0, 0, 0, 1.0]
    mu = [0.0] * 5
    for k in range(4):
        if c[k] <= x < c[k + 1]:
            t = (x - c[k]) / (c[k + 1] - c[k])
            mu[k], mu[k + 1] = 1 - t, t
    return mu


def tsk_reference(core: Core, e: float, de: float) -> float:
    ce = [core.get(f"fz_e_{t}") for t in TERMS]
    cd = [core.get(f"fz_de_{t}") for t in TERMS]
    me, md = tri_memberships(ce, e), tri_memberships(cd, de)
    num = den = 0.0
    for i, a in enumerate(TERMS):
        for j, b in enumerate(TERMS):
            w = me[i] * md[j]
            y = core.get(f"tsk_r_{a}_{b}") + core.get(f"tsk_p_{a}_{b}") * e + core.get(f"tsk_q_{a}_{b}") * de
            num += w * y
            den += w
    return num / den


CUSTOM = {
    "fz_e_NB": -0.8,
    "fz_e_NS": -0.3,
    "fz_e_ZE": 0.0,
    "fz_e_PS": 0.2,
    "fz_e_PB": 0.9,
    "fz_de_NB": -1.0,
    "fz_de_NS": -0.4,
    "fz_de_ZE": 0.1,
    "fz_de_PS": 0.5,
    "fz_de_PB": 1.0,
    "tsk_r_NS_ZE": -0.35,
    "tsk_p_NS_ZE": 0.6,
    "tsk_q_NS_ZE": -0.2,
    "tsk_r_ZE_ZE": 0.05,
    "tsk_p_ZE_ZE": 1.5,
    "tsk_q_ZE_ZE": 0.3,
    "tsk_r_NS_NS": -0.7,
    "tsk_p_NS_NS": 0.1,
    "tsk_r_ZE_NS": -0.45,
    "tsk_q_ZE_NS": 0.8,
}


def test_memberships_strong_partition() -> None:
    core = Core()
    c = [-0.8, -0.3, 0.0, 0.2, 0.9]
    for x in np.linspace(-1.2, 1.2, 241):
        mu = core.memberships(c, float(x))
        assert sum(mu) == pytest.approx(1.0, abs=1e-12)
        assert mu == pytest.approx(tri_memberships(c, float(x)), abs=1e-12)
    assert core.memberships(c, 0.2) == pytest.approx([0, 0, 0, 1, 0])


def test_tsk_matches_hand_computation() -> None:
    core = Core(**CUSTOM)
    # E = -0.1: between NS (-0.3) and ZE (0.0): mu_NS = 1/3, mu_ZE = 2/3.
    # dE = -0.1: between NS (-0.4) and ZE (0.1): mu_NS = 0.4, mu_ZE = 0.6.
    # Rules fired (weights = products) and their first-order consequents r + p E + q dE:
    e, de = -0.1, -0.1
    w = {
        ("NS", "NS"): (1 / 3) * 0.4,
        ("NS", "ZE"): (1 / 3) * 0.6,
        ("ZE", "NS"): (2 / 3) * 0.4,
        ("ZE", "ZE"): (2 / 3) * 0.6,
    }
    y = {
        ("NS", "NS"): -0.7 + 0.1 * e + 0.0 * de,
        ("NS", "ZE"): -0.35 + 0.6 * e - 0.2 * de,
        ("ZE", "NS"): -0.45 + 0.0 * e + 0.8 * de,
        ("ZE", "ZE"): 0.05 + 1.5 * e + 0.3 * de,
    }
    hand = sum(w[k] * y[k] for k in w) / sum(w.values())
    assert core.tsk(e, de) == pytest.approx(hand, abs=1e-12)
    # On the peaks only one rule fires: output = that rule's consequent.
    assert core.tsk(0.0, 0.1) == pytest.approx(0.05 + 1.5 * 0.0 + 0.3 * 0.1, abs=1e-12)
    # Saturated inputs sit on the shoulders: rule PB/PB of the default table, r = 1.
    assert core.tsk(5.0, 5.0) == pytest.approx(1.0)
    # A grid against the Python reference.
    for e in np.linspace(-1.0, 1.0, 23):
        for de in np.linspace(-1.0, 1.0, 19):
            assert core.tsk(float(e), float(de)) == pytest.approx(tsk_reference(core, float(e), float(de)), abs=1e-12)


def surface(core: Core, es: np.ndarray, de: float) -> np.ndarray:
    return np.array([core.tsk(float(e), de) for e in es])


def test_surface_continuous() -> None:
    """No jumps: the largest step of the output shrinks in proportion to the input step,
    also across every membership peak."""
    core = Core(**CUSTOM)
    for de in (-0.7, -0.1, 0.1, 0.33, 0.9):
        jumps = []
        for n in (2001, 4001):
            es = np.linspace(-1.0, 1.0, n)
            jumps.append(np.max(np.abs(np.diff(surface(core, es, de)))))
        assert jumps[1] == pytest.approx(jumps[0] / 2, rel=0.05)
        for t in TERMS:
            c = core.get(f"fz_e_{t}")
            assert core.tsk(c - 1e-9, de) == pytest.approx(core.tsk(c + 1e-9, de), abs=1e-7)


def rules_monotone_in_e(core: Core, de: float) -> bool:
    """The rules say 'monotone in E' at this dE when, in every column fired, the
    consequents at the E-peaks rise with the E term and no slope p is negative."""
    cd = [core.get(f"fz_de_{t}") for t in TERMS]
    ce = [core.get(f"fz_e_{t}") for t in TERMS]
    md = tri_memberships(cd, de)
    for j, b in enumerate(TERMS):
        if md[j] == 0:
            continue
        ys = [
            core.get(f"tsk_r_{a}_{b}") + core.get(f"tsk_p_{a}_{b}") * ce[i] + core.get(f"tsk_q_{a}_{b}") * de
            for i, a in enumerate(TERMS)
        ]
        falling = any(y1 < y0 for y0, y1 in zip(ys, ys[1:], strict=False))
        if falling or any(core.get(f"tsk_p_{a}_{b}") < 0 for a in TERMS):
            return False
    return True


def test_surface_monotone_in_e_where_rules_say_so() -> None:
    es = np.linspace(-1.0, 1.0, 801)
    core = Core()  # default table: every column rises with E
    for de in np.linspace(-1.0, 1.0, 41):
        assert rules_monotone_in_e(core, float(de))
        assert np.all(np.diff(surface(core, es, float(de))) >= -1e-12)
        # and the output rises strictly somewhere: slip too low -> more pressure
        assert surface(core, es, float(de))[-1] > surface(core, es, float(de))[0] or abs(de) == 1.0
    # Break the ZE column: rule PS/ZE below ZE/ZE. Where only that column fires (dE = 0)
    # the surface must fall somewhere; where the rules still say monotone it must stay so.
    core.set("tsk_r_PS_ZE", -0.2)
    kept = 0
    for de in np.linspace(-1.0, 1.0, 41):
        if rules_monotone_in_e(core, float(de)):
            kept += 1
            assert np.all(np.diff(surface(core, es, float(de))) >= -1e-12)
    assert not rules_monotone_in_e(core, 0.0)
    assert np.any(np.diff(surface(core, es, 0.0)) < -1e-3)
    assert kept >= 20  # the columns NB, NS, PS, PB alone cover half the dE range


def test_pid_type_output_stage() -> None:
    """p_ref = P_I + K_pd sc y with P_I += K_pi sc y Ts, clamped to [0, p_master]; sc scales with speed."""
    core = Core(**CUSTOM)
    lib = core.lib
    assert lib.abs_shim_sizeof(5) == ctypes.sizeof(WheelState)
    lib.abs_slip_control.restype = ctypes.c_double
    lib.abs_slip_control.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int] + [ctypes.c_double] * 4
    ke, kde = core.get("fz_ke"), core.get("fz_kde")
    kpi, kpd, ts = core.get("fz_k_pi"), core.get("fz_k_pd"), core.get("Ts")
    target, v_sched, sc_min = core.get("slip_target"), core.get("sched_v"), core.get("sched_min")
    p_master = 80e5
    for slip, de, p_int, v in [
        (0.13, -0.5, 30e5, 20.0),
        (0.10, 2.0, 30e5, 20.0),
        (0.16, -1.0, 30e5, 5.0),
        (0.5, -3.0, 1e3, 20.0),
        (0.0, 5.0, 79.9e5, 20.0),
    ]:
        w = WheelState(slip=slip, de=de, s_tgt=target, p_int=p_int, active=1, phase=-1)
        e_n = min(1.0, max(-1.0, ke * (target - slip)))
        de_n = min(1.0, max(-1.0, kde * de))
        y = tsk_reference(core, e_n, de_n)
        sc = 1.0 if v >= v_sched else max(sc_min, v / v_sched)
        p_i = min(p_master, max(0.0, p_int + sc * kpi * y * ts))
        expect = min(p_master, max(0.0, p_i + sc * kpd * y))
        got = lib.abs_slip_control(core.params, ctypes.byref(w), 0, v, -15.0, 40e5, p_master)
        assert got == pytest.approx(expect, rel=1e-12, abs=1e-6)
        assert w.p_int == pytest.approx(p_i, rel=1e-12, abs=1e-6)


HOLD_DEC, DUMP, HOLD_REACC, BUILD_FAST, BUILD_SLOW = range(5)


@pytest.mark.parametrize("phase, slip, a_w, a_car, p_int, want_phase, rate", [
    # near the target: the slow, stepped build, held at -a = max(thr_dec, thr_dec_margin - a_car)
    (BUILD_SLOW, 0.10, -10.0, -5.0, 40e5, BUILD_SLOW, "slow"),
    (BUILD_SLOW, 0.10, -21.0, -5.0, 40e5, HOLD_DEC, "slow"),     # -21 < -max(20, 10)
    # on a 2 g road the car itself decelerates at 18 m/s2: -a moves out to 5 + 18 = 23
    (BUILD_SLOW, 0.10, -21.0, -18.0, 40e5, BUILD_SLOW, "slow"),
    (HOLD_DEC, 0.10, -21.0, -18.0, 40e5, BUILD_SLOW, "none"),
    (HOLD_DEC, 0.10, -24.0, -18.0, 40e5, HOLD_DEC, "none"),
    # far below the target (slip < thr_far x target): fast build, held only at twice -a
    (BUILD_SLOW, 0.03, -30.0, -5.0, 40e5, BUILD_SLOW, "fast"),
    (BUILD_SLOW, 0.03, -41.0, -5.0, 40e5, HOLD_DEC, "fast"),
    (HOLD_DEC, 0.03, -30.0, -5.0, 40e5, BUILD_SLOW, "none"),
    # dump: at the dump rate past target + offset, four times faster past twice that
    (DUMP, 0.20, -50.0, -5.0, 40e5, DUMP, "dump"),
    (DUMP, 0.40, -50.0, -5.0, 40e5, DUMP, "deep"),
])
def test_threshold_phases_and_rates(phase, slip, a_w, a_car, p_int, want_phase, rate) -> None:
    """One tick of the threshold algorithm against its rules, computed here from the parameters."""
    # the cases sit around 0.12 + 0.03, with -a = 20 m/s2 and "far" below half the target
    core = Core(algorithm=3, thr_slip_offset=0.03, thr_slip_rel=0.0, thr_dec=20.0, thr_far=0.5)
    lib = core.lib
    lib.abs_slip_control.restype = ctypes.c_double
    lib.abs_slip_control.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int] + [ctypes.c_double] * 4
    target, ts = core.get("slip_target"), core.get("Ts")
    assert (target, core.get("thr_slip_offset"), core.get("thr_dec"), core.get("thr_dec_margin"),
            core.get("thr_far")) == (0.12, 0.03, 20.0, 5.0, 0.5)  # the cases above are set for these
    step = {"slow": core.get("thr_rate_slow"), "fast": core.get("thr_rate_fast"), "none": 0.0,
            "dump": -core.get("thr_rate_dump"), "deep": -4.0 * core.get("thr_rate_dump")}[rate] * ts
    w = WheelState(slip=slip, a_w=a_w, s_tgt=target, p_int=p_int, active=1, phase=phase)
    got = lib.abs_slip_control(core.params, ctypes.byref(w), 0, 20.0, a_car, p_int, 100e5)
    assert w.phase == want_phase
    assert w.p_int == pytest.approx(p_int + step, rel=1e-12)
    assert got == pytest.approx(p_int + step, rel=1e-12)


def threshold_tick(core: Core, w: WheelState, a_car: float, p_meas: float, p_master: float = 100e5) -> float:
    lib = core.lib
    lib.abs_slip_control.restype = ctypes.c_double
    lib.abs_slip_control.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int] + [ctypes.c_double] * 4
    return lib.abs_slip_control(core.params, ctypes.byref(w), 0, 20.0, a_car, p_meas, p_master)


def test_threshold_dump_floor_from_the_balance_pressure() -> None:
    """A dump onset sets the floor thr_dump_floor x p_bal, p_bal = p_filt + J (a_w - a_car) / (r kb) with
    p_filt the caliper pressure through the a_w filter; the dump stops there, and goes below it only
    past twice the dump threshold (thr_floor_hold = 0: the floor holds whatever the tyre carries; with it
    see test_controller_threshold). Hand calculation."""
    core = Core(algorithm=3, thr_slip_rel=0.3, thr_slip_offset=0.01, thr_floor_hold=0.0)
    ts, tau = core.get("Ts"), core.get("est_wacc_tau")
    J, r, kb = core.get("smc_J"), core.get("r_wheel"), core.get("smc_kb_front")
    floor, rate = core.get("thr_dump_floor"), core.get("thr_rate_dump")
    target = 0.05  # a snow-like peak: dump threshold 0.05 (1 + 0.3) + 0.01 = 0.075
    s_dump = target * (1 + core.get("thr_slip_rel")) + core.get("thr_slip_offset")
    assert s_dump == pytest.approx(0.075)
    # onset: building slowly at 20 bar, slip just past the threshold, the wheel at -30 m/s2, the car at -2.5
    p_int, p_filt, p_meas, a_w, a_car = 20e5, 18e5, 19e5, -30.0, -2.5
    w = WheelState(slip=0.08, a_w=a_w, s_tgt=target, p_int=p_int, p_filt=p_filt, active=1, phase=BUILD_SLOW)
    threshold_tick(core, w, a_car, p_meas)
    pf = p_filt + (1 - math.exp(-ts / tau)) * (p_meas - p_filt)
    p_bal = pf + J * (a_w - a_car) / (r * kb)  # 18.2 bar - 6.8 bar
    assert 10e5 < p_bal < 12e5
    assert w.phase == DUMP
    assert w.p_flr == pytest.approx(floor * p_bal, rel=1e-9)
    assert w.p_int == pytest.approx(p_int + core.get("thr_rate_slow") * ts, rel=1e-12)  # this tick still built
    # dumping at thr_rate_dump until the floor, then holding there while the wheel has not recovered
    w.p_int = w.p_flr + 0.5 * rate * ts
    threshold_tick(core, w, a_car, p_meas)
    assert w.p_int == pytest.approx(w.p_flr, rel=1e-12) and w.phase == DUMP
    threshold_tick(core, w, a_car, p_meas)
    assert w.p_int == pytest.approx(w.p_flr, rel=1e-12)
    # twice past the threshold (a friction drop): the deep dump goes through the floor
    w.slip = 0.16
    threshold_tick(core, w, a_car, p_meas)
    assert w.p_int == pytest.approx(w.p_flr - 4.0 * rate * ts, rel=1e-9)
    # past the threshold again from the hold after a dump, before re-accelerating: the dump goes on to
    # the same floor (holding there instead let a noisy wheel signal sit at deep slip)
    w = WheelState(slip=0.08, a_w=-10.0, s_tgt=target, p_int=9e5, p_filt=9e5, p_flr=6e5, active=1, phase=HOLD_REACC)
    threshold_tick(core, w, a_car, 9e5)
    assert w.phase == DUMP and w.p_flr == 6e5 and w.p_int == pytest.approx(9e5, rel=1e-12)
    threshold_tick(core, w, a_car, 9e5)
    assert w.phase == DUMP and w.p_int == pytest.approx(9e5 - rate * ts, rel=1e-12)
