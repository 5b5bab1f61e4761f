"""`make bench` for the master: python -m co_sim.bench [--quick] [--out BENCHMARKS.md].

1. Real-time factor of the default ABS stop (scenarios/default.toml, ABS on).
2. Master cost per step against a bare closed loop of fmpy calls doing the same
   FMI calls and the same physics (sensors -> controller -> valve commands ->
   plant), once through fmpy's FMU2Slave methods (lists in, lists out) and once
   through preallocated ctypes buffers (the floor: FMU time plus call cost).
3. Our master against libcosim (libcosimpy) on the same SSP, 100 bar held from
   t = 0 on plant and controller, ABS on, fixed 1.4 s; wall-time ratio.
4. Sweep throughput on a local dask cluster with 1 and 2 worker processes
   (cluster started and FMUs loaded before timing).
Each timing is the best of a few repetitions. The results are printed as a
table and written to BENCHMARKS.md.
"""

from __future__ import annotations

import argparse
import ctypes
import math
import os
import platform
import tempfile
import time
from pathlib import Path

from .results import atomic_write_text

ROOT = Path(__file__).resolve().parent.parent
WHEELS = ("fl", "fr", "rl", "rr")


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


def _bare_loop(scn, steps: int, raw: bool) -> float:
    """Closed loop with plain fmpy calls (no recording, no road map, no sensor model)."""
    from fmpy import instantiate_fmu

    system = scn.system
    pc, ac = system.components["plant"], system.components["abs"]
    plant = instantiate_fmu(pc.unzip_dir, pc.md, fmi_type="CoSimulation")
    ctrl = instantiate_fmu(ac.unzip_dir, ac.md, fmi_type="CoSimulation")
    pv, av = pc.variables, ac.variables
    sens = [f"omega_{w}" for w in WHEELS] + ["a_x"] + [f"p_{w}" for w in WHEELS]
    cmds = [f"u_valve_{w}" for w in WHEELS]
    vr_p_out = [pv[n].valueReference for n in sens]
    vr_a_in = [av[n].valueReference for n in sens] + [av["p_master"].valueReference]
    vr_a_out = [av[n].valueReference for n in cmds]
    vr_p_in = [pv[n].valueReference for n in cmds] + [pv["p_master"].valueReference]
    h = scn.step
    drv = scn.driver
    try:
        for f, comp in ((plant, "plant"), (ctrl, "abs")):
            f.setupExperiment(startTime=0.0)
            for name, val in scn.parameters[comp].items():
                sv = (pc if comp == "plant" else ac).variables[name]
                if sv.type == "Real" and sv.start is not None and float(sv.start) != float(val):
                    f.setReal([sv.valueReference], [float(val)])
                elif sv.type == "Boolean" and (sv.start in ("true", "1")) != bool(val):
                    f.setBoolean([sv.valueReference], [bool(val)])
                elif sv.type == "Integer" and sv.start is not None and int(sv.start) != int(val):
                    f.setInteger([sv.valueReference], [int(val)])
            f.enterInitializationMode()
        # same initialisation order as the master: the controller starts from the plant's initial outputs
        plant.exitInitializationMode()
        ctrl.setReal(vr_a_in, plant.getReal(vr_p_out) + [drv.p_master(0.0)])
        ctrl.exitInitializationMode()
        p_master = [drv.p_master(k * h) for k in range(steps)]
        t0 = time.perf_counter()
        if not raw:
            for k in range(steps):
                t = k * h
                y = plant.getReal(vr_p_out)
                y.append(p_master[k])
                ctrl.setReal(vr_a_in, y)
                ctrl.doStep(t, h)
                u = ctrl.getReal(vr_a_out)
                u.append(p_master[k])
                plant.setReal(vr_p_in, u)
                plant.doStep(t, h)
        else:
            D, U = ctypes.c_double, ctypes.c_uint
            b_sens = (D * 10)()
            b_cmd = (D * 5)()
            v1, v2, v3, v4 = ((U * len(x))(*x) for x in (vr_p_out, vr_a_in, vr_a_out, vr_p_in))
            gp, sa, sta, ga, sp, stp = (plant.fmi2GetReal, ctrl.fmi2SetReal, ctrl.fmi2DoStep, ctrl.fmi2GetReal,
                                        plant.fmi2SetReal, plant.fmi2DoStep)
            cp, ca = plant.component, ctrl.component
            for k in range(steps):
                t = k * h
                gp(cp, v1, 9, b_sens)
                b_sens[9] = p_master[k]
                sa(ca, v2, 10, b_sens)
                sta(ca, t, h, 1)
                ga(ca, v3, 4, b_cmd)
                b_cmd[4] = p_master[k]
                sp(cp, v4, 5, b_cmd)
                stp(cp, t, h, 1)
        wall = time.perf_counter() - t0
        plant.terminate()
        ctrl.terminate()
    finally:
        plant.freeInstance()
        ctrl.freeInstance()
    return wall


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
    from dask.distributed import Client, LocalCluster, wait

    from .sweep import Case, run_case

    # cases long enough (2-15 s simulated) that the per-task cost of dask does not dominate
    files = ["snow.toml", "jump_high_low.toml", "wet_asphalt.toml", "jump_low_high.toml", "checkerboard.toml",
             "split_mu.toml", "wet_60kmh.toml", "dry_asphalt.toml"]
    cases = []
    for i in range(n_cases):
        f = files[i % len(files)]
        cases.append(Case(f"{f}-{i}", str(ROOT / "scenarios" / f), {"abs.enabled": (i // len(files)) % 2 == 0}))
    out = {}
    for workers in (1, 2):
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                          silence_logs=40) as cluster, Client(cluster) as client:
            warm = [client.submit(run_case, cases[0], pure=False, workers=[w]) for w in client.scheduler_info()
                    ["workers"]]
            wait(warm)
            t0 = time.perf_counter()
            futs = [client.submit(run_case, c, pure=False) for c in cases]
            results = client.gather(futs)
            wall = time.perf_counter() - t0
        bad = [r for r in results if r["status"] != "ok"]
        if bad:
            raise RuntimeError(f"sweep benchmark case failed: {bad[0]['error']}")
        out[workers] = {"cases": len(cases), "wall_s": wall, "cases_per_s": len(cases) / wall}
    out["speedup"] = out[2]["cases_per_s"] / out[1]["cases_per_s"]
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m co_sim.bench")
    ap.add_argument("--quick", action="store_true", help="fewer repetitions and cases")
    ap.add_argument("--out", default=str(ROOT / "BENCHMARKS.md"))
    ap.add_argument("--no-sweep", action="store_true")
    a = ap.parse_args(argv)
    reps = 2 if a.quick else 3

    print("1/4 default ABS stop ...", flush=True)
    d = bench_default(reps)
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
    for label, oo in (("ABS on", o), ("ABS off", o_off)):
        rows += [
            (f"Master per step, default stop {label}", f"{oo['master_us']:.1f} us (stepping loop, recording every "
             "output of both FMUs)"),
            (f"Bare fmpy loop per step, {label} (FMU2Slave methods)", f"{oo['fmpy_us']:.1f} us -> master/bare = "
             f"**{oo['ratio_fmpy']:.3f}** (target < 1.20)"),
            (f"Bare ctypes loop per step, {label} (preallocated buffers)", f"{oo['raw_us']:.1f} us -> master/bare = "
             f"**{oo['ratio_raw']:.3f}**; master's own cost {oo['master_us'] - oo['raw_us']:.1f} us/step"),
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
        rows.append(("Sweep throughput, 1 worker", f"{sw[1]['cases']} cases in {sw[1]['wall_s']:.2f} s: "
                     f"{sw[1]['cases_per_s']:.2f} cases/s"))
        rows.append(("Sweep throughput, 2 workers", f"{sw[2]['cases']} cases in {sw[2]['wall_s']:.2f} s: "
                     f"{sw[2]['cases_per_s']:.2f} cases/s (speed-up {sw['speedup']:.2f})"))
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
           "- The bare loops perform the same FMI calls on the same closed loop (sensors -> controller -> valve "
           "commands -> plant) without recording, road map or sensor model, so the FMUs do identical work.",
           "- libcosim runs the SSP with its fixed-step algorithm (FMUs stepped in parallel with the inputs of the "
           "previous step, Jacobi-type), ours Gauss-Seidel. With ABS off both do the same work (end states agree). "
           "With ABS on they do not: libcosim initialises the controller before it has the plant's outputs, so the "
           "controller's speed estimate starts at 0, ABS stays inactive and the wheels lock, which is far cheaper "
           "for the plant than ABS cycling; that row is no like-for-like timing.",
           "- libcosim steps its FMUs on a thread pool; on a loaded machine its wall time varies several-fold between "
           "repetitions (best of several is shown).",
           "- Time of ours = fmi2Instantiate + initialisation + stepping loop (the FMUs are extracted once per "
           "process); libcosim's = its simulate calls (initialisation + stepping). libcosim's "
           f"execution setup from the .ssp (unpacking, instantiation) took another {lc['off']['lc_create_s']:.3f} s.",
           f"- Default KPIs (ABS): stopping distance {d['kpi']['stopping_distance_m']:.2f} m, adhesion utilisation "
           f"{d['kpi']['adhesion_utilisation']:.3f}."]
    atomic_write_text(a.out, "\n".join(md) + "\n")
    print(f"\nwrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
