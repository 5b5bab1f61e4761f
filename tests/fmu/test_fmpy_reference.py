"""fmpy's own simulate_fmu runs each FMU alone with its reference input and reproduces the reference result.

The reference result inside each FMU (extra/org.fmi-standard.fmi-ls-ref/<Model>_ref.csv) was computed at
build time by src/fmi/tools/package_extras.py, which drives the binary through ctypes and applies the inputs
by the fmi-cross-check rules itself. fmpy is a second, independent importer: its Input class interpolates
the _in.csv, its Recorder samples the outputs. Both must agree within fmpy's band (validate_result, zero
outliers) and, since the same binary sees the same inputs, to rounding.
"""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.util import read_csv, read_ref_opt_file, validate_result

ROOT = Path(__file__).resolve().parents[2]
LS = "extra/org.fmi-standard.fmi-ls-ref"
PARTS = {"VehiclePlant": "plant_c", "AbsController": "controller_c", "Driver": "driver_c"}
BUILT = [m for m, part in PARTS.items() if (ROOT / "src" / part / "model.c").is_file()]


def _fmu(model: str) -> Path:
    fmu = ROOT / "fmus" / f"{model}.fmu"
    assert fmu.is_file(), f"{fmu} missing: src/{PARTS[model]}/model.c exists, so `make fmus` must build it"
    return fmu


def _extract(fmu: Path, model: str, tmp: Path) -> dict[str, Path]:
    out = {}
    with zipfile.ZipFile(fmu) as zf:
        for suffix in ("_ref.csv", "_ref.opt", "_in.csv"):
            name = f"{LS}/{model}{suffix}"
            if name in zf.namelist():
                out[suffix] = tmp / f"{model}{suffix}"
                out[suffix].write_bytes(zf.read(name))
    return out


def _ssv_parameters(fmu: Path, model: str) -> dict[str, object]:
    """Start values of the experiment's SSV parameter set (parsed here, not by the packager)."""
    from lxml import etree

    with zipfile.ZipFile(fmu) as zf:
        name = f"{LS}/{model}_ref.ssv"
        if name not in zf.namelist():
            return {}
        root = etree.parse(io.BytesIO(zf.read(name))).getroot()
    ns = {"ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
    values: dict[str, object] = {}
    for p in root.iterfind("ssv:Parameters/ssv:Parameter", ns):
        (v,) = list(p)
        kind, text = etree.QName(v).localname, v.get("value")
        values[p.get("name")] = {"Real": float, "Integer": int, "Boolean": lambda s: s == "true"}.get(kind, str)(text)
    return values


@pytest.mark.parametrize("model", BUILT)
def test_fmpy_simulate_fmu_reproduces_reference(model: str, tmp_path: Path):
    fmu = _fmu(model)
    md = read_model_description(str(fmu))
    files = _extract(fmu, model, tmp_path)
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
                       output=outputs, start_values=_ssv_parameters(fmu, model))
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


@pytest.mark.parametrize("model", BUILT)
def test_reference_input_follows_cross_check_rules(model: str, tmp_path: Path):
    fmu = _fmu(model)
    md = read_model_description(str(fmu))
    files = _extract(fmu, model, tmp_path)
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
