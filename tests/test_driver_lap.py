"""Full laps of the FSG track with the plant, the ABS controller and the driver FMUs:
the car completes the lap with ABS without leaving the track; on the wet lap the late-
braking driver locks wheels without ABS and not with it; a lap run twice is identical.

The three FMUs are wired by scenarios/tracks/lap.run_lap (the master's Gauss-Seidel
order) because co_sim's master does not run a driver component yet. The KPIs come from
lap.lap_kpis (tested on synthetic signals in test_tracks_lap.py) and are cross-checked
here against the raw signals."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from scenarios.tracks import lap

ROOT = Path(__file__).resolve().parents[1]
FMUS = ROOT / "fmus"
NEEDED = [FMUS / f"{n}.fmu" for n in ("VehiclePlant", "AbsController", "Driver")]
pytestmark = pytest.mark.skipif(not all(p.is_file() for p in NEEDED), reason="plant/controller/driver FMUs not built")
SCN = ROOT / "scenarios" / "lap"
TRACK = lap.read_track(ROOT / "scenarios" / "tracks" / "fsg.csv")


def run(name: str, abs_on: bool) -> tuple[dict[str, np.ndarray], dict]:
    scn = lap.load_lap_scenario(SCN / name)
    params = {c: dict(v) for c, v in scn["params"].items()}
    params["abs"]["abs_enabled"] = abs_on
    sig = lap.run_lap(params, scn["mu_road"], t_max=scn["t_max"])
    return sig, lap.lap_kpis(sig, TRACK, decimate=2)


@pytest.fixture(scope="module")
def dry_abs():
    return run("lap_fsg.toml", True)


@pytest.fixture(scope="module")
def wet():
    return {"abs": run("lap_fsg_wet.toml", True), "none": run("lap_fsg_wet.toml", False)}


def test_dry_lap_with_abs_completes_on_track(dry_abs):
    sig, k = dry_abs
    assert k["lap_completed"] and not k["off_track"]
    assert k["wheel_lock_time_s"] == 0.0
    # the driver's own lap time (interpolated crossing) agrees with the first sample past it
    assert sig["driver.last_lap_time"][-1] == pytest.approx(k["lap_time_s"], abs=1.5e-3)
    # a plausible FS lap of the 309 m FSG track drive: 20..35 s, 309 m driven
    assert 20.0 < k["lap_time_s"] < 35.0
    assert k["distance_m"] == pytest.approx(309.0, rel=0.02)
    # racing speed on the real plant: the path follower stays within 0.75 m of the centre
    assert k["max_lateral_error_m"] < 0.75
    # ... and the driver's own lateral error (same quantity, its projection) agrees
    lat = np.abs(sig["driver.lateral_error"])
    assert abs(lat.max() - k["max_lateral_error_m"]) < 0.05
    # the driver did brake at the limit somewhere: ABS acted
    assert k["abs_active_time_s"] > 0.0
    assert sig["driver.p_master"].max() > 60e5


def test_wet_lap_locks_without_abs_and_not_with_it(wet):
    sig_n, k_n = wet["none"]
    sig_a, k_a = wet["abs"]
    assert k_n["wheel_lock_time_s"] > 0.5
    assert k_a["wheel_lock_time_s"] == 0.0
    # recomputed from the raw slips: any wheel above 0.95 while v_x > 2 m/s
    for sig, expect_lock in ((sig_n, True), (sig_a, False)):
        slip = np.max([sig[f"plant.slip_{w}"] for w in lap.WHEELS], axis=0)
        locked = (slip > 0.95) & (sig["plant.v_x"] > 2.0)
        assert locked.any() == expect_lock
    assert k_a["lap_completed"] and not k_a["off_track"]
    assert k_n["abs_active_time_s"] == 0.0 and k_a["abs_active_time_s"] > 0.0


def test_lap_is_identical_when_run_twice(wet):
    again, _ = run("lap_fsg_wet.toml", True)
    first, _ = wet["abs"]
    assert set(again) == set(first)
    for n in first:
        assert np.array_equal(again[n], first[n]), n
