"""fmus/AbsSystem.ssp: structure, what the master reads from it, and an independent importer (libcosim)."""

import re
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.ssp.ssd import read_ssd
from lxml import etree

from co_sim.master import run
from co_sim.scenario import load_scenario
from co_sim.ssp import (
    COMMAND_SIGNALS,
    DRIVER_BINDINGS,
    SENSOR_SIGNALS,
    Connection,
    build_system,
    component_spec,
    write_ssp,
)
from co_sim.system import default_system_path, load_system

ROOT = Path(__file__).resolve().parent.parent
SSP = default_system_path()
FMUS = SSP.parent
NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}


HAS_DRIVER = (FMUS / "Driver.fmu").is_file()
FMU_FILES = {"plant": "VehiclePlant.fmu", "abs": "AbsController.fmu", "driver": "Driver.fmu"}
COMPONENTS = {"plant", "abs", "driver"} if HAS_DRIVER else {"plant", "abs"}
# the wiring of co_sim/signals.py and the driver, written out here
WIRING = ({("plant", s, "abs", s) for s in ["omega_fl", "omega_fr", "omega_rl", "omega_rr", "a_x",
                                           "p_fl", "p_fr", "p_rl", "p_rr"]}
          | {("abs", f"u_valve_{w}", "plant", f"u_valve_{w}") for w in ("fl", "fr", "rl", "rr")}
          | {("plant", s, "abs", s) for s in ("yaw_rate", "a_y")})
if HAS_DRIVER:
    WIRING |= ({("plant", s, "driver", s) for s in ("x", "y", "psi", "v_x", "s")}
               | {("driver", s, "plant", s) for s in ("p_master", "steer", "T_drive_rl", "T_drive_rr")}
               | {("driver", "p_master", "abs", "p_master"), ("driver", "steer", "abs", "steer")})


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    return build_system(FMUS, tmp_path_factory.mktemp("ssp") / "AbsSystem.ssp")


def test_archive_layout_and_fmus_unchanged(built):
    with zipfile.ZipFile(built) as zf:
        names = set(zf.namelist())
        assert {"SystemStructure.ssd", *(f"resources/{FMU_FILES[c]}" for c in COMPONENTS)} <= names
        for n in (FMU_FILES[c] for c in COMPONENTS):
            assert zf.read(f"resources/{n}") == (FMUS / n).read_bytes()


def test_ssd_is_valid_ssp10_with_declared_connectors(built):
    ssd = read_ssd(str(built), validate=True)  # schema-validated by fmpy's reader
    assert ssd.version == "1.0"
    comps = {c.name: c for c in ssd.system.elements}
    assert set(comps) == COMPONENTS
    assert comps["plant"].source == "resources/VehiclePlant.fmu"
    mds = {c: read_model_description(str(FMUS / FMU_FILES[c])) for c in COMPONENTS}
    for name, c in comps.items():
        md_vars = {v.name: v for v in mds[name].modelVariables}
        for k in c.connectors:
            assert k.name in md_vars, f"{name}.{k.name} not in the FMU"
            assert k.kind == md_vars[k.name].causality
        # every input and output of the FMU has a connector
        io = {v.name for v in mds[name].modelVariables if v.causality in ("input", "output")}
        assert io <= {k.name for k in c.connectors}
    # no system-level connectors; all connections component to component, output -> input
    assert ssd.system.connectors == []
    kinds = {(c.name, k.name): k.kind for c in comps.values() for k in c.connectors}
    got = set()
    for con in ssd.system.connections:
        assert con.startElement in comps and con.endElement in comps
        assert kinds[con.startElement, con.startConnector] == "output"
        assert kinds[con.endElement, con.endConnector] == "input"
        got.add((con.startElement, con.startConnector, con.endElement, con.endConnector))
    assert got == WIRING


