"""co_sim.plots on made-up records: which PNGs are written, and what each figure draws, read back from the
figure (lines, labels, axes) and from the file (a PNG of the figure's size).

The expected curves are computed here from the record (speeds in km/h, omega R, pressures in bar,
|Fx|/Fz) and the published Burckhardt coefficients, not from co_sim."""

from __future__ import annotations

from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest

from co_sim import plots
from co_sim.kpi import Track
from co_sim.signals import WHEELS

DRY_ASPHALT = (1.2801, 23.99, 0.52)  # Burckhardt (Kiencke & Nielsen): c1, c2, c3
DPI = 110  # plots._save


def record(n: int = 200, **extra: np.ndarray) -> np.ndarray:
    """A braking run: v_x falls linearly from 20 m/s, wheels slip a little more each, ABS on the front left
    in the middle third."""
    t = np.linspace(0.0, 2.0, n)
    v = 20.0 - 8.0 * t
    cols: dict[str, np.ndarray] = {"time": t, "plant.v_x": v, "abs.v_ref": v + 0.1, "plant.p_master": np.full(n, 8e6),
                                   "plant.s": np.cumsum(v) * (t[1] - t[0]), "plant.a_x": np.full(n, -8.0),
                                   "plant.x": 30.0 * np.cos(t), "plant.y": 30.0 * np.sin(t)}
    for i, w in enumerate(WHEELS):
        slip = 0.02 * (i + 1) + 0.05 * np.sin(7 * t) ** 2
        cols[f"plant.omega_{w}"] = v * (1 - slip) / 0.23
        cols[f"plant.slip_{w}"] = slip
        cols[f"abs.slip_est_{w}"] = slip + 0.01
        cols[f"plant.p_{w}"] = np.linspace(0, 6e6 - 1e6 * i, n)
        cols[f"abs.p_ref_{w}"] = np.full(n, 5e6)
        cols[f"plant.u_valve_{w}"] = np.sign(np.sin(5 * t + i))
        cols[f"plant.Fz_{w}"] = np.full(n, 700.0 + 50 * i)
        cols[f"plant.Fx_{w}"] = -cols[f"plant.Fz_{w}"] * (0.5 + slip)
        cols[f"abs.abs_active_{w}"] = ((t > 0.67) & (t < 1.33) & (w == "fl")).astype(float)
    cols.update(extra)
    rec = np.zeros(n, dtype=[(k, float) for k in cols])
    for k, v in cols.items():
        rec[k] = v
    return rec


def lines(ax) -> dict[str, tuple[np.ndarray, np.ndarray]]:  # noqa: ANN001
    return {ln.get_label(): (np.asarray(ln.get_xdata(), float), np.asarray(ln.get_ydata(), float))
            for ln in ax.get_lines()}


def png_size(path: Path) -> tuple[int, int]:
    img = mpimg.imread(path)
    return img.shape[1], img.shape[0]


def test_plot_run_writes_the_four_figures_with_the_recorded_signals(tmp_path: Path, figures: dict) -> None:
    d = record()
    meta = {"wheel_radius": 0.23, "slip_target": 0.12, "tire_model": 2, "road_reference": "dry_asphalt"}
    paths = plots.plot_run(d, tmp_path, "stop", meta)
    assert [p.name for p in paths] == ["speeds.png", "slip.png", "pressures.png", "friction.png"]
    assert all(p.parent == tmp_path and p.is_file() for p in paths)
    assert png_size(tmp_path / "speeds.png") == (9 * DPI, 5 * DPI)
    assert png_size(tmp_path / "pressures.png") == (9 * DPI, 7 * DPI)

    (ax,) = figures["speeds.png"].axes
    got = lines(ax)
    assert ax.get_xlabel() == "time [s]" and ax.get_ylabel() == "speed [km/h]"
    np.testing.assert_allclose(got["vehicle v_x"][1], d["plant.v_x"] * 3.6)
    np.testing.assert_allclose(got["estimate v_ref"][1], d["abs.v_ref"] * 3.6)
    for w in WHEELS:  # omega R with the run's wheel radius
        np.testing.assert_allclose(got[f"wheel {w} (omega R)"][1], d[f"plant.omega_{w}"] * 0.23 * 3.6)

    (ax,) = figures["slip.png"].axes
    got = lines(ax)
    assert got["slip target"][1][0] == 0.12
    for w in WHEELS:
        np.testing.assert_array_equal(got[f"true {w}"][1], d[f"plant.slip_{w}"])
        np.testing.assert_array_equal(got[f"estimate {w}"][1], d[f"abs.slip_est_{w}"])

    top, bottom = figures["pressures.png"].axes
    got, valves = lines(top), lines(bottom)
    np.testing.assert_allclose(got["master cylinder"][1], 80.0)  # 8e6 Pa in bar
    for i, w in enumerate(WHEELS):
        assert got[f"caliper {w}"][1][-1] == pytest.approx(60.0 - 10.0 * i)
        np.testing.assert_array_equal(valves[w][1], d[f"plant.u_valve_{w}"])
    assert bottom.get_ylim() == (-1.1, 1.1)

    (ax,) = figures["friction.png"].axes
    got = lines(ax)
    for w in WHEELS:
        np.testing.assert_allclose(got[f"used {w}"][0], d[f"plant.slip_{w}"])
        np.testing.assert_allclose(got[f"used {w}"][1], 0.5 + d[f"plant.slip_{w}"])  # |Fx| / Fz
    s, mu = got["Burckhardt dry_asphalt"]
    c1, c2, c3 = DRY_ASPHALT
    np.testing.assert_allclose(mu, c1 * (1 - np.exp(-c2 * s)) - c3 * s, rtol=1e-12)
    assert mu.max() == pytest.approx(1.17, abs=0.005)  # dry asphalt's peak, near slip 0.17


