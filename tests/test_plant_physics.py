"""Physics of the VehiclePlant FMU against results worked out independently here
(hand formulas, scipy integration of reduced models, a numpy Magic Formula)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from co_sim.signals import WHEELS
from co_sim.tire import mf as tire_mf
from plant_run import R25B_TIR, Plant, PlantFmu, simulate


def par(fmu: PlantFmu, *names: str) -> list[float]:
    return [fmu.start(n) for n in names]


def run(fmu: PlantFmu, t_end: float, h: float, outputs: list[str], inputs: dict | None = None,
        tolerance: float | None = None, stop_below_speed: float | None = None, **params) -> dict[str, np.ndarray]:
    p = Plant(fmu)
    try:
        p.init(tolerance=tolerance, **params)
        return simulate(p, t_end, h, outputs, inputs, stop_below_speed)
    finally:
        p.free()


FZ = [f"Fz_{w}" for w in WHEELS]


def test_standstill_loads(fmu: PlantFmu) -> None:
    m, g, wf = par(fmu, "m", "g", "weight_front")
    r = run(fmu, 0.5, 5e-3, FZ + ["v_x"], v0=0.0)
    fz = np.array([r[n][-1] for n in FZ])
    assert abs(fz.sum() - m * g) / (m * g) < 0.005
    assert abs((fz[0] + fz[1]) / fz.sum() - wf) < 0.005 * wf
    assert abs(fz[0] - fz[1]) < 1e-6 * fz[0] and abs(fz[2] - fz[3]) < 1e-6 * fz[2]
    # nothing moves: the ride starts in equilibrium
    assert np.all(np.abs(r["v_x"]) < 1e-6)


def test_initial_equilibrium_at_speed_has_no_bounce(fmu: PlantFmu) -> None:
    """v0 > 0: the ride starts in the equilibrium under the aero loads at v0."""
    m, g, rho, cla = par(fmu, "m", "g", "rho_air", "ClA")
    v0 = 25.0
    r = run(fmu, 0.05, 1e-3, FZ + ["heave", "pitch"], v0=v0)
    fz0 = sum(r[n][0] for n in FZ)
    assert abs(fz0 - (m * g + 0.5 * rho * cla * v0**2)) < 1e-6 * fz0
    # heave and pitch only drift slowly with the falling downforce (no oscillation)
    assert np.ptp(r["heave"]) < 2e-4 and np.ptp(r["pitch"]) < 2e-4


def test_steady_braking_load_transfer(fmu: PlantFmu) -> None:
    """Constant brake pressure, valves open: after the pitch transient the front axle gains
    m a_x h / L (aero off so that this is the whole transfer)."""
    m, g, h, L, wf = par(fmu, "m", "g", "h_cg", "wheelbase", "weight_front")
    r = run(fmu, 0.8, 2e-3, FZ + ["a_x", "v_x"], {"p_master": 25e5}, v0=20.0, CdA=0.0, ClA=0.0)
    late = r["time"] > 0.6
    front = (r["Fz_fl"] + r["Fz_fr"])[late]
    rear = (r["Fz_rl"] + r["Fz_rr"])[late]
    a_x = r["a_x"][late]
    assert np.all(a_x < -5.0)  # a real braking manoeuvre
    transfer = ((front - rear) - (2 * wf - 1) * m * g) / 2
    expected = -m * a_x * h / L
    assert np.max(np.abs(transfer / expected - 1)) < 0.03
    assert np.max(np.abs(front + rear - m * g)) < 0.005 * m * g


def test_coast_down_follows_drag_and_rolling_resistance(fmu: PlantFmu) -> None:
    """No brakes: (m + sum J / R^2) dv/dt = -0.5 rho CdA v^2 - Crr (m g + 0.5 rho ClA v^2)."""
    m, g, rho, cda, cla, crr, R, jf, jr = par(
        fmu, "m", "g", "rho_air", "CdA", "ClA", "Crr", "R_wheel", "J_wheel_f", "J_wheel_r")
    m_eff = m + 2 * (jf + jr) / R**2
    v0 = 30.0
    r = run(fmu, 4.0, 5e-3, ["v_x", "s"], v0=v0)

    def dv(t: float, y: np.ndarray) -> list[float]:
        v = y[0]
        return [-(0.5 * rho * cda * v * v + crr * (m * g + 0.5 * rho * cla * v * v)) / m_eff, v]

    ref = solve_ivp(dv, (0, r["time"][-1]), [v0, 0.0], t_eval=r["time"], rtol=1e-10, atol=1e-10)
    v_ref, s_ref = ref.y
    assert v_ref[-1] < 0.8 * v0  # the speed really changed
    assert np.max(np.abs(r["v_x"] - v_ref) / v_ref) < 0.01
    assert abs(r["s"][-1] - s_ref[-1]) / s_ref[-1] < 0.01


def test_locked_wheel_stop(fmu: PlantFmu) -> None:
    """Full pressure from 100 km/h: the wheels lock at exactly omega = 0 (never below) and
    the stopping distance is what the recorded tyre forces and drag produce."""
    m, rho, cda = par(fmu, "m", "rho_air", "CdA")
    om = [f"omega_{w}" for w in WHEELS]
    fx = [f"Fx_{w}" for w in WHEELS]
    v0 = 100 / 3.6
    r = run(fmu, 4.0, 1e-3, ["v_x", "s", "a_x"] + om + fx + [f"slip_{w}" for w in WHEELS],
            {"p_master": 150e5}, v0=v0, stop_below_speed=0.05)
    w = np.array([r[n] for n in om])
    assert np.all(w >= 0.0)
    slip = np.array([r[f"slip_{q}"] for q in WHEELS])
    for k in range(4):
        first = int(np.argmax(w[k] == 0.0))
        assert 0 < first and r["time"][first] < 0.5  # every wheel locks early
        assert np.all(w[k, first:] == 0.0)  # and stays exactly at zero, not just small
        assert np.all(slip[k, first:] == 1.0)
    # Newton in the test: m dv/dt = sum Fx - drag, integrated from the recorded forces
    t = r["time"]
    force = sum(r[n] for n in fx) - 0.5 * rho * cda * r["v_x"] ** 2
    a = force / m
    assert np.max(np.abs(a - r["a_x"])) < 1e-9 * 20
    v = v0 + np.concatenate([[0], np.cumsum(0.5 * (a[1:] + a[:-1]) * np.diff(t))])
    s = np.concatenate([[0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    assert abs(v[-1] - r["v_x"][-1]) < 0.01 * v0
    assert abs(s[-1] - r["s"][-1]) / r["s"][-1] < 0.02
    # and the textbook form with the distance-averaged deceleration
    mean_decel = -np.trapezoid(a * r["v_x"], t) / np.trapezoid(r["v_x"], t)
    s_book = (v0**2 - r["v_x"][-1] ** 2) / (2 * mean_decel)
    assert abs(s_book - r["s"][-1]) / r["s"][-1] < 0.02
    assert 15.0 < r["s"][-1] < 40.0


# ---- Magic Formula: an independent numpy evaluation of the shipped .tir ----------------

def read_tir(path: Path) -> dict[str, float]:
    """Numeric keys of a .tir file, read by co_sim's own reader (co_sim.tire.mf)."""
    return {k: v for k, v in tire_mf.read_tir(path).items() if isinstance(v, float)}


