"""fmpy's own simulate_fmu runs each FMU alone with its reference input and reproduces the reference result.

The reference result inside each FMU (extra/org.fmi-standard.fmi-ls-ref/<Model>_ref.csv) was computed at
build time by src/fmi/tools/package_extras.py, which drives the binary through ctypes and applies the inputs
by the fmi-cross-check rules itself. fmpy is a second, independent importer: its Input class interpolates
the _in.csv, its Recorder samples the outputs. Both must agree within fmpy's band (validate_result, zero
outliers) and, since the same binary sees the same inputs, to rounding.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.util import read_csv, read_ref_opt_file, validate_result

from ls_ref import LS, extract_reference, reference_parameters
from project_fmus import IDENTIFIERS, fmu_path


@pytest.mark.parametrize("model", IDENTIFIERS)
def test_fmpy_simulate_fmu_reproduces_reference(model: str, tmp_path: Path):
    fmu = fmu_path(model)
    md = read_model_description(str(fmu))
    files = extract_reference(fmu, model, tmp_path)
    assert "_ref.csv" in files and "_ref.opt" in files, f"{fmu}: no reference files under {LS}/"
    ref = read_csv(str(files["_ref.csv"]))
    opt = read_ref_opt_file(str(files["_ref.opt"]))
    inputs = [v.name for v in md.modelVariables if v.causality == "input"]
    if inputs:
        assert "_in.csv" in files, f"{model} has inputs {inputs} but no {model}_in.csv"
        signals = read_csv(str(files["_in.csv"]))
        assert set(signals.dtype.names[1:]) == set(inputs), "the _in.csv must drive every input"
    else:
        signals = None
    outputs = list(ref.dtype.names[1:])
    assert 1 <= len(outputs) <= 10
    res = simulate_fmu(str(fmu), start_time=opt["StartTime"], stop_time=opt["StopTime"],
                       output_interval=opt["StepSize"], relative_tolerance=opt["RelTol"], input=signals,
                       output=outputs, start_values=reference_parameters(fmu, model))
    assert res["time"][-1] == pytest.approx(opt["StopTime"])
    assert ref["time"][0] == pytest.approx(opt["StartTime"]) and ref["time"][-1] == pytest.approx(opt["StopTime"])
    # fmpy's band comparison (cross-check allows 10 % outliers; we require none), on the reference's own
    # sample times: a valve blip shorter than the reference's output interval is in fmpy's finer result
    # only and would count as an outlier although both runs agree at every common sample
    at_ref = np.searchsorted(res["time"], ref["time"] - 1e-9)
    assert np.allclose(res["time"][at_ref], ref["time"], rtol=0, atol=1e-9)
    assert validate_result(res[at_ref], ref) == 0.0, f"{model}: fmpy result leaves the reference band"
    # and tighter: at every reference time the values agree to 1e-6 of each signal's range
    worst = {}
    for n in outputs:
        y = np.interp(ref["time"], res["time"], res[n].astype(float))
        span = max(float(np.ptp(ref[n])), 1e-12 * max(1.0, float(np.max(np.abs(ref[n])))), 1e-300)
        worst[n] = float(np.max(np.abs(y - ref[n]))) / span
    assert max(worst.values()) < 1e-6, f"{model}: relative deviations {worst}"
    # the reference is not trivial: at least one recorded signal moves
    assert any(np.ptp(ref[n]) > 0 for n in outputs), f"{model}: every reference signal is constant"


@pytest.mark.parametrize("model", IDENTIFIERS)
def test_reference_input_follows_cross_check_rules(model: str, tmp_path: Path):
    fmu = fmu_path(model)
    md = read_model_description(str(fmu))
    files = extract_reference(fmu, model, tmp_path)
    opt = read_ref_opt_file(str(files["_ref.opt"]))
    names = {v.name: v for v in md.modelVariables}
    for suffix in ("_ref.csv", "_in.csv"):
        if suffix not in files:
            continue
        lines = files[suffix].read_text().splitlines()
        header = lines[0].split(",")
        assert header[0] == "time", f"{model}{suffix}: first column must be time"
        for h in header[1:]:
            assert h.startswith('"') and h.endswith('"'), f"{model}{suffix}: header {h} not quoted"
            assert h.strip('"') in names, f"{model}{suffix}: {h} is no variable of the FMU"
        t = np.array([float(r.split(",")[0]) for r in lines[1:]])
        assert np.all(np.diff(t) >= 0), f"{model}{suffix}: time not monotonic"
        assert t[0] <= opt["StartTime"] + 1e-12 and t[-1] >= opt["StopTime"] - 1e-12
        assert all(len(r.split(",")) == len(header) for r in lines[1:])
    if "_in.csv" in files:
        sig = read_csv(str(files["_in.csv"]))
        for n in sig.dtype.names[1:]:
            assert names[n].causality == "input"
            assert np.all(np.isfinite(sig[n]))
