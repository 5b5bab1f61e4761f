"""Fit errors per load (RMS and largest error, against the data) and plots of data against fit."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .dataset import FitData
from .mf import peak_braking

Curve = Callable[[np.ndarray, np.ndarray], np.ndarray]  # (slip, Fz) -> force [N]


@dataclass
class LoadError:
    direction: str
    Fz: float
    n: int
    rms: float          # [N]
    peak_err: float     # largest |fit - data| [N]
    rel_rms: float      # rms / force range of the data at this load
    mu_peak: float      # fit: peak braking friction (longitudinal) or peak |Fy|/Fz (lateral)
    slip_peak: float    # fit: slip magnitude at that peak (kappa, or alpha [rad])
    data_peak: float    # data: the same peak from 0.01-wide slip bins (median of each bin)


def _data_peak(slip: np.ndarray, f_n: np.ndarray, lateral: bool) -> float:
    w = np.radians(0.5) if lateral else 0.01
    b = np.round(slip / w).astype(int)
    best = 0.0
    for k in np.unique(b):
        m = b == k
        if m.sum() >= 3:
            best = max(best, float(np.median(np.abs(f_n[m]) if lateral else -f_n[m])))
    return best


def _lat_peak(f: Curve, fz: float) -> tuple[float, float]:
    a = np.radians(np.linspace(-20, 20, 4001))
    y = np.abs(f(a, np.full_like(a, fz))) / fz
    i = int(np.argmax(y))
    return float(y[i]), float(abs(a[i]))


def load_errors(data: FitData, fx: Curve | None, fy: Curve | None, braking_only: bool = False) -> list[LoadError]:
    """Per load and direction; braking_only: the longitudinal rows over braking slip only (Burckhardt)."""
    out = []
    for direction, d, f in (("long", data.long, fx), ("lat", data.lat, fy)):
        if f is None or len(d.F) == 0:
            continue
        for i, fz in enumerate(data.loads):
            m = d.level == i
            if braking_only and direction == "long":
                m = m & (d.slip < 0)
            if not m.any():
                continue
            e = f(d.slip[m], d.Fz[m]) - d.F[m]
            rng = float(np.ptp(d.F[m])) or 1.0
            lat = direction == "lat"
            mu, sp = _lat_peak(f, fz) if lat else peak_braking(f, fz)
            out.append(LoadError(direction, float(fz), int(m.sum()), float(np.sqrt(np.mean(e ** 2))),
                                 float(np.max(np.abs(e))), float(np.sqrt(np.mean(e ** 2))) / rng, mu, sp,
                                 _data_peak(d.slip[m], d.F[m] / d.Fz[m], lat)))
    return out


def format_errors(rows: list[LoadError]) -> str:
    head = (f"{'dir':<5} {'Fz [N]':>7} {'n':>6} {'RMS [N]':>8} {'max [N]':>8} {'RMS/range':>9} "
            f"{'mu_peak':>8} {'slip_peak':>9} {'data peak':>9}")
    lines = [head, "-" * len(head)]
    for r in rows:
        sp = f"{np.degrees(r.slip_peak):.2f} deg" if r.direction == "lat" else f"{r.slip_peak:.4f}"
        lines.append(f"{r.direction:<5} {r.Fz:7.0f} {r.n:6d} {r.rms:8.1f} {r.peak_err:8.1f} {100 * r.rel_rms:8.2f}% "
                     f"{r.mu_peak:8.4f} {sp:>9} {r.data_peak:9.4f}")
    return "\n".join(lines)


def plot_fit(data: FitData, fx: Curve | None, fy: Curve | None, out_dir: Path, name: str) -> list[Path]:
    """One PNG per direction, one panel per load: data points and the fitted curve."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for direction, d, f in (("long", data.long, fx), ("lat", data.lat, fy)):
        if f is None or len(d.F) == 0:
            continue
        used = [i for i in range(len(data.loads)) if np.any(d.level == i)]
        fig, axs = plt.subplots(1, len(used), figsize=(4 * len(used), 3.4), squeeze=False, sharey=True)
        for ax, i in zip(axs[0], used, strict=True):
            m = d.level == i
            x = np.degrees(d.slip[m]) if direction == "lat" else d.slip[m]
            ax.plot(x, d.F[m], ".", ms=1.5, color="0.6", label="data")
            s = np.linspace(d.slip[m].min(), d.slip[m].max(), 400)
            ax.plot(np.degrees(s) if direction == "lat" else s, f(s, np.full_like(s, data.loads[i])), "C0",
                    label=name)
            ax.set_title(f"Fz = {data.loads[i]:.0f} N")
            ax.set_xlabel("slip angle [deg]" if direction == "lat" else "slip ratio [1]")
            ax.grid(True, alpha=0.3)
        axs[0][0].set_ylabel("Fy [N] (ISO)" if direction == "lat" else "Fx [N]")
        axs[0][0].legend(loc="best", fontsize=8)
        fig.tight_layout()
        p = out_dir / f"{name}_{direction}.png"
        tmp = p.with_name(f".{p.name}.tmp.png")
        fig.savefig(tmp, dpi=110)
        plt.close(fig)
        tmp.replace(p)
        written.append(p)
    return written