def mf_fx0(c: dict[str, float], kappa: np.ndarray, fz: float, lmux: float, ks: float = 1.0) -> np.ndarray:
    """Pure longitudinal MF 6.1 force (zero camber, nominal pressure, offsets zeroed); ks
    multiplies the slip stiffness (the plant's road factor mu^mu_stiffness_exp)."""
    fz0 = c["FNOMIN"] * c.get("LFZO", 1.0)
    dfz = (fz - fz0) / fz0
    cx = c["PCX1"] * c.get("LCX", 1.0)
    mux = (c["PDX1"] + c.get("PDX2", 0.0) * dfz) * lmux
    dx = mux * fz
    kx = fz * (c["PKX1"] + c.get("PKX2", 0.0) * dfz) * np.exp(c.get("PKX3", 0.0) * dfz) * c.get("LKX", 1.0) * ks
    bx = kx / (cx * dx)
    ex = (c.get("PEX1", 0) + c.get("PEX2", 0) * dfz + c.get("PEX3", 0) * dfz**2) * (
        1 - c.get("PEX4", 0) * np.sign(kappa)) * c.get("LEX", 1.0)
    ex = np.minimum(ex, 1.0)
    bk = bx * kappa
    return dx * np.sin(cx * np.arctan(bk - ex * (bk - np.arctan(bk))))


