"""The co-simulation master: runs the SSP's plant and controller at the controller rate.

Per run each FMU is instantiated once (or, in sweep workers, an instance kept
from the previous case is fmi2Reset), the scenario's parameters are applied,
and the FMUs are initialised. Then, with h = abs.Ts and t_k = t0 + k h
(Gauss-Seidel along the signal flow):

  1. the plant's outputs at t_k go to the controller's inputs (through the
     scenario's sensor imperfections: accelerometer bias/noise, wheel-speed
     quantisation); the driver's master-cylinder pressure at t_k as well;
  2. the controller steps [t_k, t_k+1]; its outputs are the commands computed
     from the samples at t_k;
  3. those commands (or those of `ecu_delay_samples` samples earlier) and the
     road friction at each wheel's contact patch at t_k are set on the plant,
     which steps [t_k, t_k+1].

Row k of the result holds t_k, the plant's outputs at t_k, the controller's
outputs computed from the samples at t_k, and the inputs each FMU was given for
[t_k, t_k+1] (`abs.omega_fl` is what the controller saw, `plant.u_valve_fl` what
the plant got). The run stops at the first t_k where the speed
sqrt(plant.v_x^2 + plant.v_y^2) < v_min, or at
t_max.

Fast path: value references are resolved once; the record array itself is the
I/O buffer (the plant writes its outputs straight into row k+1, inputs are read
from row k), so a step is one fmi2SetReal, one fmi2DoStep and one fmi2GetReal
per FMU (plus the controller's Boolean outputs), two memmoves, and no Python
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

from .kpi import compute_kpis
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
class _Layout:
    names: list[str]
    p_out: list[str]
    a_out: list[str]
    p_bool: list[str]
    p_int: list[str]
    a_bool: list[str]
    a_int: list[str]
    a_in: list[str]
    p_in: list[str]
    n_sens: int       # first n_sens of p_out feed the first n_sens of a_in
    n_cmd: int        # first n_cmd of a_out feed the first n_cmd of p_in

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
    extra = sorted(set(system.components) - {"plant", "abs"})
    if extra or not {"plant", "abs"} <= set(system.components):
        raise SimulationError(f"{system.path}: the master runs systems of components 'plant' and 'abs'; this one "
                              f"has {', '.join(sorted(system.components))} (a driver component is not supported yet)")
    plant, ctrl = system.components["plant"], system.components["abs"]
    pv, av = plant.md.modelVariables, ctrl.md.modelVariables
    p_real_out = [v.name for v in pv if v.causality == "output" and v.type == "Real"]
    a_real_out = [v.name for v in av if v.causality == "output" and v.type == "Real"]
    p_bool = [v.name for v in pv if v.causality == "output" and v.type == "Boolean"]
    p_int = [v.name for v in pv if v.causality == "output" and v.type == "Integer"]
    a_bool = [v.name for v in av if v.causality == "output" and v.type == "Boolean"]
    a_int = [v.name for v in av if v.causality == "output" and v.type == "Integer"]
    a_inputs = [v.name for v in av if v.causality == "input" and v.type == "Real"]
    p_inputs = [v.name for v in pv if v.causality == "input" and v.type == "Real"]
    sens = [(k.src_var, k.dst_var) for k in system.links if k.src == "plant" and k.dst == "abs"]
    cmds = [(k.src_var, k.dst_var) for k in system.links if k.src == "abs" and k.dst == "plant"]
    for src, dst in sens + cmds:
        if src not in p_real_out + a_real_out or dst not in a_inputs + p_inputs:
            raise SimulationError(f"{system.path}: connection {src} -> {dst} is not Real output -> Real input; "
                                  "the master supports Real plant/controller connections")
    if len({s for s, _ in sens}) != len(sens) or len({s for s, _ in cmds}) != len(cmds):
        raise SimulationError(f"{system.path}: one output feeds two inputs; not supported by the master")
    p_out = [s for s, _ in sens] + [n for n in p_real_out if n not in {s for s, _ in sens}]
    a_in = [d for _, d in sens] + [n for n in a_inputs if n not in {d for _, d in sens}]
    a_out = [s for s, _ in cmds] + [n for n in a_real_out if n not in {s for s, _ in cmds}]
    p_in = [d for _, d in cmds] + [n for n in p_inputs if n not in {d for _, d in cmds}]
    names = (["time"] + [f"plant.{n}" for n in p_out] + [f"abs.{n}" for n in a_out]
             + [f"plant.{n}" for n in p_bool + p_int] + [f"abs.{n}" for n in a_bool + a_int]
             + [f"abs.{n}" for n in a_in] + [f"plant.{n}" for n in p_in])
    if len(set(names)) != len(names):
        raise SimulationError("duplicate result column names")
    return _Layout(names, p_out, a_out, p_bool, p_int, a_bool, a_int, a_in, p_in, len(sens), len(cmds))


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
    c_pout = 1
    c_aout = c_pout + len(lay.p_out)
    c_pdisc = c_aout + len(lay.a_out)
    c_adisc = c_pdisc + len(lay.p_bool) + len(lay.p_int)
    c_ain = c_adisc + len(lay.a_bool) + len(lay.a_int)
    c_pin = c_ain + len(lay.a_in)
    ain_col = {n: c_ain + i for i, n in enumerate(lay.a_in)}
    pin_col = {n: c_pin + i for i, n in enumerate(lay.p_in)}
    pout_col = {n: c_pout + i for i, n in enumerate(lay.p_out)}

    # master-driven inputs: driver, road, everything else unconnected at its start value
    drv = scn.driver
    p_master = drv.p_master_array(rec[:, 0])
    road = scn.road.compile(scn.tire_model, scn.road_reference)
    mu_cols = [pin_col.get(f"mu_{w}") for w in WHEELS]
    dyn_road = not road.uniform and all(c is not None for c in mu_cols)
    for comp, names, col in (("abs", lay.a_in[lay.n_sens:], ain_col), ("plant", lay.p_in[lay.n_cmd:], pin_col)):
        for n in names:
            if n == "p_master":
                rec[:, col[n]] = p_master
            elif n == "steer":
                rec[:, col[n]] = drv.steer
            elif n.startswith("mu_") and n[3:] in WHEELS:
                rec[:, col[n]] = road.left[0]
            else:
                sv = system.components[comp].variables[n]
                rec[:, col[n]] = float(sv.start) if sv.start is not None else 0.0

    sens = scn.sensors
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

    plant = _instance(system, "plant")
    ctrl = _instance(system, "abs")
    pdisc = _Disc(plant.comp, lay.p_bool, lay.p_int, n_max + 1)
    adisc = _Disc(ctrl.comp, lay.a_bool, lay.a_int, n_max + 1)
    ok = False
    wall0 = _time.perf_counter()
    k = 0
    try:
        for f in (plant, ctrl):
            f.start(reuse_instances)
            f.check("fmi2SetupExperiment", f.f_setup(f.c, 0, 0.0, t0, 0, 0.0))
            f.set_values(_changed_params(f.comp, scn.parameters[f.name]))
            f.check("fmi2EnterInitializationMode", f.f_enter(f.c))
        _p_vr_out, p_vr_out_a = _vrs(plant.comp, lay.p_out)
        _p_vr_in, p_vr_in_a = _vrs(plant.comp, lay.p_in)
        _a_vr_out, a_vr_out_a = _vrs(ctrl.comp, lay.a_out)
        _a_vr_in, a_vr_in_a = _vrs(ctrl.comp, lay.a_in)
        n_pout, n_pin, n_aout, n_ain = len(lay.p_out), len(lay.p_in), len(lay.a_out), len(lay.a_in)
        base = rec.ctypes.data
        rb = ncol * 8
        init_cmd = np.zeros(max(1, n_aout), dtype=np.float64)
        init_addr = init_cmd.ctypes.data

        # initial inputs (commands at their start values until the controller has run)
        for i, n in enumerate(lay.a_out[:lay.n_cmd]):
            sv = ctrl.comp.variables[n]
            rec[0, c_pin + i] = float(sv.start) if sv.start is not None else 0.0
        plant.check("fmi2SetReal", plant.set_real(plant.c, p_vr_in_a, n_pin, base + c_pin * 8))
        plant.check("fmi2ExitInitializationMode", plant.f_exit(plant.c))
        plant.state = "initialized"
        plant.check("fmi2GetReal", plant.get_real(plant.c, p_vr_out_a, n_pout, base + c_pout * 8))
        pdisc.read(plant, 0, t0)
        ctypes.memmove(base + c_ain * 8, base + c_pout * 8, lay.n_sens * 8)
        ctrl.check("fmi2SetReal", ctrl.set_real(ctrl.c, a_vr_in_a, n_ain, base + c_ain * 8))
        ctrl.check("fmi2ExitInitializationMode", ctrl.f_exit(ctrl.c))
        ctrl.state = "initialized"
        ctrl.check("fmi2GetReal", ctrl.get_real(ctrl.c, a_vr_out_a, n_aout, init_addr))

        a_set, a_step, a_get = ctrl.set_real, ctrl.do_step, ctrl.get_real
        p_set, p_step, p_get = plant.set_real, plant.do_step, plant.get_real
        a_getb, a_geti, p_getb, p_geti = ctrl.get_bool, ctrl.get_int, plant.get_bool, plant.get_int
        ac, pc = ctrl.c, plant.c
        a_nb, a_ni, a_vb, a_vi, a_db, a_dr = adisc.nb, adisc.ni, adisc.vb_a, adisc.vi_a, adisc.base, adisc.row
        p_nb, p_ni, p_vb, p_vi, p_db, p_dr = pdisc.nb, pdisc.ni, pdisc.vb_a, pdisc.vi_a, pdisc.base, pdisc.row
        a_ioff, p_ioff = a_nb * 4, p_nb * 4
        memmove = ctypes.memmove
        flat = memoryview(rec).cast("B").cast("d")
        n_sens8, n_cmd8 = lay.n_sens * 8, lay.n_cmd * 8
        off_pout, off_aout, off_ain, off_pin = c_pout * 8, c_aout * 8, c_ain * 8, c_pin * 8
        last = n_max - 1
        loop0 = _time.perf_counter()
        for k in range(n_max):
            t = t0 + k * h
            rk = base + k * rb
            # 1. sensors at t_k -> controller
            memmove(rk + off_ain, rk + off_pout, n_sens8)
            if noisy:
                rec[k, a_x_col] += accel_err[k]
            if quant > 0.0:
                rec[k, w0:w1] = np.round(rec[k, w0:w1] / quant) * quant
            st = a_set(ac, a_vr_in_a, n_ain, rk + off_ain)
            if st > 1:
                ctrl.fail("fmi2SetReal", st, t)
            st = a_step(ac, t, h, 1)
            if st > 1:
                ctrl.fail("fmi2DoStep", st, t, _last_ok(ctrl))
            st = a_get(ac, a_vr_out_a, n_aout, rk + off_aout)
            if st > 1:
                ctrl.fail("fmi2GetReal", st, t)
            if a_nb:
                st = a_getb(ac, a_vb, a_nb, a_db + k * a_dr)
                if st > 1:
                    ctrl.fail("fmi2GetBoolean", st, t)
            if a_ni:
                st = a_geti(ac, a_vi, a_ni, a_db + k * a_dr + a_ioff)
                if st > 1:
                    ctrl.fail("fmi2GetInteger", st, t)
            # 2. commands (possibly delayed) and road friction -> plant
            if delay == 0:
                memmove(rk + off_pin, rk + off_aout, n_cmd8)
            elif k >= delay:
                memmove(rk + off_pin, base + (k - delay) * rb + off_aout, n_cmd8)
            else:
                memmove(rk + off_pin, init_addr, n_cmd8)
            if road_update is not None:
                road_update(k)
            if k == last:
                break
            if k:
                vx, vy = flat[k * ncol + vx_col], flat[k * ncol + vy_col]
                if vx * vx + vy * vy < v_min2:
                    break
            st = p_set(pc, p_vr_in_a, n_pin, rk + off_pin)
            if st > 1:
                plant.fail("fmi2SetReal", st, t)
            st = p_step(pc, t, h, 1)
            if st > 1:
                plant.fail("fmi2DoStep", st, t, _last_ok(plant))
            st = p_get(pc, p_vr_out_a, n_pout, rk + rb + off_pout)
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
    finally:
        for f in (ctrl, plant):
            try:
                f.finish(keep=reuse_instances and ok)
            except Exception:
                f.free()
    out = rec[:n]
    nd = pdisc.nb + pdisc.ni
    if nd:
        out[:, c_pdisc:c_pdisc + nd] = pdisc.buf[:n, :nd]
    nd = adisc.nb + adisc.ni
    if nd:
        out[:, c_adisc:c_adisc + nd] = adisc.buf[:n, :nd]
    data = np.ascontiguousarray(out).view(np.dtype([(nm, "f8") for nm in lay.names])).reshape(n)
    meta = {
        "scenario": scn.name,
        "description": scn.description,
        "scenario_file": str(scn.path),
        "system": str(system.path),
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
        "wheel_radius": float(scn.parameters["plant"].get("R_wheel", scn.parameters["abs"].get("r_wheel", 0.229))),
        "slip_target": scn.parameters["abs"].get("slip_target"),
        "sensors": dict(vars(scn.sensors)),
        "parameters": _changed_all(scn),
    }
    kpis = compute_kpis(data, v_stop=scn.v_stop) if compute else {}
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
