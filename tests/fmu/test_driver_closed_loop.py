"""Driver.fmu in closed loop with vehicle models written here (kinematic and dynamic
bicycle), on the rules layout whose geometry is known exactly; and the brake-test mode.

The lateral error is measured by the test itself against the exact centre line, not
taken from the FMU."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from fmi_helpers import LoggedSlave, check_serialized_state
from scenarios.tracks import convert

ROOT = Path(__file__).resolve().parents[2]
FMU = ROOT / "fmus" / "Driver.fmu"
pytestmark = pytest.mark.skipif(not FMU.is_file(), reason="fmus/Driver.fmu not built (make fmus)")

G = 9.80665
M, IZ, LF, LR, R = 280.0, 120.0, 0.832, 0.738, 0.229
WB = LF + LR
GF, GR = 5.3e-5, 3.2e-5  # brake gain per wheel [N.m/Pa]
HALF_TRACK = 0.6  # half the car's track width [m]


def dynamic_rhs(z: np.ndarray, steer: float, torque: float, p: float, mu: float) -> np.ndarray:
    """Planar bicycle: Magic-Formula-like axle forces with load from weight and downforce,
    a friction circle per axle, rear drive, brake torques from the master pressure, drag."""
    _, _, psi, vx, vy, r, _ = z
    q = 0.5 * 1.2 * vx * vx
    fz_f = M * G * LR / WB + 0.47 * q * 3.2
    fz_r = M * G * LF / WB + 0.53 * q * 3.2
    vxs = max(vx, 1.0)
    a_f = steer - math.atan2(vy + LF * r, vxs)
    a_r = -math.atan2(vy - LR * r, vxs)

    def axle(alpha: float, fz: float, fx: float) -> tuple[float, float]:
        d = mu * fz
        b = 20.0 * fz / (1.4 * d)
        fx = max(-d, min(d, fx))
        return fx, d * math.sin(1.4 * math.atan(b * alpha)) * math.sqrt(max(0.0, 1 - (fx / d) ** 2))

    fxf, fyf = axle(a_f, fz_f, -p * 2 * GF / R)
    fxr, fyr = axle(a_r, fz_r, 2 * torque / R - p * 2 * GR / R)
    c, s = math.cos(steer), math.sin(steer)
    dvx = (fxr + fxf * c - fyf * s - q * 1.3) / M + vy * r
    dvy = (fyr + fyf * c + fxf * s) / M - vx * r
    dr = (LF * (fyf * c + fxf * s) - LR * fyr) / IZ
    return np.array([vx * math.cos(psi) - vy * math.sin(psi), vx * math.sin(psi) + vy * math.cos(psi), r, dvx, dvy,
                     dr, math.hypot(vx, vy)])


def kinematic_rhs(z: np.ndarray, steer: float, torque: float, p: float, mu: float) -> np.ndarray:
    """Kinematic bicycle about the CG; longitudinal force limited to mu m g."""
    _, _, psi, vx, _, _, _ = z
    f = 2 * torque / R - p * 2 * (GF + GR) / R - 0.5 * 1.2 * 1.3 * vx * vx
    a = max(-mu * G, min(mu * G, f / M))
    beta = math.atan(LR / WB * math.tan(steer))
    return np.array([vx * math.cos(psi + beta), vx * math.sin(psi + beta), vx * math.cos(beta) * math.tan(steer) / WB,
                     a, 0.0, 0.0, vx])


def drive_lap(model: str, mu_tyre: float = 1.5, h: float = 1e-3, t_max: float = 120.0, **params) -> dict:
    rhs = dynamic_rhs if model == "dynamic" else kinematic_rhs
    drv = LoggedSlave(FMU)
    try:
        v0 = 10.0
        drv.set(**params)
        drv.initialize(v_x=v0)
        out = [drv.vr[n] for n in ("p_master", "steer", "T_drive_rl", "T_drive_rr", "lateral_error", "v_target")]
        inp = [drv.vr[n] for n in ("x", "y", "psi", "v_x", "s")]
        lap_vr = [drv.vr["lap_count"]]
        z = np.array([0.0, 0.0, 0.0, v0, 0.0, 0.0, 0.0])
        rows = []
        t = 0.0
        while t < t_max:
            drv.slave.setReal(inp, [z[0], z[1], z[2], z[3], z[6]])
            drv.slave.doStep(t, h)
            p, steer, t_rl, t_rr, lat, vt = drv.slave.getReal(out)
            lap = drv.slave.getInteger(lap_vr)[0]
            rows.append((t, *z, steer, p, t_rl, t_rr, lat, vt, lap))
            if lap >= 1:
                break
            k1 = rhs(z, steer, t_rl, p, mu_tyre)
            k2 = rhs(z + 0.5 * h * k1, steer, t_rl, p, mu_tyre)
            z = z + h * k2
            t += h
        res = {"rows": np.array(rows), "last_lap_time": drv.real("last_lap_time")[0], "log": drv.log_text()}
    finally:
        drv.free()
    return res


def exact_lateral_error(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Distance of each point from the exact rules-layout centre line: point to the
    polyline through 0.05 m samples of the exact geometry (chord sag below 1e-4 m)."""
    total = sum(convert.segment_lengths())
    s = np.linspace(0.0, total, int(total / 0.05) + 1)
    cx, cy, _, _ = convert.layout_eval(s)
    ax, ay, ex, ey = cx[:-1], cy[:-1], np.diff(cx), np.diff(cy)
    out = np.empty(len(x))
    for i0 in range(0, len(x), 200):
        px, py = x[i0:i0 + 200, None], y[i0:i0 + 200, None]
        u = np.clip(((px - ax) * ex + (py - ay) * ey) / (ex * ex + ey * ey), 0.0, 1.0)
        out[i0:i0 + 200] = np.min(np.hypot(px - ax - u * ex, py - ay - u * ey), axis=1)
    return out


