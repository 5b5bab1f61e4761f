"""Full laps of the FSG track run by co_sim's master from the SSP (plant + ABS controller + driver):
the car completes the lap with ABS without leaving the track; on the wet lap the late-braking
driver locks wheels without ABS and not with ABS above 2 m/s; a lap run twice is identical; the
lap runs in a dask sweep with the same result as one by one.

The lap KPIs come from co_sim.kpi.compute_lap_kpis (tested on synthetic signals in
test_tracks_lap.py) and are cross-checked here against the raw signals."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from co_sim import master
from co_sim.kpi import read_track
from co_sim.scenario import load_scenario
from co_sim.signals import WHEELS
from co_sim.system import default_system_path, load_system

ROOT = Path(__file__).resolve().parents[1]
SSP = default_system_path()


def _has_driver() -> bool:
    return SSP.is_file() and "driver" in load_system(SSP).components


pytestmark = pytest.mark.skipif(not _has_driver(), reason="fmus/AbsSystem.ssp with a driver not built (make ssp)")
SCN = ROOT / "scenarios"


def run(name: str, abs_on: bool) -> tuple[np.ndarray, dict]:
    res = master.run(load_scenario(SCN / name, {"abs.enabled": abs_on}))
    return res.data, res.kpis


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
    # the run stops at the first sample with lap_count 1: the lap is the whole run
    assert sig["driver.lap_count"][-1] == 1 and np.all(sig["driver.lap_count"][:-1] == 0)
    assert k["lap_time_s"] == pytest.approx(sig["time"][-1] - sig["time"][0], abs=1e-12)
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
    # Gauss-Seidel wiring: the plant and the controller got the driver's pressure of the same step
    np.testing.assert_array_equal(sig["plant.p_master"], sig["driver.p_master"])
    np.testing.assert_array_equal(sig["abs.p_master"], sig["driver.p_master"])
    np.testing.assert_array_equal(sig["plant.T_drive_rl"], sig["driver.T_drive_rl"])
    np.testing.assert_array_equal(sig["driver.x"], sig["plant.x"])
    # mean speed recomputed: distance over time is the time average of the path speed
    assert k["mean_speed_mps"] == pytest.approx(k["distance_m"] / k["lap_time_s"], rel=0.01)


def test_wet_lap_locks_without_abs_and_not_with_it(wet):
    sig_n, k_n = wet["none"]
    sig_a, k_a = wet["abs"]
    assert k_n["wheel_lock_time_s"] > 0.5
    assert k_a["wheel_lock_time_s"] == 0.0
    # recomputed from the raw slips: any wheel above 0.95 while v_x > 2 m/s
    for sig, k in ((sig_n, k_n), (sig_a, k_a)):
        slip = np.max([sig[f"plant.slip_{w}"] for w in WHEELS], axis=0)
        locked = (slip > 0.95) & (np.hypot(sig["plant.v_x"], sig["plant.v_y"]) > 2.0)
        assert float(np.sum(np.diff(sig["time"])[locked[:-1]])) == pytest.approx(k["wheel_lock_time_s"], abs=1e-9)
    assert k_a["lap_completed"] and not k_a["off_track"]
    assert k_n["abs_active_time_s"] == 0.0 and k_a["abs_active_time_s"] > 0.0
    # the lap with ABS is no slower than without (the driver brakes to the apex speed, so the
    # better brake does not end up slower at the apex)
    assert k_a["lap_time_s"] <= k_n["lap_time_s"]


def test_lap_is_identical_when_run_twice(wet):
    again, _ = run("lap_fsg_wet.toml", True)
    first, _ = wet["abs"]
    assert again.dtype.names == first.dtype.names
    for n in first.dtype.names:
        assert np.array_equal(again[n], first[n]), n


def test_lap_runs_in_the_sweep(tmp_path, dry_abs, wet):
    """The FSG laps, ABS on and off, on a local dask cluster with two workers: the same KPIs as one by one."""
    from co_sim.sweep import run_sweep

    sweep = tmp_path / "laps.toml"
    sweep.write_text(f'[sweep]\nname = "laps"\nscenarios = ["{SCN / "lap_fsg.toml"}", "{SCN / "lap_fsg_wet.toml"}"]\n'
                     '[sweep.grid]\n"abs.enabled" = [true, false]\n')
    recs = run_sweep(sweep, tmp_path / "out", workers=2)
    assert len(recs) == 4 and all(r["status"] == "ok" for r in recs.values()), recs
    by = {(Path(r["scenario"]).name, r["overrides"]["abs.enabled"]): r["kpi"] for r in recs.values()}
    ref = {("lap_fsg.toml", True): dry_abs[1], ("lap_fsg_wet.toml", True): wet["abs"][1],
           ("lap_fsg_wet.toml", False): wet["none"][1], ("lap_fsg.toml", False): run("lap_fsg.toml", False)[1]}
    for key, k in ref.items():
        assert by[key] == json.loads(json.dumps(k)), key


def test_lap_track_is_the_scenarios(dry_abs):
    """The track file is resolved relative to the scenario file, and the driver drove that track."""
    scn = load_scenario(SCN / "lap_fsg.toml")
    assert scn.lap is not None and scn.lap.track_file == (SCN / "tracks" / "fsg.csv").resolve()
    tr = read_track(scn.lap.track_file)
    length = float(np.sum(np.hypot(np.diff(np.append(tr.x, tr.x[0])), np.diff(np.append(tr.y, tr.y[0])))))
    assert dry_abs[0]["driver.track_length"][-1] == pytest.approx(length, rel=1e-3)
