"""win64 binaries of every FMU: packaged next to linux64, a PE32+ DLL that
exports exactly the fmi2* API of the Linux binary and imports only Windows
system DLLs; run under wine64, a scenario gives the same numbers as the
linux64 binary driven by the same harness (tests/c/win_harness.c).

Band: Reals agree to 1e-9 relative to each signal's largest magnitude over
the run (MinGW's libm differs from glibc in the last bit of some functions,
which CVODE and the filters carry along); Integers and Booleans exactly.
Measured on the project FMUs: worst 7e-13 (plant, CVODE), <= 5e-16 for the
controller and driver.
Tests that need wine skip with the reason when wine64 is missing (`make`
installs it with the other system packages)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import quote

import pytest
from fmpy import read_model_description

from fmu_build import ROOT, build_fmu, compile_c
from project_fmus import FMUS as PROJECT_FMUS

FMUS = [f.path for f in PROJECT_FMUS]
MINGW = "x86_64-w64-mingw32-gcc"
OBJDUMP = "x86_64-w64-mingw32-objdump"
SYSTEM_DLLS = re.compile(r"^(kernel32|msvcrt|ucrtbase|api-ms-win-[a-z0-9-]+)\.dll$", re.IGNORECASE)
REL_BAND = 1e-9
WINE_TIMEOUT = 300  # s; a fresh prefix takes 5-30 s on first start
HARNESS = ROOT / "tests" / "c" / "win_harness.c"

needs_mingw = pytest.mark.skipif(shutil.which(MINGW) is None, reason=f"{MINGW} missing (make installs mingw-w64)")


@pytest.fixture(params=FMUS, ids=lambda p: p.stem)
def fmu(request: pytest.FixtureRequest) -> Path:
    return request.param


# ---- static checks of the DLL -------------------------------------------------

def unpack(fmu: Path, dest: Path) -> Path:
    with zipfile.ZipFile(fmu) as z:
        z.extractall(dest)
    return dest


def objdump(path: Path, flag: str) -> str:
    return subprocess.run([OBJDUMP, flag, str(path)], capture_output=True, text=True, check=True).stdout


def dll_exports(dll: Path) -> list[str]:
    text = objdump(dll, "-p")
    m = re.search(r"\[Ordinal/Name Pointer\] Table\n((?:\t\[ *\d+\] \S+\n)+)", text)
    return re.findall(r"\] (\S+)", m.group(1)) if m else []


def dll_imports(dll: Path) -> list[str]:
    return re.findall(r"DLL Name: (\S+)", objdump(dll, "-p"))


def so_exports(so: Path) -> list[str]:
    out = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True, text=True, check=True).stdout
    return [line.split()[-1] for line in out.splitlines() if line.strip()]


def test_zip_has_win64_and_linux64_binaries(fmu: Path) -> None:
    names = zipfile.ZipFile(fmu).namelist()
    assert f"binaries/win64/{fmu.stem}.dll" in names
    assert f"binaries/linux64/{fmu.stem}.so" in names


@needs_mingw
def test_dll_is_x86_64_pe(fmu: Path, tmp_path: Path) -> None:
    dll = unpack(fmu, tmp_path) / "binaries" / "win64" / f"{fmu.stem}.dll"
    assert "architecture: i386:x86-64" in objdump(dll, "-f")
    header = objdump(dll, "-p")
    assert "file format pei-x86-64" in header and "(PE32+)" in header
    characteristics = header.split("Characteristics", 1)[1].split("\n\n", 1)[0]
    assert re.search(r"^\tDLL$", characteristics, re.MULTILINE), "image is not flagged as a DLL"


@needs_mingw
def test_dll_exports_exactly_the_fmi2_api_of_the_linux_binary(fmu: Path, tmp_path: Path) -> None:
    tree = unpack(fmu, tmp_path)
    exports = dll_exports(tree / "binaries" / "win64" / f"{fmu.stem}.dll")
    assert exports and all(e.startswith("fmi2") for e in exports), exports
    assert sorted(exports) == sorted(so_exports(tree / "binaries" / "linux64" / f"{fmu.stem}.so"))
    for required in ("fmi2Instantiate", "fmi2DoStep", "fmi2SerializeFMUstate", "fmi2GetRealStatus"):
        assert required in exports


@needs_mingw
def test_dll_imports_only_windows_system_dlls(fmu: Path, tmp_path: Path) -> None:
    imports = dll_imports(unpack(fmu, tmp_path) / "binaries" / "win64" / f"{fmu.stem}.dll")
    assert "KERNEL32.dll" in imports
    assert [d for d in imports if not SYSTEM_DLLS.match(d)] == []


# ---- wine ----------------------------------------------------------------------

def find_wine() -> str | None:
    return shutil.which("wine") or shutil.which("wine64") or (
        "/usr/lib/wine/wine64" if os.access("/usr/lib/wine/wine64", os.X_OK) else None)


@dataclass
class Wine:
    exe: str
    env: dict[str, str]

    def run(self, args: list[str], stdin: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([self.exe, *args], input=stdin, capture_output=True, text=True, env=self.env,
                              timeout=WINE_TIMEOUT)


@pytest.fixture(scope="module")
def wine(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Wine]:
    if shutil.which(MINGW) is None:
        pytest.skip(f"{MINGW} missing (make installs mingw-w64)")
    exe = find_wine()
    if exe is None:  # make installs wine64 (APT_PACKAGES); a test never reaches the network
        pytest.skip("wine64 is not installed (run make, or sudo apt-get install wine64)")
    prefix = tmp_path_factory.mktemp("wineprefix")
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    env.update(WINEPREFIX=str(prefix), WINEDEBUG="-all", WINEARCH="win64", WINEDLLOVERRIDES="mscoree,mshtml=")
    server_exe = shutil.which("wineserver")
    # One persistent server for the prefix: each wine start then takes ~0.5 s instead of ~2.5 s.
    server = subprocess.Popen([server_exe, "-f", "-p"], env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL) if server_exe else None
    try:
        # The prefix's background services outlive wineboot: they get a file, not our pipes.
        log = prefix / "wineboot.log"
        with log.open("w") as f:
            boot = subprocess.run([exe, "wineboot", "--init"], stdout=f, stderr=f, env=env, timeout=WINE_TIMEOUT)
        if boot.returncode != 0:
            pytest.skip(f"wine cannot start a prefix: {log.read_text()[-300:]}")
        yield Wine(exe, env)
    finally:
        if server:
            subprocess.run([server_exe, "-k"], env=env, capture_output=True, timeout=60)
            try:
                server.wait(timeout=30)
            except subprocess.TimeoutExpired:
                server.kill()


@dataclass
class Harness:
    win: Path
    linux: Path


@pytest.fixture(scope="module")
def harness(tmp_path_factory: pytest.TempPathFactory, wine: Wine) -> Harness:
    d = tmp_path_factory.mktemp("harness")
    win, linux = d / "win_harness.exe", d / "win_harness"
    # mingw's C99 stdio on the Windows side so %.17g and hex-float parsing match glibc.
    compile_c([HARNESS], win, flags=["-D__USE_MINGW_ANSI_STDIO=1", "-static"], fmi=True, compiler=MINGW)
    compile_c([HARNESS], linux, libs=["-ldl"], fmi=True)
    return Harness(win, linux)


def win_path(p: Path) -> str:
    return "Z:" + str(p.resolve()).replace("/", "\\")


def file_uri(p: Path, windows: bool) -> str:
    """fmuResourceLocation as an importer on that platform writes it (RFC 3986 percent-encoding)."""
    path = str(p.resolve())
    return "file:///Z:" + quote(path) if windows else "file://" + quote(path)


@dataclass
class Run:
    rows: list[list[float]] = field(default_factory=list)
    statuses: list[str] = field(default_factory=list)
    end: int = -1


def parse(stdout: str) -> Run:
    run = Run()
    for line in stdout.splitlines():
        words = line.split()
        if not words:
            continue
        if words[0] == "row":
            run.rows.append([float(w) for w in words[1:]])
        elif words[0] == "status":
            run.statuses.append(" ".join(words[1:]))
        elif words[0] == "end":
            run.end = int(words[1])
    return run


def run_both(harness: Harness, wine: Wine, tree: Path, model: str, guid: str, scenario: str) -> tuple[Run, Run]:
    so = tree / "binaries" / "linux64" / f"{model}.so"
    dll = tree / "binaries" / "win64" / f"{model}.dll"
    lin = subprocess.run([str(harness.linux), str(so), file_uri(tree / "resources", False), guid], input=scenario,
                         capture_output=True, text=True, timeout=300)
    assert lin.returncode == 0, lin.stderr
    win = wine.run([str(harness.win), win_path(dll), file_uri(tree / "resources", True), guid], scenario)
    assert win.returncode == 0, f"under wine: {win.stderr[-2000:]}"
    return parse(lin.stdout), parse(win.stdout)


def assert_same(lin: Run, win: Run, kinds: list[str], names: list[str]) -> float:
    """Reals within REL_BAND of each signal's scale, the rest exact; returns the worst relative deviation."""
    assert win.end == lin.end and win.statuses == lin.statuses
    assert len(win.rows) == len(lin.rows) > 1
    worst = 0.0
    cols = list(zip(*lin.rows, strict=True))
    for j, kind in enumerate(["r", *kinds]):
        scale = max(abs(v) for v in cols[j]) or 1.0
        for k, (a, b) in enumerate(zip(cols[j], (r[j] for r in win.rows), strict=True)):
            what = f"{(['time', *names])[j]} at row {k}: linux64 {a!r}, win64 {b!r}"
            if kind == "r":
                dev = abs(a - b) / scale
                worst = max(worst, dev)
                assert dev <= REL_BAND, what
            else:
                assert a == b, what
    return worst


