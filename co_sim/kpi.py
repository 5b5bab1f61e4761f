"""Key performance indicators of a braking run (straight, in a turn or trail braking).

All KPIs are computed from the recorded signals only (sample times `time`,
plant outputs and inputs, controller outputs). Indices below refer to samples.
The vehicle speed is v = sqrt(v_x^2 + v_y^2) of the plant's body-frame
velocity (equal to v_x while the car runs straight; a car that spins still
moves although its v_x passes zero).

* v0 = v at the first sample.
* Brake onset k_on: the first sample where the driver's master-cylinder pressure
  `plant.p_master` is above zero (0 when the driver never brakes).
* Stop k_stop: the first sample at or after k_on where v < v_stop
  (0.1 m/s by default); if the vehicle never gets there, the last sample and
  `stopped` = false.
* Window [k_a, k_b]: k_a is the first sample where v <= 0.9 v0, k_b the first
  sample at or after k_a where v <= 0.1 v0 (the last sample if none).
  Integrals over the window are trapezoidal in time.

KPIs:

* `stopping_distance_m` = s[k_stop] - s[k_on] (`plant.s`, distance travelled).
* `stopping_time_s` = t[k_stop] - t[k_on].
* `mean_decel_mps2` = (v[k_a] - v[k_b]) / (t[k_b] - t[k_a]).
* `adhesion_utilisation` = integral over the window of sum_i |Fx_i| divided by
  the integral over the window of sum_i mu_peak_i Fz_i (i = the four wheels;
  1.0 means every tyre used all the friction it had, all the time).
* `combined_utilisation` = the same with the combined tyre force: integral over
  the window of sum_i sqrt(Fx_i^2 + Fy_i^2) divided by the integral over the
  window of sum_i mu_peak_i Fz_i (`plant.Fx_*`, `plant.Fy_*`; in a turn it
  counts the friction spent on cornering too).
* `slip_rms_error` = RMS over the window samples and the ABS-controlled wheels
  of (`slip_i` - `slip_peak_i`). The ABS-controlled wheels are those whose
  `abs.abs_active_i` is true at any window sample; when there is none (ABS off
  or never active), all four wheels.
* `wheel_lock_time_s` = total time during which any wheel has slip > 0.95 while
  v > 2 m/s: the sum of t[k+1] - t[k] over samples k meeting both conditions.
* `yaw_deviation_deg` = max over k_on..k_stop of |psi[k] - psi_ref[k]| in degrees:
  the deviation of the yaw angle from the yaw the steering asks for, a
  neutral-steer kinematic reference psi_ref[k] = psi[k_on] + integral from
  t[k_on] to t[k] of v_x delta / L dt (trapezoidal over the samples), with delta
  the plant's steering input `plant.steer` (front road-wheel angle; 0 when the
  signal is not recorded) and L the wheelbase (`compute_kpis(wheelbase=...)`,
  the plant's parameter `wheelbase`, 1.57 m by default). With delta = 0 it is
  max |psi[k] - psi[k_on]|, the yaw angle. A car whose ABS keeps it steerable
  follows psi_ref; one with locked front wheels ploughs straight on and deviates.
* `yaw_angle_deg` = max over k_on..k_stop of |psi[k] - psi[k_on]| in degrees
  (the raw yaw angle, for information: in a turn it grows with steerability).
* `sideslip_max_deg` = max over k_on..k_stop of |beta[k]| in degrees, the body
  sideslip angle beta = atan2(v_y, v_x), over the samples with v > 1 m/s only
  (near standstill beta is meaningless); NaN when there is no such sample.
* `lateral_deviation_m` = max over k_on..k_stop of the distance from the line
  through (x, y)[k_on] along heading psi[k_on]:
  |-(x - x_on) sin(psi_on) + (y - y_on) cos(psi_on)|.
* `valve_switches` = number of changes of the discrete valve state over the whole
  run, summed over the four wheels, of the controller command `abs.u_valve_i`,
  state = apply (u > 1/3), hold (|u| <= 1/3), dump (u < -1/3).

Also reported: `v0_mps`, `brake_onset_s`, `stopped`.

Lap KPIs (`compute_lap_kpis`, a scenario with driver mode 2, on its track file:
a centre line x_m, y_m with widths w_left_m, w_right_m, closed when the gap
between its ends is at most 2.5 mean point spacings, as the Driver decides):

* Lap window: from the first sample to k_lap, the first sample where
  `driver.lap_count` >= the scenario's laps (the whole run when not reached).
* `lap_completed` = such a sample exists; `lap_time_s` = t[k_lap] - t[0]
  (None when not completed); with one lap it is within one step of the
  driver's interpolated `driver.last_lap_time`.
* `off_track` = in the lap window some wheel's contact patch
  (`plant.x_fl`, `plant.y_fl` ... `plant.x_rr`, `plant.y_rr`) is farther from
  the centre line than the track edge on its side (w_left_m to the left,
  w_right_m to the right, interpolated along the nearest segment).
  `max_wheel_offset_m` = the largest distance of a wheel beyond its edge
  (negative: the smallest margin to the edge).
* `max_lateral_error_m` = max over the lap window of the distance of the CG
  (`plant.x`, `plant.y`) from the centre line (computed here, not the driver's).
* `abs_active_time_s` = total time (sum of t[k+1] - t[k]) over samples where any
  `abs.abs_active_*` is true; `wheel_lock_time_s` as above (any slip > 0.95
  while v > 2 m/s); both over the whole run.
* `min_speed_mps`, `mean_speed_mps` = minimum and time average (trapezoidal) of
  v = hypot(v_x, v_y) over the lap window; `distance_m` = s[k_lap] - s[0].
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .signals import WHEELS

KPI_NAMES = (
    "stopping_distance_m",
    "stopping_time_s",
    "mean_decel_mps2",
    "adhesion_utilisation",
    "combined_utilisation",
    "slip_rms_error",
    "wheel_lock_time_s",
    "yaw_deviation_deg",
    "yaw_angle_deg",
    "sideslip_max_deg",
    "lateral_deviation_m",
    "valve_switches",
)
LAP_KPI_NAMES = (
    "lap_time_s",
    "off_track",
    "max_lateral_error_m",
    "abs_active_time_s",
    "wheel_lock_time_s",
    "min_speed_mps",
    "mean_speed_mps",
    "distance_m",
)
LOCK_SLIP = 0.95
LOCK_MIN_SPEED = 2.0
SIDESLIP_MIN_SPEED = 1.0
WHEELBASE = 1.57  # the plant's default parameter `wheelbase` [m]

# Signals the KPIs need (the master records at least these); `plant.steer` is used when present.
REQUIRED_SIGNALS = tuple(
    ["time", "plant.v_x", "plant.v_y", "plant.s", "plant.x", "plant.y", "plant.psi", "plant.p_master"]
    + [f"plant.{q}_{w}" for q in ("Fx", "Fy", "Fz", "mu_peak", "slip", "slip_peak") for w in WHEELS]
    + [f"abs.{q}_{w}" for q in ("abs_active", "u_valve") for w in WHEELS]
)


class KpiError(ValueError):
    pass


def _first(mask: np.ndarray, start: int = 0) -> int | None:
    idx = np.flatnonzero(mask[start:])
    return int(idx[0]) + start if idx.size else None


def _trapz(y: np.ndarray, t: np.ndarray) -> float:
    if len(t) < 2:
        return 0.0
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


def compute_kpis(sig: Mapping[str, np.ndarray], v_stop: float = 0.1,
                 wheelbase: float = WHEELBASE) -> dict[str, float | bool | None]:
    """KPIs of one run from its recorded signals (see the module docstring); `wheelbase` [m] is L of the
    yaw reference of `yaw_deviation_deg`."""
    if not (wheelbase > 0.0):
        raise KpiError(f"wheelbase must be > 0, got {wheelbase!r}")
    missing = [n for n in REQUIRED_SIGNALS if n not in _names(sig)]
    if missing:
        raise KpiError(f"cannot compute KPIs, signals missing: {', '.join(missing)}")
    t = np.asarray(sig["time"], dtype=float)
    v = np.hypot(np.asarray(sig["plant.v_x"], dtype=float), np.asarray(sig["plant.v_y"], dtype=float))
    if len(t) < 2:
        raise KpiError("cannot compute KPIs from fewer than two samples")
    v0 = float(v[0])
    n = len(t)

    k_on = _first(np.asarray(sig["plant.p_master"]) > 0.0)
    k_on = 0 if k_on is None else k_on
    k_stop = _first(v < v_stop, k_on)
    stopped = k_stop is not None
    k_stop = n - 1 if k_stop is None else k_stop

    k_a = _first(v <= 0.9 * v0)
    if k_a is None:
        k_a = k_b = n - 1
    else:
        k_b = _first(v <= 0.1 * v0, k_a)
        k_b = n - 1 if k_b is None else k_b
    w = slice(k_a, k_b + 1)
    tw = t[w]

    fx = sum(np.abs(np.asarray(sig[f"plant.Fx_{i}"], dtype=float)) for i in WHEELS)
    avail = sum(np.asarray(sig[f"plant.mu_peak_{i}"], dtype=float) * np.asarray(sig[f"plant.Fz_{i}"], dtype=float)
                for i in WHEELS)
    den = _trapz(avail[w], tw)
    adhesion = _trapz(fx[w], tw) / den if den > 0.0 else math.nan
    fxy = sum(np.hypot(np.asarray(sig[f"plant.Fx_{i}"], dtype=float), np.asarray(sig[f"plant.Fy_{i}"], dtype=float))
              for i in WHEELS)
    combined = _trapz(fxy[w], tw) / den if den > 0.0 else math.nan

    controlled = [i for i in WHEELS if np.any(np.asarray(sig[f"abs.abs_active_{i}"])[w] > 0.5)] or list(WHEELS)
    err = np.concatenate([np.asarray(sig[f"plant.slip_{i}"], dtype=float)[w]
                          - np.asarray(sig[f"plant.slip_peak_{i}"], dtype=float)[w] for i in controlled])
    slip_rms = float(np.sqrt(np.mean(err ** 2))) if err.size else math.nan

    slip_max = np.max(np.vstack([np.asarray(sig[f"plant.slip_{i}"], dtype=float) for i in WHEELS]), axis=0)
    locked = (slip_max > LOCK_SLIP) & (v > LOCK_MIN_SPEED)
    lock_time = float(np.sum(np.diff(t)[locked[:-1]]))

    s = np.asarray(sig["plant.s"], dtype=float)
    psi = np.asarray(sig["plant.psi"], dtype=float)
    x = np.asarray(sig["plant.x"], dtype=float)
    y = np.asarray(sig["plant.y"], dtype=float)
    r = slice(k_on, k_stop + 1)
    yaw_angle = float(np.degrees(np.max(np.abs(psi[r] - psi[k_on]))))
    psi_ref = psi[k_on] + _yaw_reference(sig, t, r, wheelbase)
    yaw_dev = float(np.degrees(np.max(np.abs(psi[r] - psi_ref))))
    vx = np.asarray(sig["plant.v_x"], dtype=float)[r]
    vy = np.asarray(sig["plant.v_y"], dtype=float)[r]
    moving = v[r] > SIDESLIP_MIN_SPEED
    sideslip = float(np.degrees(np.max(np.abs(np.arctan2(vy[moving], vx[moving]))))) if moving.any() else math.nan
    lat = -(x[r] - x[k_on]) * math.sin(psi[k_on]) + (y[r] - y[k_on]) * math.cos(psi[k_on])
    lat_dev = float(np.max(np.abs(lat)))

    switches = 0
    for i in WHEELS:
        u = np.asarray(sig[f"abs.u_valve_{i}"], dtype=float)
        state = np.where(u > 1.0 / 3.0, 1, np.where(u < -1.0 / 3.0, -1, 0))
        switches += int(np.count_nonzero(np.diff(state)))

    dt_w = t[k_b] - t[k_a]
    return {
        "stopping_distance_m": float(s[k_stop] - s[k_on]),
        "stopping_time_s": float(t[k_stop] - t[k_on]),
        "mean_decel_mps2": float((v[k_a] - v[k_b]) / dt_w) if dt_w > 0 else math.nan,
        "adhesion_utilisation": float(adhesion),
        "combined_utilisation": float(combined),
        "slip_rms_error": slip_rms,
        "wheel_lock_time_s": lock_time,
        "yaw_deviation_deg": yaw_dev,
        "yaw_angle_deg": yaw_angle,
        "sideslip_max_deg": sideslip,
        "lateral_deviation_m": lat_dev,
        "valve_switches": switches,
        "v0_mps": v0,
        "brake_onset_s": float(t[k_on]),
        "stopped": bool(stopped),
    }


def _yaw_reference(sig: Mapping[str, np.ndarray], t: np.ndarray, r: slice, wheelbase: float) -> np.ndarray:
    """Integral from t[r.start] of v_x delta / L (trapezoidal), at the samples of r (all 0 without plant.steer)."""
    if "plant.steer" not in _names(sig):
        return np.zeros(len(t[r]))
    rate = np.asarray(sig["plant.v_x"], dtype=float)[r] * np.asarray(sig["plant.steer"], dtype=float)[r] / wheelbase
    inc = 0.5 * (rate[1:] + rate[:-1]) * np.diff(t[r])
    return np.concatenate([[0.0], np.cumsum(inc)])


def _names(sig: Mapping[str, np.ndarray]) -> set[str]:
    names = getattr(getattr(sig, "dtype", None), "names", None)
    return set(names) if names else set(sig.keys())


def jsonable(kpis: Mapping[str, object]) -> dict[str, object]:
    """NaN/inf become None so the file is valid JSON."""
    out: dict[str, object] = {}
    for k, v in kpis.items():
        if isinstance(v, float) and not math.isfinite(v):
            out[k] = None
        else:
            out[k] = v
    return out


def format_table(columns: Mapping[str, Mapping[str, object]]) -> str:
    """KPI table, one column per run, side by side (lap KPIs when the runs are laps)."""
    names = list(columns)
    rows = [("kpi", *names)]
    lap = any("lap_time_s" in columns[n] for n in names)
    for k in ((*LAP_KPI_NAMES, "lap_completed", "max_wheel_offset_m") if lap else (*KPI_NAMES, "stopped")):
        cells = []
        for n in names:
            v = columns[n].get(k)
            if v is None or (isinstance(v, float) and math.isnan(v)):
                cells.append("-")
            elif isinstance(v, bool):
                cells.append("yes" if v else "no")
            elif isinstance(v, int):
                cells.append(str(v))
            else:
                cells.append(f"{v:.4g}" if abs(v) < 1e4 else f"{v:.0f}")
        rows.append((k, *cells))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = []
    for j, r in enumerate(rows):
        lines.append("  ".join(c.ljust(widths[0]) if i == 0 else c.rjust(widths[i]) for i, c in enumerate(r)))
        if j == 0:
            lines.append("  ".join("-" * wd for wd in widths))
    return "\n".join(lines)


# ---------------------------------------------------------------- laps
@dataclass(frozen=True)
class Track:
    x: np.ndarray
    y: np.ndarray
    w_left: np.ndarray
    w_right: np.ndarray
    closed: bool


def read_track(path: str | os.PathLike, closed: bool | None = None) -> Track:
    """A track CSV with columns x_m, y_m, w_left_m, w_right_m (others ignored); closed when the end
    gap is at most 2.5 mean spacings (as the Driver decides) unless `closed` is given."""
    p = Path(path)
    try:
        names = [n.strip() for n in p.read_text().splitlines()[0].split(",")]
        a = np.loadtxt(p, delimiter=",", skiprows=1, ndmin=2)
    except (OSError, IndexError, ValueError) as e:
        raise KpiError(f"{p}: cannot read the track: {e}") from e
    need = ("x_m", "y_m", "w_left_m", "w_right_m")
    if any(n not in names for n in need) or len(a) < 2:
        raise KpiError(f"{p}: a track needs the columns {', '.join(need)} and at least two rows")
    col = {n: i for i, n in enumerate(names)}
    x, y = a[:, col["x_m"]], a[:, col["y_m"]]
    if closed is None:
        gap = np.hypot(x[-1] - x[0], y[-1] - y[0])
        closed = bool(gap <= 2.5 * np.mean(np.hypot(np.diff(x), np.diff(y))))
    return Track(x, y, a[:, col["w_left_m"]], a[:, col["w_right_m"]], closed)


def track_offsets(tr: Track, px: np.ndarray, py: np.ndarray, candidates: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance (+ left) of each point from the centre line and the track edge distance on that
    side (widths interpolated along the nearest segment). The nearest segment is searched among those
    touching the `candidates` nearest centre-line points (a k-d tree), which finds it on any track whose
    point spacing is small against the distance between neighbouring parts of the track."""
    from scipy.spatial import cKDTree

    px, py = np.asarray(px, float), np.asarray(py, float)
    n = len(tr.x)
    nseg = n if tr.closed else n - 1
    ex_all = np.roll(tr.x, -1) - tr.x
    ey_all = np.roll(tr.y, -1) - tr.y
    l2_all = np.where(ex_all * ex_all + ey_all * ey_all > 0.0, ex_all * ex_all + ey_all * ey_all, 1.0)
    kq = min(candidates, n)
    _, near = cKDTree(np.column_stack([tr.x, tr.y])).query(np.column_stack([px, py]), k=kq)
    near = near.reshape(len(px), kq)
    # segments touching each candidate point: i-1 and i
    seg = np.concatenate([near - 1, near], axis=1)
    if tr.closed:
        seg %= n
    else:
        seg = np.clip(seg, 0, nseg - 1)
    ax, ay = tr.x[seg], tr.y[seg]
    ex, ey = ex_all[seg], ey_all[seg]
    # in place, operation for operation: u = clip(((q - a) . e) / |e|^2, 0, 1), d = q - a - u e
    dx, dy = px[:, None] - ax, py[:, None] - ay
    u = dx * ex
    u += dy * ey
    u /= l2_all[seg]
    np.clip(u, 0.0, 1.0, out=u)
    dx -= u * ex
    dy -= u * ey
    d2 = dx * dx
    d2 += dy * dy
    j = np.argmin(d2, axis=1)
    r = np.arange(len(px))
    i0, uk = seg[r, j], u[r, j]
    i1 = (i0 + 1) % n
    cross = ex[r, j] * (py - ay[r, j]) - ey[r, j] * (px - ax[r, j])
    side = np.where(cross >= 0.0, 1.0, -1.0)
    wl = tr.w_left[i0] + uk * (tr.w_left[i1] - tr.w_left[i0])
    wr = tr.w_right[i0] + uk * (tr.w_right[i1] - tr.w_right[i0])
    return side * np.sqrt(d2[r, j]), np.where(side > 0, wl, wr)


