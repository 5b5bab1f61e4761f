"""Stepping: the Gauss-Seidel exchange of one run, in plain Python (the reference).

A `Plan` holds everything the loop touches: the record buffer, the components'
value references and column blocks, the sensor model, the road map and the stop
rules. `step_python` runs the loop on it; `co_sim.cloop.step_c` runs the same
loop compiled (co_sim/csrc/step_loop.c), operation for operation, so the two
give bit-identical records. Per step k (t_k = t0 + k h):

  1. for each component other than the plant, in stepping order: its inputs
     from the outputs of row k (the controller's through the sensor model:
     accelerometer + bias + noise, wheel speeds rounded to the resolution,
     half to even), fmi2SetReal, fmi2DoStep(t_k, h), fmi2GetReal (and the
     Boolean and Integer outputs) into row k;
  2. the plant's inputs: the others' outputs of row k (the controller's of row
     k - delay with an ECU delay) and the road friction at the contact patches
     of row k; then stop at the last step, when the speed falls below v_min
     (from k = 1 on) or when `driver.lap_count` reaches the laps; otherwise
     the plant steps [t_k, t_k+1] and its outputs go into row k+1.

The buffer has `hist` (= delay) rows of history, then the rows of one chunk and
one row for the plant's outputs at the next step; when the chunk is full, the
caller records it and `Buffer.roll` moves the history and that row to the top,
so memory stays the same whatever the duration.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .fmu import FmuInstance, last_ok
from .road import CompiledRoad

FULL, END = 0, 1          # step results (same codes as the C loop)
CALLS = ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal", "fmi2GetBoolean", "fmi2GetInteger")
CHUNK = 4096              # recorded rows per chunk


@dataclass
class Stage:
    """One component's step: value references and where its signals sit in a record row."""
    name: str
    fmu: FmuInstance
    vr_in: np.ndarray
    vr_out: np.ndarray
    vr_bool: np.ndarray
    vr_int: np.ndarray
    col_in: int
    col_out: int
    disc_col: int                                   # first column in the int32 buffer
    copies: list[tuple[int, int, int]]              # (dst, src, n) columns from the same row
    late: list[tuple[int, int, int]] = field(default_factory=list)   # from row k - delay
    sensors: bool = False


@dataclass
class Buffer:
    """Record rows of one chunk plus history; row `hist` holds step `k_base`."""
    rec: np.ndarray          # rows x ncol float64
    disc: np.ndarray         # rows x ndisc int32 (Boolean, Integer outputs)
    hist: int
    k_base: int = 0

    @property
    def rows(self) -> int:
        return self.rec.shape[0]

    @property
    def chunk(self) -> int:
        return self.rows - self.hist - 1

    def roll(self) -> None:
        """After a full chunk: the last `hist` complete rows and the next step's row move to the top."""
        c = self.chunk
        self.rec[:self.hist + 1] = self.rec[c:c + self.hist + 1]
        self.disc[:self.hist + 1] = self.disc[c:c + self.hist + 1]
        self.k_base += c


@dataclass
class Sensors:
    """The controller's sensor imperfections; `accel_err` is per buffer row (None: no error)."""
    col_ax: int = -1
    accel_err: np.ndarray | None = None
    bias: float = 0.0
    noise: float = 0.0
    rng: np.random.Generator | None = None
    quant: float = 0.0
    col_w0: int = 0
    n_w: int = 0

    def fill(self, buf: Buffer) -> None:
        """Errors for the steps of the buffer's chunk (one noise stream over the whole run)."""
        if self.accel_err is None:
            return
        c = buf.chunk
        err = np.full(c, self.bias)
        if self.noise > 0.0 and self.rng is not None:
            err += self.rng.normal(0.0, self.noise, c)
        self.accel_err[buf.hist:buf.hist + c] = err


@dataclass
class Stop:
    k_last: int              # the last step (t_max)
    col_vx: int = -1         # -1: no speed stop
    col_vy: int = -1
    v_min2: float = 0.0
    laps: int = 0            # 0: no lap stop
    disc_lap: int = 0