# ---- scenarios: value references looked up by name in modelDescription.xml ----

@dataclass
class Scenario:
    h: float
    n: int
    every: int
    params: dict[str, float] = field(default_factory=dict)
    inputs: list[dict[str, float]] = field(default_factory=list)  # one dict per step (may be empty)
    outputs: list[str] = field(default_factory=list)

    def text(self, vrs: dict[str, tuple[int, str]]) -> tuple[str, list[str]]:
        lines = [f"h {self.h.hex()}", f"n {self.n}", f"every {self.every}"]
        key = {"Real": "p", "Integer": "i", "Boolean": "b"}
        for name, value in self.params.items():
            vr, typ = vrs[name]
            lines.append(f"{key[typ]} {vr} {float(value).hex()}")
        last: dict[str, float] = {}
        for step, values in enumerate(self.inputs):
            changed = {name: v for name, v in values.items() if last.get(name) != v}
            lines += [f"u {step} {vrs[name][0]} {float(v).hex()}" for name, v in changed.items()]
            last.update(changed)
        okey = {"Real": ("o", "r"), "Integer": ("oi", "i"), "Boolean": ("ob", "b")}
        kinds = []
        for name in self.outputs:
            vr, typ = vrs[name]
            lines.append(f"{okey[typ][0]} {vr}")
            kinds.append(okey[typ][1])
        return "\n".join(lines) + "\n", kinds


