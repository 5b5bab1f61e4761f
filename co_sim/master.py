"""The co-simulation master: runs the components of the SSP at the controller rate.

The system has a component `plant` (the vehicle, continuous states) and any
others (here `driver` and `abs`), connected as the SSP says. Per run each FMU
is instantiated once (or an instance kept from the previous case of a sweep, or
from the preflight check, is fmi2Reset and taken over), the scenario's
parameters are applied, and the FMUs are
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

The run in named pieces: the record's layout (co_sim.layout), the stepping
plan and initialisation (here), the stepping loop (co_sim.stepping in Python,
the reference; co_sim.cloop compiled, the default, bit-identical), recording
(co_sim.recording: chosen signals every n-th step streamed to disk in chunks)
and the KPIs (co_sim.kpi, from every step whatever is recorded). The record
buffer is the FMUs' I/O buffer: the plant writes its outputs straight into row
k+1, the others into row k, inputs are read from row k, and connections are
copies of contiguous column blocks, so a step is one fmi2SetReal, one
fmi2DoStep and one fmi2GetReal per FMU (plus the Integer/Boolean outputs).
"""

from __future__ import annotations

import math
import os
import time as _time
from dataclasses import dataclass, field

import numpy as np

from .fmu import _POOL, FmuInstance, SimulationError, instance
from .kpi import WHEELBASE, LapKpis, StopKpis, read_track
from .layout import Layout, changed_params, copy_runs, layout
from .recording import Recorder
from .results import write_kpi_timing
from .road import CompiledRoad
from .scenario import Scenario
from .signals import WHEELS
from .stepping import CHUNK, END, Buffer, Plan, Sensors, Stage, Stop, step_python, vr_array
from .system import System, start_value

__all__ = ["LOOPS", "RunResult", "SimulationError", "run", "_POOL"]

LOOPS = ("c", "python")


@dataclass
class RunResult:
    data: np.ndarray | None          # recorded signals (structured array, one float field per column); None
    kpis: dict[str, object]          # when the run only streamed them to disk
    meta: dict[str, object] = field(default_factory=dict)

    @property
    def columns(self) -> list[str]:
        return list(self.data.dtype.names or ()) if self.data is not None else []


# ------------------------------------------------------------------ plan
@dataclass
class _Static:
    """What a run needs from its system alone, worked out once per system (sweeps and repeated runs share
    it): the layout, each component's value references, and a record row with the start values of the
    inputs no connection drives (the plant's mu_* columns are the road's, filled per run)."""
    lay: Layout
    vrs: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]   # r_in, r_out, bools, ints
    row: np.ndarray
    mu_cols: list[int | None]          # the plant's mu_fl ... mu_rr inputs
    road_fill: list[int]               # those no connection drives: the road's friction at the start
    ndisc: int


_STATIC: dict[int, tuple[System, _Static]] = {}


def _static(system: System) -> _Static:
    hit = _STATIC.get(id(system))
    if hit is not None and hit[0] is system:
        return hit[1]
    lay = layout(system)
    vrs = {}
    for name, lc in lay.comps.items():
        var = system.components[name].variables
        vrs[name] = tuple(vr_array([int(var[n].valueReference) for n in names])
                          for names in (lc.r_in, lc.r_out, lc.bools, lc.ints))
    row = np.zeros(len(lay.names))
    road_fill = []
    for name, lc in lay.comps.items():
        fed = {d for d, _, _ in lc.feeds}
        for i, n in enumerate(lc.r_in):
            j = lc.c_in + i
            if j in fed:
                continue
            if name == "plant" and n.startswith("mu_") and n[3:] in WHEELS:
                road_fill.append(j)
            else:
                row[j] = start_value(system.components[name], n)
    P = lay.comps["plant"]
    pin = {n: P.c_in + i for i, n in enumerate(P.r_in)}
    mu_cols = [pin.get(f"mu_{w}") for w in WHEELS]
    ndisc = sum(len(c.bools) + len(c.ints) for c in lay.comps.values())
    st = _Static(lay, vrs, row, mu_cols, road_fill, ndisc)
    if len(_STATIC) > 16:
        _STATIC.clear()
    _STATIC[id(system)] = (system, st)
    return st


