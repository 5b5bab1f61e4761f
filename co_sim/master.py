"""The co-simulation master: runs the components of the SSP at the controller rate.

The system has a component `plant` (the vehicle, continuous states) and any
others (here `driver` and `abs`), connected as the SSP says. Per run each FMU
is instantiated once (or, in sweep workers, an instance kept from the previous
case is fmi2Reset), the scenario's parameters are applied, and the FMUs are
initialised along the signal flow (plant, then the others, each seeing its
sources' initial outputs). Then, with h = abs.Ts and t_k = t0 + k h
(Gauss-Seidel along the signal flow):

  1. the plant's outputs at t_k go to the other components in the order of the
     connections between them (driver before controller: the controller reads
     the driver's master-cylinder pressure of the same step); each steps
     [t_k, t_k+1] and its outputs are computed from the samples at t_k. The
     controller's inputs pass the scenario's sensor imperfections
     (accelerometer bias/noise, wheel-speed quantisation);
  2. their commands (the controller's those of `ecu_delay_samples` samples
     earlier) and the road friction at each wheel's contact patch at t_k are set
     on the plant, which steps [t_k, t_k+1].

Inputs that no connection drives stay at their start values (the plant's
mu_* inputs come from the road map); the master adds no signals of its own.

Row k of the result holds t_k, the plant's outputs at t_k, the other
components' outputs computed from the samples at t_k (Real, Integer and
Boolean, as columns `<component>.<variable>`), and the inputs each FMU was
given for [t_k, t_k+1] (`abs.omega_fl` is what the controller saw,
`plant.u_valve_fl` what the plant got). The run stops at the first t_k where
the speed sqrt(plant.v_x^2 + plant.v_y^2) < v_min, where `driver.lap_count`
reaches the scenario's `[stop] laps`, or at t_max.

Fast path: value references are resolved once; the record array itself is the
I/O buffer (the plant writes its outputs straight into row k+1, the others into
row k, inputs are read from row k, connections are memmoves of contiguous
column blocks), so a step is one fmi2SetReal, one fmi2DoStep and one
fmi2GetReal per FMU (plus the Integer/Boolean outputs), and no Python
dictionaries or allocations.
"""

from __future__ import annotations

import ctypes
import itertools
import math
import time as _time
from collections import deque
from ctypes import byref, c_char_p, c_double, c_int, c_size_t, c_uint, c_void_p
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2CoSimulation,
    fmi2LastSuccessfulTime,
)
from fmpy.fmi2 import defaultCallbacks as _fmpy_callbacks

from .kpi import WHEELBASE, compute_kpis, compute_lap_kpis, read_track
from .scenario import Scenario
from .system import Component, System

STATUS = ["fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal", "fmi2Pending"]
WHEELS = ("fl", "fr", "rl", "rr")


class SimulationError(RuntimeError):
    """An FMU call failed; the message names the FMU, the call, the time and the FMU's log."""


# ------------------------------------------------------------------ logging
# fmpy's native proxy formats the variadic message; it keeps one global target,
# so a single Python logger routes messages by componentEnvironment.
_ROUTES: dict[int, deque] = {}
_ENV_IDS = itertools.count(1)


def _py_logger(env, instance_name, status, category, message) -> None:
    q = _ROUTES.get(env or 0)
    text = message.decode("utf-8", "replace") if message else ""
    cat = category.decode("utf-8", "replace") if category else ""
    if q is not None:
        q.append((int(status), cat, text))
    else:
        name = instance_name.decode("utf-8", "replace") if instance_name else "?"
        print(f"[{STATUS[status] if 0 <= status < len(STATUS) else status}] {name}: {text}")


_LOGGER = fmi2CallbackLoggerTYPE(_py_logger)


def _add_logger_proxy(cb: fmi2CallbackFunctions) -> None:
    try:
        from fmpy.logging import addLoggerProxy
        addLoggerProxy(byref(cb))
    except Exception:  # without the proxy the raw format string is logged
        pass


