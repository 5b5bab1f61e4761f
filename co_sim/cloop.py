"""The compiled stepping loop (co_sim/csrc/step_loop.c) through ctypes.

`make` builds the library `build/co_sim/libstep_loop.so` with the project's C
flags. Its structs are mirrored here field for field (their sizes are checked
against the library's); the FMI calls go to the function pointers of the
binaries fmpy loaded, so fmpy stays the FMI layer.
"""

from __future__ import annotations

import ctypes
import weakref
from ctypes import POINTER, c_double, c_int, c_int32, c_int64, c_void_p
from pathlib import Path

import numpy as np

from .fmu import FmuInstance, SimulationError, last_ok
from .stepping import CALLS, Plan, Stage

LIBRARY = Path(__file__).resolve().parent.parent / "build" / "co_sim" / "libstep_loop.so"
ROAD_KIND = {"uniform": 0, "segments": 1, "checkerboard": 2}


class CsStage(ctypes.Structure):
    _fields_ = [("inst", c_void_p), ("set_real", c_void_p), ("do_step", c_void_p), ("get_real", c_void_p),
                ("get_bool", c_void_p), ("get_int", c_void_p),
                ("vr_in", c_void_p), ("vr_out", c_void_p), ("vr_bool", c_void_p), ("vr_int", c_void_p),
                ("n_in", c_int32), ("n_out", c_int32), ("n_bool", c_int32), ("n_int", c_int32),
                ("col_in", c_int32), ("col_out", c_int32), ("disc_col", c_int32),
                ("copies", c_void_p), ("n_copies", c_int32), ("late", c_void_p), ("n_late", c_int32),
                ("sensors", c_int32)]


class CsLoop(ctypes.Structure):
    _fields_ = [("rec", c_void_p), ("disc", c_void_p), ("ncol", c_int64), ("ndisc", c_int64), ("rows", c_int64),
                ("hist", c_int64), ("k_base", c_int64), ("t0", c_double), ("h", c_double), ("k_last", c_int64),
                ("stages", c_void_p), ("n_stages", c_int32), ("plant", c_void_p),
                ("col_ax", c_int32), ("accel_err", c_void_p), ("quant", c_double), ("col_w0", c_int32),
                ("n_w", c_int32),
                ("road_kind", c_int32), ("edges", c_void_p), ("left", c_void_p), ("right", c_void_p),
                ("n_edges", c_int32), ("cb_x0", c_double), ("cb_cell", c_double), ("cb_a", c_double),
                ("cb_b", c_double), ("cb_split", c_int32),
                ("xcol", c_int32 * 4), ("ycol", c_int32 * 4), ("mucol", c_int32 * 4),
                ("col_vx", c_int32), ("col_vy", c_int32), ("v_min2", c_double), ("laps", c_int32),
                ("disc_lap", c_int32),
                ("k", c_int64), ("err_stage", c_int32), ("err_call", c_int32), ("err_status", c_int32),
                ("err_time", c_double)]


_LIB: ctypes.CDLL | None = None


def library() -> ctypes.CDLL:
    global _LIB
    if _LIB is None:
        if not LIBRARY.is_file():
            raise SimulationError(f"the compiled stepping loop {LIBRARY} is missing: build it with `make` "
                                  "(or use the Python loop: --loop python, run(..., loop='python') or "
                                  "CO_SIM_LOOP=python)")
        lib = ctypes.CDLL(str(LIBRARY))
        lib.cs_run.argtypes = [POINTER(CsLoop)]
        lib.cs_run.restype = c_int
        lib.cs_sizeof_loop.restype = c_int64
        lib.cs_sizeof_stage.restype = c_int64
        if lib.cs_sizeof_loop() != ctypes.sizeof(CsLoop) or lib.cs_sizeof_stage() != ctypes.sizeof(CsStage):
            raise SimulationError(f"{LIBRARY} does not match co_sim/cloop.py (rebuild with `make`)")
        _LIB = lib
    return _LIB


_FNS = ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal", "fmi2GetBoolean", "fmi2GetInteger")
_ADDRESSES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _fns(f: FmuInstance) -> tuple[int, ...]:
    """The addresses of the loop's FMI functions in the binary fmpy loaded (looked up once per instance)."""
    a = _ADDRESSES.get(f)
    if a is None:
        a = _ADDRESSES[f] = tuple(ctypes.cast(f.slave.dll[n], c_void_p).value or 0 for n in _FNS)
    return a