def _stage(st: _Static, f: FmuInstance, name: str, disc0: int, sensors: bool = False) -> Stage:
    lc = st.lay.comps[name]
    return Stage(name, f, *st.vrs[name], lc.c_in, lc.c_out, lc.c_disc - disc0,
                 [(d, s, n) for d, s, n, _ in copy_runs(lc.feeds)], sensors=sensors)


def _plan(scn: Scenario, st: _Static, insts: dict[str, FmuInstance], road: CompiledRoad) -> Plan:
    """Buffers, stages, sensor model, road map and stop rules of one run (checks what the loop needs)."""
    lay = st.lay
    h, t0 = scn.step, scn.system.start_time
    n_max = int(math.floor(scn.t_max / h + 1e-9)) + 1
    P = lay.comps["plant"]
    pout = {n: P.c_out + i for i, n in enumerate(P.r_out)}
    sens = scn.sensors
    delay = sens.ecu_delay_samples
    chunk = min(CHUNK, n_max)
    disc0 = P.c_disc
    # every row starts as the template: unconnected inputs at their start values, the road friction
    # at the mu_* inputs from the road map, zeros elsewhere
    row = st.row.copy()
    row[st.road_fill] = road.left[0]
    rec = np.empty((delay + chunk + 1, len(lay.names)))
    rec[:] = row
    buf = Buffer(rec, np.zeros((delay + chunk + 1, max(1, st.ndisc)), dtype=np.int32), delay)
    mu_cols = st.mu_cols
    dyn_road = not road.uniform and all(c is not None for c in mu_cols)
    road_cols = None
    if dyn_road:
        xcols, ycols = [pout.get(f"x_{w}") for w in WHEELS], [pout.get(f"y_{w}") for w in WHEELS]
        if None in xcols or None in ycols:
            raise SimulationError("the road map needs the plant outputs x_fl, y_fl, ... x_rr, y_rr")
        road_cols = (xcols, ycols, mu_cols)

    # the controller's sensor model
    A = lay.comps.get("abs")
    ain = {n: A.c_in + i for i, n in enumerate(A.r_in)} if A else {}
    w_cols = [ain[f"omega_{w}"] for w in WHEELS if f"omega_{w}" in ain]
    sen = Sensors()
    if "a_x" in ain and (sens.accel_bias != 0.0 or sens.accel_noise > 0.0):
        sen = Sensors(col_ax=ain["a_x"], accel_err=np.zeros(buf.rows), bias=sens.accel_bias,
                      noise=sens.accel_noise, rng=np.random.default_rng(sens.seed))
    if sens.wheel_speed_resolution > 0.0 and w_cols:
        if max(w_cols) + 1 - min(w_cols) != len(w_cols):
            raise SimulationError("wheel-speed inputs of the controller are not contiguous")
        sen.quant, sen.col_w0, sen.n_w = sens.wheel_speed_resolution, min(w_cols), len(w_cols)

    # stop rules
    if "v_x" not in pout or "v_y" not in pout:
        raise SimulationError("the plant has no outputs v_x, v_y (needed for the stop condition)")
    laps = scn.lap.laps if scn.lap is not None else 0
    stop = Stop(n_max - 1, pout["v_x"], pout["v_y"], scn.v_stop ** 2, laps)
    if laps:
        if "driver" not in lay.comps or "lap_count" not in lay.comps["driver"].ints:
            raise SimulationError(f"{scn.path}: [stop] laps needs a component 'driver' with the output lap_count")
        D = lay.comps["driver"]
        stop.disc_lap = D.c_disc - disc0 + len(D.bools) + D.ints.index("lap_count")

    stages = [_stage(st, insts[n], n, disc0, sensors=(n == "abs")) for n in lay.order]
    plant = _stage(st, insts["plant"], "plant", disc0)
    # the controller's commands may reach the plant `delay` samples late (ECU delay)
    runs = copy_runs(P.feeds)
    plant.copies = [(d, s, n) for d, s, n, src in runs if not (delay and src == "abs")]
    plant.late = [(d, s, n) for d, s, n, src in runs if delay and src == "abs"]
    sen.fill(buf)
    return Plan(t0, h, buf, stages, plant, sen, road if dyn_road else None, road_cols, stop)


