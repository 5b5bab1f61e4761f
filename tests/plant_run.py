"""Drive the VehiclePlant FMU through fmpy: a small wrapper used by the plant tests,
and the interim default job of `make` (a 100 km/h locked-wheel stop on dry asphalt).

    .venv/bin/python tests/plant_run.py [--fmu PATH] [--v0-kmh 100] [--p-bar 150]
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
from collections.abc import Iterable, Sequence
from ctypes import byref
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

REPO = Path(__file__).resolve().parent.parent
WHEELS = ("fl", "fr", "rl", "rr")


def plant_fmu_path() -> Path:
    """The plant FMU: $VEHICLE_PLANT_FMU or fmus/VehiclePlant.fmu of the repository."""
    return Path(os.environ.get("VEHICLE_PLANT_FMU", REPO / "fmus" / "VehiclePlant.fmu"))


class PlantFmu:
    """The extracted FMU and its model description, shared by many instances."""

    def __init__(self, path: Path | None = None) -> None:
        self.path = Path(path) if path else plant_fmu_path()
        if not self.path.is_file():
            raise FileNotFoundError(f"{self.path} not found: run `make fmus` first")
        self.md = read_model_description(str(self.path))
        self.dir = extract(str(self.path))
        self.vars = {v.name: v for v in self.md.modelVariables}

    def start(self, name: str) -> float:
        return float(self.vars[name].start)

    def cleanup(self) -> None:
        shutil.rmtree(self.dir, ignore_errors=True)


class Plant:
    """One plant instance stepped by hand (fmpy FMU2Slave), with its log captured."""

    def __init__(self, fmu: PlantFmu, name: str = "plant", logging_on: bool = False) -> None:
        from fmpy import calloc, free
        from fmpy.logging import addLoggerProxy

        self.fmu = fmu
        self.log: list[tuple[int, str, str]] = []
        self._cb = fmi2CallbackFunctions()
        self._cb.logger = fmi2CallbackLoggerTYPE(self._logger)
        self._cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(self._cb))
        self.slave = FMU2Slave(
            guid=fmu.md.guid,
            unzipDirectory=fmu.dir,
            modelIdentifier=fmu.md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self.slave.instantiate(callbacks=self._cb, loggingOn=logging_on)
        self.t = 0.0

    def _logger(self, env: object, name: bytes, status: int, category: bytes, message: bytes) -> None:
        self.log.append((int(status), category.decode(errors="replace"), message.decode(errors="replace")))

    def messages(self) -> str:
        return "\n".join(m for _, _, m in self.log)

    def vr(self, names: Iterable[str]) -> list[int]:
        return [self.fmu.vars[n].valueReference for n in names]

    def set(self, **values: float | int | str) -> None:
        for name, value in values.items():
            v = self.fmu.vars[name]
            if v.type == "Real":
                self.slave.setReal([v.valueReference], [float(value)])
            elif v.type in ("Integer", "Enumeration"):
                self.slave.setInteger([v.valueReference], [int(value)])
            elif v.type == "Boolean":
                self.slave.setBoolean([v.valueReference], [bool(value)])
            else:
                self.slave.setString([v.valueReference], [str(value)])

    def get(self, *names: str) -> list[float]:
        out: list[float] = []
        for name in names:
            v = self.fmu.vars[name]
            if v.type == "Real":
                out.append(self.slave.getReal([v.valueReference])[0])
            elif v.type == "Boolean":
                out.append(float(self.slave.getBoolean([v.valueReference])[0]))
            else:
                out.append(float(self.slave.getInteger([v.valueReference])[0]))
        return out

    def init(self, tolerance: float | None = None, **params: float | int | str) -> None:
        self.slave.setupExperiment(tolerance=tolerance, startTime=0.0)
        self.slave.enterInitializationMode()
        self.set(**params)
        self.slave.exitInitializationMode()
        self.t = 0.0

    def step(self, h: float) -> None:
        self.slave.doStep(self.t, h)
        self.t += h

    def free(self) -> None:
        self.slave.freeInstance()


def simulate(
    plant: Plant,
    t_end: float,
    h: float,
    outputs: Sequence[str],
    inputs: dict[str, float] | None = None,
    stop_below_speed: float | None = None,
) -> dict[str, np.ndarray]:
    """Steps an initialised plant with constant inputs, recording outputs at every point."""
    if inputs:
        plant.set(**inputs)
    vrs = plant.vr(outputs)
    getr = plant.slave.getReal
    rows = [[plant.t, *getr(vrs)]]
    iv = outputs.index("v_x") if stop_below_speed is not None else -1
    n = int(round((t_end - plant.t) / h))
    for _ in range(n):
        plant.step(h)
        rows.append([plant.t, *getr(vrs)])
        if stop_below_speed is not None and rows[-1][1 + iv] < stop_below_speed:
            break
    a = np.array(rows)
    res = {"time": a[:, 0]}
    for k, name in enumerate(outputs):
        res[name] = a[:, 1 + k]
    return res


def locked_wheel_stop(
    fmu: PlantFmu, v0_kmh: float = 100.0, p_master_bar: float = 150.0, h: float = 1e-3, **params: float | int | str
) -> dict[str, float]:
    """Full brake with the valves open from v0 to standstill: distance and time."""
    p = Plant(fmu, "locked_stop")
    try:
        p.init(v0=v0_kmh / 3.6, **params)
        outs = ["v_x", "s"]
        r = simulate(p, 10.0, h, outs, {"p_master": p_master_bar * 1e5}, stop_below_speed=0.01)
        stats = dict(zip(("n_steps", "n_rhs", "n_jac", "n_reinit", "n_roots"),
                         p.get("n_steps", "n_rhs", "n_jac", "n_reinit", "n_roots"), strict=True))
        return {"distance": float(r["s"][-1]), "time": float(r["time"][-1]), "v_end": float(r["v_x"][-1]), **stats}
    finally:
        p.free()


def abs_bench(fmu: PlantFmu, v0_kmh: float = 100.0, p_master_bar: float = 150.0, h: float = 1e-3,
              repeats: int = 3, lean: bool = False, **params: float | int | str) -> dict[str, float]:
    """The plant alone in a plain fmpy loop at 1 ms with a crude slip-threshold ABS in the
    loop (dump above 15 % slip, hold above 8 %, apply below, per wheel): a new valve
    command every step. Best of `repeats` runs, in process CPU time (robust against other
    load on the machine); counters per step.

    lean=True: the same loop through preallocated ctypes buffers and fmpy's fmi2* function
    handles (no per-call list/array conversion), i.e. the FMU's own cost plus the bare
    ctypes call cost. One extra run times fmi2DoStep alone (dostep_us_per_step): the rest
    of us_per_step is the importer's share."""
    import ctypes
    import time

    def one(timed_dostep: bool) -> tuple[float, float, float, int, list[float]]:
        p = Plant(fmu, "bench")
        try:
            p.init(v0=v0_kmh / 3.6, **params)
            slave = p.slave
            uv = p.vr([f"u_valve_{w}" for w in WHEELS])
            ov = p.vr(["v_x"] + [f"slip_{w}" for w in WHEELS])
            p.set(p_master=p_master_bar * 1e5)
            pt = time.process_time
            t, n, y, t_step = 0.0, 0, slave.getReal(ov), 0.0
            if lean:
                c = slave.component
                uv_a = (ctypes.c_uint * 4)(*uv)
                ov_a = (ctypes.c_uint * 5)(*ov)
                u_a = (ctypes.c_double * 4)()
                y_a = (ctypes.c_double * 5)(*y)
                set_real, get_real, do_step = slave.fmi2SetReal, slave.fmi2GetReal, slave.fmi2DoStep
                t0 = pt()
                while y_a[0] > 0.5 and t < 10.0:
                    for k in range(4):
                        sl = y_a[1 + k]
                        cmd = -1.0 if sl > 0.15 else 0.0 if sl > 0.08 else 1.0
                        u_a[k] = cmd + 1e-3 * (n % 7) if cmd < 1.0 else cmd
                    set_real(c, uv_a, 4, u_a)
                    do_step(c, t, h, 1)
                    t += h
                    n += 1
                    get_real(c, ov_a, 5, y_a)
                wall = pt() - t0
            else:
                t0 = pt()
                while y[0] > 0.5 and t < 10.0:
                    u = [-1.0 if sl > 0.15 else 0.0 if sl > 0.08 else 1.0 for sl in y[1:]]
                    u = [c + 1e-3 * (n % 7) if c < 1.0 else c for c in u]  # never the same command twice
                    slave.setReal(uv, u)
                    if timed_dostep:
                        a = pt()
                        slave.doStep(t, h)
                        t_step += pt() - a
                    else:
                        slave.doStep(t, h)
                    t += h
                    n += 1
                    y = slave.getReal(ov)
                wall = pt() - t0
            st = p.get("n_steps", "n_rhs", "n_jac", "n_reinit", "n_roots", "n_lsetups", "s")
        finally:
            p.free()
        return wall, t_step, t, n, st

    best = None
    for _ in range(repeats):
        wall, _, t, n, st = one(False)
        if best is None or wall < best["cpu_time"]:
            best = {"cpu_time": wall, "sim_time": t, "steps": n, "us_per_step": wall / n * 1e6,
                    "realtime_factor": t / wall, "distance": st[6],
                    **{k + "_per_step": v / n for k, v in zip(
                        ("n_steps", "n_rhs", "n_jac", "n_reinit", "n_roots", "n_lsetups"), st[:6], strict=True)}}
    assert best is not None
    if not lean:
        ts = min(one(True)[1] for _ in range(repeats))
        best["dostep_us_per_step"] = ts / best["steps"] * 1e6
    return best