def plant_scenario() -> Scenario:
    # 20 m/s, 30 bar master pressure held for 0.5 s, 1 ms steps.
    return Scenario(1e-3, 500, 10, {"v0": 20.0}, [{"p_master": 30e5}],
                    ["v_x", "a_x", "x", "omega_fl", "omega_rl", "p_fl", "slip_fl", "Fx_fl", "Fz_fl", "n_steps",
                     "locked_fl"])


def controller_scenario() -> Scenario:
    # Open loop: 1 s rolling at 20 m/s (the speed estimate settles), then 80 bar: the car slows at
    # 8 m/s2 while the front-left wheel runs into 30 % slip within 0.2 s, the others at 3 %.
    r, inputs = 0.229, []
    for k in range(1500):
        t = k * 1e-3
        if t < 1.0:
            inputs.append({"omega_fl": 20.0 / r, "omega_fr": 20.0 / r, "omega_rl": 20.0 / r, "omega_rr": 20.0 / r,
                           "a_x": 0.0, "p_master": 0.0, "p_fl": 0.0, "p_fr": 0.0, "p_rl": 0.0, "p_rr": 0.0})
            continue
        v = 20.0 - 8.0 * (t - 1.0)
        slip_fl = min(0.3, 1.5 * (t - 1.0))
        inputs.append({"omega_fl": v * (1 - slip_fl) / r, "omega_fr": v * 0.97 / r, "omega_rl": v * 0.97 / r,
                       "omega_rr": v * 0.97 / r, "a_x": -8.0, "p_master": 80e5, "p_fl": 80e5, "p_fr": 80e5,
                       "p_rl": 80e5, "p_rr": 80e5})
    return Scenario(1e-3, 1500, 10, {"r_wheel": r}, inputs,
                    ["u_valve_fl", "u_valve_fr", "v_ref", "slip_est_fl", "p_ref_fl", "a_wheel_fl", "abs_active_fl",
                     "abs_active_fr"])


