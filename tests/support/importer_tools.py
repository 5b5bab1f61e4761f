"""`make importers`: two FMI tools nobody here wrote run every FMU.

- the Modelica Association's `fmusim` (Reference-FMUs) runs each FMU's reference experiment (the FMU's own
  extra/org.fmi-standard.fmi-ls-ref: options, input CSV, SSV start values) and must reproduce the reference
  result: within fmpy's band with no outlier, and at the reference times to 1e-6 of each signal's range
  (1e-3 for an FMU with a solver inside, the plant: its own input interpolation moves CVODE's steps);
- the FMU Compliance Checker (FMIL 2.0.3) checks each FMU and simulates it with the same inputs, step and
  stop time; it must report 0 warnings and 0 errors and reach the stop time, and where the experiment sets
  no start value the checker cannot set (it takes none) its result must match the reference as well (the
  plant's only within fmpy's band: the checker does not pass the experiment's tolerance).

Usage: python tests/support/importer_tools.py --fmusim PATH --fmucheck PATH [--fmus fmus] [--work DIR]
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
from fmpy import read_model_description
from fmpy.util import read_csv, read_ref_opt_file, validate_result

from ls_ref import extract_reference, reference_parameters
from project_fmus import IDENTIFIERS, ROOT

SUMMARY = re.compile(r"(\d+)\s+Warning\(s\)\s+(\d+)\s+Error\(s\)")


def checker_summary(text: str) -> tuple[int, int] | None:
    """(warnings, errors) from the Compliance Checker's closing report, None if it has none."""
    m = SUMMARY.search(text)
    return (int(m.group(1)), int(m.group(2))) if m else None


def has_solver(fmu: Path) -> bool:
    """An FMU that declares a default tolerance integrates inside (the plant's CVODE)."""
    exp = read_model_description(str(fmu)).defaultExperiment
    return exp is not None and bool(exp.tolerance)


def _value_text(value: object) -> str:
    return ("true" if value else "false") if isinstance(value, bool) else str(value)


def compare(res: np.ndarray, ref: np.ndarray, rel: float | None = 1e-6) -> list[str]:
    """Problems of a result against the reference (empty: it reproduces it); rel None: fmpy's band only."""
    problems = []
    missing = [n for n in ref.dtype.names[1:] if n not in res.dtype.names]
    if missing:
        return [f"result lacks {missing}"]
    if abs(res["time"][-1] - ref["time"][-1]) > 1e-9:
        problems.append(f"ends at t = {res['time'][-1]}, the reference at {ref['time'][-1]}")
    at_ref = np.clip(np.searchsorted(res["time"], ref["time"] - 1e-9), 0, len(res) - 1)
    sub = res[list(ref.dtype.names)][at_ref]
    if validate_result(sub, ref) != 0.0:
        problems.append("leaves fmpy's band around the reference")
    for n in ref.dtype.names[1:] if rel is not None else ():
        y = np.interp(ref["time"], res["time"], res[n].astype(float))
        # a signal constant over the run (a driver at full torque) has no range: measure it against a
        # millionth of its size, so that rounding (1 ulp of 238 N.m is 2.8e-14) is no deviation
        span = max(float(np.ptp(ref[n])), 1e-6 * max(1.0, float(np.max(np.abs(ref[n])))), 1e-300)
        dev = float(np.max(np.abs(y - ref[n]))) / span
        if dev > rel:
            problems.append(f"{n} deviates by {dev:.3g} of its range")
    return problems


