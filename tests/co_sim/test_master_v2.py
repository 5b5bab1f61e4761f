"""Master v2: the compiled loop against the Python reference, streamed results, [output]."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import scipy.io

from co_sim import master
from co_sim.kpi import LapKpis, StopKpis, compute_kpis, compute_lap_kpis, read_track
from co_sim.master import SimulationError, run
from co_sim.results import read_csv
from co_sim.scenario import ScenarioError, load_scenario
from co_sim.stepping import CHUNK
from co_sim.system import default_system_path, load_system

ROOT = Path(__file__).resolve().parents[2]
SCEN = ROOT / "scenarios"
SSP = default_system_path()
BASE = f'system = "{SSP}"\nv0_kmh = 60.0\n[road]\ntire_model = "mf"\n[driver]\nt_brake = 0.05\n'


@pytest.fixture(scope="module")
def system():
    return load_system(SSP)


# the default stop with and without ABS, a friction jump, a sensor-imperfection case (bias, noise,
# quantisation, ECU delay together) and the FSG lap
CASES = {
    "default_abs": ("default.toml", {"abs.enabled": True}),
    "default_no_abs": ("default.toml", {"abs.enabled": False}),
    "jump": ("jump_high_low.toml", {}),
    "sensors": ("accel_bias_noise.toml", {"sensors.wheel_speed_resolution": 0.2, "sensors.ecu_delay_samples": 3}),
    "lap_fsg": ("lap_fsg.toml", {"output.format": "mat"}),   # MAT: same doubles as the CSV, written faster
}


@pytest.mark.parametrize("case", list(CASES))
def test_compiled_loop_writes_the_same_files_as_the_python_loop(tmp_path, case):
    file, ov = CASES[case]
    scn = load_scenario(SCEN / file, overrides=ov)
    for loop in ("c", "python"):
        run(scn, loop=loop, out_dir=tmp_path / loop, keep_data=False)
        assert json.loads((tmp_path / loop / "timing.json").read_text())["loop"] == loop
    for name in (scn.output.file_name, "kpi.json"):
        assert (tmp_path / "c" / name).read_bytes() == (tmp_path / "python" / name).read_bytes(), name
    kpi = json.loads((tmp_path / "c" / "kpi.json").read_text())["kpi"]
    assert kpi.get("stopped", kpi.get("lap_completed")) is True


def test_streamed_csv_equals_the_in_memory_record(tmp_path):
    """The chunked record (several chunks, history rows for the ECU delay) is the run's record."""
    scn = load_scenario(SCEN / "jump_high_low.toml", overrides={"sensors.ecu_delay_samples": 2})
    r = run(scn, out_dir=tmp_path)
    assert len(r.data) > 2 * CHUNK
    back = read_csv(tmp_path / "result.csv")
    assert back.dtype.names == r.data.dtype.names
    np.testing.assert_array_equal(back.view(np.float64), r.data.view(np.float64))
    d = scn.sensors.ecu_delay_samples
    np.testing.assert_array_equal(r.data["plant.u_valve_fl"][d:], r.data["abs.u_valve_fl"][:-d])


def test_output_signals_interval_and_mat_file(tmp_path, system):
    text = BASE + '[stop]\nt_max = 0.7\n'
    full = run(load_scenario(_write(tmp_path, "full.toml", text), system=system))
    p = _write(tmp_path, "mat.toml", text + '[output]\nformat = "mat"\ninterval = 0.004\n'
                                             'signals = ["plant.v_?", "abs.u_valve_*", "driver.lap_count"]\n')
    r = run(load_scenario(p, system=system), out_dir=tmp_path / "out")
    assert not (tmp_path / "out" / "result.csv").exists()
    m = scipy.io.loadmat(tmp_path / "out" / "result.mat")
    names = [str(n[0]) for n in m["names"].ravel()]
    want = ["time", "plant.v_x", "plant.v_y", "abs.u_valve_fl", "abs.u_valve_fr", "abs.u_valve_rl",
            "abs.u_valve_rr", "driver.lap_count"]
    assert names == want == list(r.data.dtype.names)
    data = m["data"]                          # signals x samples
    n = len(full.data)
    rows = list(range(0, n, 4)) + ([n - 1] if (n - 1) % 4 else [])
    assert data.shape == (len(want), len(rows))
    for i, name in enumerate(want):
        np.testing.assert_array_equal(data[i], full.data[name][rows])
    # the KPIs come from every step, not from the recorded samples
    assert r.kpis == full.kpis
    size = (tmp_path / "out" / "result.mat").stat().st_size
    assert size < 8 * len(want) * len(rows) + 1024