def _copies(c: list[tuple[int, int, int]]) -> np.ndarray:
    return np.ascontiguousarray(np.array(c, dtype=np.int32).reshape(-1, 3))


class CompiledLoop:
    """The C mirror of a Plan; keeps every array it points into alive."""

    def __init__(self, p: Plan):
        self.plan = p
        self.lib = library()
        self.keep: list[object] = []
        every = [*p.stages, p.plant]
        self.stages = (CsStage * max(1, len(p.stages)))()
        for i, s in enumerate(p.stages):
            self._stage(self.stages[i], s)
        self.plant = CsStage()
        self._stage(self.plant, p.plant)
        self.names = [s.name for s in every]
        b, sen, st = p.buf, p.sensors, p.stop
        L = CsLoop()
        L.rec, L.disc = b.rec.ctypes.data, b.disc.ctypes.data
        L.ncol, L.ndisc, L.rows, L.hist = b.rec.shape[1], b.disc.shape[1], b.rows, b.hist
        L.t0, L.h, L.k_last = p.t0, p.h, st.k_last
        L.stages, L.n_stages, L.plant = ctypes.addressof(self.stages), len(p.stages), ctypes.addressof(self.plant)
        L.col_ax = sen.col_ax
        L.accel_err = sen.accel_err.ctypes.data if sen.accel_err is not None else None
        L.quant, L.col_w0, L.n_w = sen.quant, sen.col_w0, sen.n_w
        if p.road is not None and p.road_cols is not None:
            road = p.road
            edges, left, right = (np.ascontiguousarray(a, dtype=np.float64) for a in (road.edges, road.left,
                                                                                       road.right))
            self.keep += [edges, left, right]
            L.road_kind = ROAD_KIND["checkerboard" if road.cell > 0.0 else "segments"]
            L.edges, L.left, L.right, L.n_edges = edges.ctypes.data, left.ctypes.data, right.ctypes.data, len(edges)
            L.cb_x0, L.cb_cell, L.cb_a, L.cb_b = float(road.edges[0]), road.cell, float(road.left[0]), road.other
            L.cb_split = int(road.split)
            for w, (x, y, m) in enumerate(zip(*p.road_cols, strict=True)):
                L.xcol[w], L.ycol[w], L.mucol[w] = x, y, m
        L.col_vx, L.col_vy, L.v_min2 = st.col_vx, st.col_vy, st.v_min2
        L.laps, L.disc_lap = st.laps, st.disc_lap
        self.loop = L

    def _stage(self, cs: CsStage, s: Stage) -> None:
        f = s.fmu
        copies, late = _copies(s.copies), _copies(s.late)
        self.keep += [copies, late]
        cs.inst = f.c
        cs.set_real, cs.do_step, cs.get_real, cs.get_bool, cs.get_int = _fns(f)
        cs.vr_in, cs.vr_out = s.vr_in.ctypes.data, s.vr_out.ctypes.data
        cs.vr_bool, cs.vr_int = s.vr_bool.ctypes.data, s.vr_int.ctypes.data
        cs.n_in, cs.n_out, cs.n_bool, cs.n_int = len(s.vr_in), len(s.vr_out), len(s.vr_bool), len(s.vr_int)
        cs.col_in, cs.col_out, cs.disc_col = s.col_in, s.col_out, s.disc_col
        cs.copies, cs.n_copies = copies.ctypes.data, len(s.copies)
        cs.late, cs.n_late = late.ctypes.data, len(s.late)
        cs.sensors = int(s.sensors)

    def step(self, k: int) -> tuple[int, int]:
        """As stepping.step_python; a failed FMI call raises SimulationError (component, call, status, time)."""
        L = self.loop
        L.k, L.k_base = k, self.plan.buf.k_base
        res = self.lib.cs_run(ctypes.byref(L))
        if res < 0:
            s = ([*self.plan.stages, self.plan.plant])[L.err_stage]
            call = CALLS[L.err_call]
            s.fmu.fail(call, L.err_status, L.err_time, last_ok(s.fmu) if call == "fmi2DoStep" else "")
        return res, int(L.k)
