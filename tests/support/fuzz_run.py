"""Builds the call-sequence fuzzer (tests/c/fuzz_fmi.c) and an FMU binary with
AddressSanitizer and UndefinedBehaviorSanitizer, and runs random FMI call
sequences into it. `make fuzz` runs the long version; tests/fmu/test_fuzz.py a
fixed-seed short one."""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
from pathlib import Path

from fmpy import extract, read_model_description

sys.path.insert(0, str(Path(__file__).parent))
from fmu_build import ROOT, compile_c, compile_model_variant  # noqa: E402
from project_fmus import FMUS  # noqa: E402

SAN = ["-fsanitize=address,undefined", "-fno-sanitize-recover=undefined", "-fno-omit-frame-pointer", "-g", "-O1"]
TYPE = {"Real": "R", "Integer": "I", "Boolean": "B", "String": "S"}
CAUS = {"parameter": "p", "input": "i", "output": "o", "local": "l", "calculatedParameter": "c"}


def build_harness(workdir: Path) -> Path:
    exe = workdir / "fuzz_fmi"
    return compile_c([ROOT / "tests" / "c" / "fuzz_fmi.c"], exe, libs=["-ldl"], flags=["-D_DEFAULT_SOURCE", *SAN],
                     fmi=True)


def write_vars(fmu: Path, out: Path) -> None:
    md = read_model_description(str(fmu))
    lines = []
    for v in md.modelVariables:
        start = v.start if v.type in ("Real", "Integer") and v.start is not None else 1.0
        if v.type == "Boolean":
            start = 1.0
        lo, hi = (float(x) if x is not None else "nan" for x in (v.min, v.max))
        lines.append(f"{v.valueReference} {TYPE[v.type]} {CAUS[v.causality]} {v.variability[0]} {float(start)!r} "
                     f"{lo} {hi}")
    out.write_text("\n".join(lines) + "\n")


def fuzz(fmu: Path, sequences: int, seed: int, workdir: Path, lib: Path | None = None) -> subprocess.CompletedProcess:
    """Runs the fuzzer on `fmu`; `lib` is a sanitizer build of its binary (built when None)."""
    md = read_model_description(str(fmu))
    ident = md.coSimulation.modelIdentifier
    unzip = Path(extract(str(fmu), unzipdir=str(workdir / f"{ident}_unzipped")))
    if lib is None:
        lib = compile_model_variant(ident, workdir / f"{ident}_asan.so", SAN)
    vars_file = workdir / f"{ident}_vars.txt"
    write_vars(fmu, vars_file)
    exe = build_harness(workdir)
    env = {"ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0:exitcode=86", "UBSAN_OPTIONS": "print_stacktrace=1",
           "PATH": "/usr/bin:/bin"}
    return subprocess.run([str(exe), str(lib), md.guid, (unzip / "resources").as_uri(), str(vars_file),
                           str(sequences), str(seed)], capture_output=True, text=True, env=env, timeout=3000)


COVERAGE = re.compile(r"coverage: ([\d.]+) % of sequences with >= 200 steps.*?, (\d+) restores followed by >= 100 "
                      r"steps, (\d+) of (\d+) functions called")


def coverage_problems(stdout: str, sequences: int) -> list[str]:
    """What `make fuzz` demands per FMU: at least half of the sequences 200 steps or longer, one restore followed
    by 100 steps per ten sequences, every fmi2* function called."""
    m = COVERAGE.search(stdout)
    if not m:
        return ["no coverage line"]
    long_share, restores, called, total = float(m[1]), int(m[2]), int(m[3]), int(m[4])
    bad = []
    if long_share < 50.0:
        bad.append(f"{long_share} % of sequences with >= 200 steps (target 50 %)")
    if restores < sequences // 10:
        bad.append(f"{restores} restores followed by >= 100 steps (target {sequences // 10})")
    if called < total:
        bad.append(f"{called} of {total} functions called")
    return bad


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("fmus", nargs="*", type=Path)
    ap.add_argument("--sequences", type=int, default=10000)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    fmus = a.fmus or [f.path for f in FMUS]
    bad = 0
    for fmu in fmus:
        with tempfile.TemporaryDirectory() as d:
            r = fuzz(fmu, a.sequences, a.seed, Path(d))
            print(f"{fmu.name}: exit {r.returncode}: {r.stdout.strip()}")
            if r.returncode != 0:
                print(r.stderr[-4000:])
                bad += 1
            for p in coverage_problems(r.stdout, a.sequences):
                print(f"{fmu.name}: coverage target missed: {p}")
                bad += 1
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
