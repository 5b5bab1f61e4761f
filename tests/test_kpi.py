"""KPI formulas on synthetic signals whose KPIs follow from a hand calculation."""

import json
import math

import numpy as np
import pytest

from co_sim.kpi import KPI_NAMES, REQUIRED_SIGNALS, KpiError, compute_kpis, format_table, jsonable
from co_sim.signals import WHEELS

DT = 1e-3


def constant_decel_run(v0=25.0, a=10.0, t_on=0.2, t_end=None):
    """Vehicle at v0 until t_on, then constant deceleration a to standstill."""
    t_stop = t_on + v0 / a
    t_end = t_end or t_stop + 0.3
    t = np.arange(0.0, t_end + DT / 2, DT)
    tb = np.clip(t - t_on, 0.0, None)
    v = np.maximum(v0 - a * tb, 0.0)
    tc = np.minimum(tb, v0 / a)
    s = v0 * np.minimum(t, t_on) + v0 * tc - 0.5 * a * tc ** 2
    sig = {"time": t, "plant.v_x": v, "plant.s": s, "plant.x": s.copy(), "plant.y": np.zeros_like(t),
           "plant.v_y": np.zeros_like(t), "plant.psi": np.zeros_like(t),
           "plant.p_master": np.where(t >= t_on, 80e5, 0.0)}
    for w in WHEELS:
        sig[f"plant.Fz_{w}"] = np.full_like(t, 700.0)
        sig[f"plant.mu_peak_{w}"] = np.full_like(t, 1.5)
        sig[f"plant.Fx_{w}"] = -0.8 * 1.5 * 700.0 * (t >= t_on)
        sig[f"plant.Fy_{w}"] = np.zeros_like(t)
        sig[f"plant.slip_peak_{w}"] = np.full_like(t, 0.12)
        sig[f"plant.slip_{w}"] = np.where(t >= t_on, 0.17, 0.0)
        sig[f"abs.abs_active_{w}"] = (t >= t_on).astype(float)
        sig[f"abs.u_valve_{w}"] = np.ones_like(t)
    return sig, t_stop


def test_distance_time_decel_match_kinematics():
    v0, a, t_on = 25.0, 10.0, 0.2
    sig, t_stop = constant_decel_run(v0, a, t_on)
    k = compute_kpis(sig)
    # v < 0.1 first at t = t_on + (v0 - 0.1)/a, rounded up to the next sample
    t_first = t_on + (v0 - 0.1) / a
    assert k["stopping_time_s"] == pytest.approx(t_first - t_on, abs=1.5 * DT)
    d_expected = (v0 ** 2 - 0.1 ** 2) / (2 * a)
    assert k["stopping_distance_m"] == pytest.approx(d_expected, abs=v0 * 1.5 * DT)
    assert k["mean_decel_mps2"] == pytest.approx(a, rel=2e-3)
    assert k["stopped"] is True
    assert k["brake_onset_s"] == pytest.approx(t_on, abs=DT)
    assert k["v0_mps"] == v0


def test_adhesion_and_slip_error():
    sig, _ = constant_decel_run()
    k = compute_kpis(sig)
    assert k["adhesion_utilisation"] == pytest.approx(0.8, rel=1e-9)
    assert k["slip_rms_error"] == pytest.approx(0.05, rel=1e-9)


def test_slip_error_uses_only_abs_controlled_wheels():
    sig, _ = constant_decel_run()
    # rear wheels never in ABS and far from the peak: they must not count
    for w in ("rl", "rr"):
        sig[f"abs.abs_active_{w}"][:] = 0.0
        sig[f"plant.slip_{w}"][:] = 0.9
    assert compute_kpis(sig)["slip_rms_error"] == pytest.approx(0.05, rel=1e-9)
    # no wheel in ABS at all: all four count -> sqrt((2*0.05^2 + 2*0.78^2)/4) in the window
    for w in ("fl", "fr"):
        sig[f"abs.abs_active_{w}"][:] = 0.0
    assert compute_kpis(sig)["slip_rms_error"] == pytest.approx(math.sqrt((2 * 0.05 ** 2 + 2 * 0.78 ** 2) / 4),
                                                                rel=1e-9)


def test_adhesion_window_is_09_to_01_v0():
    sig, _ = constant_decel_run(v0=20.0, a=10.0, t_on=0.1)
    t, v = sig["time"], sig["plant.v_x"]
    # outside the window the tyres do nothing, inside they use 60 %: the KPI must see only the inside
    inside = (v <= 0.9 * 20.0) & (v > 0.1 * 20.0)
    for w in WHEELS:
        sig[f"plant.Fx_{w}"] = np.where(inside, -0.6 * 1.5 * 700.0, 0.0)
    k = compute_kpis(sig)
    # trapezoid over [k_a, k_b]: n samples inside, Fx already 0 at k_b -> last interval counts half
    n = np.count_nonzero(inside)
    assert k["adhesion_utilisation"] == pytest.approx(0.6 * (n - 0.5) / n, rel=1e-9)
    assert abs(k["adhesion_utilisation"] - 0.6) < 0.01
    assert t[1] - t[0] == pytest.approx(DT)


