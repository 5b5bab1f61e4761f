"""`make bench`, plant alone: VehiclePlant stepped at 1 ms with a new valve command every step.

    .venv/bin/python tests/plant_bench.py [--append-md BENCHMARKS.md] [--repeats 9]

Two workloads, 100 km/h stops on dry asphalt:
1. ABS stop (the issue's target): the valve commands and master pressure the project's
   AbsController and Driver gave the plant in the co-simulated default scenario
   (scenarios/default.toml through co_sim and fmus/AbsSystem.ssp), replayed to the plant
   alone. The plant is deterministic, so the replay repeats the co-simulated trajectory bit
   for bit, which is checked; the plant does exactly the work it does inside the ABS loop.
   Read back each step: nothing, vehicle and wheel speeds, or the nine signals the
   controller takes from the plant (wheel speeds, a_x, caliper pressures).
2. Stress: a crude per-wheel slip-threshold law in the loop (dump above 15 % slip, hold
   above 8 %, apply below, full +-1 commands), far harsher on the solver than an ABS.
Each loop three ways: fmpy's FMU2Slave methods (the plain loop), fmpy's fmi2* handles with
preallocated ctypes buffers, and the C harness tests/c/plant_bench.c (no importer at all).
Times are process CPU time, the best of --repeats rounds (every loop once per round).
"""

from __future__ import annotations

import argparse
import ctypes
import math
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from co_sim.signals import WHEELS
from plant_run import REPO, Plant, PlantFmu

VALVES = [f"u_valve_{w}" for w in WHEELS]
STATS = ("n_steps", "n_rhs", "n_jac", "n_reinit", "n_lsetups")  # the plant's own counters
KERNEL_CASES = ((1, 1), (1, 0), (0, 1), (0, 0))  # (analytic_jac, fast_kernels)
READS = {
    "nothing": [],
    "v_x, wheel speeds": ["v_x"] + [f"omega_{w}" for w in WHEELS],
    "the controller's inputs": [f"omega_{w}" for w in WHEELS] + ["a_x"] + [f"p_{w}" for w in WHEELS],
}


class Trace:
    """The plant inputs of one co-simulated ABS stop, per communication step."""

    def __init__(self, scenario_file: Path) -> None:
        sys.path.insert(0, str(REPO))
        from co_sim import master, scenario

        res = master.run(scenario.load_scenario(scenario_file))
        d = res.data
        self.n = len(d) - 1  # steps; row k holds the inputs of step k and the outputs at its start
        self.h = float(d["time"][1] - d["time"][0])
        self.names = VALVES + ["p_master"]
        self.rows = [[float(d["plant." + c][k]) for c in self.names] for k in range(self.n)]
        self.v0 = float(d["plant.v_x"][0])
        self.s_end = float(d["plant.s"][self.n])
        self.stop = res.kpis.get("stopping_distance_m")
        # the replay sets only valves and master pressure: every other plant input must be constant
        self.constant: dict[str, float] = {}
        for name in ["steer", "T_drive_rl", "T_drive_rr", *[f"mu_{w}" for w in WHEELS]]:
            vals = set(d["plant." + name].tolist())
            if len(vals) != 1:
                raise SystemExit(f"{scenario_file}: plant input {name} varies; the replay needs it constant")
            self.constant[name] = vals.pop()

    def write(self, path: Path) -> None:
        """The trace in tests/c/plant_bench.c's replay format: t u_fl u_fr u_rl u_rr p_master."""
        with open(path, "w", encoding="utf-8") as f:
            for k, r in enumerate(self.rows):
                f.write(" ".join(repr(x) for x in [k * self.h, *r]) + "\n")


def _result(p: Plant, n: int, h: float, wall: float) -> dict[str, float]:
    """One timed run: cost per step, real-time factor and the plant's own counters per step."""
    return {"cpu_time": wall, "steps": n, "us_per_step": wall / n * 1e6, "realtime_factor": n * h / wall,
            **{k + "_per_step": v / n for k, v in zip(STATS, p.get(*STATS), strict=True)}}


