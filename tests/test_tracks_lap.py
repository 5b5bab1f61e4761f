"""Lap KPIs (scenarios/tracks/lap.py) on synthetic signals whose answers are known by
construction: a car on the exact rules layout with chosen offsets, ABS and slip patterns."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from scenarios.tracks import convert, lap

ROOT = Path(__file__).resolve().parents[1]
TRACK = lap.read_track(ROOT / "scenarios" / "tracks" / "rules_layout.csv")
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
    sig = {"time": t, "plant.s": s, "plant.v_x": np.full_like(t, v), "plant.x": x + off * nx,
           "plant.y": y + off * ny, "driver.lap_count": (s >= total).astype(float)}
    for w, lat in (("fl", HALF_TRACK), ("fr", -HALF_TRACK), ("rl", HALF_TRACK), ("rr", -HALF_TRACK)):
        sig[f"plant.x_{w}"] = sig["plant.x"] + lat * nx
        sig[f"plant.y_{w}"] = sig["plant.y"] + lat * ny
        sig[f"plant.slip_{w}"] = np.zeros_like(t)
        sig[f"abs.abs_active_{w}"] = np.zeros_like(t)
    return sig


def test_centred_lap_is_on_track_with_exact_time_and_distance():
    sig = synthetic_run(lambda s: np.zeros_like(s))
    k = lap.lap_kpis(sig, TRACK)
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
    k = lap.lap_kpis(sig, TRACK)
    assert k["off_track"]
    assert k["max_wheel_offset_m"] == pytest.approx(1.0 + HALF_TRACK - 1.5, abs=1e-6)
    assert k["max_lateral_error_m"] == pytest.approx(1.0, abs=1e-6)
    # 0.85 m: the wheels at 1.45 m stay on
    k2 = lap.lap_kpis(synthetic_run(lambda s: np.where((s > 20) & (s < 30), 0.85, 0.0)), TRACK)
    assert not k2["off_track"]
    # after the lap the car may go anywhere
    total = sum(convert.segment_lengths())
    k3 = lap.lap_kpis(synthetic_run(lambda s: np.where(s > total + 1.0, 5.0, 0.0)), TRACK)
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
    k = lap.lap_kpis(sig, TRACK)
    assert k["abs_active_time_s"] == pytest.approx(0.60, abs=1e-9)
    assert k["wheel_lock_time_s"] == pytest.approx(0.30, abs=1e-9)


def test_unfinished_lap():
    sig = synthetic_run(lambda s: np.zeros_like(s))
    sig["driver.lap_count"] = np.zeros_like(sig["time"])
    k = lap.lap_kpis(sig, TRACK)
    assert not k["lap_completed"] and k["lap_time_s"] is None
    assert k["distance_m"] == pytest.approx(sig["plant.s"][-1])


def test_lap_scenarios_read(tmp_path):
    for name in ("lap_fsg.toml", "lap_fsg_wet.toml", "lap_michigan.toml"):
        scn = lap.load_lap_scenario(ROOT / "scenarios" / "lap" / name)
        assert Path(scn["params"]["driver"]["track_file"]).is_file()
        assert scn["params"]["plant"]["v0"] == scn["params"]["driver"]["v0"]
    wet = lap.load_lap_scenario(ROOT / "scenarios" / "lap" / "lap_fsg_wet.toml")
    # Burckhardt peaks: wet 0.857 (1 - e^-x) - 0.347 s* over dry, computed here from the table
    def peak(c1: float, c2: float, c3: float) -> float:
        s = math.log(c1 * c2 / c3) / c2
        return c1 * (1 - math.exp(-c2 * s)) - c3 * s
    assert wet["mu_road"] == pytest.approx(peak(0.857, 33.822, 0.347) / peak(1.2801, 23.99, 0.52), rel=1e-9)
    bad = tmp_path / "bad.toml"
    bad.write_text('v0_kmh = 40\nwheels = 3\n')
    with pytest.raises(ValueError, match="unknown key.*wheels"):
        lap.load_lap_scenario(bad)
