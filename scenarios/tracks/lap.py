"""Lap KPIs and plots from the recorded signals of a lap run (plant + abs + driver).

Signals are looked up by `<component>.<variable>` as in the master's result CSV
(a numpy structured array or any mapping of name -> array). Definitions:

* Lap window: from the first sample to the first sample k_lap where
  `driver.lap_count` >= 1 (the whole run when the lap is not completed).
* `lap_time_s` = t[k_lap] - t[0]; None when the lap is not completed.
* `lap_completed` = a sample with `driver.lap_count` >= 1 exists.
* `off_track` = in the lap window, some wheel's contact patch (`plant.x_fl`,
  `plant.y_fl`, ... `plant.y_rr`) is farther from the centre line than the track
  edge on its side (w_left_m to the left, w_right_m to the right, interpolated).
* `max_lateral_error_m` = max |signed distance of the CG (`plant.x`, `plant.y`)
  from the centre line| in the lap window (computed here, not taken from the driver).
* `max_wheel_offset_m` = the largest wheel excursion beyond the edge (negative: the
  smallest margin to the edge) in the lap window.
* `abs_active_time_s` = total time (sum of t[k+1] - t[k]) over samples where any
  `abs.abs_active_*` is true, whole run.
* `wheel_lock_time_s` = total time where any `plant.slip_*` > 0.95 while
  `plant.v_x` > 2 m/s, whole run (as in co_sim.kpi).
* `min_speed_mps`, `mean_speed_mps` = min and time-average of `plant.v_x` in the
  lap window; `distance_m` = `plant.s`[k_lap] - `plant.s`[0].
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]

WHEELS = ("fl", "fr", "rl", "rr")
LOCK_SLIP = 0.95
LOCK_MIN_SPEED = 2.0
LAP_KPIS = ("lap_time_s", "lap_completed", "off_track", "max_lateral_error_m", "max_wheel_offset_m",
            "abs_active_time_s", "wheel_lock_time_s", "min_speed_mps", "mean_speed_mps", "distance_m")


@dataclass(frozen=True)
class TrackGeom:
    x: np.ndarray
    y: np.ndarray
    w_left: np.ndarray
    w_right: np.ndarray
    closed: bool


def read_track(path: str | os.PathLike, closed: bool | None = None) -> TrackGeom:
    """Reads a track CSV; closed when the end gap is at most 2.5 mean spacings (as the Driver decides)."""
    names = Path(path).read_text().splitlines()[0].split(",")
    a = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    col = {n.strip(): i for i, n in enumerate(names)}
    x, y = a[:, col["x_m"]], a[:, col["y_m"]]
    if closed is None:
        gap = np.hypot(x[-1] - x[0], y[-1] - y[0])
        closed = bool(gap <= 2.5 * np.mean(np.hypot(np.diff(x), np.diff(y))))
    return TrackGeom(x, y, a[:, col["w_left_m"]], a[:, col["w_right_m"]], closed)


def signed_offsets(tr: TrackGeom, px: np.ndarray, py: np.ndarray, chunk: int = 256) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance (+ left) of each point from the centre line and the edge distance on
    that side (linearly interpolated widths). Brute force over all segments, in chunks."""
    n = len(tr.x)
    idx = np.arange(n if tr.closed else n - 1)
    j = (idx + 1) % n
    ax, ay = tr.x[idx], tr.y[idx]
    ex, ey = tr.x[j] - ax, tr.y[j] - ay
    l2 = ex * ex + ey * ey
    off = np.empty(len(px))
    edge = np.empty(len(px))
    for a in range(0, len(px), chunk):
        qx, qy = px[a:a + chunk, None], py[a:a + chunk, None]
        u = np.clip(((qx - ax) * ex + (qy - ay) * ey) / l2, 0.0, 1.0)
        dx, dy = qx - ax - u * ex, qy - ay - u * ey
        d2 = dx * dx + dy * dy
        k = np.argmin(d2, axis=1)
        r = np.arange(len(k))
        uk = u[r, k]
        side = np.where(ex[k] * (qy[:, 0] - ay[k]) - ey[k] * (qx[:, 0] - ax[k]) >= 0.0, 1.0, -1.0)
        off[a:a + chunk] = side * np.sqrt(d2[r, k])
        wl = tr.w_left[idx[k]] + uk * (tr.w_left[j[k]] - tr.w_left[idx[k]])
        wr = tr.w_right[idx[k]] + uk * (tr.w_right[j[k]] - tr.w_right[idx[k]])
        edge[a:a + chunk] = np.where(side > 0, wl, wr)
    return off, edge


