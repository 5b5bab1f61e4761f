"""One FMU instance on fmpy's FMU2Slave, addressed by variable name, its log captured.

Every Python caller that drives an FMU (the master's FmuInstance, the reference run of
src/fmi/tools/package_extras.py, the test helpers, the bench's bare loops and the tyre
comparison's plant replay) builds on
`FMU2NamedSlave`, so the set-by-type switch and the log routing exist once.

fmpy's native logger proxy formats the variadic message but keeps one global target
(the last callbacks struct it was given), so a single Python logger routes messages to
their instance by componentEnvironment.
"""

from __future__ import annotations

import ctypes
import itertools
import weakref
from collections.abc import Mapping, MutableSequence
from ctypes import byref
from pathlib import Path

from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.fmi2 import defaultCallbacks as _fmpy_callbacks
from fmpy.model_description import ModelDescription

STATUS = ["fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal", "fmi2Pending"]
LogEntry = tuple[int, str, str]   # (status, category, message)

_ROUTES: dict[int, MutableSequence[LogEntry]] = {}
_ENV_IDS = itertools.count(1)


def status_name(status: int) -> str:
    return STATUS[status] if 0 <= status < len(STATUS) else str(status)


def _py_logger(env, instance_name, status, category, message) -> None:
    sink = _ROUTES.get(env or 0)
    text = message.decode("utf-8", "replace") if message else ""
    if sink is not None:
        sink.append((int(status), category.decode("utf-8", "replace") if category else "", text))
    else:  # an instance already freed, or one instantiated outside this module
        name = instance_name.decode("utf-8", "replace") if instance_name else "?"
        print(f"[{status_name(status)}] {name}: {text}")


_LOGGER = fmi2CallbackLoggerTYPE(_py_logger)


def _callbacks(env: int) -> fmi2CallbackFunctions:
    cb = fmi2CallbackFunctions()
    cb.logger = _LOGGER
    cb.allocateMemory = _fmpy_callbacks.allocateMemory
    cb.freeMemory = _fmpy_callbacks.freeMemory
    cb.stepFinished = ctypes.cast(None, type(cb.stepFinished))
    cb.componentEnvironment = env
    try:
        from fmpy.logging import addLoggerProxy
        addLoggerProxy(byref(cb))
    except Exception:  # without the proxy the raw format string is logged
        pass
    return cb


class FMU2NamedSlave(FMU2Slave):  # fmpy loads the fmi2* functions only for a class named FMU2...
    """An FMU2Slave whose variables are set and read by name, typed by the model description.

    Failing calls raise fmpy's FMICallException (with `.function` and `.status`); `log` holds
    every message the instance logged."""

    def __init__(self, unzip_dir: str | Path, md: ModelDescription, name: str = "inst",
                 log: MutableSequence[LogEntry] | None = None) -> None:
        super().__init__(guid=md.guid, unzipDirectory=str(Path(unzip_dir).resolve()),
                         modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.md = md
        self.variables = {v.name: v for v in md.modelVariables}
        self.log: MutableSequence[LogEntry] = [] if log is None else log
        self.env = next(_ENV_IDS)
        _ROUTES[self.env] = self.log
        # the route lives as long as this object: a freed instance's callbacks may still log (a refused
        # fmi2Instantiate reusing them)
        weakref.finalize(self, _ROUTES.pop, self.env, None)

    def instantiate(self, visible: bool = False, callbacks: fmi2CallbackFunctions | None = None,
                    loggingOn: bool = False) -> None:
        """fmpy's instantiate with this instance's routed logger unless other callbacks are given."""
        super().instantiate(visible, _callbacks(self.env) if callbacks is None else callbacks, loggingOn)

    def log_text(self) -> str:
        return "\n".join(m for _, _, m in self.log)

    def vr(self, name: str) -> int:
        return int(self.variables[name].valueReference)

    def set_value(self, name: str, value: object) -> None:
        sv = self.variables[name]
        vr = [sv.valueReference]
        if sv.type == "Real":
            self.setReal(vr, [float(value)])
        elif sv.type in ("Integer", "Enumeration"):
            self.setInteger(vr, [int(value)])
        elif sv.type == "Boolean":
            self.setBoolean(vr, [bool(value)])
        else:
            self.setString(vr, [str(value)])

    def set_values(self, values: Mapping[str, object]) -> None:
        for name, value in values.items():
            self.set_value(name, value)

    def get_value(self, name: str) -> float:
        """A Real, Integer, Enumeration or Boolean variable as a float."""
        sv = self.variables[name]
        vr = [sv.valueReference]
        if sv.type == "Real":
            return float(self.getReal(vr)[0])
        if sv.type == "Boolean":
            return float(self.getBoolean(vr)[0])
        return float(self.getInteger(vr)[0])

    def get(self, *names: str) -> list[float]:
        return [self.get_value(n) for n in names]