def run_fmusim(fmusim: Path, fmu: Path, model: str, work: Path) -> list[str]:
    files = extract_reference(fmu, model, work)
    opt = read_ref_opt_file(str(files["_ref.opt"]))
    ref = read_csv(str(files["_ref.csv"]))
    out = work / f"{model}_fmusim.csv"
    cmd = [str(fmusim), "--interface-type", "cs", "--start-time", repr(opt["StartTime"]),
           "--stop-time", repr(opt["StopTime"]), "--output-interval", repr(opt["StepSize"]),
           "--tolerance", repr(opt["RelTol"]), "--output-file", str(out)]
    for name, value in reference_parameters(fmu, model).items():
        cmd += ["--start-value", name, _value_text(value)]
    for n in ref.dtype.names[1:]:
        cmd += ["--output-variable", n]
    if "_in.csv" in files:
        cmd += ["--input-file", str(files["_in.csv"])]
    p = subprocess.run(cmd + [str(fmu)], capture_output=True, text=True, cwd=work)
    if p.returncode != 0 or not out.is_file():
        return [f"fmusim exit {p.returncode}: {(p.stdout + p.stderr).strip()[-500:]}"]
    noise = (p.stdout + p.stderr).strip()
    rel = 1e-3 if has_solver(fmu) else 1e-6
    return compare(read_csv(str(out)), ref, rel) + ([f"fmusim printed: {noise[-300:]}"] if noise else [])


def run_checker(fmucheck: Path, fmu: Path, model: str, work: Path) -> list[str]:
    files = extract_reference(fmu, model, work)
    opt = read_ref_opt_file(str(files["_ref.opt"]))
    ref = read_csv(str(files["_ref.csv"]))
    out = work / f"{model}_fmucheck.csv"
    cmd = [str(fmucheck), "-h", repr(opt["StepSize"]), "-s", repr(opt["StopTime"]), "-n", "0", "-o", str(out),
           "-t", str(work)]
    if "_in.csv" in files:
        cmd += ["-i", str(files["_in.csv"])]
    p = subprocess.run(cmd + [str(fmu)], capture_output=True, text=True, cwd=work)
    text = p.stdout + p.stderr
    summary = checker_summary(text)
    if p.returncode != 0 or summary != (0, 0):
        tail = "\n".join(line for line in text.splitlines() if "[WARNING]" in line or "[ERROR]" in line)[-800:]
        tail = tail or text.strip()[-800:]
        return [f"Compliance Checker exit {p.returncode}, (warnings, errors) = {summary}: {tail}"]
    res = read_csv(str(out))
    if abs(res["time"][-1] - opt["StopTime"]) > 1e-9:
        return [f"Compliance Checker stopped at t = {res['time'][-1]}, not {opt['StopTime']}"]
    md = read_model_description(str(fmu))
    start = {v.name: v.start for v in md.modelVariables}
    ssv = reference_parameters(fmu, model)
    if all(_value_text(v) == str(start.get(k)) or str(v) == str(start.get(k)) for k, v in ssv.items()):
        return compare(res, ref, None if has_solver(fmu) else 1e-6)
    return []


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fmusim", type=Path, required=True)
    ap.add_argument("--fmucheck", type=Path, required=True)
    ap.add_argument("--fmus", type=Path, default=ROOT / "fmus")
    ap.add_argument("--work", type=Path, default=ROOT / "build" / "importers" / "runs")
    a = ap.parse_args(argv)
    exes = {"fmusim": a.fmusim.resolve(), "Compliance Checker": a.fmucheck.resolve()}  # the tools run in --work
    for tool, exe in exes.items():
        if not exe.is_file():
            print(f"importers: {tool} not found at {exe} (make importers builds it)")
            return 1
    failed = 0
    for model in IDENTIFIERS:
        fmu = (a.fmus / f"{model}.fmu").resolve()
        if not fmu.is_file():
            print(f"{model}: {fmu} not built, skipped")
            continue
        for tool, fn in (("fmusim", run_fmusim), ("Compliance Checker", run_checker)):
            exe = exes[tool]
            work = a.work.resolve() / f"{model}-{tool.split()[0].lower()}"
            work.mkdir(parents=True, exist_ok=True)
            problems = fn(exe, fmu, model, work)
            failed += bool(problems)
            print(f"{model:<14} {tool:<19} " + ("ok" if not problems else "FAILED: " + "; ".join(problems)))
    print(f"importers: {'all passed' if not failed else f'{failed} failed'}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
