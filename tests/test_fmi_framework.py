"""The shared FMI layer (src/fmi/) tested in isolation on a tiny analytic model
(tests/c/fw_test_model.c: y' = g k u), so failures point at the framework and
not at vehicle physics."""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from fmi_helpers import LoggedSlave, check_serialized_state
from fmu_build import ROOT, build_fmu

MODEL = ROOT / "tests" / "c" / "fw_test_model.c"


@pytest.fixture(scope="module")
def fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_fmu("FwTest", [MODEL], tmp_path_factory.mktemp("fw"))


@pytest.fixture()
def inst(fmu: Path):
    s = LoggedSlave(fmu)
    yield s
    s.free()


def test_model_description_is_valid_and_complete(fmu: Path) -> None:
    assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(fmu))
    v = {x.name: x for x in md.modelVariables}
    assert [x.valueReference for x in md.modelVariables] == list(range(len(md.modelVariables)))
    assert v["k"].unit == "Pa" and v["k"].displayUnit == "bar" and float(v["k"].max) == 10.0
    assert v["y"].causality == "output" and v["y"].initial == "calculated" and v["y"].start is None
    assert v["label"].start == "a 100% label"
    units = {u.name: u for u in md.unitDefinitions}
    bar = [d for d in units["Pa"].displayUnits if d.name == "bar"][0]
    assert math.isclose(bar.factor, 1e-5)
    assert units["m/s"].baseUnit.m == 1 and units["m/s"].baseUnit.s == -1
    cs = md.coSimulation
    assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate and cs.canHandleVariableCommunicationStepSize
    assert not cs.canBeInstantiatedOnlyOncePerProcess
    assert md.guid.startswith("{") and len(md.guid) == 38


def test_log_categories_are_the_framework_s_with_the_model_s_descriptions(fmu: Path) -> None:
    """Every FMU lists the four categories fmi2SetDebugLogging accepts; what a model logs under
    logEvents and logSolver is its own text (FmuModel), generic when it gives none."""
    def categories(path: Path) -> dict[str, str]:
        return {c.name: c.description for c in read_model_description(str(path)).logCategories}
    generic = categories(fmu)
    assert list(generic) == ["logStatusError", "logStatusWarning", "logEvents", "logSolver"]
    assert (generic["logEvents"], generic["logSolver"]) == ("Discrete events", "Solver messages")
    plant = categories(ROOT / "fmus" / "VehiclePlant.fmu")
    assert "wheel lock/unlock" in plant["logEvents"] and "re-initialisations" in plant["logSolver"]
    for other in ("AbsController", "Driver"):
        c = categories(ROOT / "fmus" / f"{other}.fmu")
        assert list(c) == list(generic) and "wheel lock" not in c["logEvents"], other


def test_result_matches_closed_form(fmu: Path) -> None:
    u = np.array([(0.0, 1.5)], dtype=[("time", float), ("u", float)])
    r = simulate_fmu(str(fmu), stop_time=0.5, step_size=0.01, output_interval=0.01, start_values={"k": 3.0}, input=u)
    np.testing.assert_allclose(r["y"], 3.0 * 1.5 * (r["time"] + 1.0), rtol=1e-12, atol=1e-12)
    assert r["n"][-1] == 50


def test_outputs_reflect_inputs_in_initialization_mode(inst: LoggedSlave) -> None:
    inst.slave.setupExperiment()
    inst.slave.enterInitializationMode()
    inst.set(k=3.0, u=2.0)
    assert inst.real("y") == [6.0]
    inst.set(u=-1.0)
    assert inst.real("y") == [-3.0]  # recomputed after every set
    inst.slave.exitInitializationMode()
    assert inst.real("y") == [-3.0]


