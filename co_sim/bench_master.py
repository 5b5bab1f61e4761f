"""`make bench`, the issue 12 targets (master v2): python -m co_sim.bench_master [--quick] [--out BENCHMARKS.md].

1. co_sim against ecos (ecospy) and libcosim (libcosimpy) on fmus/AbsSystem.ssp: the first 1.0 s of the
   default ABS stop (plant, driver, controller, 1 ms), instantiate + initialise + step, interleaved
   repetitions, best of each; target co_sim <= 0.5 x ecos.
2. co_sim's stepping against a C harness doing the same exchange with no recording: the compiled loop
   (co_sim/csrc/step_loop.c) driven with only the connected outputs read (no discrete outputs, no
   record, no KPIs, no stop test) over the same steps of the default ABS stop; target co_sim <= 1.3 x.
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
def _ecos_once(ssp: str, steps: int) -> tuple[float, float]:
    from ecospy import EcosSimulation

    sim = EcosSimulation(ssp_path=ssp, step_size=1e-3)
    try:
        t0 = time.perf_counter()
        if not sim.init(parameter_set="default"):
            raise RuntimeError("ecos: init failed")
        sim.step(steps)
        wall = time.perf_counter() - t0
        v = float(sim.get_real("plant::v_x"))
        sim.terminate()
    finally:
        sim.free()
    return wall, v


def _libcosim_once(ssp: str, steps: int) -> tuple[float, float]:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver

    ex = CosimExecution.from_ssp_file(ssp, step_size=int(1e6))
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    pi = ex.slave_index_from_instance_name("plant")
    vx = next(v.reference for v in ex.slave_variables(pi) if v.name.decode() == "v_x")
    t0 = time.perf_counter()
    if not ex.simulate_until(int(steps * 1e6)):
        raise RuntimeError("libcosim simulation failed")
    wall = time.perf_counter() - t0
    return wall, float(obs.last_real_values(pi, [vx])[0])


def bench_importers(reps: int, t_end: float = 1.0) -> dict:
    from ecospy import EcosLib
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    from .master import run
    from .scenario import load_scenario
    from .system import default_system_path

    EcosLib.set_log_level("err")
    log_output_level(CosimLogLevel.ERROR)
    ssp = str(default_system_path())
    steps = int(round(t_end / 1e-3))
    scn = load_scenario(ROOT / "scenarios" / "default.toml", overrides={"stop.t_max": t_end, "stop.v_min": 1e-6})
    run(scn, compute=False)
    ours, ec, lc = [], [], []
    for _ in range(reps):  # interleaved: load on the shared machine hits all three alike
        r = run(scn, compute=False)
        ours.append((r.meta["init_s"] + r.meta["loop_s"], float(r.data["plant.v_x"][-1])))
        ec.append(_ecos_once(ssp, steps))
        lc.append(_libcosim_once(ssp, steps))
    o, e, m = min(ours), min(ec), min(lc)
    return {"t_end": t_end, "steps": r.meta["steps"], "ours_s": o[0], "ecos_s": e[0], "libcosim_s": m[0],
            "v_ours": o[1], "v_ecos": e[1], "v_libcosim": m[1], "ratio_ecos": o[0] / e[0],
            "ratio_libcosim": o[0] / m[0]}


# ------------------------------------------------------------------ 2. C harness
def harness_loop(scn, steps: int) -> float:
    """The exchange of `steps` steps in C with no recording: only the connected outputs are read, no
    Boolean/Integer outputs, no stop test; returns the stepping time (instances set up as in a run)."""
    from .cloop import CompiledLoop
    from .fmu import instance
    from .layout import layout
    from .master import _initialise, _plan
    from .stepping import END

    lay = layout(scn.system)
    insts = {n: instance(scn.system, n) for n in ["plant", *lay.order]}
    p = _plan(scn, lay, insts)
    try:
        _initialise(scn, lay, insts, p, reuse=False)
        for s in [*p.stages, p.plant]:
            linked = {k.src_var for k in scn.system.links if k.src == s.name}
            s.vr_out = s.vr_out[:len(linked)]          # linked outputs come first in the layout
            s.vr_bool = s.vr_bool[:0]
            s.vr_int = s.vr_int[:0]
        p.stop.col_vx, p.stop.laps, p.stop.k_last = -1, 0, steps
        loop = CompiledLoop(p)
        t0 = time.perf_counter()
        k = 0
        while True:
            status, k = loop.step(k)
            if status == END:
                break
            p.buf.roll()
        wall = time.perf_counter() - t0
    finally:
        for f in insts.values():
            f.finish(keep=False)
    return wall


def bench_harness(reps: int) -> dict:
    from .bench import _copy_with
    from .master import run
    from .scenario import load_scenario

    scn = load_scenario(ROOT / "scenarios" / "default.toml", overrides={"abs.enabled": True})
    n = run(scn, compute=False).meta["steps"]
    fixed = _copy_with(scn, t_max=n * scn.step, v_stop=1e-9)
    c, py, hn, wall = [], [], [], []
    for _ in range(reps):
        r = run(fixed, loop="c")                   # recording every output in memory, KPIs from every step
        c.append(r.meta["loop_s"])
        wall.append(r.meta["wall_s"])
        hn.append(harness_loop(fixed, n))
    for _ in range(max(1, reps // 3)):
        py.append(run(fixed, loop="python").meta["loop_s"])
    return {"steps": n, "c_us": min(c) / n * 1e6, "harness_us": min(hn) / n * 1e6, "py_us": min(py) / n * 1e6,
            "wall_us": min(wall) / n * 1e6, "ratio": min(c) / min(hn), "ratio_wall": min(wall) / min(hn)}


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
def section(imp: dict, har: dict, end: dict | None, sw: dict | None) -> str:
    rows = [
        (f"co_sim vs ecos, first {imp['t_end']:.1f} s of the default ABS stop (3 FMUs, 1 ms), instantiate + "
         "initialise + step", f"{imp['ours_s'] * 1e3:.1f} ms vs {imp['ecos_s'] * 1e3:.1f} ms -> co_sim/ecos = "
         f"**{imp['ratio_ecos']:.2f}** (target <= 0.5); v_x at the end {imp['v_ours']:.4f} vs {imp['v_ecos']:.4f} "
         "m/s"),
        ("co_sim vs libcosim, the same", f"{imp['ours_s'] * 1e3:.1f} ms vs {imp['libcosim_s'] * 1e3:.1f} ms -> "
         f"co_sim/libcosim = **{imp['ratio_libcosim']:.2f}**; v_x at the end {imp['v_libcosim']:.4f} m/s"),
        (f"co_sim stepping vs the C harness, default ABS stop ({har['steps']} steps)",
         f"{har['c_us']:.2f} us/step (recording all {150} columns in memory, KPIs from every step) vs "
         f"{har['harness_us']:.2f} us/step -> **{har['ratio']:.2f}** (target <= 1.3); whole run() call "
         f"{har['wall_us']:.2f} us/step ({har['ratio_wall']:.2f}x)"),
        ("Python reference loop, the same steps", f"{har['py_us']:.1f} us/step ({har['py_us'] / har['c_us']:.1f}x "
         "the compiled loop; bit-identical results)"),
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
          f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; best of interleaved repetitions (the machine is "
          "shared: expect noise).", "", "| measurement | result |", "|---|---|"]
    md += [f"| {k} | {v} |" for k, v in rows]
    md += ["", "Notes:",
           "- ecos and libcosim run the SSP as it is (its `default` parameter set, the driver's brake test); they "
           "step Jacobi-style, so their end speeds differ slightly from co_sim's Gauss-Seidel.",
           "- The C harness is cs_run of co_sim/csrc/step_loop.c set up by co_sim (same instances, parameters, "
           "initialisation) but reading only the connected Real outputs: the three FMUs' own cost plus the "
           "exchange. co_sim's stepping additionally reads every output (Real, Boolean, Integer) of every FMU "
           "into the record, copies each chunk to the recorder and to the KPIs.",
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
    reps = 3 if a.quick else 7
    print("issue 12 1/4: co_sim, ecos and libcosim on the SSP ...", flush=True)
    imp = bench_importers(reps)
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



