"""MF 6.1 pure-slip fit: each load alone first (shape factors of that load), those turned into the
load-dependent coefficients as start, then one nonlinear least-squares fit over all loads (scipy)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from . import TireDataError
from .dataset import FitData, Pure
from .mf import LAT, LONG, fx0, fy0


@dataclass
class MfFit:
    coeffs: dict[str, float]
    rms_long: float
    rms_lat: float


def _mf_n(p: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Normalised one-load MF: p = C, mu, K/Fz, E (x < 0), E (x > 0), SH, SV/Fz."""
    C, mu, kn, eb, ed, sh, sv = p
    xs = x + sh
    e = np.minimum(np.where(xs < 0, eb, ed), 1.0)
    u = kn / (C * mu) * xs
    return mu * np.sin(C * np.arctan(u - e * (u - np.arctan(u)))) + sv


def _one_load(slip: np.ndarray, f_n: np.ndarray, lateral: bool) -> np.ndarray:
    mu0 = float(np.max(np.abs(f_n)))
    x0 = [1.5, mu0, (-20.0 if lateral else 30.0), 0.0, 0.0, 0.0, 0.0]
    lo = [1.0, 0.05, -500.0 if lateral else 0.5, -10.0, -10.0, -0.05, -0.3]
    hi = [2.0, 6.0, -0.5 if lateral else 500.0, 1.0, 1.0, 0.05, 0.3]
    r = least_squares(lambda p: _mf_n(p, slip) - f_n, x0, bounds=(lo, hi), x_scale="jac")
    return r.x


def _poly(dfz: np.ndarray, y: np.ndarray, deg: int) -> np.ndarray:
    deg = min(deg, len(dfz) - 1)
    c = np.polyfit(dfz, y, deg)[::-1] if len(dfz) > 1 else np.array([y[0]])
    return np.concatenate([c, np.zeros(3 - len(c))])


def _global(names: tuple[str, ...], start: dict[str, float], base: dict[str, float], d: Pure, lateral: bool,
            fixed: set[str]) -> tuple[dict[str, float], float, int]:
    free = [n for n in names if n not in fixed]
    x0 = np.array([start[n] for n in free])
    f = fy0 if lateral else fx0
    slip = d.slip

    def model(x: np.ndarray) -> np.ndarray:
        c = {**base, **start, **dict(zip(free, x, strict=True))}
        return f(c, slip, d.Fz)

    bounds_lo = np.full(len(free), -np.inf)
    bounds_hi = np.full(len(free), np.inf)
    for i, n in enumerate(free):
        if n in ("PCX1", "PCY1"):
            bounds_lo[i], bounds_hi[i] = 1.0, 2.0
        elif n == "PKY4":
            bounds_lo[i], bounds_hi[i] = 1.0, 3.0
        elif n == "PKY2":
            bounds_lo[i], bounds_hi[i] = 0.2, 20.0
    x0 = np.clip(x0, bounds_lo + 1e-9, bounds_hi - 1e-9)
    r = least_squares(lambda x: model(x) - d.F, x0, bounds=(bounds_lo, bounds_hi), x_scale="jac", max_nfev=4000)
    out = {**start, **dict(zip(free, r.x, strict=True))}
    return out, float(np.sqrt(np.mean(r.fun ** 2))), int(r.status)


def _start_long(per: np.ndarray, dfz: np.ndarray) -> dict[str, float]:
    C, mu, kn, eb, ed, sh, sv = per.T
    pd = _poly(dfz, mu, 1)
    e0 = 0.5 * (eb + ed)
    pe = _poly(dfz, e0, 2)
    pex4 = float(np.clip(np.mean((eb - ed) / np.where(np.abs(eb + ed) > 0.1, eb + ed, np.inf)), -1, 1))
    lk = _poly(dfz, np.log(kn), 1)
    ph, pv = _poly(dfz, sh, 1), _poly(dfz, sv, 1)
    return {"PCX1": float(np.median(C)), "PDX1": pd[0], "PDX2": pd[1], "PEX1": pe[0], "PEX2": pe[1], "PEX3": pe[2],
            "PEX4": pex4, "PKX1": float(np.exp(lk[0])), "PKX2": 0.0, "PKX3": lk[1], "PHX1": ph[0], "PHX2": ph[1],
            "PVX1": pv[0], "PVX2": pv[1]}


