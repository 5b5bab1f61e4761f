"""`make bench`, the issue 12 targets (master v2): python -m co_sim.bench_master [--quick] [--out BENCHMARKS.md].

1. co_sim against ecos (ecospy) and libcosim (libcosimpy) on fmus/AbsSystem.ssp: the first 1.0 s of the
   default ABS stop (plant, driver, controller, 1 ms); co_sim's whole run() call (instantiate,
   initialise, step, record) against ecos's init + step and libcosim's simulate_until; interleaved
   repetitions, ratios per repetition, median and spread of wall and CPU time; target co_sim <= 0.5 x ecos.
2. co_sim against a C harness doing the same exchange with no recording: the compiled loop
   (co_sim/csrc/step_loop.c) driven with only the connected outputs read (no discrete outputs, no
   record, no KPIs, no stop test) over the same steps of the default ABS stop; co_sim's whole run() call
   and its stepping (loop_s), interleaved, ratios per repetition; target co_sim <= 1.3 x.
   Also the Python reference loop on the same steps.
3. The endurance run (scenarios/endurance_fsg.toml, 22 km) in a fresh process: peak resident memory
   (resource.getrusage), result bytes per recorded row; targets < 400 MB and <= 0.3 kB per row.
4. Sweep throughput on 1 and 2 workers, before (master v1: the commit before the compiled loop, run from
   `git archive` in its own processes) and after (this master), same cases (co_sim.bench.bench_sweep).
The section "## Master v2 (issue 12 targets)" of BENCHMARKS.md is replaced, the rest of the file kept.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SECTION = "## Master v2 (issue 12 targets)"
ENDURANCE = ROOT / "scenarios" / "endurance_fsg.toml"


# ------------------------------------------------------------------ 1. ecos, libcosim
def _clocks() -> tuple[float, float]:
    return time.perf_counter(), time.process_time()


def _since(t: tuple[float, float]) -> tuple[float, float]:
    """Wall and process CPU seconds since `t` (CPU: every thread of this process)."""
    return time.perf_counter() - t[0], time.process_time() - t[1]


def _ours_once(scn) -> tuple[tuple[float, float], float]:
    """One whole co_sim run() call: instantiate, parameters, initialise, step, record, terminate, free."""
    from .master import run

    t = _clocks()
    r = run(scn, compute=False)
    return _since(t), float(r.data["plant.v_x"][-1])


def _ecos_once(ssp: str, steps: int) -> tuple[tuple[float, float], float]:
    """ecos's init() (setup, parameter set, initialisation) and step(steps); its constructor (SSP read,
    FMUs extracted, loaded and instantiated) comes before the clock starts, terminate and free after."""
    from ecospy import EcosSimulation

    sim = EcosSimulation(ssp_path=ssp, step_size=1e-3)
    try:
        t = _clocks()
        if not sim.init(parameter_set="default"):
            raise RuntimeError("ecos: init failed")
        sim.step(steps)
        took = _since(t)
        v = float(sim.get_real("plant::v_x"))
        sim.terminate()
    finally:
        sim.free()
    return took, v


def _libcosim_once(ssp: str, steps: int) -> tuple[tuple[float, float], float]:
    """libcosim's simulate_until (initialisation and stepping); the execution is built from the SSP before."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver

    ex = CosimExecution.from_ssp_file(ssp, step_size=int(1e6))
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    pi = ex.slave_index_from_instance_name("plant")
    vx = next(v.reference for v in ex.slave_variables(pi) if v.name.decode() == "v_x")
    t = _clocks()
    if not ex.simulate_until(int(steps * 1e6)):
        raise RuntimeError("libcosim simulation failed")
    took = _since(t)
    return took, float(obs.last_real_values(pi, [vx])[0])


def _stats(xs: list[float]) -> dict:
    import numpy as np

    q = np.percentile(xs, [0, 25, 50, 75, 100])
    return {"min": q[0], "q1": q[1], "median": q[2], "q3": q[3], "max": q[4], "n": len(xs)}


