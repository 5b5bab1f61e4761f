"""Magic Formula 6.1 pure slip in numpy (Pacejka, Tire and Vehicle Dynamics, 3rd ed., 4.E1-4.E30),
with camber and inflation pressure (used to synthesise test data), and TYDEX .tir read/write.

ISO/TYDEX signs as in src/plant_c/tire.h: kappa < 0 braking, alpha* = tan(alpha); no turn slip,
no speed dependence; the digressive friction factor A_mu = 1.
"""

from __future__ import annotations

import datetime as _dt
import re
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from scipy.optimize import minimize_scalar

from . import TireDataError

# Coefficients the fit determines, in the order of the parameter vectors.
LONG = ("PCX1", "PDX1", "PDX2", "PEX1", "PEX2", "PEX3", "PEX4", "PKX1", "PKX2", "PKX3", "PHX1", "PHX2",
        "PVX1", "PVX2")
LAT = ("PCY1", "PDY1", "PDY2", "PEY1", "PEY2", "PEY3", "PKY1", "PKY2", "PKY4", "PHY1", "PHY2", "PVY1", "PVY2")
SCALING = ("LFZO", "LCX", "LMUX", "LEX", "LKX", "LHX", "LVX", "LCY", "LMUY", "LEY", "LKY", "LHY", "LVY",
           "LXAL", "LYKA", "LVYKA", "LKYC")
# Combined-slip coefficients a pure-slip fit cannot determine: typical values of published MF 6.1
# passenger-car files, written so that combined slip reduces the forces plausibly (marked in the file).
COMBINED_TYPICAL = {"RBX1": 13.046, "RBX2": 9.718, "RCX1": 0.9995, "REX1": -0.4403, "REX2": -0.4663,
                    "RHX1": -9.968e-5, "RBY1": 10.622, "RBY2": 7.82, "RBY3": 0.002037, "RCY1": 1.0587,
                    "REY1": 0.3148, "REY2": 0.004867, "RHY1": 0.009472, "RHY2": 0.009754, "RVY1": 0.05187,
                    "RVY2": 0.0004853, "RVY4": 94.63, "RVY5": 1.8914, "RVY6": 23.8}


def g(c: Mapping[str, float], k: str, default: float = 0.0) -> float:
    v = c.get(k, default)
    return float(v) if isinstance(v, int | float) else default


def _scale(c: Mapping[str, float], k: str) -> float:
    return g(c, k, 1.0)


def _conditions(c: Mapping[str, float], Fz, p):
    fz0 = g(c, "FNOMIN") * _scale(c, "LFZO")
    dfz = (np.asarray(Fz, dtype=float) - fz0) / fz0
    nompres = g(c, "NOMPRES")
    dpi = 0.0 if p is None or nompres <= 0 else (np.asarray(p, dtype=float) - nompres) / nompres
    return fz0, dfz, dpi


def _mf(B, C, D, E, x):
    u = B * x
    return D * np.sin(C * np.arctan(u - E * (u - np.arctan(u))))


def fx0(c: Mapping[str, float], kappa, Fz, gamma=0.0, p=None) -> np.ndarray:
    """Pure longitudinal force Fx0 [N] (4.E9-4.E18)."""
    Fz = np.asarray(Fz, dtype=float)
    _, dfz, dpi = _conditions(c, Fz, p)
    gamma = np.asarray(gamma, dtype=float)
    lmux = _scale(c, "LMUX")
    C = g(c, "PCX1") * _scale(c, "LCX")
    mux = ((g(c, "PDX1") + g(c, "PDX2") * dfz) * (1 + g(c, "PPX3") * dpi + g(c, "PPX4") * dpi ** 2)
           * (1 - g(c, "PDX3") * gamma ** 2) * lmux)
    D = mux * Fz
    K = (Fz * (g(c, "PKX1") + g(c, "PKX2") * dfz) * np.exp(g(c, "PKX3") * dfz)
         * (1 + g(c, "PPX1") * dpi + g(c, "PPX2") * dpi ** 2) * _scale(c, "LKX"))
    B = K / (C * D + 1e-9 * Fz)
    SH = (g(c, "PHX1") + g(c, "PHX2") * dfz) * _scale(c, "LHX")
    SV = Fz * (g(c, "PVX1") + g(c, "PVX2") * dfz) * _scale(c, "LVX") * lmux
    kx = np.asarray(kappa, dtype=float) + SH
    E = (g(c, "PEX1") + g(c, "PEX2") * dfz + g(c, "PEX3") * dfz ** 2) * (1 - g(c, "PEX4") * np.sign(kx)) \
        * _scale(c, "LEX")
    return _mf(B, C, D, np.minimum(E, 1.0), kx) + SV


