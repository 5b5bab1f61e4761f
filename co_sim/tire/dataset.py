"""Fit data from run files: the pure-slip samples at zero camber and the nominal pressure, grouped
by load level (levels of different runs within 8 % are one load)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import TireDataError
from .runfile import Run, read_run
from .sweeps import Sweep, split_sweeps

GAMMA_ZERO = np.radians(0.25)   # |camber level| below this counts as zero
ALPHA_PURE = np.radians(0.5)    # longitudinal sweeps: |slip angle| below this
KAPPA_PURE = 0.01               # cornering sweeps: |slip ratio| below this
MIN_POINTS = 50                 # per load and direction


@dataclass
class Pure:
    """Samples of one direction: slip (kappa, or alpha [rad]), load Fz, force F, load-level index,
    and the other direction's slip and force as measured (near zero in a pure sweep)."""

    slip: np.ndarray
    Fz: np.ndarray
    F: np.ndarray
    level: np.ndarray
    slip2: np.ndarray
    F2: np.ndarray

    @staticmethod
    def empty() -> Pure:
        z = np.zeros(0)
        return Pure(z, z, z, np.zeros(0, dtype=int), z, z)


@dataclass
class FitData:
    loads: np.ndarray                      # load levels [N]
    long: Pure
    lat: Pure
    pressure: float                        # [Pa], 0 when the runs have no P channel
    speed: float                           # median belt speed [m/s], 0 when unknown
    radius: float                          # unloaded radius from RL(Fz) [m], 0 when unknown
    sources: list[str] = field(default_factory=list)
    dropped: dict[str, int] = field(default_factory=dict)

    def check(self, need_lat: bool) -> None:
        for name, d in (("longitudinal", self.long), ("lateral", self.lat)):
            if name == "lateral" and not need_lat:
                continue
            if len(d.F) == 0:
                raise TireDataError(f"no {name} pure-slip samples at zero camber and "
                                    f"{self.pressure / 1e3:.0f} kPa in {', '.join(self.sources)}")
            for i, fz in enumerate(self.loads):
                n = int(np.sum(d.level == i))
                if 0 < n < MIN_POINTS:
                    raise TireDataError(f"load {fz:.0f} N: {n} {name} points, at least {MIN_POINTS} needed "
                                        "(a short sweep; drop that load or add data)")


def _or0(x: np.ndarray | None, m: np.ndarray) -> np.ndarray:
    return x[m] if x is not None else np.zeros(int(m.sum()))


def _group_loads(levels: list[float]) -> np.ndarray:
    out: list[list[float]] = []
    for x in sorted(levels):
        if out and abs(x - np.mean(out[-1])) <= 0.08 * x:
            out[-1].append(x)
        else:
            out.append([x])
    return np.array([float(np.mean(g)) for g in out])


def build(paths: Sequence[str | Path], axes: str = "sae", pressure: float | None = None,
          warmup_s: float | None = None) -> FitData:
    """Read the runs, split them into sweeps and keep the pure-slip samples the fits use."""
    if not paths:
        raise TireDataError("no run files given")
    runs: list[Run] = [read_run(p, axes) for p in paths]
    sweeps: list[Sweep] = []
    for r in runs:
        sw = split_sweeps(r, warmup_s=warmup_s)
        if not sw:
            raise TireDataError(f"{r.source}: no steady load/camber/pressure stretch found")
        sweeps += sw
    zero = [s for s in sweeps if abs(s.gamma) < GAMMA_ZERO]
    if not zero:
        raise TireDataError(f"no sweeps at zero camber in {', '.join(r.source for r in runs)} "
                            f"(camber levels: {sorted({round(float(np.degrees(s.gamma)), 1) for s in sweeps})} deg)")
    have_p = [s for s in zero if s.run.p is not None]
    p_used = 0.0
    if have_p:
        plev = _group_loads([s.p for s in have_p])  # same 8 % grouping
        if pressure is None:
            counts = [sum(len(s.run) for s in have_p if abs(s.p - q) <= 0.08 * q) for q in plev]
            p_used = float(plev[int(np.argmax(counts))])
        else:
            near = plev[np.argmin(np.abs(plev - pressure))]
            if abs(near - pressure) > 0.03 * pressure:
                raise TireDataError(f"pressure {pressure / 1e3:.0f} kPa: not in the runs "
                                    f"(levels: {', '.join(f'{q / 1e3:.0f}' for q in plev)} kPa)")
            p_used = float(near)
        zero = [s for s in zero if s.run.p is None or abs(s.p - p_used) <= 0.03 * p_used]
    loads = _group_loads([s.Fz for s in zero])

    def level(fz: float) -> int:
        return int(np.argmin(np.abs(loads - fz)))

    parts: dict[str, list[tuple[np.ndarray, ...]]] = {"long": [], "lat": []}
    for s in zero:
        r, lv = s.run, level(s.Fz)
        if r.kappa is not None and r.Fx is not None:
            m = (np.abs(r.alpha) < ALPHA_PURE) if r.alpha is not None else np.ones(len(r), dtype=bool)
            if m.any() and np.ptp(r.kappa[m]) > 0.05:  # a slip-ratio sweep, not a cornering one
                parts["long"].append((r.kappa[m], r.Fz[m], r.Fx[m], np.full(int(m.sum()), lv),
                                      _or0(r.alpha, m), _or0(r.Fy, m)))
        if r.alpha is not None and r.Fy is not None:
            m = (np.abs(r.kappa) < KAPPA_PURE) if r.kappa is not None else np.ones(len(r), dtype=bool)
            if m.any() and np.ptp(r.alpha[m]) > np.radians(3.0):
                parts["lat"].append((r.alpha[m], r.Fz[m], r.Fy[m], np.full(int(m.sum()), lv),
                                     _or0(r.kappa, m), _or0(r.Fx, m)))

    def pure(k: str) -> Pure:
        if not parts[k]:
            return Pure.empty()
        a = [np.concatenate(x) for x in zip(*parts[k], strict=True)]
        return Pure(a[0], a[1], a[2], a[3].astype(int), a[4], a[5])

    speed = float(np.median(np.concatenate([r.V for r in runs if r.V is not None]))) if any(
        r.V is not None for r in runs) else 0.0
    radius = 0.0
    rl = [(r.Fz, r.RL) for r in runs if r.RL is not None]
    if rl:
        fz = np.concatenate([a for a, _ in rl])
        rr = np.concatenate([b for _, b in rl])
        if np.ptp(fz) > 100:
            radius = float(np.polyval(np.polyfit(fz, rr, 1), 0.0))
    return FitData(loads=loads, long=pure("long"), lat=pure("lat"), pressure=p_used, speed=speed, radius=radius,
                   sources=[r.source for r in runs],
                   dropped={"sweeps": len(sweeps), "used": len(zero)})