def test_lock_time_counts_union_of_wheels_above_2_mps():
    sig, t_stop = constant_decel_run(v0=25.0, a=10.0, t_on=0.2)
    t, v = sig["time"], sig["plant.v_x"]
    # fl locked during [0.5, 0.8), fr during [0.7, 1.0): union = [0.5, 1.0) = 0.5 s
    sig["plant.slip_fl"] = np.where((t >= 0.5 - 1e-9) & (t < 0.8 - 1e-9), 1.0, 0.1)
    sig["plant.slip_fr"] = np.where((t >= 0.7 - 1e-9) & (t < 1.0 - 1e-9), 1.0, 0.1)
    # rl locked near the end, below 2 m/s only: must not count (v < 2 from t = 0.2 + 2.3 s)
    sig["plant.slip_rl"] = np.where(t > 0.2 + 2.35, 1.0, 0.1)
    assert compute_kpis(sig)["wheel_lock_time_s"] == pytest.approx(0.5, abs=1.5 * DT)
    # and a lock that straddles v = 2 m/s counts only its part above
    sig["plant.slip_rl"] = np.where(t > 0.2 + 2.2, 1.0, 0.1)  # v = 2 at t = 0.2 + 2.3
    assert compute_kpis(sig)["wheel_lock_time_s"] == pytest.approx(0.6, abs=2.5 * DT)
    assert v[0] == 25.0


def test_yaw_and_lateral_deviation():
    sig, t_stop = constant_decel_run(v0=25.0, a=10.0, t_on=0.2)
    t = sig["time"]
    psi = 0.05 * np.sin(2 * np.pi * (t - 0.2) / 2.0) * (t >= 0.2)  # max 0.05 rad inside the stop
    sig["plant.psi"] = psi
    sig["plant.y"] = 0.3 * np.clip(t - 0.2, 0, None) ** 2
    k = compute_kpis(sig)
    assert k["yaw_deviation_deg"] == pytest.approx(math.degrees(0.05), rel=1e-4)
    t_first = 0.2 + (25.0 - 0.1) / 10.0
    assert k["lateral_deviation_m"] == pytest.approx(0.3 * (t_first - 0.2) ** 2, rel=2e-3)


def test_lateral_deviation_is_measured_from_the_initial_heading():
    sig, _ = constant_decel_run(v0=25.0, a=10.0, t_on=0.0)
    th = math.radians(30.0)
    s = sig["plant.s"]
    sig["plant.x"] = s * math.cos(th)
    sig["plant.y"] = s * math.sin(th)
    sig["plant.psi"] = np.full_like(s, th)
    k = compute_kpis(sig)
    assert k["lateral_deviation_m"] == pytest.approx(0.0, abs=1e-9)
    assert k["yaw_deviation_deg"] == pytest.approx(0.0, abs=1e-12)


def test_combined_utilisation_of_constant_forces():
    sig, _ = constant_decel_run()
    t = sig["time"]
    # Fx = 0.6 mu Fz, Fy = 0.8 mu Fz on every wheel from brake onset on: |F| = mu Fz -> 1.0; adhesion stays 0.6
    for w in WHEELS:
        sig[f"plant.Fx_{w}"] = -0.6 * 1.5 * 700.0 * (t >= 0.2)
        sig[f"plant.Fy_{w}"] = 0.8 * 1.5 * 700.0 * (t >= 0.2)
    k = compute_kpis(sig)
    assert k["adhesion_utilisation"] == pytest.approx(0.6, rel=1e-9)
    assert k["combined_utilisation"] == pytest.approx(1.0, rel=1e-9)
    # front wheels Fy only (0.5 mu Fz), rear wheels Fx only (0.3 mu Fz): (2 * 0.5 + 2 * 0.3) / 4 = 0.4
    for w in ("fl", "fr"):
        sig[f"plant.Fx_{w}"] = np.zeros_like(t)
        sig[f"plant.Fy_{w}"] = np.full_like(t, -0.5 * 1.5 * 700.0)
    for w in ("rl", "rr"):
        sig[f"plant.Fx_{w}"] = np.full_like(t, -0.3 * 1.5 * 700.0)
        sig[f"plant.Fy_{w}"] = np.zeros_like(t)
    k = compute_kpis(sig)
    assert k["combined_utilisation"] == pytest.approx(0.4, rel=1e-9)
    assert k["adhesion_utilisation"] == pytest.approx(0.15, rel=1e-9)


