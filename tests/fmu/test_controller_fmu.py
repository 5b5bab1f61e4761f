"""fmus/AbsController.fmu (built by `make fmus`): conformance, interface contract,
equivalence with the core, state round trips, error handling, step-size rule, and a
build of the shipped sources/ alone that must reproduce the shipped binary's results."""

from __future__ import annotations

import math
import shutil
import subprocess
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from co_sim.signals import WHEELS
from controller_core import Core
from fmi_helpers import LoggedSlave, check_serialized_state
from fmu_build import compile_c

ROOT = Path(__file__).resolve().parents[2]
FMU = ROOT / "fmus" / "AbsController.fmu"
R = 0.229
BAR = 1e5
OUTPUTS = (
    [f"u_valve_{w}" for w in WHEELS] + ["v_ref"] + [f"slip_est_{w}" for w in WHEELS] + [f"p_ref_{w}" for w in WHEELS]
)


@pytest.fixture(scope="module", autouse=True)
def _built() -> None:
    assert FMU.exists(), "fmus/AbsController.fmu missing: run `make fmus` first"


def listed_sources() -> list[str]:
    """<SourceFiles> of the co-simulation interface in modelDescription.xml."""
    with zipfile.ZipFile(FMU) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    return [f.get("name", "") for f in root.findall("./CoSimulation/SourceFiles/File")]


def sensors(k: int, ts: float = 0.001) -> dict[str, float]:
    """A deterministic open-loop ABS-like input sequence: a stop at 11 m/s^2 from 20 m/s,
    driver at 80 bar, the front wheels running into lock and recovering periodically."""
    t = k * ts
    v = max(20.0 - 11.0 * t, 0.0)
    p_m = min(1.0, t / 0.03) * 80 * BAR
    cyc = (t % 0.12) / 0.12
    s_front = 0.03 + 0.3 * cyc if cyc < 0.8 else 0.27 - 1.2 * (cyc - 0.8)
    s = (s_front, 0.8 * s_front, 0.05, 0.06)
    vals = {f"omega_{w}": v * (1 - si) / R for w, si in zip(WHEELS, s, strict=True)}
    vals.update({f"p_{w}": p_m * (0.5 + 0.3 * math.sin(40 * t + i)) for i, w in enumerate(WHEELS)})
    vals.update({"a_x": -11.0, "p_master": p_m})
    return vals


def start(name: str = "ctl", fmu: Path = FMU, unzip_dir: str | None = None, **params: float) -> LoggedSlave:
    inst = LoggedSlave(fmu, name=name, unzip_dir=unzip_dir)
    inst.initialize(**{**sensors(0), **params})
    return inst


def run(inst: LoggedSlave, k0: int, n: int, h_ticks: int = 1) -> list[list[float]]:
    rows = []
    for k in range(k0, k0 + n, h_ticks):
        inst.set(**sensors(k))
        inst.slave.doStep(k * 0.001, h_ticks * 0.001)  # raises on error
        rows.append(inst.real(*OUTPUTS))
    return rows


def test_fmpy_validate_clean() -> None:
    assert validate_fmu(str(FMU)) == []
    res = subprocess.run([str(ROOT / ".venv" / "bin" / "fmpy"), "validate", str(FMU)], capture_output=True, text=True)
    assert res.returncode == 0 and "No problems found" in res.stdout


def test_interface_contract() -> None:
    md = read_model_description(str(FMU))
    v = {x.name: x for x in md.modelVariables}
    for w in WHEELS:
        assert (v[f"omega_{w}"].causality, v[f"omega_{w}"].unit) == ("input", "rad/s")
        assert (v[f"p_{w}"].causality, v[f"p_{w}"].unit) == ("input", "Pa")
        assert (v[f"u_valve_{w}"].causality, v[f"u_valve_{w}"].unit) == ("output", "1")
        assert float(v[f"u_valve_{w}"].min) == -1 and float(v[f"u_valve_{w}"].max) == 1
        assert (v[f"slip_est_{w}"].causality, v[f"p_ref_{w}"].unit) == ("output", "Pa")
        assert (v[f"abs_active_{w}"].causality, v[f"abs_active_{w}"].type) == ("output", "Boolean")
    assert (v["a_x"].unit, v["p_master"].unit, v["v_ref"].unit) == ("m/s2", "Pa", "m/s")
    assert (v["abs_enabled"].type, v["abs_enabled"].start) == ("Boolean", "true")
    alg = v["algorithm"]
    assert (alg.type, alg.causality, int(alg.start), int(alg.min), int(alg.max)) == ("Integer", "parameter", 1, 1, 4)
    assert float(v["Ts"].start) == 0.001 and float(v["r_wheel"].start) == pytest.approx(0.229)
    assert float(v["slip_target"].start) == 0.12
    params = [x for x in md.modelVariables if x.causality == "parameter"]
    assert len(params) > 100  # every gain, MF point, rule consequent, threshold, filter constant
    for p in params:
        assert p.description, p.name
        if p.type == "Real":
            assert p.unit and p.min is not None and p.max is not None, p.name
    # sources/ ships exactly the files modelDescription lists, plus headers
    with zipfile.ZipFile(FMU) as z:
        shipped = {n.split("/", 1)[1] for n in z.namelist() if n.startswith("sources/") and n != "sources/"}
    listed = set(listed_sources())
    assert listed == {n for n in shipped if n.endswith(".c")}
    assert {"abs_core.h", "abs_params.h", "fmu.h"} <= shipped


