"""The Burckhardt surfaces have one source, src/plant_c/resources/burckhardt_surfaces.csv: the
generated C header and Python module, the compiled plant, its modelDescription.xml and
resources, and co_sim.road all agree with it (so a change of one coefficient anywhere but the
CSV fails here)."""

from __future__ import annotations

import ctypes as ct
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import fmpy
import pytest

from co_sim import road, surfaces
from fmu_build import compile_c

ROOT = Path(__file__).resolve().parents[2]
PLANT = ROOT / "src" / "plant_c"
FMU = ROOT / "fmus" / "VehiclePlant.fmu"


@pytest.fixture(scope="module")
def table() -> list[surfaces.Surface]:
    return surfaces.read_table()


@pytest.fixture(scope="module")
def tire_lib(tmp_path_factory: pytest.TempPathFactory) -> ct.CDLL:
    so = tmp_path_factory.mktemp("surfaces") / "libtire.so"
    src = sorted(PLANT.glob("tire*.c"))
    lib = ct.CDLL(str(compile_c(src, so, kind="shared")))
    lib.tire_burckhardt_coeffs.argtypes = [ct.c_int, *[ct.POINTER(ct.c_double)] * 3]
    lib.tire_surface_name.restype = ct.c_char_p
    return lib


def test_committed_tables_are_generated_from_the_csv(table: list[surfaces.Surface]) -> None:
    assert (PLANT / "burckhardt_table.h").read_text() == surfaces.c_header(table), (
        "src/plant_c/burckhardt_table.h is stale: run make (or python -m co_sim.surfaces --c-header ...)")
    assert (ROOT / "co_sim" / "burckhardt_table.py").read_text() == surfaces.py_module(table), (
        "co_sim/burckhardt_table.py is stale: run make (or python -m co_sim.surfaces --py-module ...)")


def test_compiled_table_is_the_csv(table: list[surfaces.Surface], tire_lib: ct.CDLL) -> None:
    c = [ct.c_double() for _ in range(3)]
    for s in table:
        assert tire_lib.tire_burckhardt_coeffs(s.surface, *map(ct.byref, c)) == 0
        assert tuple(x.value for x in c) == s.coefficients, s.name  # bit for bit
        assert tire_lib.tire_surface_name(s.surface).decode() == s.label
    assert tire_lib.tire_burckhardt_coeffs(len(table) + 1, *map(ct.byref, c)) == -1
    assert tire_lib.tire_burckhardt_coeffs(0, *map(ct.byref, c)) == -1


def test_co_sim_reads_the_csv(table: list[surfaces.Surface]) -> None:
    assert road.BURCKHARDT == {s.name: s.coefficients for s in table}
    assert road.SURFACE_IDS == {s.name: s.surface for s in table}
    # the numbers themselves against Kiencke and Nielsen's table (data/PROVENANCE-tires.md)
    assert road.BURCKHARDT["dry_asphalt"] == (1.2801, 23.99, 0.52)
    assert road.BURCKHARDT["snow"] == (0.1946, 94.129, 0.0646)


def test_plant_fmu_ships_and_declares_the_table(table: list[surfaces.Surface]) -> None:
    with zipfile.ZipFile(FMU) as z:
        assert z.read("resources/burckhardt_surfaces.csv") == surfaces.TABLE.read_bytes()
    md = fmpy.read_model_description(str(FMU))
    v = next(v for v in md.modelVariables if v.name == "surface")
    assert (int(v.min), int(v.max)) == (1, len(table))
    listed = re.findall(r"(\d+) ([a-z ]+?)(?:,|$)", v.description.split(":", 1)[1])
    assert [(int(i), name.strip()) for i, name in listed] == [(s.surface, s.label) for s in table]


@pytest.mark.parametrize("text, error", [
    ("surface,name,c1,c2\n", "line 1: the header must be surface,name,c1,c2,c3"),
    ("surface,name,c1,c2,c3\n2,dry,1,2,3\n", "line 2: surface must be 1"),
    ("surface,name,c1,c2,c3\n1,Dry,1,2,3\n", "line 2: name 'Dry' must be a new lower-case identifier"),
    ("surface,name,c1,c2,c3\n1,a,1,2,0\n2,a,1,2,0\n", "line 3: name 'a' must be a new"),
    ("surface,name,c1,c2,c3\n1,a,1,x,0\n", "line 2: c1, c2, c3 must be numbers, got 1,x,0"),
    ("surface,name,c1,c2,c3\n1,a,1,2,-1\n", "line 2: need c1 > 0, c2 > 0, c3 >= 0"),
    ("surface,name,c1,c2,c3\n1,a,1,2\n", "line 2: expected 5 fields"),
    ("surface,name,c1,c2,c3\n", "no surfaces"),
])
def test_bad_table_is_refused_naming_file_and_line(tmp_path: Path, text: str, error: str) -> None:
    p = tmp_path / "s.csv"
    p.write_text(text)
    with pytest.raises(ValueError, match=re.escape(f"{p}: {error}")):
        surfaces.read_table(p)
    out = tmp_path / "t.h"
    r = subprocess.run([sys.executable, "-m", "co_sim.surfaces", "--table", str(p), "--c-header", str(out)],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 1 and error in r.stderr and "Traceback" not in r.stderr and not out.exists()