def test_plot_run_skips_figures_whose_signals_were_not_recorded(tmp_path: Path, figures: dict) -> None:
    full = record()
    d = np.zeros(len(full), dtype=[("time", float), ("plant.v_x", float)])
    d["time"], d["plant.v_x"] = full["time"], full["plant.v_x"]
    assert [p.name for p in plots.plot_run(d, tmp_path)] == ["speeds.png"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["speeds.png"]
    (ax,) = figures["speeds.png"].axes
    assert list(lines(ax)) == ["vehicle v_x"]
    # an MF tyre draws no Burckhardt curve
    plots.plot_run(record(), tmp_path, meta={"tire_model": 1, "road_reference": "dry_asphalt"})
    assert not any(k.startswith("Burckhardt") for k in lines(figures["friction.png"].axes[0]))


def test_overlay_draws_each_run_on_the_four_axes(tmp_path: Path, figures: dict) -> None:
    a, b = record(), record(n=150)
    path = plots.plot_overlay({"ABS": a, "no ABS": b}, tmp_path, "stop")
    assert path == tmp_path / "overlay.png" and png_size(path) == (11 * DPI, 7 * DPI)
    fig = figures["overlay.png"]
    assert fig._suptitle.get_text() == "stop: overlay"
    speed, dist, decel, slip = fig.axes
    assert [ax.get_ylabel() for ax in fig.axes] == ["speed [km/h]", "distance [m]", "deceleration [m/s2]",
                                                     "slip front left [1]"]
    for label, d in (("ABS", a), ("no ABS", b)):
        np.testing.assert_allclose(lines(speed)[label][1], d["plant.v_x"] * 3.6)
        np.testing.assert_allclose(lines(dist)[label][1], d["plant.s"])
        np.testing.assert_allclose(lines(decel)[label][1], 8.0)
        np.testing.assert_allclose(lines(slip)[label][1], d["plant.slip_fl"])


def test_lap_plots_map_speed_and_abs_points(tmp_path: Path, figures: dict) -> None:
    th = np.linspace(0, 2 * np.pi, 100)
    track = Track(30 * np.cos(th), 30 * np.sin(th), np.full(100, 1.5), np.full(100, 1.5), True)
    d = record()
    paths = plots.plot_laps({"ABS on": d}, track, tmp_path, "fsg")
    assert [p.name for p in paths] == ["track_map_ABS_on.png", "speed_vs_distance.png"]
    assert all(p.is_file() for p in paths)
    ax = figures["track_map_ABS_on.png"].axes[0]
    left, right = ax.get_lines()[:2]  # the edges 1.5 m either side of the 30 m circle
    np.testing.assert_allclose(np.hypot(left.get_xdata(), left.get_ydata()), 28.5, rtol=2e-3)
    np.testing.assert_allclose(np.hypot(right.get_xdata(), right.get_ydata()), 31.5, rtol=2e-3)
    act = lines(ax)["ABS active"]
    on = d["abs.abs_active_fl"] > 0.5
    np.testing.assert_array_equal(act[0], d["plant.x"][on])
    assert 0 < on.sum() < len(d)
    (sc,) = ax.collections  # the path, coloured by speed in km/h
    np.testing.assert_allclose(sc.get_array(), d["plant.v_x"] * 3.6)
    (ax,) = [a for a in figures["speed_vs_distance.png"].axes if a.get_xlabel() == "distance [m]"]
    x, y = lines(ax)["ABS on"]
    assert x[0] == 0.0 and x[-1] == pytest.approx(d["plant.s"][-1] - d["plant.s"][0])