def c_harness_bench() -> dict[str, float] | None:
    """tests/c/plant_bench.c (mode 3: the same slip-threshold loop, in C, linked with the plant
    sources): the plant's own cost without any Python importer. None if it cannot be built."""
    import re
    import subprocess
    import tempfile

    from fmu_build import FMI_HEADERS, FRAMEWORK, SUNDIALS_LIBS, framework_sources

    src = REPO / "src" / "plant_c"
    with tempfile.TemporaryDirectory() as d:
        exe = Path(d) / "plant_bench"
        cmd = ["gcc", "-std=c99", "-O2", "-fno-math-errno", f"-I{FMI_HEADERS}", f"-I{FRAMEWORK}", f"-I{src}",
               "-o", str(exe), str(REPO / "tests" / "c" / "plant_bench.c"), *map(str, framework_sources()),
               *map(str, sorted(src.glob("*.c"))), *SUNDIALS_LIBS, "-lm"]
        if subprocess.run(cmd, capture_output=True).returncode != 0:
            return None
        out = subprocess.run([str(exe), str(src / "resources") + "/", "3", "0", "3"], capture_output=True,
                             text=True).stdout
    m = re.search(r"([\d.]+) us/step, (\d+)x real time", out)
    if not m:
        return None
    stats = {k: float(v) for k, v in re.findall(r"(n_\w+)/step ([\d.]+)", out)}
    return {"us": float(m.group(1)), "rtf": float(m.group(2)), **stats}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fmu", type=Path, default=None)
    ap.add_argument("--v0-kmh", type=float, default=100.0)
    ap.add_argument("--p-bar", type=float, default=150.0, help="master cylinder pressure [bar]")
    ap.add_argument("--bench", action="store_true", help="time the plant alone in a 1 ms ABS-like loop")
    ap.add_argument("--lean", action="store_true",
                    help="with --bench: preallocated ctypes buffers instead of fmpy's list-based methods")
    ap.add_argument("--append-md", type=Path, default=None,
                    help="with --bench: run both loops and append the plant table to this Markdown file")
    args = ap.parse_args(argv)
    fmu = PlantFmu(args.fmu)
    try:
        if args.bench and args.append_md:
            plain = abs_bench(fmu, args.v0_kmh, args.p_bar)
            lean = abs_bench(fmu, args.v0_kmh, args.p_bar, lean=True)
            rows = [("plain fmpy loop (FMU2Slave methods)", plain), ("fmpy handles, preallocated ctypes buffers", lean)]
            c_line = c_harness_bench()
            lines = ["", "# Benchmarks (plant alone)", "",
                     f"VehiclePlant stepped at 1 ms for a {args.v0_kmh:g} km/h stop at {args.p_bar:g} bar with a "
                     "slip-threshold ABS in the loop (a new valve command every step). Best of 3, process CPU "
                     "time. Target: real-time factor >= 100.", "",
                     "| loop | us/step | x real time | internal steps | RHS | Jacobians | LU setups | reinits |",
                     "|---|---|---|---|---|---|---|---|"]
            for label, b in rows:
                lines.append(f"| {label} | {b['us_per_step']:.1f} | **{b['realtime_factor']:.0f}** | "
                             f"{b['n_steps_per_step']:.2f} | {b['n_rhs_per_step']:.2f} | {b['n_jac_per_step']:.3f} | "
                             f"{b['n_lsetups_per_step']:.3f} | {b['n_reinit_per_step']:.3f} |")
            if c_line:
                lines.append(f"| C harness, same loop (tests/c/plant_bench.c, mode 3) | {c_line['us']:.1f} | "
                             f"**{c_line['rtf']:.0f}** | {c_line['n_steps']:.2f} | {c_line['n_rhs']:.2f} | "
                             f"{c_line['n_jac']:.3f} | {c_line['n_lsetups']:.3f} | {c_line['n_reinit']:.3f} |")
            lines += ["", f"Of the plain loop's {plain['us_per_step']:.1f} us/step, fmi2DoStep (the plant itself) "
                      f"takes {plain['dostep_us_per_step']:.1f} us; the rest is fmpy's setReal/getReal and the "
                      "Python ABS law. Per step counts are per 1 ms communication step.", ""]
            with open(args.append_md, "a", encoding="utf-8") as f:
                f.write("\n".join(lines))
            print("\n".join(lines))
            return 0
        if args.bench:
            b = abs_bench(fmu, args.v0_kmh, args.p_bar, lean=args.lean)
            how = "fmpy fmi2* handles, ctypes buffers" if args.lean else "fmpy"
            print(f"VehiclePlant ABS-like stop at 1 ms through {how}: " + ", ".join(
                f"{k} {v:.4g}" for k, v in b.items()))
            return 0
        r = locked_wheel_stop(fmu, args.v0_kmh, args.p_bar)
    finally:
        fmu.cleanup()
    print(
        f"VehiclePlant: locked-wheel stop from {args.v0_kmh:g} km/h on dry asphalt "
        f"(p_master {args.p_bar:g} bar, valves open): "
        f"stopping distance {r['distance']:.2f} m, time {r['time']:.3f} s"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
