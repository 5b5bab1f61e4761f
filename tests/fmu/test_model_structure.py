"""<ModelStructure><Outputs> declares each output's direct dependencies on inputs (FMI 2.0: no attribute means
"depends on every input", which importers such as OMSimulator take for an algebraic loop). The declaration is
checked against the binary: each input is perturbed in turn and the outputs are read before the next step;
an output may change then only if it lists that input. After the step the perturbation must show somewhere
(the read is live, and the test could see a dependency)."""

from __future__ import annotations

import xml.etree.ElementTree as ET
import zipfile

import pytest
from fmpy import read_model_description
from test_controller_fmu import sensors

from fmi_helpers import LoggedSlave
from project_fmus import FMUS as PROJECT_FMUS

FMUS = {f.identifier: f.path for f in PROJECT_FMUS}


def declared(model: str) -> dict[str, set[str]]:
    """Output name -> names of the inputs it declares, from the raw XML (the attribute must be present)."""
    with zipfile.ZipFile(FMUS[model]) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    svs = root.findall("./ModelVariables/ScalarVariable")
    deps = {}
    for u in root.findall("./ModelStructure/Outputs/Unknown"):
        name = svs[int(u.get("index")) - 1].get("name")
        assert u.get("dependencies") is not None, f"{model}.{name}: no dependencies attribute"
        deps[name] = {svs[int(i) - 1].get("name") for i in u.get("dependencies").split()}
    return deps


@pytest.mark.parametrize("model", list(FMUS))
def test_every_output_declared(model: str) -> None:
    md = read_model_description(str(FMUS[model]))
    outputs = {v.name for v in md.modelVariables if v.causality == "output"}
    inputs = {v.name for v in md.modelVariables if v.causality == "input"}
    deps = declared(model)
    assert set(deps) == outputs
    for name, d in deps.items():
        assert d <= inputs, f"{model}.{name} lists non-inputs {d - inputs}"


def _perturbed(v) -> float | int | bool:
    """A different value inside the variable's declared range."""
    if v.type == "Boolean":
        return v.start not in ("true", "1", True)
    lo = float(v.min) if v.min is not None else None
    hi = float(v.max) if v.max is not None else None
    x = float(v.start) if v.start is not None else 0.0
    new = x + 0.3 * max(abs(x), 1.0)
    if hi is not None and new > hi:
        new = (lo if lo is not None else x - 1.0) + 0.37 * (hi - (lo if lo is not None else x - 1.0))
    return int(round(new)) if v.type == "Integer" else new


def _read(inst: LoggedSlave, outs: list) -> list:
    s = inst.slave
    vals = []
    for v in outs:
        get = {"Real": s.getReal, "Integer": s.getInteger, "Boolean": s.getBoolean, "String": s.getString}[v.type]
        vals.append(get([v.valueReference])[0])
    return vals


def _set(inst: LoggedSlave, v, value) -> None:
    s = inst.slave
    {"Real": s.setReal, "Integer": s.setInteger, "Boolean": s.setBoolean}[v.type]([v.valueReference], [value])


def _warm_up(model: str, inst: LoggedSlave) -> float:
    """A few steps in a state where the outputs move (braking), returns the time."""
    t = 0.0
    for k in range(50):
        if model == "AbsController":
            inst.set(**sensors(k))
        elif model == "VehiclePlant":
            inst.set(p_master=60e5, u_valve_fl=-0.5 if k > 30 else 1.0, steer=0.02)
        elif model == "Driver":
            inst.set(v_x=25.0 - 0.2 * k, x=0.02 * k)
        else:
            raise KeyError(f"{model}: no warm-up inputs in _warm_up")
        inst.slave.doStep(t, 1e-3)
        t += 1e-3
    return t


@pytest.mark.parametrize("model", list(FMUS))
def test_perturbed_inputs_move_only_declared_outputs(model: str) -> None:
    md = read_model_description(str(FMUS[model]))
    outs = [v for v in md.modelVariables if v.causality == "output"]
    ins = [v for v in md.modelVariables if v.causality == "input" and v.type != "String"]
    deps = declared(model)
    inst = LoggedSlave(FMUS[model], name="ms")
    inst.initialize(**(sensors(0) if model == "AbsController" else {}))
    t = _warm_up(model, inst)
    state = inst.slave.getFMUstate()
    base = _read(inst, outs)
    inst.slave.doStep(t, 1e-3)
    after_ref = _read(inst, outs)
    inst.slave.setFMUstate(state)
    moved_after_step = set()
    for v in ins:
        _set(inst, v, _perturbed(v))
        now = _read(inst, outs)
        for o, a, b in zip(outs, base, now, strict=True):
            if a != b:
                assert v.name in deps[o.name], f"{model}.{o.name} changed with {v.name} before the step"
        inst.slave.doStep(t, 1e-3)
        if _read(inst, outs) != after_ref:
            moved_after_step.add(v.name)
        inst.slave.setFMUstate(state)
    inst.slave.freeFMUstate(state)
    inst.slave.freeInstance()
    # the outputs react to inputs one step later: the perturbations were real and the reads live
    assert len(moved_after_step) >= min(3, len(ins)), moved_after_step


def declared_initial(model: str) -> dict[str, set[str]]:
    """Initial unknown -> the inputs among its declared dependencies (all parameters are listed too)."""
    md = read_model_description(str(FMUS[model]))
    out = {}
    for u in md.initialUnknowns:
        assert u.dependencies is not None
        out[u.variable.name] = {d.name for d in u.dependencies if d.causality == "input"}
        params = {d.name for d in u.dependencies if d.causality == "parameter"}
        assert params == {v.name for v in md.modelVariables if v.causality == "parameter"}, u.variable.name
    return out


@pytest.mark.parametrize("model", list(FMUS))
def test_initial_values_move_only_with_declared_inputs(model: str) -> None:
    """Each input perturbed before fmi2ExitInitializationMode: an output read in initialization mode or right
    after it may change only if its <InitialUnknowns> entry lists that input. The driver runs its reference
    lap set-up (mode 2 on the shipped track), the others their defaults."""
    md = read_model_description(str(FMUS[model]))
    outs = [v for v in md.modelVariables if v.causality == "output"]
    ins = [v for v in md.modelVariables if v.causality == "input" and v.type != "String"]
    deps = declared_initial(model)
    start = {"Driver": {"mode": 2, "track_file": "rules_layout.csv"}}.get(model, {})

    def initial(perturb=None) -> tuple[list, list]:
        inst = LoggedSlave(FMUS[model], name="init")
        inst.slave.setupExperiment(startTime=0.0)
        inst.set(**start)
        inst.slave.enterInitializationMode()
        if perturb is not None:
            _set(inst, perturb, _perturbed(perturb))
        during = _read(inst, outs)
        inst.slave.exitInitializationMode()
        after = _read(inst, outs)
        inst.slave.freeInstance()
        return during, after

    base = initial()
    moved = set()
    for v in ins:
        now = initial(v)
        for phase in (0, 1):
            for o, a, b in zip(outs, base[phase], now[phase], strict=True):
                if a != b:
                    moved.add(v.name)
                    assert v.name in deps[o.name], f"{model}.{o.name} changed with {v.name} at initialization"
    assert moved, f"{model}: no input moved any initial output (the check would see nothing)"