def _time_where(mask: np.ndarray, t: np.ndarray) -> float:
    return float(np.sum(np.diff(t)[mask[:-1]]))


def abs_active(sig: Mapping[str, np.ndarray]) -> np.ndarray:
    """Samples where any wheel's abs.abs_active_* is true (all false without the controller's signals)."""
    names = _names(sig)
    act = np.zeros(len(np.asarray(sig["time"])), bool)
    for w in WHEELS:
        if f"abs.abs_active_{w}" in names:
            act |= np.asarray(sig[f"abs.abs_active_{w}"], dtype=float) > 0.5
    return act


LAP_SIGNALS = tuple(["time", "driver.lap_count", "plant.v_x", "plant.v_y", "plant.s", "plant.x", "plant.y"]
                    + [f"plant.{q}_{w}" for q in ("x", "y", "slip") for w in WHEELS])


def compute_lap_kpis(sig: Mapping[str, np.ndarray], track: Track, laps: int = 1,
                     decimate: int = 1) -> dict[str, float | bool | None]:
    """Lap KPIs of one run (see the module docstring). `decimate` > 1 checks the wheels against the
    track edges on every n-th sample only."""
    acc = LapKpis(track, laps, decimate)
    acc.add(sig)
    return acc.result()


class LapKpis:
    """Lap KPIs accumulated over consecutive blocks of samples, so that a run of any length needs memory
    for one block only; one block holding the whole run is `compute_lap_kpis`."""

    def __init__(self, track: Track, laps: int = 1, decimate: int = 1):
        self.track, self.laps, self.decimate = track, laps, max(1, int(decimate))
        self.n = 0                       # samples seen
        self.done = False                # lap_count reached `laps` (the window has ended)
        self.first: tuple[float, float, float] | None = None   # t, s, v of the first sample
        self.prev: tuple[float, bool, bool] | None = None      # t, abs active, locked of the last sample
        self.win_prev: tuple[float, float] | None = None       # t, v of the last window sample
        self.win_end: tuple[float, float] = (0.0, 0.0)         # t, s of the last window sample
        self.abs_time = self.lock_time = self.v_int = self.cg_max = 0.0
        self.worst, self.v_min = -math.inf, math.inf

    def add(self, sig: Mapping[str, np.ndarray]) -> None:
        missing = [n for n in LAP_SIGNALS if n not in _names(sig)]
        if missing:
            raise KpiError(f"cannot compute lap KPIs, signals missing: {', '.join(missing)}")
        t = np.asarray(sig["time"], float)
        if not len(t):
            return
        s = np.asarray(sig["plant.s"], float)
        v = np.hypot(np.asarray(sig["plant.v_x"], float), np.asarray(sig["plant.v_y"], float))
        slip_max = np.max(np.vstack([np.asarray(sig[f"plant.slip_{w}"], float) for w in WHEELS]), axis=0)
        act, lock = abs_active(sig), (slip_max > LOCK_SLIP) & (v > LOCK_MIN_SPEED)
        if self.first is None:
            self.first = (float(t[0]), float(s[0]), float(v[0]))
        # whole run: time of the sample intervals that start in an active / locked sample
        te, ae, le = t, act, lock
        if self.prev is not None:
            te, ae, le = np.r_[self.prev[0], t], np.r_[self.prev[1], act], np.r_[self.prev[2], lock]
        self.abs_time += _time_where(ae, te)
        self.lock_time += _time_where(le, te)
        self.prev = (float(t[-1]), bool(act[-1]), bool(lock[-1]))
        # lap window: up to the first sample with lap_count >= laps
        n0, self.n = self.n, self.n + len(t)
        if self.done:
            return
        reached = np.flatnonzero(np.asarray(sig["driver.lap_count"], float) >= self.laps)
        end = int(reached[0]) + 1 if reached.size else len(t)
        self.done = bool(reached.size)
        win = slice(0, end)
        tw, vw = t[win], v[win]
        cg, _ = track_offsets(self.track, np.asarray(sig["plant.x"], float)[win],
                              np.asarray(sig["plant.y"], float)[win])
        self.cg_max = max(self.cg_max, float(np.max(np.abs(cg))))
        pick = slice((-n0) % self.decimate, end, self.decimate)   # every decimate-th sample of the run
        for w in WHEELS:
            px = np.asarray(sig[f"plant.x_{w}"], float)[pick]
            if len(px):
                off, edge = track_offsets(self.track, px, np.asarray(sig[f"plant.y_{w}"], float)[pick])
                self.worst = max(self.worst, float(np.max(np.abs(off) - edge)))
        self.v_min = min(self.v_min, float(vw.min()))
        if self.win_prev is not None:
            tw, vw = np.r_[self.win_prev[0], tw], np.r_[self.win_prev[1], vw]
        self.v_int += _trapz(vw, tw)
        self.win_prev = (float(t[end - 1]), float(v[end - 1]))
        self.win_end = (float(t[end - 1]), float(s[end - 1]))

    def result(self) -> dict[str, float | bool | None]:
        if self.n < 2 or self.first is None:
            raise KpiError("cannot compute KPIs from fewer than two samples")
        t0, s0, v0 = self.first
        t_end, s_end = self.win_end
        return {
            "lap_time_s": t_end - t0 if self.done else None,
            "off_track": bool(self.worst > 0.0),
            "max_lateral_error_m": self.cg_max,
            "abs_active_time_s": self.abs_time,
            "wheel_lock_time_s": self.lock_time,
            "min_speed_mps": self.v_min,
            "mean_speed_mps": self.v_int / (t_end - t0) if t_end > t0 else v0,
            "distance_m": s_end - s0,
            "lap_completed": self.done,
            "max_wheel_offset_m": self.worst,
        }