@pytest.fixture(scope="module")
def dynamic_lap() -> dict:
    return drive_lap("dynamic", track_file="rules_layout.csv", mu=1.0)


def test_pure_pursuit_keeps_dynamic_car_within_half_a_metre(dynamic_lap):
    rows = dynamic_lap["rows"]
    t, x, y, vx = rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 4]
    lap = rows[:, -1]
    assert lap[-1] == 1, "lap not completed"
    err = exact_lateral_error(x, y)
    assert err.max() < 0.5
    # the car really drove: moderate but not crawling (the profile with mu 1.0 of 1.5)
    assert 15.0 < vx.max() < 33.0 and vx.min() > 5.0
    # every wheel stays on the 3 m wide track
    assert (err + HALF_TRACK < convert.LAYOUT_HALF_WIDTH).all()
    # the FMU's own lateral error is the same distance, up to the sag of the track's 1 m
    # chords on the 5 m hairpins: 1^2 / (8 * 5) = 0.025 m
    assert np.abs(np.abs(rows[:, -3]) - err).max() < 0.03
    # lap time: the test's own detection of the start line (x = 0 crossed upwards near y = 0)
    k = np.where((x[:-1] < 0) & (x[1:] >= 0) & (np.abs(y[1:]) < 2))[0]
    assert len(k) == 1
    t_cross = t[k[0]] + (t[k[0] + 1] - t[k[0]]) * (0 - x[k[0]]) / (x[k[0] + 1] - x[k[0]])
    assert dynamic_lap["last_lap_time"] == pytest.approx(t_cross, abs=2e-3)