def test_combined_equals_adhesion_without_lateral_force():
    sig, _ = constant_decel_run()
    k = compute_kpis(sig)
    assert k["combined_utilisation"] == k["adhesion_utilisation"]


def test_sideslip_of_a_constant_sideslip_run():
    sig, _ = constant_decel_run(v0=25.0, a=10.0, t_on=0.2)
    v = sig["plant.v_x"].copy()
    beta = math.radians(-7.0)
    sig["plant.v_x"], sig["plant.v_y"] = v * math.cos(beta), v * math.sin(beta)
    k = compute_kpis(sig)
    assert k["sideslip_max_deg"] == pytest.approx(7.0, rel=1e-9)
    # the speed is unchanged, so are the other KPIs
    assert k["stopping_time_s"] == compute_kpis(constant_decel_run(v0=25.0, a=10.0, t_on=0.2)[0])["stopping_time_s"]


def test_sideslip_ignores_slow_samples_and_samples_outside_the_stop():
    sig, _ = constant_decel_run(v0=25.0, a=10.0, t_on=0.2)
    t, v = sig["time"], sig["plant.v_x"].copy()
    beta = np.where(v > 1.0, math.radians(3.0), math.radians(80.0))  # a spin near standstill: ignored
    beta[t < 0.2 - 1e-9] = math.radians(20.0)                        # before brake onset: ignored
    sig["plant.v_x"], sig["plant.v_y"] = v * np.cos(beta), v * np.sin(beta)
    assert compute_kpis(sig)["sideslip_max_deg"] == pytest.approx(3.0, rel=1e-9)
    # straight: 0; never above 1 m/s after brake onset: NaN
    assert compute_kpis(constant_decel_run()[0])["sideslip_max_deg"] == 0.0
    slow, _ = constant_decel_run(v0=0.9, a=1.0, t_on=0.2)
    assert math.isnan(compute_kpis(slow)["sideslip_max_deg"])


def circle_run(R=40.0, L=1.57, v0=25.0, a=8.0, t_on=0.2, psi0=0.3):
    """A constant-decel stop on a circle of radius R, neutral steer (v_y = 0, yaw rate v / R), delta = L / R."""
    sig, _ = constant_decel_run(v0=v0, a=a, t_on=t_on)
    s = sig["plant.s"]
    sig["plant.psi"] = psi0 + s / R
    sig["plant.x"] = R * np.sin(s / R)
    sig["plant.y"] = R * (1.0 - np.cos(s / R))
    sig["plant.steer"] = np.full_like(s, L / R)
    return sig


def test_yaw_deviation_is_zero_on_the_circle_the_steering_asks_for():
    R, L = 40.0, 1.57
    sig = circle_run(R, L)
    k = compute_kpis(sig, wheelbase=L)
    assert k["yaw_deviation_deg"] == pytest.approx(0.0, abs=1e-9)
    # the raw yaw angle is the arc travelled over R
    assert k["yaw_angle_deg"] == pytest.approx(math.degrees(k["stopping_distance_m"] / R), rel=1e-9)
    assert k["yaw_angle_deg"] > 40.0
    assert k["sideslip_max_deg"] == 0.0


def test_yaw_deviation_of_a_car_that_ploughs_straight_on():
    """Steering held at L/R but the car keeps its heading (locked fronts): the deviation is the yaw asked for."""
    R, L, v0, a = 40.0, 1.57, 25.0, 8.0
    sig = circle_run(R, L, v0=v0, a=a)
    sig["plant.psi"] = np.full_like(sig["time"], 0.3)
    k = compute_kpis(sig, wheelbase=L)
    t_first = 0.2 + (v0 - 0.1) / a
    d = v0 * (t_first - 0.2) - 0.5 * a * (t_first - 0.2) ** 2   # v_x integrated from onset to the stop
    assert k["yaw_deviation_deg"] == pytest.approx(math.degrees(d / R), abs=math.degrees(v0 * 2 * DT / R))
    assert k["yaw_angle_deg"] == 0.0
    # a wheelbase twice as long asks for half the yaw
    assert compute_kpis(sig, wheelbase=2 * L)["yaw_deviation_deg"] == pytest.approx(k["yaw_deviation_deg"] / 2,
                                                                                     rel=1e-12)


