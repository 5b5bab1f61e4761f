"""Bad parameters, bad tyre files and illegal call sequences give fmi2Error with a
message that names the culprit, and nothing crashes."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from fmpy.fmi1 import FMICallException

from plant_run import R25B_TIR, Plant, PlantFmu


@pytest.fixture()
def plant(fmu: PlantFmu) -> Plant:
    p = Plant(fmu, "bad_inputs")
    yield p
    p.free()


def errors(p: Plant) -> str:
    return "\n".join(m for s, _, m in p.log if s >= 3)


@pytest.mark.parametrize(
    "name, value",
    [("m", -1.0), ("h_cg", math.nan), ("wheelbase", 100.0), ("mu_scale_tire", 0.0), ("p_c_f", -5.0),
     ("v0", math.inf)],
)
def test_out_of_range_real_parameter(plant: Plant, name: str, value: float) -> None:
    plant.slave.setupExperiment(startTime=0.0)
    plant.slave.enterInitializationMode()
    with pytest.raises(FMICallException):
        plant.set(**{name: value})
    msg = errors(plant)
    assert name in msg
    v = plant.fmu.vars[name]
    assert f"{float(v.min):g}" in msg or str(v.min) in msg  # the allowed range is stated
    # fmi2Error leaves the instance in the error state; fmi2Reset makes it usable again
    plant.slave.reset()
    plant.init()
    assert plant.get(name)[0] == pytest.approx(plant.fmu.start(name))


@pytest.mark.parametrize("name, value", [("tire_model", 4), ("surface", 0), ("pwm_mode", 2)])
def test_out_of_range_integer_parameter(plant: Plant, name: str, value: int) -> None:
    plant.slave.setupExperiment(startTime=0.0)
    plant.slave.enterInitializationMode()
    with pytest.raises(FMICallException):
        plant.set(**{name: value})
    assert name in errors(plant)


def test_nan_input_rejected(plant: Plant) -> None:
    plant.init()
    with pytest.raises(FMICallException):
        plant.set(p_master=math.nan)
    assert "p_master" in errors(plant)
    plant.slave.reset()
    plant.init()
    plant.step(1e-3)  # usable again after fmi2Reset


def test_inconsistent_parameters(plant: Plant) -> None:
    """Each value in range, but unsprung masses heavier than the car: rejected at init."""
    plant.slave.setupExperiment(startTime=0.0)
    plant.slave.enterInitializationMode()
    plant.set(m=60.0, m_u_f=20.0, m_u_r=20.0)
    with pytest.raises(FMICallException):
        plant.slave.exitInitializationMode()
    assert "m_u_f" in errors(plant)


def test_inconsistent_hydraulics_parameters(plant: Plant) -> None:
    """Each value in range, but the accumulator's smoothing volume not below its capacity:
    rejected at init with the hydraulics check's message, whole."""
    plant.slave.setupExperiment(startTime=0.0)
    plant.slave.enterInitializationMode()
    plant.set(V_acc_eps=1e-6, V_acc_max=1e-6)
    with pytest.raises(FMICallException):
        plant.slave.exitInitializationMode()
    assert "hydraulics parameter: V_acc_eps must be smaller than V_acc_max" in errors(plant).splitlines()


def test_unreadable_tire_file(plant: Plant) -> None:
    plant.slave.setupExperiment(startTime=0.0)
    plant.slave.enterInitializationMode()
    plant.set(tire_file="no_such_tyre.tir")
    with pytest.raises(FMICallException):
        plant.slave.exitInitializationMode()
    msg = errors(plant)
    assert "tire_file" in msg and "no_such_tyre.tir" in msg