# ------------------------------------------------------------------ one FMU
def _raw(dll, name: str, argtypes: list) -> ctypes._CFuncPtr:
    f = dll[name]  # a fresh function object: fmpy's own keeps its argtypes
    f.argtypes = argtypes
    f.restype = c_int
    return f


class FmuInstance:
    """One co-simulation FMU: library loaded once per process, raw FMI calls."""

    def __init__(self, comp: Component):
        self.comp = comp
        self.name = comp.name
        self.slave = FMU2Slave(guid=comp.md.guid, unzipDirectory=comp.unzip_dir,
                               modelIdentifier=comp.model_identifier, instanceName=comp.name)
        dll = self.slave.dll
        P = c_void_p
        self.f_instantiate = dll["fmi2Instantiate"]
        self.f_instantiate.argtypes = [c_char_p, c_int, c_char_p, c_char_p, P, c_int, c_int]
        self.f_instantiate.restype = c_void_p
        self.f_free = dll["fmi2FreeInstance"]
        self.f_free.argtypes = [P]
        self.f_free.restype = None
        self.f_setup = _raw(dll, "fmi2SetupExperiment", [P, c_int, c_double, c_double, c_int, c_double])
        self.f_enter = _raw(dll, "fmi2EnterInitializationMode", [P])
        self.f_exit = _raw(dll, "fmi2ExitInitializationMode", [P])
        self.f_terminate = _raw(dll, "fmi2Terminate", [P])
        self.f_reset = _raw(dll, "fmi2Reset", [P])
        self.get_real = _raw(dll, "fmi2GetReal", [P, P, c_size_t, P])
        self.set_real = _raw(dll, "fmi2SetReal", [P, P, c_size_t, P])
        self.get_int = _raw(dll, "fmi2GetInteger", [P, P, c_size_t, P])
        self.set_int = _raw(dll, "fmi2SetInteger", [P, P, c_size_t, P])
        self.get_bool = _raw(dll, "fmi2GetBoolean", [P, P, c_size_t, P])
        self.set_bool = _raw(dll, "fmi2SetBoolean", [P, P, c_size_t, P])
        self.set_string = _raw(dll, "fmi2SetString", [P, P, c_size_t, P])
        self.do_step = _raw(dll, "fmi2DoStep", [P, c_double, c_double, c_int])
        self.get_real_status = _raw(dll, "fmi2GetRealStatus", [P, c_int, P])
        self.env = next(_ENV_IDS)
        self.log: deque = deque(maxlen=400)
        _ROUTES[self.env] = self.log
        self.c: int | None = None
        self.state = "none"      # none | instantiated | initialized | failed
        self.time = 0.0
        self._callbacks: fmi2CallbackFunctions | None = None

    # ---- errors
    def fail(self, call: str, status: int, t: float | None = None, extra: str = "") -> None:
        self.state = "failed"
        when = f" at t = {t:.6g} s" if t is not None else ""
        lines = [f"[{STATUS[s] if 0 <= s < len(STATUS) else s}] {m}" for s, _, m in list(self.log)[-15:]]
        log = ("; FMU log:\n    " + "\n    ".join(lines)) if lines else "; the FMU logged nothing"
        sname = STATUS[status] if 0 <= status < len(STATUS) else str(status)
        raise SimulationError(f"FMU '{self.name}' ({self.comp.model_identifier}): {call} returned {sname}"
                              f"{when}{extra}{log}")

    def check(self, call: str, status: int, t: float | None = None) -> None:
        if status > 1:
            self.fail(call, status, t)

    # ---- life cycle
    def start(self, reuse: bool) -> None:
        """Instantiate, or reuse the previous run's instance (already reset)."""
        self.log.clear()
        if self.c is not None and reuse and self.state == "instantiated":
            return
        self.free()
        cb = fmi2CallbackFunctions()
        cb.logger = _LOGGER
        cb.allocateMemory = _fmpy_callbacks.allocateMemory
        cb.freeMemory = _fmpy_callbacks.freeMemory
        cb.stepFinished = ctypes.cast(None, type(cb.stepFinished))
        cb.componentEnvironment = self.env
        _add_logger_proxy(cb)
        self._callbacks = cb
        uri = Path(self.comp.unzip_dir, "resources").resolve().as_uri()
        c = self.f_instantiate(self.name.encode(), fmi2CoSimulation, self.comp.md.guid.encode(), uri.encode(),
                               ctypes.addressof(cb), 0, 0)
        if not c:
            self.fail("fmi2Instantiate", 3)
        self.c = c
        self.state = "instantiated"

    def finish(self, keep: bool) -> None:
        """After a run: terminate; keep (reset) the instance for the next run or free it."""
        if self.c is None:
            return
        if self.state == "initialized":
            st = self.f_terminate(self.c)
            if st <= 1 and keep and self.f_reset(self.c) <= 1:
                self.state = "instantiated"
                return
        self.free()

    def free(self) -> None:
        if self.c is not None:
            self.f_free(self.c)
            self.c = None
        self.state = "none"

    # ---- typed helpers (initialisation only; the step loop uses raw calls)
    def vr(self, name: str) -> int:
        return int(self.comp.variables[name].valueReference)

    def set_values(self, values: dict[str, object]) -> None:
        for name, value in values.items():
            sv = self.comp.variables[name]
            vr = (c_uint * 1)(sv.valueReference)
            if sv.type == "Real":
                st = self.set_real(self.c, vr, 1, (c_double * 1)(float(value)))
            elif sv.type in ("Integer", "Enumeration"):
                st = self.set_int(self.c, vr, 1, (c_int * 1)(int(value)))
            elif sv.type == "Boolean":
                st = self.set_bool(self.c, vr, 1, (c_int * 1)(1 if value else 0))
            else:
                st = self.set_string(self.c, vr, 1, (c_char_p * 1)(str(value).encode()))
            if st > 1:
                self.fail(f"setting {name} = {value!r}", st)


