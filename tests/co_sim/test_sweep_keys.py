"""Case keys of a sweep (co_sim.sweep_keys, sweep.plan_cases/decide) without running a case."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from co_sim.scenario import ScenarioError
from co_sim.sweep import decide, plan_cases, read_sweep
from co_sim.sweep_keys import changed_inputs, sha256_bytes
from co_sim.system import default_system_path

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture()
def sweep(tmp_path):
    (tmp_path / "gains.toml").write_text('[parameters]\n"abs.slip_target" = 0.12\n')
    (tmp_path / "a.toml").write_text(f'system = "{default_system_path()}"\ninclude = ["gains.toml"]\n'
                                     "[stop]\nt_max = 4.0\n")
    (tmp_path / "s.toml").write_text('[sweep]\nscenarios = ["a.toml"]\n[sweep.grid]\n"abs.enabled" = [true, false]\n')
    return tmp_path


def test_inputs_and_timeout(sweep):
    planned = plan_cases(read_sweep(sweep / "s.toml"))
    p = planned[0]
    assert p.inputs["scenario"] == sha256_bytes((sweep / "a.toml").read_bytes())
    assert p.inputs[f"include {(sweep / 'gains.toml').resolve()}"] == sha256_bytes((sweep / "gains.toml").read_bytes())
    assert p.inputs["ssp"] == sha256_bytes(default_system_path().read_bytes())
    assert {"fmu plant", "fmu abs", "fmu driver"} <= set(p.inputs)
    assert p.job.timeout_s == 30.0 + 4.0                    # default: 30 s plus t_max
    assert planned[0].job.key != planned[1].job.key           # the grid value is part of the key
    assert p.job.scenario.system is None                      # the job carries no client paths to open
    (sweep / "s.toml").write_text((sweep / "s.toml").read_text().replace("[sweep]\n", "[sweep]\ncase_timeout_s = 7\n"))
    assert plan_cases(read_sweep(sweep / "s.toml"))[0].job.timeout_s == 7.0


def test_what_a_rerun_runs_and_why(sweep):
    planned = plan_cases(read_sweep(sweep / "s.toml"))
    on, off = (p.case.case_id for p in planned)
    done = {p.case.case_id: {"status": "ok", "key": p.job.key, "inputs": p.inputs} for p in planned}
    assert decide(planned, done, sweep, False) == "2 case(s): 2 finished earlier with identical inputs, skipped"
    old = dict(done[on]["inputs"], co_sim="0.0.9+0")
    records = {on: {"status": "ok", "key": "x", "inputs": old}, off: {"status": "failed", "key": done[off]["key"]}}
    line = decide(planned, records, sweep, False)
    assert line == "2 case(s): none finished earlier; running 2: changed: co_sim (1); failed before (1)"
    assert decide(planned, {}, sweep, False).endswith("running 2: new (2)")
    assert decide(planned, done, sweep, True).endswith("running 2: no result.csv yet (2)")
    assert changed_inputs(None, {"a": "1"}) == ["inputs not recorded"]


def test_a_bad_case_stops_the_sweep_before_anything_runs(sweep):
    (sweep / "s.toml").write_text('[sweep]\nscenarios = ["a.toml"]\n[sweep.grid]\n"v0_kmh" = [50.0, 500.0]\n')
    with pytest.raises(ScenarioError, match=r"s.toml: case 'a__v0_kmh=500.0': .*a.toml: key 'v0_kmh': 500.0 is out"):
        plan_cases(read_sweep(sweep / "s.toml"))
    (sweep / "s.toml").write_text('[sweep]\nscenarios = ["a.toml"]\ncase_timeout_s = -1\n')
    with pytest.raises(ScenarioError, match="'sweep.case_timeout_s': -1 is out of range; allowed: 0 < value"):
        read_sweep(sweep / "s.toml")


def _fingerprint(pkg_parent: Path) -> str:
    out = subprocess.run([sys.executable, "-c", "from co_sim.sweep_keys import co_sim_fingerprint as f; print(f())"],
                         cwd=pkg_parent, env={"PYTHONPATH": str(pkg_parent), "PATH": "/usr/bin:/bin"},
                         capture_output=True, text=True, check=True)
    return out.stdout.strip()


def test_co_sim_fingerprint_follows_the_result_code_only(tmp_path):
    pkg = tmp_path / "co_sim"
    shutil.copytree(ROOT / "co_sim", pkg, ignore=shutil.ignore_patterns("__pycache__"))
    base = _fingerprint(tmp_path)
    (pkg / "sweep_report.py").write_text((pkg / "sweep_report.py").read_text() + "\n# presentation only\n")
    assert _fingerprint(tmp_path) == base
    (pkg / "kpi.py").write_text((pkg / "kpi.py").read_text() + "\n# a KPI module edit\n")
    assert _fingerprint(tmp_path) != base
