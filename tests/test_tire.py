"""Tyre force models (src/plant_c/tire.c) against an independent numpy MF 6.1 / Burckhardt implementation.

The C file is compiled into a temporary shared library and called through ctypes. The reference
equations below are written from Pacejka, Tire and Vehicle Dynamics, 3rd ed. (4.E1-4.E67, zero camber,
nominal pressure, A_mu = 1) with their own .tir reader, not from the C code.
"""

from __future__ import annotations

import ctypes as ct
import math
import re
import shutil
import subprocess
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from co_sim.tire import mf as tire_mf

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "plant_c"
RES = SRC / "resources"
R25B = RES / "Hoosier_18x7.5-10_R25B.tir"
LC0 = RES / "Hoosier_6.0-18.0-10_LC0.tir"
TIRE_MF, TIRE_BURCKHARDT = 1, 2
STRICT = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Wpedantic", "-Werror"]

BURCKHARDT = {  # /work/shared/data/README.md (Kiencke & Nielsen), surface id -> (c1, c2, c3)
    1: (1.2801, 23.99, 0.52),
    2: (0.857, 33.822, 0.347),
    3: (1.1973, 25.168, 0.5373),
    4: (1.3713, 6.4565, 0.6691),
    5: (0.4004, 33.708, 0.1204),
    6: (0.1946, 94.129, 0.0646),
    7: (0.05, 306.39, 0.0),
}


# ----------------------------------------------------------------------------- ctypes binding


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


TIRE_SOURCES = [SRC / "tire.c", SRC / "tire_nn.c", SRC / "tire_files.c"]


@pytest.fixture(scope="module")
def build(tmp_path_factory: pytest.TempPathFactory) -> Path:
    if shutil.which("gcc") is None:
        pytest.skip("gcc not found")
    return tmp_path_factory.mktemp("tire")


@pytest.fixture(scope="module")
def lib(build: Path) -> ct.CDLL:
    so = build / "libtire.so"
    subprocess.run(["gcc", "-shared", "-fPIC", "-O2", *map(str, TIRE_SOURCES), "-lm", "-o", str(so)], check=True)
    L = ct.CDLL(str(so))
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


# ----------------------------------------------------------------------------- independent reference


def read_tir(path: Path) -> dict[str, float]:
    """Numeric keys of a .tir file, read by co_sim's own reader (co_sim.tire.mf)."""
    return {k: v for k, v in tire_mf.read_tir(path).items() if isinstance(v, float)}


