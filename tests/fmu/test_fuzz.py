"""Fixed-seed call-sequence fuzzing of every FMU built with ASan and UBSan
(the long run is `make fuzz`): no crash, no sanitizer report, every illegal
call answered with fmi2Error and a log line."""

from __future__ import annotations

from pathlib import Path

import pytest

from fmu_build import FRAMEWORK, ROOT, build_fmu, compile_shared, framework_sources
from fuzz_run import SAN, coverage_problems, fuzz
from project_fmus import FMUS

SEQUENCES = 120
PROJECT_FMUS = [f.path for f in FMUS]


def check(result, coverage: bool = True) -> None:  # noqa: ANN001
    assert result.returncode == 0, result.stdout + result.stderr[-4000:]
    assert "ERROR: AddressSanitizer" not in result.stderr and "runtime error" not in result.stderr
    assert f"fuzz: {SEQUENCES} sequences" in result.stdout and " 0 failures" in result.stdout
    # deep enough to matter even in the short run: long braked runs, restores, every function
    if coverage:
        assert coverage_problems(result.stdout, SEQUENCES) == [], result.stdout


def test_fuzz_framework_fixture(tmp_path: Path) -> None:
    model = ROOT / "tests" / "c" / "fw_test_model.c"
    fmu = build_fmu("FwTest", [model], tmp_path)
    lib = compile_shared(framework_sources() + [model], tmp_path / "FwTest_asan.so", [FRAMEWORK], [], SAN)
    check(fuzz(fmu, SEQUENCES, 7, tmp_path, lib), coverage=False)  # discards a quarter of its steps by design


@pytest.mark.parametrize("fmu", PROJECT_FMUS, ids=lambda p: p.stem)
def test_fuzz_project_fmu(fmu: Path, tmp_path: Path) -> None:
    check(fuzz(fmu, SEQUENCES, 7, tmp_path))