def load(core: Core, s: dict[str, float]) -> None:
    core.set_inputs([s[f"omega_{w}"] for w in WHEELS], s["a_x"], [s[f"p_{w}"] for w in WHEELS], s["p_master"])


def test_fmu_equals_core() -> None:
    """The FMU glue adds nothing: same sensor sequence, bit-identical outputs to the core
    called directly (ctypes); also with 5-tick communication steps (inputs held)."""
    for h_ticks in (1, 5):
        inst = start()
        fmu_rows = run(inst, 0, 600, h_ticks)
        inst.free()
        core = Core()
        load(core, sensors(0))
        core.init()
        core_rows = []
        for k in range(0, 600, h_ticks):
            load(core, sensors(k))
            for _ in range(h_ticks):
                out = core.step()
            core_rows.append(list(out.u_valve) + [out.v_ref] + list(out.slip) + list(out.p_ref))
        assert fmu_rows == core_rows
        assert any(r[0] not in (1.0,) for r in fmu_rows)  # ABS really modulated


def test_state_round_trip_bit_identical() -> None:
    inst = start()
    run(inst, 0, 300)  # mid-stop, ABS active on the fronts
    assert inst.slave.getBoolean([inst.vr["abs_active_fl"]])[0]
    state = inst.slave.getFMUState()
    blob = inst.slave.serializeFMUState(state)
    ref = run(inst, 300, 200)
    inst.slave.setFMUState(state)
    again = run(inst, 300, 200)
    assert again == ref
    inst.slave.freeFMUState(state)
    inst.free()
    other = start("other")
    run(other, 0, 17)  # different history, then restored from the bytes
    st2 = other.slave.deserializeFMUState(blob)
    other.slave.setFMUState(st2)
    assert run(other, 300, 200) == ref
    other.slave.freeFMUState(st2)
    other.free()
    third = start("third")
    run(third, 0, 41)  # yet another history: every byte of the restored state must come from the blob
    check_serialized_state(blob, third)
    third.free()


@pytest.mark.parametrize(
    ("params", "words"),
    [
        # each value inside its declared range, the pair out of order
        ({"fz_e_NB": -0.55, "fz_e_NS": -0.9}, ["fz_e_NS", "fz_e_NB"]),
        ({"fz_de_PS": 0.9, "fz_de_PB": 0.6}, ["fz_de_PB", "fz_de_PS"]),
        ({"act_p_on": 3e5, "act_p_off": 4e5}, ["act_p_off", "act_p_on"]),
        ({"thr_acc": 13.0, "thr_acc_high": 12.0}, ["thr_acc", "thr_acc_high"]),
    ],
)
def test_cross_checked_parameters_fail_initialisation(params: dict[str, float], words: list[str]) -> None:
    inst = LoggedSlave(FMU, name="bad")
    inst.slave.setupExperiment(startTime=0.0)
    inst.set(**params)
    inst.slave.enterInitializationMode()
    with pytest.raises(FMICallException):
        inst.slave.exitInitializationMode()
    text = inst.log_text()
    for w in words:
        assert w in text, text
    inst.free()


@pytest.mark.parametrize(
    ("name", "value"),
    [("algorithm", 5), ("slip_target", 0.9), ("Ts", -1.0), ("slip_target", float("nan")), ("est_fc", 1e9)],
)
def test_out_of_range_parameter_rejected_by_name(name: str, value: float) -> None:
    inst = LoggedSlave(FMU, name="bad")
    with pytest.raises(FMICallException):
        inst.set(**{name: value})
    assert name in inst.log_text()
    inst.free()


