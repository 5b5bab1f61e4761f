"""Sweep on a local dask cluster with two workers against the same cases run one by one."""

import csv
import json
from pathlib import Path

import pytest

from co_sim.kpi import KPI_NAMES, jsonable
from co_sim.master import run
from co_sim.scenario import ScenarioError, load_scenario
from co_sim.sweep import load_sweep, run_sweep
from co_sim.system import default_system_path

ROOT = Path(__file__).resolve().parents[2]
SSP = default_system_path()


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("sweep")
    common = f'system = "{SSP}"\nv0_kmh = 50.0\n[road]\ntire_model = "mf"\n[stop]\nt_max = 3.0\n'
    (d / "dry50.toml").write_text(common)
    (d / "wet50.toml").write_text(common.replace('tire_model = "mf"', 'tire_model = "burckhardt"\n'
                                                 'segments = [{start = 0.0, surface = "wet_asphalt"}]'))
    (d / "broken.tir").write_text("[MODEL]\nFITTYP = 61\n[LONGITUDINAL_COEFFICIENTS]\nPCX1 = abc\n")
    (d / "bad_tyre.toml").write_text(common + '[parameters]\n"plant.tire_file" = "broken.tir"\n')
    (d / "sweep.toml").write_text('[sweep]\nscenarios = ["dry50.toml", "wet50.toml", "bad_tyre.toml"]\n'
                                  '[sweep.grid]\n"abs.enabled" = [true, false]\n')
    return d


@pytest.fixture(scope="module")
def swept(sweep_dir):
    out = sweep_dir / "out"
    records = run_sweep(sweep_dir / "sweep.toml", out, workers=2, progress=False)
    return out, records


def test_cases_of_a_sweep_file(sweep_dir):
    name, cases = load_sweep(sweep_dir / "sweep.toml")
    assert [c.case_id for c in cases] == [
        "dry50__abs.enabled=True", "dry50__abs.enabled=False", "wet50__abs.enabled=True",
        "wet50__abs.enabled=False", "bad_tyre__abs.enabled=True", "bad_tyre__abs.enabled=False"]
    assert cases[1].overrides == {"abs.enabled": False}


def test_sweep_matches_one_by_one(swept, sweep_dir):
    out, records = swept
    _, cases = load_sweep(sweep_dir / "sweep.toml")
    for c in cases:
        r = records[c.case_id]
        if c.case_id.startswith("bad_tyre"):
            assert r["status"] == "failed"
            assert "FMU 'plant'" in r["error"] and "broken.tir" in r["error"] and "PCX1" in r["error"]
            continue
        assert r["status"] == "ok", r
        alone = jsonable(run(load_scenario(c.scenario, overrides=c.overrides)).kpis)
        assert r["kpi"] == alone, c.case_id   # bit-identical, although workers reuse (reset) instances
    assert records["dry50__abs.enabled=True"]["kpi"]["stopping_distance_m"] < \
        records["dry50__abs.enabled=False"]["kpi"]["stopping_distance_m"]


def test_results_appended_and_summary(swept):
    out, records = swept
    lines = [json.loads(x) for x in (out / "results.jsonl").read_text().splitlines()]
    assert sorted(x["case"] for x in lines) == sorted(records)
    with open(out / "summary.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 6
    by = {r["case"]: r for r in rows}
    for cid, rec in records.items():
        assert by[cid]["status"] == rec["status"]
        if rec["status"] == "ok":
            for k in KPI_NAMES:
                assert float(by[cid][k]) == pytest.approx(rec["kpi"][k], rel=1e-12)
        else:
            assert "broken.tir" in by[cid]["error"]


def test_rerun_skips_finished_cases(swept, sweep_dir):
    out, first = swept
    n_before = len((out / "results.jsonl").read_text().splitlines())
    again = run_sweep(sweep_dir / "sweep.toml", out, workers=1, progress=False)
    lines = (out / "results.jsonl").read_text().splitlines()
    # only the two failed cases were tried again
    assert len(lines) == n_before + 2
    assert {json.loads(x)["case"] for x in lines[n_before:]} == {"bad_tyre__abs.enabled=True",
                                                                "bad_tyre__abs.enabled=False"}
    for cid, r in first.items():
        if r["status"] == "ok":
            assert again[cid] == r
    # an edited scenario file runs its cases again
    wet = sweep_dir / "wet50.toml"
    wet.write_text(wet.read_text() + "# edited\n")
    run_sweep(sweep_dir / "sweep.toml", out, workers=1, progress=False)
    lines2 = (out / "results.jsonl").read_text().splitlines()
    assert {json.loads(x)["case"] for x in lines2[len(lines):]} == {
        "bad_tyre__abs.enabled=True", "bad_tyre__abs.enabled=False", "wet50__abs.enabled=True",
        "wet50__abs.enabled=False"}


def test_bad_sweep_files(tmp_path):
    (tmp_path / "s.toml").write_text('[sweep]\nscenarios = ["nope.toml"]\n')
    with pytest.raises(ScenarioError, match=r"sweep.scenarios\[0\]'.*file not found"):
        load_sweep(tmp_path / "s.toml")
    (tmp_path / "s.toml").write_text('[sweep]\nscenario = ["a.toml"]\n')
    with pytest.raises(ScenarioError, match="'sweep.scenario': unknown key; allowed: name, scenarios, grid"):
        load_sweep(tmp_path / "s.toml")