def test_yaw_reference_follows_a_steering_ramp():
    """v_x constant 20 m/s, delta ramps 0 -> 0.04 rad over 0.5 s from onset, heading constant:
    psi_ref - psi_on = v / L (0.04 / 0.5 * tau^2 / 2) during the ramp, + v / L 0.04 (tau - 0.25) after."""
    t = np.arange(0.0, 1.0 + DT / 2, DT)
    v, L, t_on = 20.0, 1.6, 0.1
    tau = np.clip(t - t_on, 0.0, None)
    n = len(t)
    sig = {k: x[:n] for k, x in constant_decel_run()[0].items()}  # tyre and ABS signals (3 s long) cut to 1 s
    sig.update({"time": t, "plant.v_x": np.full(n, v), "plant.v_y": np.zeros(n), "plant.psi": np.zeros(n),
                "plant.s": v * t, "plant.x": v * t, "plant.y": np.zeros(n),
                "plant.p_master": np.where(t >= t_on - 1e-9, 80e5, 0.0),
                "plant.steer": 0.04 * np.clip(tau / 0.5, 0.0, 1.0)})
    k = compute_kpis(sig, wheelbase=L)
    tau_end = t[-1] - t_on
    # trapezoid of a piecewise-linear delta with its kink on a sample: exact
    assert k["yaw_deviation_deg"] == pytest.approx(math.degrees(v / L * 0.04 * (tau_end - 0.25)), rel=1e-9)
    assert k["stopped"] is False


def test_yaw_deviation_without_steering_is_the_yaw_angle():
    sig, _ = constant_decel_run(v0=25.0, a=10.0, t_on=0.2)
    t = sig["time"]
    sig["plant.psi"] = 0.1 + 0.05 * np.sin(2 * np.pi * (t - 0.2) / 2.0) * (t >= 0.2)
    k = compute_kpis(sig)
    assert "plant.steer" not in sig
    assert k["yaw_deviation_deg"] == k["yaw_angle_deg"]
    sig["plant.steer"] = np.zeros_like(t)
    assert compute_kpis(sig)["yaw_deviation_deg"] == k["yaw_angle_deg"]
    with pytest.raises(KpiError, match="wheelbase"):
        compute_kpis(sig, wheelbase=0.0)


def test_valve_switches_count_state_changes():
    sig, _ = constant_decel_run()
    n = len(sig["time"])
    u = np.ones(n)
    u[100:110] = 0.0      # apply -> hold -> apply: 2
    u[200:210] = -1.0     # apply -> dump -> apply: 2
    u[300:305] = 0.9      # still apply: 0
    u[400:405] = -0.2     # hold band: 2
    sig["abs.u_valve_fl"] = u
    sig["abs.u_valve_rr"] = np.where(np.arange(n) >= 500, -0.5, 1.0)  # 1
    assert compute_kpis(sig)["valve_switches"] == 7


def test_speed_includes_the_lateral_velocity():
    """A car sliding sideways (v_x through zero, v_y large) has not stopped."""
    sig, _ = constant_decel_run(v0=25.0, a=10.0, t_on=0.2)
    t = sig["time"]
    v = sig["plant.v_x"].copy()
    ang = np.clip((t - 0.2) / 0.5, 0.0, 1.0) * np.pi / 2  # body turns 90 deg within 0.5 s
    sig["plant.v_x"], sig["plant.v_y"] = v * np.cos(ang), -v * np.sin(ang)
    k = compute_kpis(sig)
    assert k["stopping_time_s"] == pytest.approx((25.0 - 0.1) / 10.0, abs=1.5 * DT)
    assert k["mean_decel_mps2"] == pytest.approx(10.0, rel=2e-3)


def test_not_stopped_uses_last_sample():
    sig, t_stop = constant_decel_run(v0=25.0, a=10.0, t_on=0.2, t_end=1.2)
    k = compute_kpis(sig)
    assert k["stopped"] is False
    assert k["stopping_time_s"] == pytest.approx(1.0, abs=DT)
    assert k["stopping_distance_m"] == pytest.approx(25.0 * 1.0 - 0.5 * 10.0 * 1.0, abs=0.05)


def test_structured_array_input_and_missing_signal():
    sig, _ = constant_decel_run()
    arr = np.zeros(len(sig["time"]), dtype=[(n, "f8") for n in sig])
    for n, v in sig.items():
        arr[n] = v
    a, b = compute_kpis(arr), compute_kpis(sig)
    assert a == b
    del sig["plant.mu_peak_rr"]
    with pytest.raises(KpiError, match="plant.mu_peak_rr"):
        compute_kpis(sig)
    assert set(REQUIRED_SIGNALS) >= {"time", "plant.v_x"}


def test_json_and_table():
    sig, _ = constant_decel_run()
    k = compute_kpis(sig)
    k["adhesion_utilisation"] = float("nan")
    doc = json.loads(json.dumps(jsonable(k)))
    assert doc["adhesion_utilisation"] is None
    table = format_table({"ABS": k, "no ABS": compute_kpis(constant_decel_run()[0])})
    lines = table.splitlines()
    assert lines[0].split() == ["kpi", "ABS", "no", "ABS"]
    assert len(lines) == 2 + len(KPI_NAMES) + 1
