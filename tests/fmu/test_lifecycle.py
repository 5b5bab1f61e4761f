"""Instance life cycles of every FMU through a C harness (tests/c/cycle_fmi.c):
no leaks under valgrind, and concurrent instances in threads give results
bit-identical to the same runs one after another. `make memcheck` runs 1,000
cycles per FMU."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from lifecycle import RUNS, run_cycles
from project_fmus import FMUS as PROJECT_FMUS

FMUS = [f.path for f in PROJECT_FMUS]  # each needs its run in lifecycle.RUNS


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind is not installed")
@pytest.mark.parametrize("fmu", FMUS, ids=lambda p: p.stem)
def test_no_leaks_under_valgrind(fmu: Path, tmp_path: Path) -> None:
    # the cycles include FMU-state round trips, resets, refused calls and (plant) a braked run to a lock
    r = run_cycles(fmu, tmp_path, cycles=3, steps=300, valgrind=True)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "cycles: 3 ok" in r.stdout
    if fmu.stem == "VehiclePlant":
        out = dict(zip(RUNS["VehiclePlant"][1], (float(x.split()[2]) for x in r.stdout.splitlines()
                                                 if x.startswith("out ")), strict=True))
        assert out["omega_fl"] == 0.0 and out["v_x"] > 5.0, out  # locked front wheel while the car still moves
    assert "ERROR SUMMARY: 0 errors" in r.stderr
    assert "All heap blocks were freed" in r.stderr or "definitely lost: 0 bytes" in r.stderr


@pytest.mark.parametrize("fmu", FMUS, ids=lambda p: p.stem)
def test_eight_threads_bit_identical_to_sequential(fmu: Path, tmp_path: Path) -> None:
    r = run_cycles(fmu, tmp_path, cycles=1, steps=200, threads=8)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "threads: 8 identical" in r.stdout
    outputs = [float(line.split()[2]) for line in r.stdout.splitlines() if line.startswith("out ")]
    assert len(outputs) == len(RUNS[fmu.stem][1]) and any(x != 0.0 for x in outputs)