_POOL: dict[tuple[str, str], FmuInstance] = {}


def _instance(system: System, name: str) -> FmuInstance:
    key = (str(system.path), name)
    inst = _POOL.get(key)
    if inst is None or inst.comp is not system.components[name]:
        if inst is not None:
            inst.free()
        inst = FmuInstance(system.components[name])
        _POOL[key] = inst
    return inst


def release_instances() -> None:
    """Free every pooled instance (sweep workers call it when done)."""
    for inst in _POOL.values():
        inst.free()


# ------------------------------------------------------------------ result
@dataclass
class RunResult:
    data: np.ndarray                 # structured array, one float field per column
    kpis: dict[str, object]
    meta: dict[str, object] = field(default_factory=dict)

    @property
    def columns(self) -> list[str]:
        return list(self.data.dtype.names or ())


@dataclass
class _Comp:
    """Where one component's signals live in a record row (column indices)."""
    name: str
    r_out: list[str]
    bools: list[str]
    ints: list[str]
    r_in: list[str]
    c_out: int = 0
    c_disc: int = 0
    c_in: int = 0
    # (dst input column, src output column, src component) for each connection into this component
    feeds: list[tuple[int, int, str]] = field(default_factory=list)


@dataclass
class _Layout:
    names: list[str]
    comps: dict[str, _Comp]
    order: list[str]          # stepping order of the components other than the plant

    def col(self, name: str) -> int:
        return self.names.index(name)


def _changed_params(comp: Component, values: dict[str, object]) -> dict[str, object]:
    out = {}
    for name, value in values.items():
        sv = comp.variables[name]
        start = sv.start
        if sv.type == "Real":
            same = start is not None and float(start) == float(value)
        elif sv.type in ("Integer", "Enumeration"):
            same = start is not None and int(start) == int(value)
        elif sv.type == "Boolean":
            same = start is not None and (start in ("true", "1")) == bool(value)
        else:
            same = (start or "") == value
        if not same:
            out[name] = value
    return out