@dataclass
class Plan:
    t0: float
    h: float
    buf: Buffer
    stages: list[Stage]      # the components other than the plant, in stepping order
    plant: Stage
    sensors: Sensors
    road: CompiledRoad | None          # None: uniform road (the mu inputs stay constant)
    road_cols: tuple[list[int], list[int], list[int]] | None
    stop: Stop
    sink_s: float = 0.0      # time spent recording the chunks (for timing.json)


def _addr(a: np.ndarray, row: int = 0, col: int = 0) -> int:
    return a.ctypes.data + (row * a.shape[1] + col) * a.itemsize


def _copy(dst: np.ndarray, src: np.ndarray, copies: list[tuple[int, int, int]]) -> None:
    for d, s, n in copies:
        dst[d:d + n] = src[s:s + n]


def _sensor_model(sen: Sensors, row: np.ndarray, r: int) -> None:
    if sen.accel_err is not None:
        row[sen.col_ax] += sen.accel_err[r]
    if sen.quant > 0.0:
        w = slice(sen.col_w0, sen.col_w0 + sen.n_w)
        row[w] = np.round(row[w] / sen.quant) * sen.quant


def _step_one(p: Plan, s: Stage, r_in: int, r_out: int, t: float, t_out: float) -> None:
    """Set the inputs of row r_in, step [t, t + h], outputs into row r_out."""
    f, rec, disc = s.fmu, p.buf.rec, p.buf.disc
    st = f.set_real(f.c, s.vr_in.ctypes.data, len(s.vr_in), _addr(rec, r_in, s.col_in))
    if st > 1:
        f.fail("fmi2SetReal", st, t)
    st = f.do_step(f.c, t, p.h, 1)
    if st > 1:
        f.fail("fmi2DoStep", st, t, last_ok(f))
    st = f.get_real(f.c, s.vr_out.ctypes.data, len(s.vr_out), _addr(rec, r_out, s.col_out))
    if st > 1:
        f.fail("fmi2GetReal", st, t_out)
    if len(s.vr_bool):
        st = f.get_bool(f.c, s.vr_bool.ctypes.data, len(s.vr_bool), _addr(disc, r_out, s.disc_col))
        if st > 1:
            f.fail("fmi2GetBoolean", st, t_out)
    if len(s.vr_int):
        st = f.get_int(f.c, s.vr_int.ctypes.data, len(s.vr_int),
                       _addr(disc, r_out, s.disc_col + len(s.vr_bool)))
        if st > 1:
            f.fail("fmi2GetInteger", st, t_out)


def _road_updater(p: Plan):
    if p.road is None or p.road_cols is None:
        return None
    flat = memoryview(p.buf.rec).cast("B").cast("d")
    xc, yc, mc = p.road_cols
    return p.road.updater(flat, p.buf.rec.shape[1], xc, yc, mc)


def step_python(p: Plan, k: int) -> tuple[int, int]:
    """Run steps from k until the chunk is full (FULL, the next step) or the run ends (END, its last step)."""
    buf, P, stop = p.buf, p.plant, p.stop
    road_update = _road_updater(p)
    while True:
        r = k - buf.k_base + buf.hist
        if r >= buf.rows - 1:
            return FULL, k
        t = p.t0 + k * p.h
        row = buf.rec[r]
        # 1. the plant's outputs at t_k -> the other components, each steps [t_k, t_k+1]
        for s in p.stages:
            _copy(row, row, s.copies)
            if s.sensors:
                _sensor_model(p.sensors, row, r)
            _step_one(p, s, r, r, t, t)
        # 2. their commands (the controller's `hist` samples late) and the road friction -> plant
        _copy(row, row, P.copies)
        _copy(row, buf.rec[r - buf.hist], P.late)
        if road_update is not None:
            road_update(r)
        if k == stop.k_last:
            return END, k
        if k and stop.col_vx >= 0:
            vx, vy = row[stop.col_vx], row[stop.col_vy]
            if vx * vx + vy * vy < stop.v_min2:
                return END, k
        if stop.laps and buf.disc[r, stop.disc_lap] >= stop.laps:
            return END, k
        _step_one(p, P, r, r + 1, t, t + p.h)
        k += 1


def vr_array(values: list[int]) -> np.ndarray:
    return np.ascontiguousarray(values, dtype=np.uint32)