def _start_lat(per: np.ndarray, dfz: np.ndarray, loads: np.ndarray, fz0: float) -> dict[str, float]:
    C, mu, kn, eb, ed, sh, sv = per.T
    pd = _poly(dfz, mu, 1)
    e0 = 0.5 * (eb + ed)
    pe = _poly(dfz, e0, 1)
    pey3 = float(np.clip(np.mean((eb - ed) / np.where(np.abs(eb + ed) > 0.1, eb + ed, np.inf)), -1, 1))
    ky = kn * loads                       # cornering stiffness [N/rad] per load (negative)
    i = int(np.argmin(ky))
    pky2 = max(1.5 * loads[i] / fz0, 0.5) if i == len(ky) - 1 else loads[i] / fz0
    pky1 = float(ky[i] / (fz0 * np.sin(2 * np.arctan(loads[i] / (pky2 * fz0)))))
    ph, pv = _poly(dfz, sh, 1), _poly(dfz, sv, 1)
    return {"PCY1": float(np.median(C)), "PDY1": pd[0], "PDY2": pd[1], "PEY1": pe[0], "PEY2": pe[1],
            "PEY3": pey3, "PKY1": pky1, "PKY2": pky2, "PKY4": 2.0, "PHY1": ph[0], "PHY2": ph[1],
            "PVY1": pv[0], "PVY2": pv[1]}


def fit_mf61(data: FitData, fnomin: float, max_rel_rms: float = 0.05) -> MfFit:
    """Coefficients of LONG and LAT (lateral only when there are cornering sweeps)."""
    base = {"FNOMIN": fnomin, "NOMPRES": data.pressure, "UNLOADED_RADIUS": data.radius,
            "LONGVL": data.speed or 16.7}
    out = dict(base)
    rms = {}
    for lateral, d, names in ((False, data.long, LONG), (True, data.lat, LAT)):
        if len(d.F) == 0:
            continue
        used = sorted(set(d.level.tolist()))
        loads = data.loads[used]
        x = np.tan(d.slip) if lateral else d.slip  # alpha* = tan(alpha)
        per = np.array([_one_load(x[d.level == i], d.F[d.level == i] / d.Fz[d.level == i], lateral)
                        for i in used])
        dfz = (loads - fnomin) / fnomin
        start = _start_lat(per, dfz, loads, fnomin) if lateral else _start_long(per, dfz)
        fixed: set[str] = set()
        if len(used) == 1:  # one load: no load dependence to fit
            fixed = {"PDX2", "PEX2", "PEX3", "PKX2", "PKX3", "PHX2", "PVX2", "PDY2", "PEY2", "PKY2", "PKY4",
                     "PHY2", "PVY2"}
        elif len(used) == 2:
            fixed = {"PEX3", "PKX2"}
        start = {k: float(v) for k, v in start.items()}
        c, r, status = _global(names, start, base, d, lateral, fixed)
        scale = float(np.ptp(d.F))
        if status <= 0 or not np.isfinite(r) or r > max_rel_rms * scale:
            raise TireDataError(f"{'lateral' if lateral else 'longitudinal'} MF 6.1 fit did not converge: residual "
                                f"RMS {r:.1f} N ({100 * r / scale:.1f} % of the force range, limit "
                                f"{100 * max_rel_rms:.0f} %); nothing written")
        out.update(c)
        rms["lat" if lateral else "long"] = r
    return MfFit(out, rms.get("long", float("nan")), rms.get("lat", float("nan")))