def test_bad_number_in_tire_file(plant: Plant, tmp_path: Path) -> None:
    lines = R25B_TIR.read_text().splitlines()
    k = next(i for i, s in enumerate(lines) if s.startswith("PDX1"))
    lines[k] = "PDX1                         = 2.47x22"
    bad = tmp_path / "bad.tir"
    bad.write_text("\n".join(lines) + "\n")
    plant.slave.setupExperiment(startTime=0.0)
    plant.slave.enterInitializationMode()
    plant.set(tire_file=str(bad))
    with pytest.raises(FMICallException):
        plant.slave.exitInitializationMode()
    msg = errors(plant)
    assert "bad.tir" in msg and "PDX1" in msg and str(k + 1) in msg


def test_missing_section_in_tire_file(plant: Plant, tmp_path: Path) -> None:
    text = R25B_TIR.read_text().replace("[LONGITUDINAL_COEFFICIENTS]", "[SOMETHING_ELSE]")
    bad = tmp_path / "nosection.tir"
    bad.write_text(text)
    plant.slave.setupExperiment(startTime=0.0)
    plant.slave.enterInitializationMode()
    plant.set(tire_file=str(bad))
    with pytest.raises(FMICallException):
        plant.slave.exitInitializationMode()
    assert "nosection.tir" in errors(plant) and "LONGITUDINAL_COEFFICIENTS" in errors(plant)


def test_other_tire_file_loads(plant: Plant) -> None:
    """A relative name is looked up in the FMU's resources (the second shipped fit)."""
    plant.init(tire_file="Hoosier_6.0-18.0-10_LC0.tir", v0=0.0)
    lc0 = plant.get("mu_peak_fl")[0]
    q = Plant(plant.fmu, "default_tyre")
    try:
        q.init(v0=0.0)
        r25b = q.get("mu_peak_fl")[0]
    finally:
        q.free()
    assert lc0 != r25b and 1.2 < lc0 < 2.2


def test_illegal_call_sequences(plant: Plant) -> None:
    with pytest.raises(FMICallException):
        plant.slave.doStep(0.0, 1e-3)  # before initialisation
    assert "illegal call sequence" in errors(plant)
    plant.slave.reset()
    plant.init()
    plant.log.clear()
    with pytest.raises(FMICallException):
        plant.set(m=300.0)  # a fixed parameter after initialisation
    assert "m" in errors(plant)
    plant.slave.reset()
    plant.init()
    with pytest.raises(FMICallException):
        plant.slave.doStep(0.5, 1e-3)  # wrong current time
    plant.slave.reset()
    plant.init()
    plant.step(1e-3)
    plant.slave.terminate()
    with pytest.raises(FMICallException):
        plant.slave.doStep(plant.t, 1e-3)  # after terminate


@pytest.mark.parametrize(
    "name, damage, expect",
    [("dev_zero", None, "NUL byte"),
     ("nul_in_key", lambda b: b.replace(b"PDX1 ", b"PD\0X1", 1), "NUL byte"),
     ("huge_pdx1", lambda b: b.replace(b"= 2.4722", b"= 1e300", 1), "PDX1: 1e+300 is outside the plausible range"),
     ("tiny_fnomin", lambda b: b.replace(b"= 1080 ", b"= 1e-300 ", 1), "FNOMIN"),
     ("endless_line", lambda b: b + b"x" * 300000, "line without end")],
)
def test_hostile_tyre_file_refused_promptly(plant: Plant, tmp_path: Path, name: str, damage, expect: str) -> None:
    """/dev/zero used to hang the plant for ever; a NUL byte made a present key read as missing; PDX1 = 1e300
    gave an adhesion of 0.049. Each is refused at initialisation, naming the file and the line."""
    if damage is None:
        path = "/dev/zero"
    else:
        path = tmp_path / f"{name}.tir"
        path.write_bytes(damage(Path(R25B_TIR).read_bytes()))
    plant.slave.setupExperiment(startTime=0.0)
    plant.set(tire_file=str(path))
    plant.slave.enterInitializationMode()
    with pytest.raises(FMICallException):
        plant.slave.exitInitializationMode()
    msg = errors(plant)
    assert f"{path}:" in msg and expect in msg, msg
