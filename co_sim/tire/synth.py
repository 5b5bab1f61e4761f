"""Synthetic TTC run files from a known tyre (.tir), for tests and demonstrations (TTC data may not
be redistributed, so the project ships none).

Two runs as the consortium runs them, at 100 Hz and 40 km/h on the belt:

* brake/drive: warm-up sweeps at the nominal load (the tyre still cold: less grip), then for each
  pressure (nominal, 14 kPa lower, nominal again) and camber step the loads in turn, two slip-ratio
  sweeps (0 -> -0.3 -> +0.25 -> 0) each;
* cornering: slip-angle sweeps (0 -> -12 deg -> +12 deg -> 0) at the same steps, SR = 0.

Between steps the load ramps over 1 s (transition samples). Measurement noise on every channel and
a slow drift of the force zero offsets. Written in SAE axes, SI or USCS units, .dat, .csv or .mat.
"""

from __future__ import annotations

import io
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ..results import atomic_write_bytes
from . import TireDataError
from .mf import fx0, fy0
from .runfile import UNITS

CHANNELS = ("ET", "V", "N", "SA", "IA", "RL", "RE", "P", "FX", "FY", "FZ", "MX", "MZ", "SR", "SL", "TSTC")
SI = {"ET": "s", "V": "kph", "N": "rpm", "SA": "deg", "IA": "deg", "RL": "cm", "RE": "cm", "P": "kPa",
      "FX": "N", "FY": "N", "FZ": "N", "MX": "N-m", "MZ": "N-m", "SR": "none", "SL": "none", "TSTC": "degC"}
USCS = {**SI, "V": "mph", "RL": "in", "RE": "in", "P": "psi", "FX": "lb", "FY": "lb", "FZ": "lb", "MX": "ft-lb",
        "MZ": "ft-lb", "TSTC": "degF"}
RATE = 100.0                       # samples per second
V_BELT = 40 / 3.6                  # m/s
LOADS = (0.5, 0.75, 1.0, 1.3)      # times FNOMIN
CAMBERS_DEG = (0.0, 2.0)
CAMBERS_LAT_DEG = (0.0, 2.0, 4.0)
DP = -14e3                         # second pressure step [Pa]


def _ramp(a: float, b: float, n: int) -> np.ndarray:
    return a + (b - a) * 0.5 * (1 - np.cos(np.linspace(0, np.pi, n)))


def _sweep(lo: float, hi: float, seconds: float) -> np.ndarray:
    n = int(seconds * RATE)
    q = n // 4
    return np.concatenate([np.linspace(0, lo, q), np.linspace(lo, hi, 2 * q), np.linspace(hi, 0, n - 3 * q)])


def _schedule(tir: Mapping[str, float], kind: str) -> dict[str, np.ndarray]:
    """Noise-free conditions of a run: per-sample load, camber, pressure and the swept slip."""
    fn, p0 = float(tir["FNOMIN"]), float(tir.get("NOMPRES", 0.0) or 83e3)
    fz, ga, p, slip, grip = [], [], [], [], []
    cur = LOADS[2] * fn

    def step(load: float, gamma: float, pres: float, sweeps: int, g: float = 1.0) -> None:
        nonlocal cur
        n = int(RATE)
        fz.append(_ramp(cur, load, n))
        ga.append(np.full(n, gamma))
        p.append(np.full(n, pres))
        slip.append(np.zeros(n))
        grip.append(np.full(n, g))
        cur = load
        for _ in range(sweeps):
            s = _sweep(-0.3, 0.25, 4.0) if kind == "long" else np.radians(_sweep(-12.0, 12.0, 6.0))
            fz.append(np.full(len(s), load))
            ga.append(np.full(len(s), gamma))
            p.append(np.full(len(s), pres))
            slip.append(s)
            grip.append(np.full(len(s), g))

    if kind == "long":
        for g in (0.9, 0.94, 0.97):   # warm-up: cold tyre, grip coming up
            step(LOADS[2] * fn, 0.0, p0, 1, g)
    cambers = CAMBERS_DEG if kind == "long" else CAMBERS_LAT_DEG
    # TTC comes back to the nominal pressure after a pressure step
    for pres, cams in ((p0, cambers), (p0 + DP, cambers), (p0, (0.0,))):
        for gd in cams:
            for load in LOADS:
                step(load * fn, np.radians(gd), pres, 2)
    return {k: np.concatenate(v) for k, v in zip(("Fz", "gamma", "p", "slip", "grip"), (fz, ga, p, slip, grip),
                                                    strict=True)}


