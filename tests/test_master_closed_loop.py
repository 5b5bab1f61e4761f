"""Closed loop (plant + ABS controller FMUs from the SSP): ABS against no ABS.

Every scenario runs once per module (ABS on and off); the checks recompute the
KPIs from the raw signals of the written CSV with an implementation of the
definitions written here, not with co_sim.kpi.
"""

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from co_sim.master import run
from co_sim.results import write_run
from co_sim.scenario import load_scenario
from co_sim.signals import WHEELS
from co_sim.system import default_system_path, load_system

ROOT = Path(__file__).resolve().parent.parent
SSP = default_system_path()
SCEN = ROOT / "scenarios"
CASES = {"dry": "dry_asphalt.toml", "wet": "wet_asphalt.toml", "snow": "snow.toml", "split": "split_mu.toml"}


def read_csv_plain(path):
    """CSV -> dict of float arrays, with the csv module (independent of co_sim.results)."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header = rows[0]
    vals = np.array([[float(x) for x in r] for r in rows[1:]])
    return {h: vals[:, i] for i, h in enumerate(header)}


def first_index(cond, start=0):
    for i in range(start, len(cond)):
        if cond[i]:
            return i
    return None


def recompute(sig, v_stop=0.1):
    """The KPI definitions of co_sim/kpi.py, written out again with loops and np.trapezoid."""
    t, v = sig["time"], np.hypot(sig["plant.v_x"], sig["plant.v_y"])
    v0 = v[0]
    on = first_index(sig["plant.p_master"] > 0) or 0
    stop = first_index(v < v_stop, on)
    stop = len(t) - 1 if stop is None else stop
    ka = first_index(v <= 0.9 * v0)
    kb = first_index(v <= 0.1 * v0, ka)
    kb = len(t) - 1 if kb is None else kb
    used = sum(np.abs(sig[f"plant.Fx_{w}"]) for w in WHEELS)[ka:kb + 1]
    avail = sum(sig[f"plant.mu_peak_{w}"] * sig[f"plant.Fz_{w}"] for w in WHEELS)[ka:kb + 1]
    tw = t[ka:kb + 1]
    ctrl = [w for w in WHEELS if sig[f"abs.abs_active_{w}"][ka:kb + 1].max() > 0.5] or list(WHEELS)
    errs = [e for w in ctrl for e in (sig[f"plant.slip_{w}"] - sig[f"plant.slip_peak_{w}"])[ka:kb + 1]]
    lock = 0.0
    for k in range(len(t) - 1):
        if v[k] > 2.0 and max(sig[f"plant.slip_{w}"][k] for w in WHEELS) > 0.95:
            lock += t[k + 1] - t[k]
    psi = sig["plant.psi"][on:stop + 1]
    lat = (-(sig["plant.x"][on:stop + 1] - sig["plant.x"][on]) * math.sin(sig["plant.psi"][on])
           + (sig["plant.y"][on:stop + 1] - sig["plant.y"][on]) * math.cos(sig["plant.psi"][on]))
    switches = 0
    for w in WHEELS:
        prev = None
        for u in sig[f"abs.u_valve_{w}"]:
            s = 1 if u > 1 / 3 else (-1 if u < -1 / 3 else 0)
            switches += prev is not None and s != prev
            prev = s
    return {
        "stopping_distance_m": sig["plant.s"][stop] - sig["plant.s"][on],
        "stopping_time_s": t[stop] - t[on],
        "mean_decel_mps2": (v[ka] - v[kb]) / (t[kb] - t[ka]),
        "adhesion_utilisation": np.trapezoid(used, tw) / np.trapezoid(avail, tw),
        "slip_rms_error": math.sqrt(sum(e * e for e in errs) / len(errs)),
        "wheel_lock_time_s": lock,
        "yaw_deviation_deg": math.degrees(np.max(np.abs(psi - psi[0]))),
        "lateral_deviation_m": np.max(np.abs(lat)),
        "valve_switches": switches,
    }


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    system = load_system(SSP)
    out = tmp_path_factory.mktemp("closed_loop")
    res = {}
    for key, fname in CASES.items():
        for on in (True, False):
            scn = load_scenario(SCEN / fname, overrides={"abs.enabled": on}, system=system)
            r = run(scn)
            d = out / f"{key}_{'abs' if on else 'none'}"
            write_run(d, r.data, r.kpis, r.meta)
            res[key, on] = (r, d)
    return res


@pytest.mark.parametrize("key", ["dry", "wet", "snow"])
def test_abs_stops_shorter_without_lock_and_uses_the_friction(runs, key):
    (_, d_on), (_, d_off) = runs[key, True], runs[key, False]
    s_on, s_off = read_csv_plain(d_on / "result.csv"), read_csv_plain(d_off / "result.csv")
    k_on, k_off = recompute(s_on), recompute(s_off)
    # no wheel lock above 2 m/s with ABS, straight from the raw signals
    v = np.hypot(s_on["plant.v_x"], s_on["plant.v_y"])
    locked = (v > 2.0) & (np.max([s_on[f"plant.slip_{w}"] for w in WHEELS], axis=0) > 0.95)
    assert not locked.any(), f"{key}: a wheel locks above 2 m/s with ABS at t = {s_on['time'][locked][:3]}"
    assert k_on["wheel_lock_time_s"] == 0.0
    assert k_off["wheel_lock_time_s"] > 0.3, "without ABS the wheels should lock (the test would be vacuous)"
    assert k_on["adhesion_utilisation"] >= 0.90, k_on
    assert k_on["stopping_distance_m"] < k_off["stopping_distance_m"]
    # both runs really stopped (v < 0.1 m/s) and ABS was active
    assert v[-1] < 0.1 and np.hypot(s_off["plant.v_x"][-1], s_off["plant.v_y"][-1]) < 0.1
    assert max(s_on[f"abs.abs_active_{w}"].max() for w in WHEELS) == 1.0


@pytest.mark.parametrize("key", list(CASES))
@pytest.mark.parametrize("on", [True, False])
def test_kpi_json_matches_recomputation_from_csv(runs, key, on):
    r, d = runs[key, on]
    sig = read_csv_plain(d / "result.csv")
    mine = recompute(sig)
    doc = json.loads((d / "kpi.json").read_text())
    for name, val in mine.items():
        assert doc["kpi"][name] == pytest.approx(val, rel=1e-9, abs=1e-12), name
    # the CSV holds exactly what the master recorded
    assert list(sig) == list(r.data.dtype.names)
    for name in ("time", "plant.v_x", "plant.Fx_fl", "abs.u_valve_rr", "abs.abs_active_fl"):
        np.testing.assert_array_equal(sig[name], r.data[name])


def test_split_friction_yaw_deviation_smaller_with_abs(runs):
    y_on = recompute(read_csv_plain(runs["split", True][1] / "result.csv"))["yaw_deviation_deg"]
    y_off = recompute(read_csv_plain(runs["split", False][1] / "result.csv"))["yaw_deviation_deg"]
    assert y_on < y_off, (y_on, y_off)


def test_split_road_feeds_left_and_right_friction(runs):
    d = runs["split", True][0].data
    snow = 0.19003794253652348 / 1.170019928847359
    # while the car is still straight (start) the left wheels are on dry asphalt, the right on snow
    assert d["plant.y_fl"][0] > 0 > d["plant.y_fr"][0]
    assert d["plant.mu_fl"][0] == pytest.approx(1.0) and d["plant.mu_rl"][0] == pytest.approx(1.0)
    assert d["plant.mu_fr"][0] == pytest.approx(snow) and d["plant.mu_rr"][0] == pytest.approx(snow)
    for w in WHEELS:
        expect = np.where(d[f"plant.y_{w}"] >= 0, 1.0, snow)
        np.testing.assert_allclose(d[f"plant.mu_{w}"], expect)


def test_signal_flow_and_sampling(runs):
    r, _ = runs["dry", True]
    d = r.data
    h = r.meta["step_size"]
    n = len(d)
    np.testing.assert_allclose(d["time"], h * np.arange(n), rtol=0, atol=1e-12)
    # sensors at t_k reach the controller unchanged (no imperfections in this scenario)
    for w in WHEELS:
        np.testing.assert_array_equal(d[f"abs.omega_{w}"], d[f"plant.omega_{w}"])
        np.testing.assert_array_equal(d[f"abs.p_{w}"], d[f"plant.p_{w}"])
        # the plant gets the controller's command of the same sample (no extra delay)
        np.testing.assert_array_equal(d[f"plant.u_valve_{w}"], d[f"abs.u_valve_{w}"])
    np.testing.assert_array_equal(d["abs.a_x"], d["plant.a_x"])
    # driver: 0 until 0.1 s, linear ramp over 0.1 s to 100 bar, same value to plant and controller
    t = d["time"]
    expect = np.clip((t - 0.1) / 0.1, 0.0, 1.0) * 100e5
    np.testing.assert_allclose(d["plant.p_master"], expect, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(d["abs.p_master"], d["plant.p_master"])
    # stop: the last row is the first sample below 0.1 m/s
    speed = np.hypot(d["plant.v_x"], d["plant.v_y"])
    assert speed[-1] < 0.1 and np.all(speed[:-1] >= 0.1)
    assert r.meta["steps"] == n - 1
    assert d["plant.v_x"][0] == pytest.approx(100 / 3.6, rel=1e-9)
