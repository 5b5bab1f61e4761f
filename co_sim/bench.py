"""`make bench` for the master: python -m co_sim.bench [--quick] [--out BENCHMARKS.md].

1. Real-time factor of the default ABS stop (scenarios/default.toml, ABS on),
   and of the FSG lap with ABS (scenarios/lap_fsg.toml; target >= 50 as well).
2. Master cost per step against a bare closed loop of fmpy calls doing the same
   FMI calls and the same physics (plant outputs -> driver -> controller ->
   valve and driver commands -> plant), once through fmpy's FMU2Slave methods
   (lists in, lists out) and once through preallocated ctypes buffers (the
   floor: FMU time plus call cost).
3. Our master against libcosim (libcosimpy) on the same SSP, 100 bar held from
   t = 0 on plant and controller, ABS on, fixed 1.4 s; wall-time ratio.
4. Sweep throughput on a local dask cluster with 1 and 2 worker processes
   (cluster started and FMUs loaded before timing).
Each timing is the best of a few repetitions. The results are printed as a
table and replace this section of BENCHMARKS.md (the other sections stay).
"""

from __future__ import annotations

import argparse
import ctypes
import math
import os
import platform
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .signals import COMMAND_SIGNALS, DRIVER_SIGNALS, PLANT_TO_DRIVER, SENSOR_SIGNALS

ROOT = Path(__file__).resolve().parent.parent


def _best(f, reps: int) -> tuple[float, object]:
    best, out = math.inf, None
    for _ in range(reps):
        t0 = time.perf_counter()
        out = f()
        best = min(best, time.perf_counter() - t0)
    return best, out


def bench_default(reps: int) -> dict:
    from .master import run
    from .scenario import load_scenario

    scn = load_scenario(ROOT / "scenarios" / "default.toml", overrides={"abs.enabled": True})
    run(scn)  # load libraries once
    wall, res = _best(lambda: run(scn), reps)
    sim_wall = min(run(scn).meta["wall_s"] for _ in range(reps))
    return {"steps": res.meta["steps"], "sim_s": res.meta["simulated_s"], "wall_s": wall, "sim_wall_s": sim_wall,
            "rtf_sim": res.meta["simulated_s"] / sim_wall,
            "rtf": res.meta["simulated_s"] / wall, "us_per_step": wall / res.meta["steps"] * 1e6,
            "scenario": scn, "kpi": res.kpis}


@dataclass
class _BareLoop:
    """The initialised FMUs of a bare loop and the value references of what it passes on."""
    plant: Any
    ctrl: Any
    drv: Any                 # None without a Driver component (the scenario's pedal ramp instead)
    plant_out: list[int]     # sensors, then the driver's view of the car
    ctrl_in: list[int]       # sensors, then p_master
    ctrl_out: list[int]      # valve commands
    plant_in: list[int]      # valve commands, then the driver's commands (or p_master)
    drv_in: list[int]
    drv_out: list[int]
    p_master: list[float]    # the ramp per step, used only without a driver


def _bare_setup(scn, fmus: dict, steps: int) -> _BareLoop:
    """Set up, parameterise and initialise the FMUs in the master's order (each from its sources' initial
    outputs)."""
    from .layout import changed_params

    comps = scn.system.components
    plant, ctrl, drv = fmus["plant"], fmus["abs"], fmus.get("driver")
    d_in, d_out = list(PLANT_TO_DRIVER), list(DRIVER_SIGNALS)
    b = _BareLoop(plant, ctrl, drv, [plant.vr(n) for n in SENSOR_SIGNALS + (d_in if drv else [])],
                  [ctrl.vr(n) for n in SENSOR_SIGNALS] + [ctrl.vr("p_master")],
                  [ctrl.vr(n) for n in COMMAND_SIGNALS],
                  [plant.vr(n) for n in COMMAND_SIGNALS + (d_out if drv else ["p_master"])],
                  [drv.vr(n) for n in d_in] if drv else [], [drv.vr(n) for n in d_out] if drv else [],
                  [scn.driver.p_master(k * scn.step) for k in range(steps)])
    for n, f in fmus.items():
        f.setupExperiment(startTime=0.0)
        f.set_values(changed_params(comps[n], scn.parameters[n]))
        f.enterInitializationMode()
    ns = len(SENSOR_SIGNALS)
    plant.exitInitializationMode()
    y0 = plant.getReal(b.plant_out)
    if drv:
        drv.setReal(b.drv_in, y0[ns:])
        drv.exitInitializationMode()
        p0 = drv.getReal(b.drv_out)[0]
    else:
        p0 = scn.driver.p_master(0.0)
    ctrl.setReal(b.ctrl_in, y0[:ns] + [p0])
    ctrl.exitInitializationMode()
    return b