def _layout(system: System) -> _Layout:
    """Columns of the record and the Gauss-Seidel order: the plant's outputs at t_k first, then the
    other components in the order of the signal flow between them, then the plant's step."""
    names_c = set(system.components)
    if "plant" not in names_c:
        raise SimulationError(f"{system.path}: the master needs a component 'plant' (the vehicle); this system "
                              f"has {', '.join(sorted(names_c))}")
    for k in system.links:
        for c, v in ((k.src, k.src_var), (k.dst, k.dst_var)):
            sv = system.components[c].variables[v]
            if sv.type != "Real":
                raise SimulationError(f"{system.path}: connection {k.src}.{k.src_var} -> {k.dst}.{k.dst_var} is "
                                      f"not Real ({c}.{v} is {sv.type}); the master connects Real signals only")
        if system.components[k.src].variables[k.src_var].causality != "output" or \
                system.components[k.dst].variables[k.dst_var].causality != "input":
            raise SimulationError(f"{system.path}: connection {k.src}.{k.src_var} -> {k.dst}.{k.dst_var} is not "
                                  "output -> input")
    dsts = [(k.dst, k.dst_var) for k in system.links]
    if len(set(dsts)) != len(dsts):
        raise SimulationError(f"{system.path}: an input is driven by two connections")
    # order of the non-plant components: topological along their connections (SSD order otherwise)
    rest = [n for n in system.components if n != "plant"]
    deps = {n: {k.src for k in system.links if k.dst == n and k.src not in ("plant", n)} for n in rest}
    order: list[str] = []
    while len(order) < len(rest):
        ready = [n for n in rest if n not in order and deps[n] <= set(order)]
        if not ready:
            cyc = sorted(n for n in rest if n not in order)
            raise SimulationError(f"{system.path}: the connections between {', '.join(cyc)} form a loop; the "
                                  "master steps the components one after another along the signal flow")
        order.append(ready[0])
    comps: dict[str, _Comp] = {}
    for n in ["plant", *order]:
        mv = system.components[n].md.modelVariables
        # linked outputs first, in connection order, so that each connection block is contiguous
        linked_out = list(dict.fromkeys(k.src_var for k in system.links if k.src == n))
        r_out = linked_out + [v.name for v in mv if v.causality == "output" and v.type == "Real"
                              and v.name not in linked_out]
        comps[n] = _Comp(n, r_out,
                         [v.name for v in mv if v.causality == "output" and v.type == "Boolean"],
                         [v.name for v in mv if v.causality == "output" and v.type == "Integer"],
                         [v.name for v in mv if v.causality == "input" and v.type == "Real"])
    col = 1
    for n in ["plant", *order]:
        comps[n].c_out = col
        col += len(comps[n].r_out)
    for n in ["plant", *order]:
        comps[n].c_disc = col
        col += len(comps[n].bools) + len(comps[n].ints)
    src_rank = {n: i for i, n in enumerate(["plant", *order])}
    for n in [*order, "plant"]:
        c = comps[n]
        inc = {k.dst_var: k for k in system.links if k.dst == n}
        linked = sorted(inc, key=lambda v: (src_rank[inc[v].src], comps[inc[v].src].r_out.index(inc[v].src_var)))
        c.r_in = linked + [v for v in c.r_in if v not in inc]
        c.c_in = col
        col += len(c.r_in)
        c.feeds = [(c.c_in + i, comps[inc[v].src].c_out + comps[inc[v].src].r_out.index(inc[v].src_var), inc[v].src)
                   for i, v in enumerate(linked)]
    names = ["time"]
    for n in ["plant", *order]:
        names += [f"{n}.{v}" for v in comps[n].r_out]
    for n in ["plant", *order]:
        names += [f"{n}.{v}" for v in comps[n].bools + comps[n].ints]
    for n in [*order, "plant"]:
        names += [f"{n}.{v}" for v in comps[n].r_in]
    if len(set(names)) != len(names) or len(names) != col:
        raise SimulationError("duplicate result column names")
    return _Layout(names, comps, order)