@pytest.mark.parametrize("body, key, what", [
    ('[output]\nformat = "xlsx"\n', "output.format", "allowed: csv, mat"),
    ('[output]\ninterval = 0.0015\n', "output.interval", "whole multiple of the step"),
    ('[output]\nsignals = ["plant.v_x", "plant.nothing*"]\n', "output.signals", "'plant.nothing*'"),
    ('[output]\nsignals = []\n', "output.signals", "non-empty list"),
    ('[output]\nevery = 2\n', "output.every", "allowed here: signals, interval, format"),
])
def test_bad_output_section_names_the_key(tmp_path, system, body, key, what):
    with pytest.raises(ScenarioError) as e:
        load_scenario(_write(tmp_path, "bad.toml", BASE + body), system=system)
    assert f"key '{key}'" in str(e.value) and what in str(e.value) and "bad.toml" in str(e.value)


@pytest.mark.parametrize("loop", ["c", "python"])
def test_failing_fmi_call_names_component_call_status_and_time(tmp_path, system, loop):
    p = _write(tmp_path, "fail.toml", BASE + '[parameters]\n"plant.max_steps" = 10\n"abs.Ts" = 0.01\n'
                                              '[stop]\nt_max = 1.0\n')
    with pytest.raises(SimulationError) as e:
        run(load_scenario(p, system=system), loop=loop, out_dir=tmp_path / "out")
    msg = str(e.value)
    assert "FMU 'plant' (VehiclePlant): fmi2DoStep returned fmi2Discard at t = 0." in msg
    assert "last successful time" in msg and "mxstep" in msg
    assert not (tmp_path / "out").exists() or not list((tmp_path / "out").iterdir())
    for inst in master._POOL.values():
        assert inst.c is None


def test_missing_library_and_bad_loop_are_clear_errors(tmp_path, system, monkeypatch):
    from co_sim import cloop

    scn = load_scenario(_write(tmp_path, "s.toml", BASE + "[stop]\nt_max = 0.05\n"), system=system)
    monkeypatch.setattr(cloop, "LIBRARY", tmp_path / "nowhere" / "libstep_loop.so")
    monkeypatch.setattr(cloop, "_LIB", None)
    with pytest.raises(SimulationError, match="compiled stepping loop .*nowhere.* is missing: build it with `make`"):
        run(scn)
    assert run(scn, loop="python").meta["steps"] == 50      # the reference loop needs no library
    monkeypatch.setenv("CO_SIM_LOOP", "fortran")
    with pytest.raises(SimulationError, match="CO_SIM_LOOP='fortran': allowed: c, python"):
        run(scn)