def _steps_fmpy(b: _BareLoop, steps: int, h: float) -> None:
    """The loop through fmpy's FMU2Slave methods: lists in, lists out."""
    ns = len(SENSOR_SIGNALS)
    plant, ctrl, drv = b.plant, b.ctrl, b.drv
    for k in range(steps):
        t = k * h
        y = plant.getReal(b.plant_out)
        if drv:
            drv.setReal(b.drv_in, y[ns:])
            drv.doStep(t, h)
            dcmd = drv.getReal(b.drv_out)
        else:
            dcmd = [b.p_master[k]]
        ctrl.setReal(b.ctrl_in, y[:ns] + dcmd[:1])
        ctrl.doStep(t, h)
        u = ctrl.getReal(b.ctrl_out)
        plant.setReal(b.plant_in, u + dcmd)
        plant.doStep(t, h)


def _steps_ctypes(b: _BareLoop, steps: int, h: float) -> None:
    """The floor: preallocated ctypes buffers and value-reference arrays, the FMI calls bound to locals."""
    D, U = ctypes.c_double, ctypes.c_uint
    ns, nc, nd, n_drv_in = len(SENSOR_SIGNALS), len(COMMAND_SIGNALS), len(b.drv_out), len(b.drv_in)
    plant_out, ctrl_in, plant_in = (D * len(b.plant_out))(), (D * len(b.ctrl_in))(), (D * len(b.plant_in))()
    vr_plant_out, vr_ctrl_in, vr_ctrl_out, vr_plant_in = (
        (U * len(x))(*x) for x in (b.plant_out, b.ctrl_in, b.ctrl_out, b.plant_in))
    plant_get, plant_set, plant_step = b.plant.fmi2GetReal, b.plant.fmi2SetReal, b.plant.fmi2DoStep
    ctrl_set, ctrl_step, ctrl_get = b.ctrl.fmi2SetReal, b.ctrl.fmi2DoStep, b.ctrl.fmi2GetReal
    plant_c, ctrl_c = b.plant.component, b.ctrl.component
    n_plant_out, n_ctrl_in, n_plant_in = len(b.plant_out), len(b.ctrl_in), len(b.plant_in)
    sz = ctypes.sizeof(D)
    addr_plant_out, addr_ctrl_in = ctypes.addressof(plant_out), ctypes.addressof(ctrl_in)
    memmove = ctypes.memmove
    if b.drv:
        drv_in = (D * n_drv_in)()
        vr_drv_in, vr_drv_out = ((U * len(x))(*x) for x in (b.drv_in, b.drv_out))
        drv_set, drv_step, drv_get, drv_c = b.drv.fmi2SetReal, b.drv.fmi2DoStep, b.drv.fmi2GetReal, b.drv.component
        addr_drv_in = ctypes.addressof(drv_in)
        # the driver writes its commands straight behind the valve commands in the plant's inputs
        drv_cmds = ctypes.cast(ctypes.addressof(plant_in) + nc * sz, ctypes.POINTER(D))
        for k in range(steps):
            t = k * h
            plant_get(plant_c, vr_plant_out, n_plant_out, plant_out)
            memmove(addr_drv_in, addr_plant_out + ns * sz, n_drv_in * sz)
            drv_set(drv_c, vr_drv_in, n_drv_in, drv_in)
            drv_step(drv_c, t, h, 1)
            drv_get(drv_c, vr_drv_out, nd, drv_cmds)
            memmove(addr_ctrl_in, addr_plant_out, ns * sz)
            ctrl_in[ns] = plant_in[nc]  # p_master
            ctrl_set(ctrl_c, vr_ctrl_in, n_ctrl_in, ctrl_in)
            ctrl_step(ctrl_c, t, h, 1)
            ctrl_get(ctrl_c, vr_ctrl_out, nc, plant_in)
            plant_set(plant_c, vr_plant_in, n_plant_in, plant_in)
            plant_step(plant_c, t, h, 1)
    else:
        p_master = b.p_master
        for k in range(steps):
            t = k * h
            plant_get(plant_c, vr_plant_out, n_plant_out, plant_out)
            memmove(addr_ctrl_in, addr_plant_out, ns * sz)
            ctrl_in[ns] = p_master[k]
            ctrl_set(ctrl_c, vr_ctrl_in, n_ctrl_in, ctrl_in)
            ctrl_step(ctrl_c, t, h, 1)
            ctrl_get(ctrl_c, vr_ctrl_out, nc, plant_in)
            plant_in[nc] = p_master[k]
            plant_set(plant_c, vr_plant_in, n_plant_in, plant_in)
            plant_step(plant_c, t, h, 1)


