"""Runs tests/c/cycle_fmi.c: repeated instantiate/run/free cycles of an FMU,
optionally under valgrind, optionally from several threads at once. Used by
tests/fmu/test_lifecycle.py (short) and `make memcheck` (1,000 cycles per FMU)."""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from fmpy import extract, read_model_description

sys.path.insert(0, str(Path(__file__).parent))
from fmu_build import ROOT, compile_c  # noqa: E402
from project_fmus import FMUS  # noqa: E402

# A short, representative run of each FMU: values to set and Real outputs to record.
RUNS: dict[str, tuple[dict[str, float | int | bool | str], list[str]]] = {
    # a panic stop with the valves open: the front wheels lock within 0.3 s (omega_fl = 0 at the end of 300 steps)
    "VehiclePlant": ({"v0": 20.0, "p_master": 1.2e7}, ["v_x", "omega_fl", "omega_rr", "p_fl", "x", "Fz_fl"]),
    "AbsController": ({"omega_fl": 80.0, "omega_fr": 80.0, "omega_rl": 85.0, "omega_rr": 85.0, "a_x": -12.0,
                       "p_fl": 4.0e6, "p_fr": 4.0e6, "p_rl": 3.0e6, "p_rr": 3.0e6, "p_master": 6.0e6},
                      ["u_valve_fl", "u_valve_rl", "v_ref", "slip_est_fl", "p_ref_fl"]),
    "Driver": ({"v_x": 10.0}, ["steer", "p_master", "T_drive_rl"]),
}


def build(workdir: Path) -> Path:
    exe = workdir / "cycle_fmi"
    return compile_c([ROOT / "tests" / "c" / "cycle_fmi.c"], exe, libs=["-ldl", "-lpthread"], flags=["-O1", "-g"],
                     fmi=True)


def setup_file(fmu: Path, out: Path) -> list[str]:
    md = read_model_description(str(fmu))
    ident = md.coSimulation.modelIdentifier
    values, outputs = RUNS[ident]
    by_name = {v.name: v for v in md.modelVariables}
    lines = []
    for name, value in values.items():
        v = by_name[name]
        kind = v.type[0]
        lines.append(f"{kind} {v.valueReference} {value if kind == 'S' else float(value)!r}")
    lines += [f"O {by_name[n].valueReference}" for n in outputs]
    out.write_text("\n".join(lines) + "\n")
    return outputs


def run_cycles(fmu: Path, workdir: Path, cycles: int, steps: int, h: float = 1e-3, threads: int = 1,
               valgrind: bool = False) -> subprocess.CompletedProcess:
    md = read_model_description(str(fmu))
    ident = md.coSimulation.modelIdentifier
    unzip = Path(extract(str(fmu), unzipdir=str(workdir / f"{ident}_unzipped")))
    lib = unzip / "binaries" / "linux64" / f"{ident}.so"
    spec = workdir / f"{ident}_setup.txt"
    setup_file(fmu, spec)
    cmd = [str(build(workdir)), str(lib), md.guid, (unzip / "resources").as_uri(), str(spec), str(cycles),
           str(steps), repr(h), str(threads)]
    if valgrind:
        cmd = ["valgrind", "--leak-check=full", "--show-leak-kinds=definite,indirect,possible",
               "--errors-for-leak-kinds=definite,indirect,possible", "--error-exitcode=3", *cmd]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=5400)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("fmus", nargs="*", type=Path)
    ap.add_argument("--cycles", type=int, default=1000)
    ap.add_argument("--steps", type=int, default=300)
    a = ap.parse_args()
    if not shutil.which("valgrind"):
        print("valgrind is not installed (apt-get install valgrind)")
        return 1
    bad = 0
    for fmu in a.fmus or [f.path for f in FMUS]:
        with tempfile.TemporaryDirectory() as d:
            r = run_cycles(fmu, Path(d), a.cycles, a.steps, valgrind=True)
        summary = [line for line in r.stderr.splitlines() if "ERROR SUMMARY" in line or "lost:" in line
                   or "All heap blocks" in line]
        print(f"{fmu.name}: exit {r.returncode}: {r.stdout.splitlines()[0] if r.stdout else ''}")
        print("\n".join(summary))
        bad += r.returncode != 0
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