def bench_importers(reps: int, t_end: float = 1.0) -> dict:
    """co_sim, ecos and libcosim on the same SSP and interval, interleaved: each repetition runs the three
    once, in a rotating order, so that load on the shared machine hits them alike; ratios are taken per
    repetition (co_sim's time over the other's in the same repetition) and summarised by median and
    spread, for wall and for CPU time."""
    from ecospy import EcosLib
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    from .scenario import load_scenario
    from .system import default_system_path

    EcosLib.set_log_level("err")
    log_output_level(CosimLogLevel.ERROR)
    ssp = str(default_system_path())
    steps = int(round(t_end / 1e-3))
    scn = load_scenario(ROOT / "scenarios" / "default.toml", overrides={"stop.t_max": t_end, "stop.v_min": 1e-6})
    tools = {"co_sim": lambda: _ours_once(scn), "ecos": lambda: _ecos_once(ssp, steps),
             "libcosim": lambda: _libcosim_once(ssp, steps),
             "harness": lambda: (harness_loop(scn, steps, with_setup=True), math.nan)}
    for f in tools.values():      # warm-up: binaries loaded, caches filled
        f()
    res: dict[str, list] = {k: [] for k in tools}
    names = list(tools)
    for i in range(reps):
        for k in names[i % len(names):] + names[:i % len(names)]:
            res[k].append(tools[k]())
    out: dict = {"t_end": t_end, "steps": steps, "reps": reps}
    for k, rs in res.items():
        out[k] = {"wall": _stats([w for (w, _), _ in rs]), "cpu": _stats([c for (_, c), _ in rs]),
                  "v_x": rs[-1][1]}
    out["ecos_within"] = sum(o[0][0] <= 0.5 * e[0][0] for o, e in zip(res["co_sim"], res["ecos"], strict=True))
    for a, b in (("co_sim", "ecos"), ("co_sim", "libcosim"), ("harness", "ecos"), ("co_sim", "harness")):
        for clock, j in (("wall", 0), ("cpu", 1)):
            key = f"ratio_{b}_{clock}" if a == "co_sim" else f"ratio_{a}_{b}_{clock}"
            out[key] = _stats([x[0][j] / y[0][j] for x, y in zip(res[a], res[b], strict=True)])
    return out


# ------------------------------------------------------------------ 2. C harness
def harness_loop(scn, steps: int, with_setup: bool = False) -> tuple[float, float]:
    """The exchange of `steps` steps in C with no recording: only the connected outputs are read, no
    Boolean/Integer outputs, no stop test; returns the stepping's wall and CPU seconds (instances set up
    as in a run, before the clocks start; `with_setup`: instantiation and initialisation timed too)."""
    from .cloop import CompiledLoop
    from .fmu import instance
    from .master import _initialise, _plan, _static
    from .stepping import END

    st = _static(scn.system)
    lay = st.lay
    insts = {n: instance(scn.system, n) for n in ["plant", *lay.order]}
    p = _plan(scn, st, insts, scn.road.compile(scn.tire_model, scn.road_reference))
    t = _clocks()
    try:
        _initialise(scn, lay, insts, p, reuse=False)
        for s in [*p.stages, p.plant]:
            linked = {k.src_var for k in scn.system.links if k.src == s.name}
            s.vr_out = s.vr_out[:len(linked)]          # linked outputs come first in the layout
            s.vr_bool = s.vr_bool[:0]
            s.vr_int = s.vr_int[:0]
        p.stop.col_vx, p.stop.laps, p.stop.k_last = -1, 0, steps
        loop = CompiledLoop(p)
        if not with_setup:
            t = _clocks()
        k = 0
        while True:
            status, k = loop.step(k)
            if status == END:
                break
            p.buf.roll()
        took = _since(t)
    finally:
        for f in insts.values():
            f.finish(keep=False)
    return took


