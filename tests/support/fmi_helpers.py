"""Helpers for driving FMUs through fmpy in tests: a slave whose log messages
are captured, so tests can assert on what the FMU told the importer."""

from __future__ import annotations

from ctypes import byref
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi1 import calloc, free
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.logging import addLoggerProxy


class LoggedSlave:
    """An instantiated FMU2Slave plus the list of (status, category, message) it logged."""

    def __init__(self, fmu: Path | str, name: str = "inst", unzip_dir: str | None = None,
                 logging_on: bool = True) -> None:
        self.md = read_model_description(str(fmu))
        self.unzip_dir = unzip_dir or extract(str(fmu))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.messages: list[tuple[int, str, str]] = []

        def _log(_env, _name, status, category, message):  # noqa: ANN001
            self.messages.append((status, category.decode(), message.decode()))

        self._logger = fmi2CallbackLoggerTYPE(_log)
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = self._logger
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(self.callbacks))
        self.slave = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzip_dir,
                               modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.slave.instantiate(callbacks=self.callbacks, loggingOn=logging_on)

    def log_text(self) -> str:
        return "\n".join(m for _, _, m in self.messages)

    def initialize(self, tolerance: float | None = None, **start: float) -> None:
        self.slave.setupExperiment(tolerance=tolerance, startTime=0.0)
        self.set(**start)
        self.slave.enterInitializationMode()
        self.slave.exitInitializationMode()

    def set(self, **values: float | int | bool | str) -> None:
        types = {v.name: v.type for v in self.md.modelVariables}
        for name, value in values.items():
            t = types[name]
            if t == "Real":
                self.slave.setReal([self.vr[name]], [float(value)])
            elif t == "Integer":
                self.slave.setInteger([self.vr[name]], [int(value)])
            elif t == "Boolean":
                self.slave.setBoolean([self.vr[name]], [bool(value)])
            else:
                self.slave.setString([self.vr[name]], [str(value)])

    def real(self, *names: str) -> list[float]:
        return self.slave.getReal([self.vr[n] for n in names])

    def free(self) -> None:
        self.slave.freeInstance()


def check_serialized_state(blob: bytes, other: LoggedSlave) -> None:
    """`blob` (a serialized FMU state) restores whole into `other`, an instance with another history: serialized
    again it gives the same bytes (a state that lost its tail would take it from `other`), and the same blob
    8 bytes short is refused with a message."""
    from fmpy.fmi1 import FMICallException

    blob = bytes(blob)
    state = other.slave.deSerializeFMUstate(blob)
    other.slave.setFMUstate(state)
    assert bytes(other.slave.serializeFMUstate(other.slave.getFMUstate())) == blob
    other.slave.freeFMUstate(state)
    n = len(other.messages)
    try:
        other.slave.deSerializeFMUstate(blob[:-8])
        raise AssertionError("a serialized state 8 bytes short was accepted")
    except FMICallException:
        assert any("truncated" in m for _, _, m in other.messages[n:]), other.messages[n:]
