"""The project's FMUs: the one list every test and tool that runs "each FMU" iterates over.

Adding an FMU: its folder under src/, one FMU_template line in the Makefile, and one row here
(tests/fmu/test_binaries.py checks that this list and the Makefile's FMUS agree)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

# SUNDIALS as the Makefile builds it (mk/sundials.mk: Debian's source package at -O2).
SUNDIALS_DIR = ROOT / "build" / "sundials"
SUNDIALS_INCLUDE = SUNDIALS_DIR / "include"
SUNDIALS_LIBS = tuple(str(SUNDIALS_DIR / "lib" / f"libsundials_{n}.a")
                      for n in ("cvode", "nvecserial", "sunlinsoldense", "sunmatrixdense", "generic"))


@dataclass(frozen=True)
class ProjectFmu:
    identifier: str              # modelIdentifier, also the file name fmus/<identifier>.fmu
    folder: str                  # its sources under src/
    libs: tuple[str, ...] = ()   # extra link libraries, as in the Makefile
    include: tuple[Path, ...] = ()

    @property
    def src(self) -> Path:
        return ROOT / "src" / self.folder

    @property
    def path(self) -> Path:
        """fmus/<identifier>.fmu; AssertionError naming `make fmus` when it was not built."""
        fmu = ROOT / "fmus" / f"{self.identifier}.fmu"
        assert fmu.is_file(), f"{fmu} missing: run `make fmus`"
        return fmu


FMUS = (
    ProjectFmu("VehiclePlant", "plant_c", SUNDIALS_LIBS, (SUNDIALS_INCLUDE,)),
    ProjectFmu("AbsController", "controller_c"),
    ProjectFmu("Driver", "driver_c"),
)
IDENTIFIERS = tuple(f.identifier for f in FMUS)
BY_ID = {f.identifier: f for f in FMUS}


def fmu_path(identifier: str) -> Path:
    return BY_ID[identifier].path