class RefMF:
    """MF 6.1 at zero camber, nominal pressure, no turn slip (book equation numbers in comments)."""

    def __init__(self, path: Path, lmu: float = 1.0, q: float = 0.0) -> None:
        self.p = read_tir(path)
        self.p["LMUX"] = self.p["LMUY"] = lmu
        self.q = q  # the road scale mus multiplies the slip stiffnesses Kxk, Kya by mus**q

    def g(self, k: str) -> float:
        return self.p.get(k, 1.0 if k.startswith("L") else 0.0)

    def dfz(self, fz: np.ndarray) -> np.ndarray:
        fz0 = self.g("FNOMIN") * self.g("LFZO")
        return (fz - fz0) / fz0  # 4.E2a

    def fx0(self, kappa: np.ndarray, fz: np.ndarray, mus: float = 1.0) -> np.ndarray:
        g, dfz = self.g, self.dfz(fz)
        lmux = g("LMUX") * mus
        kx = kappa + (g("PHX1") + g("PHX2") * dfz) * g("LHX")  # 4.E10, 4.E17
        cx = g("PCX1") * g("LCX")  # 4.E11
        dx = (g("PDX1") + g("PDX2") * dfz) * lmux * fz  # 4.E12-13
        ex = (g("PEX1") + g("PEX2") * dfz + g("PEX3") * dfz**2) * (1 - g("PEX4") * np.sign(kx)) * g("LEX")
        ex = np.minimum(ex, 1.0)  # 4.E14
        kxk = fz * (g("PKX1") + g("PKX2") * dfz) * np.exp(g("PKX3") * dfz) * g("LKX") * mus**self.q  # 4.E15
        bx = kxk / (cx * dx)  # 4.E16
        svx = fz * (g("PVX1") + g("PVX2") * dfz) * g("LVX") * lmux  # 4.E18
        return dx * np.sin(cx * np.arctan(bx * kx - ex * (bx * kx - np.arctan(bx * kx)))) + svx  # 4.E9

    def fy0(self, alpha: np.ndarray, fz: np.ndarray, mus: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        g, dfz = self.g, self.dfz(fz)
        fz0 = g("FNOMIN") * g("LFZO")
        lmuy = g("LMUY") * mus
        ay = np.tan(alpha) + (g("PHY1") + g("PHY2") * dfz) * g("LHY")  # 4.E20, 4.E27
        cy = g("PCY1") * g("LCY")
        muy = (g("PDY1") + g("PDY2") * dfz) * lmuy  # 4.E23
        dy = muy * fz
        sgn = np.where(ay < 0, -1.0, 1.0)
        ey = np.minimum((g("PEY1") + g("PEY2") * dfz) * (1 - g("PEY3") * sgn) * g("LEY"), 1.0)  # 4.E24
        kya = g("PKY1") * fz0 * np.sin(g("PKY4") * np.arctan(fz / (g("PKY2") * fz0))) * g("LKY") * mus**self.q  # 4.E25
        by = kya / (cy * dy)
        svy = fz * (g("PVY1") + g("PVY2") * dfz) * g("LVY") * lmuy  # 4.E29
        return dy * np.sin(cy * np.arctan(by * ay - ey * (by * ay - np.arctan(by * ay)))) + svy, muy

    def combined(self, kappa: float, alpha: float, fz: float) -> tuple[float, float]:
        g, dfz = self.g, float(self.dfz(fz))
        ta = np.tan(alpha)

        def weight(b: float, c: float, e: float, x: float) -> float:
            return float(np.cos(c * np.arctan(b * x - e * (b * x - np.arctan(b * x)))))

        bxa = g("RBX1") * np.cos(np.arctan(g("RBX2") * kappa)) * g("LXAL")  # 4.E54
        exa = min(g("REX1") + g("REX2") * dfz, 1.0)
        gxa = weight(bxa, g("RCX1"), exa, ta + g("RHX1")) / weight(bxa, g("RCX1"), exa, g("RHX1"))  # 4.E51
        fy0, muy = self.fy0(np.array(alpha), np.array(fz))
        byk = g("RBY1") * np.cos(np.arctan(g("RBY2") * (ta - g("RBY3")))) * g("LYKA")  # 4.E62
        eyk = min(g("REY1") + g("REY2") * dfz, 1.0)
        shyk = g("RHY1") + g("RHY2") * dfz
        gyk = weight(byk, g("RCY1"), eyk, kappa + shyk) / weight(byk, g("RCY1"), eyk, shyk)  # 4.E59
        dvyk = muy * fz * (g("RVY1") + g("RVY2") * dfz) * np.cos(np.arctan(g("RVY4") * ta))  # 4.E67
        svyk = dvyk * np.sin(g("RVY5") * np.arctan(g("RVY6") * kappa)) * g("LVYKA")  # 4.E66
        return gxa * float(self.fx0(np.array(kappa), np.array(fz))), float(gyk * fy0 + svyk)

    def peak(self, fz: float, mus: float = 1.0) -> tuple[float, float]:
        """Braking peak of -Fx0/Fz over kappa in [-1, 0]: dense grid, then bounded Brent."""
        k = np.linspace(-1.0, 0.0, 200001)
        f = -self.fx0(k, np.full_like(k, fz), mus) / fz
        i = int(np.argmax(f))
        lo, hi = k[max(i - 1, 0)], k[min(i + 1, len(k) - 1)]
        res = minimize_scalar(
            lambda x: float(self.fx0(np.array(x), np.array(fz), mus)) / fz,
            bounds=(lo, hi),
            method="bounded",
            options={"xatol": 1e-12},
        )
        return -float(res.fun), -float(res.x)


def burck_mu(c: tuple[float, float, float], s: np.ndarray) -> np.ndarray:
    c1, c2, c3 = c
    return c1 * (1 - np.exp(-c2 * s)) - c3 * s


# ----------------------------------------------------------------------------- tests


def test_compiles_cleanly_with_project_flags(build: Path) -> None:
    obj = build / "tire_strict.o"
    for src in TIRE_SOURCES:
        cmd = ["gcc", *STRICT, "-fvisibility=hidden", "-fPIC", "-c", str(src), "-o", str(obj)]
        r = subprocess.run(cmd, capture_output=True, text=True)
        assert r.returncode == 0 and r.stderr == "", r.stderr


def test_struct_layout_matches_header(build: Path) -> None:
    """The ctypes mirror is only valid if every offset agrees with the C compiler's."""
    prog = build / "layout.c"
    lines = ["#include <stdio.h>", "#include <stddef.h>", '#include "tire.h"', "int main(void) {"]
    lines += [f'printf("%zu\\n", offsetof(MfCoeffs, {n}));' for n in MF_FIELDS]
    lines += ['printf("%zu\\n", sizeof(MfCoeffs));']
    for n in ("model", "mf", "c1", "c2", "c3", "surface", "mu_stiffness_exp", "fitted", "c4", "fnomin", "s_max",
              "lmu", "nn"):
        lines.append(f'printf("%zu\\n", offsetof(TireModel, {n}));')
    lines += ['printf("%zu\\n", sizeof(TireModel));', "return 0; }"]
    prog.write_text("\n".join(lines))
    exe = build / "layout"
    subprocess.run(["gcc", *STRICT, f"-I{SRC}", str(prog), "-o", str(exe)], check=True)
    got = [int(x) for x in subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split()]
    want = [getattr(MfCoeffs, n).offset for n in MF_FIELDS] + [ct.sizeof(MfCoeffs)]
    want += [getattr(TireModel, n).offset for n in ("model", "mf", "c1", "c2", "c3", "surface", "mu_stiffness_exp",
                                                    "fitted", "c4", "fnomin", "s_max", "lmu", "nn")]
    want += [ct.sizeof(TireModel)]
    assert got == want


def test_loader_reads_every_used_coefficient(lib: ct.CDLL) -> None:
    for path in (R25B, LC0):
        rc, mf, err = load(lib, path)
        assert rc == 0, err
        ref = read_tir(path)
        for name in MF_FIELDS:
            if name == "TYRESIDE":
                assert mf.TYRESIDE == 1.0  # 'LEFT'
            elif name in ref:
                assert getattr(mf, name) == ref[name], name
            else:  # absent from the file: scaling factors 1, coefficients 0
                assert getattr(mf, name) == (1.0 if name.startswith("L") and name != "LONGVL" else 0.0), name
        assert mf.UNLOADED_RADIUS == 0.0  # missing in both shipped files
        assert mf.FITTYP == 61.0 and mf.FNOMIN == 1080.0


@pytest.mark.parametrize("path", [R25B, LC0], ids=["R25B", "LC0"])
@pytest.mark.parametrize("lmu", [1.0, 0.65])
def test_pure_fx0_matches_reference(lib: ct.CDLL, path: Path, lmu: float) -> None:
    t, ref = mf_model(lib, path, lmu), RefMF(path, lmu)
    kappa = np.concatenate([np.linspace(-1.0, 0.5, 61), [-0.15, -0.05, -1e-3, 1e-4]])
    for fz in (120.0, 400.0, 800.0, 1080.0, 1500.0, 2100.0):
        for mus in (1.0, 0.4):
            want = ref.fx0(kappa, np.full_like(kappa, fz), mus)
            got = np.array([forces(lib, t, k, 0.0, fz, mus)[0] for k in kappa])
            np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * fz)