def _runs(feeds: list[tuple[int, int, str]]) -> list[tuple[int, int, int, str]]:
    """Connection copies merged into contiguous blocks: (dst byte offset, src byte offset, bytes, src)."""
    out: list[list] = []
    for dst, src, comp in sorted(feeds):
        if out and out[-1][3] == comp and dst == out[-1][0] // 8 + out[-1][2] // 8 and \
                src == out[-1][1] // 8 + out[-1][2] // 8:
            out[-1][2] += 8
        else:
            out.append([dst * 8, src * 8, 8, comp])
    return [tuple(r) for r in out]


def _vrs(comp: Component, names: list[str]):
    arr = (c_uint * max(1, len(names)))(*[comp.variables[n].valueReference for n in names])
    return arr, ctypes.addressof(arr)


class _Disc:
    """Boolean and Integer outputs of one FMU, recorded per step into an int32 buffer."""

    def __init__(self, comp: Component, bools: list[str], ints: list[str], rows: int):
        self.nb, self.ni = len(bools), len(ints)
        self.buf = np.zeros((rows, max(1, self.nb + self.ni)), dtype=np.int32)
        self.vb, self.vb_a = _vrs(comp, bools)
        self.vi, self.vi_a = _vrs(comp, ints)
        self.base = self.buf.ctypes.data
        self.row = self.buf.shape[1] * 4

    def read(self, f: FmuInstance, k: int, t: float) -> None:
        addr = self.base + k * self.row
        if self.nb:
            st = f.get_bool(f.c, self.vb_a, self.nb, addr)
            if st > 1:
                f.fail("fmi2GetBoolean", st, t)
        if self.ni:
            st = f.get_int(f.c, self.vi_a, self.ni, addr + self.nb * 4)
            if st > 1:
                f.fail("fmi2GetInteger", st, t)


def _start_value(comp: Component, name: str) -> float:
    sv = comp.variables[name]
    return float(sv.start) if sv.start is not None else 0.0


