"""ctypes access to the ABS controller core (src/controller_c) for the controller tests.

The core is compiled on its own (no FMI layer) into a temporary shared library,
once per test session. The tests in this file check the parameter table and
the cross-checks of the core itself.
"""

from __future__ import annotations

import ctypes
import functools
import re
import subprocess
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SRC = ROOT / "src" / "controller_c"
CORE_SOURCES = ["abs_core.c", "abs_estimator.c", "abs_fuzzy.c", "abs_peak.c", "abs_slipctl.c"]
# the parameter error messages (PC side: the FMU, tests; the ECU build reports codes)
MSG_SOURCES = ["abs_param_msg.c"]
CFLAGS = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-Wdouble-promotion", "-Wfloat-conversion",
          "-fPIC"]

D4 = ctypes.c_double * 4
I4 = ctypes.c_int * 4


class Inputs(ctypes.Structure):
    _fields_ = [("omega", D4), ("a_x", ctypes.c_double), ("p", D4), ("p_master", ctypes.c_double),
                ("yaw_rate", ctypes.c_double), ("a_y", ctypes.c_double), ("steer", ctypes.c_double)]


class Outputs(ctypes.Structure):
    _fields_ = [
        ("u_valve", D4),
        ("v_ref", ctypes.c_double),
        ("slip", D4),
        ("p_ref", D4),
        ("active", I4),
        ("a_wheel", D4),
        ("ax_bias", ctypes.c_double),
        ("phase", I4),
        ("anchor_wheel", ctypes.c_int),
        ("gma_dp", ctypes.c_double),
        ("v_y", ctypes.c_double),
        ("stab_ds", ctypes.c_double),
        ("s_tgt", D4),
        ("mu_hat", ctypes.c_double),
        ("fault", ctypes.c_int),
    ]


class InnerState(ctypes.Structure):
    _fields_ = [("e_prev", ctypes.c_double), ("d_filt", ctypes.c_double), ("fresh", ctypes.c_int)]


@functools.lru_cache(maxsize=1)
def core_lib() -> ctypes.CDLL:
    """Compile the core alone (plus the size shim) with the project's warning flags."""
    out = Path(tempfile.mkdtemp(prefix="abs_core_")) / "libabscore.so"
    srcs = [str(SRC / f) for f in CORE_SOURCES + MSG_SOURCES] + [str(ROOT / "tests" / "c" / "abs_shim.c")]
    subprocess.run(["gcc", *CFLAGS, "-shared", f"-I{SRC}", *srcs, "-o", str(out), "-lm"], check=True)
    lib = ctypes.CDLL(str(out))
    vp, dbl = ctypes.c_void_p, ctypes.c_double
    lib.abs_shim_sizeof.restype = ctypes.c_size_t
    lib.abs_shim_sizeof.argtypes = [ctypes.c_int]
    lib.abs_default_params.argtypes = [vp]
    lib.abs_check_params.argtypes = [vp, ctypes.c_char_p, ctypes.c_size_t]
    lib.abs_param_set.argtypes = [vp, ctypes.c_char_p, dbl]
    lib.abs_param_get.argtypes = [vp, ctypes.c_char_p, ctypes.POINTER(dbl)]
    lib.abs_init.argtypes = [vp, vp, vp, vp]
    lib.abs_step.argtypes = [vp, vp, vp, vp]
    lib.abs_memberships.argtypes = [ctypes.POINTER(dbl), dbl, ctypes.POINTER(dbl)]
    lib.abs_tsk.argtypes = [vp, dbl, dbl]
    lib.abs_tsk.restype = dbl
    lib.abs_inner_step.argtypes = [vp, vp, dbl, dbl, dbl]
    lib.abs_inner_step.restype = dbl
    for which, struct in ((2, Inputs), (3, Outputs), (4, InnerState)):
        assert lib.abs_shim_sizeof(which) == ctypes.sizeof(struct), f"ctypes mirror of struct {which} is stale"
    return lib