@pytest.mark.parametrize("path", [R25B, LC0], ids=["R25B", "LC0"])
def test_pure_fy0_matches_reference(lib: ct.CDLL, path: Path) -> None:
    t, ref = mf_model(lib, path, 0.65), RefMF(path, 0.65)
    alpha = np.concatenate([np.linspace(-0.35, 0.35, 57), [-1e-3, 2e-3, 0.1]])
    for fz in (120.0, 400.0, 800.0, 1080.0, 1500.0, 2100.0):
        want, _ = ref.fy0(alpha, np.full_like(alpha, fz))
        got = np.array([forces(lib, t, 0.0, a, fz)[1] for a in alpha])
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * fz)


def test_combined_slip_matches_reference(lib: ct.CDLL) -> None:
    t, ref = mf_model(lib, R25B, 0.65), RefMF(R25B, 0.65)
    for fz in (300.0, 1080.0, 1800.0):
        for k in (-0.6, -0.12, -0.03, 0.05):
            for a in (-0.15, -0.04, 0.02, 0.2):
                got = forces(lib, t, k, a, fz)
                want = ref.combined(k, a, fz)
                np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * fz)


def test_combined_fx_reduced_by_slip_angle(lib: ct.CDLL) -> None:
    t, ref = mf_model(lib, R25B, 0.65), RefMF(R25B, 0.65)
    for fz in (400.0, 1080.0, 1600.0):
        for k in (-0.8, -0.15, -0.05, 0.1):
            pure = float(ref.fx0(np.array(k), np.array(fz)))
            assert forces(lib, t, k, 0.0, fz)[0] == pytest.approx(pure, rel=1e-9)
            prev = abs(pure)
            for a in (0.02, 0.05, 0.1, 0.2, 0.4):
                fx = forces(lib, t, k, a, fz)[0]
                assert np.sign(fx) == np.sign(pure) and abs(fx) < prev  # Gxa < 1 and falling with |alpha|
                prev = abs(fx)


@pytest.mark.parametrize("path", [R25B, LC0], ids=["R25B", "LC0"])
@pytest.mark.parametrize("lmu", [1.0, 0.65])
def test_peak_long_matches_numerical_search(lib: ct.CDLL, path: Path, lmu: float) -> None:
    t, ref = mf_model(lib, path, lmu), RefMF(path, lmu)
    for fz in (150.0, 500.0, 1080.0, 1700.0, 2100.0):
        for mus in (1.0, 0.5):
            mu, s = peak(lib, t, fz, mus)
            mu_ref, s_ref = ref.peak(fz, mus)
            assert mu == pytest.approx(mu_ref, rel=1e-7), (fz, mus)
            assert s == pytest.approx(s_ref, abs=1e-5), (fz, mus)
            # consistent with the force function itself
            assert -forces(lib, t, -s, 0.0, fz, mus)[0] / fz == pytest.approx(mu, rel=1e-12)


@pytest.mark.parametrize(
    ("path", "mu_peak", "slip", "locked_ratio"),
    [(R25B, 2.50, 0.15, 0.79), (LC0, 2.63, 0.16, 0.80)],
    ids=["R25B", "LC0"],
)
def test_shipped_files_reproduce_published_peaks(
    lib: ct.CDLL, path: Path, mu_peak: float, slip: float, locked_ratio: float
) -> None:
    t = mf_model(lib, path, 1.0)
    mu, s = peak(lib, t, 1080.0)
    assert mu == pytest.approx(mu_peak, abs=0.015)
    assert s == pytest.approx(slip, abs=0.01)
    locked = -forces(lib, t, -1.0, 0.0, 1080.0)[0] / 1080.0
    assert locked / mu == pytest.approx(locked_ratio, abs=0.015)