def driver_scenario() -> Scenario:
    # Lap mode on the FSG track from resources/, fed a car creeping along the start line at 10 m/s.
    inputs = [{"x": 10.0 * k * 1e-3, "s": 10.0 * k * 1e-3, "v_x": 10.0} for k in range(300)]
    return Scenario(1e-3, 300, 5, {"mode": 2}, inputs,
                    ["p_master", "steer", "T_drive_rl", "s_track", "lateral_error", "v_target", "track_length",
                     "v_profile_min", "v_profile_max", "lap_count"])


SCENARIOS = {"VehiclePlant": plant_scenario, "AbsController": controller_scenario, "Driver": driver_scenario}


def model_vrs(md_path: Path) -> tuple[str, dict[str, tuple[int, str]]]:
    md = read_model_description(str(md_path))
    return md.guid, {v.name: (v.valueReference, v.type) for v in md.modelVariables}


def test_scenario_under_wine_matches_linux64(fmu: Path, tmp_path: Path, wine: Wine, harness: Harness) -> None:
    tree = unpack(fmu, tmp_path / "fmu")
    guid, vrs = model_vrs(tree / "modelDescription.xml")
    if fmu.stem in SCENARIOS:
        sc = SCENARIOS[fmu.stem]()
    else:  # an FMU without a scenario here: default start values, every Real output
        sc = Scenario(1e-3, 200, 10, outputs=[n for n, (_, t) in vrs.items() if t == "Real"][:20])
    text, kinds = sc.text(vrs)
    lin, win = run_both(harness, wine, tree, fmu.stem, guid, text)
    assert lin.end == sc.n, f"linux64 run stopped at step {lin.end}: {lin.statuses}"
    worst = assert_same(lin, win, kinds, sc.outputs)
    moving = [name for j, name in enumerate(sc.outputs, start=1) if len({r[j] for r in lin.rows}) > 1]
    assert moving, "no output changed during the scenario: it tests nothing"
    print(f"{fmu.stem}: worst relative deviation win64 vs linux64 {worst:.3g}, changing outputs {moving}")


def test_plant_scenario_is_physical(tmp_path: Path, wine: Wine, harness: Harness) -> None:
    """The compared plant run is a real brake stop: speed falls, distance is the integral of speed."""
    fmu = ROOT / "fmus" / "VehiclePlant.fmu"
    if not fmu.exists():
        pytest.skip("VehiclePlant.fmu not built")
    tree = unpack(fmu, tmp_path)
    guid, vrs = model_vrs(tree / "modelDescription.xml")
    sc = plant_scenario()
    sc.every = 1
    text, _ = sc.text(vrs)
    _, win = run_both(harness, wine, tree, "VehiclePlant", guid, text)
    t, v, x = ([r[j] for r in win.rows] for j in (0, 1, 3))
    assert v[0] == 20.0 and 0 < v[-1] < 19.0
    trapz = sum((t[k + 1] - t[k]) * (v[k + 1] + v[k]) / 2 for k in range(len(t) - 1))
    assert x[-1] == pytest.approx(trapz, rel=1e-4)


