"""The `compare`, `plot` and `tune` subcommands of `python -m co_sim`, end to end on short 50 km/h stops:
compare's table against the kpi.json each run wrote, plot's figures against the result.csv they were drawn
from, tune's cost against the documented formula recomputed from plain runs, before and after."""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from co_sim import cli
from co_sim.master import run
from co_sim.scenario import load_scenario
from co_sim.system import default_system_path
from fmu_build import ROOT

SSP = default_system_path()


def scenario(d: Path, name: str, road: str = 'tire_model = "mf"', extra: str = "") -> Path:
    p = d / f"{name}.toml"
    p.write_text(f'system = "{SSP}"\nv0_kmh = 50.0\n{extra}[road]\n{road}\n[stop]\nt_max = 2.0\n')
    return p


def co_sim(*args: str | Path, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "co_sim", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, env=env, timeout=600)


def table(stdout: str) -> dict[str, dict[str, str]]:
    """The printed KPI table: {run label: {kpi: cell}} (columns are separated by two or more spaces)."""
    rows = [line for line in stdout.splitlines() if line.strip()]
    start = next(i for i, r in enumerate(rows) if r.startswith("kpi "))
    split = [[c for c in r.split("  ") if c] for r in rows[start:]]
    header = [c.strip() for c in split[0]]
    assert set(rows[start + 1]) <= {"-", " "}
    out: dict[str, dict[str, str]] = {h: {} for h in header[1:]}
    for r in split[2:]:
        if len(r) != len(header):
            break
        for h, c in zip(header[1:], r[1:], strict=True):
            out[h][r[0].strip()] = c.strip()
    return out


def same(cell: str, value: object) -> bool:
    """A table cell shows `value` (4 significant digits, yes/no, - for none)."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return cell == "-"
    if isinstance(value, bool):
        return cell == ("yes" if value else "no")
    if isinstance(value, int):
        return cell == str(value)
    return math.isclose(float(cell), value, rel_tol=5e-4, abs_tol=1e-12 if abs(value) < 1e-9 else 0.0)


def read_csv_columns(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return {name: np.array([float(r[i]) for r in rows[1:]]) for i, name in enumerate(rows[0])}


def test_compare_one_scenario_with_and_without_abs(tmp_path: Path) -> None:
    s = scenario(tmp_path, "dry50")
    r = co_sim("compare", s, "--out", tmp_path / "out", cwd=tmp_path)
    assert r.returncode == 0 and r.stderr == "", r.stderr
    got = table(r.stdout)
    assert list(got) == ["ABS", "no ABS"]
    for label, sub, enabled in (("ABS", "a", True), ("no ABS", "b", False)):
        doc = json.loads((tmp_path / "out" / sub / "kpi.json").read_text())
        assert doc["meta"]["abs_enabled"] is enabled
        assert doc["kpi"]["stopping_distance_m"] > 5.0
        for k, cell in got[label].items():
            assert same(cell, doc["kpi"].get(k)), f"{label} {k}: table {cell}, kpi.json {doc['kpi'].get(k)}"
        assert len(got[label]) >= 10
    assert (tmp_path / "out" / "overlay.png").is_file()
    # without --out: the same table, nothing written
    r2 = co_sim("compare", s, cwd=tmp_path)
    assert r2.returncode == 0 and table(r2.stdout) == got
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dry50.toml", "out"]


def test_compare_two_scenarios_then_plot_the_folder(tmp_path: Path, figures: dict) -> None:
    dry = scenario(tmp_path, "dry50")
    wet = scenario(tmp_path, "wet50",
                   road='tire_model = "burckhardt"\nsegments = [{ start = 0.0, surface = "wet_asphalt" }]')
    out = tmp_path / "cmp"
    r = co_sim("compare", dry, wet, "--out", out, cwd=tmp_path)
    assert r.returncode == 0 and r.stderr == "", r.stderr
    got = table(r.stdout)
    assert list(got) == ["dry50", "wet50"]
    kpi = {sub: json.loads((out / sub / "kpi.json").read_text())["kpi"] for sub in ("a", "b")}
    for label, sub in (("dry50", "a"), ("wet50", "b")):
        assert all(same(c, kpi[sub].get(k)) for k, c in got[label].items())
    assert kpi["b"]["stopping_distance_m"] > kpi["a"]["stopping_distance_m"]  # wet stops longer

    # plot: every run's figures into its folder, the overlay into the folder given, each drawn from result.csv
    (out / "overlay.png").unlink()
    assert cli.main(["plot", str(out)]) == 0
    per_run = ("speeds.png", "slip.png", "pressures.png", "friction.png")
    assert sorted(figures) == sorted(("overlay.png", *per_run)) and len(list(out.rglob("*.png"))) == 9
    assert all((out / sub / f).is_file() for sub in ("a", "b") for f in per_run)
    speed = figures["overlay.png"].axes[0]
    for ln in speed.get_lines():
        rec = read_csv_columns(out / ln.get_label() / "result.csv")
        np.testing.assert_allclose(ln.get_ydata(), rec["plant.v_x"] * 3.6, rtol=1e-12)
    assert sorted(ln.get_label() for ln in speed.get_lines()) == ["a", "b"]
    # the wheel radius of the run's kpi.json scales omega into km/h (figures holds the last run's, b)
    rec = read_csv_columns(out / "b" / "result.csv")
    radius = json.loads((out / "b" / "kpi.json").read_text())["meta"]["wheel_radius"]
    wheel = {ln.get_label(): ln for ln in figures["speeds.png"].axes[0].get_lines()}["wheel fl (omega R)"]
    np.testing.assert_allclose(wheel.get_ydata(), rec["plant.omega_fl"] * radius * 3.6, rtol=1e-12)


def cost(scn_path: Path, gains: dict[str, float]) -> float:
    """The documented tune cost (weights 1, 20, 50) of one plain run."""
    k = run(load_scenario(scn_path, overrides={f"parameters.{n}": v for n, v in gains.items()})).kpis
    return k["stopping_distance_m"] + 20 * k["slip_rms_error"] + 50 * k["wheel_lock_time_s"]


def test_tune_improves_on_a_poor_start_within_a_tiny_budget(tmp_path: Path) -> None:
    # the start: a slip-error gain far below the default (20), which leaves the slip loose
    s = scenario(tmp_path, "dry50", extra='[parameters]\n"abs.fz_ke" = 3.0\n')
    (tmp_path / "tune.toml").write_text('[sweep]\nscenarios = ["dry50.toml"]\n[tune]\n'
                                        'parameters = { "abs.fz_ke" = [2.0, 40.0] }\n'
                                        'max_evaluations = 6\noutput = "gains.toml"\n')
    r = co_sim("tune", tmp_path / "tune.toml", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    before, after = (float(x) for x in r.stdout.strip().splitlines()[-1].split(";")[0].split()[1::2])
    with open(tmp_path / "gains.toml", "rb") as f:
        gains = tomllib.load(f)["parameters"]
    assert set(gains) == {"abs.fz_ke"} and 2.0 <= gains["abs.fz_ke"] <= 40.0
    assert before == pytest.approx(cost(s, {}), rel=1e-3)  # printed with 4 decimals
    assert after == pytest.approx(cost(s, gains), rel=1e-3)
    assert after < before
