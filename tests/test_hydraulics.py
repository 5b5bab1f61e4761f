"""Brake hydraulics (src/plant_c/hydraulics.c) through ctypes.

The C code is compiled into a temporary shared library. Its right-hand side is
checked against a numpy re-implementation of the equations written here from
the physics, and its dynamics (integrated with scipy's BDF) against hand
calculations: orifice/compliance rise time, hold, dump, re-apply, PWM duty and
the fluid volume balance.
"""

from __future__ import annotations

import ctypes
import math
import re
import subprocess
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp
from scipy.optimize import brentq

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "plant_c" / "hydraulics.c"
HDR = ROOT / "src" / "plant_c" / "hydraulics.h"
NS = 14
BAR = 1e5
P_EPS = 1000.0  # HYD_P_EPS
ix_p = [0, 1, 2, 3]
ix_in = [4, 5, 6, 7]
ix_out = [8, 9, 10, 11]
ix_v = [12, 13]
AXLE = [0, 0, 1, 1]

dvec = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")


class ParamInfo(ctypes.Structure):
    _fields_ = [
        ("name", ctypes.c_char_p),
        ("offset", ctypes.c_size_t),
        ("is_int", ctypes.c_int),
        ("min", ctypes.c_double),
        ("max", ctypes.c_double),
        ("min_open", ctypes.c_int),
        ("unit", ctypes.c_char_p),
        ("description", ctypes.c_char_p),
        ("message", ctypes.c_char_p),
    ]