# ---- resource-location URIs on Windows (the framework's _WIN32 branch) ---------

@pytest.fixture(scope="module")
def res_fmu(tmp_path_factory: pytest.TempPathFactory, wine: Wine) -> tuple[Path, str, str]:
    """WinRes FMU (tests/c/win_res_model.c) unpacked under a folder whose name needs percent-encoding."""
    work = tmp_path_factory.mktemp("winres")
    build_fmu("WinRes", [ROOT / "tests" / "c" / "win_res_model.c"], work)
    flags = subprocess.run(["make", "-s", "--no-print-directory", "-C", str(ROOT),
                            "--eval=_w64_flags: ; @echo $(CFLAGS_W64) @@ $(LDFLAGS_W64)", "_w64_flags"],
                           capture_output=True, text=True, check=True).stdout.strip()
    cflags, ldflags = (part.split() for part in flags.split("@@"))
    tree = work / "un packed 100%"
    shutil.copytree(work / "tree", tree)
    (tree / "binaries" / "win64").mkdir(parents=True)
    (tree / "resources").mkdir()
    (tree / "resources" / "value.txt").write_text("0.123456789012345678\n")
    src = sorted((ROOT / "src" / "fmi").glob("*.c")) + [ROOT / "tests" / "c" / "win_res_model.c"]
    res = subprocess.run([MINGW, *cflags, "-o", str(tree / "binaries" / "win64" / "WinRes.dll"), *map(str, src),
                          *ldflags, "-lm"], capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 0, res.stderr
    guid, vrs = model_vrs(tree / "modelDescription.xml")
    # 64 steps of 2^-10 s at rate 2.5, printing value, y and path_len at the start and the end.
    scenario, _ = Scenario(2.0**-10, 64, 64, {"rate": 2.5}, [], ["value", "y", "path_len"]).text(vrs)
    return tree, guid, scenario


def test_resource_uri_forms_under_wine(res_fmu: tuple[Path, str, str], wine: Wine, harness: Harness) -> None:
    tree, guid, scenario = res_fmu
    dll = win_path(tree / "binaries" / "win64" / "WinRes.dll")
    res_dir = tree.resolve() / "resources"
    expected_path = "Z:" + str(res_dir) + "/value.txt"  # the framework keeps '/', which Windows accepts
    value = float("0.123456789012345678")
    encoded = file_uri(res_dir, True)
    forms = [encoded, encoded.replace("file:///", "file:/", 1), encoded.replace("file:///", "file://localhost/", 1)]
    for uri in forms:
        out = wine.run([str(harness.win), dll, uri, guid], scenario)
        assert out.returncode == 0, f"{uri}: {out.stderr[-1500:]}"
        run = parse(out.stdout)
        # y = sum of 64 equal terms value * 2.5 * 2^-10, up to the rounding of the running sum.
        assert run.end == 64 and run.rows[-1][1] == value
        assert run.rows[-1][2] == pytest.approx(64 * value * 2.5 / 1024, rel=1e-14)
        assert int(run.rows[-1][3]) == len(expected_path), f"{uri}: resolved path length"
    lin = subprocess.run([str(harness.linux), str(tree / "binaries" / "linux64" / "WinRes.so"),
                          file_uri(res_dir, False), guid], input=scenario, capture_output=True, text=True)
    assert lin.returncode == 0, lin.stderr
    assert parse(lin.stdout).rows[-1][1:3] == run.rows[-1][1:3]


def test_missing_resource_folder_is_an_initialization_error(res_fmu: tuple[Path, str, str], wine: Wine,
                                                            harness: Harness) -> None:
    tree, guid, scenario = res_fmu
    out = wine.run([str(harness.win), win_path(tree / "binaries" / "win64" / "WinRes.dll"),
                    file_uri(tree / "no such folder", True), guid], scenario)
    assert out.returncode == 4
    assert "cannot open 'Z:" in out.stderr and "no such folder/value.txt" in out.stderr
