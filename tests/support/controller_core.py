"""ctypes access to the ABS controller core (src/controller_c) for the controller tests.

The core is compiled on its own (no FMI layer) into a temporary shared library,
once per test session (its parameter table is tested in
tests/c_units/test_controller_params.py).
"""

from __future__ import annotations

import ctypes
import functools
import tempfile
from pathlib import Path

from fmu_build import ROOT, compile_c, make_flags

SRC = ROOT / "src" / "controller_c"
CORE_SOURCES = ["abs_core.c", "abs_estimator.c", "abs_fuzzy.c", "abs_peak.c", "abs_slipctl.c"]
# the parameter error messages (PC side: the FMU, tests; the ECU build reports codes)
MSG_SOURCES = ["abs_param_msg.c"]
# the core's own warnings on top of the project's (mk/cflags.mk: no silent float/double mixing)
CORE_FLAGS = list(make_flags("CFLAGS_AbsController"))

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
    compile_c([*(SRC / f for f in CORE_SOURCES + MSG_SOURCES), ROOT / "tests" / "c" / "abs_shim.c"], out,
              kind="shared", include=[SRC], flags=CORE_FLAGS)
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