class _FromOnset:
    """The KPIs measured from a brake onset (the anchor sample) to the stop, accumulated sample by sample."""

    def __init__(self, row: dict[str, float], wheelbase: float, v_stop: float):
        self.wheelbase, self.v_stop = wheelbase, v_stop
        self.t_on, self.s_on = row["t"], row["s"]
        self.x_on, self.y_on, self.psi_on = row["x"], row["y"], row["psi"]
        self.ref = 0.0                                 # integral of v_x delta / L since the onset
        self.prev_rate, self.prev_t = row["rate"], row["t"]
        self.yaw_dev = self.yaw_angle = self.lat = 0.0
        self.sideslip = -math.inf
        self.end: tuple[float, float] | None = None    # t, s of the stop
        self.last = (row["t"], row["s"])

    def add(self, t, v, vx, vy, s, x, y, psi, rate, first: int) -> None:
        """Samples first.. of a block (the anchor's own block from the anchor on); stops at v < v_stop."""
        if self.end is not None or first >= len(t):
            return
        sl = slice(first, None)
        t, v, vx, vy, s, x, y, psi, rate = (a[sl] for a in (t, v, vx, vy, s, x, y, psi, rate))
        below = np.flatnonzero(v < self.v_stop)
        n = int(below[0]) + 1 if below.size else len(t)
        t, v, vx, vy, s, x, y, psi, rate = (a[:n] for a in (t, v, vx, vy, s, x, y, psi, rate))
        # the anchor's own increment is 0 (prev_t is its time)
        te, re = np.r_[self.prev_t, t], np.r_[self.prev_rate, rate]
        ref = self.ref + np.cumsum(0.5 * (re[1:] + re[:-1]) * np.diff(te))
        self.ref, self.prev_rate, self.prev_t = float(ref[-1]), float(rate[-1]), float(t[-1])
        psi_ref = self.psi_on + ref
        self.yaw_dev = max(self.yaw_dev, float(np.max(np.abs(psi - psi_ref))))
        self.yaw_angle = max(self.yaw_angle, float(np.max(np.abs(psi - self.psi_on))))
        moving = v > SIDESLIP_MIN_SPEED
        if moving.any():
            self.sideslip = max(self.sideslip, float(np.max(np.abs(np.arctan2(vy[moving], vx[moving])))))
        lat = -(x - self.x_on) * math.sin(self.psi_on) + (y - self.y_on) * math.cos(self.psi_on)
        self.lat = max(self.lat, float(np.max(np.abs(lat))))
        self.last = (float(t[-1]), float(s[-1]))
        if below.size:
            self.end = self.last