def mf_peak(c: dict[str, float], fz: float, lmux: float, ks: float = 1.0) -> tuple[float, float]:
    k = np.linspace(-1.0, 0.0, 200001)
    mu = -mf_fx0(c, k, fz, lmux, ks) / fz
    i = int(np.argmax(mu))
    lo, hi = k[max(i - 1, 0)], k[min(i + 1, len(k) - 1)]
    k = np.linspace(lo, hi, 20001)
    mu = -mf_fx0(c, k, fz, lmux, ks) / fz
    i = int(np.argmax(mu))
    return float(mu[i]), float(-k[i])


def test_mf_peak_outputs_match_numpy(fmu: PlantFmu) -> None:
    c = read_tir(R25B_TIR)
    lmux, q = fmu.start("mu_scale_tire"), fmu.start("mu_stiffness_exp")
    mu_road = [1.0, 0.8, 1.0, 0.5]
    out = FZ + [f"mu_peak_{w}" for w in WHEELS] + [f"slip_peak_{w}" for w in WHEELS]
    r = run(fmu, 0.01, 5e-3, out, {f"mu_{w}": mu for w, mu in zip(WHEELS, mu_road, strict=True)}, v0=0.0)
    for w, mu_r in zip(WHEELS, mu_road, strict=True):
        fz = r[f"Fz_{w}"][-1]
        mu_ref, slip_ref = mf_peak(c, fz, lmux * mu_r, mu_r**q)
        assert abs(r[f"mu_peak_{w}"][-1] - mu_ref) < 1e-5 * mu_ref
        assert abs(r[f"slip_peak_{w}"][-1] - slip_ref) < 2e-4
    # the scaled R25B peaks near 1.6 at these loads; the road scale multiplies it
    assert 1.5 < r["mu_peak_fl"][-1] < 1.9
    assert abs(r["mu_peak_rr"][-1] / r["mu_peak_rl"][-1] - 0.5) < 0.02


def _burckhardt_peak(c: tuple[float, float, float]) -> tuple[float, float]:
    """(peak mu, peak slip) by hand: s* = ln(c1 c2 / c3) / c2."""
    c1, c2, c3 = c
    s = float(np.log(c1 * c2 / c3) / c2)
    return c1 * (1 - float(np.exp(-c2 * s))) - c3 * s, s


BURCK_DRY, BURCK_WET, BURCK_SNOW = (1.2801, 23.99, 0.52), (0.857, 33.822, 0.347), (0.1946, 94.129, 0.0646)


@pytest.mark.parametrize("q", [None, 0.0, 0.3])
def test_mf_peak_slip_on_low_friction(fmu: PlantFmu, q: float | None) -> None:
    """slip_peak on the snow (front right) and wet (rear right) scales of Burckhardt's peaks,
    against dry (left, same static load): the slip stiffness times mu^q gives mu^(1 - q)."""
    mu_dry = _burckhardt_peak(BURCK_DRY)[0]
    snow, wet = _burckhardt_peak(BURCK_SNOW)[0] / mu_dry, _burckhardt_peak(BURCK_WET)[0] / mu_dry
    params = {} if q is None else {"mu_stiffness_exp": q}
    qq = fmu.start("mu_stiffness_exp") if q is None else q
    out = FZ + [f"slip_peak_{w}" for w in WHEELS]
    r = run(fmu, 0.01, 5e-3, out, {"mu_fl": 1.0, "mu_fr": snow, "mu_rl": 1.0, "mu_rr": wet}, v0=0.0, **params)
    assert r["Fz_fr"][-1] == pytest.approx(r["Fz_fl"][-1], rel=1e-6)
    ratio_snow = r["slip_peak_fr"][-1] / r["slip_peak_fl"][-1]
    assert ratio_snow == pytest.approx(snow ** (1 - qq), rel=1e-5)
    assert r["slip_peak_rr"][-1] / r["slip_peak_rl"][-1] == pytest.approx(wet ** (1 - qq), rel=1e-5)
    if q is None:  # the default: snow / dry within 30 % of Burckhardt's 0.060 / 0.170
        assert abs(ratio_snow / (_burckhardt_peak(BURCK_SNOW)[1] / _burckhardt_peak(BURCK_DRY)[1]) - 1) < 0.3
    if q == 0.0:  # friction scaling alone: the peak slip collapses with the friction
        assert ratio_snow == pytest.approx(snow, rel=0.02)


