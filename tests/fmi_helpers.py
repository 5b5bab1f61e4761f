"""Helpers for driving FMUs through fmpy in tests: a slave whose log messages
are captured, so tests can assert on what the FMU told the importer."""

from __future__ import annotations

from pathlib import Path

from fmpy import extract, read_model_description

from co_sim.slave import FMU2NamedSlave


class LoggedSlave:
    """An instantiated `co_sim.slave.FMU2NamedSlave` plus the list of (status, category, message) it logged."""

    def __init__(self, fmu: Path | str, name: str = "inst", unzip_dir: str | None = None,
                 logging_on: bool = True) -> None:
        self.md = read_model_description(str(fmu))
        self.unzip_dir = unzip_dir or extract(str(fmu))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.slave = FMU2NamedSlave(self.unzip_dir, self.md, name)
        self.messages = self.slave.log
        self.slave.instantiate(loggingOn=logging_on)
        self.callbacks = self.slave.callbacks  # routed to `messages`, also for another instance given them

    def log_text(self) -> str:
        return self.slave.log_text()

    def initialize(self, tolerance: float | None = None, **start: float) -> None:
        self.slave.setupExperiment(tolerance=tolerance, startTime=0.0)
        self.set(**start)
        self.slave.enterInitializationMode()
        self.slave.exitInitializationMode()

    def set(self, **values: float | int | bool | str) -> None:
        self.slave.set_values(values)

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