def run(scn: Scenario, reuse_instances: bool = False, compute: bool = True) -> RunResult:
    """Run one scenario; returns the recorded signals, KPIs and run information."""
    system = scn.system
    lay = _layout(system)
    h = scn.step
    t0 = system.start_time
    n_max = int(math.floor(scn.t_max / h + 1e-9)) + 1
    ncol = len(lay.names)
    rec = np.zeros((n_max + 1, ncol), dtype=np.float64)
    rec[:, 0] = t0 + h * np.arange(n_max + 1)
    P = lay.comps["plant"]
    pin_col = {n: P.c_in + i for i, n in enumerate(P.r_in)}
    pout_col = {n: P.c_out + i for i, n in enumerate(P.r_out)}

    # unconnected inputs: the road friction from the road map, everything else at its start value
    road = scn.road.compile(scn.tire_model, scn.road_reference)
    mu_cols = [pin_col.get(f"mu_{w}") for w in WHEELS]
    dyn_road = not road.uniform and all(c is not None for c in mu_cols)
    for name, lc in lay.comps.items():
        fed = {d for d, _, _ in lc.feeds}
        for i, n in enumerate(lc.r_in):
            j = lc.c_in + i
            if j in fed:
                continue
            if name == "plant" and n.startswith("mu_") and n[3:] in WHEELS:
                rec[:, j] = road.left[0]
            else:
                rec[:, j] = _start_value(system.components[name], n)

    sens = scn.sensors
    A = lay.comps.get("abs")
    ain_col = {n: A.c_in + i for i, n in enumerate(A.r_in)} if A else {}
    a_x_col = ain_col.get("a_x")
    w_cols = [ain_col[f"omega_{w}"] for w in WHEELS if f"omega_{w}" in ain_col]
    noisy = a_x_col is not None and (sens.accel_bias != 0.0 or sens.accel_noise > 0.0)
    accel_err = np.full(n_max + 1, sens.accel_bias)
    if sens.accel_noise > 0.0:
        accel_err += np.random.default_rng(sens.seed).normal(0.0, sens.accel_noise, n_max + 1)
    quant = sens.wheel_speed_resolution if w_cols else 0.0
    w0, w1 = (min(w_cols), max(w_cols) + 1) if w_cols else (0, 0)
    if quant > 0.0 and w1 - w0 != len(w_cols):
        raise SimulationError("wheel-speed inputs of the controller are not contiguous")
    delay = sens.ecu_delay_samples
    xcols = [pout_col.get(f"x_{w}") for w in WHEELS]
    ycols = [pout_col.get(f"y_{w}") for w in WHEELS]
    if dyn_road and (None in xcols or None in ycols):
        raise SimulationError("the road map needs the plant outputs x_fl, y_fl, ... x_rr, y_rr")
    road_update = (road.updater(memoryview(rec).cast("B").cast("d"), ncol, xcols, ycols, mu_cols)
                   if dyn_road else None)
    if "v_x" not in pout_col or "v_y" not in pout_col:
        raise SimulationError("the plant has no outputs v_x, v_y (needed for the stop condition)")
    vx_col, vy_col = pout_col["v_x"], pout_col["v_y"]
    v_min2 = scn.v_stop ** 2
    laps = scn.lap.laps if scn.lap is not None else 0
    if laps and ("driver" not in lay.comps or "lap_count" not in lay.comps["driver"].ints):
        raise SimulationError(f"{scn.path}: [stop] laps needs a component 'driver' with the output lap_count")

    insts = {n: _instance(system, n) for n in ["plant", *lay.order]}
    discs = {n: _Disc(insts[n].comp, lay.comps[n].bools, lay.comps[n].ints, n_max + 1) for n in insts}
    plant = insts["plant"]
    ok = False
    wall0 = _time.perf_counter()
    k = 0
    try:
        for f in insts.values():
            f.start(reuse_instances)
            f.check("fmi2SetupExperiment", f.f_setup(f.c, 0, 0.0, t0, 0, 0.0))
            f.set_values(_changed_params(f.comp, scn.parameters[f.name]))
            f.check("fmi2EnterInitializationMode", f.f_enter(f.c))
        base = rec.ctypes.data
        rb = ncol * 8
        memmove = ctypes.memmove
        bufs = []  # keeps the value-reference arrays alive
        stages = []
        for n in lay.order:
            lc, f, dd = lay.comps[n], insts[n], discs[n]
            vi, vi_a = _vrs(f.comp, lc.r_in)
            vo, vo_a = _vrs(f.comp, lc.r_out)
            bufs += [vi, vo]
            stages.append((f, f.c, f.set_real, f.do_step, f.get_real, f.get_bool, f.get_int, vi_a, len(lc.r_in),
                           lc.c_in * 8, vo_a, len(lc.r_out), lc.c_out * 8,
                           tuple((d, s_, nb) for d, s_, nb, _ in _runs(lc.feeds)),
                           dd.nb, dd.ni, dd.vb_a, dd.vi_a, dd.base, dd.row, dd.nb * 4, n == "abs"))
        p_vin, p_vi_a = _vrs(plant.comp, P.r_in)
        p_vout, p_vo_a = _vrs(plant.comp, P.r_out)
        n_pin, n_pout = len(P.r_in), len(P.r_out)
        off_pin, off_pout = P.c_in * 8, P.c_out * 8
        p_runs = _runs(P.feeds)
        # the controller's commands may reach the plant `delay` samples late (ECU delay)
        p_now = tuple((d, s_, nb) for d, s_, nb, src in p_runs if not (delay and src == "abs"))
        p_late = tuple((d, s_, nb) for d, s_, nb, src in p_runs if delay and src == "abs")

        # initialisation along the signal flow; connected plant inputs start at their sources' start values
        for dst, src, comp in P.feeds:
            rec[0, dst] = _start_value(system.components[comp], lay.names[src].split(".", 1)[1])
        plant.check("fmi2SetReal", plant.set_real(plant.c, p_vi_a, n_pin, base + off_pin))
        plant.check("fmi2ExitInitializationMode", plant.f_exit(plant.c))
        plant.state = "initialized"
        plant.check("fmi2GetReal", plant.get_real(plant.c, p_vo_a, n_pout, base + off_pout))
        discs["plant"].read(plant, 0, t0)
        for st_ in stages:
            f, c, _, _, _, _, _, vi_a, n_in, o_in, vo_a, n_out, o_out, runs = st_[:14]
            for d, s_, nb in runs:
                memmove(base + d, base + s_, nb)
            f.check("fmi2SetReal", f.set_real(c, vi_a, n_in, base + o_in))
            f.check("fmi2ExitInitializationMode", f.f_exit(c))
            f.state = "initialized"
            f.check("fmi2GetReal", f.get_real(c, vo_a, n_out, base + o_out))
            discs[f.name].read(f, 0, t0)
        init_row = rec[0].copy()  # outputs after initialisation: the commands before the first delayed ones
        init_addr = init_row.ctypes.data

        p_set, p_step, p_get = plant.set_real, plant.do_step, plant.get_real
        p_getb, p_geti = plant.get_bool, plant.get_int
        pd = discs["plant"]
        pc = plant.c
        p_nb, p_ni, p_vb, p_vi, p_db, p_dr = pd.nb, pd.ni, pd.vb_a, pd.vi_a, pd.base, pd.row
        p_ioff = p_nb * 4
        flat = memoryview(rec).cast("B").cast("d")
        if laps:
            dd = discs["driver"]
            lap_flat = memoryview(dd.buf).cast("B").cast("i")
            lap_stride = dd.buf.shape[1]
            lap_idx = dd.nb + lay.comps["driver"].ints.index("lap_count")
        stages_t = tuple(stages)
        last = n_max - 1
        loop0 = _time.perf_counter()
        for k in range(n_max):
            t = t0 + k * h
            rk = base + k * rb
            # 1. the plant's outputs at t_k -> driver -> controller (Gauss-Seidel), each steps [t_k, t_k+1]
            for (f, c, f_set, f_step, f_get, f_getb, f_geti, vi_a, n_in, o_in, vo_a, n_out, o_out, runs,
                 nb, ni, vb, vi, db, dr, ioff, is_abs) in stages_t:
                for d, s_, nbytes in runs:
                    memmove(rk + d, rk + s_, nbytes)
                if is_abs:
                    if noisy:
                        rec[k, a_x_col] += accel_err[k]
                    if quant > 0.0:
                        rec[k, w0:w1] = np.round(rec[k, w0:w1] / quant) * quant
                st = f_set(c, vi_a, n_in, rk + o_in)
                if st > 1:
                    f.fail("fmi2SetReal", st, t)
                st = f_step(c, t, h, 1)
                if st > 1:
                    f.fail("fmi2DoStep", st, t, _last_ok(f))
                st = f_get(c, vo_a, n_out, rk + o_out)
                if st > 1:
                    f.fail("fmi2GetReal", st, t)
                if nb:
                    st = f_getb(c, vb, nb, db + k * dr)
                    if st > 1:
                        f.fail("fmi2GetBoolean", st, t)
                if ni:
                    st = f_geti(c, vi, ni, db + k * dr + ioff)
                    if st > 1:
                        f.fail("fmi2GetInteger", st, t)
            # 2. commands (the controller's possibly delayed) and road friction -> plant
            for d, s_, nbytes in p_now:
                memmove(rk + d, rk + s_, nbytes)
            if p_late:
                src_row = base + (k - delay) * rb if k >= delay else init_addr
                for d, s_, nbytes in p_late:
                    memmove(rk + d, src_row + s_, nbytes)
            if road_update is not None:
                road_update(k)
            if k == last:
                break
            if k:
                vx, vy = flat[k * ncol + vx_col], flat[k * ncol + vy_col]
                if vx * vx + vy * vy < v_min2:
                    break
            if laps and lap_flat[k * lap_stride + lap_idx] >= laps:
                break
            st = p_set(pc, p_vi_a, n_pin, rk + off_pin)
            if st > 1:
                plant.fail("fmi2SetReal", st, t)
            st = p_step(pc, t, h, 1)
            if st > 1:
                plant.fail("fmi2DoStep", st, t, _last_ok(plant))
            st = p_get(pc, p_vo_a, n_pout, rk + rb + off_pout)
            if st > 1:
                plant.fail("fmi2GetReal", st, t + h)
            if p_nb:
                st = p_getb(pc, p_vb, p_nb, p_db + (k + 1) * p_dr)
                if st > 1:
                    plant.fail("fmi2GetBoolean", st, t + h)
            if p_ni:
                st = p_geti(pc, p_vi, p_ni, p_db + (k + 1) * p_dr + p_ioff)
                if st > 1:
                    plant.fail("fmi2GetInteger", st, t + h)
        n = k + 1
        loop_s = _time.perf_counter() - loop0
        wall = _time.perf_counter() - wall0
        ok = True
        del bufs, p_vin, p_vout
    finally:
        for f in reversed(list(insts.values())):
            try:
                f.finish(keep=reuse_instances and ok)
            except Exception:
                f.free()
    out = rec[:n]
    for name, dd in discs.items():
        nd = dd.nb + dd.ni
        if nd:
            c0 = lay.comps[name].c_disc
            out[:, c0:c0 + nd] = dd.buf[:n, :nd]
    data = np.ascontiguousarray(out).view(np.dtype([(nm, "f8") for nm in lay.names])).reshape(n)
    pa = scn.parameters.get("abs", {})
    meta = {
        "scenario": scn.name,
        "description": scn.description,
        "scenario_file": str(scn.path),
        "system": str(system.path),
        "components": ["plant", *lay.order],
        "step_size": h,
        "steps": n - 1,
        "simulated_s": (n - 1) * h,
        "wall_s": wall,
        "loop_s": loop_s,
        "init_s": loop0 - wall0,
        "real_time_factor": ((n - 1) * h / wall) if wall > 0 else math.inf,
        "abs_enabled": scn.abs_enabled,
        "v_stop": scn.v_stop,
        "road_reference": road.reference,
        "tire_model": scn.tire_model,
        "wheel_radius": float(scn.parameters["plant"].get("R_wheel", pa.get("r_wheel", 0.229))),
        "slip_target": pa.get("slip_target"),
        "sensors": dict(vars(scn.sensors)),
        "parameters": _changed_all(scn),
    }
    if scn.lap is not None:
        meta["lap"] = {"laps": scn.lap.laps, "track_file": str(scn.lap.track_file)}
    kpis: dict[str, object] = {}
    if compute:
        if scn.lap is not None:
            kpis = compute_lap_kpis(data, read_track(scn.lap.track_file), laps=scn.lap.laps)
        else:
            kpis = compute_kpis(data, v_stop=scn.v_stop,
                                wheelbase=float(scn.parameters["plant"].get("wheelbase", WHEELBASE)))
    return RunResult(data, kpis, meta)


def _changed_all(scn: Scenario) -> dict[str, dict[str, object]]:
    return {c: _changed_params(scn.system.components[c], vals) for c, vals in scn.parameters.items()}


def _last_ok(f: FmuInstance) -> str:
    v = c_double(math.nan)
    try:
        if f.get_real_status(f.c, fmi2LastSuccessfulTime, ctypes.addressof(v)) <= 1 and not math.isnan(v.value):
            return f" (last successful time {v.value:.6g} s)"
    except Exception:
        pass
    return ""