def replay(fmu: PlantFmu, tr: Trace, reads: list[str], lean: bool) -> dict[str, float]:
    """One run of the trace through fmpy: setReal(valves, p_master), doStep, getReal(reads) per step."""
    p = Plant(fmu, "replay")
    try:
        p.init(v0=tr.v0, **tr.constant)
        sl, vi, vo, rows, h, n = p.slave, p.vr(tr.names), p.vr(reads), tr.rows, tr.h, tr.n
        if lean:
            c, ni, no = sl.component, len(vi), len(vo)
            vi_a, vo_a = (ctypes.c_uint * ni)(*vi), (ctypes.c_uint * max(no, 1))(*vo)
            u_a, y_a = (ctypes.c_double * ni)(), (ctypes.c_double * max(no, 1))()
            set_real, do_step, get_real = sl.fmi2SetReal, sl.fmi2DoStep, sl.fmi2GetReal
            t0 = time.process_time()
            for k in range(n):
                u_a[:] = rows[k]
                set_real(c, vi_a, ni, u_a)
                do_step(c, k * h, h, 1)
                if no:
                    get_real(c, vo_a, no, y_a)
            wall = time.process_time() - t0
        else:
            t0 = time.process_time()
            if vo:
                for k in range(n):
                    sl.setReal(vi, rows[k])
                    sl.doStep(k * h, h)
                    sl.getReal(vo)
            else:
                for k in range(n):
                    sl.setReal(vi, rows[k])
                    sl.doStep(k * h, h)
            wall = time.process_time() - t0
        s_end = p.get("s")[0]
        if s_end != tr.s_end:
            raise SystemExit(f"replay is not the co-simulated run: s = {s_end!r} m, co-simulation {tr.s_end!r} m")
        return _result(p, n, h, wall)
    finally:
        p.free()


def threshold_law(fmu: PlantFmu, lean: bool, v0_kmh: float = 100.0, p_bar: float = 150.0,
                  h: float = 1e-3) -> dict[str, float]:
    """One run of the stress loop: the slip-threshold law in Python, reading v_x and the four slips."""
    p = Plant(fmu, "stress")
    try:
        p.init(v0=v0_kmh / 3.6)
        sl, uv, ov = p.slave, p.vr(VALVES), p.vr(["v_x"] + [f"slip_{w}" for w in WHEELS])
        p.set(p_master=p_bar * 1e5)
        n, y = 0, sl.getReal(ov)
        if lean:
            c = sl.component
            uv_a, ov_a = (ctypes.c_uint * 4)(*uv), (ctypes.c_uint * 5)(*ov)
            u_a, y_a = (ctypes.c_double * 4)(), (ctypes.c_double * 5)(*y)
            set_real, get_real, do_step = sl.fmi2SetReal, sl.fmi2GetReal, sl.fmi2DoStep
            t0 = time.process_time()
            while y_a[0] > 0.5 and n < 10000:
                for k in range(4):
                    s = y_a[1 + k]
                    cmd = -1.0 if s > 0.15 else 0.0 if s > 0.08 else 1.0
                    u_a[k] = cmd + 1e-3 * (n % 7) if cmd < 1.0 else cmd  # never the same command twice
                set_real(c, uv_a, 4, u_a)
                do_step(c, n * h, h, 1)
                n += 1
                get_real(c, ov_a, 5, y_a)
            wall = time.process_time() - t0
        else:
            t0 = time.process_time()
            while y[0] > 0.5 and n < 10000:
                u = [-1.0 if s > 0.15 else 0.0 if s > 0.08 else 1.0 for s in y[1:]]
                sl.setReal(uv, [c + 1e-3 * (n % 7) if c < 1.0 else c for c in u])
                sl.doStep(n * h, h)
                n += 1
                y = sl.getReal(ov)
            wall = time.process_time() - t0
        return _result(p, n, h, wall)
    finally:
        p.free()