def test_road_scaled_r25b_peaks_near_1_6(lib: ct.CDLL) -> None:
    t = mf_model(lib, R25B, 0.65)
    mu, s = peak(lib, t, 1080.0)
    assert 1.55 < mu < 1.68 and 0.08 < s < 0.2
    # mu_scale multiplies the friction: a 0.5 road halves the peak, to first order
    mu_half, _ = peak(lib, t, 1080.0, 0.5)
    assert mu_half == pytest.approx(0.5 * mu, rel=1e-12)  # Dx, SVx both scale with LMUX


def test_mf_signs_and_zero_load(lib: ct.CDLL) -> None:
    t = mf_model(lib, R25B, 0.65)
    assert forces(lib, t, -0.1, 0.0, 1000.0)[0] < 0 < forces(lib, t, 0.1, 0.0, 1000.0)[0]
    assert forces(lib, t, 0.0, 0.1, 1000.0)[1] < 0 < forces(lib, t, 0.0, -0.1, 1000.0)[1]  # PKY1 < 0: ISO-W
    for fz in (0.0, -50.0, float("nan")):
        assert forces(lib, t, -0.2, 0.1, fz) == (0.0, 0.0)
    assert forces(lib, t, -0.2, 0.1, 1000.0, 0.0) == (0.0, 0.0)  # no friction, no force
    assert forces(lib, t, -0.2, 0.1, 1000.0, -1.0) == (0.0, 0.0)  # negative scale counts as 0
    empty = MfCoeffs()
    lib.tire_mf_defaults(ct.byref(empty))  # no file loaded: FNOMIN = 0
    t0 = TireModel()
    lib.tire_set_mf(ct.byref(t0), ct.byref(empty))
    assert forces(lib, t0, -0.2, 0.1, 1000.0) == (0.0, 0.0) and peak(lib, t0, 1000.0) == (0.0, 0.0)
    t0.model = 99
    assert forces(lib, t0, -0.2, 0.1, 1000.0) == (0.0, 0.0)
    # Fz -> 0+: the peak friction is the dfz = -1 limit of the reference
    ref = RefMF(R25B, 0.65)
    assert peak(lib, t, 0.0)[0] == pytest.approx(ref.peak(1e-3)[0], rel=1e-6)


def one_sided_slopes(f: Callable[[float], float], x: float, h: float, rel: float) -> bool:
    """Second-order backward and forward derivatives at x agree (no jump in the slope)."""
    left = (3 * f(x) - 4 * f(x - h) + f(x - 2 * h)) / (2 * h)
    right = (-3 * f(x) + 4 * f(x + h) - f(x + 2 * h)) / (2 * h)
    return abs(left - right) <= rel * max(abs(left), abs(right))


def test_mf_derivative_continuous_across_zero_slip(lib: ct.CDLL) -> None:
    """The sign switches of Ex/Ey at kx = 0 / alpha_y = 0 must not make the Jacobian jump."""
    t = mf_model(lib, R25B, 0.65)
    rc, mf, _ = load(lib, R25B)
    fz, h = 1000.0, 1e-5
    dfz = (fz - 1080.0) / 1080.0
    k0 = -(mf.PHX1 + mf.PHX2 * dfz)  # kx = 0
    assert one_sided_slopes(lambda k: forces(lib, t, k, 0.0, fz)[0], k0, h, rel=1e-6)
    a0 = -np.arctan(mf.PHY1 + mf.PHY2 * dfz)  # alpha_y = 0
    assert one_sided_slopes(lambda a: forces(lib, t, 0.0, a, fz)[1], a0, h, rel=1e-6)
    # and for a comparison: a real kink of 1e-4 relative would be seen
    assert not one_sided_slopes(lambda k: forces(lib, t, k, 0.0, fz)[0] * (1 + 1e-4 * (k > k0)), k0, h, rel=1e-6)


def test_load_saturation_above_knee(lib: ct.CDLL) -> None:
    """Above dfz = 1 the coefficients use knee + w tanh((dfz - knee)/w) (w = 1.5): C2, forces still oppose slip."""
    t, ref = mf_model(lib, R25B, 1.0), RefMF(R25B, 1.0)
    fz0 = 1080.0
    for fz in (2.5 * fz0, 4.0 * fz0, 8.0 * fz0):
        dfz = fz / fz0 - 1.0
        d_used = 1.0 + 1.5 * np.tanh((dfz - 1.0) / 1.5)
        # reference at the saturated load increment, scaled back to the real load (all terms are ~Fz at fixed dfz)
        fz_eq = fz0 * (1.0 + d_used)
        for k in (-0.5, -0.1, 0.05):
            want = float(ref.fx0(np.array(k), np.array(fz_eq))) * fz / fz_eq
            assert forces(lib, t, k, 0.0, fz)[0] == pytest.approx(want, rel=1e-9)
        assert forces(lib, t, -0.2, 0.0, fz)[0] < 0 and forces(lib, t, 0.0, 0.2, fz)[1] < 0
    # value and slope continuous at the knee (Fz = 2 FNOMIN)
    assert one_sided_slopes(lambda z: forces(lib, t, -0.1, 0.05, z)[0], 2 * fz0, 1e-2, rel=1e-6)