# ------------------------------------------------------------------ initialisation
def _initialise(scn: Scenario, lay: Layout, insts: dict[str, FmuInstance], p: Plan, reuse: bool,
                changed: dict[str, dict[str, object]] | None = None) -> None:
    """Instantiate (or reuse), parameters (`changed`: those that differ from the start values, per
    component), and initialisation along the signal flow into the step-0 row: the plant first, each
    other component from its sources' initial outputs."""
    system, t0, buf = scn.system, p.t0, p.buf
    changed = changed if changed is not None else _changed_all(scn)
    for f in insts.values():
        f.start(reuse)
        f.check("fmi2SetupExperiment", f.f_setup(f.c, 0, 0.0, t0, 0, 0.0))
        f.set_values(changed[f.name])
        f.check("fmi2EnterInitializationMode", f.f_enter(f.c))
    r, row = buf.hist, buf.rec[buf.hist]
    P = lay.comps["plant"]
    for dst, src, comp in P.feeds:   # connected plant inputs start at their sources' start values
        row[dst] = start_value(system.components[comp], lay.names[src].split(".", 1)[1])
    for s in [p.plant, *p.stages]:
        f = s.fmu
        if s is not p.plant:
            for d, src, n in s.copies:
                row[d:d + n] = row[src:src + n]
        addr = buf.rec.ctypes.data + r * buf.rec.strides[0]
        f.check("fmi2SetReal", f.set_real(f.c, s.vr_in.ctypes.data, len(s.vr_in), addr + s.col_in * 8))
        f.check("fmi2ExitInitializationMode", f.f_exit(f.c))
        f.state = "initialized"
        f.check("fmi2GetReal", f.get_real(f.c, s.vr_out.ctypes.data, len(s.vr_out), addr + s.col_out * 8))
        _read_disc(s, buf, r, t0)
    # outputs after initialisation: the commands before the first delayed ones
    buf.rec[:buf.hist] = buf.rec[buf.hist]


def _read_disc(s: Stage, buf: Buffer, r: int, t: float) -> None:
    f, d = s.fmu, buf.disc.ctypes.data + r * buf.disc.strides[0] + s.disc_col * 4
    if len(s.vr_bool):
        st = f.get_bool(f.c, s.vr_bool.ctypes.data, len(s.vr_bool), d)
        if st > 1:
            f.fail("fmi2GetBoolean", st, t)
    if len(s.vr_int):
        st = f.get_int(f.c, s.vr_int.ctypes.data, len(s.vr_int), d + 4 * len(s.vr_bool))
        if st > 1:
            f.fail("fmi2GetInteger", st, t)


# ------------------------------------------------------------------ stepping + recording
def _step_all(p: Plan, lay: Layout, loop: str, sinks: list) -> int:
    """Step chunk by chunk; each finished block of full-rate rows (time and discrete outputs filled in)
    goes to every sink. Returns the number of steps."""
    if loop == "c":
        from .cloop import CompiledLoop

        step = CompiledLoop(p).step
    else:
        def step(k: int) -> tuple[int, int]:
            return step_python(p, k)
    buf, c_disc = p.buf, lay.comps["plant"].c_disc
    ndisc = sum(len(c.bools) + len(c.ints) for c in lay.comps.values())
    k = 0
    while True:
        status, k = step(k)
        n = (k - buf.k_base + 1) if status == END else buf.chunk
        block = buf.rec[buf.hist:buf.hist + n]
        block[:, 0] = p.t0 + p.h * np.arange(buf.k_base, buf.k_base + n)
        block[:, c_disc:c_disc + ndisc] = buf.disc[buf.hist:buf.hist + n, :ndisc]
        t_sink = _time.perf_counter()
        for sink in sinks:
            sink(block, buf.k_base, status == END)
        p.sink_s += _time.perf_counter() - t_sink
        if status == END:
            return k
        buf.roll()
        p.sensors.fill(buf)


