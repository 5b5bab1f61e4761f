"""Write the system file fmus/AbsSystem.ssp (SSP 1.0).

The archive holds `SystemStructure.ssd` at its root and the FMUs under
`resources/`. The SSD keeps to the subset that independent importers read
(fmpy's SSP reader, libcosim): components with declared, typed connectors
(`ssc:Real` ...), component-to-component connections only (no system-level
connectors), component-level parameter bindings with inline
`ssv:ParameterSet`s that all carry the same set name (Ecos applies one named
set), and a DefaultExperiment carrying the OSP fixed-step annotation with the
controller period as base step. OMSimulator needs its own annotation on the
system (`org.openmodelica`: `oms:SimulationInformation` with a fixed-step
master, the same step and the plant's tolerance); without it it cannot import
the system. It reads the elements by their literal prefixes (`ssc:`, `oms:`)
and only the first `ssc:Annotation` of the system, so it is the only one there.

Wiring (names are the FMU interface contract):
  plant.omega_* / a_x / p_*            ->  abs.omega_* / a_x / p_*      (sensors)
  plant.yaw_rate / a_y                 ->  abs.yaw_rate / a_y           (IMU)
  abs.u_valve_*                        ->  plant.u_valve_*              (valve commands)
  plant.x / y / psi / v_x / s          ->  driver.x / y / psi / v_x / s (driver's view of the car)
  driver.p_master                      ->  plant.p_master, abs.p_master
  driver.steer                         ->  plant.steer, abs.steer       (steering sensor)
  driver.T_drive_rl / T_drive_rr       ->  plant.T_drive_rl / T_drive_rr
The road friction inputs plant.mu_* are fed by the master from the road map.

The system holds the driver whenever fmus/Driver.fmu exists. Its bindings make
the SSP alone the default straight-line stop of scenarios/default.toml: mode 1 (brake test),
v0 = plant.v0 = 100 km/h, a 100 bar master-pressure ramp over 0.1 s from
t = 0.1 s, steering held at 0, and T_drive_max = 0 so that the car coasts
before the brake (the master's straight-line stops have always coasted; the
driver's speed hold is the scenario option `driver.hold_speed`). Lap scenarios
set mode 2 and the track.
"""

from __future__ import annotations

import argparse
import io
import os
import zipfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from decimal import Decimal
from pathlib import Path
from xml.sax.saxutils import quoteattr

from fmpy import read_model_description

from .results import atomic_write_bytes
from .signals import COMMAND_SIGNALS, DRIVER_SIGNALS, IMU_SIGNALS, PLANT_TO_DRIVER, SENSOR_SIGNALS

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    "oms": "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd",
}
V0_DEFAULT = 100.0 / 3.6
# the straight-line stop of scenarios/default.toml, as driver mode 1 (see the module docstring)
DRIVER_BINDINGS: dict[str, float | int] = {"mode": 1, "v0": V0_DEFAULT, "t_brake": 0.1, "p_brake": 100e5,
                                           "t_ramp": 0.1, "steer_hold": 0.0, "T_drive_max": 0.0}

Value = float | int | bool | str
PARAMETER_SET = "default"


@dataclass
class ComponentSpec:
    name: str
    fmu_path: Path
    connectors: list[tuple[str, str, str]]  # (variable, kind, ssc type)
    parameters: dict[str, tuple[str, Value]] = field(default_factory=dict)  # name -> (type, value)

    @property
    def source(self) -> str:
        return f"resources/{self.fmu_path.name}"


@dataclass
class Connection:
    start_element: str
    start_connector: str
    end_element: str
    end_connector: str


def _fmt(typ: str, value: Value) -> str:
    if typ == "Boolean":
        return "true" if value else "false"
    if typ == "Integer":
        return str(int(value))
    if typ == "Real":
        return repr(float(value))
    return str(value)


def _decimal(x: float) -> str:
    """x as an xs:decimal (no exponent), as OMSimulator's schema types its step and tolerance."""
    return format(Decimal(repr(float(x))), "f")