def test_a_run_takes_over_the_instances_the_preflight_check_initialised(tmp_path, system, monkeypatch):
    """The preflight check leaves its instances reset in the pool; the run uses them (no second
    fmi2Instantiate) and records what a run on new instances records, bit for bit."""
    from co_sim.preflight import check_initialisation

    scn = load_scenario(_write(tmp_path, "s.toml", BASE + "[stop]\nt_max = 0.3\n"), system=system)
    for inst in master._POOL.values():   # fresh instances for the next run
        inst.free()
    fresh = run(scn)
    check_initialisation(scn)
    ours = [i for (path, _), i in master._POOL.items() if path == str(system.path)]
    assert len(ours) == 3 and all(i.state == "instantiated" for i in ours)
    calls: list[str] = []
    for inst in ours:
        monkeypatch.setattr(inst.slave, "instantiate",
                            lambda *a, _f=inst.slave.instantiate, _n=inst.name: calls.append(_n) or _f(*a))
    taken = run(scn)
    assert calls == []
    np.testing.assert_array_equal(taken.data.view(np.float64), fresh.data.view(np.float64))
    assert all(i.c is None for i in ours)        # a run that does not keep its instances frees them
    run(scn)                                     # and the next one instantiates anew
    assert sorted(calls) == ["abs", "driver", "plant"]


def test_lap_kpis_accumulated_in_blocks_equal_one_block():
    """Block by block (any block sizes) the lap KPIs are those of the whole run at once."""
    tr = read_track(SCEN / "tracks" / "fsg.csv")
    n = 3000
    rng = np.random.default_rng(3)
    i = np.linspace(0, len(tr.x) - 1, n)
    x, y = np.interp(i, np.arange(len(tr.x)), tr.x), np.interp(i, np.arange(len(tr.y)), tr.y)
    sig = {"time": np.arange(n) * 0.01, "plant.x": x, "plant.y": y, "plant.s": np.arange(n) * 0.1,
           "plant.v_x": 10 + rng.normal(0, 1, n), "plant.v_y": rng.normal(0, 0.1, n),
           "driver.lap_count": (np.arange(n) >= 2500).astype(float)}
    for k, w in enumerate(("fl", "fr", "rl", "rr")):
        sig[f"plant.x_{w}"] = x + 0.5 * k
        sig[f"plant.y_{w}"] = y - 0.3 * k
        sig[f"plant.slip_{w}"] = rng.uniform(0, 1, n)
        sig[f"abs.abs_active_{w}"] = (rng.uniform(0, 1, n) > 0.7).astype(float)
    for decimate in (1, 7):
        whole = compute_lap_kpis(sig, tr, laps=1, decimate=decimate)
        acc = LapKpis(tr, laps=1, decimate=decimate)
        edges = [0, 1, 500, 1733, 2499, 2500, 2501, 2800, n]
        for a, b in zip(edges, edges[1:], strict=False):
            acc.add({k: v[a:b] for k, v in sig.items()})
        blocks = acc.result()
        assert blocks.keys() == whole.keys()
        for k, v in whole.items():
            assert blocks[k] == pytest.approx(v, rel=1e-12, abs=1e-12), k
        assert whole["lap_time_s"] == pytest.approx(25.0) and whole["distance_m"] == pytest.approx(250.0)


@pytest.mark.parametrize("ov", [{}, {"stop.t_max": 0.5}, {"driver.pressure_bar": 0.0, "stop.t_max": 0.3},
                                {"driver.t_brake": 0.0, "driver.ramp_s": 0.0, "driver.steer_deg": 2.0}],
                         ids=["stop", "window_not_closed", "never_brakes", "brakes_at_0_in_a_turn"])
def test_braking_kpis_accumulated_in_blocks_equal_compute_kpis(ov):
    """The streamed braking KPIs (any block sizes) against compute_kpis on the whole record at once."""
    scn = load_scenario(SCEN / "default.toml", overrides=ov)
    d = run(scn, compute=False).data
    ref = compute_kpis(d, v_stop=scn.v_stop)
    m = np.ascontiguousarray(d).view(np.float64).reshape(len(d), -1)
    rng = np.random.default_rng(1)
    for cuts in ([], sorted(rng.choice(np.arange(1, len(d)), size=7, replace=False))):
        acc = StopKpis(list(d.dtype.names), v_stop=scn.v_stop)
        for a, b in zip([0, *cuts], [*cuts, len(d)], strict=True):
            acc.add_block(m[a:b])
        got = acc.result()
        assert got.keys() == ref.keys()
        for k, v in ref.items():
            if isinstance(v, float) and np.isnan(v):
                assert np.isnan(got[k]), k
            else:
                assert got[k] == pytest.approx(v, rel=1e-10, abs=1e-12), k