def fy0(c: Mapping[str, float], alpha, Fz, gamma=0.0, p=None) -> np.ndarray:
    """Pure lateral force Fy0 [N] (4.E19-4.E30), alpha [rad] (alpha* = tan alpha)."""
    Fz = np.asarray(Fz, dtype=float)
    fz0, dfz, dpi = _conditions(c, Fz, p)
    gm = np.asarray(gamma, dtype=float)
    lmuy = _scale(c, "LMUY")
    C = g(c, "PCY1") * _scale(c, "LCY")
    muy = ((g(c, "PDY1") + g(c, "PDY2") * dfz) * (1 + g(c, "PPY3") * dpi + g(c, "PPY4") * dpi ** 2)
           * (1 - g(c, "PDY3") * gm ** 2) * lmuy)
    D = muy * Fz
    pky4 = g(c, "PKY4", 2.0)
    K = (g(c, "PKY1") * fz0 * (1 + g(c, "PPY1") * dpi) * (1 - g(c, "PKY3") * np.abs(gm))
         * np.sin(pky4 * np.arctan(Fz / ((g(c, "PKY2") + g(c, "PKY5") * gm ** 2) * (1 + g(c, "PPY2") * dpi) * fz0)))
         * _scale(c, "LKY"))
    SVg = Fz * (g(c, "PVY3") + g(c, "PVY4") * dfz) * gm * _scale(c, "LKYC") * lmuy
    SV = Fz * (g(c, "PVY1") + g(c, "PVY2") * dfz) * _scale(c, "LVY") * lmuy + SVg
    Kg = Fz * (g(c, "PKY6") + g(c, "PKY7") * dfz) * (1 + g(c, "PPY5") * dpi) * _scale(c, "LKYC")
    SH = (g(c, "PHY1") + g(c, "PHY2") * dfz) * _scale(c, "LHY") + (Kg * gm - SVg) / np.where(K == 0, 1e-9, K)
    ay = np.tan(np.asarray(alpha, dtype=float)) + SH
    E = ((g(c, "PEY1") + g(c, "PEY2") * dfz) * (1 + g(c, "PEY5") * gm ** 2 - (g(c, "PEY3") + g(c, "PEY4") * gm)
                                                 * np.sign(ay)) * _scale(c, "LEY"))
    B = K / (C * D + 1e-9 * Fz)
    return _mf(B, C, D, np.minimum(E, 1.0), ay) + SV


def peak_braking(f, fz: float) -> tuple[float, float]:
    """(peak -Fx/Fz, slip magnitude there) over kappa in [-1, 0] of a vectorised f(kappa, Fz)."""
    k = np.linspace(-1.0, 0.0, 2001)
    mu = -np.asarray(f(k, np.full_like(k, fz))) / fz
    i = int(np.argmax(mu))
    lo, hi = k[max(i - 1, 0)], k[min(i + 1, len(k) - 1)]
    if hi - lo <= 0:
        return float(mu[i]), float(-k[i])
    r = minimize_scalar(lambda x: float(f(np.array([x]), np.array([fz]))[0]) / fz,
                        bounds=(lo, hi), method="bounded", options={"xatol": 1e-7})
    return float(-r.fun), float(-r.x)