def test_mirroring_for_the_other_side(lib: ct.CDLL, tmp_path: Path) -> None:
    t = mf_model(lib, R25B, 0.65)
    fx, fy = ct.c_double(), ct.c_double()
    for side, k, a in ((1, -0.1, 0.05), (-1, -0.1, 0.05), (-1, 0.0, 0.0)):
        lib.tire_forces_side(ct.byref(t), side, k, a, 900.0, 1.0, ct.byref(fx), ct.byref(fy))
        want = forces(lib, t, k, a if side == 1 else -a, 900.0)
        assert (fx.value, fy.value) == (want[0], want[1] if side == 1 else -want[1])
    # the residual lateral force at zero slip cancels between a left and a right wheel
    fl = ct.c_double()
    lib.tire_forces_side(ct.byref(t), 1, 0.0, 0.0, 900.0, 1.0, ct.byref(fx), ct.byref(fl))
    lib.tire_forces_side(ct.byref(t), -1, 0.0, 0.0, 900.0, 1.0, ct.byref(fx), ct.byref(fy))
    assert abs(fl.value) > 10.0 and fl.value == -fy.value
    # a file fitted for the right side is mirrored for a left wheel instead
    right = tmp_path / "right.tir"
    right.write_text(R25B.read_text().replace("'LEFT'", "'RIGHT'"))
    tr = mf_model(lib, right, 0.65)
    assert tr.mf.TYRESIDE == -1.0
    lib.tire_forces_side(ct.byref(tr), 1, -0.1, 0.05, 900.0, 1.0, ct.byref(fx), ct.byref(fy))
    assert fy.value == -forces(lib, tr, -0.1, -0.05, 900.0)[1]


def test_remove_offsets(lib: ct.CDLL) -> None:
    rc, mf, _ = load(lib, R25B)
    lib.tire_mf_remove_offsets(ct.byref(mf))
    t = TireModel()
    lib.tire_set_mf(ct.byref(t), ct.byref(mf))
    for fz in (300.0, 1080.0, 1700.0):
        assert forces(lib, t, 0.0, 0.0, fz) == (0.0, 0.0)
        fx1, fy1 = forces(lib, t, -0.1, 0.07, fz)
        fx2, fy2 = forces(lib, t, -0.1, -0.07, fz)
        assert fx1 < 0 and fy1 < 0 < fy2
        a, b = forces(lib, t, 0.1, 0.0, fz)[0], forces(lib, t, -0.1, 0.0, fz)[0]
        assert a > 0 > b


# ----------------------------------------------------------------------------- Burckhardt


def test_burckhardt_closed_form_all_surfaces(lib: ct.CDLL) -> None:
    t = TireModel()
    assert lib.tire_set_burckhardt(ct.byref(t), 0) == -1 and lib.tire_set_burckhardt(ct.byref(t), 8) == -1
    names = ["dry asphalt", "wet asphalt", "dry concrete", "dry cobblestone", "wet cobblestone", "snow", "ice"]
    fz = 1234.0
    for surf, c in BURCKHARDT.items():
        assert lib.tire_set_burckhardt(ct.byref(t), surf) == 0
        assert (t.model, t.surface, t.c1, t.c2, t.c3) == (TIRE_BURCKHARDT, surf, *c)
        assert lib.tire_surface_name(surf).decode() == names[surf - 1]
        for mus in (1.0, 0.6):
            for k in (-1.0, -0.5, -0.2, -0.08, -0.01, -1e-4, 1e-3, 0.3):  # pure longitudinal
                assert forces(lib, t, k, 0.0, fz, mus)[0] == pytest.approx(
                    np.sign(k) * mus * burck_mu(c, abs(k)) * fz, rel=1e-12
                )
                assert forces(lib, t, k, 0.0, fz, mus)[1] == 0.0
            for a in (-0.3, -0.05, 0.002, 0.1):  # pure lateral, slip sin(alpha)
                assert forces(lib, t, 0.0, a, fz, mus)[1] == pytest.approx(
                    -np.sign(a) * mus * burck_mu(c, abs(np.sin(a))) * fz, rel=1e-12
                )
            for k, a in ((-0.1, 0.05), (-0.4, -0.2), (0.05, 0.1)):  # friction circle on the resultant slip
                fx, fy = forces(lib, t, k, a, fz, mus)
                s = np.hypot(k, np.sin(a))
                assert np.hypot(fx, fy) == pytest.approx(mus * burck_mu(c, s) * fz, rel=1e-12)
                assert fx * np.sin(a) == pytest.approx(-fy * k, rel=1e-12)  # along the slip, opposing it
        # smooth near zero slip: no 0/0, slope equals c1 c2 - c3
        assert forces(lib, t, 0.0, 0.0, fz) == (0.0, 0.0)
        assert forces(lib, t, -1e-12, 0.0, fz)[0] / (-1e-12 * fz) == pytest.approx(c[0] * c[1] - c[2], rel=1e-6)


