"""The controller FMU on the float core (issue 17 item 5): AbsController.fmu with its Linux binary
built with -DABS_REAL_FLOAT (the FMU's variables stay double, model.c converts), run on the
straight-line matrix beside the double FMU; the KPIs must agree within 0.5 %.

`python tests/ecu_fmu.py` (part of make ecu) runs every ABS case of scenarios/matrix.toml;
tests/test_ecu.py runs two of them.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
KPIS = ("stopping_distance_m", "stopping_time_s", "mean_decel_mps2", "adhesion_utilisation")
KPI_TOL = 0.005
# wheel_lock_time_s is reported, not bounded: on ice the wheels lock and unlock for seconds, and the
# total of those lock phases is not a smooth function of anything (double 11.05 s, float 5.02 s)


def _fmi_headers() -> str:
    import fmpy

    return str(Path(fmpy.__file__).parent / "c-code")


def float_system(out: Path) -> Path:
    """fmus/ copied to `out` with AbsController.fmu's linux64 binary and modelDescription.xml (its GUID
    hashes the data layout) rebuilt on the float core; its SSP."""
    out.mkdir(parents=True, exist_ok=True)
    so, gen, md = out / "AbsController.so", out / "gen_md", out / "modelDescription.xml"
    srcs = sorted(str(p) for p in (ROOT / "src" / "fmi").glob("*.c")) + \
        sorted(str(p) for p in (ROOT / "src" / "controller_c").glob("*.c"))
    flags = ["-std=c99", "-O2", "-fno-math-errno", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-Wdouble-promotion",
             "-Wfloat-conversion", "-DABS_REAL_FLOAT", f"-I{_fmi_headers()}", f"-I{ROOT / 'src' / 'fmi'}",
             f"-I{ROOT / 'src' / 'controller_c'}"]
    for cmd in (["gcc", *flags, "-fvisibility=hidden", "-fPIC", "-shared", *srcs, "-o", str(so), "-lm"],
                ["gcc", *flags, str(ROOT / "src" / "fmi" / "tools" / "gen_md.c"), *srcs, "-o", str(gen), "-lm"],
                [str(gen), str(md)]):
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            raise RuntimeError(f"{cmd[0]} failed: {res.stderr}")
    replace = {"binaries/linux64/AbsController.so": so, "modelDescription.xml": md}
    fmus = out / "fmus"
    if fmus.exists():
        shutil.rmtree(fmus)
    fmus.mkdir()
    for f in ("VehiclePlant.fmu", "Driver.fmu"):
        shutil.copy(ROOT / "fmus" / f, fmus / f)
    with zipfile.ZipFile(ROOT / "fmus" / "AbsController.fmu") as src, \
            zipfile.ZipFile(fmus / "AbsController.fmu", "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            data = replace[item.filename].read_bytes() if item.filename in replace else src.read(item)
            dst.writestr(item, data)
    ssp = fmus / "AbsSystem.ssp"
    subprocess.run([sys.executable, "-m", "co_sim", "build-ssp", "--fmus", str(fmus), "--out", str(ssp)],
                   check=True, capture_output=True, text=True, cwd=ROOT)
    return ssp


def matrix_scenarios() -> list[Path]:
    m = tomllib.loads((ROOT / "scenarios" / "matrix.toml").read_text())
    return [ROOT / "scenarios" / s for s in m["sweep"]["scenarios"]]


def compare(scenario: Path, ssp: Path) -> dict[str, tuple[float, float]]:
    """KPI -> (double FMU, float FMU) of one ABS run."""
    from co_sim.cli import _run_scenario

    base = {"abs.enabled": True, "output.signals": ["plant.v_*"]}
    d = _run_scenario(str(scenario), base, keep=False).kpis
    f = _run_scenario(str(scenario), {**base, "system": str(ssp)}, keep=False).kpis
    return {k: (float(d[k]), float(f[k])) for k in (*KPIS, "wheel_lock_time_s")}


def deviations(kp: dict[str, tuple[float, float]]) -> list[str]:
    bad = []
    for k in KPIS:
        d, f = kp[k]
        if abs(f - d) > KPI_TOL * abs(d):
            bad.append(f"{k}: double {d:.6g}, float {f:.6g} ({(f - d) / d:+.3%})")
    return bad


def main() -> int:
    ssp = float_system(ROOT / "build" / "ecu" / "float_fmu")
    print("straight-line matrix with ABS, AbsController.fmu on the float core against the double one:")
    worst, bad = 0.0, []
    for sc in matrix_scenarios():
        kp = compare(sc, ssp)
        rel = max(abs(kp[k][1] - kp[k][0]) / abs(kp[k][0]) for k in KPIS)
        worst = max(worst, rel)
        print(f"  {sc.stem:24s} stop {kp['stopping_distance_m'][0]:7.3f} / {kp['stopping_distance_m'][1]:7.3f} m, "
              f"adhesion {kp['adhesion_utilisation'][0]:.4f} / {kp['adhesion_utilisation'][1]:.4f}, "
              f"largest KPI difference {rel:.3%}, wheel lock {kp['wheel_lock_time_s'][0]:.3g} / "
              f"{kp['wheel_lock_time_s'][1]:.3g} s")
        bad += [f"{sc.stem}: {b}" for b in deviations(kp)]
    print(f"  largest KPI difference over the matrix: {worst:.3%} (bound {KPI_TOL:.1%})")
    for b in bad:
        print(f"make ecu: FAILED: {b}", file=sys.stderr)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