def _bare_loop(scn, steps: int, raw: bool) -> float:
    """Closed loop with plain fmpy calls (no recording, no road map, no sensor model): plant outputs ->
    driver -> controller -> plant, one set, step and get of the real signals the loop passes on per FMU.
    (The master also reads every other output, the discrete ones with a getBoolean and a getInteger per
    FMU and step, to record them.) raw: through ctypes buffers (_steps_ctypes), else fmpy's methods.
    Returns the stepping's wall time."""
    from .slave import FMU2NamedSlave

    system = scn.system
    names = [n for n in ("plant", "driver", "abs") if n in system.components]
    fmus = {n: FMU2NamedSlave(system.components[n].unzip_dir, system.components[n].md, n) for n in names}
    for f in fmus.values():
        f.instantiate()
    try:
        b = _bare_setup(scn, fmus, steps)
        t0 = time.perf_counter()
        (_steps_ctypes if raw else _steps_fmpy)(b, steps, scn.step)
        wall = time.perf_counter() - t0
        for f in fmus.values():
            f.terminate()
    finally:
        for f in fmus.values():
            f.freeInstance()
    return wall


def bench_lap(reps: int) -> dict:
    """Real-time factor of the FSG lap with ABS (scenarios/lap_fsg.toml), and the master's cost per step
    against the bare loops on the same lap."""
    from .master import run
    from .scenario import load_scenario

    scn = load_scenario(ROOT / "scenarios" / "lap_fsg.toml", overrides={"abs.enabled": True})
    run(scn, compute=False)  # load libraries and the track once
    walls, loops, res = [], [], None
    for _ in range(reps):
        res = run(scn, compute=False)
        walls.append(res.meta["wall_s"])
        loops.append(res.meta["loop_s"])
    n = res.meta["steps"]
    fmpy = min(_bare_loop(scn, n, raw=False) for _ in range(max(1, reps - 1)))
    raw_ = min(_bare_loop(scn, n, raw=True) for _ in range(max(1, reps - 1)))
    return {"steps": n, "sim_s": res.meta["simulated_s"], "wall_s": min(walls),
            "rtf": res.meta["simulated_s"] / min(walls), "master_us": min(loops) / n * 1e6,
            "fmpy_us": fmpy / n * 1e6, "raw_us": raw_ / n * 1e6, "ratio_fmpy": min(loops) / fmpy,
            "ratio_raw": min(loops) / raw_}