class Hyd:
    """ctypes wrapper; the HydParams mirror is built from the C parameter table."""

    def __init__(self, lib: ctypes.CDLL) -> None:
        self.lib = lib
        n = ctypes.c_size_t()
        lib.hyd_param_table.restype = ctypes.POINTER(ParamInfo)
        lib.hyd_param_table.argtypes = [ctypes.POINTER(ctypes.c_size_t)]
        tab = lib.hyd_param_table(ctypes.byref(n))
        self.table = [tab[i] for i in range(n.value)]
        fields = [(e.name.decode(), ctypes.c_int if e.is_int else ctypes.c_double) for e in self.table]
        self.Params = type("HydParams", (ctypes.Structure,), {"_fields_": fields})
        P = ctypes.POINTER(self.Params)
        lib.hyd_default_params.argtypes = [P]
        lib.hyd_check_params.argtypes = [P, ctypes.POINTER(ctypes.c_char_p)]
        lib.hyd_check_params.restype = ctypes.c_int
        lib.hyd_init_states.argtypes = [P, dvec]
        lib.hyd_valve_targets.argtypes = [P, dvec, ctypes.c_double, dvec, dvec]
        lib.hyd_next_pwm_edge.argtypes = [P, dvec, ctypes.c_double]
        lib.hyd_next_pwm_edge.restype = ctypes.c_double
        lib.hyd_rhs.argtypes = [P, ctypes.c_double, dvec, dvec, dvec, dvec]
        lib.hyd_jacobian.argtypes = [P, ctypes.c_double, dvec, dvec]
        lib.hyd_flows.argtypes = [P, ctypes.c_double, dvec, dvec, dvec, dvec]
        lib.hyd_brake_torque.argtypes = [P, dvec, dvec]
        lib.hyd_brake_gain.argtypes = [P, ctypes.c_int]
        lib.hyd_brake_gain.restype = ctypes.c_double
        lib.hyd_caliper_pressure.argtypes = [dvec, ctypes.c_int]
        lib.hyd_caliper_pressure.restype = ctypes.c_double
        lib.hyd_state_nominal.argtypes = [P, dvec]
        lib.hyd_circuit_pressures.argtypes = [P, ctypes.c_double, dvec]

    def defaults(self) -> ctypes.Structure:
        p = self.Params()
        self.lib.hyd_default_params(ctypes.byref(p))
        return p

    def check_row(self, p: ctypes.Structure) -> tuple[int, str | None]:
        """(row of the table at fault, -1 when valid; the message)."""
        msg = ctypes.c_char_p()
        row = self.lib.hyd_check_params(ctypes.byref(p), ctypes.byref(msg))
        return row, None if msg.value is None else msg.value.decode()

    def check(self, p: ctypes.Structure) -> str | None:
        return self.check_row(p)[1]

    def init(self, p: ctypes.Structure) -> np.ndarray:
        x = np.empty(NS)
        self.lib.hyd_init_states(ctypes.byref(p), x)
        return x

    def targets(self, p: ctypes.Structure, u: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
        ti, to = np.empty(4), np.empty(4)
        self.lib.hyd_valve_targets(ctypes.byref(p), np.ascontiguousarray(u, dtype=float), t, ti, to)
        return ti, to

    def next_edge(self, p: ctypes.Structure, u: np.ndarray, t: float) -> float:
        return self.lib.hyd_next_pwm_edge(ctypes.byref(p), np.ascontiguousarray(u, dtype=float), t)

    def rhs(self, p: ctypes.Structure, pm: float, ti: np.ndarray, to: np.ndarray, x: np.ndarray) -> np.ndarray:
        xd = np.empty(NS)
        self.lib.hyd_rhs(ctypes.byref(p), pm, ti, to, np.ascontiguousarray(x, dtype=float), xd)
        return xd

    def jac(self, p: ctypes.Structure, pm: float, x: np.ndarray) -> np.ndarray:
        J = np.empty(NS * NS)
        self.lib.hyd_jacobian(ctypes.byref(p), pm, np.ascontiguousarray(x, dtype=float), J)
        return J.reshape(NS, NS)

    def flows(self, p: ctypes.Structure, pm: float, x: np.ndarray) -> tuple[np.ndarray, ...]:
        qi, qo, qp = np.empty(4), np.empty(4), np.empty(2)
        self.lib.hyd_flows(ctypes.byref(p), pm, np.ascontiguousarray(x, dtype=float), qi, qo, qp)
        return qi, qo, qp

    def torque(self, p: ctypes.Structure, x: np.ndarray) -> np.ndarray:
        T = np.empty(4)
        self.lib.hyd_brake_torque(ctypes.byref(p), np.ascontiguousarray(x, dtype=float), T)
        return T


@pytest.fixture(scope="module")
def hyd(tmp_path_factory: pytest.TempPathFactory) -> Hyd:
    out = tmp_path_factory.mktemp("hyd") / "libhyd.so"
    cmd = ["gcc", "-shared", "-fPIC", "-O2", "-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror",
           str(SRC), "-o", str(out), "-lm"]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return Hyd(ctypes.CDLL(str(out)))


def test_compiles_with_project_flags(tmp_path: Path) -> None:
    cmd = ["gcc", "-std=c99", "-O2", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-fvisibility=hidden",
           "-fPIC", "-c", str(SRC), "-o", str(tmp_path / "h.o")]
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_param_table_matches_struct(hyd: Hyd) -> None:
    # Every field of the C struct is in the table (so every field is checked), same order and offsets.
    body = re.search(r"typedef struct \{(.*?)\} HydParams;", HDR.read_text(), re.S)
    assert body is not None
    names: list[str] = []
    for decl in re.findall(r"^\s*(?:double|int)\s+([^;]+);", re.sub(r"/\*.*?\*/", "", body.group(1), flags=re.S),
                           re.M):
        names += [n.strip() for n in decl.split(",")]
    assert [e.name.decode() for e in hyd.table] == names
    for e in hyd.table:
        assert getattr(hyd.Params, e.name.decode()).offset == e.offset
        assert e.unit and e.description


# ---------------------------------------------------------------------------------------------
# Independent numpy model of the same equations (written from the physics, not from the C).


class NumpyHyd:
    def __init__(self, p: ctypes.Structure) -> None:
        self.p = p
        area = lambda d: math.pi * d * d / 4.0  # noqa: E731
        k = math.sqrt(2.0 / p.rho)
        self.Kin = np.array([p.Cd_in * area(p.d_in_f) * k, p.Cd_in * area(p.d_in_r) * k])
        self.Kout = np.array([p.Cd_out * area(p.d_out_f) * k, p.Cd_out * area(p.d_out_r) * k])
        self.C0 = np.array([p.C0_f, p.C0_r])
        self.Ci = np.array([p.Cinf_f, p.Cinf_r])
        self.pc = np.array([p.p_c_f, p.p_c_r])

    @staticmethod
    def smax(a: np.ndarray | float, e: float) -> np.ndarray | float:
        return 0.5 * (a + np.hypot(a, e))

    def q(self, dp: np.ndarray | float) -> np.ndarray | float:
        # turbulent sqrt law, blended to laminar (linear) below dp_lam
        return dp / (dp * dp + self.p.dp_lam**2) ** 0.25

    def circuit(self, pm: float) -> np.ndarray:
        p = self.p
        pm = max(pm, 0.0)
        knee = self.smax(pm - p.p_prop_knee, p.dp_prop_smooth) - self.smax(-p.p_prop_knee, p.dp_prop_smooth)
        return np.array([p.ratio_f * pm, p.ratio_r * (pm - (1 - p.prop_slope) * knee)])

    def compliance(self, axle: int, pr: np.ndarray | float) -> np.ndarray | float:
        return self.Ci[axle] + self.C0[axle] / (1.0 + self.smax(pr, P_EPS) / self.pc[axle])

    def p_acc(self, V: np.ndarray | float) -> np.ndarray | float:
        p = self.p
        e = p.V_acc_eps
        stop = self.smax(V - p.V_acc_max, e) - self.smax(-p.V_acc_max, e)
        return p.p_acc_pre * V / np.hypot(V, e) + p.k_acc * V + p.k_acc_stop * stop

    def pump(self, V: np.ndarray | float) -> np.ndarray | float:
        return self.p.Q_pump_max * V / np.hypot(V, self.p.V_pump_eps)

    def rhs(self, pm: float, ti: np.ndarray, to: np.ndarray, x: np.ndarray) -> np.ndarray:
        p = self.p
        pc = self.circuit(pm)
        pa = self.p_acc(x[ix_v])
        xd = np.zeros(NS)
        for i in range(4):
            a = AXLE[i]
            pr = x[i]
            qin = self.Kin[a] * x[ix_in[i]] * self.q(pc[a] - pr)
            qout = self.Kout[a] * x[ix_out[i]] * self.q(pr - pa[a])
            xd[i] = (qin - qout) / self.compliance(a, pr)
            xd[ix_in[i]] = (ti[i] - x[ix_in[i]]) / p.tau_in
            xd[ix_out[i]] = (to[i] - x[ix_out[i]]) / p.tau_out
            xd[ix_v[a]] += qout
        xd[ix_v] -= self.pump(x[ix_v])
        return xd


def random_states(rng: np.random.Generator, n: int, vmax: float) -> list[np.ndarray]:
    out = []
    for k in range(n):
        x = np.empty(NS)
        x[ix_p] = rng.uniform(0, 200 * BAR, 4)
        if k % 4 == 1:  # near zero, including small negative solver excursions
            x[ix_p] = rng.uniform(-2e3, 2e4, 4)
        x[ix_in] = rng.uniform(0, 1, 4)
        x[ix_out] = rng.uniform(0, 1, 4)
        x[ix_v] = rng.uniform(0, 1.3 * vmax, 2)
        if k % 4 == 2:
            x[ix_v] = rng.uniform(-1e-8, 5e-8, 2)
        out.append(x)
    return out


def test_rhs_matches_numpy(hyd: Hyd) -> None:
    rng = np.random.default_rng(1)
    for variant in range(3):
        p = hyd.defaults()
        if variant == 1:  # proportioning and balance active, different valve sizes
            p.prop_slope, p.ratio_r, p.ratio_f, p.d_out_r = 0.3, 0.9, 1.1, 0.9e-3
        if variant == 2:
            p.dp_lam, p.p_acc_pre, p.Cinf_f = 3e5, 0.0, 0.0
        model = NumpyHyd(p)
        for x in random_states(rng, 40, p.V_acc_max):
            pm = float(rng.choice([0.0, rng.uniform(0, 200 * BAR)]))
            ti, to = rng.uniform(0, 1, 4), rng.uniform(0, 1, 4)
            ref = model.rhs(pm, ti, to, x)
            got = hyd.rhs(p, pm, ti, to, x)
            scale = np.abs(ref) + 1e-12 * np.array([1e9] * 4 + [1] * 8 + [1e-6] * 2)
            assert np.all(np.abs(got - ref) <= 1e-10 * scale), (variant, x, got, ref)


def test_jacobian_matches_finite_differences(hyd: Hyd) -> None:
    p = hyd.defaults()
    p.prop_slope = 0.5
    rng = np.random.default_rng(2)
    nom = np.array([1e7] * 4 + [1.0] * 8 + [p.V_acc_max] * 2)
    ti, to = rng.uniform(0, 1, 4), rng.uniform(0, 1, 4)
    for x in random_states(rng, 24, p.V_acc_max):
        pm = rng.uniform(0, 150 * BAR)
        J = hyd.jac(p, pm, x)
        Jfd = np.empty((NS, NS))
        for j in range(NS):
            h = 1e-6 * max(abs(x[j]), 1e-3 * nom[j])
            xp, xm = x.copy(), x.copy()
            xp[j] += h
            xm[j] -= h
            Jfd[:, j] = (hyd.rhs(p, pm, ti, to, xp) - hyd.rhs(p, pm, ti, to, xm)) / (2 * h)
        # compare in state-nominal scaled units, relative to the largest entry of each row
        Js, Jfds = J * nom / nom[:, None], Jfd * nom / nom[:, None]
        rowmax = np.max(np.abs(Jfds), axis=1, keepdims=True) + 1e-30
        assert np.all(np.abs(Js - Jfds) <= 1e-5 * rowmax + 1e-7 * np.abs(Jfds)), x


def test_brake_torque_per_bar(hyd: Hyd) -> None:
    p = hyd.defaults()
    g_f = p.A_piston_f * 2 * p.mu_pad_f * p.r_eff_f * BAR
    g_r = p.A_piston_r * 2 * p.mu_pad_r * p.r_eff_r * BAR
    assert abs(g_f - 5.3) < 0.05 and abs(g_r - 3.2) < 0.05
    x = hyd.init(p)
    x[ix_p] = [10 * BAR, 37.5 * BAR, 80 * BAR, 0.0]
    T = hyd.torque(p, x)
    assert np.allclose(T, [10 * g_f, 37.5 * g_f, 80 * g_r, 0.0], rtol=1e-13, atol=0)
    assert hyd.lib.hyd_brake_gain(ctypes.byref(p), 0) * BAR == pytest.approx(g_f, rel=1e-14)
    assert hyd.lib.hyd_brake_gain(ctypes.byref(p), 3) * BAR == pytest.approx(g_r, rel=1e-14)
    x[3] = -50.0  # a solver excursion never gives negative clamping capacity
    assert hyd.torque(p, x)[3] == 0.0
    assert hyd.lib.hyd_caliper_pressure(x, 2) == 80 * BAR


def test_init_and_nominal(hyd: Hyd) -> None:
    p = hyd.defaults()
    x = hyd.init(p)
    assert np.array_equal(x, np.array([0.0] * 4 + [1.0] * 4 + [0.0] * 6))
    nom = np.empty(NS)
    hyd.lib.hyd_state_nominal(ctypes.byref(p), nom)
    assert np.all(nom > 0) and nom[0] == pytest.approx(1e7) and nom[12] == p.V_acc_max
    # at rest with no pedal everything is an equilibrium
    ti, to = hyd.targets(p, np.ones(4), 0.0)
    assert np.array_equal(hyd.rhs(p, 0.0, ti, to, x), np.zeros(NS))


def test_positivity_is_invariant(hyd: Hyd) -> None:
    # On the boundaries p = 0 and V = 0 the vector field points inwards for any valve state,
    # master pressure and accumulator content, so exact solutions never go negative.
    p = hyd.defaults()
    rng = np.random.default_rng(3)
    for x in random_states(rng, 60, p.V_acc_max):
        x[ix_v] = np.abs(x[ix_v])
        x[ix_p] = np.abs(x[ix_p])
        pm = float(rng.choice([0.0, rng.uniform(0, 200 * BAR)]))
        ti, to = rng.uniform(0, 1, 4), rng.uniform(0, 1, 4)
        k = rng.integers(0, 4)
        x[k] = 0.0
        c = rng.integers(0, 2)
        x[ix_v[c]] = 0.0
        xd = hyd.rhs(p, pm, ti, to, x)
        assert xd[k] >= 0.0 and xd[ix_v[c]] >= 0.0


# ---------------------------------------------------------------------------------------------
# Dynamics


def integrate(hyd: Hyd, p: ctypes.Structure, pm: float, u: np.ndarray, x0: np.ndarray, t_end: float,
              rtol: float = 1e-8, t0: float = 0.0, dense: bool = True) -> object:
    ti, to = hyd.targets(p, u, 0.0)
    f: Callable[[float, np.ndarray], np.ndarray] = lambda t, x: hyd.rhs(p, pm, ti, to, x)  # noqa: E731
    jac = lambda t, x: hyd.jac(p, pm, x)  # noqa: E731
    atol = np.array([1.0] * 4 + [1e-9] * 8 + [1e-14] * 2)
    sol = solve_ivp(f, (t0, t0 + t_end), x0, method="BDF", jac=jac, rtol=rtol, atol=atol, dense_output=dense)
    assert sol.success, sol.message
    return sol


def crossing(sol: object, idx: int, level: float, t_end: float, rising: bool = True) -> float:
    t = np.linspace(sol.t[0], sol.t[-1], 200001)  # type: ignore[attr-defined]
    y = sol.sol(t)[idx]  # type: ignore[attr-defined]
    k = np.argmax(y >= level) if rising else np.argmax(y <= level)
    assert (y[k] >= level) if rising else (y[k] <= level)
    # linear interpolation between samples
    return float(np.interp(level, [y[k - 1], y[k]], [t[k - 1], t[k]]) if rising
                 else np.interp(-level, [-y[k - 1], -y[k]], [t[k - 1], t[k]]))


PM = 100 * BAR
APPLY, HOLD, DUMP = np.ones(4), np.zeros(4), -np.ones(4)


def test_step_rise_time(hyd: Hyd) -> None:
    p = hyd.defaults()
    m = NumpyHyd(p)
    sol = integrate(hyd, p, PM, APPLY, hyd.init(p), 0.15)
    for i in range(4):
        a = AXLE[i]
        t63 = crossing(sol, i, 0.632 * PM, 0.15)
        t90 = crossing(sol, i, 0.9 * PM, 0.15)
        # (1) Exact for this model with the inlet fully open from t = 0: separate variables,
        #     t = int C(p) dp / Q(pm - p). Only the solver error remains: 0.5 %.
        t63_q = quad(lambda pr, a=a: m.compliance(a, pr) / (m.Kin[a] * m.q(PM - pr)), 0, 0.632 * PM,
                     limit=200)[0]
        assert t63 == pytest.approx(t63_q, rel=5e-3)
        # (2) Linearised estimate: orifice secant conductance G = K sqrt(pm) / pm and the secant
        #     compliance C = V(0.632 pm) / (0.632 pm) give tau = C / G. For a sqrt law into a
        #     constant compliance the 63 % time is exactly 2 (1 - sqrt(0.368)) tau = 0.787 tau;
        #     the compliance here stiffens by about 2.5x over the rise, which the secant value
        #     averages over volume rather than over time (the rise lingers where C is small),
        #     so the estimate runs long; allow 10 %.
        V63 = quad(lambda pr, a=a: m.compliance(a, pr), 0, 0.632 * PM)[0]
        tau = (V63 / (0.632 * PM)) / (m.Kin[a] / math.sqrt(PM))
        assert t63 == pytest.approx(2 * (1 - math.sqrt(0.368)) * tau, rel=0.10)
        # the required 10-30 ms hydraulic lag, 90 % in 15-25 ms
        assert 15e-3 <= t90 <= 25e-3, t90
        print(f"wheel {i}: t63 {t63 * 1e3:.2f} ms (quadrature {t63_q * 1e3:.2f}, linearised "
              f"{0.787 * tau * 1e3:.2f}), t90 {t90 * 1e3:.2f} ms")
    # settles at the master pressure, no overshoot
    assert np.all(sol.y[ix_p] <= PM * (1 + 1e-6))  # type: ignore[attr-defined]
    assert np.allclose(sol.y[ix_p, -1], PM, rtol=1e-4)  # type: ignore[attr-defined]


def steady(hyd: Hyd, p: ctypes.Structure, pm: float = PM) -> np.ndarray:
    return integrate(hyd, p, pm, APPLY, hyd.init(p), 0.3, dense=False).y[:, -1]  # type: ignore[attr-defined]


def test_brake_balance_and_proportioning(hyd: Hyd) -> None:
    p = hyd.defaults()
    p.ratio_f, p.p_prop_knee, p.prop_slope = 1.1, 30 * BAR, 0.3
    pc = np.empty(2)
    hyd.lib.hyd_circuit_pressures(ctypes.byref(p), PM, pc)
    # hand: front 1.1 * 100 bar; rear 30 bar + 0.3 * (100 - 30) bar = 51 bar, the knee rounding
    # (width 2 bar) shifts this by (1 - 0.3) * (2^2 / (4 * 70) + 2^2 / (4 * 30)) bar = 0.033 bar
    assert pc[0] == pytest.approx(110 * BAR, rel=1e-12)
    assert pc[1] == pytest.approx(51 * BAR, abs=0.04 * BAR)
    # below the knee the rounding's tail is at most (1 - 0.3) * 2^2 / (4 * 20) bar = 0.035 bar at 10 bar
    for pm, ref in [(0.0, 0.0), (-5 * BAR, 0.0), (float("nan"), 0.0), (10 * BAR, 10 * BAR)]:
        hyd.lib.hyd_circuit_pressures(ctypes.byref(p), pm, pc)
        assert pc[1] == pytest.approx(ref, abs=0.035 * BAR) and pc[1] >= 0.0 and pc[1] <= ref
    x = integrate(hyd, p, PM, APPLY, hyd.init(p), 0.3, dense=False).y[:, -1]  # type: ignore[attr-defined]
    hyd.lib.hyd_circuit_pressures(ctypes.byref(p), PM, pc)
    assert np.allclose(x[ix_p], pc[AXLE], rtol=1e-4)


def test_hold_keeps_pressure(hyd: Hyd) -> None:
    p = hyd.defaults()
    m = NumpyHyd(p)
    x0 = steady(hyd, p)
    # driver drops to 30 bar while the modulator holds
    pm = 30 * BAR
    sol = integrate(hyd, p, pm, HOLD, x0, 0.55, rtol=1e-10)
    t = np.linspace(0.05, 0.55, 501)
    y = sol.sol(t)[ix_p]  # type: ignore[attr-defined]
    assert np.all(np.abs(y - y[:, :1]) <= 1e-6 * y[:, :1])
    assert np.all(sol.sol(0.05)[ix_in] < 1e-6)  # type: ignore[attr-defined]
    # Fluid escapes only while the inlet closes, x = exp(-t / tau_in). Separating variables,
    # int_{p_hold}^{p0} C(p) / (K q(p - pm)) dp = int_0^inf x dt = tau_in fixes the held pressure.
    for i in range(4):
        a = AXLE[i]
        def lhs(ph: float, a: int = a, p0: float = x0[i]) -> float:
            return quad(lambda pr: m.compliance(a, pr) / (m.Kin[a] * m.q(pr - pm)), ph, p0, limit=200)[0] - p.tau_in

        p_hold = brentq(lhs, pm + 1.0, x0[i] - 1.0, xtol=1.0)
        assert y[i, 0] == pytest.approx(p_hold, rel=1e-3)
        assert y[i, 0] > 70 * BAR  # held, not following the master
        print(f"wheel {i}: held {y[i, 0] / BAR:.2f} bar (hand {p_hold / BAR:.2f}) after a 100 -> 30 bar master drop")


def test_dump_and_reapply(hyd: Hyd) -> None:
    p = hyd.defaults()
    m = NumpyHyd(p)
    x0 = steady(hyd, p)
    sol = integrate(hyd, p, PM, DUMP, x0, 1.0)
    y, t = sol.y, sol.t  # type: ignore[attr-defined]
    pr, V = y[ix_p], y[ix_v]
    assert np.all(pr >= -1.0)  # never below zero beyond the solver's absolute tolerance (1 Pa)
    assert np.all(V >= -1e-14)
    # monotone (to the solver's absolute tolerance), although the inlet takes a few ms to close
    assert np.all(np.diff(pr, axis=1) <= 1.0)
    late = t > 0.012
    # always above the accumulator it drains into, approaching it
    pa = m.p_acc(V)
    assert np.all(pr[:, late] >= pa[AXLE][:, late] - 1.0)
    t10 = [crossing(sol, i, 10 * BAR, 1.0, rising=False) for i in range(4)]
    t5 = [crossing(sol, i, 5 * BAR, 1.0, rising=False) for i in range(4)]
    assert max(t10) < 0.04 and max(t5) < 0.06, (t10, t5)
    print("dump 100 -> 10 bar [ms]:", np.round(np.array(t10) * 1e3, 1), "-> 5 bar:", np.round(np.array(t5) * 1e3, 1))
    # after 50 ms the caliper is within 0.2 bar of its accumulator; the pump then empties it
    k50 = np.searchsorted(t, 0.05)
    assert np.all(pr[:, k50] - pa[AXLE, k50] < 0.2 * BAR)
    assert np.max(V) > 0.5e-6 and np.all(V[:, -1] < 1e-9)
    assert np.all(pr[:, -1] < 0.05 * BAR)
    # re-apply refills to the master pressure
    sol2 = integrate(hyd, p, PM, APPLY, y[:, -1], 0.15)
    assert np.allclose(sol2.y[ix_p, -1], PM, rtol=1e-3)  # type: ignore[attr-defined]
    t90 = [crossing(sol2, i, 0.9 * PM, 0.15) for i in range(4)]
    assert max(t90) < 0.035  # valve lag plus the rise from empty


def test_volume_conservation(hyd: Hyd) -> None:
    """Dump with partial duty and the pump running: caliper volume lost (from the compliance
    law) = volume through the outlets = accumulator gain + pumped volume."""
    p = hyd.defaults()
    m = NumpyHyd(p)
    x0 = steady(hyd, p)
    u = np.array([-1.0, -0.6, -0.8, -0.3])
    ti, to = hyd.targets(p, u, 0.0)

    def f(t: float, z: np.ndarray) -> np.ndarray:
        x = z[:NS]
        qi, qo, _ = hyd.flows(p, PM, x)
        return np.concatenate([hyd.rhs(p, PM, ti, to, x), qi, qo, m.pump(x[ix_v])])

    z0 = np.concatenate([x0, np.zeros(10)])
    atol = np.array([1.0] * 4 + [1e-9] * 8 + [1e-15] * 12)
    sol = solve_ivp(f, (0, 0.3), z0, method="BDF", rtol=1e-10, atol=atol)
    assert sol.success
    z = sol.y[:, -1]
    vin, vout, vpump = z[NS:NS + 4], z[NS + 4:NS + 8], z[NS + 8:NS + 10]
    for i in range(4):
        a = AXLE[i]
        dV_cal = quad(lambda pr, a=a: m.compliance(a, pr), z[i], x0[i], limit=200)[0]
        assert dV_cal == pytest.approx(vout[i] - vin[i], rel=1e-6)
        assert vout[i] > 0.2e-6
    for c in range(2):
        dV_acc = z[ix_v[c]] - x0[ix_v[c]]
        assert vout[2 * c] + vout[2 * c + 1] == pytest.approx(dV_acc + vpump[c], rel=1e-7)
        assert vpump[c] > 0.1e-6


# ---------------------------------------------------------------------------------------------
# PWM


def test_valve_targets_averaged(hyd: Hyd) -> None:
    p = hyd.defaults()
    u = np.array([1.0, 0.3, -0.7, 0.0])
    ti, to = hyd.targets(p, u, 0.123)
    assert np.array_equal(ti, [1.0, 0.3, 0.0, 0.0]) and np.array_equal(to, [0.0, 0.0, 0.7, 0.0])
    ti, to = hyd.targets(p, np.array([2.0, -5.0, float("nan"), -0.0]), 0.0)
    assert np.array_equal(ti, [1.0, 0.0, 1.0, 0.0]) and np.array_equal(to, [0.0, 1.0, 0.0, 0.0])
    assert math.isinf(hyd.next_edge(p, u, 0.1))


def test_pwm_edges(hyd: Hyd) -> None:
    p = hyd.defaults()
    p.pwm_mode, p.f_pwm = 1, 200.0
    T = 1 / 200.0
    u = np.array([0.5, -0.25, 1.0, 0.0])
    # hand list of edges in the first two periods: k T, k T + 0.25 T, k T + 0.5 T
    expect = [0.25 * T, 0.5 * T, T, 1.25 * T, 1.5 * T, 2 * T]
    t, got = 0.0, []
    for _ in expect:
        t = hyd.next_edge(p, u, t)
        got.append(t)
    assert np.allclose(got, expect, rtol=0, atol=1e-12)
    ti, to = hyd.targets(p, u, 0.1 * T)
    assert np.array_equal(ti, [1, 0, 1, 0]) and np.array_equal(to, [0, 1, 0, 0])
    ti, to = hyd.targets(p, u, 0.25 * T)  # exactly at the outlet's falling edge: after it
    assert np.array_equal(to, [0, 0, 0, 0]) and ti[0] == 1
    ti, to = hyd.targets(p, u, 0.7 * T)
    assert np.array_equal(ti, [0, 0, 1, 0]) and np.array_equal(to, [0, 0, 0, 0])
    ti, _ = hyd.targets(p, u, 3 * T)  # new period at a large time: on again
    assert ti[0] == 1
    for tt in [0.0, 0.4 * T, 10.0, 10.0 + 0.5 * T]:  # strictly after t, even at an edge
        assert hyd.next_edge(p, u, tt) > tt
    assert math.isinf(hyd.next_edge(p, np.array([1.0, -1.0, 0.0, 1.0]), 0.3))


def run_pwm(hyd: Hyd, p: ctypes.Structure, u: np.ndarray, x0: np.ndarray, t_end: float,
            grid: np.ndarray) -> np.ndarray:
    """PWM-edge mode: integrate segment by segment, targets fixed per segment."""
    out = np.empty((NS, grid.size))
    t, x = 0.0, x0.copy()
    while t < t_end - 1e-12:
        t1 = min(hyd.next_edge(p, u, t), t_end)
        ti, to = hyd.targets(p, u, 0.5 * (t + t1))
        sol = solve_ivp(lambda _t, y, ti=ti, to=to: hyd.rhs(p, PM, ti, to, y), (t, t1), x, method="BDF",
                        jac=lambda _t, y: hyd.jac(p, PM, y), rtol=1e-8,
                        atol=np.array([1.0] * 4 + [1e-9] * 8 + [1e-14] * 2), dense_output=True)
        assert sol.success
        sel = (grid >= t) & (grid <= t1)
        out[:, sel] = sol.sol(grid[sel])
        t, x = t1, sol.y[:, -1]
    return out


def test_pwm_averaged_vs_edges(hyd: Hyd) -> None:
    pa = hyd.defaults()
    pe = hyd.defaults()
    pe.pwm_mode = 1
    T = 1 / pe.f_pwm
    n = 16
    grid = np.linspace(0, n * T, n * 200 + 1)
    cases = [(np.full(4, 0.5), hyd.init(pa)), (np.full(4, -0.5), steady(hyd, pa))]
    for u, x0 in cases:
        ya = integrate(hyd, pa, PM, u, x0, n * T).sol(grid)  # type: ignore[attr-defined]
        ye = run_pwm(hyd, pe, u, x0, n * T, grid)
        # period means of the edge run against the averaged run over the same period
        ma = ya[ix_p, :-1].reshape(4, n, 200).mean(axis=2)
        me = ye[ix_p, :-1].reshape(4, n, 200).mean(axis=2)
        err = np.max(np.abs(me - ma)) / BAR
        ripple = np.max(np.ptp(ye[ix_p, :-1].reshape(4, n, 200), axis=2)) / BAR
        span = np.ptp(ma) / BAR
        iv = ix_in if u[0] > 0 else ix_out
        # valve openings: a PWM square wave through the linear lag has the duty as its mean
        mx = ye[iv, :-1].reshape(4, n, 200)[:, 4:, :].mean()
        print(f"u {u[0]:+.1f}: max period-mean pressure difference {err:.2f} bar over a {span:.1f} bar "
              f"change, in-period ripple {ripple:.2f} bar, mean opening {mx:.3f}")
        assert mx == pytest.approx(0.5, abs=0.02)
        # The two differ by the flow's nonlinearity over the in-period pressure ripple and by the
        # valve lag phase; both are first order in the ripple, so bound by it, and by 5 % of span.
        assert err < ripple and err < 0.05 * span
        # half duty really modulates: the edge run's valve swings
        assert np.ptp(ye[iv][:, grid > 4 * T]) > 0.3


# ---------------------------------------------------------------------------------------------
# Parameter checks


def test_check_params_row(hyd: Hyd) -> None:
    """The check names the offending row by its index (the FMU builds its message from the table)."""
    assert hyd.check_row(hyd.defaults()) == (-1, None)
    for i, e in enumerate(hyd.table):
        q = hyd.defaults()
        setattr(q, e.name.decode(), -1 if e.is_int else float("nan"))
        assert hyd.check_row(q) == (i, e.message.decode()), e.name


def test_check_params(hyd: Hyd) -> None:
    p = hyd.defaults()
    assert hyd.check(p) is None
    for e in hyd.table:
        name = e.name.decode()
        q = hyd.defaults()
        if e.is_int:
            for bad in (-1, 2):
                setattr(q, name, bad)
                msg = hyd.check(q)
                assert msg is not None and name in msg
            continue
        for bad in (float("nan"), float("inf"), -1.0, e.max * 10 + 1):
            setattr(q, name, bad)
            msg = hyd.check(q)
            assert msg is not None and msg.startswith(name + " must be a finite number in "), (name, bad, msg)
        # every lower bound is closed (declared bounds are accepted: tests/test_declared_bounds.py)
        assert not e.min_open, name
        setattr(q, name, e.min)
        assert hyd.check(q) is None, (name, e.min, hyd.check(q))
        # the bounds quoted in the message are the ones enforced
        setattr(q, name, e.max)
        assert hyd.check(q) in (None, "V_acc_eps must be smaller than V_acc_max")
    q = hyd.defaults()
    q.V_acc_eps = q.V_acc_max
    assert "V_acc_eps" in (hyd.check(q) or "")
    q.V_acc_eps = q.V_acc_max = 1e-6  # both in range: the relation between two rows, no single row
    assert hyd.check_row(q) == (len(hyd.table), "V_acc_eps must be smaller than V_acc_max")
    q = hyd.defaults()
    q.tau_in = -0.003
    assert hyd.check(q) == "tau_in must be a finite number in [1e-5, 0.1] s"
    q = hyd.defaults()
    q.mu_pad_r = float("nan")
    assert hyd.check(q) == "mu_pad_r must be a finite number in [0.0, 2.0] 1"
