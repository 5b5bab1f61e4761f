"""Compile an FMU from C sources with the project's framework, for tests that
need an FMU built differently from `make` (framework fixtures, shipped sources)."""

from __future__ import annotations

import os
import subprocess
import zipfile
from pathlib import Path

import fmpy

ROOT = Path(__file__).resolve().parents[2]
FRAMEWORK = ROOT / "src" / "fmi"
FMI_HEADERS = Path(os.path.dirname(fmpy.__file__)) / "c-code"
CFLAGS = ["-std=c99", "-O2", "-fno-math-errno", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-fPIC"]
PROGRAM_CFLAGS = [f for f in CFLAGS if f != "-fPIC"]  # executables


def framework_sources() -> list[Path]:
    return sorted(FRAMEWORK.glob("*.c"))


# SUNDIALS as the Makefile builds it (mk/sundials.mk: Debian's source package at -O2).
SUNDIALS_DIR = ROOT / "build" / "sundials"
SUNDIALS_INCLUDE = SUNDIALS_DIR / "include"
SUNDIALS_LIBS = [str(SUNDIALS_DIR / "lib" / f"libsundials_{n}.a")
                 for n in ("cvode", "nvecserial", "sunlinsoldense", "sunmatrixdense", "generic")]
SUNDIALS_CFLAGS = [f"-I{SUNDIALS_INCLUDE}"]

# Source folder, extra link libraries and extra include folders of each FMU, as in the Makefile.
MODELS: dict[str, tuple[Path, list[str], list[Path]]] = {
    "VehiclePlant": (ROOT / "src" / "plant_c", SUNDIALS_LIBS, [SUNDIALS_INCLUDE]),
    "AbsController": (ROOT / "src" / "controller_c", [], []),
    "Driver": (ROOT / "src" / "driver_c", [], []),
}


def compile_shared(sources: list[Path], out: Path, include: list[Path], libs: list[str] = (),
                   extra_flags: list[str] = ()) -> Path:
    cmd = ["gcc", *CFLAGS, *extra_flags, "-fvisibility=hidden", "-shared", "-Wl,--exclude-libs,ALL",
           "-o", str(out), *map(str, sources), *(f"-I{p}" for p in include), f"-I{FMI_HEADERS}", *libs, "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"compiling {out.name} failed:\n{res.stderr}")
    return out


def compile_plant_program(main: Path, out: Path, plant_sources: list[str] | None = None,
                          flags: list[str] = PROGRAM_CFLAGS) -> Path:
    """A C program (a test or benchmark harness) linked with plant sources (default: all of them and the
    framework) and SUNDIALS as the FMU is; RuntimeError with gcc's messages if it does not compile."""
    src = ROOT / "src" / "plant_c"
    sources = ([*framework_sources(), *sorted(src.glob("*.c"))] if plant_sources is None
               else [src / f for f in plant_sources])
    cmd = ["gcc", *flags, f"-I{FMI_HEADERS}", *SUNDIALS_CFLAGS, f"-I{FRAMEWORK}", f"-I{src}", "-o", str(out),
           str(main), *map(str, sources), *SUNDIALS_LIBS, "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    if res.returncode != 0:
        raise RuntimeError(f"compiling {out.name} failed:\n{res.stderr}")
    return out


def compile_model_variant(identifier: str, out: Path, extra_flags: list[str]) -> Path:
    """The binary of one project FMU built with other flags (sanitizers, profiling)."""
    src, libs, inc = MODELS[identifier]
    return compile_shared(framework_sources() + sorted(src.glob("*.c")), out, [FRAMEWORK, src, *inc], libs,
                          extra_flags)


def build_fmu(identifier: str, model_sources: list[Path], workdir: Path, include: list[Path] = ()) -> Path:
    """Builds <workdir>/<identifier>.fmu from the framework plus `model_sources`."""
    inc = [FRAMEWORK, *include]
    sources = framework_sources() + list(model_sources)
    tree = workdir / "tree"
    (tree / "binaries" / "linux64").mkdir(parents=True, exist_ok=True)
    compile_shared(sources, tree / "binaries" / "linux64" / f"{identifier}.so", inc)
    gen = workdir / "gen_md"
    subprocess.run(["gcc", *CFLAGS, "-o", str(gen), str(FRAMEWORK / "tools" / "gen_md.c"), *map(str, sources),
                    *(f"-I{p}" for p in inc), f"-I{FMI_HEADERS}", "-lm"], check=True, capture_output=True, text=True)
    subprocess.run([str(gen), str(tree / "modelDescription.xml")], check=True)
    fmu = workdir / f"{identifier}.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        for p in sorted(tree.rglob("*")):
            if p.is_file():
                z.write(p, p.relative_to(tree).as_posix())
    return fmu