def _names(sig: Mapping[str, np.ndarray]) -> set[str]:
    names = getattr(getattr(sig, "dtype", None), "names", None)
    return set(names) if names else set(sig.keys())


def _time_where(mask: np.ndarray, t: np.ndarray) -> float:
    dt = np.diff(t)
    return float(np.sum(dt[mask[:-1]]))


def lap_kpis(sig: Mapping[str, np.ndarray], track: TrackGeom, decimate: int = 1) -> dict[str, float | bool | None]:
    """The lap KPIs above. `decimate` > 1 checks the off-track condition on every n-th sample only."""
    names = _names(sig)
    t = np.asarray(sig["time"], float)
    laps = np.asarray(sig["driver.lap_count"])
    done = np.nonzero(laps >= 1)[0]
    k_lap = int(done[0]) if len(done) else len(t) - 1
    win = slice(0, k_lap + 1)
    v = np.asarray(sig["plant.v_x"], float)
    out: dict[str, float | bool | None] = {"lap_completed": bool(len(done))}
    out["lap_time_s"] = float(t[k_lap] - t[0]) if len(done) else None
    cg_off, _ = signed_offsets(track, np.asarray(sig["plant.x"], float)[win], np.asarray(sig["plant.y"], float)[win])
    out["max_lateral_error_m"] = float(np.abs(cg_off).max())
    worst = -np.inf
    for w in WHEELS:
        px = np.asarray(sig[f"plant.x_{w}"], float)[win][::decimate]
        py = np.asarray(sig[f"plant.y_{w}"], float)[win][::decimate]
        off, edge = signed_offsets(track, px, py)
        worst = max(worst, float(np.max(np.abs(off) - edge)))
    out["max_wheel_offset_m"] = worst
    out["off_track"] = bool(worst > 0.0)
    active = np.zeros(len(t), bool)
    for w in WHEELS:
        if f"abs.abs_active_{w}" in names:
            active |= np.asarray(sig[f"abs.abs_active_{w}"]) > 0.5
    out["abs_active_time_s"] = _time_where(active, t)
    lock = np.zeros(len(t), bool)
    for w in WHEELS:
        lock |= np.asarray(sig[f"plant.slip_{w}"], float) > LOCK_SLIP
    out["wheel_lock_time_s"] = _time_where(lock & (v > LOCK_MIN_SPEED), t)
    out["min_speed_mps"] = float(v[win].min())
    tw = t[win]
    out["mean_speed_mps"] = float(np.trapezoid(v[win], tw) / (tw[-1] - tw[0])) if tw[-1] > tw[0] else float(v[0])
    s = np.asarray(sig["plant.s"], float)
    out["distance_m"] = float(s[k_lap] - s[0])
    return out