class StopKpis:
    """The braking KPIs of compute_kpis accumulated over consecutive blocks of samples, so that memory does
    not grow with the run (the same definitions; sums in another order, so the last digits may differ)."""

    def __init__(self, names: list[str], v_stop: float = 0.1, wheelbase: float = WHEELBASE):
        if not (wheelbase > 0.0):
            raise KpiError(f"wheelbase must be > 0, got {wheelbase!r}")
        self.missing = [n for n in REQUIRED_SIGNALS if n not in names]
        self.col = {n: names.index(n) for n in [*REQUIRED_SIGNALS, "plant.steer"] if n in names}
        self.v_stop, self.wheelbase = v_stop, wheelbase
        self.n = 0
        self.v0 = math.nan
        self.at0: _FromOnset | None = None        # from sample 0 (a run that never brakes)
        self.onset: _FromOnset | None = None      # from the brake onset
        self.onset_t = math.nan
        self.prev: dict[str, object] | None = None
        self.lock_time = 0.0
        self.switches = 0
        # window: from v <= 0.9 v0 to v <= 0.1 v0
        self.win = "before"                       # before | in | after
        self.win_a: tuple[float, float] | None = None   # t, v at the window's start
        self.win_b: tuple[float, float] = (math.nan, math.nan)
        self.fx = self.fxy = self.avail = 0.0
        self.err2 = dict.fromkeys(WHEELS, 0.0)
        self.cnt = 0
        self.active = dict.fromkeys(WHEELS, False)
        self.win_prev: tuple[float, float, float, float] | None = None   # t, fx, fxy, avail
        self.last: dict[str, object] = {}        # the last sample (the window when v never fell to 0.9 v0)

    def add_block(self, block: np.ndarray) -> None:
        self.add({n: block[:, i] for n, i in self.col.items()})

    def add(self, sig: Mapping[str, np.ndarray]) -> None:
        if self.missing:
            return
        f = {n: np.asarray(sig[n], dtype=float) for n in self.col}
        t = f["time"]
        if not len(t):
            return
        vx, vy = f["plant.v_x"], f["plant.v_y"]
        v = np.hypot(vx, vy)
        steer = f.get("plant.steer")
        rate = vx * steer / self.wheelbase if steer is not None else np.zeros(len(t))
        cols = (t, v, vx, vy, f["plant.s"], f["plant.x"], f["plant.y"], f["plant.psi"], rate)

        def row(i: int) -> dict[str, float]:
            return {"t": float(t[i]), "s": float(f["plant.s"][i]), "x": float(f["plant.x"][i]),
                    "y": float(f["plant.y"][i]), "psi": float(f["plant.psi"][i]), "rate": float(rate[i])}

        if self.n == 0:
            self.v0 = float(v[0])
            self.at0 = _FromOnset(row(0), self.wheelbase, self.v_stop)
            self.at0.add(*cols, first=0)
        elif self.at0 is not None and self.onset is None:
            self.at0.add(*cols, first=0)
        if self.onset is None:
            braking = np.flatnonzero(f["plant.p_master"] > 0.0)
            if braking.size:
                k = int(braking[0])
                self.onset = _FromOnset(row(k), self.wheelbase, self.v_stop)
                self.onset_t = float(t[k])
                self.onset.add(*cols, first=k)
                if self.n + k > 0:
                    self.at0 = None
        else:
            self.onset.add(*cols, first=0)
        self._window(f, t, v)
        self._whole_run(f, t, v)
        self.n += len(t)

    def _whole_run(self, f: dict[str, np.ndarray], t: np.ndarray, v: np.ndarray) -> None:
        slip_max = np.max(np.vstack([f[f"plant.slip_{i}"] for i in WHEELS]), axis=0)
        locked = (slip_max > LOCK_SLIP) & (v > LOCK_MIN_SPEED)
        states = {i: np.where(f[f"abs.u_valve_{i}"] > 1.0 / 3.0, 1, np.where(f[f"abs.u_valve_{i}"] < -1.0 / 3.0,
                                                                               -1, 0)) for i in WHEELS}
        te, le = t, locked
        if self.prev is not None:
            te, le = np.r_[self.prev["t"], t], np.r_[self.prev["locked"], locked]
            for i in WHEELS:
                states[i] = np.r_[self.prev[i], states[i]]
        self.lock_time += float(np.sum(np.diff(te)[le[:-1]]))
        self.switches += sum(int(np.count_nonzero(np.diff(states[i]))) for i in WHEELS)
        self.prev = {"t": float(t[-1]), "locked": bool(locked[-1]), **{i: int(states[i][-1]) for i in WHEELS}}

    def _window(self, f: dict[str, np.ndarray], t: np.ndarray, v: np.ndarray) -> None:
        self.last = {"t": float(t[-1]), "v": float(v[-1]),
                     **{i: (bool(f[f"abs.abs_active_{i}"][-1] > 0.5),
                            float(f[f"plant.slip_{i}"][-1] - f[f"plant.slip_peak_{i}"][-1])) for i in WHEELS}}
        if self.win == "after":
            return
        a = 0
        if self.win == "before":
            start = np.flatnonzero(v <= 0.9 * self.v0)
            if not start.size:
                return
            a = int(start[0])
            self.win, self.win_a = "in", (float(t[a]), float(v[a]))
        end = np.flatnonzero(v[a:] <= 0.1 * self.v0)
        b = a + int(end[0]) + 1 if end.size else len(t)
        w = slice(a, b)
        fx = sum(np.abs(f[f"plant.Fx_{i}"][w]) for i in WHEELS)
        fxy = sum(np.hypot(f[f"plant.Fx_{i}"][w], f[f"plant.Fy_{i}"][w]) for i in WHEELS)
        avail = sum(f[f"plant.mu_peak_{i}"][w] * f[f"plant.Fz_{i}"][w] for i in WHEELS)
        tw = t[w]
        if self.win_prev is not None:
            pt, pfx, pfxy, pav = self.win_prev
            tw, fx, fxy, avail = np.r_[pt, tw], np.r_[pfx, fx], np.r_[pfxy, fxy], np.r_[pav, avail]
        self.fx += _trapz(fx, tw)
        self.fxy += _trapz(fxy, tw)
        self.avail += _trapz(avail, tw)
        self.win_prev = (float(tw[-1]), float(fx[-1]), float(fxy[-1]), float(avail[-1]))
        for i in WHEELS:
            err = f[f"plant.slip_{i}"][w] - f[f"plant.slip_peak_{i}"][w]
            self.err2[i] += float(np.sum(err ** 2))
            self.active[i] = self.active[i] or bool(np.any(f[f"abs.abs_active_{i}"][w] > 0.5))
        self.cnt += b - a
        self.win_b = (float(t[b - 1]), float(v[b - 1]))
        if end.size:
            self.win = "after"

    def result(self) -> dict[str, float | bool | None]:
        if self.missing:
            raise KpiError(f"cannot compute KPIs, signals missing: {', '.join(self.missing)}")
        if self.n < 2:
            raise KpiError("cannot compute KPIs from fewer than two samples")
        o = self.onset or self.at0
        assert o is not None
        if self.win == "before":   # the speed never fell to 0.9 v0: the window is the last sample
            lw = self.last
            controlled = [i for i in WHEELS if lw[i][0]] or list(WHEELS)
            err2 = [lw[i][1] ** 2 for i in controlled]
            slip_rms = float(np.sqrt(np.mean(err2)))
            adhesion = combined = decel = math.nan
        else:
            controlled = [i for i in WHEELS if self.active[i]] or list(WHEELS)
            slip_rms = math.sqrt(sum(self.err2[i] for i in controlled) / (self.cnt * len(controlled)))
            adhesion = self.fx / self.avail if self.avail > 0.0 else math.nan
            combined = self.fxy / self.avail if self.avail > 0.0 else math.nan
            (ta, va), (tb, vb) = self.win_a, self.win_b
            decel = (va - vb) / (tb - ta) if tb - ta > 0 else math.nan
        t_end, s_end = o.end if o.end is not None else o.last
        return {
            "stopping_distance_m": s_end - o.s_on,
            "stopping_time_s": t_end - o.t_on,
            "mean_decel_mps2": decel,
            "adhesion_utilisation": adhesion,
            "combined_utilisation": combined,
            "slip_rms_error": slip_rms,
            "wheel_lock_time_s": self.lock_time,
            "yaw_deviation_deg": math.degrees(o.yaw_dev),
            "yaw_angle_deg": math.degrees(o.yaw_angle),
            "sideslip_max_deg": math.degrees(o.sideslip) if o.sideslip > -math.inf else math.nan,
            "lateral_deviation_m": o.lat,
            "valve_switches": self.switches,
            "v0_mps": self.v0,
            "brake_onset_s": o.t_on,
            "stopped": o.end is not None,
        }