def ssd_xml(name: str, components: Iterable[ComponentSpec], connections: Iterable[Connection],
            start_time: float, stop_time: float, step_size: float, tolerance: float = 1e-4) -> str:
    """The SystemStructure.ssd text."""
    out = io.StringIO()
    w = out.write
    w('<?xml version="1.0" encoding="UTF-8"?>\n')
    xmlns = " ".join(f'xmlns:{k}="{v}"' for k, v in NS.items())
    w(f'<ssd:SystemStructureDescription {xmlns} version="1.0" name={quoteattr(name)} generationTool="co_sim">\n')
    w(f'  <ssd:System name={quoteattr(name)} description="ABS co-simulation: plant, ABS controller, driver">\n')
    w("    <ssd:Elements>\n")
    for c in components:
        w(f'      <ssd:Component name={quoteattr(c.name)} type="application/x-fmu-sharedlibrary" '
          f'source={quoteattr(c.source)}>\n')
        w("        <ssd:Connectors>\n")
        for var, kind, typ in c.connectors:
            w(f'          <ssd:Connector name={quoteattr(var)} kind="{kind}"><ssc:{typ}/></ssd:Connector>\n')
        w("        </ssd:Connectors>\n")
        if c.parameters:
            w("        <ssd:ParameterBindings>\n          <ssd:ParameterBinding>\n            <ssd:ParameterValues>\n")
            # one set name for all components: Ecos merges inline sets by name and applies one at init
            w(f'              <ssv:ParameterSet version="1.0" name={quoteattr(PARAMETER_SET)}>\n')
            w("                <ssv:Parameters>\n")
            for pname, (typ, value) in c.parameters.items():
                w(f'                  <ssv:Parameter name={quoteattr(pname)}><ssv:{typ} '
                  f'value={quoteattr(_fmt(typ, value))}/></ssv:Parameter>\n')
            w("                </ssv:Parameters>\n              </ssv:ParameterSet>\n")
            w("            </ssd:ParameterValues>\n          </ssd:ParameterBinding>\n")
            w("        </ssd:ParameterBindings>\n")
        w("      </ssd:Component>\n")
    w("    </ssd:Elements>\n    <ssd:Connections>\n")
    for k in connections:
        w(f'      <ssd:Connection startElement={quoteattr(k.start_element)} '
          f'startConnector={quoteattr(k.start_connector)} endElement={quoteattr(k.end_element)} '
          f'endConnector={quoteattr(k.end_connector)}/>\n')
    w("    </ssd:Connections>\n")
    w('    <ssd:Annotations>\n      <ssc:Annotation type="org.openmodelica">\n        <oms:Annotations>\n')
    w(f'          <oms:SimulationInformation><oms:FixedStepMaster description="oms-ma" '
      f'stepSize="{_decimal(step_size)}" relativeTolerance="{_decimal(tolerance)}"/></oms:SimulationInformation>\n')
    w("        </oms:Annotations>\n      </ssc:Annotation>\n    </ssd:Annotations>\n  </ssd:System>\n")
    w(f'  <ssd:DefaultExperiment startTime="{start_time!r}" stopTime="{stop_time!r}">\n')
    w('    <ssd:Annotations>\n      <ssc:Annotation type="com.opensimulationplatform">\n')
    w(f'        <osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="{step_size!r}"/></osp:Algorithm>\n')
    w("      </ssc:Annotation>\n    </ssd:Annotations>\n  </ssd:DefaultExperiment>\n")
    w("</ssd:SystemStructureDescription>\n")
    return out.getvalue()