def bench_overhead(scn, steps: int, reps: int) -> dict:
    from .master import run

    # the master on exactly `steps` steps: same scenario, stop by time only
    scn_t = _copy_with(scn, t_max=steps * scn.step, v_stop=1e-9)
    n = run(scn_t, compute=False).meta["steps"]
    m, f, r = [], [], []
    for _ in range(reps):  # interleaved: load changes on a shared machine hit all three alike
        m.append(run(scn_t, compute=False).meta["loop_s"])  # stepping loop only, like the bare loops
        f.append(_bare_loop(scn, n, raw=False))
        r.append(_bare_loop(scn, n, raw=True))
    wall_master, wall_fmpy, wall_raw = min(m), min(f), min(r)
    return {"steps": n, "master_us": wall_master / n * 1e6, "fmpy_us": wall_fmpy / n * 1e6,
            "raw_us": wall_raw / n * 1e6, "ratio_fmpy": wall_master / wall_fmpy, "ratio_raw": wall_master / wall_raw}


def _copy_with(scn, **kw):
    import copy

    s = copy.copy(scn)
    for k, v in kw.items():
        setattr(s, k, v)
    return s


def bench_libcosim(reps: int, t_end: float = 1.4) -> dict:
    """Both masters on the SSP: 100 bar from t = 0.1 s on plant and controller, fixed end time."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver

    from .master import run
    from .scenario import load_scenario
    from .system import default_system_path

    ssp = default_system_path()
    log_output_level(CosimLogLevel.ERROR)
    p_brake, t_brake = 100e5, 0.1
    out = {"t_end": t_end}

    for abs_on in (False, True):
        def lc_run(abs_on: bool = abs_on) -> tuple[float, list[float], float]:
            c0 = time.perf_counter()
            ex = CosimExecution.from_ssp_file(str(ssp), step_size=int(1e6))
            obs = CosimObserver.create_last_value()
            ex.add_observer(obs)
            man = CosimManipulator.create_override()
            ex.add_manipulator(man)
            pi, ai = ex.slave_index_from_instance_name("plant"), ex.slave_index_from_instance_name("abs")
            pv = {v.name.decode(): v.reference for v in ex.slave_variables(pi)}
            av = {v.name.decode(): v.reference for v in ex.slave_variables(ai)}
            ex.boolean_initial_value(ai, av["abs_enabled"], abs_on)
            t0 = time.perf_counter()
            create = t0 - c0
            ok = ex.simulate_until(int(round(t_brake * 1e9)))
            man.slave_real_values(pi, [pv["p_master"]], [p_brake])
            man.slave_real_values(ai, [av["p_master"]], [p_brake])
            ok = ok and ex.simulate_until(int(round(t_end * 1e9)))
            wall = time.perf_counter() - t0
            if not ok:
                raise RuntimeError("libcosim simulation failed")
            return wall, obs.last_real_values(pi, [pv["v_x"], pv["s"]]), create

        with tempfile.TemporaryDirectory() as d:
            p = Path(d) / "hold.toml"
            p.write_text(f'system = "{ssp}"\n[abs]\nenabled = {str(abs_on).lower()}\n[driver]\n'
                         f'pressure_bar = {p_brake / 1e5}\nt_brake = {t_brake}\nramp_s = 0.0\n'
                         f'[stop]\nv_min = 0.01\nt_max = {t_end}\n')
            scn = load_scenario(p)
        ours, lc = [], []
        for _ in range(reps):  # interleaved: load changes on a shared machine hit both alike
            res = run(scn, compute=False)
            ours.append(res.meta["loop_s"] + res.meta["init_s"])
            lc.append(lc_run())
        wall_lc, (v_lc, s_lc), create = min(lc, key=lambda x: x[0])
        d = res.data
        key = "on" if abs_on else "off"
        out[key] = {"ours_s": min(ours), "libcosim_s": wall_lc, "ratio": min(ours) / wall_lc, "lc_create_s": create,
                    "v_ours": float(d["plant.v_x"][-1]), "v_lc": float(v_lc),
                    "s_ours": float(d["plant.s"][-1]), "s_lc": float(s_lc)}
    return out


def bench_sweep(n_cases: int) -> dict:
    from .sweep_bench import bench_sweep as sweep_bench

    return sweep_bench(n_cases)


def bench_tire_models(reps: int) -> dict:
    """The tyre models: the plant alone with the NN tyre (tire_model = 3, trained on synthetic TTC-layout runs
    of the R25B) against the MF 6.1 R25B, each replaying its own default ABS stop, side by side."""
    from .tire.compare import overrides_for, plant_step_cost
    from .tire.dataset import build
    from .tire.mf import read_tir
    from .tire.nn import train_nn, write_nn
    from .tire.synth import synth_run, write_run

    with tempfile.TemporaryDirectory() as d:
        tir = read_tir(ROOT / "src" / "plant_c" / "resources" / "Hoosier_18x7.5-10_R25B.tir")
        runs = [write_run(Path(d) / f"{k}.dat", synth_run(tir, k, seed=i), "si") for i, k in enumerate(("long", "lat"))]
        nn = Path(d) / "nn.toml"
        write_nn(nn, train_nn(build(runs), 1080.0, maxiter=800), ["bench"])
        mf_us = nn_us = math.inf
        for _ in range(reps):
            mf_us = min(mf_us, plant_step_cost(overrides_for("mf61", None), 1)[0] * 1e6)
            nn_us = min(nn_us, plant_step_cost(overrides_for("nn", nn), 1)[0] * 1e6)
    return {"mf_us": mf_us, "nn_us": nn_us, "ratio": mf_us / nn_us}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m co_sim.bench")
    ap.add_argument("--quick", action="store_true", help="fewer repetitions and cases")
    ap.add_argument("--out", default=str(ROOT / "BENCHMARKS.md"))
    ap.add_argument("--no-sweep", action="store_true")
    a = ap.parse_args(argv)
    reps = 2 if a.quick else 3

    print("1/4 default ABS stop and FSG lap ...", flush=True)
    d = bench_default(reps)
    lap = bench_lap(reps)
    print("2/4 master overhead against bare fmpy loops ...", flush=True)
    o = bench_overhead(d["scenario"], d["steps"], reps)
    from .scenario import load_scenario

    scn_off = load_scenario(ROOT / "scenarios" / "default.toml", overrides={"abs.enabled": False})
    o_off = bench_overhead(scn_off, d["steps"], reps)
    print("3/4 libcosim on the same SSP ...", flush=True)
    lc = bench_libcosim(reps + 3)
    sw = None
    if not a.no_sweep:
        print("4/4 sweep throughput, 1 and 2 workers ...", flush=True)
        sw = bench_sweep(8 if a.quick else 16)

    rows = [
        ("Default ABS stop (100 km/h dry, 1 ms), whole run() call", f"{d['steps']} steps, {d['sim_s']:.3f} s "
         f"simulated in {d['wall_s']:.3f} s: real-time factor **{d['rtf']:.1f}** ({d['us_per_step']:.0f} us/step, "
         "including set-up and KPIs; target >= 50)"),
        ("Default ABS stop, instantiate + initialise + step", f"{d['sim_wall_s']:.3f} s: real-time factor "
         f"**{d['rtf_sim']:.1f}**"),
    ]
    rows.append(("FSG lap with ABS (scenarios/lap_fsg.toml, 1 ms), instantiate + initialise + step",
                 f"{lap['steps']} steps, {lap['sim_s']:.2f} s simulated in {lap['wall_s']:.3f} s: real-time "
                 f"factor **{lap['rtf']:.1f}** (target >= 50)"))
    for label, oo in (("default stop ABS on", o), ("default stop ABS off", o_off), ("FSG lap", lap)):
        rows += [
            (f"Master per step, {label}", f"{oo['master_us']:.1f} us (stepping loop, recording every "
             "output of every FMU)"),
            (f"Bare fmpy loop per step, {label} (FMU2Slave methods)", f"{oo['fmpy_us']:.1f} us -> master/bare = "
             f"**{oo['ratio_fmpy']:.3f}** (target < 1.20)"),
            (f"Bare ctypes loop per step, {label} (preallocated buffers)", f"{oo['raw_us']:.1f} us -> master/bare = "
             f"**{oo['ratio_raw']:.3f}**; " + (f"master's own cost {oo['master_us'] - oo['raw_us']:.1f} us/step"
                                               if oo['master_us'] > oo['raw_us'] else
                                               f"the compiled loop saves {oo['raw_us'] - oo['master_us']:.1f} us/step "
                                               "of Python call overhead")),
        ]
    rows += [
        (f"Same SSP, ABS off, 100 bar from 0.1 s to {lc['t_end']} s: ours vs libcosim",
         f"{lc['off']['ours_s']:.3f} s vs {lc['off']['libcosim_s']:.3f} s -> ours/libcosim = "
         f"**{lc['off']['ratio']:.2f}** (target <= 1); v_x at end {lc['off']['v_ours']:.4f} vs "
         f"{lc['off']['v_lc']:.4f} m/s"),
        (f"Same SSP, ABS on, 100 bar from 0.1 s to {lc['t_end']} s: ours vs libcosim",
         f"{lc['on']['ours_s']:.3f} s vs {lc['on']['libcosim_s']:.3f} s -> ratio {lc['on']['ratio']:.2f}; "
         f"v_x at end {lc['on']['v_ours']:.3f} vs {lc['on']['v_lc']:.3f} m/s (see note: not the same work)"),
    ]
    if sw:
        from .sweep_bench import rows as sweep_rows

        rows += sweep_rows(sw)
    tm = bench_tire_models(reps)
    rows.append(("Plant alone, NN tyre (tire_model 3) vs MF 6.1 R25B, own default ABS stop replayed (fmi2 calls)",
                 f"{tm['nn_us']:.1f} vs {tm['mf_us']:.1f} us/step (CPU) -> NN speed **{tm['ratio']:.2f}x** the MF's "
                 "(target >= 0.6)"))
    width = max(len(r[0]) for r in rows)
    print()
    for k, v in rows:
        print(f"{k.ljust(width)}  {v.replace('**', '')}")
    md = ["# Benchmarks (co-simulation master)", "",
          f"`make bench` (`python -m co_sim.bench`) on {platform.node()}, {os.cpu_count()} CPU(s), "
          f"Python {platform.python_version()}, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}. "
          "Best of several repetitions; the machine is shared, so expect some noise.", "",
          "| measurement | result |", "|---|---|"]
    md += [f"| {k} | {v} |" for k, v in rows]
    md += ["", "Notes:",
           "- The bare loops run the same closed loop (plant outputs -> driver -> controller -> valve and driver "
           "commands -> plant) with one set, one step and one get of the real signals it passes on per FMU, "
           "without recording, road map or sensor model, so the FMUs do identical work. The master reads every "
           "output of every FMU to record it, which takes a getBoolean and a getInteger per FMU and step more: "
           "six calls of its own cost per step.",
           "- libcosim runs the SSP with its fixed-step algorithm (FMUs stepped in parallel with the inputs of the "
           "previous step, Jacobi-type), ours Gauss-Seidel. With ABS off both do the same work (end states agree). "
           "With ABS on the end speeds tell whether they did: if libcosim initialises the controller before it "
           "has the plant's outputs, the controller's speed estimate starts at 0, ABS stays inactive and the "
           "wheels lock, which is far cheaper for the plant than ABS cycling, and that row is no like-for-like "
           "timing.",
           "- Both masters run the same three FMUs (plant, driver in its brake-test mode, controller); the driver's "
           "pressure is overridden by the 100 bar step in libcosim and is the same step in ours.",
           "- libcosim steps its FMUs on a thread pool; on a loaded machine its wall time varies several-fold between "
           "repetitions (best of several is shown).",
           "- Time of ours = fmi2Instantiate + initialisation + stepping loop (the FMUs are extracted once per "
           "process); libcosim's = its simulate calls (initialisation + stepping). libcosim's "
           f"execution setup from the .ssp (unpacking, instantiation) took another {lc['off']['lc_create_s']:.3f} s.",
           f"- Default KPIs (ABS): stopping distance {d['kpi']['stopping_distance_m']:.2f} m, adhesion utilisation "
           f"{d['kpi']['adhesion_utilisation']:.3f}."]
    from .targets import update_markdown

    update_markdown(a.out, "\n".join(md) + "\n", md[0])  # the other writers' sections stay
    print(f"\nupdated the section '{md[0]}' in {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