class CHarness:
    """tests/c/plant_bench.c linked with the plant sources, built once into `workdir`."""

    def __init__(self, workdir: Path) -> None:
        from fmu_build import compile_plant_program

        self.src = REPO / "src" / "plant_c"
        self.exe: Path | None = workdir / "plant_bench"
        try:
            compile_plant_program(REPO / "tests" / "c" / "plant_bench.c", self.exe)
        except RuntimeError:
            self.exe = None

    def run(self, mode: int, trace: Path | None = None, s_end: float | None = None,
            ints: str = "") -> dict[str, float] | None:
        """Mode 3: the threshold law; mode 4: the replay of `trace`, which must end at distance s_end.
        `ints`: Integer parameters ("name=value ..."), e.g. the solver options."""
        if self.exe is None:
            return None
        env = dict(os.environ, PLANT_BENCH_INTS=ints)
        if trace:
            env["PLANT_BENCH_REPLAY"] = str(trace)
        out = subprocess.run([str(self.exe), str(self.src / "resources") + "/", str(mode), "0", "1"],
                             capture_output=True, text=True, env=env).stdout
        m = re.search(r"s = ([\d.]+) m, (\d+) steps, ([\d.]+) us/step, (\d+)x real time", out)
        if not m:
            return None
        if s_end is not None and abs(float(m.group(1)) - s_end) > 6e-4:  # printed to 1 mm
            raise SystemExit(f"C harness replay ends at s = {m.group(1)} m, the co-simulation at {s_end:.4f} m")
        st = {k + "_per_step": float(v) for k, v in re.findall(r"(n_\w+)/step ([\d.]+)", out)}
        rhs = re.search(r"rhs_us ([\d.]+)", out)
        us = float(m.group(3))
        return {"cpu_time": us * 1e-6 * int(m.group(2)), "us_per_step": us, "realtime_factor": float(m.group(4)),
                "rhs_us": float(rhs.group(1)) if rhs else math.nan, **st}


def _better(best: dict[str, float] | None, b: dict[str, float] | None) -> dict[str, float] | None:
    if b is None:
        return best
    return b if best is None or b["us_per_step"] < best["us_per_step"] else best


def _row(label: str, b: dict[str, float] | None) -> str:
    if b is None:
        return f"| {label} | (could not be built) | | | | | | |"
    return (f"| {label} | {b['us_per_step']:.2f} | **{b['realtime_factor']:.0f}** | {b['n_steps_per_step']:.3f} | "
            f"{b['n_rhs_per_step']:.3f} | {b['n_jac_per_step']:.3f} | {b['n_lsetups_per_step']:.3f} | "
            f"{b['n_reinit_per_step']:.4f} |")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--append-md", type=Path, default=None,
                    help="write the tables into this Markdown file (replacing their section)")
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--scenario", type=Path, default=REPO / "scenarios" / "default.toml")
    args = ap.parse_args(argv)
    tr = Trace(args.scenario)
    fmu = PlantFmu()
    best: dict[str, dict[str, float] | None] = {}

    def take(key: str, b: dict[str, float] | None) -> None:
        best[key] = _better(best.get(key), b)

    # Round robin, one run of every loop per round: a burst of load on the shared machine then
    # costs each loop one repetition instead of costing one loop all of them.
    with tempfile.TemporaryDirectory() as d:
        tf = Path(d) / "trace.txt"
        tr.write(tf)
        ch = CHarness(Path(d))
        try:
            for _ in range(args.repeats):
                for name, reads in READS.items():
                    take(name, replay(fmu, tr, reads, False))
                take("lean", replay(fmu, tr, READS["the controller's inputs"], True))
                take("c_replay", ch.run(4, tf, tr.s_end))
                take("s_plain", threshold_law(fmu, False))
                take("s_lean", threshold_law(fmu, True))
                take("c_stress", ch.run(3))
                for aj, fk in KERNEL_CASES:
                    opts = f"analytic_jac={aj} fast_kernels={fk}"
                    take(f"kernels {aj}{fk} replay", ch.run(4, tf, None, opts))
                    take(f"kernels {aj}{fk} stress", ch.run(3, ints=opts))
        finally:
            fmu.cleanup()
    r = args.repeats
    plain = {name: best[name] for name in READS}
    lean, c_replay = best["lean"], best["c_replay"]
    s_plain, s_lean, c_stress = best["s_plain"], best["s_lean"], best["c_stress"]

    head = ["| loop | us/step (= ms per simulated s) | x real time | internal steps | RHS | Jacobians | LU setups "
            "| reinits |", "|---|---|---|---|---|---|---|---|"]
    lines = ["", "# Benchmarks (plant alone)", "",
             f"VehiclePlant at {tr.h * 1e3:g} ms, a new valve command every step, process CPU time, best of {r}. "
             "Counts are per communication step. Target: real-time factor >= 100 for the plain fmpy loop of an "
             "ABS stop.", "",
             f"## ABS stop: the AbsController's commands of the co-simulated default scenario, replayed "
             f"({tr.n} steps, stopping distance {tr.stop:.3f} m; the replay's end state equals the "
             "co-simulation's bit for bit)", "", *head]
    for name, b in plain.items():
        lines.append(_row(f"plain fmpy loop: setReal(valves, p_master), doStep, getReal({name})", b))
    lines.append(_row("fmpy handles, preallocated ctypes buffers, reading the controller's inputs", lean))
    lines.append(_row("C harness (tests/c/plant_bench.c mode 4, no importer)", c_replay))
    lines += ["", "## Stress: slip-threshold law in the loop (full dump/hold/apply, 150 bar)", "", *head,
              _row("plain fmpy loop (FMU2Slave methods)", s_plain),
              _row("fmpy handles, preallocated ctypes buffers", s_lean),
              _row("C harness (tests/c/plant_bench.c mode 3)", c_stress)]
    if c_replay:
        full = plain["the controller's inputs"]
        over = full["us_per_step"] - c_replay["us_per_step"] if full else math.nan
        rhs, n_rhs = c_replay["rhs_us"], c_replay["n_rhs_per_step"]
        lines += ["", "Where the time goes in the ABS stop: the plant itself takes "
                  f"{c_replay['us_per_step']:.2f} us per step (C harness). One right-hand side evaluation (vehicle, "
                  f"four Magic Formula tyres, hydraulics) costs {rhs:.2f} us, timed at mid-stop; the {n_rhs:.2f} "
                  "evaluations per step, which include the Jacobian's difference-quotient columns (those "
                  f"re-evaluate only the tyres a column touches), are at most {rhs * n_rhs:.2f} us of it, and the "
                  "outputs at the end of each step take one more evaluation of vehicle and tyres. The rest is "
                  "CVODE's step logic, the root functions and the block-structured Newton solves. Jacobians (one "
                  f"every {1 / max(c_replay['n_jac_per_step'], 1e-9):.0f} steps) and re-initialisations (after "
                  "wheel lock events and large input jumps only) are rare. fmpy's setReal, doStep and getReal "
                  f"wrappers add {over:.1f} us per step to the plain loop that reads the controller's inputs."]
    lines.append("")
    text = "\n".join(lines)
    kernels = kernel_table(best, r)
    print(text + kernels)
    if args.append_md:  # replaces these sections (with their subsections) and keeps the others
        sys.path.insert(0, str(REPO))
        from co_sim.targets import update_markdown

        update_markdown(args.append_md, text, lines[1], subsections=("## ABS stop", "## Stress"))
        update_markdown(args.append_md, kernels, kernels.splitlines()[1])
    return 0