def test_burckhardt_peak_analytic_all_surfaces(lib: ct.CDLL) -> None:
    t = TireModel()
    s = np.linspace(0.0, 1.0, 1_000_001)
    for surf, c in BURCKHARDT.items():
        lib.tire_set_burckhardt(ct.byref(t), surf)
        c1, c2, c3 = c
        for mus in (1.0, 0.7):
            mu, sp = peak(lib, t, 1000.0, mus)
            s_star = 1.0 if c3 == 0.0 else min(np.log(c1 * c2 / c3) / c2, 1.0)  # ice: supremum at s = 1
            assert sp == pytest.approx(s_star, rel=1e-12)
            assert mu == pytest.approx(mus * burck_mu(c, s_star), rel=1e-12)
            grid = mus * burck_mu(c, s)
            assert mu == pytest.approx(grid.max(), rel=1e-6)
            if c3 > 0.0:  # ice is flat to machine precision beyond s ~ 0.12: no argmax to compare
                assert sp == pytest.approx(s[np.argmax(grid)], abs=2e-6)


def test_burckhardt_far_slip_never_pushes(lib: ct.CDLL) -> None:
    t = TireModel()
    lib.tire_set_burckhardt(ct.byref(t), 1)
    assert forces(lib, t, 3.0, 0.0, 1000.0) == (0.0, 0.0)  # mu(3) < 0 on dry asphalt: floored at 0
    assert forces(lib, t, 2.0, 0.0, 1000.0)[0] > 0


# ----------------------------------------------------------------------------- bad files


def _write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def _line_of(text: str, key: str) -> int:
    for i, line in enumerate(text.splitlines(), 1):
        if re.match(rf"\s*{key}\s*=", line):
            return i
    raise AssertionError(key)


def test_bad_tir_non_numeric_used_key(lib: ct.CDLL, tmp_path: Path) -> None:
    text = R25B.read_text()
    n = _line_of(text, "PDX1")
    bad = re.sub(r"PDX1(\s*)= 2.4722", r"PDX1\1= abc", text)
    p = _write(tmp_path, "bad_number.tir", bad)
    rc, _, err = load(lib, p)
    assert rc == -1 and f"bad_number.tir:{n}:" in err and "PDX1" in err and "'abc'" in err


def test_bad_tir_missing_section(lib: ct.CDLL, tmp_path: Path) -> None:
    p = _write(tmp_path, "no_long.tir", R25B.read_text().replace("[LONGITUDINAL_COEFFICIENTS]", ""))
    rc, _, err = load(lib, p)
    assert rc == -1 and "no_long.tir:" in err and "LONGITUDINAL_COEFFICIENTS" in err and "PDX1" in err
    assert re.search(r"no_long\.tir:\d+:", err)


def test_bad_tir_missing_required_key(lib: ct.CDLL, tmp_path: Path) -> None:
    text = R25B.read_text()
    sec_line = text.splitlines().index("[LONGITUDINAL_COEFFICIENTS]") + 1
    p = _write(tmp_path, "no_pkx1.tir", re.sub(r"\nPKX1 .*", "", text))
    rc, _, err = load(lib, p)
    assert rc == -1 and f"no_pkx1.tir:{sec_line}:" in err and "PKX1" in err


def test_bad_tir_wrong_fittyp(lib: ct.CDLL, tmp_path: Path) -> None:
    """An unsupported FITTYP names what it found and every supported format."""
    text = R25B.read_text()
    n = _line_of(text, "FITTYP")
    p = _write(tmp_path, "mf4.tir", re.sub(r"FITTYP(\s*)= 61", r"FITTYP\1= 4", text))
    rc, _, err = load(lib, p)
    assert rc == -1 and f"mf4.tir:{n}:" in err and "FITTYP: 4" in err
    assert all(f in err for f in ("MF 5.2 / PAC2002 (FITTYP 6 or 21", "MF 6.1 (FITTYP 61)", "MF 6.2 (FITTYP 62)"))


def test_bad_tir_missing_file_and_other_errors(lib: ct.CDLL, tmp_path: Path) -> None:
    rc, mf, err = load(lib, tmp_path / "nope.tir")
    assert rc == -1 and "nope.tir" in err and "cannot open" in err
    text = R25B.read_text()
    cases = {
        "dup.tir": (text.replace("PKX2 ", "PKX1 = 1\nPKX2 ", 1), "PKX1", "duplicate"),
        "fnomin.tir": (re.sub(r"FNOMIN(\s*)= 1080", r"FNOMIN\1= -5", text), "FNOMIN", "> 0"),
        "side.tir": (text.replace("'LEFT'", "'MIDDLE'"), "TYRESIDE", "LEFT or RIGHT"),
        "inf.tir": (re.sub(r"PKX1(\s*)= 42.8193", r"PKX1\1= inf", text), "PKX1", "not a number"),
    }
    for name, (body, key, what) in cases.items():
        rc, _, err = load(lib, _write(tmp_path, name, body))
        assert rc == -1 and re.search(rf"{re.escape(name)}:\d+:", err) and key in err and what in err, err
    # keys the model does not use are not validated; a Fortran exponent and extra keys are fine
    ok = re.sub(r"QSX1(\s*)= 0", r"QSX1\1= not_a_number", text)
    ok = ok.replace("[DIMENSION]", "[DIMENSION]\nUNLOADED_RADIUS = 0.229D0 $ 18 in").replace("PKX2 ", "XYZ9 = 1\nPKX2 ")
    rc, mf, err = load(lib, _write(tmp_path, "ok.tir", ok))
    assert rc == 0, err
    assert mf.UNLOADED_RADIUS == 0.229


