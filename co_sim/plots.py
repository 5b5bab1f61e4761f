"""PNG plots of braking runs (matplotlib, Agg backend).

Per run: `speeds.png` (vehicle speed, the controller's estimate, wheel speeds
omega R), `slip.png` (true and estimated slip, target and tyre-optimum band),
`pressures.png` (master, caliper and reference pressures, valve commands),
`friction.png` (friction used |Fx|/Fz against slip with the tyre's mu-slip
curve). For several runs: `overlay.png` (ABS versus none: speed, distance,
deceleration, slip of the front-left wheel).
Laps: `track_map_<run>.png` (the track's edges, the car's path coloured by
speed, red dots where the ABS acted) per run and `speed_vs_distance.png`
(speed against distance of all runs overlaid).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .kpi import Track, abs_active  # noqa: E402
from .results import atomic_write_bytes  # noqa: E402
from .road import BURCKHARDT, TIRE_MODELS, burckhardt_mu  # noqa: E402
from .signals import WHEELS  # noqa: E402

COLORS = {"fl": "tab:blue", "fr": "tab:orange", "rl": "tab:green", "rr": "tab:red"}


def _has(d: np.ndarray, name: str) -> bool:
    return name in (d.dtype.names or ())


def _save(fig: plt.Figure, path: Path) -> Path:
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())
    return path


def plot_run(d: np.ndarray, out_dir: str | os.PathLike, title: str = "", meta: Mapping | None = None) -> list[Path]:
    """The four per-run figures into out_dir (each one whose signals were recorded); returns their paths."""
    meta = meta or {}
    out = Path(out_dir)
    paths = []
    for need, fig in ((_NEED_SPEEDS, _fig_speeds), (_NEED_SLIP, _fig_slip), (_NEED_PRESSURES, _fig_pressures),
                      (_NEED_FRICTION, _fig_friction)):
        if all(_has(d, n) for n in need):
            paths.append(fig(d, out, title, meta))
    return paths


_NEED_SPEEDS = ("time", "plant.v_x")
_NEED_SLIP = ("time", *(f"plant.slip_{w}" for w in WHEELS))
_NEED_PRESSURES = ("time", "plant.p_master", *(f"plant.{q}_{w}" for q in ("p", "u_valve") for w in WHEELS))
_NEED_FRICTION = tuple(f"plant.{q}_{w}" for q in ("slip", "Fx", "Fz") for w in WHEELS)


def _fig_speeds(d: np.ndarray, out: Path, title: str, meta: Mapping) -> Path:
    t = d["time"]
    r = float(meta.get("wheel_radius", 0.229))
    fig, ax = plt.subplots(figsize=(9, 5))
    ax.plot(t, d["plant.v_x"] * 3.6, "k", lw=2, label="vehicle v_x")
    if _has(d, "abs.v_ref"):
        ax.plot(t, d["abs.v_ref"] * 3.6, "k--", lw=1, label="estimate v_ref")
    for w in WHEELS:
        if _has(d, f"plant.omega_{w}"):
            ax.plot(t, d[f"plant.omega_{w}"] * r * 3.6, color=COLORS[w], lw=0.8, label=f"wheel {w} (omega R)")
    ax.set(xlabel="time [s]", ylabel="speed [km/h]", title=f"{title}: vehicle and wheel speeds")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, out / "speeds.png")


def _fig_slip(d: np.ndarray, out: Path, title: str, meta: Mapping) -> Path:
    t = d["time"]
    fig, ax = plt.subplots(figsize=(9, 5))
    peaks = [d[f"plant.slip_peak_{w}"] for w in WHEELS if _has(d, f"plant.slip_peak_{w}")]
    if peaks:
        ax.fill_between(t, np.min(peaks, axis=0), np.max(peaks, axis=0), color="0.8", label="tyre slip at peak")
    if "slip_target" in meta:
        ax.axhline(float(meta["slip_target"]), color="k", ls=":", label="slip target")
    for w in WHEELS:
        ax.plot(t, d[f"plant.slip_{w}"], color=COLORS[w], lw=1, label=f"true {w}")
        if _has(d, f"abs.slip_est_{w}"):
            ax.plot(t, d[f"abs.slip_est_{w}"], color=COLORS[w], lw=0.7, ls="--", label=f"estimate {w}")
    ax.set(xlabel="time [s]", ylabel="longitudinal slip [1]", ylim=(-0.05, 1.05),
           title=f"{title}: true and estimated slip")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    return _save(fig, out / "slip.png")


def _fig_pressures(d: np.ndarray, out: Path, title: str, meta: Mapping) -> Path:
    t = d["time"]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    a1.plot(t, d["plant.p_master"] / 1e5, "k", lw=2, label="master cylinder")
    for w in WHEELS:
        a1.plot(t, d[f"plant.p_{w}"] / 1e5, color=COLORS[w], lw=1, label=f"caliper {w}")
        if _has(d, f"abs.p_ref_{w}"):
            a1.plot(t, d[f"abs.p_ref_{w}"] / 1e5, color=COLORS[w], lw=0.7, ls="--", label=f"reference {w}")
        a2.plot(t, d[f"plant.u_valve_{w}"], color=COLORS[w], lw=0.8, label=w)
    a1.set(ylabel="pressure [bar]", title=f"{title}: brake pressures and valve commands")
    a2.set(xlabel="time [s]", ylabel="valve command [1]\n(+1 apply, 0 hold, -1 dump)", ylim=(-1.1, 1.1))
    for a in (a1, a2):
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7, ncol=2)
    return _save(fig, out / "pressures.png")


def _fig_friction(d: np.ndarray, out: Path, title: str, meta: Mapping) -> Path:
    fig, ax = plt.subplots(figsize=(8, 5))
    for w in WHEELS:
        fz = np.maximum(d[f"plant.Fz_{w}"], 1.0)
        ax.plot(d[f"plant.slip_{w}"], np.abs(d[f"plant.Fx_{w}"]) / fz, ".", ms=1.5, color=COLORS[w],
                label=f"used {w}")
    ref = meta.get("road_reference")
    s = np.linspace(0, 1, 200)
    if int(meta.get("tire_model", TIRE_MODELS["mf"])) == TIRE_MODELS["burckhardt"] and ref in BURCKHARDT:
        ax.plot(s, burckhardt_mu(ref, s), "k", lw=1.5, label=f"Burckhardt {ref}")
    for w in WHEELS:
        if _has(d, f"plant.mu_peak_{w}"):
            ax.plot(d[f"plant.slip_peak_{w}"], d[f"plant.mu_peak_{w}"], "x", ms=3, color=COLORS[w], alpha=0.3)
    ax.plot([], [], "kx", label="tyre peak (slip_peak, mu_peak)")
    ax.set(xlabel="longitudinal slip [1]", ylabel="|Fx| / Fz [1]", xlim=(-0.02, 1.02),
           title=f"{title}: friction used against the mu-slip curve")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    return _save(fig, out / "friction.png")


def plot_overlay(runs: Mapping[str, np.ndarray], out_dir: str | os.PathLike, title: str = "") -> Path:
    """ABS-versus-none (or any set of runs) on shared axes."""
    fig, axs = plt.subplots(2, 2, figsize=(11, 7))
    for label, d in runs.items():
        t = d["time"]
        axs[0, 0].plot(t, d["plant.v_x"] * 3.6, label=label)
        axs[0, 1].plot(t, d["plant.s"], label=label)
        axs[1, 0].plot(t, -d["plant.a_x"], lw=0.8, label=label)
        axs[1, 1].plot(t, d["plant.slip_fl"], lw=0.8, label=label)
    axs[0, 0].set(ylabel="speed [km/h]")
    axs[0, 1].set(ylabel="distance [m]")
    axs[1, 0].set(xlabel="time [s]", ylabel="deceleration [m/s2]")
    axs[1, 1].set(xlabel="time [s]", ylabel="slip front left [1]")
    for a in axs.flat:
        a.grid(True, alpha=0.3)
        a.legend(fontsize=8)
    fig.suptitle(f"{title}: overlay".strip(": "))
    return _save(fig, Path(out_dir) / "overlay.png")


def _file_label(label: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in label)


def plot_laps(runs: Mapping[str, np.ndarray], track: Track, out_dir: str | os.PathLike,
              title: str = "") -> list[Path]:
    """Track map coloured by speed with the points where ABS acted (one per run), and speed
    against distance of all runs overlaid. Returns the PNG paths."""
    out = Path(out_dir)
    paths = []
    hd = np.arctan2(np.gradient(track.y), np.gradient(track.x))
    for label, d in runs.items():
        fig, ax = plt.subplots(figsize=(8, 7))
        for sgn, w in ((1, track.w_left), (-1, track.w_right)):
            ax.plot(track.x - sgn * np.sin(hd) * w, track.y + sgn * np.cos(hd) * w, color="0.6", lw=0.8)
        x, y, v = d["plant.x"], d["plant.y"], d["plant.v_x"]
        step = max(1, len(x) // 3000)
        sc = ax.scatter(x[::step], y[::step], c=v[::step] * 3.6, s=3, cmap="viridis")
        fig.colorbar(sc, ax=ax, label="speed [km/h]")
        act = abs_active(d)
        if act.any():
            ax.plot(x[act], y[act], "r.", ms=2, label="ABS active")
            ax.legend(loc="best")
        ax.set_aspect("equal")
        ax.set(xlabel="x [m]", ylabel="y [m]", title=f"{title} {label}: track map".strip())
        paths.append(_save(fig, out / f"track_map_{_file_label(label)}.png"))
    fig, ax = plt.subplots(figsize=(10, 4))
    for label, d in runs.items():
        s = d["plant.s"]
        ax.plot(s - s[0], d["plant.v_x"] * 3.6, lw=1, label=label)
    ax.set(xlabel="distance [m]", ylabel="speed [km/h]", title=f"{title}: speed against distance".strip(": "))
    ax.grid(True, alpha=0.3)
    ax.legend()
    paths.append(_save(fig, out / "speed_vs_distance.png"))
    return paths