def test_burckhardt_peak_outputs(fmu: PlantFmu) -> None:
    """Burckhardt dry asphalt: s* = ln(c1 c2 / c3) / c2 (Kiencke and Nielsen table)."""
    c1, c2, c3 = 1.2801, 23.99, 0.52
    s_star = np.log(c1 * c2 / c3) / c2
    mu_star = c1 * (1 - np.exp(-c2 * s_star)) - c3 * s_star
    r = run(fmu, 0.01, 5e-3, ["mu_peak_fl", "slip_peak_fl"], v0=0.0, tire_model=2, surface=1)
    assert abs(r["slip_peak_fl"][-1] - s_star) < 1e-6
    assert abs(r["mu_peak_fl"][-1] - mu_star) < 1e-6


# ---- brake line -------------------------------------------------------------------------

def caliper_reference(fmu: PlantFmu, pm: float, t: np.ndarray) -> np.ndarray:
    """One front caliper filled through the open inlet (hydraulics.h equations, in scipy)."""
    rho, dp_lam, cd, d, c0, cinf, pc = par(fmu, "rho_fluid", "dp_lam", "Cd_in", "d_in_f", "C0_f", "Cinf_f", "p_c_f")
    k = cd * np.pi * d**2 / 4 * np.sqrt(2 / rho)
    eps = 1000.0

    def f(_t: float, y: np.ndarray) -> list[float]:
        p = y[0]
        dp = pm - p
        q = k * dp / (dp * dp + dp_lam**2) ** 0.25
        smax = 0.5 * (p + np.sqrt(p * p + eps * eps))
        return [q / (cinf + c0 / (1 + smax / pc))]

    return solve_ivp(f, (0, t[-1]), [0.0], t_eval=t, method="LSODA", rtol=1e-9, atol=1e-3).y[0]


def test_brake_line_step_dump_hold(fmu: PlantFmu) -> None:
    pm = 100e5
    out = [f"p_{w}" for w in WHEELS]
    p = Plant(fmu)
    try:
        p.init(v0=0.0)
        a = simulate(p, 0.08, 1e-3, out, {"p_master": pm})
        ref = caliper_reference(fmu, pm, a["time"])
        # the lag is the modelled one: matches the independent integration
        assert np.max(np.abs(a["p_fl"] - ref)) < 0.01 * pm
        i5 = np.searchsorted(a["time"], 0.005)
        assert a["p_fl"][i5] < 0.7 * pm and a["p_fl"][-1] > 0.97 * pm
        # dump fl, dump fr briefly then hold it, keep rl applied, hold rr
        b = simulate(p, 0.09, 1e-3, out, {"u_valve_fl": -1.0, "u_valve_fr": -1.0, "u_valve_rr": 0.0})
        p.set(u_valve_fr=0.0)
        c = simulate(p, 0.2, 1e-3, out)
    finally:
        p.free()
    assert np.all(np.diff(b["p_fl"][3:]) < 0) and b["p_fl"][-1] < 0.5 * pm
    # still falling towards the accumulator pressure (tiny ripple from the return pump)
    assert np.all(np.diff(c["p_fl"]) < 1e-4 * pm) and c["p_fl"][-1] < 0.1 * pm
    p_hold = c["p_fr"][20:]  # after the outlet valve's closing lag
    assert p_hold[0] < 0.95 * pm  # it had been partly dumped
    assert np.ptp(p_hold) < 0.005 * p_hold[0]
    assert np.all(np.abs(c["p_rl"] - pm) < 0.01 * pm) and np.all(np.abs(c["p_rr"] - pm) < 0.01 * pm)