def synth_run(tir: Mapping[str, float], kind: str, seed: int = 1, noise: float = 1.0) -> dict[str, np.ndarray]:
    """Channels of a synthetic run in SI units and SAE axes (TTC's), keyed by TTC channel name."""
    if kind not in ("long", "lat"):
        raise TireDataError(f"run kind '{kind}' is not 'long' or 'lat'")
    rng = np.random.default_rng(seed)
    s = _schedule(tir, kind)
    n = len(s["Fz"])
    t = np.arange(n) / RATE
    fz_true = s["Fz"] * (1 + 0.01 * np.sin(2 * np.pi * 1.3 * t))   # load control ripple
    kappa = s["slip"] if kind == "long" else np.zeros(n)
    alpha = s["slip"] if kind == "lat" else np.zeros(n)
    c = dict(tir)
    fx = s["grip"] * fx0(c, kappa, fz_true, s["gamma"], s["p"]) if kind == "long" else np.zeros(n)
    fy = s["grip"] * fy0(c, alpha, fz_true, s["gamma"], s["p"]) if kind == "lat" else np.zeros(n)
    drift = 8.0 * t / t[-1]                                          # load-cell zero drift [N]
    r0 = float(tir.get("UNLOADED_RADIUS", 0.0) or 0.229)
    rl = r0 - fz_true / 1e5
    re = r0 - fz_true / 3e5
    e = rng.standard_normal
    ch = {
        "ET": t,
        "V": V_BELT + 0.02 * noise * e(n),
        "N": V_BELT * (1 + kappa) / re,
        "SA": -alpha + np.radians(0.02) * noise * e(n),
        "IA": s["gamma"] + np.radians(0.02) * noise * e(n),
        "RL": rl + 2e-4 * noise * e(n),
        "RE": re + 2e-4 * noise * e(n),
        "P": s["p"] + 300.0 * noise * e(n),
        "FX": fx + drift + 15.0 * noise * e(n),
        "FY": -(fy + drift) + 15.0 * noise * e(n),
        "FZ": -fz_true + 8.0 * noise * e(n),
        "MX": 2.0 * noise * e(n),
        "MZ": 1.0 * noise * e(n),
        "SR": kappa + 0.002 * noise * e(n),
        "SL": kappa * re / rl,
        "TSTC": 60.0 + 5.0 * t / t[-1],
    }
    ch["SA"] = np.degrees(ch["SA"])
    ch["IA"] = np.degrees(ch["IA"])
    return ch


def _to_units(ch: Mapping[str, np.ndarray], units: Mapping[str, str]) -> dict[str, np.ndarray]:
    out = {}
    for k, v in ch.items():
        u = units[k].lower()
        if k in ("SA", "IA"):
            out[k] = v  # already in degrees
        elif u in ("degc", "degf"):
            out[k] = v if u == "degc" else v * 9 / 5 + 32
        else:
            out[k] = v / UNITS[u][1]
    return out


def write_run(path: str | Path, ch: Mapping[str, np.ndarray], system: str = "si", title: str = "") -> Path:
    """Write channels (SI, SAE) as a TTC run file; the layout follows the suffix (.dat, .csv, .mat)."""
    path = Path(path)
    if system not in ("si", "uscs"):
        raise TireDataError(f"units: '{system}' is not 'si' or 'uscs'")
    units = SI if system == "si" else USCS
    vals = _to_units(ch, units)
    names = [k for k in CHANNELS if k in vals]
    suf = path.suffix.lower()
    if suf == ".mat":
        from scipy.io import savemat

        buf = io.BytesIO()
        d = {k: vals[k].reshape(-1, 1) for k in names}
        d["channel"] = {"name": np.array(names, dtype=object), "units": np.array([units[k] for k in names],
                                                                                  dtype=object)}
        d["source"] = title or "synthetic"
        savemat(buf, d)
        atomic_write_bytes(path, buf.getvalue())
        return path
    if suf not in (".dat", ".csv"):
        raise TireDataError(f"{path}: unknown run file type '{path.suffix}'; allowed: .dat, .csv, .mat")
    sep = "\t" if suf == ".dat" else ","
    buf = io.StringIO()
    buf.write((title or "synthetic TTC-layout run") + "\n")
    buf.write(sep.join(names) + "\n")
    buf.write(sep.join(units[k] for k in names) + "\n")
    np.savetxt(buf, np.column_stack([vals[k] for k in names]), fmt="%.6g", delimiter=sep)
    atomic_write_bytes(path, buf.getvalue().encode("ascii"))
    return path