def plot_laps(runs: Mapping[str, Mapping[str, np.ndarray]], track: TrackGeom, out_dir: str | os.PathLike,
              title: str = "") -> list[Path]:
    """Track map coloured by speed with the points where ABS acted (one per run), and speed
    against distance of all runs overlaid. Returns the PNG paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    h = np.arctan2(np.gradient(track.y), np.gradient(track.x))
    for label, sig in runs.items():
        fig, ax = plt.subplots(figsize=(8, 7))
        for sgn, w in ((1, track.w_left), (-1, track.w_right)):
            ax.plot(track.x - sgn * np.sin(h) * w, track.y + sgn * np.cos(h) * w, color="0.6", lw=0.8)
        x, y, v = (np.asarray(sig[n], float) for n in ("plant.x", "plant.y", "plant.v_x"))
        sc = ax.scatter(x[::20], y[::20], c=v[::20] * 3.6, s=3, cmap="viridis")
        fig.colorbar(sc, ax=ax, label="speed [km/h]")
        names = _names(sig)
        active = np.zeros(len(x), bool)
        for w in WHEELS:
            if f"abs.abs_active_{w}" in names:
                active |= np.asarray(sig[f"abs.abs_active_{w}"]) > 0.5
        if active.any():
            ax.plot(x[active], y[active], "r.", ms=2, label="ABS active")
            ax.legend(loc="best")
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_title(f"{title} {label}".strip())
        p = out / f"track_map_{label.replace(' ', '_')}.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    fig, ax = plt.subplots(figsize=(10, 4))
    for label, sig in runs.items():
        s = np.asarray(sig["plant.s"], float)
        ax.plot(s - s[0], np.asarray(sig["plant.v_x"], float) * 3.6, lw=1, label=label)
    ax.set_xlabel("distance [m]")
    ax.set_ylabel("speed [km/h]")
    ax.grid(True, alpha=0.3)
    ax.legend()
    ax.set_title(title)
    p = out / "speed_vs_distance.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    paths.append(p)
    return paths


# ---------------------------------------------------------------- lap runs
# A stand-in for co_sim's master until it runs a `driver` component: the same
# Gauss-Seidel order at the controller rate h (plant outputs at t_k -> driver and
# controller, which step [t_k, t_k+1]; their commands -> plant, which steps
# [t_k, t_k+1]), a uniform road friction scale, and the same column names.
PLANT_TO_DRIVER = ("x", "y", "psi", "v_x", "s")
DRIVER_TO_PLANT = ("p_master", "steer", "T_drive_rl", "T_drive_rr")
SENSORS = tuple(f"omega_{w}" for w in WHEELS) + ("a_x",) + tuple(f"p_{w}" for w in WHEELS)


def _slave(fmu: Path, name: str) -> tuple[object, dict[str, object]]:
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu))
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu)), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=name)
    s.instantiate()
    return s, {v.name: v for v in md.modelVariables}


def _set(slave: object, variables: Mapping[str, object], values: Mapping[str, object], comp: str) -> None:
    for k, val in values.items():
        if k not in variables:
            raise KeyError(f"{comp} has no variable '{k}'")
        v = variables[k]
        vr = [v.valueReference]
        if v.type == "Real":
            slave.setReal(vr, [float(val)])
        elif v.type in ("Integer", "Enumeration"):
            slave.setInteger(vr, [int(val)])
        elif v.type == "Boolean":
            slave.setBoolean(vr, [bool(val)])
        else:
            slave.setString(vr, [str(val)])


def run_lap(params: Mapping[str, Mapping[str, object]], mu_road: float = 1.0, h: float = 1e-3, t_max: float = 120.0,
            fmus: str | os.PathLike = ROOT / "fmus", stop_after_lap: bool = True) -> dict[str, np.ndarray]:
    """Runs plant + abs + driver; `params` maps component -> {parameter: value}. Returns
    columns `time`, `plant.*`, `driver.*`, `abs.*` (one row per t_k, as the master records)."""
    fmus = Path(fmus)
    comps = {"plant": "VehiclePlant", "abs": "AbsController", "driver": "Driver"}
    sl, var = {}, {}
    try:
        for c, ident in comps.items():
            sl[c], var[c] = _slave(fmus / f"{ident}.fmu", c)
        for c in comps:
            sl[c].setupExperiment(startTime=0.0)
            _set(sl[c], var[c], params.get(c, {}), c)
        v0 = float(params.get("plant", {}).get("v0", var["plant"]["v0"].start))
        _set(sl["driver"], var["driver"], {"v_x": v0}, "driver")
        for c in comps:
            sl[c].enterInitializationMode()
        for c in comps:
            sl[c].exitInitializationMode()
        p_out = [n for n, v in var["plant"].items() if v.causality == "output" and v.type == "Real"]
        d_out = [n for n, v in var["driver"].items() if v.causality == "output" and v.type == "Real"]
        a_out = [n for n, v in var["abs"].items() if v.causality == "output" and v.type == "Real"]
        a_bool = [n for n, v in var["abs"].items() if v.causality == "output" and v.type == "Boolean"]
        vr = {c: {n: v.valueReference for n, v in var[c].items()} for c in comps}
        p_out_vr = [vr["plant"][n] for n in p_out]
        d_out_vr = [vr["driver"][n] for n in d_out]
        a_out_vr = [vr["abs"][n] for n in a_out]
        a_bool_vr = [vr["abs"][n] for n in a_bool]
        lap_vr = [vr["driver"]["lap_count"]]
        ip = [p_out.index(n) for n in PLANT_TO_DRIVER]
        isens = [p_out.index(n) for n in SENSORS]
        idrv = [d_out.index(n) for n in DRIVER_TO_PLANT]
        ivalve = [a_out.index(f"u_valve_{w}") for w in WHEELS]
        d_in_vr = [vr["driver"][n] for n in PLANT_TO_DRIVER]
        a_in_vr = [vr["abs"][n] for n in SENSORS + ("p_master",)]
        p_in_vr = [vr["plant"][n] for n in DRIVER_TO_PLANT + tuple(f"u_valve_{w}" for w in WHEELS)
                   + tuple(f"mu_{w}" for w in WHEELS)]
        mu = [float(mu_road)] * 4
        n_max = int(round(t_max / h)) + 1
        rows = []
        t = 0.0
        for k in range(n_max):
            t = k * h
            y = sl["plant"].getReal(p_out_vr)
            sl["driver"].setReal(d_in_vr, [y[i] for i in ip])
            sl["driver"].doStep(t, h)
            d = sl["driver"].getReal(d_out_vr)
            lap_count = sl["driver"].getInteger(lap_vr)[0]
            sl["abs"].setReal(a_in_vr, [y[i] for i in isens] + [d[idrv[0]]])
            sl["abs"].doStep(t, h)
            a = sl["abs"].getReal(a_out_vr)
            b = sl["abs"].getBoolean(a_bool_vr)
            rows.append([t, *y, *d, lap_count, *a, *(float(x) for x in b)])
            speed = math.hypot(y[p_out.index("v_x")], y[p_out.index("v_y")])
            if (stop_after_lap and lap_count >= 1) or (lap_count >= 1 and speed < 0.1):
                break
            sl["plant"].setReal(p_in_vr, [d[i] for i in idrv] + [a[i] for i in ivalve] + mu)
            status = sl["plant"].doStep(t, h)
            if status not in (None, 0):
                raise RuntimeError(f"plant.doStep at t = {t:g} s returned {status}")
    finally:
        for s in sl.values():
            try:
                s.terminate()
            except Exception:  # noqa: BLE001 - freeing must go on after a failed step
                pass
            s.freeInstance()
    names = (["time"] + [f"plant.{n}" for n in p_out] + [f"driver.{n}" for n in d_out] + ["driver.lap_count"]
             + [f"abs.{n}" for n in a_out] + [f"abs.{n}" for n in a_bool])
    arr = np.asarray(rows, float)
    return {n: arr[:, i] for i, n in enumerate(names)}


def wet_scale(surface: str) -> float:
    """Friction scale of a named surface relative to dry asphalt (co_sim's MF mapping)."""
    from co_sim.road import burckhardt_peak

    return burckhardt_peak(surface)[0] / burckhardt_peak("dry_asphalt")[0]


def load_lap_scenario(path: str | os.PathLike) -> dict[str, object]:
    """Reads the subset of co_sim's scenario format a lap needs: v0_kmh, [abs] enabled,
    [road] segments (one uniform surface: a name or a friction scale), [stop] t_max,
    [parameters] "<component>.<variable>" (relative *_file paths from the file's folder)."""
    p = Path(path)
    with open(p, "rb") as f:
        d = tomllib.load(f)
    known = {"name", "description", "system", "v0_kmh", "abs", "road", "stop", "parameters"}
    bad = set(d) - known
    if bad:
        raise ValueError(f"{p}: unknown key(s) {', '.join(sorted(bad))}; allowed: {', '.join(sorted(known))}")
    params: dict[str, dict[str, object]] = {"plant": {}, "abs": {}, "driver": {}}
    for key, val in d.get("parameters", {}).items():
        comp, _, var = key.partition(".")
        if comp not in params or not var:
            raise ValueError(f"{p}: key 'parameters.{key}': expected <plant|abs|driver>.<variable>")
        if var.endswith("_file") and isinstance(val, str) and not Path(val).is_absolute():
            val = str((p.parent / val).resolve())
        params[comp][var] = val
    v0 = float(d.get("v0_kmh", 36.0)) / 3.6
    params["plant"]["v0"] = v0
    params["driver"].setdefault("v0", v0)
    params["abs"]["abs_enabled"] = bool(d.get("abs", {}).get("enabled", True))
    segs = d.get("road", {}).get("segments", [{"surface": "dry_asphalt"}])
    if len(segs) != 1:
        raise ValueError(f"{p}: key 'road.segments': a lap takes one uniform surface here")
    surf = segs[0].get("surface", "dry_asphalt")
    mu = float(surf) if isinstance(surf, (int, float)) else wet_scale(surf)
    return {"name": d.get("name", p.stem), "params": params, "mu_road": mu,
            "t_max": float(d.get("stop", {}).get("t_max", 120.0)),
            "track": params["driver"].get("track_file", "fsg.csv")}


def _track_path(name: str) -> Path:
    p = Path(name)
    return p if p.is_absolute() else ROOT / "src" / "driver_c" / "resources" / p


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Run a lap scenario with and without ABS; KPI table, kpi.json, plots.")
    ap.add_argument("scenario", type=Path)
    ap.add_argument("--out", type=Path, default=None, help="output folder [out/<scenario stem>]")
    a = ap.parse_args(argv)
    scn = load_lap_scenario(a.scenario)
    out = a.out or ROOT / "out" / a.scenario.stem
    track = read_track(_track_path(str(scn["track"])))
    runs, kpis = {}, {}
    for label, on in (("ABS", True), ("no ABS", False)):
        params = {c: dict(v) for c, v in scn["params"].items()}
        params["abs"]["abs_enabled"] = on
        t0 = time.perf_counter()
        sig = run_lap(params, scn["mu_road"], t_max=scn["t_max"])
        wall = time.perf_counter() - t0
        runs[label] = sig
        kpis[label] = lap_kpis(sig, track, decimate=5)
        kpis[label]["real_time_factor"] = float(sig["time"][-1] / wall)
    out.mkdir(parents=True, exist_ok=True)
    (out / "kpi.json").write_text(json.dumps(kpis, indent=2) + "\n")
    print(f"{scn['name']}: {'':<20}{'ABS':>12}{'no ABS':>12}")
    for k in (*LAP_KPIS, "real_time_factor"):
        cells = [kpis[lbl][k] for lbl in ("ABS", "no ABS")]
        txt = [f"{c:12.3f}" if isinstance(c, float) else f"{c!s:>12}" for c in cells]
        print(f"  {k:<28}{txt[0]}{txt[1]}")
    for p in plot_laps(runs, track, out, title=str(scn["name"])):
        print(f"wrote {p}")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    raise SystemExit(main())
