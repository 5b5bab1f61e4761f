"""Split a run into its sweeps: stretches of steady load, camber and pressure.

A TTC run steps the load (and camber, pressure) and sweeps the slip at each step. The steps are
found as the levels of each channel's histogram; a sample belongs to a level when it lies within
that channel's tolerance of it, otherwise it is a transition and dropped, as are samples below
`v_min` (the belt stopped). The first stretch is a warm-up when its conditions come back later in
the run (TTC conditions the tyre with sweeps at the first load before the measured sequence), or
when `warmup_s` says how long it is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import find_peaks

from .runfile import Run

# channel -> (histogram bin, assignment tolerance (absolute), relative tolerance)
TOLERANCES = {"Fz": (10.0, 60.0, 0.08), "gamma": (np.radians(0.1), np.radians(0.5), 0.0),
              "p": (500.0, 4000.0, 0.0)}
MIN_FRACTION = 0.02   # a level holds at least this share of the samples


@dataclass
class Sweep:
    """A stretch of one run at steady conditions (levels: SI, ISO)."""

    Fz: float
    gamma: float
    p: float
    run: Run

    def describe(self) -> str:
        return (f"Fz {self.Fz:.0f} N, IA {np.degrees(self.gamma):.1f} deg, P {self.p / 1e3:.0f} kPa: "
                f"{len(self.run)} samples")


def levels(x: np.ndarray, bin_w: float, tol: float, rel: float) -> np.ndarray:
    """Levels of a stepped signal: peaks of its histogram that hold at least MIN_FRACTION of it."""
    lo, hi = float(np.min(x)), float(np.max(x))
    if hi - lo < tol:
        return np.array([float(np.median(x))])
    nb = max(int(np.ceil((hi - lo) / bin_w)), 1)
    h, edges = np.histogram(x, bins=nb, range=(lo, hi + 1e-12 * max(1.0, abs(hi))))
    k = max(1, int(round(tol / bin_w)))
    hs = np.convolve(h, np.ones(k), mode="same")  # counts within one tolerance band
    pk, _ = find_peaks(np.concatenate([[0], hs, [0]]), distance=max(1, 2 * k), height=MIN_FRACTION * len(x))
    centres = 0.5 * (edges[:-1] + edges[1:])
    out = []
    for i in pk - 1:
        c = centres[i]
        near = x[np.abs(x - c) <= max(tol, rel * abs(c))]
        out.append(float(np.median(near)))
    return np.unique(np.round(out, 9))


def _assign(x: np.ndarray, lev: np.ndarray, tol: float, rel: float) -> np.ndarray:
    d = np.abs(x[:, None] - lev[None, :])
    idx = np.argmin(d, axis=1)
    ok = d[np.arange(len(x)), idx] <= np.maximum(tol, rel * np.abs(lev[idx]))
    return np.where(ok, idx, -1)


def split_sweeps(run: Run, v_min: float = 1.0, warmup_s: float | None = None) -> list[Sweep]:
    """The run's steady stretches in time order (transitions, standstill and warm-up dropped)."""
    n = len(run)
    keep = np.ones(n, dtype=bool)
    if run.V is not None:
        keep &= np.abs(run.V) >= v_min
    labels = np.zeros((n, 3), dtype=int)
    lev: dict[str, np.ndarray] = {}
    for j, name in enumerate(("Fz", "gamma", "p")):
        x = getattr(run, name)
        if x is None:
            lev[name] = np.array([0.0])
            continue
        bw, tol, rel = TOLERANCES[name]
        lev[name] = levels(x[keep] if keep.any() else x, bw, tol, rel)
        labels[:, j] = _assign(x, lev[name], tol, rel)
    keep &= np.all(labels >= 0, axis=1)
    if warmup_s is not None:
        keep &= run.t >= run.t[0] + warmup_s
    # contiguous stretches of one label
    key = labels[:, 0] * 1_000_000 + labels[:, 1] * 1000 + labels[:, 2]
    key = np.where(keep, key, -1)
    edges = np.flatnonzero(np.diff(key) != 0) + 1
    starts = np.concatenate([[0], edges])
    ends = np.concatenate([edges, [n]])
    segs = [(a, b, int(key[a])) for a, b in zip(starts, ends, strict=True) if key[a] >= 0 and b - a >= 10]
    if warmup_s is None and len(segs) > 1 and any(k == segs[0][2] for _, _, k in segs[1:]):
        segs = segs[1:]
    out = []
    for a, b, _ in segs:
        m = np.zeros(n, dtype=bool)
        m[a:b] = True
        lab = labels[a]
        out.append(Sweep(Fz=float(lev["Fz"][lab[0]]), gamma=float(lev["gamma"][lab[1]]),
                         p=float(lev["p"][lab[2]]), run=run.select(m)))
    return out