def test_illegal_call_sequences() -> None:
    inst = LoggedSlave(FMU, name="seq")
    with pytest.raises(FMICallException):
        inst.slave.doStep(0.0, 0.001)
    assert "illegal call sequence" in inst.log_text()
    inst.free()
    inst = start("seq2")
    with pytest.raises(FMICallException):
        inst.set(algorithm=2)  # fixed parameter after initialisation
    assert "algorithm" in inst.log_text()
    inst.free()
    inst = start("seq3")
    inst.set(abs_enabled=False)  # tunable: allowed during the run
    inst.set(**sensors(100))
    inst.slave.doStep(0.0, 0.001)
    assert inst.slave.getBoolean([inst.vr["abs_active_fl"]]) == [False]
    with pytest.raises(FMICallException):
        inst.slave.exitInitializationMode()
    assert "illegal call sequence" in inst.log_text()
    inst.free()


@pytest.mark.parametrize(
    ("h", "ok"),
    [
        (0.001, True),
        (0.004, True),
        (0.004 * (1 + 5e-10), True),
        (0.0015, False),
        (0.0005, False),
        (0.001 * (1 + 1e-6), False),
    ],
)
def test_step_size_must_be_multiple_of_ts(h: float, ok: bool) -> None:
    inst = start("step")
    if ok:
        inst.slave.doStep(0.0, h)  # raises on error
    else:
        with pytest.raises(FMICallException):
            inst.slave.doStep(0.0, h)
        text = inst.log_text()
        assert "whole multiple" in text and "Ts = 0.001" in text, text
    inst.free()


def test_ts_parameter_sets_the_tick() -> None:
    """Ts = 2 ms: a 4 ms step is two ticks, identical to the core run with Ts = 2 ms."""
    inst = start("ts", Ts=0.002)
    with pytest.raises(FMICallException):
        inst.slave.doStep(0.0, 0.001)
    inst.free()
    inst = start("ts2", Ts=0.002)
    rows = run(inst, 0, 400, 4)
    inst.free()
    core = Core(Ts=0.002)
    load(core, sensors(0))
    core.init()
    for i, k in enumerate(range(0, 400, 4)):
        load(core, sensors(k))
        core.step()
        out = core.step()
        assert rows[i] == list(out.u_valve) + [out.v_ref] + list(out.slip) + list(out.p_ref)


def test_shipped_sources_compile_alone_and_match(tmp_path: Path) -> None:
    """Unpack the FMU, compile sources/ alone (gcc, FMI headers from fmpy), swap the
    binary in a copy of the FMU and compare a run with the shipped binary."""
    tree = tmp_path / "tree"
    with zipfile.ZipFile(FMU) as z:
        z.extractall(tree)
    src = tree / "sources"
    so = tmp_path / "AbsController.so"
    compile_c([src / f for f in listed_sources()], so, kind="shared", include=[src], hidden=True, fmi=True)
    shutil.copy(so, tree / "binaries" / "linux64" / "AbsController.so")
    copy = tmp_path / "AbsController_from_source.fmu"
    with zipfile.ZipFile(copy, "w", zipfile.ZIP_DEFLATED) as z:
        for p in sorted(tree.rglob("*")):
            if p.is_file():
                z.write(p, p.relative_to(tree).as_posix())
    shipped = start("shipped")
    ref = run(shipped, 0, 500)
    shipped.free()
    rebuilt = start("rebuilt", fmu=copy)
    got = run(rebuilt, 0, 500)
    rebuilt.free()
    assert got == ref


def test_abs_events_are_logged_and_reset_repeats() -> None:
    inst = LoggedSlave(FMU, name="events")
    inst.slave.setDebugLogging(True, ["logEvents"])
    inst.initialize(**sensors(0))
    first = run(inst, 0, 300)
    inst.set(**{**sensors(300), "p_master": 0.0})  # driver releases
    inst.slave.doStep(0.3, 0.001)
    events = [m for _, cat, m in inst.messages if cat == "logEvents"]
    assert any("ABS entered on wheel fl" in m for m in events), events
    assert any("t = 0.301000 s: ABS left on wheel fl" in m for m in events), events
    inst.slave.reset()
    inst.initialize(**sensors(0))
    assert run(inst, 0, 300) == first
    inst.free()
