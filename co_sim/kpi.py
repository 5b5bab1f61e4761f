"""Key performance indicators of a straight-line braking run.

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
* `slip_rms_error` = RMS over the window samples and the ABS-controlled wheels
  of (`slip_i` - `slip_peak_i`). The ABS-controlled wheels are those whose
  `abs.abs_active_i` is true at any window sample; when there is none (ABS off
  or never active), all four wheels.
* `wheel_lock_time_s` = total time during which any wheel has slip > 0.95 while
  v > 2 m/s: the sum of t[k+1] - t[k] over samples k meeting both conditions.
* `yaw_deviation_deg` = max over k_on..k_stop of |psi[k] - psi[k_on]| in degrees.
* `lateral_deviation_m` = max over k_on..k_stop of the distance from the line
  through (x, y)[k_on] along heading psi[k_on]:
  |-(x - x_on) sin(psi_on) + (y - y_on) cos(psi_on)|.
* `valve_switches` = number of changes of the discrete valve state over the whole
  run, summed over the four wheels, of the controller command `abs.u_valve_i`,
  state = apply (u > 1/3), hold (|u| <= 1/3), dump (u < -1/3).

Also reported: `v0_mps`, `brake_onset_s`, `stopped`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

WHEELS = ("fl", "fr", "rl", "rr")
KPI_NAMES = (
    "stopping_distance_m",
    "stopping_time_s",
    "mean_decel_mps2",
    "adhesion_utilisation",
    "slip_rms_error",
    "wheel_lock_time_s",
    "yaw_deviation_deg",
    "lateral_deviation_m",
    "valve_switches",
)
LOCK_SLIP = 0.95
LOCK_MIN_SPEED = 2.0

# Signals the KPIs need (the master records at least these).
REQUIRED_SIGNALS = tuple(
    ["time", "plant.v_x", "plant.v_y", "plant.s", "plant.x", "plant.y", "plant.psi", "plant.p_master"]
    + [f"plant.{q}_{w}" for q in ("Fx", "Fz", "mu_peak", "slip", "slip_peak") for w in WHEELS]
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


def compute_kpis(sig: Mapping[str, np.ndarray], v_stop: float = 0.1) -> dict[str, float | bool | None]:
    """KPIs of one run from its recorded signals (see the module docstring)."""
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
    yaw_dev = float(np.degrees(np.max(np.abs(psi[r] - psi[k_on]))))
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
        "slip_rms_error": slip_rms,
        "wheel_lock_time_s": lock_time,
        "yaw_deviation_deg": yaw_dev,
        "lateral_deviation_m": lat_dev,
        "valve_switches": switches,
        "v0_mps": v0,
        "brake_onset_s": float(t[k_on]),
        "stopped": bool(stopped),
    }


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
    """KPI table, one column per run, side by side."""
    names = list(columns)
    rows = [("kpi", *names)]
    for k in (*KPI_NAMES, "stopped"):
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
