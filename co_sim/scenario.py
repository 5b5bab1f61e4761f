"""Scenario files (TOML) and their strict validation.

A scenario names the initial speed, the road, the driver input, ABS on/off and
algorithm, parameter overrides for any FMU, sensor imperfections and the stop
condition. Every key is checked before anything runs: an unknown key, an
unknown `<component>.<variable>`, a value of the wrong type or out of range
(for FMU variables: against min/max in the FMU's modelDescription.xml) or a
missing file raises ScenarioError naming the file, the key and what is allowed.

Example (all keys optional; defaults in brackets)::

    name = "dry asphalt"                 # [file stem]
    description = "..."
    include = ["tuned_gains.toml"]       # parameter files ([parameters]/[scale] only), relative to this file
    system = "../fmus/AbsSystem.ssp"     # [<project>/fmus/AbsSystem.ssp]
    v0_kmh = 100.0                       # initial speed [plant.v0 bound in the SSP]

    [abs]
    enabled = true                       # [SSP binding / FMU start]
    algorithm = "fuzzy"                  # fuzzy | pid | threshold | sliding_mode, or 1..4

    [driver]                             # the Driver FMU (component `driver`)
    mode = 1                             # 1 straight-line brake test, 2 lap [1]
    # mode 1: hold the speed (or coast), ramp the master-cylinder pressure, steering held (or ramped)
    pressure_bar = 100.0                 # -> driver.p_brake [100]
    t_brake = 0.1                        # ramp start [s] -> driver.t_brake [0.1]
    ramp_s = 0.1                         # ramp duration [s] -> driver.t_ramp [0.1]
    steer_deg = 0.0                      # front road-wheel angle [deg] -> driver.steer_hold [0]
    steer_t0 = 0.0                       # steering 0 before this time [s] -> driver.steer_t0 [0]
    steer_ramp = 0.0                     # then linear from 0 to steer_deg over this time [s]
                                         # -> driver.steer_ramp [0]; e.g. trail braking: steer_t0 = t_brake
    hold_speed = false                   # true: drive torque holds v0 until t_brake; false: coast
                                         # (driver.T_drive_max = 0) [false]
    # mode 2 (a lap) instead of the seven keys above:
    #   track_file = "tracks/fsg.csv"    # -> driver.track_file, relative to this file
    #                                    # (CSV s_m,x_m,y_m,w_left_m,w_right_m) [the FMU's resources/fsg.csv]
    # in either mode any other key is a parameter of the Driver FMU by its name, checked against its
    # modelDescription.xml: mu, aggressiveness, brake_ff_gain, lateral_mode, preview_time, ...
    #   mu = 1.5

    [road]
    tire_model = "mf"                    # mf | burckhardt | nn [FMU start]
    reference = "dry_asphalt"            # Burckhardt reference surface [grippiest named surface]
    segments = [{start = 0.0, surface = "dry_asphalt"},
                {start = 30.0, left = "dry_asphalt", right = "ice"}]   # surface: name or friction scale
    # or: checkerboard = {length = 5.0, surfaces = ["dry_asphalt", "snow"], split = true}

    [sensors]
    accel_bias = 0.0                     # added to the accelerometer [m/s2]
    accel_noise = 0.0                    # white-noise standard deviation [m/s2]
    seed = 0                             # noise RNG seed
    wheel_speed_resolution = 0.0         # wheel-speed quantisation step [rad/s], 0 = ideal
    ecu_delay_samples = 0                # extra controller delay in whole samples

    [stop]
    v_min = 0.1                          # [m/s]
    t_max = 20.0                         # [s]
    laps = 1                             # mode 2: stop when driver.lap_count reaches it [1]
                                         # (also the driver's n_laps unless set)

driver.v0 always equals plant.v0 (v0_kmh). A scenario with driver mode 2 is a
lap: its KPIs are the lap KPIs of co_sim.kpi, computed on the track file.

    [output]                             # what is recorded (co_sim.recording); KPIs use every step
    signals = ["plant.v_*", "abs.*"]     # glob patterns on <component>.<variable>, time always [all]
    interval = 0.01                      # s, a whole multiple of the step [every step]
    format = "csv"                       # csv | mat [csv]

    [parameters]                         # any FMU parameter by <component>.<variable>
    "abs.slip_target" = 0.12

    [scale]                              # multiply an FMU parameter's start value
    "plant.m" = 1.2
"""

from __future__ import annotations

import copy
import difflib
import math
import os
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np

from .layout import layout
from .recording import FORMATS, Output, unmatched
from .road import BURCKHARDT, SURFACE_IDS, TIRE_MODELS, RoadError, RoadMap, road_from_dict
from .signals import WHEELS
from .system import System, SystemFileError, default_system_path, load_system, start_value

