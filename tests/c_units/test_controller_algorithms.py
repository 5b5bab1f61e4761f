"""Each slip controller (algorithm 1..4) keeps a simulated braked wheel near the target slip.

The plant is written here, independently of the project's plant FMU: a quarter car
(70 kg, wheel inertia 0.3 kg m^2, radius 0.229 m) on Burckhardt dry asphalt
(peak slip ln(c1 c2 / c3) / c2 = 0.170), a first-order caliper (fill/dump time
constant 7 ms, i.e. 0 -> 95 % in about 20 ms) behind inlet/outlet valves with a
3 ms magnetic lag, brake gain 5.3 N m/bar. The controller sees only sensor
signals: wheel speeds, the accelerometer and pressures.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from controller_core import Core

G = 9.81
# Burckhardt road coefficients (c1, c2, c3), Kiencke & Nielsen
DRY = (1.2801, 23.99, 0.52)
WET = (0.857, 33.822, 0.347)


def mu_burckhardt(s: float, road: tuple[float, float, float] = DRY) -> float:
    c1, c2, c3 = road
    return c1 * (1.0 - math.exp(-c2 * s)) - c3 * s


@dataclass
class WheelRun:
    t: np.ndarray
    v: np.ndarray
    slip: np.ndarray
    p: np.ndarray
    active: np.ndarray
    v_est: np.ndarray
    distance: float
    s_tgt: np.ndarray  # the braked wheel's slip target


def simulate_wheel(
    core: Core,
    v0: float = 25.0,
    p_driver: float = 100e5,
    m: float = 70.0,
    inertia: float = 0.3,
    r: float = 0.229,
    kb: float = 5.3e-5,
    tau_fill: float = 0.007,
    tau_valve: float = 0.003,
    all_wheels_same: bool = False,
    road: tuple[float, float, float] = DRY,
    omega_step: float = 0.0,
    ax_noise: float = 0.0,
    seed: int = 1,
    t_end: float = 4.0,
    substeps: int = 10,
) -> WheelRun:
    """Brake one wheel from v0 with the driver slamming to p_driver; the controller runs at Ts."""
    ts = core.get("Ts")
    dt = ts / substeps
    v, omega, p, x_in, x_out, dist = v0, v0 / r, 0.0, 0.0, 0.0, 0.0
    fz = m * G
    core.set_inputs([omega] * 4, 0.0, [0.0] * 4, 0.0)
    core.init()
    u = 1.0
    a_x = 0.0
    rng = np.random.default_rng(seed)
    rec: list[tuple[float, float, float, float, int, float, float]] = []

    def sensed(w: float) -> float:
        return round(w / omega_step) * omega_step if omega_step > 0.0 else w

    n_ticks = int(round(t_end / ts))
    for k in range(n_ticks):
        t = k * ts
        p_m = p_driver * min(1.0, t / 0.05)
        other = omega if all_wheels_same else v / r
        ax_meas = a_x + ax_noise * float(rng.standard_normal())
        core.set_inputs([sensed(omega)] + [sensed(other)] * 3, ax_meas, [p, p_m, p_m, p_m], p_m)
        out = core.step()
        u = out.u_valve[0]
        s_true = (v - omega * r) / max(v, 0.1)
        rec.append((t, v, s_true, p, out.active[0], out.v_ref, out.s_tgt[0]))
        for _ in range(substeps):
            s = min(max((v - omega * r) / max(v, 0.1), 0.0), 1.0)
            fx = mu_burckhardt(s, road) * fz
            x_in += (max(u, 0.0) - x_in) * dt / tau_valve
            x_out += (max(-u, 0.0) - x_out) * dt / tau_valve
            p += (x_in * (p_m - p) - x_out * p) * dt / tau_fill
            a_x = -fx / m
            v = max(v + a_x * dt, 0.0)
            omega = max(omega + (r * fx - kb * p) / inertia * dt, 0.0)
            dist += v * dt
        if v < 1.0:
            break
    arr = np.array(rec)
    return WheelRun(arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3], arr[:, 4], arr[:, 5], dist, arr[:, 6])


def slip_stats(run: WheelRun, target: float) -> tuple[float, float, float, float]:
    """RMS slip error, mean slip, 5th and 95th percentile of slip while ABS regulates."""
    on = np.flatnonzero(run.active > 0)
    assert on.size, "ABS never activated"
    t0 = run.t[on[0]] + 0.3  # skip the entry transient
    sel = (run.t >= t0) & (run.v > 4.0)
    s = run.slip[sel]
    return (
        float(np.sqrt(np.mean((s - target) ** 2))),
        float(np.mean(s)),
        float(np.percentile(s, 5)),
        float(np.percentile(s, 95)),
    )


def mu_peak(road: tuple[float, float, float]) -> tuple[float, float]:
    c1, c2, c3 = road
    s_star = math.log(c1 * c2 / c3) / c2
    return s_star, mu_burckhardt(s_star, road)


# Stated bounds per algorithm: (rms of slip - target, 5th/95th percentile band, |mean - target|).
# The continuous controllers regulate; the threshold rule cycles build/hold/dump by design
# (like production ABS), so its band is wide and its mean sits below the dump threshold.
BANDS = {
    1: (0.006, (0.11, 0.13), 0.005),
    2: (0.008, (0.105, 0.135), 0.005),
    3: (0.070, (0.02, 0.20), 0.045),
    4: (0.006, (0.11, 0.13), 0.005),
}
ROADS = {"dry": (DRY, 0.170), "wet": (WET, 0.131)}  # with the peak slip ln(c1 c2 / c3) / c2


@pytest.mark.parametrize("road", ["dry", "wet"])
@pytest.mark.parametrize("sensors", ["ideal", "noisy_all_wheels"])
@pytest.mark.parametrize("algorithm", [1, 2, 3, 4])
def test_algorithm_holds_target_slip(algorithm: int, sensors: str, road: str) -> None:
    """ideal: one braked wheel, the other three roll free (brake rig), clean sensors.
    noisy_all_wheels: the braked wheel's signal on all four channels (every wheel slips,
    the estimator must rely on the accelerometer), 0.2 rad/s wheel-speed quantisation,
    0.3 m/s^2 white accelerometer noise."""
    core = Core(algorithm=algorithm, tgt_peak=0)  # the fixed slip_target (the peak search: test_controller_peak)
    target = core.get("slip_target")
    coeffs, s_star_expected = ROADS[road]
    if sensors == "ideal":
        run = simulate_wheel(core, road=coeffs)
    else:
        run = simulate_wheel(core, road=coeffs, all_wheels_same=True, omega_step=0.2, ax_noise=0.3)
    rms, mean, p5, p95 = slip_stats(run, target)
    rms_max, (lo, hi), mean_tol = BANDS[algorithm]
    print(
        f"algorithm {algorithm} {road} {sensors}: slip rms error {rms:.4f}, mean {mean:.4f}, "
        f"5-95 % [{p5:.3f}, {p95:.3f}], distance {run.distance:.2f} m"
    )
    assert rms < rms_max
    assert lo <= p5 and p95 <= hi
    assert abs(mean - target) < mean_tol
    # Independent yardsticks: a stop at the road's peak friction, and a locked wheel.
    s_star, mu_max = mu_peak(coeffs)
    assert s_star == pytest.approx(s_star_expected, abs=0.001)
    v0, v1 = 25.0, 1.0
    d_ideal = (v0**2 - v1**2) / (2 * mu_max * G)
    d_locked = (v0**2 - v1**2) / (2 * mu_burckhardt(1.0, coeffs) * G)
    assert d_ideal < run.distance < 1.10 * d_ideal < d_locked
    # ABS hands back below v_min: after release the wheel may lock, never before.
    handed_back = (run.active == 0) & (run.t > run.t[np.flatnonzero(run.active)[0]])
    assert np.all(run.v[handed_back] < core.get("v_min") + 0.05)


def test_abs_disabled_locks_the_wheel() -> None:
    """Control experiment: the same stop with ABS off locks the wheel, slip 1."""
    core = Core(abs_enabled=0)
    run = simulate_wheel(core, t_end=1.0)
    assert np.all(run.active == 0)
    assert run.slip[run.t > 0.2].min() > 0.99