def write_ssp(path: str | os.PathLike, name: str, components: list[ComponentSpec], connections: list[Connection],
              start_time: float = 0.0, stop_time: float = 5.0, step_size: float = 1e-3,
              tolerance: float = 1e-4) -> None:
    """Write the SSP archive atomically (SSD at the root, FMUs under resources/)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("SystemStructure.ssd", ssd_xml(name, components, connections, start_time, stop_time, step_size,
                                                   tolerance))
        for c in components:
            zf.write(c.fmu_path, c.source)
    atomic_write_bytes(path, buf.getvalue())


def _kind(v) -> str | None:
    if v.causality in ("input", "output"):
        return v.causality
    if v.causality == "parameter":
        return "parameter"
    if v.causality == "calculatedParameter":
        return "calculatedParameter"
    return None


def component_spec(name: str, fmu: Path, parameters: Mapping[str, Value] | None = None) -> ComponentSpec:
    """Connectors for every input and output of the FMU and for each bound parameter."""
    md = read_model_description(str(fmu))
    by_name = {v.name: v for v in md.modelVariables}
    bound: dict[str, tuple[str, Value]] = {}
    for pname, value in (parameters or {}).items():
        v = by_name.get(pname)
        if v is None or v.causality != "parameter":
            raise ValueError(f"{fmu}: '{pname}' is not a parameter of {md.modelName}")
        bound[pname] = (v.type, value)
    conns = [(v.name, _kind(v), v.type) for v in md.modelVariables
             if v.causality in ("input", "output") or v.name in bound]
    return ComponentSpec(name, Path(fmu), conns, bound)


def default_connections(specs: Mapping[str, ComponentSpec]) -> list[Connection]:
    have = {n: {c[0]: c[1] for c in s.connectors} for n, s in specs.items()}

    def link(a: str, av: str, b: str, bv: str) -> Connection:
        if have[a].get(av) != "output" or have[b].get(bv) != "input":
            raise ValueError(f"cannot connect {a}.{av} -> {b}.{bv}: the FMUs do not declare "
                             f"that output and input (the wiring in co_sim/signals.py)")
        return Connection(a, av, b, bv)

    conns = [link("plant", s, "abs", s) for s in SENSOR_SIGNALS]
    conns += [link("plant", s, "abs", s) for s in IMU_SIGNALS if have["abs"].get(s) == "input"]
    conns += [link("abs", s, "plant", s) for s in COMMAND_SIGNALS]
    if "driver" in specs:
        conns += [link("plant", s, "driver", s) for s in PLANT_TO_DRIVER]
        for sig, targets in DRIVER_SIGNALS.items():
            conns += [link("driver", sig, t, sig) for t in targets if t != "abs" or have["abs"].get(sig) == "input"]
    return conns


def build_system(fmu_dir: str | os.PathLike = "fmus", out: str | os.PathLike | None = None,
                 with_driver: bool | None = None) -> Path:
    """Build fmus/AbsSystem.ssp from the FMUs in fmu_dir. with_driver: None = include
    Driver.fmu when it exists, True = require it, False = plant and controller only."""
    fmu_dir = Path(fmu_dir)
    out = Path(out) if out is not None else fmu_dir / "AbsSystem.ssp"
    files = {"plant": fmu_dir / "VehiclePlant.fmu", "abs": fmu_dir / "AbsController.fmu",
             "driver": fmu_dir / "Driver.fmu"}
    for n in ("plant", "abs"):
        if not files[n].is_file():
            raise FileNotFoundError(f"{files[n]} not found: build the FMUs first (make fmus)")
    abs_md = read_model_description(str(files["abs"]))
    ts_var = next((v for v in abs_md.modelVariables if v.name == "Ts"), None)
    ts = float(ts_var.start) if ts_var is not None and ts_var.start is not None else 1e-3
    plant_exp = read_model_description(str(files["plant"])).defaultExperiment
    rtol = float(plant_exp.tolerance) if plant_exp is not None and plant_exp.tolerance else 1e-4
    specs = {
        "plant": component_spec("plant", files["plant"], {"v0": V0_DEFAULT}),
        "abs": component_spec("abs", files["abs"], {"Ts": ts, "abs_enabled": True}),
    }
    if with_driver is None:
        with_driver = files["driver"].is_file()
    if with_driver:
        if not files["driver"].is_file():
            raise FileNotFoundError(f"{files['driver']} not found: build it first (make fmus)")
        specs["driver"] = component_spec("driver", files["driver"], DRIVER_BINDINGS)
    write_ssp(out, "AbsSystem", list(specs.values()), default_connections(specs), 0.0, 5.0, ts, rtol)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="co_sim build-ssp", description="write fmus/AbsSystem.ssp from the built FMUs")
    ap.add_argument("--fmus", default="fmus", help="folder with VehiclePlant.fmu and AbsController.fmu")
    ap.add_argument("--out", default=None, help="output .ssp (default FMUS/AbsSystem.ssp)")
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--with-driver", dest="with_driver", action="store_const", const=True, default=None,
                   help="require fmus/Driver.fmu as component 'driver' (default: included when it exists)")
    g.add_argument("--no-driver", dest="with_driver", action="store_const", const=False,
                   help="plant and controller only")
    a = ap.parse_args(argv)
    path = build_system(a.fmus, a.out, a.with_driver)
    print(f"wrote {path}")
    return 0