def test_steady_cornering_yaw_and_roll_transfer(fmu: PlantFmu) -> None:
    """Constant small steer at low speed: yaw rate near the kinematic v delta / L, a_y = v r,
    and the steady roll balance moves sum(b_i dFz_i) = -m h a_y to the outer (right) wheels."""
    m, g, h, L, tf, tr = par(fmu, "m", "g", "h_cg", "wheelbase", "track_f", "track_r")
    v0, delta = 8.0, 0.03
    r = run(fmu, 3.0, 5e-3, FZ + ["yaw_rate", "a_y", "v_x", "v_y", "roll", "psi", "x", "y"]
            + [f"{c}_{w}" for c in ("x", "y") for w in WHEELS], {"steer": delta}, v0=v0, CdA=0.0, ClA=0.0,
            Crr=0.0)
    v, yr, ay = r["v_x"][-1], r["yaw_rate"][-1], r["a_y"][-1]
    assert yr > 0 and ay > 0 and r["roll"][-1] > 0  # left turn, body rolls out (left side up)
    assert abs(yr / (v * delta / L) - 1) < 0.1
    # steady state: a_y = v_x r (+ dv_y/dt = 0)
    assert abs(ay - (v * yr)) < 0.01 * ay
    fz = {w: r[f"Fz_{w}"][-1] for w in WHEELS}
    moment = tf / 2 * (fz["fl"] - fz["fr"]) + tr / 2 * (fz["rl"] - fz["rr"])
    assert abs(moment / (-m * h * ay) - 1) < 0.03
    # contact patches sit where the geometry puts them around the CG
    dx = r["x_fl"][-1] - r["x_rl"][-1]
    dy = r["y_fl"][-1] - r["y_rl"][-1]
    assert abs(np.hypot(dx, dy) - L) < 1e-3 * L + 0.5 * abs(tf - tr)
    assert abs(np.hypot(r["x_fl"][-1] - r["x_fr"][-1], r["y_fl"][-1] - r["y_fr"][-1]) - tf) < 1e-9


def test_wheel_lift_off_gives_exactly_zero_load(fmu: PlantFmu) -> None:
    """Strong aerodynamic lift lifts the car: vertical tyre forces reach exactly 0, never below."""
    r = run(fmu, 0.4, 2e-3, FZ + ["heave"], v0=60.0, ClA=-5.0)
    fz = np.array([r[n] for n in FZ])
    assert np.all(fz >= 0.0)
    assert np.any(fz == 0.0)
    assert r["heave"][-1] > 0.0


def test_pwm_mode_switches_valve_edges(fmu: PlantFmu) -> None:
    """pwm_mode 1: a duty of 0.5 on the inlet fills at about half the averaged flow and every
    PWM edge is an event (re-initialisation)."""
    f_pwm = 100.0
    res, reinits = {}, {}
    for mode in (0, 1):
        p = Plant(fmu)
        try:
            p.init(v0=0.0, pwm_mode=mode, f_pwm=f_pwm)
            res[mode] = simulate(p, 0.1, 1e-3, ["p_fl"], {"p_master": 100e5, **{f"u_valve_{w}": 0.5 for w in WHEELS}})
            reinits[mode] = p.get("n_reinit")[0]
        finally:
            p.free()
    edges = 2 * f_pwm * 0.1
    assert reinits[1] >= edges - 1
    assert reinits[0] < 5
    p0, p1 = res[0]["p_fl"][:31], res[1]["p_fl"][:31]  # first 30 ms, before the caliper is full
    # same mean fill rate, but PWM fills in bursts at the PWM period (smoothed by the valve lag)
    assert abs(p1[-1] - p0[-1]) < 0.15 * p0[-1]
    d0, d1 = np.diff(p0), np.diff(p1)
    assert d1.max() / d1.min() > 2.5 and d0.max() / d0.min() < 1.5
    spectrum = np.abs(np.fft.rfft(d1 - d1.mean()))
    freq = np.fft.rfftfreq(len(d1), 1e-3)
    assert abs(freq[np.argmax(spectrum)] - f_pwm) <= 1 / (len(d1) * 1e-3)


