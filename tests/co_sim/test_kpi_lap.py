"""Lap KPIs (co_sim.kpi.compute_lap_kpis) on synthetic signals whose answers are known by
construction: a car on the exact rules layout with chosen offsets, ABS and slip patterns; and the
lap scenarios' [driver]/[stop] keys as co_sim's scenario loader reads and checks them."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from co_sim.kpi import compute_lap_kpis, read_track, track_offsets
from co_sim.scenario import ScenarioError, load_scenario
from co_sim.system import default_system_path, load_system
from scenarios.tracks import convert

ROOT = Path(__file__).resolve().parents[2]
TRACK = read_track(ROOT / "scenarios" / "tracks" / "rules_layout.csv")
SSP = default_system_path()
needs_driver = pytest.mark.skipif(not (SSP.is_file() and "driver" in load_system(SSP).components),
                                  reason="fmus/AbsSystem.ssp with a driver not built (make ssp)")
HALF_TRACK = 0.6


def synthetic_run(offset, dt: float = 0.01, v: float = 10.0) -> dict[str, np.ndarray]:
    """A car at constant speed along the exact centre line, `offset(s)` to the left of it,
    heading along the line, completing one lap (lap_count 1 from the first sample past
    the lap length)."""
    total = sum(convert.segment_lengths())
    t = np.arange(0.0, total / v + 0.5, dt)
    s = v * t
    x, y, h, _ = convert.layout_eval(np.mod(s, total))
    off = offset(s)
    nx, ny = -np.sin(h), np.cos(h)
    sig = {"time": t, "plant.s": s, "plant.v_x": np.full_like(t, v), "plant.v_y": np.zeros_like(t),
           "plant.x": x + off * nx,
           "plant.y": y + off * ny, "driver.lap_count": (s >= total).astype(float)}
    for w, lat in (("fl", HALF_TRACK), ("fr", -HALF_TRACK), ("rl", HALF_TRACK), ("rr", -HALF_TRACK)):
        sig[f"plant.x_{w}"] = sig["plant.x"] + lat * nx
        sig[f"plant.y_{w}"] = sig["plant.y"] + lat * ny
        sig[f"plant.slip_{w}"] = np.zeros_like(t)
        sig[f"abs.abs_active_{w}"] = np.zeros_like(t)
    return sig


def test_centred_lap_is_on_track_with_exact_time_and_distance():
    sig = synthetic_run(lambda s: np.zeros_like(s))
    k = compute_lap_kpis(sig, TRACK)
    total = sum(convert.segment_lengths())
    assert k["lap_completed"]
    # first sample at or past the lap length: t = ceil(total / v / dt) * dt
    t_lap = math.ceil(total / 10.0 / 0.01 - 1e-9) * 0.01
    assert k["lap_time_s"] == pytest.approx(t_lap, abs=1e-9)
    assert k["distance_m"] == pytest.approx(10.0 * t_lap, abs=1e-9)
    assert k["max_lateral_error_m"] < 0.026  # sag of 1 m chords on the 5 m hairpins
    assert not k["off_track"]
    # each wheel is 0.6 m from the centre of a 1.5 m half-width: margin 0.9 m
    assert k["max_wheel_offset_m"] == pytest.approx(HALF_TRACK - 1.5, abs=0.03)
    assert k["abs_active_time_s"] == 0.0 and k["wheel_lock_time_s"] == 0.0
    assert k["min_speed_mps"] == 10.0 and k["mean_speed_mps"] == pytest.approx(10.0)


def test_a_wheel_over_the_edge_is_off_track():
    # a 1.0 m offset to the left for 10 m on the first straight: the left wheels at 1.6 m > 1.5 m
    sig = synthetic_run(lambda s: np.where((s > 20) & (s < 30), 1.0, 0.0))
    k = compute_lap_kpis(sig, TRACK)
    assert k["off_track"]
    assert k["max_wheel_offset_m"] == pytest.approx(1.0 + HALF_TRACK - 1.5, abs=1e-6)
    assert k["max_lateral_error_m"] == pytest.approx(1.0, abs=1e-6)
    # 0.85 m: the wheels at 1.45 m stay on
    k2 = compute_lap_kpis(synthetic_run(lambda s: np.where((s > 20) & (s < 30), 0.85, 0.0)), TRACK)
    assert not k2["off_track"]
    # after the lap the car may go anywhere
    total = sum(convert.segment_lengths())
    k3 = compute_lap_kpis(synthetic_run(lambda s: np.where(s > total + 1.0, 5.0, 0.0)), TRACK)
    assert not k3["off_track"]


def test_abs_and_lock_times_count_sample_intervals():
    sig = synthetic_run(lambda s: np.zeros_like(s))
    t = sig["time"]
    n = len(t)
    sig["abs.abs_active_fl"][100:150] = 1.0  # 50 intervals of 0.01 s
    sig["abs.abs_active_rr"][140:160] = 1.0  # overlaps 10: union 60 intervals
    sig["plant.slip_fr"][200:230] = 1.0       # 30 intervals locked at 10 m/s
    sig["plant.v_x"] = sig["plant.v_x"].copy()
    sig["plant.slip_rl"][n - 40:n - 1] = 0.99
    sig["plant.v_x"][n - 40:n - 1] = 1.5      # locked below 2 m/s: not counted
    k = compute_lap_kpis(sig, TRACK)
    assert k["abs_active_time_s"] == pytest.approx(0.60, abs=1e-9)
    assert k["wheel_lock_time_s"] == pytest.approx(0.30, abs=1e-9)


def test_unfinished_lap():
    sig = synthetic_run(lambda s: np.zeros_like(s))
    sig["driver.lap_count"] = np.zeros_like(sig["time"])
    k = compute_lap_kpis(sig, TRACK)
    assert not k["lap_completed"] and k["lap_time_s"] is None
    assert k["distance_m"] == pytest.approx(sig["plant.s"][-1])


def test_offsets_agree_with_brute_force():
    """The k-d tree search of the nearest segment against all segments, on points across the track."""
    rng = np.random.default_rng(1)
    i = rng.integers(0, len(TRACK.x), 400)
    px = TRACK.x[i] + rng.uniform(-2.5, 2.5, 400)
    py = TRACK.y[i] + rng.uniform(-2.5, 2.5, 400)
    off, edge = track_offsets(TRACK, px, py)
    n = len(TRACK.x)
    j = (np.arange(n) + 1) % n
    ax, ay, ex, ey = TRACK.x, TRACK.y, TRACK.x[j] - TRACK.x, TRACK.y[j] - TRACK.y
    u = np.clip(((px[:, None] - ax) * ex + (py[:, None] - ay) * ey) / (ex * ex + ey * ey), 0, 1)
    d = np.hypot(px[:, None] - ax - u * ex, py[:, None] - ay - u * ey)
    np.testing.assert_allclose(np.abs(off), d.min(axis=1), atol=1e-12)
    assert np.all((edge > 1.0) & (edge < 3.0))


@needs_driver
def test_lap_scenarios_read(tmp_path):
    for name in ("lap_fsg.toml", "lap_fsg_wet.toml", "lap_michigan.toml"):
        scn = load_scenario(ROOT / "scenarios" / name)
        pd = scn.parameters["driver"]
        assert pd["mode"] == 2 and Path(pd["track_file"]).is_file()
        assert scn.lap is not None and scn.lap.laps == 1 and Path(pd["track_file"]) == scn.lap.track_file
        assert pd["v0"] == scn.parameters["plant"]["v0"]
        assert pd["n_laps"] == 1
        # the SSP binds T_drive_max = 0 for the coasting brake test; a lap drives with the FMU's 300 N m
        assert pd["T_drive_max"] == 300.0
    wet = load_scenario(ROOT / "scenarios" / "lap_fsg_wet.toml")
    assert wet.parameters["driver"]["mu"] == 1.2 and wet.parameters["driver"]["aggressiveness"] == 1.8
    # Burckhardt peaks: wet 0.857 (1 - e^-x) - 0.347 s* over dry, computed here from the table
    def peak(c1: float, c2: float, c3: float) -> float:
        s = math.log(c1 * c2 / c3) / c2
        return c1 * (1 - math.exp(-c2 * s)) - c3 * s
    road = wet.road.compile(wet.tire_model, wet.road_reference)
    assert road.uniform and road.left[0] == pytest.approx(peak(0.857, 33.822, 0.347) / peak(1.2801, 23.99, 0.52),
                                                          rel=1e-9)


@needs_driver
@pytest.mark.parametrize("body, key, what", [
    ("[driver]\nmode = 2\nwheels = 3\n", "driver.wheels", "unknown key"),
    ("[driver]\nmode = 2\nmu = 9.0\n", "driver.mu", "out of range"),
    ("[driver]\nmode = 3\n", "driver.mode", "out of range"),
    ("[driver]\nmode = 2\ntrack_file = \"nowhere.csv\"\n", "driver.track_file", "file not found"),
    ("[driver]\nmode = 2\npressure_bar = 80\n", "driver.pressure_bar", "only for the straight-line brake test"),
    ("[driver]\ntrack_file = \"tracks/fsg.csv\"\n", "driver.track_file", "only for a lap"),
    ("[stop]\nlaps = 2\n", "stop.laps", "only for a lap"),
    ("[driver]\nmode = 2\n[stop]\nlaps = 0\n", "stop.laps", "out of range"),
    ("[driver]\nmode = 2\n[parameters]\n\"driver.mode\" = 2\n", 'parameters."driver.mode"', "driver.mode"),
    ("[driver]\nmode = 2\nmu = 1.2\n[parameters]\n\"driver.mu\" = 1.3\n", "driver.mu", "one place"),
])
def test_bad_lap_keys_name_file_key_and_allowed(tmp_path, body, key, what):
    p = tmp_path / "scenarios" / "bad.toml"
    p.parent.mkdir()
    (p.parent / "tracks").mkdir()
    (p.parent / "tracks" / "fsg.csv").write_text((ROOT / "scenarios" / "tracks" / "fsg.csv").read_text())
    p.write_text(body)
    with pytest.raises(ScenarioError) as e:
        load_scenario(p)
    msg = str(e.value)
    assert str(p) in msg and f"'{key}'" in msg and what in msg, msg


@needs_driver
def test_track_file_relative_to_the_scenario(tmp_path):
    d = tmp_path / "elsewhere"
    d.mkdir()
    (d / "t.csv").write_text((ROOT / "scenarios" / "tracks" / "rules_layout.csv").read_text())
    p = d / "lap.toml"
    p.write_text('[driver]\nmode = 2\ntrack_file = "t.csv"\n[stop]\nlaps = 2\n')
    scn = load_scenario(p)
    assert scn.lap.track_file == (d / "t.csv").resolve() and scn.lap.laps == 2
    assert scn.parameters["driver"]["n_laps"] == 2


@needs_driver
def test_bad_track_file_stops_with_the_drivers_message(tmp_path):
    """A track file that exists but does not parse: the master stops with the Driver's error naming file and line."""
    from co_sim import master

    (tmp_path / "t.csv").write_text("s_m,x_m,y_m,w_left_m,w_right_m\n0,0,0,1.5,1.5\n1,1,0,abc,1.5\n")
    p = tmp_path / "lap.toml"
    p.write_text('[driver]\nmode = 2\ntrack_file = "t.csv"\n[stop]\nt_max = 1.0\n')
    with pytest.raises(master.SimulationError) as e:
        master.run(load_scenario(p))
    msg = str(e.value)
    assert "FMU 'driver'" in msg and "fmi2ExitInitializationMode" in msg
    assert str(tmp_path / "t.csv") in msg and "line 3" in msg and "w_left_m" in msg