def test_parameter_bindings_inline_and_default_experiment(built):
    with zipfile.ZipFile(built) as zf:
        root = etree.fromstring(zf.read("SystemStructure.ssd"))
    bindings = root.findall(".//ssd:Component/ssd:ParameterBindings/ssd:ParameterBinding", NS)
    assert bindings and all(b.get("source") is None for b in bindings)  # values inline, not in .ssv files
    vals = {}
    for comp in root.findall(".//ssd:Component", NS):
        for p in comp.findall(".//ssv:Parameter", NS):
            (typed,) = list(p)
            vals[comp.get("name"), p.get("name")] = (etree.QName(typed).localname, typed.get("value"))
    assert vals["abs", "Ts"] == ("Real", "0.001")
    assert vals["abs", "abs_enabled"] == ("Boolean", "true")
    assert float(vals["plant", "v0"][1]) == pytest.approx(100 / 3.6)
    de = root.find("ssd:DefaultExperiment", NS)
    assert float(de.get("startTime")) == 0.0 and float(de.get("stopTime")) > 0
    s = load_system(built)
    assert s.step_size == 1e-3 and s.start_time == 0.0
    assert s.components["abs"].bindings == {"Ts": 0.001, "abs_enabled": True}
    if HAS_DRIVER:
        # the default straight-line stop as driver mode 1: 100 bar ramp over 0.1 s from 0.1 s, coasting before
        assert s.components["driver"].bindings == {"mode": 1, "v0": pytest.approx(100 / 3.6), "t_brake": 0.1,
                                                   "p_brake": 100e5, "t_ramp": 0.1, "steer_hold": 0.0,
                                                   "T_drive_max": 0.0}
        assert vals["driver", "mode"] == ("Integer", "1")
    # one parameter set name for all components (Ecos applies one named set)
    assert {p.get("name") for p in root.findall(".//ssv:ParameterSet", NS)} == {"default"}


def test_master_takes_its_wiring_from_the_file(tmp_path):
    """Drop the accelerometer connection: the master must then leave abs.a_x at its start value."""
    if not HAS_DRIVER:
        pytest.skip("fmus/Driver.fmu not built")
    specs = {"plant": component_spec("plant", FMUS / "VehiclePlant.fmu", {"v0": 10.0}),
             "abs": component_spec("abs", FMUS / "AbsController.fmu", {"Ts": 1e-3}),
             "driver": component_spec("driver", FMUS / "Driver.fmu", DRIVER_BINDINGS)}
    cons = [Connection("plant", s, "abs", s) for s in SENSOR_SIGNALS if s != "a_x"]
    cons += [Connection("abs", s, "plant", s) for s in COMMAND_SIGNALS]
    cons += [Connection(*c) for c in sorted(WIRING) if "driver" in (c[0], c[2])]
    path = tmp_path / "NoAccel.ssp"
    write_ssp(path, "NoAccel", list(specs.values()), cons)
    system = load_system(path)
    scn_file = tmp_path / "s.toml"
    scn_file.write_text(f'system = "{path}"\n[driver]\nt_brake = 0.0\n[stop]\nt_max = 0.4\n')
    r = run(load_scenario(scn_file, system=system))
    d = r.data
    start = float(system.components["abs"].variables["a_x"].start or 0.0)
    np.testing.assert_array_equal(d["abs.a_x"], start)
    assert np.ptp(d["plant.a_x"]) > 5.0            # the plant did brake
    np.testing.assert_array_equal(d["abs.omega_fl"], d["plant.omega_fl"])  # other links still there
    assert d["plant.v_x"][0] == pytest.approx(10.0)  # the binding v0 = 10 m/s of this file was applied


def test_master_runs_a_system_without_driver(tmp_path):
    """Plant and controller only: nothing drives p_master, so it stays at its start value and the car coasts."""
    specs = {"plant": component_spec("plant", FMUS / "VehiclePlant.fmu", {"v0": 10.0}),
             "abs": component_spec("abs", FMUS / "AbsController.fmu", {"Ts": 1e-3})}
    cons = [Connection("plant", s, "abs", s) for s in SENSOR_SIGNALS]
    cons += [Connection("abs", s, "plant", s) for s in COMMAND_SIGNALS]
    path = tmp_path / "NoDriver.ssp"
    write_ssp(path, "NoDriver", list(specs.values()), cons)
    scn_file = tmp_path / "s.toml"
    scn_file.write_text(f'system = "{path}"\n[stop]\nt_max = 0.2\n')
    d = run(load_scenario(scn_file)).data
    assert not any(n.startswith("driver.") for n in d.dtype.names)
    start = float(load_system(path).components["plant"].variables["p_master"].start or 0.0)
    np.testing.assert_array_equal(d["plant.p_master"], start)
    np.testing.assert_array_equal(d["plant.p_fl"] < 1e4, True)
    # coasting 0.2 s from 10 m/s: drag and rolling resistance take well under 0.2 m/s
    assert 9.8 < d["plant.v_x"][-1] < 10.0
    # a [driver] section needs a driver component
    bad = tmp_path / "bad.toml"
    bad.write_text(f'system = "{path}"\n[driver]\nt_brake = 0.0\n')
    with pytest.raises(Exception, match="no component 'driver'"):
        load_scenario(bad)