def default_loop() -> str:
    """The stepping loop: CO_SIM_LOOP (c or python) from the environment, c by default."""
    loop = os.environ.get("CO_SIM_LOOP", "c") or "c"
    if loop not in LOOPS:
        raise SimulationError(f"CO_SIM_LOOP={loop!r}: allowed: {', '.join(LOOPS)}")
    return loop


def run(scn: Scenario, reuse_instances: bool = False, compute: bool = True, loop: str | None = None,
        out_dir: str | os.PathLike | None = None, keep_data: bool = True, progress: bool = False) -> RunResult:
    """Run one scenario. `loop`: "c" (compiled, default) or "python" (the reference, bit-identical).
    `reuse_instances`: keep the instances (terminated and reset) for the next run, else free them; a run
    takes over the reset instances the pool holds (kept by an earlier run or by the preflight check).
    With `out_dir` the recorded signals stream into its result file as the run goes and kpi.json and
    timing.json are written at the end; `keep_data` keeps them in memory too (RunResult.data).
    `progress`: a progress bar in simulated seconds, shown only when stderr is a terminal."""
    wall0, cpu0 = _time.perf_counter(), _time.process_time()
    loop = loop or default_loop()
    if loop not in LOOPS:
        raise SimulationError(f"unknown stepping loop {loop!r}; allowed: {', '.join(LOOPS)}")
    system = scn.system
    st = _static(system)
    lay = st.lay
    insts = {n: instance(system, n) for n in ["plant", *lay.order]}
    rec = Recorder(lay.names, scn.output, out_dir, keep_data)
    bar = kpi = None
    ok = False
    try:
        road = scn.road.compile(scn.tire_model, scn.road_reference)
        changed = _changed_all(scn)
        p = _plan(scn, st, insts, road)
        _initialise(scn, lay, insts, p, True, changed)    # takes over reset instances the pool holds
        kpi = _kpi_sink(scn, lay) if compute else None   # after the FMUs had their say about their inputs
        sinks = [rec.add_block] + ([kpi.add_block] if kpi is not None else [])
        bar = _Progress(scn.t_max, scn.name) if progress else None
        if bar is not None:
            sinks.append(bar.add_block)
        loop0, loop_cpu0 = _time.perf_counter(), _time.process_time()
        k = _step_all(p, lay, loop, sinks)
        loop_s, loop_cpu = _time.perf_counter() - loop0, _time.process_time() - loop_cpu0
        ok = True
    finally:
        for f in reversed(list(insts.values())):
            try:
                f.finish(keep=reuse_instances and ok)
            except Exception:
                f.free()
        if not ok:
            rec.abort()
        if bar is not None:
            bar.close()
    wall, cpu = _time.perf_counter() - wall0, _time.process_time() - cpu0
    meta = _meta(scn, lay, system, k, wall, loop_s, loop0 - wall0, rec, road, changed)
    meta["cpu_s"], meta["loop_cpu_s"] = cpu, loop_cpu     # process CPU time of wall_s, loop_s
    meta["loop"] = loop
    meta["record_s"] = p.sink_s   # recording, KPIs and progress, part of loop_s
    meta["stepping_real_time_factor"] = meta["simulated_s"] / max(loop_s - p.sink_s, 1e-12)
    try:
        kpis = kpi.result() if kpi is not None else {}
        if out_dir is not None:   # the result file gets its name, then kpi.json completes the run's folder
            rec.commit()
            write_kpi_timing(out_dir, kpis, meta)
    except BaseException:
        rec.abort()
        raise
    return RunResult(rec.data(), kpis, meta)