# ----------------------------------------------------------------------------- cost


def test_timing_report(build: Path) -> None:
    exe = build / "tire_bench"
    subprocess.run(
        [
            "gcc",
            *STRICT,
            f"-I{SRC}",
            str(ROOT / "tests" / "c" / "tire_bench.c"),
            *map(str, TIRE_SOURCES),
            "-lm",
            "-o",
            str(exe),
        ],
        check=True,
    )
    out = subprocess.run([str(exe), str(R25B)], capture_output=True, text=True, check=True).stdout
    rows = {name: (float(ns), float(chk)) for name, ns, chk in (line.split() for line in out.splitlines())}
    assert set(rows) == {"forces_mf", "peak_mf", "forces_burckhardt", "peak_burckhardt"}
    assert all(np.isfinite(chk) for _, chk in rows.values())
    print("\ntyre model cost [us per call]: " + ", ".join(f"{k} {v[0] / 1000:.3f}" for k, v in rows.items()))


def test_tire_atan_within_two_ulp_of_numpy(lib: ct.CDLL) -> None:
    """The MF's own atan (Cephes' rational approximation) against numpy's arctan over every
    range-reduction branch and the branch edges, plus the special values."""
    rng = np.random.default_rng(7)
    edges = np.array([0.66, 2.41421356237309504880, 1e300, 5e-324, 1e-300, 1.0])
    x = np.concatenate([
        rng.uniform(-3.0, 3.0, 20000),
        np.sign(rng.uniform(-1, 1, 20000)) * 10.0 ** rng.uniform(-20, 20, 20000),
        np.concatenate([np.nextafter(edges, 0.0), edges, np.nextafter(edges, np.inf)]),
    ])
    x = np.concatenate([x, -x])
    got = np.array([lib.tire_atan(float(v)) for v in x])
    want = np.arctan(x)
    ulp = np.abs(got - want) / np.spacing(np.abs(want))
    assert ulp.max() <= 2.0, (ulp.max(), x[np.argmax(ulp)])
    assert math.copysign(1.0, lib.tire_atan(-0.0)) == -1.0 and lib.tire_atan(0.0) == 0.0
    assert lib.tire_atan(math.inf) == math.pi / 2 and lib.tire_atan(-math.inf) == -math.pi / 2
    assert math.isnan(lib.tire_atan(math.nan))


def test_peak_warm_start_gives_the_cold_result(lib: ct.CDLL) -> None:
    """tire_peak_long starts its Newton solve from *slip_peak when that lies in (0, 1]: any
    hint, good or bad, must give the cold-start peak (the same friction to the last bit, the
    same slip to round-off)."""
    t = mf_model(lib, lmu=0.65)
    for fz in (150.0, 700.0, 1080.0, 2500.0):
        mu0, s0 = peak(lib, t, fz)
        assert 0.0 < s0 < 1.0
        for hint in (s0, 0.5 * s0, 1.5 * s0, 1e-9, 0.999, 1.0):
            mu, s = ct.c_double(), ct.c_double(hint)
            lib.tire_peak_long(ct.byref(t), fz, 1.0, ct.byref(mu), ct.byref(s))
            assert mu.value == mu0, (fz, hint)
            assert s.value == pytest.approx(s0, rel=1e-13, abs=1e-15), (fz, hint)


# ----------------------------------------------------------------------------- low-friction slip stiffness

SURF_DRY, SURF_WET, SURF_SNOW = 1, 2, 6


def burck_peak(c: tuple[float, float, float]) -> tuple[float, float]:
    """(peak mu, peak slip) of a Burckhardt curve by hand: s* = ln(c1 c2 / c3) / c2."""
    c1, c2, c3 = c
    s = math.log(c1 * c2 / c3) / c2
    return c1 * (1.0 - math.exp(-c2 * s)) - c3 * s, s


def burckhardt_q() -> float:
    """q of peak slip ~ mu_peak^(1 - q): least squares in logs over dry asphalt, wet asphalt, snow."""
    pk = [burck_peak(BURCKHARDT[i]) for i in (SURF_DRY, SURF_WET, SURF_SNOW)]
    slope = np.polyfit([math.log(m) for m, _ in pk], [math.log(s) for _, s in pk], 1)[0]
    return 1.0 - float(slope)


def road_scale(surface: int) -> float:
    """MF road friction scale of a Burckhardt surface: its peak over dry asphalt's (as co_sim.road)."""
    return burck_peak(BURCKHARDT[surface])[0] / burck_peak(BURCKHARDT[SURF_DRY])[0]