def test_speed_follows_the_target(dynamic_lap):
    rows = dynamic_lap["rows"]
    vx, vt = rows[:, 4], rows[:, -2]
    # speed error small on average; below target mostly when the car cannot accelerate as fast
    err = vx - vt
    assert np.sqrt(np.mean(err[2000:] ** 2)) < 1.5
    assert err.max() < 1.5  # never much faster than the driver wants
    # braking happens (before the hairpins) and throttle is never on with the brake
    p, t_rl = rows[:, 9], rows[:, 10]
    assert p.max() > 20e5
    assert not ((p > 0) & (t_rl > 0)).any()
    assert (rows[:, 10] == rows[:, 11]).all()  # both rear wheels get the same torque


def test_steering_is_rate_and_angle_limited(dynamic_lap):
    rows = dynamic_lap["rows"]
    steer = rows[:, 8]
    assert np.abs(steer).max() <= 0.45 + 1e-12
    assert np.abs(np.diff(steer)).max() <= 2.0 * 1e-3 + 1e-12
    # and it did turn: the hairpins need about atan(L / 5 m) = 0.30 rad
    assert np.abs(steer).max() > 0.25


def test_lap_is_identical_when_run_twice(dynamic_lap):
    again = drive_lap("dynamic", track_file="rules_layout.csv", mu=1.0)
    assert np.array_equal(again["rows"], dynamic_lap["rows"])


@pytest.mark.parametrize("lateral_mode", [1, 2], ids=["pure_pursuit", "stanley"])
def test_kinematic_car_follows_the_layout(lateral_mode):
    res = drive_lap("kinematic", track_file="rules_layout.csv", mu=1.0, lateral_mode=lateral_mode,
                    stanley_gain=5.0)
    rows = res["rows"]
    assert rows[-1, -1] == 1
    assert exact_lateral_error(rows[:, 1], rows[:, 2]).max() < 0.5


def test_driver_state_restores_bit_identically():
    drv = LoggedSlave(FMU)
    try:
        drv.set(track_file="rules_layout.csv")
        drv.initialize(v_x=10.0)
        inp = [drv.vr[n] for n in ("x", "y", "psi", "v_x", "s")]
        out = [drv.vr[n] for n in ("steer", "p_master", "T_drive_rl", "s_track", "lateral_error", "v_target")]

        def run(t0: float, n: int) -> list[list[float]]:
            res = []
            for k in range(n):
                t = t0 + k * 1e-3
                drv.slave.setReal(inp, [10.0 * t, 0.2 * math.sin(t), 0.01, 10.0, 10.0 * t])
                drv.slave.doStep(t, 1e-3)
                res.append(drv.slave.getReal(out))
            return res

        run(0.0, 200)
        state = drv.slave.serializeFMUstate(drv.slave.getFMUstate())
        a = run(0.2, 300)
        drv.slave.setFMUstate(drv.slave.deSerializeFMUstate(state))
        b = run(0.2, 300)
        assert a == b
        check_serialized_state(state, drv)  # drv has run on since: its own state differs from the blob's
    finally:
        drv.free()


def test_brake_test_mode_holds_v0_then_ramps_the_pressure():
    drv = LoggedSlave(FMU)
    try:
        v0, t_brake, p_brake, t_ramp = 20.0, 0.5, 80e5, 0.2
        drv.set(mode=1, v0=v0, t_brake=t_brake, p_brake=p_brake, t_ramp=t_ramp, steer_hold=0.01,
                track_file="does-not-matter.csv")  # mode 1 reads no track
        drv.initialize(v_x=v0)
        inp = [drv.vr[n] for n in ("x", "y", "psi", "v_x", "s")]
        out = [drv.vr[n] for n in ("p_master", "steer", "T_drive_rl", "T_drive_rr")]
        h, v, s, t = 1e-3, v0, 0.0, 0.0
        rows = []
        while t < 1.0:
            drv.slave.setReal(inp, [s, 0.0, 0.0, v, s])
            drv.slave.doStep(t, h)
            p, steer, t_rl, t_rr = drv.slave.getReal(out)
            rows.append((t, v, p, steer, t_rl, t_rr))
            # point mass: drive torque, brakes, drag
            f = 2 * t_rl / R - p * 2 * (GF + GR) / R - 0.5 * 1.2 * 1.3 * v * v - 0.015 * M * G
            v += h * f / M
            s += h * v
            t += h
    finally:
        drv.free()
    r = np.array(rows)
    before = r[:, 0] < t_brake
    assert (r[before, 2] == 0).all()
    # speed held at v0 against drag and rolling resistance (the driver's feed-forward uses
    # the same figures as this point mass, so the hold is nearly exact)
    assert np.abs(r[before, 1] - v0).max() < 0.01
    assert r[before, 4].min() > 0
    assert (r[:, 3] == 0.01).all()
    ramp = (r[:, 0] >= t_brake) & (r[:, 0] <= t_brake + t_ramp)
    expected = p_brake * (r[ramp, 0] - t_brake) / t_ramp
    assert np.allclose(r[ramp, 2], expected, rtol=0, atol=1.0)
    assert (r[r[:, 0] > t_brake + t_ramp, 2] == p_brake).all()
    assert (r[~before, 4] == 0).all()