def kernel_table(best: dict[str, dict[str, float] | None], repeats: int) -> str:
    """The solver options side by side: the hand-written vector and dense-LU kernels (plant_kernels.c)
    against SUNDIALS' own, as mk/sundials.mk builds it (-O2), under either Newton solver."""
    lines = ["", "# Benchmarks (plant solver kernels)", "",
             "C harness (tests/c/plant_bench.c), the two workloads of the plant-alone section, process CPU time, "
             f"best of {repeats}, all in the same rounds. fast_kernels 1 installs plant_kernels.c's vector operations "
             "(and, with analytic_jac 0, its dense LU) instead of SUNDIALS' own, built at -O2 by mk/sundials.mk; "
             "analytic_jac picks the Newton solver (1: structured Jacobian and block elimination, plant_block.c; "
             "0: difference quotients and a dense LU). Default: 1, 1.", "",
             "| analytic_jac (Newton solver) | fast_kernels | ABS stop us/step | stress us/step | "
             "SUNDIALS' kernels cost (ABS stop, stress) |", "|---|---|---|---|---|"]
    for aj, solver in ((1, "1 (block elimination)"), (0, "0 (dense LU)")):
        cell = {fk: (best.get(f"kernels {aj}{fk} replay"), best.get(f"kernels {aj}{fk} stress")) for fk in (1, 0)}
        for fk in (1, 0):
            rep, st = cell[fk]
            us = [f"{b['us_per_step']:.2f}" if b else "(not built)" for b in (rep, st)]
            ratio = ""
            if fk == 0 and all(cell[1]) and all(cell[0]):
                ratio = ", ".join(f"{b0['us_per_step'] / b1['us_per_step'] - 1:+.0%}"
                                  for b1, b0 in zip(cell[1], cell[0], strict=True))
            lines.append(f"| {solver} | {fk} ({'hand-written' if fk else 'SUNDIALS'}) | {us[0]} | {us[1]} | {ratio} |")
    lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