def test_killed_run_leaves_no_file_and_no_progress_bar_when_piped(tmp_path):
    """SIGKILL half way through a streamed run: nothing under the final name, no temporary file."""
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "co_sim", "run", str(SCEN / "endurance_fsg.toml"), "--out",
                             str(out)], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:   # wait until the result file is open and being written
            if _open_unnamed_file(proc.pid, out) > 64 * 1024:
                break
            time.sleep(0.2)
        else:
            pytest.fail("the run never started writing its result")
        os.kill(proc.pid, signal.SIGKILL)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert list(out.iterdir()) == []
    assert err == b""                        # stderr is a pipe: no progress bar


def test_progress_bar_on_a_terminal(tmp_path):
    """With stderr on a terminal (a pty) `run` shows tqdm's bar in simulated seconds."""
    import fcntl
    import pty
    import struct
    import termios

    master_fd, slave_fd = pty.openpty()
    fcntl.ioctl(slave_fd, termios.TIOCSWINSZ, struct.pack("HHHH", 30, 100, 0, 0))  # tqdm needs a width
    try:
        proc = subprocess.run([sys.executable, "-m", "co_sim", "run", str(SCEN / "default.toml"), "--out",
                               str(tmp_path)], cwd=ROOT, stdout=subprocess.PIPE, stderr=slave_fd, timeout=120)
        os.close(slave_fd)
        seen = b""
        while True:
            try:
                chunk = os.read(master_fd, 65536)
            except OSError:
                break
            if not chunk:
                break
            seen += chunk
    finally:
        os.close(master_fd)
    assert proc.returncode == 0
    assert b"s simulated" in seen and b"default" in seen
    assert b"s simulated" not in proc.stdout


def test_bench_sections_replace_only_their_own():
    """make bench rewrites its sections (the plant's with its subsections) and keeps make targets' section."""
    from co_sim.targets import replace_section

    doc = ("# Benchmarks (co-simulation master)\n\nold master\n\n# Benchmarks (plant alone)\n\nold plant\n\n"
           "## ABS stop: 1635 steps\n\nold stop\n\n## Stress: law\n\nold stress\n\n"
           "## Off the straight line (issue 10 targets)\n\ntargets table\n")
    plant = "# Benchmarks (plant alone)\n\nnew plant\n\n## ABS stop: 1700 steps\n\nnew stop\n"
    out = replace_section(doc, plant, "# Benchmarks (plant alone)", ("## ABS stop", "## Stress"))
    out = replace_section(out, "# Benchmarks (co-simulation master)\n\nnew master\n",
                          "# Benchmarks (co-simulation master)")
    out = replace_section(out, "## Master v2 (issue 12 targets)\n\nv2\n", "## Master v2 (issue 12 targets)")
    assert out == ("# Benchmarks (co-simulation master)\n\nnew master\n\n" + plant + "\n"
                   "## Off the straight line (issue 10 targets)\n\ntargets table\n\n"
                   "## Master v2 (issue 12 targets)\n\nv2\n")
    assert "old" not in out


def _open_unnamed_file(pid: int, folder: Path) -> int:
    """Size of a file that `pid` holds open in `folder` without a name (O_TMPFILE), else 0."""
    fd_dir = Path(f"/proc/{pid}/fd")
    try:
        for fd in fd_dir.iterdir():
            target = os.readlink(fd)
            if target.startswith(str(folder)) and "(deleted)" in target:
                return os.stat(fd).st_size
    except OSError:
        pass
    return 0


def _write(d: Path, name: str, text: str) -> Path:
    p = d / name
    p.write_text(text)
    return p
