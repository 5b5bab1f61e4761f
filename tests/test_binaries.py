"""Every built FMU: fmpy validates it, its binary exports only fmi2* symbols
and depends on nothing beyond libc, libm and the dynamic loader."""

from __future__ import annotations

import re
import subprocess
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from fmu_build import ROOT

FMUS = [p for p in (ROOT / "fmus" / f"{m}.fmu" for m in ("VehiclePlant", "AbsController", "Driver")) if p.exists()]
ALLOWED_LIBS = re.compile(r"^(libc\.so\.6|libm\.so\.6|ld-linux-x86-64\.so\.2)$")


def test_the_core_fmus_are_built() -> None:
    names = {p.stem for p in FMUS}
    assert {"VehiclePlant", "AbsController"} <= names, "run `make fmus` first"


@pytest.fixture(params=FMUS, ids=lambda p: p.stem)
def fmu(request: pytest.FixtureRequest) -> Path:
    return request.param


def unpacked_binary(fmu: Path, tmp_path: Path) -> Path:
    with zipfile.ZipFile(fmu) as z:
        z.extractall(tmp_path)
    return tmp_path / "binaries" / "linux64" / f"{fmu.stem}.so"


def test_fmpy_validate_reports_nothing(fmu: Path) -> None:
    assert validate_fmu(str(fmu)) == []


def test_zip_entries_are_portable(fmu: Path) -> None:
    with zipfile.ZipFile(fmu) as z:
        for name in z.namelist():
            assert "\\" not in name and not name.startswith(("/", "."))
        assert "modelDescription.xml" in z.namelist()


def test_only_fmi2_symbols_exported(fmu: Path, tmp_path: Path) -> None:
    so = unpacked_binary(fmu, tmp_path)
    out = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True, text=True, check=True).stdout
    symbols = [line.split()[-1] for line in out.splitlines() if line.strip()]
    assert symbols, "no exported symbols"
    assert [s for s in symbols if not s.startswith("fmi2")] == []
    for required in ("fmi2Instantiate", "fmi2DoStep", "fmi2SerializeFMUstate", "fmi2GetRealStatus"):
        assert required in symbols


def test_depends_only_on_libc_libm(fmu: Path, tmp_path: Path) -> None:
    so = unpacked_binary(fmu, tmp_path)
    out = subprocess.run(["readelf", "-d", str(so)], capture_output=True, text=True, check=True).stdout
    needed = re.findall(r"\(NEEDED\)\s+Shared library: \[(.+?)\]", out)
    assert needed and [n for n in needed if not ALLOWED_LIBS.match(n)] == []


def test_model_identifier_matches_file(fmu: Path) -> None:
    md = read_model_description(str(fmu))
    assert md.coSimulation.modelIdentifier == fmu.stem
    for v in md.modelVariables:
        assert v.description, f"{fmu.stem}.{v.name} has no description"
        if v.type == "Real" and v.causality in ("parameter", "input", "output"):
            assert v.unit is not None, f"{fmu.stem}.{v.name} has no unit"
