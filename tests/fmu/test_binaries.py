"""Every built FMU: fmpy validates it, its binary exports only fmi2* symbols
and depends on nothing beyond libc, libm and the dynamic loader."""

from __future__ import annotations

import os
import re
import subprocess
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from fmu_build import ROOT, compile_c
from project_fmus import FMUS as PROJECT_FMUS

FMUS = [f.path for f in PROJECT_FMUS]
ALLOWED_LIBS = re.compile(r"^(libc\.so\.6|libm\.so\.6|ld-linux-x86-64\.so\.2)$")


def test_the_fmu_list_is_the_makefiles() -> None:
    """tests/support/project_fmus.py lists exactly the FMUs the Makefile builds (make print-FMUS)."""
    built = subprocess.run(["make", "-s", "--no-print-directory", "print-FMUS"], cwd=ROOT, capture_output=True,
                           text=True, check=True, env={k: v for k, v in os.environ.items() if k != "MAKEFLAGS"})
    assert sorted(Path(p).stem for p in built.stdout.split()) == sorted(f.identifier for f in PROJECT_FMUS)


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


GLIBC_BASELINE = (2, 17)  # manylinux2014: RHEL 7, Ubuntu 20.04 and later load what needs no more


def glibc_needs(so: Path) -> dict[str, tuple[int, ...]]:
    """Symbol -> the glibc version its dynamic symbol table binds it to (objdump -T)."""
    out = subprocess.run(["objdump", "-T", str(so)], capture_output=True, text=True, check=True).stdout
    needs = {}
    for m in re.finditer(r"\(?GLIBC_([0-9.]+)\)?\s+(\S+)\s*$", out, re.M):
        needs[m.group(2)] = tuple(int(x) for x in m.group(1).split("."))
    return needs


def test_glibc_needs_at_most_2_17(fmu: Path, tmp_path: Path) -> None:
    needs = glibc_needs(unpacked_binary(fmu, tmp_path))
    assert needs, "objdump -T listed no glibc symbols"
    newer = {s: ".".join(map(str, v)) for s, v in needs.items() if v > GLIBC_BASELINE}
    assert newer == {}, f"symbols needing glibc newer than 2.17 (bind them in src/fmi/compat/glibc_compat.c): {newer}"


def test_glibc_needs_parser_sees_new_versions(tmp_path: Path) -> None:
    """The check can fail: a library linked plainly against this glibc binds exp to 2.29 or later."""
    src = tmp_path / "x.c"
    src.write_text("#include <math.h>\ndouble f(double x) { return exp(x) + hypot(x, x); }\n")
    so = tmp_path / "x.so"
    compile_c([src], so, kind="shared")
    needs = glibc_needs(so)
    host = tuple(int(x) for x in os.confstr("CS_GNU_LIBC_VERSION").split()[1].split(".")[:2])
    if host < (2, 35):
        pytest.skip(f"host glibc {host} predates the hypot@GLIBC_2.35 symbol")
    assert needs["exp"] >= (2, 29) and needs["hypot"] >= (2, 35)