Value = float | int | bool | str
# set_param(key, component, variable, value): a section key's FMU parameter, range-checked
SetParam = Callable[[str, str, str, Value], None]

ALGORITHMS = {"fuzzy": 1, "pid": 2, "threshold": 3, "sliding_mode": 4}


class ScenarioError(ValueError):
    """A scenario that cannot be run; the message names file, key and what is allowed. An error about one
    key also carries `file`, `key` and `reason` (what is wrong and what is allowed)."""

    def __init__(self, message: str, file: Path | None = None, key: str | None = None,
                 reason: str | None = None) -> None:
        super().__init__(message)
        self.file, self.key, self.reason = file, key, reason

    @classmethod
    def at(cls, file: Path, key: str, reason: str) -> ScenarioError:
        return cls(f"{file}: key '{key}': {reason}", file, key, reason)


# ---------------------------------------------------------------- schema
class Kind(Enum):
    """What a scenario key holds; `_VALIDATORS` has the one check of each."""

    NUMBER = "number"
    INT = "int"
    BOOL = "bool"
    STR = "str"
    LIST_STR = "list_str"           # file names
    PATTERNS = "patterns"           # signal names or glob patterns
    ALGORITHM = "algorithm"         # a name of ALGORITHMS or its number
    SEGMENTS = "segments"           # [[road.segments]] tables
    SURFACES = "surfaces"           # two surfaces or friction scales
    FMU_VALUES = "fmu_values"       # "<component>.<variable>" = value
    FMU_SCALES = "fmu_scales"       # "<component>.<variable>" = factor


@dataclass(frozen=True)
class Key:
    kind: Kind
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    doc: str = ""


SCHEMA: dict[str, Any] = {
    "name": Key(Kind.STR),
    "description": Key(Kind.STR),
    "include": Key(Kind.LIST_STR),
    "system": Key(Kind.STR),
    "v0_kmh": Key(Kind.NUMBER, 0.0, 300.0, lo_open=True, doc="km/h"),
    "abs": {
        "enabled": Key(Kind.BOOL),
        "algorithm": Key(Kind.ALGORITHM),
    },
    "driver": {
        "pressure_bar": Key(Kind.NUMBER, 0.0, 250.0, doc="bar"),
        "t_brake": Key(Kind.NUMBER, 0.0, 60.0, doc="s"),
        "ramp_s": Key(Kind.NUMBER, 0.0, 10.0, doc="s"),
        "steer_deg": Key(Kind.NUMBER, -45.0, 45.0, doc="deg"),
        "steer_t0": Key(Kind.NUMBER, 0.0, 60.0, doc="s"),
        "steer_ramp": Key(Kind.NUMBER, 0.0, 10.0, doc="s"),
        "hold_speed": Key(Kind.BOOL),
        "mode": Key(Kind.INT, 1, 2),
        "track_file": Key(Kind.STR),
    },
    "road": {
        "tire_model": Key(Kind.STR),
        "reference": Key(Kind.STR),
        "segments": Key(Kind.SEGMENTS),
        "checkerboard": {
            "length": Key(Kind.NUMBER, 0.0, 1e4, lo_open=True, doc="m"),
            "surfaces": Key(Kind.SURFACES),
            "split": Key(Kind.BOOL),
            "start": Key(Kind.NUMBER, -1e4, 1e4, doc="m"),
        },
    },
    "sensors": {
        "accel_bias": Key(Kind.NUMBER, -20.0, 20.0, doc="m/s2"),
        "accel_noise": Key(Kind.NUMBER, 0.0, 20.0, doc="m/s2"),
        "seed": Key(Kind.INT, 0, 2**32 - 1),
        "wheel_speed_resolution": Key(Kind.NUMBER, 0.0, 50.0, doc="rad/s"),
        "ecu_delay_samples": Key(Kind.INT, 0, 100),
    },
    "stop": {
        "v_min": Key(Kind.NUMBER, 0.0, 50.0, lo_open=True, doc="m/s"),
        "t_max": Key(Kind.NUMBER, 0.0, 3600.0, lo_open=True, doc="s"),
        "laps": Key(Kind.INT, 1, 1000),
    },
    "output": {
        "signals": Key(Kind.PATTERNS),
        "interval": Key(Kind.NUMBER, 0.0, 3600.0, lo_open=True, doc="s, a whole multiple of the step"),
        "format": Key(Kind.STR),
    },
    "parameters": Key(Kind.FMU_VALUES),
    "scale": Key(Kind.FMU_SCALES),
}
SEGMENT_KEYS = ("start", "surface", "left", "right")
# keys given in other units than their FMU variable: (factor from the SI value, unit)
KEY_UNITS = {"v0_kmh": (3.6, "km/h"), "pressure_bar": (1e-5, "bar"), "steer_deg": (180.0 / math.pi, "deg")}
INCLUDE_KEYS = ("description", "parameters", "scale")