# ------------------------------------------------------------------ .tir files

_LINE = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*=\s*(.*?)\s*$")


def read_tir(path: str | Path) -> dict[str, float | str]:
    """Keys of a TYDEX .tir file (all sections), numbers as float, quoted values as str."""
    out: dict[str, float | str] = {}
    path = Path(path)
    try:
        text = path.read_text(encoding="latin-1")
    except OSError as e:
        raise TireDataError(f"{path}: cannot read: {e.strerror}") from e
    for ln in text.splitlines():
        ln = re.split(r"[$!]", ln, maxsplit=1)[0]
        m = _LINE.match(ln)
        if not m or ln.lstrip().startswith("["):
            continue
        k, v = m.group(1).upper(), m.group(2).strip()
        if v.startswith("'"):
            out[k] = v.strip("'").strip()
            continue
        try:
            out[k] = float(v.replace("D", "e").replace("d", "e"))
        except ValueError:
            out[k] = v
    return out


def _fmt(x: float) -> str:
    return f"{x:.10g}"


def tir_text(coeffs: Mapping[str, float], header: list[str]) -> str:
    """TYDEX .tir text (MF 6.1, FITTYP 61) of fitted coefficients (the caller writes it atomically)."""
    c = dict(coeffs)
    lines = ["[MDI_HEADER]", "FILE_TYPE                = 'tir'", "FILE_VERSION             = 3.0",
             "FILE_FORMAT              = 'ASCII'"]
    lines += [f"! {h}" for h in header]
    lines += [f"! written {_dt.datetime.now(_dt.UTC).strftime('%Y-%m-%d %H:%M UTC')} by python -m co_sim tire fit",
              "$" + "-" * 60 + "units", "[UNITS]", "LENGTH                   = 'meter'",
              "FORCE                    = 'newton'", "ANGLE                    = 'radians'",
              "MASS                     = 'kg'", "TIME                     = 'second'",
              "$" + "-" * 60 + "model", "[MODEL]", "FITTYP                   = 61  $Magic Formula 6.1",
              "TYRESIDE                 = 'LEFT'", f"LONGVL                   = {_fmt(g(c, 'LONGVL', 16.7))}",
              "VXLOW                    = 1", "[DIMENSION]",
              f"UNLOADED_RADIUS          = {_fmt(g(c, 'UNLOADED_RADIUS'))}", "[OPERATING_CONDITIONS]",
              f"NOMPRES                  = {_fmt(g(c, 'NOMPRES'))}", "[VERTICAL]",
              f"FNOMIN                   = {_fmt(g(c, 'FNOMIN'))}", "[SCALING_COEFFICIENTS]"]
    lines += [f"{k:<24} = 1" for k in SCALING]
    lines += ["[LONGITUDINAL_COEFFICIENTS]"]
    lines += [f"{k:<24} = {_fmt(g(c, k))}" for k in LONG]
    lines += [f"{k:<24} = {_fmt(c.get(k, COMBINED_TYPICAL[k]))}  $not fitted: typical value"
              for k in ("RBX1", "RBX2", "RCX1", "REX1", "REX2", "RHX1")]
    lines += ["[LATERAL_COEFFICIENTS]"]
    if "PCY1" not in c:  # the plant needs lateral coefficients; no placeholder values
        raise TireDataError("no lateral coefficients to write: the runs hold no cornering sweeps")
    lines += [f"{k:<24} = {_fmt(g(c, k))}" for k in LAT]
    lines += [f"{k:<24} = {_fmt(c.get(k, COMBINED_TYPICAL[k]))}  $not fitted: typical value"
              for k in ("RBY1", "RBY2", "RBY3", "RCY1", "REY1", "REY2", "RHY1", "RHY2", "RVY1", "RVY2", "RVY4",
                        "RVY5", "RVY6")]
    return "\n".join(lines) + "\n"
