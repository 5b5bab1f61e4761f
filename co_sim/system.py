"""Read the system (SSP) the master runs: components, wiring, parameter bindings.

The SSD is parsed with fmpy's SSP reader (`fmpy.ssp.ssd.read_ssd`, schema
validated); the master does not use fmpy's `simulate_ssp`. Connections are
taken from the SSD's connection list as written (fmpy's `get_connections`
helper is not used: it pairs unconnected inputs with the previous connection).
Each FMU is extracted once per process and reused across runs (`load_system`
caches by path and modification time), which is what sweep workers rely on.
"""

from __future__ import annotations

import atexit
import functools
import os
import shutil
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.model_description import ModelDescription, ScalarVariable
from fmpy.ssp.ssd import read_ssd
from lxml import etree

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription"}

Value = float | int | bool | str


class SystemFileError(RuntimeError):
    """The SSP system file cannot be used (missing, invalid, references missing FMUs)."""


@dataclass
class Component:
    name: str
    source: str                      # path inside the SSP
    unzip_dir: str                   # extracted FMU
    md: ModelDescription
    bindings: dict[str, Value] = field(default_factory=dict)

    @functools.cached_property
    def variables(self) -> dict[str, ScalarVariable]:
        return {v.name: v for v in self.md.modelVariables}

    @functools.cached_property
    def starts(self) -> dict[str, object]:
        """Start values parsed once (None when a variable has none): Real float, Integer/Enumeration int,
        Boolean bool, String str."""
        out: dict[str, object] = {}
        for v in self.md.modelVariables:
            st = v.start
            if st is None:
                out[v.name] = None if v.type != "String" else ""
            elif v.type == "Real":
                out[v.name] = float(st)
            elif v.type in ("Integer", "Enumeration"):
                out[v.name] = int(st)
            elif v.type == "Boolean":
                out[v.name] = st in ("true", "1")
            else:
                out[v.name] = st
        return out

    @property
    def model_identifier(self) -> str:
        return self.md.coSimulation.modelIdentifier


def start_value(comp: Component, name: str) -> float:
    """A numeric variable's start value as a float (0 when it declares none)."""
    sv = comp.variables[name]
    return float(sv.start) if sv.start is not None else 0.0


@dataclass(frozen=True)
class Link:
    src: str
    src_var: str
    dst: str
    dst_var: str


@dataclass
class System:
    path: Path
    name: str
    components: dict[str, Component]
    links: list[Link]
    start_time: float = 0.0
    stop_time: float | None = None
    step_size: float | None = None

    def variable(self, comp: str, var: str) -> ScalarVariable:
        return self.components[comp].variables[var]



def _convert(typ: str | None, text: str | None) -> Value:
    if text is None:
        raise SystemFileError(f"parameter value missing (type {typ})")
    if typ == "Real":
        return float(text)
    if typ in ("Integer", "Enumeration"):
        return int(text)
    if typ == "Boolean":
        return text.strip().lower() in ("true", "1")
    return text


def _default_experiment(ssp: Path) -> tuple[float, float | None, float | None]:
    with zipfile.ZipFile(ssp) as zf:
        root = etree.fromstring(zf.read("SystemStructure.ssd"))
    de = root.find("ssd:DefaultExperiment", NS)
    if de is None:
        return 0.0, None, None
    start = float(de.get("startTime", 0.0))
    stop = float(de.get("stopTime")) if de.get("stopTime") is not None else None
    step = None
    for el in de.iter():
        if isinstance(el.tag, str) and el.tag.endswith("FixedStepAlgorithm") and el.get("baseStepSize"):
            step = float(el.get("baseStepSize"))
    return start, stop, step


_CACHE: dict[tuple[str, float], System] = {}
_TMPDIRS: list[str] = []


def _cleanup() -> None:
    for d in _TMPDIRS:
        shutil.rmtree(d, ignore_errors=True)


atexit.register(_cleanup)


def load_system(path: str | os.PathLike) -> System:
    """Read the SSP (cached per process by path and mtime; FMUs extracted once)."""
    p = Path(path).resolve()
    if not p.is_file():
        raise SystemFileError(f"{path}: system file not found (build it with `make` or `python -m co_sim build-ssp`)")
    key = (str(p), p.stat().st_mtime)
    if key in _CACHE:
        return _CACHE[key]
    try:
        ssd = read_ssd(str(p), validate=True)
    except Exception as e:  # lxml/schema errors carry the detail
        raise SystemFileError(f"{path}: not a valid SSP 1.0 file: {e}") from e
    tmp = tempfile.mkdtemp(prefix="co_sim_ssp_")
    _TMPDIRS.append(tmp)
    comps: dict[str, Component] = {}
    with zipfile.ZipFile(p) as zf:
        names = set(zf.namelist())
        for el in ssd.system.elements:
            if not hasattr(el, "source") or el.source is None:
                continue
            if el.source not in names:
                raise SystemFileError(f"{path}: component '{el.name}' refers to '{el.source}', not in the archive")
            fmu_file = Path(tmp) / el.name / Path(el.source).name
            fmu_file.parent.mkdir(parents=True)
            with zf.open(el.source) as src, open(fmu_file, "wb") as dst:
                shutil.copyfileobj(src, dst)
            unzip = extract(str(fmu_file), unzipdir=str(Path(tmp) / el.name / "fmu"))
            md = read_model_description(str(unzip))
            if md.coSimulation is None:
                raise SystemFileError(f"{path}: component '{el.name}' ({el.source}) is not a co-simulation FMU")
            comp = Component(el.name, el.source, str(unzip), md)
            known = comp.variables
            for b in el.parameterBindings:
                for pset in b.parameterValues:
                    for prm in pset.parameters:
                        name = (b.prefix or "") + prm.name
                        if name not in known:
                            raise SystemFileError(f"{path}: parameter binding of '{el.name}' names '{name}', "
                                               f"which {md.modelName} does not have")
                        comp.bindings[name] = _convert(prm.type, prm.value)
            comps[el.name] = comp
    links = []
    for c in ssd.system.connections:
        for elem, conn in ((c.startElement, c.startConnector), (c.endElement, c.endConnector)):
            if elem not in comps:
                raise SystemFileError(f"{path}: connection refers to element '{elem}', not a component "
                                   f"(system-level connectors are not supported)")
            if conn not in comps[elem].variables:
                raise SystemFileError(f"{path}: connection refers to '{elem}.{conn}', which does not exist")
        links.append(Link(c.startElement, c.startConnector, c.endElement, c.endConnector))
    start, stop, step = _default_experiment(p)
    system = System(p, ssd.name or p.stem, comps, links, start, stop, step)
    _CACHE[key] = system
    return system


def default_system_path() -> Path:
    """$CO_SIM_SSP if set, else fmus/AbsSystem.ssp of the project (the package's parent folder)."""
    env = os.environ.get("CO_SIM_SSP")
    return Path(env) if env else Path(__file__).resolve().parent.parent / "fmus" / "AbsSystem.ssp"
