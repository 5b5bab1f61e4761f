"""Builds tests/c/file_fuzz.c with the plant's .tir reader and the driver's
track reader under AddressSanitizer and UndefinedBehaviorSanitizer, and feeds
them mutated copies of every shipped .tir and track file. `make fuzz` runs
10,000 copies of each kind; tests/c_units/test_file_fuzz.py a fixed-seed short run."""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from fmu_build import ROOT, compile_c  # noqa: E402
from fuzz_run import SAN  # noqa: E402

PLANT, DRIVER = ROOT / "src" / "plant_c", ROOT / "src" / "driver_c"
SEEDS = {"tir": sorted((PLANT / "resources").glob("*.tir")), "track": sorted((DRIVER / "resources").glob("*.csv"))}


def build(workdir: Path) -> Path:
    exe = workdir / "file_fuzz"
    return compile_c([ROOT / "tests" / "c" / "file_fuzz.c", *sorted(PLANT.glob("tire*.c")), DRIVER / "track.c"], exe,
                     include=[PLANT, DRIVER], flags=SAN)


def run(kind: str, seed_file: Path, copies: int, seed: int, workdir: Path,
        exe: Path | None = None) -> subprocess.CompletedProcess:
    exe = exe or build(workdir)
    env = {"ASAN_OPTIONS": "detect_leaks=1:exitcode=86", "UBSAN_OPTIONS": "print_stacktrace=1", "PATH": "/usr/bin:/bin"}
    return subprocess.run([str(exe), kind, str(seed_file), str(copies), str(seed), str(workdir)],
                          capture_output=True, text=True, env=env, timeout=3600)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--copies", type=int, default=10000, help="mutated copies of each kind (split over its files)")
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    bad = 0
    with tempfile.TemporaryDirectory() as d:
        exe = build(Path(d))
        for kind, files in SEEDS.items():
            for f in files:
                r = run(kind, f, a.copies // len(files), a.seed, Path(d), exe)
                print(f"{f.name}: exit {r.returncode}: {r.stdout.strip()}")
                if r.returncode != 0:
                    print(r.stderr[-4000:])
                    bad += 1
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