class _Progress:
    """tqdm bar in simulated seconds; tqdm shows nothing when stderr is no terminal (CI, pipes)."""

    def __init__(self, t_max: float, name: str):
        from tqdm import tqdm

        self.bar = tqdm(total=round(t_max, 3), desc=name, unit=" s", disable=None, leave=False,
                        bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.0f} s simulated "
                                   "[{elapsed}<{remaining}]")
        self.t: float | None = None

    def add_block(self, block: np.ndarray, k0: int, last: bool) -> None:
        if len(block):
            self.t = float(block[0, 0]) if self.t is None else self.t
            self.bar.update(float(block[-1, 0]) - self.t)
            self.t = float(block[-1, 0])

    def close(self) -> None:
        self.bar.close()


# ------------------------------------------------------------------ KPIs and run information
class _LapSink:
    def __init__(self, scn: Scenario, lay: Layout):
        assert scn.lap is not None
        self.acc = LapKpis(read_track(scn.lap.track_file), laps=scn.lap.laps)
        self.cols = [i for i, n in enumerate(lay.names) if n in _LAP_NEED]
        self.names = [lay.names[i] for i in self.cols]

    def add_block(self, block: np.ndarray, k0: int, last: bool) -> None:
        self.acc.add({n: block[:, i] for n, i in zip(self.names, self.cols, strict=True)})

    def result(self) -> dict[str, object]:
        return self.acc.result()


class _StopSink:
    def __init__(self, scn: Scenario, lay: Layout):
        self.kpis = StopKpis(lay.names, v_stop=scn.v_stop,  # accumulated: memory independent of the duration
                             wheelbase=float(scn.parameters["plant"].get("wheelbase", WHEELBASE)))

    def add_block(self, block: np.ndarray, k0: int, last: bool) -> None:
        self.kpis.add_block(block)

    def result(self) -> dict[str, object]:
        return self.kpis.result()


def _kpi_sink(scn: Scenario, lay: Layout) -> _LapSink | _StopSink:
    return _LapSink(scn, lay) if scn.lap is not None else _StopSink(scn, lay)


_LAP_NEED = frozenset(["time", "driver.lap_count", "plant.v_x", "plant.v_y", "plant.s", "plant.x", "plant.y"]
                      + [f"plant.{q}_{w}" for q in ("x", "y", "slip") for w in WHEELS]
                      + [f"abs.abs_active_{w}" for w in WHEELS])


def _meta(scn: Scenario, lay: Layout, system: System, k: int, wall: float, loop_s: float, init_s: float,
          rec: Recorder, road: CompiledRoad, changed: dict[str, dict[str, object]]) -> dict[str, object]:
    n, h = k + 1, scn.step
    pa = scn.parameters.get("abs", {})
    meta: dict[str, object] = {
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
        "init_s": init_s,
        "real_time_factor": ((n - 1) * h / wall) if wall > 0 else math.inf,
        "abs_enabled": scn.abs_enabled,
        "v_stop": scn.v_stop,
        "road_reference": road.reference,
        "tire_model": scn.tire_model,
        "wheel_radius": float(scn.parameters["plant"].get("R_wheel", pa.get("r_wheel", 0.229))),
        "slip_target": pa.get("slip_target"),
        "sensors": dict(vars(scn.sensors)),
        "parameters": changed,
        "output": {"file": scn.output.file_name, "format": scn.output.format, "interval_steps": scn.output.interval,
                   "signals": len(rec.names), "rows": rec.rows},
    }
    if scn.lap is not None:
        meta["lap"] = {"laps": scn.lap.laps, "track_file": str(scn.lap.track_file)}
    return meta


def _changed_all(scn: Scenario) -> dict[str, dict[str, object]]:
    return {c: changed_params(scn.system.components[c], vals) for c, vals in scn.parameters.items()}
