"""Sweeps a team can run on its own cluster: a real scheduler and two worker processes that cannot
read the client's files, exact reruns after editing an included file, a tyre file and the SSP, a case that
hangs inside an FMU call, Ctrl-C, and the HTML report in headless Chromium."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from co_sim.cli import main as cli_main
from co_sim.kpi import jsonable
from co_sim.master import run
from co_sim.scenario import load_scenario
from co_sim.ssp import DRIVER_BINDINGS, V0_DEFAULT, Connection, component_spec, default_connections, write_ssp
from co_sim.sweep import read_sweep, run_sweep
from co_sim.system import default_system_path
from fmu_build import build_fmu

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable
TYRE = ROOT / "src" / "plant_c" / "resources" / "Hoosier_18x7.5-10_R25B.tir"
COMMON = 'v0_kmh = 50.0\n[road]\ntire_model = "mf"\n[stop]\nt_max = 3.0\n'

# Installed in the worker processes with --preload: opening any file of the project (but its .venv) or of the
# client's folder fails, as on a machine that does not have them.
GUARD = """
import os, sys
_FORBID = [p for p in os.environ["SWEEP_TEST_FORBID"].split(os.pathsep) if p]
_ALLOW = [p for p in os.environ["SWEEP_TEST_ALLOW"].split(os.pathsep) if p]
def _hook(event, args):
    if event == "open" and args and isinstance(args[0], (str, bytes, os.PathLike)):
        p = os.path.abspath(os.fsdecode(args[0]))
        if any(p.startswith(f) for f in _FORBID) and not any(p.startswith(a) for a in _ALLOW):
            raise PermissionError(f"test guard: {p} is on the client's disk")