# FMU parameters the sections set; overriding them in [parameters] would be ambiguous.
SECTION_PARAMS = {
    "plant.v0": "v0_kmh",
    "plant.tire_model": "road.tire_model",
    "plant.surface": "road.reference (or the road's surfaces)",
    "abs.abs_enabled": "abs.enabled",
    "abs.algorithm": "abs.algorithm",
    "driver.v0": "v0_kmh",
    "driver.mode": "driver.mode",
    "driver.track_file": "driver.track_file",
    "driver.p_brake": "driver.pressure_bar",
    "driver.t_brake": "driver.t_brake",
    "driver.t_ramp": "driver.ramp_s",
    "driver.steer_hold": "driver.steer_deg",
    "driver.steer_t0": "driver.steer_t0",
    "driver.steer_ramp": "driver.steer_ramp",
}
# [driver] keys of the straight-line brake test (mode 1) and the driver parameters they set
BRAKE_TEST_KEYS = {"pressure_bar": "p_brake", "t_brake": "t_brake", "ramp_s": "t_ramp", "steer_deg": "steer_hold",
                   "steer_t0": "steer_t0", "steer_ramp": "steer_ramp", "hold_speed": "T_drive_max"}


@dataclass(frozen=True)
class Driver:
    """The straight-line brake test that driver mode 1 performs (for reference; the FMU computes it)."""
    pressure: float = 100e5     # Pa
    t_brake: float = 0.1        # s
    ramp: float = 0.1           # s
    steer: float = 0.0          # rad, held from steer_t0 + steer_ramp on
    steer_t0: float = 0.0       # s, steering 0 before it
    steer_ramp: float = 0.0     # s, linear ramp 0 -> steer

    def steer_at(self, t: float) -> float:
        """The Driver FMU's (mode 1) steering at time t."""
        if t < self.steer_t0:
            return 0.0
        if self.steer_ramp > 0.0 and t < self.steer_t0 + self.steer_ramp:
            return self.steer * ((t - self.steer_t0) / self.steer_ramp)
        return self.steer

    def p_master(self, t: float) -> float:
        if t < self.t_brake:
            return 0.0
        if self.ramp <= 0.0 or t >= self.t_brake + self.ramp:
            return self.pressure
        return self.pressure * ((t - self.t_brake) / self.ramp)  # the Driver FMU's (mode 1) arithmetic


@dataclass(frozen=True)
class Lap:
    laps: int                   # stop when driver.lap_count reaches it
    track_file: Path            # the track the driver follows (for the lap KPIs)


@dataclass(frozen=True)
class Sensors:
    accel_bias: float = 0.0
    accel_noise: float = 0.0
    seed: int = 0
    wheel_speed_resolution: float = 0.0
    ecu_delay_samples: int = 0


@dataclass
class Scenario:
    path: Path
    name: str
    description: str
    system: System
    driver: Driver
    road: RoadMap
    road_reference: str | None
    tire_model: int
    sensors: Sensors
    v_stop: float
    t_max: float
    parameters: dict[str, dict[str, Value]]   # final values per component (SSP bindings + scenario)
    raw: dict[str, Any] = field(default_factory=dict)
    lap: Lap | None = None                    # a lap scenario (driver mode 2)
    output: Output = field(default_factory=Output)   # what is recorded, how often, in which format

    @property
    def step(self) -> float:
        if "abs" in self.parameters:
            return float(self.parameters["abs"]["Ts"])
        return float(self.system.step_size or 1e-3)

    @property
    def v0(self) -> float:
        return float(self.parameters["plant"]["v0"])

    @property
    def abs_enabled(self) -> bool:
        return bool(self.parameters.get("abs", {}).get("abs_enabled", False))


# ---------------------------------------------------------------- helpers
def _allowed(keys) -> str:
    return ", ".join(keys)


def _suggest(word: str, options) -> str:
    m = difflib.get_close_matches(word, list(options), n=3, cutoff=0.6)
    return f" (did you mean {', '.join(repr(x) for x in m)}?)" if m else ""