def test_burckhardt_fit_of_the_stiffness_exponent() -> None:
    """Fit by hand: peak slips 0.170 / 0.131 / 0.060 at peak mu 1.170 / 0.801 / 0.190."""
    assert burckhardt_q() == pytest.approx(0.436, abs=1e-3)
    assert road_scale(SURF_SNOW) == pytest.approx(0.1624, abs=1e-4)
    model_c = (SRC / "model.c").read_text()
    default = re.search(r'PAR\("mu_stiffness_exp", mu_stiffness_exp, ([0-9.]+),', model_c)
    assert default and float(default.group(1)) == pytest.approx(burckhardt_q(), abs=5e-3)


def test_stiffness_factor(lib: ct.CDLL) -> None:
    t = mf_model(lib, R25B, q=0.44)
    assert lib.tire_mu_stiffness_factor(ct.byref(t), 1.0) == 1.0
    assert lib.tire_mu_stiffness_factor(ct.byref(t), 0.25) == pytest.approx(0.25**0.44, rel=1e-15)
    assert lib.tire_mu_stiffness_factor(ct.byref(t), -1.0) == 0.0
    t.mu_stiffness_exp = 0.0
    assert lib.tire_mu_stiffness_factor(ct.byref(t), 0.25) == 1.0
    b = TireModel()
    assert lib.tire_set_burckhardt(ct.byref(b), SURF_SNOW) == 0
    b.mu_stiffness_exp = 0.44
    assert lib.tire_mu_stiffness_factor(ct.byref(b), 0.25) == 1.0  # Burckhardt: no MF stiffness


@pytest.mark.parametrize("path", [R25B, LC0], ids=["R25B", "LC0"])
def test_low_mu_forces_match_reference(lib: ct.CDLL, path: Path) -> None:
    """Kxk and Kya times mus^q against the numpy reference, pure slip in both directions."""
    q = 0.44
    t, ref = mf_model(lib, path, 0.65, q), RefMF(path, 0.65, q)
    kappa = np.concatenate([np.linspace(-1.0, 0.5, 61), [-0.05, -1e-3, 1e-4]])
    alpha = np.concatenate([np.linspace(-0.35, 0.35, 57), [-1e-3, 2e-3]])
    for fz in (400.0, 1080.0, 1500.0):
        for mus in (0.1624, 0.685, 1.3):
            want = ref.fx0(kappa, np.full_like(kappa, fz), mus)
            got = np.array([forces(lib, t, k, 0.0, fz, mus)[0] for k in kappa])
            np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * fz)
            want, _ = ref.fy0(alpha, np.full_like(alpha, fz), mus)
            got = np.array([forces(lib, t, 0.0, a, fz, mus)[1] for a in alpha])
            np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * fz)
            mu, s = peak(lib, t, fz, mus)
            mu_ref, s_ref = ref.peak(fz, mus)
            assert mu == pytest.approx(mu_ref, rel=1e-7) and s == pytest.approx(s_ref, abs=1e-5), (fz, mus)


def test_stiffness_exponent_leaves_the_reference_road_bit_identical(lib: ct.CDLL) -> None:
    t0, tq = mf_model(lib, R25B, 0.65, 0.0), mf_model(lib, R25B, 0.65, 0.44)
    for fz in (300.0, 1080.0, 1500.0):
        assert peak(lib, tq, fz, 1.0) == peak(lib, t0, fz, 1.0)
        for k, a in ((-0.1, 0.0), (-0.3, 0.05), (0.02, -0.1), (0.0, 0.2)):
            assert forces(lib, tq, k, a, fz, 1.0) == forces(lib, t0, k, a, fz, 1.0)


@pytest.mark.parametrize("fz", [1080.0, 1500.0])
def test_peak_slip_scales_as_mu_to_one_minus_q(lib: ct.CDLL, fz: float) -> None:
    """Offsets zeroed (as in the plant): slip* = u* / B with u* independent of friction and
    B = Kxk / (C D) ~ mus^q / mus, so slip*(mus) / slip*(1) = mus^(1 - q) exactly (up to the
    1e-9 regularisation of B); q = 0 is the proportional collapse of plain LMUX scaling."""
    q = burckhardt_q()
    t = mf_model(lib, R25B, 0.65, q, offsets=False)
    t0 = mf_model(lib, R25B, 0.65, 0.0, offsets=False)
    s_dry = peak(lib, t, fz)[1]
    for surface in (SURF_WET, SURF_SNOW):
        scale = road_scale(surface)
        assert peak(lib, t, fz, scale)[1] / s_dry == pytest.approx(scale ** (1.0 - q), rel=1e-7)
        assert peak(lib, t0, fz, scale)[1] / peak(lib, t0, fz)[1] == pytest.approx(scale, rel=1e-7)
    # snow / dry within 30 % of Burckhardt's (0.060 / 0.170), where plain scaling gives 0.16
    burck = burck_peak(BURCKHARDT[SURF_SNOW])[1] / burck_peak(BURCKHARDT[SURF_DRY])[1]
    ratio = peak(lib, t, fz, road_scale(SURF_SNOW))[1] / s_dry
    assert abs(ratio / burck - 1.0) < 0.3
    assert abs(peak(lib, t0, fz, road_scale(SURF_SNOW))[1] / peak(lib, t0, fz)[1] / burck - 1.0) > 0.5
