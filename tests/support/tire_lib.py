"""ctypes binding of the plant's tyre models (src/plant_c/tire*.c) compiled alone,
for tests/c_units/test_tire.py and tests/co_sim/test_tire_data.py."""

from __future__ import annotations

import ctypes as ct
import re
from pathlib import Path

from fmu_build import ROOT, compile_c

SRC = ROOT / "src" / "plant_c"
RES = SRC / "resources"
R25B = RES / "Hoosier_18x7.5-10_R25B.tir"
LC0 = RES / "Hoosier_6.0-18.0-10_LC0.tir"
TIRE_MF, TIRE_BURCKHARDT = 1, 2
TIRE_SOURCES = sorted(SRC.glob("tire*.c"))  # the models, the NN, the fitted-file and .tir readers


def _mf_field_names() -> list[str]:
    """Field names of MfCoeffs in declaration order, read from tire.h (all doubles)."""
    text = (SRC / "tire.h").read_text()
    body = re.search(r"typedef struct \{(.*?)\} MfCoeffs;", text, re.S)
    assert body, "MfCoeffs not found in tire.h"
    code = re.sub(r"/\*.*?\*/", "", body.group(1), flags=re.S)
    names: list[str] = []
    for decl in code.split(";"):
        decl = decl.strip()
        if not decl:
            continue
        assert decl.startswith("double "), decl
        names += [n.strip() for n in decl[len("double ") :].split(",")]
    return names


MF_FIELDS = _mf_field_names()


class MfCoeffs(ct.Structure):
    _fields_ = [(n, ct.c_double) for n in MF_FIELDS]


NN_MAXW, NN_MAXL, NN_PEAK_N = 16, 4, 65  # TIRE_NN_MAXW, TIRE_NN_MAXL, TIRE_NN_PEAK_N of tire.h


class TireNN(ct.Structure):
    _fields_ = [
        ("n_layers", ct.c_int),
        ("width", ct.c_int * (NN_MAXL + 1)),
        ("W", (ct.c_double * (NN_MAXW * NN_MAXW)) * NN_MAXL),
        ("b", (ct.c_double * NN_MAXW) * NN_MAXL),
        ("x_off", ct.c_double * 3),
        ("x_scale", ct.c_double * 3),
        ("x_lo", ct.c_double * 3),
        ("x_hi", ct.c_double * 3),
        ("y_off", ct.c_double * 2),
        ("y_scale", ct.c_double * 2),
        ("fnomin", ct.c_double),
        ("peak_dfz0", ct.c_double),
        ("peak_ddfz", ct.c_double),
        ("peak_mu", ct.c_double * NN_PEAK_N),
        ("peak_u", ct.c_double * NN_PEAK_N),
    ]


class TireModel(ct.Structure):
    _fields_ = [
        ("model", ct.c_int),
        ("mf", MfCoeffs),
        ("c1", ct.c_double),
        ("c2", ct.c_double),
        ("c3", ct.c_double),
        ("surface", ct.c_int),
        ("mu_stiffness_exp", ct.c_double),
        ("fitted", ct.c_int),
        ("c4", ct.c_double),
        ("fnomin", ct.c_double),
        ("s_max", ct.c_double),
        ("lmu", ct.c_double),
        ("nn", TireNN),
    ]


def tire_lib(so: Path) -> ct.CDLL:
    """src/plant_c/tire*.c alone as a shared library at `so`, with the project's flags."""
    L = ct.CDLL(str(compile_c(TIRE_SOURCES, so, kind="shared")))
    d, pd = ct.c_double, ct.POINTER(ct.c_double)
    L.tire_load_tir.argtypes = [ct.c_char_p, ct.POINTER(MfCoeffs), ct.c_char_p, ct.c_size_t]
    L.tire_load_tir.restype = ct.c_int
    L.tire_set_burckhardt.argtypes = [ct.POINTER(TireModel), ct.c_int]
    L.tire_set_burckhardt.restype = ct.c_int
    L.tire_set_mf.argtypes = [ct.POINTER(TireModel), ct.POINTER(MfCoeffs)]
    L.tire_set_mf.restype = None
    L.tire_mf_defaults.argtypes = [ct.POINTER(MfCoeffs)]
    L.tire_mf_defaults.restype = None
    L.tire_mf_scale_friction.argtypes = [ct.POINTER(MfCoeffs), d, d]
    L.tire_mf_scale_friction.restype = None
    L.tire_mf_remove_offsets.argtypes = [ct.POINTER(MfCoeffs)]
    L.tire_mf_remove_offsets.restype = None
    L.tire_forces.argtypes = [ct.POINTER(TireModel), d, d, d, d, pd, pd]
    L.tire_forces.restype = None
    L.tire_forces_side.argtypes = [ct.POINTER(TireModel), ct.c_int, d, d, d, d, pd, pd]
    L.tire_forces_side.restype = None
    L.tire_mu_stiffness_factor.argtypes = [ct.POINTER(TireModel), d]
    L.tire_mu_stiffness_factor.restype = d
    L.tire_peak_long.argtypes = [ct.POINTER(TireModel), d, d, pd, pd]
    L.tire_peak_long.restype = None
    L.tire_atan.argtypes = [d]
    L.tire_atan.restype = d
    L.tire_surface_name.argtypes = [ct.c_int]
    L.tire_surface_name.restype = ct.c_char_p
    L.tire_load_nn.argtypes = [ct.c_char_p, ct.POINTER(TireModel), ct.c_char_p, ct.c_size_t]
    L.tire_load_burckhardt_file.argtypes = [ct.c_char_p, ct.POINTER(TireModel), ct.c_char_p, ct.c_size_t]
    L.tire_nn_eval.argtypes = [ct.c_void_p, d, d, d, pd, pd]
    L.tire_nn_eval.restype = None
    return L


def load(lib: ct.CDLL, path: Path) -> tuple[int, MfCoeffs, str]:
    mf = MfCoeffs()
    err = ct.create_string_buffer(512)
    rc = lib.tire_load_tir(str(path).encode(), ct.byref(mf), err, len(err))
    return rc, mf, err.value.decode()


def mf_model(lib: ct.CDLL, path: Path = R25B, lmu: float | None = None, q: float = 0.0,
             offsets: bool = True) -> TireModel:
    rc, mf, err = load(lib, path)
    assert rc == 0, err
    if lmu is not None:
        lib.tire_mf_scale_friction(ct.byref(mf), lmu, lmu)
    if not offsets:
        lib.tire_mf_remove_offsets(ct.byref(mf))
    t = TireModel()
    lib.tire_set_mf(ct.byref(t), ct.byref(mf))
    t.mu_stiffness_exp = q
    return t


def forces(lib: ct.CDLL, t: TireModel, kappa: float, alpha: float, fz: float, mus: float = 1.0) -> tuple[float, float]:
    fx, fy = ct.c_double(), ct.c_double()
    lib.tire_forces(ct.byref(t), kappa, alpha, fz, mus, ct.byref(fx), ct.byref(fy))
    return fx.value, fy.value


def peak(lib: ct.CDLL, t: TireModel, fz: float, mus: float = 1.0) -> tuple[float, float]:
    mu, s = ct.c_double(), ct.c_double()
    lib.tire_peak_long(ct.byref(t), fz, mus, ct.byref(mu), ct.byref(s))
    return mu.value, s.value
