"""libcosim (libcosimpy) and Ecos (ecospy) run each FMU alone through its own reference experiment (the FMU's
extra/org.fmi-standard.fmi-ls-ref: options, _in.csv, SSV parameters), from a one-component SSP written here,
and reproduce the reference result: within fmpy's band with no outlier, and to 1e-6 of each signal's range
for the FMUs without a solver inside (the plant's CVODE runs at its default tolerance there: neither importer
passes the experiment's). fmpy does the same in tests/fmu/test_fmpy_reference.py; the whole SSP runs in both
importers in tests/system/test_importers.py."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.util import read_csv, read_ref_opt_file

from co_sim.ssp import component_spec, write_ssp
from importer_tools import compare, has_solver
from importers import Stimulus, run_ecos, run_libcosim
from ls_ref import extract_reference, reference_parameters
from project_fmus import IDENTIFIERS, fmu_path

RUNNERS = {"libcosim": run_libcosim, "ecos": run_ecos}


def _experiment(model: str, tmp: Path) -> tuple[Path, Stimulus, np.ndarray, dict[str, str]]:
    fmu = fmu_path(model)
    md = read_model_description(str(fmu))
    files = extract_reference(fmu, model, tmp)
    opt = read_ref_opt_file(str(files["_ref.opt"]))
    ref = read_csv(str(files["_ref.csv"]))
    inputs, initial = {}, {}
    if "_in.csv" in files:
        sig = read_csv(str(files["_in.csv"]))
        var = {v.name: v for v in md.modelVariables}
        for n in sig.dtype.names[1:]:
            # the cross-check rule for a continuous Real input: linear between the rows
            assert var[n].type == "Real" and var[n].variability == "continuous", f"{model}.{n}: not continuous"
            inputs[(model, n)] = lambda t, x=sig["time"], y=sig[n]: float(np.interp(t, x, y))
            initial[(model, n)] = inputs[(model, n)](opt["StartTime"])  # as the reference: inputs before init
    ssp = tmp / f"{model}.ssp"
    write_ssp(ssp, model, [component_spec(model, fmu, reference_parameters(fmu, model))], [],
              opt["StartTime"], opt["StopTime"], opt["StepSize"])
    steps = int(round((opt["StopTime"] - opt["StartTime"]) / opt["StepSize"]))
    kinds = {v.name: v.variability for v in md.modelVariables}
    return ssp, Stimulus(inputs, initial, opt["StepSize"], steps + 2), ref, kinds


@pytest.mark.parametrize("importer", list(RUNNERS))
@pytest.mark.parametrize("model", IDENTIFIERS)
def test_importer_reproduces_reference_experiment(model: str, importer: str, tmp_path: Path) -> None:
    ssp, stim, ref, kinds = _experiment(model, tmp_path)
    rec = RUNNERS[importer](ssp, stim)
    # the runners put a discrete output computed in the step from t_k at t_k (tests/support/importers.py); the
    # reference reads it after that step, at t_(k+1)
    cols = [rec["time"]]
    for n in ref.dtype.names[1:]:
        cols.append(rec[f"{model}.{n}"])
    res = np.rec.fromarrays(cols, names=["time", *ref.dtype.names[1:]])
    shifted = {n for n in ref.dtype.names[1:] if kinds[n] != "continuous"}
    per_signal = []
    for n in ref.dtype.names[1:]:
        t = res["time"] + (stim.h if n in shifted else 0.0)
        keep = t <= ref["time"][-1] + 1e-9
        sub = np.rec.fromarrays([t[keep], res[n][keep]], names=["time", n])
        seen = ref[["time", n]][ref["time"] >= sub["time"][0] - 1e-9]  # the runners observe from t_1 on
        per_signal += compare(sub, seen, None if has_solver(fmu_path(model)) else 1e-6)
    assert per_signal == [], f"{model} in {importer}: {per_signal}"
    assert any(np.ptp(ref[n]) > 0 for n in ref.dtype.names[1:])