def test_brake_test_mode_ramps_the_steering():
    """steer_t0 = 0.3 s, steer_ramp = 0.4 s, steer_hold = 0.05 rad: 0 before 0.3 s, 0.05 (t - 0.3) / 0.4
    up to 0.7 s, then 0.05 (the outputs of the step starting at t are those at t)."""
    drv = LoggedSlave(FMU)
    try:
        drv.set(mode=1, v0=20.0, t_brake=0.3, steer_hold=0.05, steer_t0=0.3, steer_ramp=0.4)
        drv.initialize(v_x=20.0)
        inp = [drv.vr[n] for n in ("x", "y", "psi", "v_x", "s")]
        h, steer = 1e-3, {}
        for k in range(1000):
            t = k * h
            drv.slave.setReal(inp, [20.0 * t, 0.0, 0.0, 20.0, 20.0 * t])
            drv.slave.doStep(t, h)
            steer[k] = drv.slave.getReal([drv.vr["steer"]])[0]
    finally:
        drv.free()
    for k, expected in ((0, 0.0), (299, 0.0), (300, 0.0), (400, 0.0125), (500, 0.025), (600, 0.0375),
                        (699, 0.05 * 0.399 / 0.4), (700, 0.05), (999, 0.05)):
        assert steer[k] == pytest.approx(expected, abs=1e-15), (k, steer[k])
    # linear inside the ramp
    inside = np.array([steer[k] for k in range(300, 700)])
    assert np.allclose(np.diff(inside), 0.05 * 1e-3 / 0.4, rtol=0, atol=1e-12)


def test_brake_test_steering_defaults_hold_from_the_start():
    drv = LoggedSlave(FMU)
    try:
        drv.set(mode=1, v0=20.0, steer_hold=0.03)
        drv.initialize(v_x=20.0)
        assert drv.slave.getReal([drv.vr["steer"]])[0] == 0.03
        drv.slave.doStep(0.0, 1e-3)
        assert drv.slave.getReal([drv.vr["steer"]])[0] == 0.03
    finally:
        drv.free()


def test_outputs_in_initialization_mode_match_those_after_it():
    # importers such as libcosim read outputs before fmi2ExitInitializationMode
    drv = LoggedSlave(FMU)
    try:
        names = ("steer", "p_master", "T_drive_rl", "v_target", "lateral_error", "s_track", "track_length")
        drv.set(track_file="rules_layout.csv")
        drv.slave.setupExperiment(startTime=0.0)
        drv.slave.enterInitializationMode()
        drv.set(v_x=10.0, y=0.3, x=2.0)
        during = drv.real(*names)
        drv.slave.exitInitializationMode()
        after = drv.real(*names)
        assert during == after
        assert during[2] > 0 and during[4] == pytest.approx(0.3) and during[5] == pytest.approx(2.0)
    finally:
        drv.free()