class Core:
    """One controller instance: parameters, state, inputs, outputs."""

    def __init__(self, **params: float) -> None:
        self.lib = core_lib()
        self.params = ctypes.create_string_buffer(self.lib.abs_shim_sizeof(0))
        self.state = ctypes.create_string_buffer(self.lib.abs_shim_sizeof(1))
        self.inp = Inputs()
        self.out = Outputs()
        self.lib.abs_default_params(self.params)
        for name, value in params.items():
            self.set(name, value)
        msg = self.check()
        if msg:
            raise ValueError(msg)

    def set(self, name: str, value: float) -> None:
        rc = self.lib.abs_param_set(self.params, name.encode(), float(value))
        if rc != 0:
            raise ValueError(f"abs_param_set({name}, {value}) returned {rc}")

    def get(self, name: str) -> float:
        v = ctypes.c_double()
        if self.lib.abs_param_get(self.params, name.encode(), ctypes.byref(v)) != 0:
            raise KeyError(name)
        return v.value

    def check(self) -> str:
        buf = ctypes.create_string_buffer(512)
        rc = self.lib.abs_check_params(self.params, buf, len(buf))
        return buf.value.decode() if rc else ""

    def set_inputs(self, omega: list[float], a_x: float, p: list[float], p_master: float) -> None:
        self.inp.omega[:] = omega
        self.inp.a_x = a_x
        self.inp.p[:] = p
        self.inp.p_master = p_master

    def init(self) -> Outputs:
        self.lib.abs_init(self.params, self.state, ctypes.byref(self.inp), ctypes.byref(self.out))
        return self.out

    def step(self) -> Outputs:
        self.lib.abs_step(self.params, self.state, ctypes.byref(self.inp), ctypes.byref(self.out))
        return self.out

    def tsk(self, e: float, de: float) -> float:
        return self.lib.abs_tsk(self.params, e, de)

    def memberships(self, centres: list[float], x: float) -> list[float]:
        c = (ctypes.c_double * 5)(*centres)
        mu = (ctypes.c_double * 5)()
        self.lib.abs_memberships(c, x, mu)
        return list(mu)

    def inner_step(self, st: InnerState, p_ref: float, p_meas: float, p_master: float) -> float:
        return self.lib.abs_inner_step(self.params, ctypes.byref(st), p_ref, p_meas, p_master)


TERMS = ["NB", "NS", "ZE", "PS", "PB"]


def param_names() -> list[str]:
    """Parameter names parsed from the X-macro list (the same list model.c expands)."""
    text = (SRC / "abs_params.h").read_text()
    names = [n for n in re.findall(r'X[RIB]\("([A-Za-z0-9_]+)"', text) if not n.endswith("_")]
    for c in ("r", "p", "q"):
        names += [f"tsk_{c}_{a}_{b}" for a in TERMS for b in TERMS]
    return names


def test_defaults_valid_and_every_name_reachable() -> None:
    core = Core()
    assert core.check() == ""
    names = param_names()
    assert len(names) == len(set(names))
    for name in names:
        core.get(name)  # raises KeyError when a row is missing
    assert core.get("algorithm") == 1 and core.get("abs_enabled") == 1
    assert core.get("Ts") == 0.001 and core.get("r_wheel") == pytest.approx(0.229)
    assert core.get("slip_target") == 0.12 and core.get("v_min") == 2.0
    # default rule table: saturated diagonal, r_ij = clip(L_i + L_j)
    levels = [-1.0, -0.5, 0.0, 0.5, 1.0]
    for i, a in enumerate(TERMS):
        for j, b in enumerate(TERMS):
            assert core.get(f"tsk_r_{a}_{b}") == max(-1.0, min(1.0, levels[i] + levels[j]))


@pytest.mark.parametrize(
    ("name", "value"),
    [("slip_target", 0.9), ("Ts", 0.0), ("algorithm", 5), ("algorithm", 2.5), ("est_fc", float("nan"))],
)
def test_set_rejects_out_of_range(name: str, value: float) -> None:
    core = Core()
    assert core.lib.abs_param_set(core.params, name.encode(), value) == -2
    assert core.lib.abs_param_set(core.params, b"no_such_parameter", 1.0) == -1


@pytest.mark.parametrize(
    ("params", "words"),
    [
        # each value inside its declared range (abs_params.h), the pair inconsistent
        ({"fz_e_NB": -0.55, "fz_e_NS": -0.9}, ["fz_e_NS", "fz_e_NB", "increase"]),
        ({"fz_de_ZE": 0.45, "fz_de_PS": 0.05}, ["fz_de_PS", "fz_de_ZE"]),
        ({"act_p_on": 3e5, "act_p_off": 4e5}, ["act_p_off", "act_p_on"]),
        ({"thr_acc": 30.0, "thr_acc_high": 10.0}, ["thr_acc", "thr_acc_high"]),
        ({"slip_target": 0.05, "thr_slip_offset": -0.1}, ["thr_slip_offset"]),
    ],
)
def test_cross_checks_name_the_variable(params: dict[str, float], words: list[str]) -> None:
    core = Core()
    for k, v in params.items():
        core.set(k, v)
    msg = core.check()
    for w in words:
        assert w in msg, msg
