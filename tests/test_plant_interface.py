"""The VehiclePlant interface contract: names, causalities, units, capability
flags, and parameter start values equal to the physics modules' own defaults."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
from fmpy import read_model_description

from co_sim.signals import WHEELS
from plant_run import REPO, plant_fmu_path

W = WHEELS
INPUTS = {"p_master": "Pa", "steer": "rad", "T_drive_rl": "N.m", "T_drive_rr": "N.m",
          **{f"u_valve_{w}": "1" for w in W}, **{f"mu_{w}": "1" for w in W}}
OUTPUTS = {"v_x": "m/s", "v_y": "m/s", "yaw_rate": "rad/s", "a_x": "m/s2", "a_y": "m/s2", "x": "m", "y": "m",
           "psi": "rad", "s": "m",
           **{f"{q}_{w}": u for q, u in (("omega", "rad/s"), ("slip", "1"), ("p", "Pa"), ("Fx", "N"), ("Fz", "N"),
                                          ("mu_peak", "1"), ("slip_peak", "1"), ("x", "m"), ("y", "m"))
              for w in W}}
DISPLAY = {"p_master": "bar", "p_fl": "bar", "v_x": "km/h", "steer": "deg", "psi": "deg", "v0": "km/h"}


@pytest.fixture(scope="module")
def md():
    return read_model_description(str(plant_fmu_path()))


def test_required_variables(md) -> None:
    vars_ = {v.name: v for v in md.modelVariables}
    for name, unit in INPUTS.items():
        assert vars_[name].causality == "input" and vars_[name].unit == unit, name
        assert vars_[name].start is not None
    for name, unit in OUTPUTS.items():
        assert vars_[name].causality == "output" and vars_[name].unit == unit, name
    for name in ("v0", "tire_model", "surface", "tire_file", "mu_scale_tire", "pwm_mode", "f_pwm"):
        assert vars_[name].causality == "parameter", name
    assert vars_["tire_file"].type == "String" and vars_["tire_file"].start.endswith(".tir")
    for name in ("n_steps", "n_rhs", "n_reinit", "n_roots", "n_jac"):
        assert vars_[name].causality == "output", name
    for name, du in DISPLAY.items():
        assert vars_[name].displayUnit == du, name


def test_every_variable_is_documented_with_units(md) -> None:
    units = {u.name for u in md.unitDefinitions}
    for v in md.modelVariables:
        assert v.description, v.name
        if v.type == "Real":
            assert v.unit in units, v.name
        if v.causality == "parameter" and v.type == "Real":
            assert v.min is not None and v.max is not None, v.name


def test_capabilities(md) -> None:
    cs = md.coSimulation
    assert cs.modelIdentifier == "VehiclePlant"
    assert cs.canHandleVariableCommunicationStepSize
    assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate
    assert not cs.canBeInstantiatedOnlyOncePerProcess


def test_start_values_are_the_module_defaults(tmp_path: Path) -> None:
    from fmu_build import compile_plant_program

    exe = compile_plant_program(REPO / "tests" / "c" / "plant_defaults.c", tmp_path / "plant_defaults",
                                flags=["-std=c99", "-O0", "-w"])
    r = subprocess.run([str(exe)], capture_output=True, text=True, timeout=30)
    assert r.returncode == 0, r.stdout
    assert "0 mismatches" in r.stdout
