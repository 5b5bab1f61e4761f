"""One co-simulation FMU as the master uses it: fmpy loads it, raw FMI calls drive it.

fmpy extracts the FMU, reads its model description and loads the binary; this
module instantiates, initialises, terminates and frees it through fmpy's
function handles, routes its log messages, and turns a failing call into a
SimulationError naming the FMU, the call, the status, the time and the log.
Instances are pooled per process so that sweep workers reuse them (fmi2Reset).
"""

from __future__ import annotations

import ctypes
import itertools
import math
from collections import deque
from ctypes import byref, c_char_p, c_double, c_int, c_size_t, c_uint, c_void_p
from pathlib import Path

from fmpy import calloc as _calloc
from fmpy import free as _free
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2CoSimulation,
    fmi2LastSuccessfulTime,
)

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
# the C library's calloc and free themselves (fmpy's defaults wrap them in Python callbacks)
_ALLOCATE = ctypes.cast(_calloc, fmi2CallbackAllocateMemoryTYPE)
_FREE = ctypes.cast(_free, fmi2CallbackFreeMemoryTYPE)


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
        self.uri = Path(comp.unzip_dir, "resources").resolve().as_uri().encode()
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
        cb = self._callbacks
        if cb is None:   # the same for every instance of this FMU: set up once
            cb = fmi2CallbackFunctions()
            cb.logger = _LOGGER
            cb.allocateMemory = _ALLOCATE
            cb.freeMemory = _FREE
            cb.stepFinished = ctypes.cast(None, type(cb.stepFinished))
            cb.componentEnvironment = self.env
            _add_logger_proxy(cb)
            self._callbacks = cb
        c = self.f_instantiate(self.name.encode(), fmi2CoSimulation, self.comp.md.guid.encode(), self.uri,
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


def instance(system: System, name: str) -> FmuInstance:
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


def last_ok(f: FmuInstance) -> str:
    """The FMU's last successful time, for the message of a failed fmi2DoStep."""
    v = c_double(math.nan)
    try:
        if f.get_real_status(f.c, fmi2LastSuccessfulTime, ctypes.addressof(v)) <= 1 and not math.isnan(v.value):
            return f" (last successful time {v.value:.6g} s)"
    except Exception:
        pass
    return ""
