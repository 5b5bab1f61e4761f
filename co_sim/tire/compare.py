"""`python -m co_sim tire compare RUNFILES --out DIR`: the thesis's comparison. Fits MF 6.1, Burckhardt
and the NN to the same runs, then runs the default ABS stop (scenarios/default.toml) and a friction
jump (scenarios/jump_high_low.toml: dry to snow mid-stop) with each in the plant, and measures the
plant alone (the default stop's commands replayed through raw fmi2SetReal/fmi2DoStep calls)."""

from __future__ import annotations

import ctypes
import time
from pathlib import Path

import numpy as np

from ..results import atomic_write_text

ROOT = Path(__file__).resolve().parents[2]
DEFAULT = ROOT / "scenarios" / "default.toml"
JUMP = ROOT / "scenarios" / "jump_high_low.toml"
PLANT_INPUTS = ("p_master", "steer", "u_valve_fl", "u_valve_fr", "u_valve_rl", "u_valve_rr")


def overrides_for(model: str, path: Path | None) -> dict:
    """Scenario overrides that put a tyre model (and its file) into the plant."""
    p = str(Path(path).resolve()) if path else None  # scenario paths are relative to the scenario file
    if model == "mf61":
        return {"road.tire_model": "mf", **({"parameters.plant.tire_file": p} if p else {})}
    if model == "burckhardt":
        return {"road.tire_model": "burckhardt", "parameters.plant.burckhardt_file": p}
    return {"road.tire_model": "nn", "parameters.plant.nn_file": p}


def _run(scenario: Path, ov: dict):
    from ..master import run
    from ..scenario import load_scenario

    return run(load_scenario(scenario, overrides=ov))


def plant_step_cost(ov: dict, reps: int = 3) -> tuple[float, dict]:
    """(CPU seconds per 1 ms step of the plant alone, KPIs): the default ABS stop with this tyre is
    run in the closed loop once, then its plant inputs are replayed to a fresh plant instance."""
    from fmpy import extract, read_model_description

    from ..master import run
    from ..scenario import load_scenario
    from ..slave import FMU2NamedSlave

    scn = load_scenario(DEFAULT, overrides=ov)
    res = run(scn)
    d = res.data
    u = np.column_stack([np.asarray(d[f"plant.{n}"], dtype=float) for n in PLANT_INPUTS])
    t = np.asarray(d["time"], dtype=float)
    h = float(np.median(np.diff(t)))
    fmu_path = str(ROOT / "fmus" / "VehiclePlant.fmu")
    md = read_model_description(fmu_path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzip = extract(fmu_path)
    best = np.inf
    try:
        for _ in range(reps):
            f = FMU2NamedSlave(unzip, md, "bench")
            f.instantiate()
            f.setupExperiment(startTime=0.0)
            f.enterInitializationMode()
            f.set_values(scn.parameters["plant"])  # the scenario's parameters
            f.exitInitializationMode()
            n = len(PLANT_INPUTS)
            vra = (ctypes.c_uint * n)(*[vr[p] for p in PLANT_INPUTS])
            buf = (ctypes.c_double * n)()
            set_real, do_step, c = f.fmi2SetReal, f.fmi2DoStep, f.component
            t0 = time.process_time()
            for k in range(len(t) - 1):
                for j in range(n):
                    buf[j] = u[k, j]
                set_real(c, vra, n, buf)
                if do_step(c, t[k], h, 1) > 1:
                    raise RuntimeError(f"plant step failed at t = {t[k]:.3f} s")
            best = min(best, (time.process_time() - t0) / max(len(t) - 1, 1))
            f.terminate()
            f.freeInstance()
    finally:
        import shutil

        shutil.rmtree(unzip, ignore_errors=True)
    return best, res.kpis


def compare(runs: list[str], out: Path, reference: str | None = None, axes: str = "sae") -> str:
    from .cli import default_fnomin, fit_model, header_of, write_model
    from .dataset import build
    from .report import load_errors

    data = build(runs, axes=axes)
    data.check(need_lat=True)
    fnomin = default_fnomin(data.loads)
    fitted = {}
    for model in ("mf61", "burckhardt", "nn"):  # fit all before writing or simulating any
        obj, fx, fy = fit_model(data, model, fnomin)
        rows = load_errors(data, fx, fy, braking_only=model == "burckhardt")
        err = max(r.rel_rms for r in rows if r.direction == "long")
        fitted[model] = (obj, err)
    files: dict[str, Path | None] = {}
    for model, (obj, _) in fitted.items():
        p = out / f"fit_{model}.{'tir' if model == 'mf61' else 'toml'}"
        write_model(p, model, obj, header_of(data, model, fnomin))
        files[model] = p
    table = []
    cases = [(m, files[m], fitted[m][1]) for m in fitted]
    if reference:
        cases.insert(0, ("reference .tir", Path(reference), float("nan")))
    for label, path, err in cases:
        model = "mf61" if label == "reference .tir" else label
        ov = overrides_for(model, path)
        cost, k = plant_step_cost(ov)
        jump = _run(JUMP, ov).kpis
        table.append((label, err, k["stopping_distance_m"], k["adhesion_utilisation"], jump["stopping_distance_m"],
                      jump["adhesion_utilisation"], cost * 1e6))
    ref_cost = next((r[6] for r in table if r[0] == "mf61"), table[0][6])
    lines = ["| model | fit error (long. RMS / range, worst load) | default stop [m] | adhesion | "
             "dry->snow jump [m] | adhesion (jump) | plant alone [us/step] | speed vs MF fit |",
             "|---|---|---|---|---|---|---|---|"]
    for label, err, dd, ad, dj, aj, us in table:
        e = "-" if not np.isfinite(err) else f"{100 * err:.2f} %"
        lines.append(f"| {label} | {e} | {dd:.2f} | {ad:.3f} | {dj:.2f} | {aj:.3f} | {us:.1f} | "
                     f"{ref_cost / us:.2f}x |")
    text = "\n".join(lines) + "\n"
    atomic_write_text(out / "compare.md", f"# Tyre models compared on {', '.join(Path(r).name for r in runs)}\n\n"
                                          + text)
    return text + f"\nwrote {', '.join(str(p) for p in files.values())}, {out / 'compare.md'}"