def test_libcosim_runs_the_same_ssp_like_our_master(tmp_path):
    """An independent importer (libcosim) on the shipped SSP; ABS off so both masters feed identical inputs."""
    from libcosimpy.CosimEnums import CosimVariableType  # noqa: F401
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_ssp_file(str(SSP), step_size=int(1e6))
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    pi, ai = ex.slave_index_from_instance_name("plant"), ex.slave_index_from_instance_name("abs")
    pv = {v.name.decode(): v.reference for v in ex.slave_variables(pi)}
    av = {v.name.decode(): v.reference for v in ex.slave_variables(ai)}
    if HAS_DRIVER:  # the driver brakes: 60 bar from t = 0, no ramp
        di = ex.slave_index_from_instance_name("driver")
        dv = {v.name.decode(): v.reference for v in ex.slave_variables(di)}
        for name, value in (("p_brake", 60e5), ("t_brake", 0.0), ("t_ramp", 0.0)):
            ex.real_initial_value(di, dv[name], value)
    else:
        ex.real_initial_value(pi, pv["p_master"], 60e5)
        ex.real_initial_value(ai, av["p_master"], 60e5)
    ex.boolean_initial_value(ai, av["abs_enabled"], False)
    assert ex.simulate_until(int(0.5e9))
    lc = obs.last_real_values(pi, [pv["v_x"], pv["s"], pv["p_fl"]])

    scn = tmp_path / "s.toml"
    scn.write_text(f'system = "{SSP}"\n[abs]\nenabled = false\n[driver]\npressure_bar = 60\nt_brake = 0.0\n'
                   'ramp_s = 0.0\n[stop]\nt_max = 0.5\n')
    d = run(load_scenario(scn)).data
    ours = [d["plant.v_x"][-1], d["plant.s"][-1], d["plant.p_fl"][-1]]
    assert d["time"][-1] == pytest.approx(0.5)
    # same physics; libcosim differs only in call details (about 1e-4 relative after 0.5 s)
    np.testing.assert_allclose(lc, ours, rtol=1e-3)
    assert ours[0] < 100 / 3.6 - 2.0   # it really braked


DECIMAL = re.compile(r"^[+-]?(\d+(\.\d*)?|\.\d+)$")  # xs:decimal: no exponent
OMS_NS = "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"


def test_omsimulator_annotation_as_it_reads_it(built):
    """OMSimulator (checked against its sources and its schema/oms.xsd, not run here) imports a system only
    with its org.openmodelica annotation: it matches element names with their literal prefixes, reads only
    the system's first ssc:Annotation, and wants a FixedStepMaster named oms-ma with stepSize and
    relativeTolerance, both xs:decimal."""
    with zipfile.ZipFile(built) as zf:
        root = etree.fromstring(zf.read("SystemStructure.ssd"))
    system = root.find("ssd:System", NS)
    children = [etree.QName(c).localname for c in system]
    assert children[-2:] == ["Connections", "Annotations"]  # the order SSP 1.0's TSystem sequence requires
    anns = system.find("ssd:Annotations", NS)
    first = anns[0]
    assert first.tag == f"{{{NS['ssc']}}}Annotation" and first.prefix == "ssc"
    assert first.get("type") == "org.openmodelica"
    (oms_anns,) = first
    assert (oms_anns.prefix, etree.QName(oms_anns).localname, etree.QName(oms_anns).namespace) == (
        "oms", "Annotations", OMS_NS)
    (info,) = oms_anns
    assert (info.prefix, etree.QName(info).localname) == ("oms", "SimulationInformation")
    (master,) = info
    assert (master.prefix, etree.QName(master).localname) == ("oms", "FixedStepMaster")
    assert set(master.attrib) == {"description", "stepSize", "relativeTolerance"}  # all three required
    assert master.get("description") == "oms-ma"
    assert DECIMAL.match(master.get("stepSize")) and DECIMAL.match(master.get("relativeTolerance"))
    ts = next(v for v in read_model_description(str(FMUS / "AbsController.fmu")).modelVariables if v.name == "Ts")
    assert float(master.get("stepSize")) == float(ts.start)
    plant = read_model_description(str(FMUS / "VehiclePlant.fmu")).defaultExperiment
    assert float(master.get("relativeTolerance")) == float(plant.tolerance)


def test_decimal_never_uses_an_exponent():
    from co_sim.ssp import _decimal

    for x, s in ((1e-3, "0.001"), (1e-5, "0.00001"), (2.5e-7, "0.00000025"), (0.1, "0.1"), (1.0, "1.0")):
        assert _decimal(x) == s and float(s) == x
