"""One co-simulation FMU as the master uses it: a `slave.FMU2NamedSlave` plus raw FMI calls for the loop.

The FMU2NamedSlave (fmpy's FMU2Slave) loads the binary, instantiates the FMU with its log routed
into `FmuInstance.log` and sets parameters by name; the initialisation and the step loop call the
binary's functions through ctypes handles that take preallocated buffers and return
the status (fmpy's own methods build lists and raise on each call). A failing call
becomes a SimulationError naming the FMU, the call, the status, the time and the log.
Instances are pooled per process so that sweep workers reuse them (fmi2Reset).
"""

from __future__ import annotations

import ctypes
import math
from collections import deque
from ctypes import c_double, c_int, c_size_t, c_void_p

from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2LastSuccessfulTime

from .slave import FMU2NamedSlave, status_name
from .system import Component, System


class SimulationError(RuntimeError):
    """An FMU call failed; the message names the FMU, the call, the time and the FMU's log."""


def _raw(dll, name: str, argtypes: list) -> ctypes._CFuncPtr:
    f = dll[name]  # a fresh function object: fmpy's own keeps its argtypes
    f.argtypes = argtypes
    f.restype = c_int
    return f


class FmuInstance:
    """One co-simulation FMU: library loaded once per process, raw FMI calls in the loop."""

    def __init__(self, comp: Component):
        self.comp = comp
        self.name = comp.name
        self.log: deque = deque(maxlen=400)
        self.slave = FMU2NamedSlave(comp.unzip_dir, comp.md, comp.name, log=self.log)
        self.env = self.slave.env
        dll = self.slave.dll
        P = c_void_p
        self.f_setup = _raw(dll, "fmi2SetupExperiment", [P, c_int, c_double, c_double, c_int, c_double])
        self.f_enter = _raw(dll, "fmi2EnterInitializationMode", [P])
        self.f_exit = _raw(dll, "fmi2ExitInitializationMode", [P])
        self.f_terminate = _raw(dll, "fmi2Terminate", [P])
        self.f_reset = _raw(dll, "fmi2Reset", [P])
        self.get_real = _raw(dll, "fmi2GetReal", [P, P, c_size_t, P])
        self.set_real = _raw(dll, "fmi2SetReal", [P, P, c_size_t, P])
        self.get_int = _raw(dll, "fmi2GetInteger", [P, P, c_size_t, P])
        self.get_bool = _raw(dll, "fmi2GetBoolean", [P, P, c_size_t, P])
        self.do_step = _raw(dll, "fmi2DoStep", [P, c_double, c_double, c_int])
        self.get_real_status = _raw(dll, "fmi2GetRealStatus", [P, c_int, P])
        self.c: int | None = None
        self.state = "none"      # none | instantiated | initialized | failed
        self.time = 0.0

    # ---- errors
    def fail(self, call: str, status: int, t: float | None = None, extra: str = "") -> None:
        self.state = "failed"
        when = f" at t = {t:.6g} s" if t is not None else ""
        lines = [f"[{status_name(s)}] {m}" for s, _, m in list(self.log)[-15:]]
        log = ("; FMU log:\n    " + "\n    ".join(lines)) if lines else "; the FMU logged nothing"
        raise SimulationError(f"FMU '{self.name}' ({self.comp.model_identifier}): {call} returned "
                              f"{status_name(status)}{when}{extra}{log}")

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
        try:
            self.slave.instantiate()
        except Exception:  # fmpy: "Failed to instantiate model"; the FMU's log says why
            self.fail("fmi2Instantiate", 3)
        self.c = self.slave.component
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
            self.slave.fmi2FreeInstance(self.c)  # the library stays loaded for the next instance
            self.c = self.slave.component = None
        self.state = "none"

    # ---- typed helpers (initialisation only; the step loop uses raw calls)
    def vr(self, name: str) -> int:
        return int(self.comp.variables[name].valueReference)

    def set_values(self, values: dict[str, object]) -> None:
        for name, value in values.items():
            try:
                self.slave.set_value(name, value)
            except FMICallException as e:
                self.fail(f"setting {name} = {value!r}", e.status)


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


def last_ok(f: FmuInstance) -> str:
    """The FMU's last successful time, for the message of a failed fmi2DoStep."""
    v = c_double(math.nan)
    try:
        if f.get_real_status(f.c, fmi2LastSuccessfulTime, ctypes.addressof(v)) <= 1 and not math.isnan(v.value):
            return f" (last successful time {v.value:.6g} s)"
    except Exception:
        pass
    return ""