sys.addaudithook(_hook)
"""


def _write_client_files(d: Path) -> Path:
    """Three scenarios, each ABS on and off: one includes gains.toml, one names a tyre file, one its own SSP."""
    d.mkdir(parents=True, exist_ok=True)
    shutil.copy(default_system_path(), d / "system.ssp")
    shutil.copy(default_system_path(), d / "system2.ssp")
    shutil.copy(TYRE, d / "tyre.tir")
    (d / "gains.toml").write_text('[parameters]\n"abs.slip_target" = 0.10\n')
    (d / "inc.toml").write_text('system = "system.ssp"\ninclude = ["gains.toml"]\n' + COMMON)
    (d / "tyre.toml").write_text('system = "system.ssp"\n' + COMMON + '[parameters]\n"plant.tire_file" = "tyre.tir"\n')
    (d / "ssp2.toml").write_text('system = "system2.ssp"\n' + COMMON)
    (d / "sweep.toml").write_text('[sweep]\nscenarios = ["inc.toml", "tyre.toml", "ssp2.toml"]\n'
                                  '[sweep.grid]\n"abs.enabled" = [true, false]\n')
    return d / "sweep.toml"


def _wait_for(cond, timeout: float, what: str) -> None:
    t0 = time.monotonic()
    while not cond():
        if time.monotonic() - t0 > timeout:
            raise TimeoutError(what)
        time.sleep(0.1)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """`dask scheduler` and two `dask worker` processes, each in an empty folder of its own."""
    base = tmp_path_factory.mktemp("cluster")
    client_dir = base / "client"
    _write_client_files(client_dir)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "CO_SIM_SSP")}
    env.update(SWEEP_TEST_FORBID=os.pathsep.join([str(ROOT) + os.sep, str(base / "client")]),
               SWEEP_TEST_ALLOW=os.pathsep.join([str(ROOT / ".venv") + os.sep]))
    dask = [PY, "-m", "distributed.cli.dask_scheduler"]
    sched_file = base / "scheduler" / "scheduler.json"
    sched_file.parent.mkdir()
    procs = [subprocess.Popen([*dask, "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                               "--scheduler-file", str(sched_file)], cwd=sched_file.parent, env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    worker_dirs = []
    try:
        for i in range(2):  # started with the scheduler: they wait for its file
            wd = base / f"worker{i}"
            wd.mkdir()
            (wd / "guard.py").write_text(GUARD)
            worker_dirs.append(wd)
            procs.append(subprocess.Popen([PY, "-m", "distributed.cli.dask_worker", "--scheduler-file",
                                           str(sched_file), "--nthreads", "1", "--no-dashboard",
                                           "--local-directory", str(wd), "--preload", str(wd / "guard.py")],
                                          cwd=wd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        _wait_for(sched_file.is_file, 60, "scheduler did not start")
        address = json.loads(sched_file.read_text())["address"]
        from distributed import Client

        with Client(address, timeout="30s") as c:
            c.wait_for_workers(2, timeout=60)
            # the guard works: a worker cannot read the client's scenario
            with pytest.raises(PermissionError, match="test guard"):
                c.run(lambda: open(client_dir / "inc.toml").read())  # noqa: SIM115
        yield {"address": address, "client": client_dir, "workers": worker_dirs, "base": base}
        with Client(address, timeout="10s") as c:
            c.shutdown()   # scheduler and workers, faster than a signal to each
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


def _lines(out: Path) -> list[dict]:
    return [json.loads(x) for x in (out / "results.jsonl").read_text().splitlines()]


def _alone(case) -> dict:
    return jsonable(run(load_scenario(case.scenario, overrides=case.overrides)).kpis)


def test_remote_workers_without_the_project_files(cluster):
    sweep = cluster["client"] / "sweep.toml"
    out = cluster["base"] / "out_remote"
    recs = run_sweep(sweep, out, scheduler=cluster["address"], progress=False, log=None)
    cases = read_sweep(sweep).cases
    assert len(recs) == 6
    for c in cases:
        r = recs[c.case_id]
        assert r["status"] == "ok", r
        assert r["kpi"] == _alone(c), c.case_id     # the same KPIs as a run in this process
    assert len({r["worker"] for r in recs.values()}) == 2
    # the SSPs arrived by content hash in the workers' own folders
    shipped = sorted(p.parent.name for w in cluster["workers"] for p in w.rglob("co_sim_files/*/system*.ssp"))
    assert len(shipped) == 4 and len(set(shipped)) == 1      # two copies of one content, in both workers


def test_rerun_recomputes_exactly_the_affected_cases(cluster):
    d = cluster["base"] / "rerun"
    sweep = _write_client_files(d)
    out = d / "out"
    said: list[str] = []
    first = run_sweep(sweep, out, scheduler=cluster["address"], progress=False, log=said.append)
    assert all(r["status"] == "ok" for r in first.values()) and len(first) == 6
    cases = {c.case_id: c for c in read_sweep(sweep).cases}

    def rerun(expect: set[str], reason: str) -> dict:
        n = len(_lines(out))
        said.clear()
        recs = run_sweep(sweep, out, scheduler=cluster["address"], progress=False, log=said.append)
        assert {r["case"] for r in _lines(out)[n:]} == expect
        assert len(_lines(out)) == n + len(expect)
        assert f"{6 - len(expect)} finished earlier with identical inputs, skipped" in said[0]
        if expect:
            assert f"{reason} ({len(expect)})" in said[0], said
        for cid in expect:
            assert recs[cid]["kpi"] == _alone(cases[cid]), cid
        return recs

    rerun(set(), "")
    (d / "gains.toml").write_text('[parameters]\n"abs.slip_target" = 0.20\n')
    r = rerun({"inc__abs.enabled=True", "inc__abs.enabled=False"}, "changed: include gains.toml")
    assert r["inc__abs.enabled=True"]["kpi"] != first["inc__abs.enabled=True"]["kpi"]
    tir = TYRE.read_text()
    assert "PDX1                         = 2.4722 " in tir
    (d / "tyre.tir").write_text(tir.replace("PDX1                         = 2.4722 ",
                                            "PDX1                         = 2.0    "))   # less grip
    r = rerun({"tyre__abs.enabled=True", "tyre__abs.enabled=False"}, "changed: file plant.tire_file")
    assert r["tyre__abs.enabled=False"]["kpi"]["stopping_distance_m"] > \
        first["tyre__abs.enabled=False"]["kpi"]["stopping_distance_m"] + 0.3
    fmus = ROOT / "fmus"
    specs = {"plant": component_spec("plant", fmus / "VehiclePlant.fmu", {"v0": V0_DEFAULT, "m": 300.0}),
             "abs": component_spec("abs", fmus / "AbsController.fmu", {"Ts": 1e-3, "abs_enabled": True}),
             "driver": component_spec("driver", fmus / "Driver.fmu", DRIVER_BINDINGS)}
    write_ssp(d / "system2.ssp", "AbsSystem", list(specs.values()), default_connections(specs), 0.0, 5.0, 1e-3)
    r = rerun({"ssp2__abs.enabled=True", "ssp2__abs.enabled=False"}, "changed: ssp")
    assert r["ssp2__abs.enabled=True"]["kpi"] != first["ssp2__abs.enabled=True"]["kpi"]


# ---------------------------------------------------------------- a case that hangs, Ctrl-C
@pytest.fixture(scope="module")
def sleepy(tmp_path_factory):
    """An SSP with a fourth component that sleeps in fmi2DoStep (tests/c/sleep_model.c), and scenarios."""
    d = tmp_path_factory.mktemp("sleepy")
    fmu = build_fmu("Sleeper", [ROOT / "tests" / "c" / "sleep_model.c"], d / "build")
    fmus = ROOT / "fmus"
    specs = {"plant": component_spec("plant", fmus / "VehiclePlant.fmu", {"v0": V0_DEFAULT}),
             "abs": component_spec("abs", fmus / "AbsController.fmu", {"Ts": 1e-3, "abs_enabled": True}),
             "driver": component_spec("driver", fmus / "Driver.fmu", DRIVER_BINDINGS)}
    conns = default_connections(specs) + [Connection("plant", "v_x", "sleeper", "u")]
    specs["sleeper"] = component_spec("sleeper", fmu)
    write_ssp(d / "sleepy.ssp", "Sleepy", list(specs.values()), conns, 0.0, 5.0, 1e-3)
    base = 'system = "sleepy.ssp"\n' + COMMON
    (d / "fast.toml").write_text(base)
    (d / "fast2.toml").write_text(base)
    (d / "hang.toml").write_text(base + '[parameters]\n"sleeper.after" = 0.2\n"sleeper.delay" = 1e5\n')
    # about 2.8 s: long enough that the interrupt below always lands while a slow case runs
    (d / "slow.toml").write_text(base + '[parameters]\n"sleeper.delay" = 2e-3\n')
    return d


def test_a_hanging_case_fails_within_its_timeout(sleepy):
    (sleepy / "hang_sweep.toml").write_text('[sweep]\nscenarios = ["fast.toml", "hang.toml", "fast2.toml"]\n'
                                            "case_timeout_s = 2.0\n")
    t0 = time.monotonic()
    recs = run_sweep(sleepy / "hang_sweep.toml", sleepy / "out_hang", workers=1, progress=False, log=None)
    wall = time.monotonic() - t0
    hang = recs["hang"]
    assert hang["status"] == "failed" and hang["timed_out"]
    assert "timed out: no result after 2 s (case_timeout_s)" in hang["error"]
    assert 2.0 <= hang["wall_s"] < 3.0
    # one worker: the case after the hang ran in the fresh process that replaced the hung one
    assert recs["fast"]["status"] == recs["fast2"]["status"] == "ok"
    assert recs["fast"]["pid"] == hang["pid"] != recs["fast2"]["pid"]
    assert recs["fast2"]["kpi"] == recs["fast"]["kpi"]
    assert wall < 2.0 + 25.0      # cluster start, the hang's 2 s, the replacement, two short cases


def test_ctrl_c_writes_the_summary_and_a_rerun_continues(sleepy):
    (sleepy / "int_sweep.toml").write_text('[sweep]\nscenarios = ["fast.toml", "fast2.toml", "slow.toml"]\n'
                                           '[sweep.grid]\n"abs.enabled" = [true, false]\n')
    out = sleepy / "out_int"
    cmd = [PY, "-m", "co_sim", "sweep", str(sleepy / "int_sweep.toml"), "--out", str(out), "--workers", "1"]
    # SIGINT at its default, as under a terminal: a suite started in the background by a shell without job
    # control (nohup, `make test &`) hands its children SIGINT ignored, and Python then keeps ignoring it
    p = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        _wait_for(lambda: (out / "results.jsonl").is_file() and len(_lines(out)) >= 4, 60, "no cases finished")
        os.killpg(p.pid, signal.SIGINT)          # as a terminal does: the whole process group
        so, se = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 130
    assert "Traceback" not in so + se
    done = {r["case"] for r in _lines(out)}
    assert 4 <= len(done) < 6
    assert se.strip() == (f"interrupted: {len(done)} of 6 case(s) have a result, summary in {out / 'summary.csv'}; "
                          "run the same command again to continue")
    rows = (out / "summary.csv").read_text().splitlines()[1:]
    assert sorted(r.split(",")[0] for r in rows) == sorted(done)
    assert (out / "report.html").is_file()
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert f"{len(done)} finished earlier with identical inputs, skipped; running {6 - len(done)}: new" in res.stdout
    lines = _lines(out)
    assert len(lines) == 6 and {r["case"] for r in lines} == {c.case_id for c in read_sweep(
        sleepy / "int_sweep.toml").cases}


def test_workers_and_scheduler_exclude_each_other(tmp_path, capsys):
    (tmp_path / "s.toml").write_text('[sweep]\nscenarios = ["a.toml"]\n')
    assert cli_main(["sweep", str(tmp_path / "s.toml"), "--out", str(tmp_path / "o"), "--workers", "2",
                     "--scheduler", "tcp://127.0.0.1:1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: --workers and --scheduler exclude each other")
    assert not (tmp_path / "o").exists()