def test_locked_wheels_unlock_when_the_brake_releases(fmu: PlantFmu) -> None:
    """Lock all wheels, then dump the front calipers: the brake can no longer hold them
    against the tyre torque, they unlock (root) and spin back up to the road speed."""
    om = [f"omega_{w}" for w in WHEELS]
    p = Plant(fmu)
    try:
        p.init(v0=20.0)
        a = simulate(p, 0.3, 1e-3, om + ["v_x"], {"p_master": 150e5})
        assert np.all(np.array([a[n][-1] for n in om]) == 0.0)
        b = simulate(p, 0.6, 1e-3, om + ["v_x"], {"u_valve_fl": -1.0, "u_valve_fr": -1.0})
        n_roots = p.get("n_roots")[0]
    finally:
        p.free()
    R = fmu.start("R_wheel")
    assert np.all(np.array([b[n] for n in om]) >= 0.0)
    for w in ("fl", "fr"):
        assert abs(b[f"omega_{w}"][-1] * R / b["v_x"][-1] - 1) < 0.05  # rolling again
    assert np.all(b["omega_rl"] == 0.0) and np.all(b["omega_rr"] == 0.0)  # still held
    assert n_roots == 6  # 4 locks + 2 unlocks


def test_solver_failure_is_a_discard(fmu: PlantFmu) -> None:
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import fmi2Discard, fmi2LastSuccessfulTime

    p = Plant(fmu)
    try:
        p.init(tolerance=1e-10, v0=20.0, max_steps=30)
        p.step(1e-4)
        p.set(p_master=100e5)
        with pytest.raises(FMICallException) as e:
            p.slave.doStep(p.t, 0.05)  # needs far more than 30 internal steps
        assert e.value.status == fmi2Discard
        assert "solver failure" in p.messages() and "CVODE" in p.messages()
        assert p.slave.getRealStatus(fmi2LastSuccessfulTime) == pytest.approx(1e-4)
        assert p.get("v_x")[0] > 19.9  # outputs still those of the last successful time
    finally:
        p.free()


@pytest.mark.parametrize("surface, c", [(1, (1.2801, 23.99, 0.52)), (2, (0.857, 33.822, 0.347)),
                                        (6, (0.1946, 94.129, 0.0646)), (7, (0.05, 306.39, 0.0))])
def test_burckhardt_locked_stop_distance(fmu: PlantFmu, surface: int, c: tuple[float, float, float]) -> None:
    """Locked wheels on a Burckhardt road, no aero and no rolling resistance: the car slides
    with mu(1) = c1 (1 - exp(-c2)) - c3, so it stops in v0^2 / (2 g mu(1))."""
    g = fmu.start("g")
    c1, c2, c3 = c
    mu1 = c1 * (1 - np.exp(-c2)) - c3
    v0 = 10.0
    r = run(fmu, 30.0, 5e-3, ["v_x", "s", "omega_fl"], {"p_master": 150e5}, v0=v0, tire_model=2,
            surface=surface, CdA=0.0, ClA=0.0, Crr=0.0, stop_below_speed=0.02)
    assert r["v_x"][-1] < 0.02
    assert abs(r["s"][-1] / (v0**2 / (2 * g * mu1)) - 1) < 0.03


def test_car_stays_put_after_a_locked_stop(fmu: PlantFmu) -> None:
    """At rest with locked wheels the tyres only give back their elastic deflection (a few
    mm of rock-back), the sliding force does not push the car backwards."""
    r = run(fmu, 2.0, 2e-3, ["v_x", "x", "omega_fl", "omega_rl"], {"p_master": 150e5}, v0=15.0)
    i_stop = int(np.argmax(r["v_x"] <= 0.0))
    assert 0 < i_stop and r["time"][i_stop] < 1.5
    assert np.max(r["x"]) - r["x"][-1] < 0.02  # rock-back [m]
    assert np.min(r["v_x"]) > -0.5 and abs(r["v_x"][-1]) < 1e-3
    assert np.all(r["omega_fl"][i_stop:] == 0.0) and np.all(r["omega_rl"][i_stop:] == 0.0)
