"""The tests' one C compile helper: programs, shared libraries and FMUs built with the Makefile's flags
(mk/cflags.mk), for tests that need C built differently from `make` (C modules alone, harnesses, framework
fixtures, sanitizer builds, shipped sources)."""

from __future__ import annotations

import functools
import os
import shlex
import subprocess
import tempfile
import zipfile
from collections.abc import Iterable
from pathlib import Path

import fmpy

from project_fmus import BY_ID, ROOT, SUNDIALS_INCLUDE, SUNDIALS_LIBS

FRAMEWORK = ROOT / "src" / "fmi"
FMI_HEADERS = Path(os.path.dirname(fmpy.__file__)) / "c-code"


@functools.cache
def make_flags(var: str = "CFLAGS_C") -> tuple[str, ...]:
    """A flag variable of mk/cflags.mk as make expands it (the file the Makefile includes)."""
    env = {k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MFLAGS", "MAKELEVEL")}
    res = subprocess.run(["make", "-s", "--no-print-directory", "-f", str(ROOT / "mk" / "cflags.mk"), f"print-{var}"],
                         capture_output=True, text=True, env=env, cwd=ROOT)
    if res.returncode != 0 or not res.stdout.strip():
        raise RuntimeError(f"cannot read {var} from mk/cflags.mk: {res.stderr.strip()}")
    return tuple(shlex.split(res.stdout))


PROGRAM_CFLAGS = list(make_flags())  # executables
CFLAGS = [*PROGRAM_CFLAGS, "-fPIC"]  # shared libraries and their objects


def compile_c(sources: Iterable[Path | str], out: Path, *, kind: str = "program", include: Iterable[Path] = (),
              libs: Iterable[str] = (), flags: Iterable[str] = (), hidden: bool = False, fmi: bool = False,
              compiler: str = "gcc", timeout: float = 300) -> Path:
    """Compiles `sources` into `out` (kind: "program", "shared" or "object") with the project's flags, then
    `flags` (later flags win, e.g. -O1 for sanitizers); hidden: -fvisibility=hidden; fmi: the FMI headers
    on the include path. Raises RuntimeError with the compiler's messages when it prints anything."""
    mode = {"program": [], "shared": ["-fPIC", "-shared"], "object": ["-fPIC", "-c"]}[kind]
    cmd = [compiler, *PROGRAM_CFLAGS, *flags, *mode, *(["-fvisibility=hidden"] if hidden else []),
           *(f"-I{p}" for p in include), *([f"-I{FMI_HEADERS}"] if fmi else []), "-o", str(out),
           *map(str, sources), *libs, *([] if kind == "object" else ["-lm"])]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    if res.returncode != 0 or res.stderr.strip():
        raise RuntimeError(f"compiling {out.name} failed:\n{shlex.join(cmd)}\n{res.stderr}")
    return out


def expand_names(header: Path, row: str, expansion: str) -> list[str]:
    """The strings an X-macro list yields, as the preprocessor expands it: `row` defines the row macro to
    print one (e.g. '#define ROW(name, ...) puts(name);'), `expansion` invokes the list with it
    (e.g. 'ABS_PARAM_LIST(ROW, ROW, ROW)'). No parsing of C here."""
    with tempfile.TemporaryDirectory() as d:
        prog = Path(d) / "names.c"
        prog.write_text(f'#include <stdio.h>\n#include "{header.name}"\n{row}\n'
                        f"int main(void)\n{{\n    {expansion}\n    return 0;\n}}\n")
        exe = compile_c([prog], Path(d) / "names", include=[header.parent])
        return subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split()


def framework_sources() -> list[Path]:
    return sorted(FRAMEWORK.glob("*.c"))


def compile_shared(sources: list[Path], out: Path, include: list[Path], libs: list[str] = (),
                   extra_flags: list[str] = ()) -> Path:
    """An FMU binary: hidden visibility, only fmi2* exported, the FMI headers included."""
    return compile_c(sources, out, kind="shared", include=include, libs=[*libs, "-Wl,--exclude-libs,ALL"],
                     flags=extra_flags, hidden=True, fmi=True)


def compile_plant_program(main: Path, out: Path, plant_sources: list[str] | None = None,
                          flags: list[str] = ()) -> Path:
    """A C program (a test or benchmark harness) linked with plant sources (default: all of them and the
    framework) and SUNDIALS as the FMU is; RuntimeError with gcc's messages if it does not compile."""
    src = ROOT / "src" / "plant_c"
    sources = ([*framework_sources(), *sorted(src.glob("*.c"))] if plant_sources is None
               else [src / f for f in plant_sources])
    return compile_c([main, *sources], out, include=[SUNDIALS_INCLUDE, FRAMEWORK, src], libs=SUNDIALS_LIBS,
                     flags=flags, fmi=True)


def compile_model_variant(identifier: str, out: Path, extra_flags: list[str]) -> Path:
    """The binary of one project FMU built with other flags (sanitizers, profiling)."""
    f = BY_ID[identifier]
    return compile_shared(framework_sources() + sorted(f.src.glob("*.c")), out, [FRAMEWORK, f.src, *f.include],
                          list(f.libs), extra_flags)


def build_fmu(identifier: str, model_sources: list[Path], workdir: Path, include: list[Path] = ()) -> Path:
    """Builds <workdir>/<identifier>.fmu from the framework plus `model_sources`."""
    inc = [FRAMEWORK, *include]
    sources = framework_sources() + list(model_sources)
    tree = workdir / "tree"
    (tree / "binaries" / "linux64").mkdir(parents=True, exist_ok=True)
    compile_shared(sources, tree / "binaries" / "linux64" / f"{identifier}.so", inc)
    gen = compile_c([FRAMEWORK / "tools" / "gen_md.c", *sources], workdir / "gen_md", include=inc, fmi=True)
    subprocess.run([str(gen), str(tree / "modelDescription.xml")], check=True)
    fmu = workdir / f"{identifier}.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        for p in sorted(tree.rglob("*")):
            if p.is_file():
                z.write(p, p.relative_to(tree).as_posix())
    return fmu