def _is_num(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _range_text(k: Key) -> str:
    lo = "" if k.lo is None else f"{k.lo:g} {'<' if k.lo_open else '<='} "
    hi = "" if k.hi is None else f" <= {k.hi:g}"
    unit = f" [{k.doc}]" if k.doc else ""
    return f"{lo}value{hi}{unit}"


class _Checker:
    def __init__(self, file: Path):
        self.file = file

    def fail(self, key: str, msg: str) -> None:
        raise ScenarioError.at(self.file, key, msg)

    def table(self, d: dict, schema: dict, prefix: str) -> None:
        for k, v in d.items():
            key = f"{prefix}{k}"
            if prefix == "driver." and k not in schema:
                continue  # a Driver FMU parameter by name: checked once the system is loaded
            if k not in schema:
                self.fail(key, f"unknown key{_suggest(k, schema)}; allowed here: {_allowed(schema)}")
            spec = schema[k]
            if isinstance(spec, dict):
                if not isinstance(v, dict):
                    self.fail(key, f"expected a table with keys {_allowed(spec)}")
                self.table(v, spec, key + ".")
            else:
                self.value(v, spec, key)

    def value(self, v: object, k: Key, key: str) -> None:
        _VALIDATORS[k.kind](self, v, k, key)


def _check_number(c: _Checker, v: object, k: Key, key: str) -> None:
    if not _is_num(v) or math.isnan(float(v)):
        c.fail(key, f"expected a number, got {v!r}")
    x = float(v)
    if (k.lo is not None and (x < k.lo or (k.lo_open and x <= k.lo))) or (k.hi is not None and x > k.hi):
        c.fail(key, f"{v!r} is out of range; allowed: {_range_text(k)}")


def _check_int(c: _Checker, v: object, k: Key, key: str) -> None:
    if not (isinstance(v, int) and not isinstance(v, bool)):
        c.fail(key, f"expected an integer, got {v!r}")
    _check_number(c, v, k, key)


def _check_bool(c: _Checker, v: object, k: Key, key: str) -> None:
    if not isinstance(v, bool):
        c.fail(key, f"expected true or false, got {v!r}")


def _check_str(c: _Checker, v: object, k: Key, key: str) -> None:
    if not isinstance(v, str):
        c.fail(key, f"expected a string, got {v!r}")


def _check_list_str(c: _Checker, v: object, k: Key, key: str) -> None:
    if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
        c.fail(key, "expected a list of file names")


def _check_patterns(c: _Checker, v: object, k: Key, key: str) -> None:
    if not isinstance(v, list) or not v or not all(isinstance(x, str) and x for x in v):
        c.fail(key, 'expected a non-empty list of signal names or glob patterns, e.g. ["plant.v_*", "abs.u_valve_*"]')


def _check_algorithm(c: _Checker, v: object, k: Key, key: str) -> None:
    ok = (isinstance(v, str) and v in ALGORITHMS) or (isinstance(v, int) and not isinstance(v, bool)
                                                      and v in ALGORITHMS.values())
    if not ok:
        c.fail(key, f"unknown algorithm {v!r}; allowed: " + ", ".join(f"{n} ({i})" for n, i in ALGORITHMS.items()))


def _check_segments(c: _Checker, v: object, k: Key, key: str) -> None:
    if not isinstance(v, list) or not v:
        c.fail(key, "expected a non-empty list of tables {start = x, surface = ...}")
    for i, s in enumerate(v):
        if not isinstance(s, dict):
            c.fail(f"{key}[{i}]", "expected a table {start = x, surface = ...}")
        for sk in s:
            if sk not in SEGMENT_KEYS:
                c.fail(f"{key}[{i}].{sk}", f"unknown key{_suggest(sk, SEGMENT_KEYS)}; allowed here: "
                                           f"{_allowed(SEGMENT_KEYS)}")


def _check_surfaces(c: _Checker, v: object, k: Key, key: str) -> None:
    if not isinstance(v, list) or len(v) != 2:
        c.fail(key, f"expected two surfaces (names: {_allowed(BURCKHARDT)}, or friction scales)")


def _check_fmu_table(c: _Checker, v: object, k: Key, key: str) -> None:
    if not isinstance(v, dict):  # each entry is checked against the FMU once the system is loaded
        c.fail(key, 'expected a table of "<component>.<variable>" = value')


_VALIDATORS = {
    Kind.NUMBER: _check_number, Kind.INT: _check_int, Kind.BOOL: _check_bool, Kind.STR: _check_str,
    Kind.LIST_STR: _check_list_str, Kind.PATTERNS: _check_patterns, Kind.ALGORITHM: _check_algorithm,
    Kind.SEGMENTS: _check_segments, Kind.SURFACES: _check_surfaces, Kind.FMU_VALUES: _check_fmu_table,
    Kind.FMU_SCALES: _check_fmu_table,
}


def _read_toml(path: Path, key: str, referrer: Path | None) -> dict:
    if not path.is_file():
        if referrer:
            raise ScenarioError.at(referrer, key, f"file not found: {path}")
        raise ScenarioError(f"{path}: {key} file not found")
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{path}: not valid TOML: {e}") from e


# ---------------------------------------------------------------- FMU variables
def _fmu_value(c: _Checker, system: System, key: str, name: str, value: object, base_dir: Path,
               scale: bool = False, section: bool = False) -> tuple[str, str, Value]:
    comp, _, var = name.partition(".")
    if comp not in system.components or not var:
        c.fail(key, f"unknown component '{comp}'{_suggest(comp, system.components)}; allowed: "
                    f"<component>.<variable> with component one of {_allowed(system.components)}")
    variables = system.components[comp].variables
    params = [n for n, v in variables.items() if v.causality == "parameter"]
    if var not in variables or variables[var].causality != "parameter":
        what = "not a parameter" if var in variables else "unknown variable"
        c.fail(key, f"{what} '{var}' of component '{comp}'{_suggest(var, params)}; allowed: the parameters of "
                    f"{system.components[comp].md.modelName}: {_allowed(sorted(params))}")
    if name in SECTION_PARAMS and not section:
        c.fail(key, f"'{name}' is set by the scenario key '{SECTION_PARAMS[name]}'; use that instead")
    sv = variables[var]
    typ = sv.type
    if scale:
        if typ != "Real" or not _is_num(value):
            c.fail(key, f"a scale needs a Real parameter and a number; '{name}' is {typ}, value {value!r}")
        start = system.components[comp].bindings.get(var, sv.start)
        if start is None:
            c.fail(key, f"'{name}' has no start value to scale")
        value = float(start) * float(value)
    if typ == "Real":
        if not _is_num(value) or math.isnan(float(value)):
            c.fail(key, f"expected a number for Real parameter '{name}', got {value!r}")
        value = float(value)
    elif typ in ("Integer", "Enumeration"):
        if not (isinstance(value, int) and not isinstance(value, bool)):
            c.fail(key, f"expected an integer for {typ} parameter '{name}', got {value!r}")
    elif typ == "Boolean":
        if not isinstance(value, bool):
            c.fail(key, f"expected true or false for Boolean parameter '{name}', got {value!r}")
    elif typ == "String":
        if not isinstance(value, str):
            c.fail(key, f"expected a string for String parameter '{name}', got {value!r}")
        if var.endswith("file") or var.endswith("_path"):
            p = Path(value)
            if not p.is_absolute():
                p = (base_dir / p).resolve()
            if not p.is_file():
                c.fail(key, f"file not found: {p} (relative paths are taken from {base_dir})")
            value = str(p)
    if typ in ("Real", "Integer", "Enumeration"):
        _check_fmu_range(c, key, name, sv, float(value))
    return comp, var, value


def _check_fmu_range(c: _Checker, key: str, name: str, sv, x: float, shown: tuple[float, str] | None = None) -> None:
    """x against the FMU's declared range; `shown` = (factor, unit) states it in the key's unit (km/h, bar)."""
    lo = float(sv.min) if sv.min is not None else -math.inf
    hi = float(sv.max) if sv.max is not None else math.inf
    if not (lo <= x <= hi):
        unit = f" [{sv.unit}]" if getattr(sv, "unit", None) else ""
        if shown is not None:
            f, u = shown
            c.fail(key, f"{x * f:.6g} is out of range; allowed: {lo * f:.6g} <= {key.split('.')[-1]} <= "
                        f"{hi * f:.6g} [{u}] ({name} in modelDescription.xml: {lo:g}..{hi:g}{unit})")
        c.fail(key, f"{x:g} is out of range; allowed: {lo:g} <= {name} <= {hi:g}{unit} (modelDescription.xml)")


# ---------------------------------------------------------------- loading
def load_scenario(path: str | os.PathLike, overrides: dict[str, Any] | None = None,
                  system: System | None = None) -> Scenario:
    """Read and validate a scenario file; `overrides` maps dotted keys to values (sweep grids)."""
    p = Path(path)
    data = _read_toml(p, "scenario", None)
    if overrides:
        data = apply_overrides(data, overrides)
    return scenario_from_dict(data, p, system=system)


def apply_overrides(data: dict, overrides: dict[str, Any]) -> dict:
    """Set dotted keys: "abs.enabled", "v0_kmh", "parameters.plant.m" ("parameters."/"scale." take the rest whole)."""
    out = copy.deepcopy(data)
    for dotted, value in overrides.items():
        parts = dotted.split(".")
        if parts[0] in ("parameters", "scale") and len(parts) > 1:
            parts = [parts[0], ".".join(parts[1:])]
        d = out
        for part in parts[:-1]:
            d = d.setdefault(part, {})
            if not isinstance(d, dict):
                reason = f"'{part}' is not a table"
                raise ScenarioError(f"override '{dotted}': {reason}", key=dotted, reason=reason)
        d[parts[-1]] = value
    return out


def scenario_from_dict(data: dict, path: Path, system: System | None = None) -> Scenario:
    """The scenario of a parsed TOML file: keys checked against SCHEMA, then the FMU parameters built up in
    order (the SSP's start values and bindings, include files, [parameters]/[scale], the sections' keys)."""
    path = Path(path)
    base = path.parent
    c = _Checker(path)
    c.table(data, SCHEMA, "")
    system = _system_of(c, data, base, system)
    params = _start_values(system)
    set_param = _param_setter(c, system, params)
    explicit = _parameter_layers(data, path, system, params)
    if "v0_kmh" in data:
        set_param("v0_kmh", "plant", "v0", float(data["v0_kmh"]) / 3.6)
    if "driver" in system.components:
        set_param("v0_kmh", "driver", "v0", float(params["plant"]["v0"]))
    lap = _driver_section(c, system, data, params, explicit, set_param, base)
    ab = data.get("abs", {})
    if "enabled" in ab:
        set_param("abs.enabled", "abs", "abs_enabled", bool(ab["enabled"]))
    if "algorithm" in ab:
        a = ab["algorithm"]
        set_param("abs.algorithm", "abs", "algorithm", ALGORITHMS[a] if isinstance(a, str) else int(a))
    road, reference, tire_model = _road_section(c, path, system, data.get("road", {}), params, set_param)
    driver = _driver_stimulus(c, system, data.get("driver", {}), params)
    se = data.get("sensors", {})
    sensors = Sensors(float(se.get("accel_bias", 0.0)), float(se.get("accel_noise", 0.0)), int(se.get("seed", 0)),
                      float(se.get("wheel_speed_resolution", 0.0)), int(se.get("ecu_delay_samples", 0)))
    st = data.get("stop", {})
    if "abs" in params:
        if "Ts" not in params["abs"]:
            c.fail("system", "the abs component has no parameter Ts (controller period)")
        ts = float(params["abs"]["Ts"])
        if not ts > 0:
            c.fail('parameters."abs.Ts"', f"controller period must be > 0, got {ts}")
    output = _output_section(c, system, data.get("output", {}), float(params["abs"]["Ts"]) if "abs" in params
                             else float(system.step_size or 1e-3))
    return Scenario(
        path=path, name=str(data.get("name", path.stem)), description=str(data.get("description", "")),
        system=system, driver=driver, road=road, road_reference=reference, tire_model=tire_model,
        sensors=sensors, v_stop=float(st.get("v_min", 0.1)), t_max=float(st.get("t_max", 20.0)),
        parameters=params, raw=data, lap=lap, output=output,
    )


def _system_of(c: _Checker, data: dict, base: Path, system: System | None) -> System:
    """The SSP the scenario runs (`system`, or the built AbsSystem.ssp), with the components its sections need."""
    if system is None:
        sys_path = Path(data["system"]) if "system" in data else default_system_path()
        if not sys_path.is_absolute() and "system" in data:
            sys_path = (base / sys_path).resolve()
        if not sys_path.is_file():
            c.fail("system", f"file not found: {sys_path} (build it with `make`, or give the path of an .ssp)")
        try:
            system = load_system(sys_path)
        except SystemFileError as e:
            c.fail("system", str(e))
    if "plant" not in system.components:
        c.fail("system", f"{system.path} has no component 'plant'; it has {_allowed(system.components)}")
    for sect in ("abs", "driver"):
        if sect in data and sect not in system.components:
            c.fail(sect, f"{system.path} has no component '{sect}' for this section; it has "
                         f"{_allowed(system.components)}")
    return system


def _start_values(system: System) -> dict[str, dict[str, Value]]:
    """Every component's parameters: the SSP's bindings, else the modelDescription's start values."""
    params: dict[str, dict[str, Value]] = {n: dict(comp.bindings) for n, comp in system.components.items()}
    for n, comp in system.components.items():
        for v in comp.md.modelVariables:
            if v.causality == "parameter" and v.name not in params[n] and v.start is not None:
                params[n][v.name] = v._python_type(v.start) if v.type != "Boolean" else v.start in ("true", "1")
    return params


def _param_setter(c: _Checker, system: System, params: dict[str, dict[str, Value]]) -> SetParam:
    """set_param(key, component, variable, value): a section key's FMU parameter, range-checked against the
    modelDescription and reported under the scenario key that set it."""
    def set_param(key: str, comp: str, var: str, value: Value) -> None:
        variables = system.components[comp].variables
        if var not in variables:
            c.fail(key, f"the {comp} FMU has no parameter '{var}' that this key sets")
        sv = variables[var]
        if sv.type in ("Real", "Integer"):
            _check_fmu_range(c, key, f"{comp}.{var}", sv, float(value), KEY_UNITS.get(key.split(".")[-1]))
        params[comp][var] = value
    return set_param


def _parameter_layers(data: dict, path: Path, system: System, params: dict[str, dict[str, Value]]) -> set:
    """include files first, then the file's own [parameters]/[scale], into params; returns the (component,
    variable) pairs they set explicitly (a section's key does not override those)."""
    base = path.parent
    layers: list[tuple[str, dict, Path]] = []
    for i, inc in enumerate(data.get("include", [])):
        ip = Path(inc) if Path(inc).is_absolute() else (base / inc)
        idata = _read_toml(ip, f"include[{i}]", path)
        ic = _Checker(ip)
        for k in idata:
            if k not in INCLUDE_KEYS:
                ic.fail(k, f"unknown key{_suggest(k, INCLUDE_KEYS)}; a parameter file may hold only "
                           f"{_allowed(INCLUDE_KEYS)}")
        ic.table(idata, {k: SCHEMA[k] for k in INCLUDE_KEYS if k in SCHEMA}, "")
        layers.append((str(ip), idata, ip.parent))
    layers.append((str(path), data, base))
    for file, d, ldir in layers:
        lc = _Checker(Path(file))
        for name, value in d.get("parameters", {}).items():
            comp, var, val = _fmu_value(lc, system, f'parameters."{name}"', name, value, ldir)
            params[comp][var] = val
        for name, value in d.get("scale", {}).items():
            comp, var, val = _fmu_value(lc, system, f'scale."{name}"', name, value, ldir, scale=True)
            params[comp][var] = val
    return {(comp, var) for _, d, _ in layers for name in (*d.get("parameters", {}), *d.get("scale", {}))
            for comp, _, var in [name.partition(".")]}


def _road_section(c: _Checker, path: Path, system: System, rd: dict, params: dict[str, dict[str, Value]],
                  set_param: SetParam) -> tuple[RoadMap, str | None, int]:
    """[road]: the tyre model, the friction map and its reference surface; the map's scales must stay within
    the plant's mu_* range."""
    if "tire_model" in rd:
        if rd["tire_model"] not in TIRE_MODELS:
            c.fail("road.tire_model", f"unknown tyre model {rd['tire_model']!r}; allowed: {_allowed(TIRE_MODELS)}")
        set_param("road.tire_model", "plant", "tire_model", TIRE_MODELS[rd["tire_model"]])
    try:
        road, reference = road_from_dict(rd)
    except RoadError as e:
        raise ScenarioError.at(path, e.key, e.reason) from e
    tire_model = int(params["plant"].get("tire_model", 1))
    if tire_model == TIRE_MODELS["burckhardt"]:
        ref = reference or road.grippiest_surface() or "dry_asphalt"
        set_param("road.reference", "plant", "surface", SURFACE_IDS[ref])
        reference = ref
    compiled = road.compile(tire_model, reference)
    scales = np.concatenate([compiled.left, compiled.right, [compiled.other] if compiled.cell > 0 else []])
    for w in WHEELS:
        sv = system.components["plant"].variables.get(f"mu_{w}")
        if sv is not None:
            lo = float(sv.min) if sv.min is not None else -math.inf
            hi = float(sv.max) if sv.max is not None else math.inf
            if scales.min() < lo or scales.max() > hi:
                c.fail("road", f"friction scales {scales.min():.3g}..{scales.max():.3g} relative to the reference "
                               f"surface '{compiled.reference}' leave plant.mu_{w} range [{lo:g}, {hi:g}]; "
                               "choose another road.reference")
            break
    return road, reference, tire_model


def _driver_stimulus(c: _Checker, system: System, dr: dict, params: dict[str, dict[str, Value]]) -> Driver:
    """The pedal and steering the car gets: the Driver FMU's parameters when the SSP has one, else [driver]'s
    keys for the master's own stimulus; the pressure within the plant's p_master range."""
    if "driver" in params:
        pd = params["driver"]
        driver = Driver(pressure=float(pd["p_brake"]), t_brake=float(pd["t_brake"]), ramp=float(pd["t_ramp"]),
                        steer=float(pd["steer_hold"]), steer_t0=float(pd.get("steer_t0", 0.0)),
                        steer_ramp=float(pd.get("steer_ramp", 0.0)))
    else:
        driver = Driver(pressure=float(dr.get("pressure_bar", 100.0)) * 1e5, t_brake=float(dr.get("t_brake", 0.1)),
                        ramp=float(dr.get("ramp_s", 0.1)), steer=math.radians(float(dr.get("steer_deg", 0.0))),
                        steer_t0=float(dr.get("steer_t0", 0.0)), steer_ramp=float(dr.get("steer_ramp", 0.0)))
    if "p_master" in system.components["plant"].variables:
        sv = system.components["plant"].variables["p_master"]
        if sv.max is not None and driver.pressure > float(sv.max):
            c.fail("driver.pressure_bar", f"{driver.pressure / 1e5:g} bar exceeds plant.p_master max "
                                          f"{float(sv.max) / 1e5:g} bar (modelDescription.xml)")
    return driver


def _output_section(c: _Checker, system: System, out: dict, step: float) -> Output:
    """[output]: signals (every pattern must match a column), interval (whole steps), format."""
    fmt = out.get("format", "csv")
    if fmt not in FORMATS:
        c.fail("output.format", f"unknown format {fmt!r}; allowed: {_allowed(FORMATS)}")
    n = 1
    if "interval" in out:
        ratio = float(out["interval"]) / step
        n = round(ratio)
        if n < 1 or abs(ratio - n) > 1e-9 * max(1.0, ratio):
            c.fail("output.interval", f"{out['interval']!r} s is not a whole multiple of the step {step:g} s")
    signals = tuple(out.get("signals", ("*",)))
    if "signals" in out:
        names = layout(system).names
        bad = unmatched(names, signals)
        if bad:
            c.fail("output.signals", f"{', '.join(repr(b) for b in bad)} match(es) no signal; the signals are "
                                     "time and <component>.<variable> of the outputs and inputs, e.g. "
                                     f"{', '.join(names[1:4])}")
    return Output(signals, n, fmt)


def _driver_section(c: _Checker, system: System, data: dict, params: dict[str, dict[str, Value]],
                    explicit: set[tuple[str, str]], set_param: SetParam, base: Path) -> Lap | None:
    """[driver] and [stop] laps -> driver parameters; the Lap of a mode-2 scenario (else None)."""
    dr = data.get("driver", {})
    laps = data.get("stop", {}).get("laps")
    if "driver" not in system.components:
        if laps is not None:
            c.fail("stop.laps", f"{system.path} has no component 'driver' to count laps")
        return None
    comp = system.components["driver"]
    mode = int(dr.get("mode", params["driver"].get("mode", 1)))
    set_param("driver.mode", "driver", "mode", mode)
    fixed = SCHEMA["driver"]
    dparams = sorted(n for n, v in comp.variables.items() if v.causality == "parameter")
    for k, v in dr.items():
        if k in fixed:
            continue
        key = f"driver.{k}"
        if k not in dparams:
            c.fail(key, f"unknown key{_suggest(k, [*fixed, *dparams])}; allowed here: {_allowed(fixed)}, or a "
                        f"parameter of the Driver FMU: {_allowed(dparams)}")
        name = f"driver.{k}"
        if name in SECTION_PARAMS:
            c.fail(key, f"'{name}' is set by the scenario key '{SECTION_PARAMS[name]}'; use that instead")
        if ("driver", k) in explicit:
            c.fail(key, f"'{name}' is also set in [parameters]/[scale]; set it in one place")
        _, var, val = _fmu_value(c, system, key, name, v, base)
        params["driver"][var] = val
    if mode == 1:
        for k in ("track_file",):
            if k in dr:
                c.fail(f"driver.{k}", "only for a lap (driver.mode = 2)")
        if laps is not None:
            c.fail("stop.laps", "only for a lap (driver.mode = 2)")
        # the documented defaults, whatever the SSP binds (the default SSP binds the same values)
        defaults = {"pressure_bar": 100.0, "t_brake": 0.1, "ramp_s": 0.1, "steer_deg": 0.0, "steer_t0": 0.0,
                    "steer_ramp": 0.0, "hold_speed": False}
        for k, var in BRAKE_TEST_KEYS.items():
            if k not in dr and var not in comp.variables:
                continue  # a Driver FMU from before the key (steer_t0, steer_ramp): its behaviour is the default
            v = dr.get(k, defaults[k])
            if k == "pressure_bar":
                set_param(f"driver.{k}", "driver", var, float(v) * 1e5)
            elif k == "steer_deg":
                set_param(f"driver.{k}", "driver", var, math.radians(float(v)))
            elif k == "hold_speed":
                if ("driver", var) not in explicit:
                    set_param(f"driver.{k}", "driver", var, start_value(comp, var) if v else 0.0)
            else:
                set_param(f"driver.{k}", "driver", var, float(v))
        return None
    for k in BRAKE_TEST_KEYS:
        if k in dr:
            c.fail(f"driver.{k}", "only for the straight-line brake test (driver.mode = 1); allowed for a lap: "
                                  "mode, track_file, or a parameter of the Driver FMU")
    # the SSP binds T_drive_max = 0 for the coasting brake test; a lap drives with the FMU's limit
    if ("driver", "T_drive_max") not in explicit and "T_drive_max" not in dr:
        params["driver"]["T_drive_max"] = start_value(comp, "T_drive_max")
    laps = int(laps) if laps is not None else 1
    if ("driver", "n_laps") not in explicit and "n_laps" not in dr:
        set_param("stop.laps", "driver", "n_laps", laps)
    if "track_file" in dr:
        _, _, track = _fmu_value(c, system, "driver.track_file", "driver.track_file", dr["track_file"], base,
                                 section=True)
        params["driver"]["track_file"] = track
    else:
        name = str(params["driver"].get("track_file") or "fsg.csv")
        track = name if Path(name).is_absolute() else str(Path(comp.unzip_dir) / "resources" / name)
        if not Path(track).is_file():
            c.fail("driver.track_file", f"no track_file given and the default {track} does not exist")
    return Lap(laps=laps, track_file=Path(track))