def test_out_of_range_and_nan_are_rejected_by_name(inst: LoggedSlave) -> None:
    for bad in (20.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(FMICallException):
            inst.set(k=bad)
        inst.slave.reset()  # an error ends the instance until reset (FMI 2.0, 2.1.3)
    assert "variable 'k'" in inst.log_text() and "[0, 10]" in inst.log_text()
    inst.initialize()
    assert inst.real("k") == [2.0]  # nothing was changed by the rejected calls


def test_a_rejected_vector_set_changes_nothing(inst: LoggedSlave) -> None:
    with pytest.raises(FMICallException):
        inst.slave.setReal([inst.vr["k"], inst.vr["u"]], [4.0, 1e6])
    inst.slave.reset()
    inst.initialize()
    assert inst.real("k", "u") == [2.0, 0.0]


def test_fixed_parameter_frozen_after_init_tunable_is_not(inst: LoggedSlave) -> None:
    inst.initialize()
    with pytest.raises(FMICallException):
        inst.set(k=1.0)
    assert "'k' cannot be set now" in inst.log_text()
    with pytest.raises(FMICallException):
        inst.slave.doStep(0.0, 0.5)  # the error state allows no stepping
    inst.slave.reset()
    inst.initialize()
    inst.set(g=2.0, u=1.0)
    inst.slave.doStep(0.0, 0.5)
    assert inst.real("y") == [2.0 * 2.0 * 1.0 * 0.5]
    with pytest.raises(FMICallException):
        inst.slave.setReal([inst.vr["y"]], [1.0])  # outputs are never settable


ILLEGAL = {
    "doStep before init": lambda s: s.doStep(0.0, 0.1),
    "exit without enter": lambda s: s.exitInitializationMode(),
    "getReal when instantiated": lambda s: s.getReal([0]),
    "terminate before init": lambda s: s.terminate(),
}


@pytest.mark.parametrize("case", sorted(ILLEGAL))
def test_illegal_call_sequences_before_init(inst: LoggedSlave, case: str) -> None:
    with pytest.raises(FMICallException):
        ILLEGAL[case](inst.slave)
    assert "illegal call sequence" in inst.log_text()


def test_illegal_call_sequences_after_init(inst: LoggedSlave) -> None:
    calls = [lambda: inst.slave.setupExperiment(), lambda: inst.slave.enterInitializationMode()]
    for call in calls:
        inst.initialize()
        with pytest.raises(FMICallException):
            call()
        inst.slave.reset()
    inst.initialize()
    inst.slave.terminate()
    with pytest.raises(FMICallException):
        inst.slave.doStep(0.0, 0.1)
    assert inst.log_text().count("illegal call sequence") == 3
    inst.slave.reset()  # legal after terminate, and the instance is usable again
    inst.initialize()
    inst.slave.doStep(0.0, 0.1)


def test_bad_step_arguments(inst: LoggedSlave) -> None:
    inst.initialize()
    for t, h in ((0.0, -0.1), (0.0, 0.0), (0.0, float("nan")), (0.3, 0.1)):
        with pytest.raises(FMICallException):
            inst.slave.doStep(t, h)
        inst.slave.reset()
        inst.initialize()
    text = inst.log_text()
    assert "communicationStepSize" in text and "does not match" in text
    with pytest.raises(FMICallException):
        inst.slave.getReal([999])
    assert "unknown value reference 999" in inst.log_text()


def test_discard_enters_step_failed(inst: LoggedSlave) -> None:
    inst.initialize(u=60.0)
    with pytest.raises(FMICallException) as e:
        inst.slave.doStep(0.0, 0.1)
    assert "discard" in str(e.value)
    state = inst.slave.getFMUstate()
    with pytest.raises(FMICallException):
        inst.slave.doStep(0.1, 0.1)  # no stepping on from a failed step
    inst.slave.setFMUstate(state)  # back to 'step failed', from where terminating is legal
    inst.slave.terminate()


def test_wrong_guid_is_refused(fmu: Path) -> None:
    s = LoggedSlave(fmu)
    s.free()
    from fmpy.fmi2 import FMU2Slave

    bad = FMU2Slave(guid="{00000000-0000-0000-0000-000000000000}", unzipDirectory=s.unzip_dir,
                    modelIdentifier="FwTest", instanceName="bad")
    with pytest.raises(Exception, match="instantiate"):
        bad.instantiate(callbacks=s.callbacks)
    assert "does not match" in s.log_text()


def test_log_messages_are_literal_and_categories_filter(fmu: Path) -> None:
    s = LoggedSlave(fmu, logging_on=False)
    s.initialize()
    assert s.messages == []  # debug output is off
    s.slave.reset()
    s.slave.setDebugLogging(True, ["logEvents"])
    s.initialize()
    assert ("a 100% label" in s.log_text()) and s.messages[-1][1] == "logEvents"
    with pytest.raises(FMICallException):
        s.slave.setDebugLogging(True, ["noSuchCategory"])
    s.free()


def run_steps(s: LoggedSlave, t0: float, n: int, h: float = 0.01) -> list[float]:
    out = []
    for i in range(n):
        s.set(u=math.sin(7.0 * (t0 + i * h)))
        s.slave.doStep(t0 + i * h, h)
        out.append(s.real("y")[0])
    return out


def test_state_get_set_and_serialization_round_trip(inst: LoggedSlave) -> None:
    inst.initialize(k=1.5)
    run_steps(inst, 0.0, 10)
    state = inst.slave.getFMUstate()
    blob = inst.slave.serializeFMUstate(state)
    first = run_steps(inst, 0.1, 10)
    inst.slave.setFMUstate(state)
    assert run_steps(inst, 0.1, 10) == first
    restored = inst.slave.deSerializeFMUstate(blob)
    inst.slave.setFMUstate(restored)
    assert run_steps(inst, 0.1, 10) == first
    inst.slave.freeFMUstate(state)
    inst.slave.freeFMUstate(restored)


def test_state_covers_the_whole_data_struct(inst: LoggedSlave) -> None:
    """g (tunable) is the last member of the fixture's data struct: a snapshot or restore that stopped a few
    bytes short would lose it, however little the continuation shows (the project FMUs' last members are
    rarely used: the driver's is the curvature of track point 4096)."""
    inst.initialize(k=1.5)
    inst.set(g=3.25)
    run_steps(inst, 0.0, 3)
    blob = inst.slave.serializeFMUstate(inst.slave.getFMUstate())
    inst.set(g=0.5)
    inst.slave.setFMUstate(inst.slave.deSerializeFMUstate(blob))
    assert inst.real("g") == [3.25]
    check_serialized_state(blob, inst)


def test_state_taken_in_the_error_state_restores_it(inst: LoggedSlave) -> None:
    """FMI 2.0 allows fmi2GetFMUstate in the error state; setting that state again is accepted (found by the
    fuzzer: it used to be refused as 'an invalid call-sequence state') and leaves the instance in the error state,
    where only getters, state access, reset and free work."""
    inst.initialize()
    with pytest.raises(FMICallException):
        inst.slave.setReal([inst.vr["u"]], [float("nan")])
    state = inst.slave.getFMUstate()
    inst.slave.setFMUstate(state)
    with pytest.raises(FMICallException):
        inst.slave.doStep(0.0, 1e-3)
    inst.slave.setFMUstate(inst.slave.deSerializeFMUstate(inst.slave.serializeFMUstate(state)))
    inst.slave.freeFMUstate(state)
    inst.slave.reset()
    inst.initialize()
    inst.slave.doStep(0.0, 1e-3)


def test_corrupted_or_truncated_state_is_rejected(inst: LoggedSlave) -> None:
    inst.initialize()
    blob = bytes(inst.slave.serializeFMUstate(inst.slave.getFMUstate()))
    flipped = bytearray(blob)
    flipped[len(blob) // 2] ^= 0x40
    for bad, why in ((blob[:-3], "truncated"), (bytes(flipped), "checksum")):
        with pytest.raises(FMICallException):
            inst.slave.deSerializeFMUstate(bad)
        assert why in inst.log_text()
        inst.slave.reset()


def test_state_restored_in_another_process(fmu: Path, tmp_path: Path) -> None:
    s = LoggedSlave(fmu)
    s.initialize(k=1.5)
    run_steps(s, 0.0, 10)
    (tmp_path / "state.bin").write_bytes(bytes(s.slave.serializeFMUstate(s.slave.getFMUstate())))
    expected = run_steps(s, 0.1, 10)
    s.free()
    script = textwrap.dedent(f"""
        import sys, math
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from fmi_helpers import LoggedSlave
        from test_fmi_framework import run_steps
        s = LoggedSlave({str(fmu)!r})
        s.initialize()
        s.slave.setFMUstate(s.slave.deSerializeFMUstate(open({str(tmp_path / 'state.bin')!r}, 'rb').read()))
        print(repr(run_steps(s, 0.1, 10)))
    """)
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    assert eval(out.stdout.strip().splitlines()[-1]) == expected


def test_each_instance_keeps_its_own_log(fmu: Path) -> None:
    # fmpy's logger proxy has one global target: co_sim.slave routes the messages by componentEnvironment
    a, b = LoggedSlave(fmu, "a"), LoggedSlave(fmu, "b")
    nb = len(b.messages)
    with pytest.raises(FMICallException):
        a.set(k=20.0)
    assert "variable 'k'" in a.log_text() and len(b.messages) == nb
    na = len(a.messages)
    with pytest.raises(FMICallException):
        b.set(k=-1.0)
    assert "variable 'k'" in b.log_text() and len(a.messages) == na
    a.free()
    b.free()


def test_instances_are_independent_and_reset_repeats(fmu: Path) -> None:
    a, b = LoggedSlave(fmu, "a"), LoggedSlave(fmu, "b")
    a.initialize(k=1.0)
    b.initialize(k=4.0)
    ya = run_steps(a, 0.0, 20)
    yb = run_steps(b, 0.0, 20)
    np.testing.assert_allclose(np.array(yb), 4.0 * np.array(ya), rtol=1e-12)
    a.slave.reset()
    a.initialize(k=1.0)
    assert run_steps(a, 0.0, 20) == ya
    a.free()
    b.free()