def bench_harness(reps: int) -> dict:
    """co_sim's run of the default ABS stop (every output recorded in memory, KPIs from every step) and
    the C harness on the same steps, interleaved (alternating which goes first), ratios per repetition."""
    from .bench import _copy_with
    from .master import run
    from .scenario import load_scenario

    scn = load_scenario(ROOT / "scenarios" / "default.toml", overrides={"abs.enabled": True})
    n = run(scn, compute=False).meta["steps"]
    fixed = _copy_with(scn, t_max=n * scn.step, v_stop=1e-9)
    loop, whole, hn, py = [], [], [], []

    def ours() -> None:
        m = run(fixed, loop="c").meta
        loop.append((m["loop_s"], m["loop_cpu_s"]))
        whole.append((m["wall_s"], m["cpu_s"]))

    ours()
    harness_loop(fixed, n)           # warm-up
    loop.clear(), whole.clear()
    for i in range(reps):
        if i % 2:
            hn.append(harness_loop(fixed, n))
            ours()
        else:
            ours()
            hn.append(harness_loop(fixed, n))
    for _ in range(max(1, reps // 3)):
        py.append(run(fixed, loop="python").meta["loop_s"])
    out: dict = {"steps": n, "reps": reps, "py_us": _stats([x / n * 1e6 for x in py])}
    for name, xs in (("loop", loop), ("whole", whole), ("harness", hn)):
        for clock, j in (("wall", 0), ("cpu", 1)):
            out[f"{name}_{clock}_us"] = _stats([x[j] / n * 1e6 for x in xs])
            if name != "harness":
                out[f"ratio_{name}_{clock}"] = _stats([a[j] / b[j] for a, b in zip(xs, hn, strict=True)])
    return out


# ------------------------------------------------------------------ 3. endurance
_ENDURANCE_CHILD = """
import json, resource, sys, time
from pathlib import Path
from co_sim.master import run
from co_sim.scenario import load_scenario
scn = load_scenario(sys.argv[1])
r = run(scn, out_dir=sys.argv[2], keep_data=False)
f = Path(sys.argv[2]) / scn.output.file_name
print(json.dumps({"rss_kb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, "bytes": f.stat().st_size,
                  "rows": r.meta["output"]["rows"], "signals": r.meta["output"]["signals"],
                  "steps": r.meta["steps"], "wall_s": r.meta["wall_s"], "loop_s": r.meta["loop_s"],
                  "record_s": r.meta["record_s"],
                  "format": scn.output.format, "interval": scn.output.interval * scn.step, "kpi": r.kpis}))
"""


def bench_endurance(scenario: Path = ENDURANCE) -> dict:
    with tempfile.TemporaryDirectory() as d:
        out = subprocess.run([sys.executable, "-c", _ENDURANCE_CHILD, str(scenario), d], cwd=ROOT, check=True,
                             capture_output=True, text=True, env=_env(ROOT))
    res = json.loads(out.stdout.strip().splitlines()[-1])
    res["bytes_per_row"] = res["bytes"] / res["rows"]
    return res


# ------------------------------------------------------------------ 4. sweeps before and after
def _env(root: Path) -> dict[str, str]:
    return dict(os.environ, PYTHONPATH=str(root))


def before_tree(dest: Path) -> tuple[Path, str]:
    """Master v1 (the parent of the commit that added co_sim/csrc) exported to `dest`, sharing this
    checkout's FMUs and scenarios."""
    added = subprocess.run(["git", "log", "--diff-filter=A", "--format=%H", "--", "co_sim/csrc/step_loop.c"],
                           cwd=ROOT, check=True, capture_output=True, text=True).stdout.split()
    if not added:
        raise RuntimeError("cannot find the commit that added co_sim/csrc/step_loop.c")
    rev = subprocess.run(["git", "rev-parse", "--short", f"{added[-1]}^"], cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout.strip()
    arch = subprocess.run(["git", "archive", rev, "co_sim"], cwd=ROOT, check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=arch, check=True)
    for d in ("fmus", "scenarios", "build"):
        (dest / d).symlink_to(ROOT / d)
    return dest, rev


def _sweep_in(root: Path, n_cases: int) -> dict:
    code = (f"import json; from co_sim.bench import bench_sweep; r = bench_sweep({n_cases}); "
            "print(json.dumps({str(k): v for k, v in r.items()}))")
    out = subprocess.run([sys.executable, "-c", code], cwd=root, check=True, capture_output=True, text=True,
                         env=_env(root))
    return json.loads(out.stdout.strip().splitlines()[-1])


def bench_sweeps(n_cases: int) -> dict:
    with tempfile.TemporaryDirectory() as d:
        old, rev = before_tree(Path(d))
        before = _sweep_in(old, n_cases)
        after = _sweep_in(ROOT, n_cases)
    return {"rev": rev, "before": before, "after": after}


# ------------------------------------------------------------------ report
def _spread(st: dict, scale: float = 1.0, fmt: str = ".2f") -> str:
    """median (quartiles, min-max)"""
    v = {k: st[k] * scale for k in ("median", "q1", "q3", "min", "max")}
    return (f"{v['median']:{fmt}} (quartiles {v['q1']:{fmt}}-{v['q3']:{fmt}}, range {v['min']:{fmt}}-"
            f"{v['max']:{fmt}})")


def section(imp: dict, har: dict, end: dict | None, sw: dict | None) -> str:
    o, e, lc = imp["co_sim"], imp["ecos"], imp["libcosim"]
    rows = [
        (f"co_sim / ecos, first {imp['t_end']:.1f} s of the default ABS stop (3 FMUs, 1 ms), wall time, "
         f"{imp['reps']} interleaved repetitions", f"**{_spread(imp['ratio_ecos_wall'])}** (target <= 0.5; "
         f"{imp['ecos_within']} of {imp['reps']} repetitions within it); "
         f"co_sim {_spread(o['wall'], 1e3, '.1f')} ms, ecos {_spread(e['wall'], 1e3, '.1f')} ms"),
        ("co_sim / ecos, the same, process CPU time", f"**{_spread(imp['ratio_ecos_cpu'])}**; co_sim "
         f"{_spread(o['cpu'], 1e3, '.1f')} ms, ecos {_spread(e['cpu'], 1e3, '.1f')} ms; v_x at the end "
         f"{o['v_x']:.4f} vs {e['v_x']:.4f} m/s"),
        ("C harness / ecos, the same: the floor (the FMUs' own cost: instantiate, initialise, the steps with "
         "the connected outputs exchanged, nothing recorded), wall time (CPU time)",
         f"{_spread(imp['ratio_harness_ecos_wall'])} ({_spread(imp['ratio_harness_ecos_cpu'])}); co_sim / C "
         f"harness {_spread(imp['ratio_harness_wall'])} ({_spread(imp['ratio_harness_cpu'])})"),
        ("co_sim / libcosim, the same, wall time (CPU time)", f"**{_spread(imp['ratio_libcosim_wall'])}** "
         f"({_spread(imp['ratio_libcosim_cpu'])}); libcosim {_spread(lc['wall'], 1e3, '.1f')} ms; v_x at the end "
         f"{lc['v_x']:.4f} m/s"),
        (f"co_sim / C harness, default ABS stop ({har['steps']} steps), the stepping (loop_s: compiled loop "
         f"reading every output into the record, the record's blocks, KPIs from every step), wall time (CPU "
         f"time), {har['reps']} interleaved repetitions", f"**{_spread(har['ratio_loop_wall'])}** (target <= 1.3) "
         f"({_spread(har['ratio_loop_cpu'])}); {_spread(har['loop_wall_us'])} us/step vs "
         f"{_spread(har['harness_wall_us'])} us/step"),
        ("co_sim / C harness, the whole run() call (the stepping plus instantiate, parameters, initialise, "
         "terminate, free), wall time (CPU time)", f"{_spread(har['ratio_whole_wall'])} "
         f"({_spread(har['ratio_whole_cpu'])}); {_spread(har['whole_wall_us'])} us/step"),
        ("Python reference loop, the same steps (loop_s)", f"{har['py_us']['median']:.1f} us/step "
         f"({har['py_us']['median'] / har['loop_wall_us']['median']:.1f}x the compiled loop; bit-identical "
         "results)"),
    ]
    if end is not None:
        rows.append((f"Endurance (scenarios/endurance_fsg.toml: {end['kpi']['distance_m'] / 1e3:.1f} km, "
                     f"{end['steps']} steps)",
                     f"peak RSS **{end['rss_kb'] / 1024:.0f} MB** (target < 400); {end['format'].upper()} file "
                     f"{end['bytes'] / 1e6:.1f} MB for {end['rows']} rows of {end['signals']} signals at "
                     f"{end['interval'] * 1e3:.0f} ms = **{end['bytes_per_row'] / 1e3:.3f} kB/row** (target <= 0.3); "
                     f"run {end['wall_s']:.1f} s, of which {end['record_s']:.1f} s recording and lap KPIs"))
    if sw is not None:
        b, a = sw["before"], sw["after"]
        for w in ("1", "2"):
            rows.append((f"Sweep, {w} worker{'s' if w == '2' else ''}, {a[w]['cases']} cases: before ({sw['rev']}) "
                         "-> after", f"{b[w]['cases_per_s']:.2f} -> **{a[w]['cases_per_s']:.2f}** cases/s "
                         f"(x{a[w]['cases_per_s'] / b[w]['cases_per_s']:.2f})"))
    md = [SECTION, "",
          f"`make bench` (`python -m co_sim.bench_master`) on {platform.node()}, {os.cpu_count()} CPU(s), "
          f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}. Ratios are taken per repetition (the two "
          "timings of one repetition run back to back) and given as median (quartiles, range); the machine is "
          "shared, so the wall-time spread shows its load, the CPU time much less so.", "",
          "| measurement | result |", "|---|---|"]
    md += [f"| {k} | {v} |" for k, v in rows]
    md += ["", "What each timing includes:",
           "- co_sim: one whole `run(scenario, compute=False)` call in a process that has read the SSP and loaded "
           "the three binaries (fmpy, once per process): fmi2Instantiate of the three FMUs, SetupExperiment, the "
           "scenario's parameters, initialisation along the signal flow, the steps in the compiled loop with every "
           "output of every FMU (150 columns) recorded in memory at every step, fmi2Terminate, fmi2FreeInstance, the "
           "run's information; the record is returned as RunResult.data. No KPIs (`compute=False`), no files.",
           "- ecos (ecospy): `init(parameter_set=\"default\")` and `step(1000)`; its constructor "
           "(`EcosSimulation(ssp_path=..., step_size=1e-3)`: SSP read, FMUs extracted, loaded and instantiated) "
           "runs before the clocks start, `terminate()` and `free()` after them. So ecos's time excludes the "
           "instantiation that co_sim's includes. No observers: ecos records nothing.",
           "- libcosim (libcosimpy): `simulate_until(1 s)` (initialisation and stepping); `from_ssp_file` "
           "(SSP read, FMUs loaded and instantiated) and a last-value observer set up before.",
           "- Order within a repetition rotates (co_sim, ecos, libcosim; ecos, libcosim, co_sim; ...); one "
           "warm-up run of each first. Wall: time.perf_counter; CPU: time.process_time (every thread of the "
           "process; all three step on the calling thread here).",
           "- C harness: cs_run of co_sim/csrc/step_loop.c on instances set up by co_sim (same parameters and "
           "initialisation, before the clocks start), reading only the connected Real outputs: no Boolean/Integer "
           "outputs, no record, no KPIs, no stop test: the three FMUs' own cost plus the exchange. co_sim's whole "
           "run() call (as above but with KPIs) and its stepping (loop_s: the compiled loop reading every output "
           "into the record, the record's blocks, the KPIs from every step) against it.",
           "- ecos and libcosim run the SSP as it is (its `default` parameter set, the driver's brake test); they "
           "step Jacobi-style, so their end speeds differ slightly from co_sim's Gauss-Seidel.",
           "- Endurance default recording (its `[output]`): MAT-file, 30 signals (positions, speeds, "
           "accelerations, wheel speeds, caliper pressures, brake and drive torques, master pressure, steering, "
           "ABS activity, lap count) every 10 ms; `data` is signals x samples. KPIs come from every 1 ms step.",
           "- Sweep before/after: the same cases (co_sim.bench.bench_sweep) run by master v1 exported from git "
           "and by this master, each in its own process and local dask cluster."]
    return "\n".join(md) + "\n"


def main(argv: list[str] | None = None) -> int:
    from .targets import update_markdown

    ap = argparse.ArgumentParser(prog="python -m co_sim.bench_master")
    ap.add_argument("--quick", action="store_true", help="fewer repetitions, no endurance run, no sweeps")
    ap.add_argument("--out", default=str(ROOT / "BENCHMARKS.md"))
    a = ap.parse_args(argv)
    reps = 5 if a.quick else 21
    print("issue 12 1/4: co_sim, ecos and libcosim on the SSP ...", flush=True)
    imp = bench_importers(reps + 10)
    print("issue 12 2/4: compiled loop, C harness, Python loop ...", flush=True)
    har = bench_harness(reps)
    end = sw = None
    if not a.quick:
        print("issue 12 3/4: endurance run (22 km) ...", flush=True)
        end = bench_endurance()
        print("issue 12 4/4: sweeps before and after ...", flush=True)
        sw = bench_sweeps(16)
    body = section(imp, har, end, sw)
    print(body)
    update_markdown(a.out, body, SECTION)
    print(f"updated the section '{SECTION}' in {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())



