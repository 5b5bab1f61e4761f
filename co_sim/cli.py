"""Command line: python -m co_sim {default,run,compare,sweep,targets,plot,tune,build-ssp,tire}."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from .kpi import format_table
from .results import ResultFileError, atomic_write_text

ROOT = Path(__file__).resolve().parent.parent


class UsageError(Exception):
    """A bad command line (an output path that cannot be written)."""


def _validate(path: str, overrides: dict | None = None):
    """The scenario, loaded and checked against what its FMUs accept (nothing simulated yet)."""
    from .preflight import check_initialisation
    from .scenario import load_scenario

    scn = load_scenario(path, overrides=overrides)
    check_initialisation(scn)
    return scn


def _check_out(out: Path | str) -> None:
    """Refuse an output folder that cannot be created or written, before anything runs."""
    p = Path(out).absolute()
    if p.exists() and not p.is_dir():
        raise UsageError(f"--out {out}: exists and is not a folder")
    q = p
    while not q.exists():
        q = q.parent
    if not q.is_dir():
        raise UsageError(f"--out {out}: {q} is a file, not a folder")
    if not os.access(q, os.W_OK | os.X_OK):
        raise UsageError(f"--out {out}: {q} is not writable")


def _run(scn, out: Path | None = None, keep: bool = True, loop: str | None = None):
    """One run; with `out` its results stream into that folder as it goes (progress bar on a terminal)."""
    from .master import run

    return run(scn, out_dir=out, keep_data=keep, loop=loop, progress=out is not None)


def _run_scenario(path: str, overrides: dict | None = None, out: Path | None = None, keep: bool = True,
                  loop: str | None = None):
    return _run(_validate(path, overrides), out, keep, loop)


def _write(out: Path, res, plots: bool, title: str) -> None:
    """Plots of a run whose results are already in `out`."""
    if plots:
        from .plots import plot_run

        plot_run(res.data, out, title, res.meta)
        _lap_plots({title: res}, out, title)


def _lap_plots(runs: dict, out: Path, title: str) -> list[Path]:
    """Track maps and speed against distance when the runs are laps (on the first run's track)."""
    laps = [r for r in runs.values() if r.meta.get("lap")]
    if not laps:
        return []
    from .kpi import read_track
    from .plots import plot_laps

    track = read_track(laps[0].meta["lap"]["track_file"])
    return plot_laps({k: r.data for k, r in runs.items() if r.meta.get("lap")}, track, out, title)


def cmd_default(a: argparse.Namespace) -> int:
    from .plots import plot_overlay, plot_run

    scn = a.scenario or str(ROOT / "scenarios" / "default.toml")
    out = Path(a.out or ROOT / "out" / "default")
    _check_out(out)
    scns = {label: _validate(scn, {"abs.enabled": on}) for label, on in (("ABS", True), ("no ABS", False))}
    runs = {label: _run(s, out / ("abs" if label == "ABS" else "no_abs"), loop=a.loop) for label, s in scns.items()}
    plot_run(runs["ABS"].data, out, "ABS", runs["ABS"].meta)
    plot_overlay({k: r.data for k, r in runs.items()}, out, Path(scn).stem)
    meta = runs["ABS"].meta
    print(f"scenario {scn} ({meta['scenario']}: {meta['description']})" if meta["description"] else f"scenario {scn}")
    print(format_table({k: r.kpis for k, r in runs.items()}))
    for k, r in runs.items():
        print(f"{k}: {r.meta['steps']} steps, real-time factor {r.meta['real_time_factor']:.0f} "
              f"({r.meta['stepping_real_time_factor']:.0f} stepping alone, {r.meta['record_s']:.2f} s recording)")
    print(f"results and plots in {out}/")
    return 0


def cmd_run(a: argparse.Namespace) -> int:
    _check_out(a.out)
    out = Path(a.out)
    res = _run_scenario(a.scenario, out=out, keep=a.plots, loop=a.loop)
    _write(out, res, a.plots, Path(a.scenario).stem)
    print(format_table({res.meta["scenario"]: res.kpis}))
    print(f"{res.meta['steps']} steps in {res.meta['wall_s']:.2f} s (real-time factor "
          f"{res.meta['real_time_factor']:.0f}, {res.meta['stepping_real_time_factor']:.0f} stepping alone); "
          f"wrote {out / res.meta['output']['file']}, {out / 'kpi.json'}, "
          f"{out / 'timing.json'}")
    return 0


def cmd_compare(a: argparse.Namespace) -> int:
    if a.b is None:  # one scenario: with and without ABS
        runs_spec = [("ABS", a.a, {"abs.enabled": True}), ("no ABS", a.a, {"abs.enabled": False})]
    else:
        la, lb = Path(a.a).stem, Path(a.b).stem
        if la == lb:
            la, lb = a.a, a.b
        runs_spec = [(la, a.a, None), (lb, a.b, None)]
    if a.out:
        _check_out(a.out)
    scns = {label: _validate(path, ov) for label, path, ov in runs_spec}  # both checked before either runs
    out = Path(a.out) if a.out else None
    runs = {label: _run(scn, out / sub if out else None, loop=a.loop)
            for (label, scn), sub in zip(scns.items(), ("a", "b"), strict=True)}
    (la, ra), (lb, rb) = runs.items()
    print(format_table({la: ra.kpis, lb: rb.kpis}))
    if out:
        from .plots import plot_overlay

        plot_overlay({la: ra.data, lb: rb.data}, out, f"{la} vs {lb}")
        for p in _lap_plots(runs, out, f"{Path(a.a).stem}"):
            print(f"wrote {p}")
        print(f"wrote {out}/")
    return 0


def cmd_sweep(a: argparse.Namespace) -> int:
    from .sweep import SweepInterrupted, run_sweep

    if a.workers is not None and a.scheduler:
        print("error: --workers and --scheduler exclude each other: the scheduler's workers run the cases "
              "(start them with `dask worker ADDRESS --nworkers N --nthreads 1`)", file=sys.stderr)
        return 2
    _check_out(a.out)
    try:
        recs = run_sweep(a.sweep, a.out, workers=a.workers, scheduler=a.scheduler, save_csv=a.save_csv)
    except SweepInterrupted as e:
        print(e, file=sys.stderr)
        return 130
    ok = sum(1 for r in recs.values() if r["status"] == "ok")
    bad = [r for r in recs.values() if r["status"] != "ok"]
    print(f"{ok} case(s) ok, {len(bad)} failed; summary in {Path(a.out) / 'summary.csv'}, report in "
          f"{Path(a.out) / 'report.html'}")
    for r in bad:
        print(f"  failed {r['case']}: {r.get('error', '')[:300]}")
    return 0 if not bad else 1


def cmd_targets(a: argparse.Namespace) -> int:
    import time

    from . import targets as tg

    t0 = time.perf_counter()
    files = a.scenarios or (tg.default_scenarios(a.matrix) if a.matrix else None)
    results = tg.evaluate_targets(files, algorithms=a.algorithms.split(","), workers=a.workers)
    body = tg.section(results, time.perf_counter() - t0)
    print(tg.markdown_table(results), end="")
    if a.md:
        atomic_write_text(a.md, body)
        print(f"wrote {a.md}")
    if a.benchmarks:
        tg.update_markdown(a.benchmarks, body)
        print(f"updated the section '{tg.SECTION_HEADING}' in {a.benchmarks}")
    if a.out:
        out = Path(a.out)
        tg.write_json(out / "targets.json", results)
        atomic_write_text(out / "targets.md", body)
        print(f"wrote {out / 'targets.json'}, {out / 'targets.md'}")
    return 0 if all(r.ok for r in results) else 1


def cmd_plot(a: argparse.Namespace) -> int:
    from .plots import plot_overlay, plot_run
    from .results import read_result

    d = Path(a.dir)

    def result_file(r: Path) -> Path | None:
        return next((r / n for n in ("result.csv", "result.mat") if (r / n).is_file()), None)

    runs = sorted(p for p in d.iterdir() if p.is_dir() and result_file(p)) if d.is_dir() else []
    if result_file(d):
        runs.insert(0, d)
    if not runs:
        print(f"error: no result.csv or result.mat in {d} or its subfolders", file=sys.stderr)
        return 2
    data, track = {}, None
    for r in runs:
        meta = {}
        if (r / "kpi.json").is_file():
            try:
                meta = json.loads((r / "kpi.json").read_text(encoding="utf-8")).get("meta", {})
            except (ValueError, AttributeError) as e:
                raise ResultFileError(f"{r / 'kpi.json'}: not a kpi.json of this toolchain ({e})") from None
            if not isinstance(meta, dict):
                raise ResultFileError(f"{r / 'kpi.json'}: key 'meta' is not a table")
        data[r.name] = read_result(result_file(r))
        for p in plot_run(data[r.name], r, r.name, meta):
            print(f"wrote {p}")
        if track is None and meta.get("lap") and Path(meta["lap"]["track_file"]).is_file():
            track = meta["lap"]["track_file"]
    if len(data) > 1:
        print(f"wrote {plot_overlay(data, d, d.name)}")
    if track is not None:
        from .kpi import read_track
        from .plots import plot_laps

        for p in plot_laps(data, read_track(track), d, d.name):
            print(f"wrote {p}")
    return 0


def cmd_tune(a: argparse.Namespace) -> int:
    from .tune import tune

    tune(a.sweep)
    return 0


def cmd_build_ssp(a: argparse.Namespace) -> int:
    from .ssp import build_system

    print(f"wrote {build_system(a.fmus, a.out, a.with_driver)}")
    return 0


def _loop_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--loop", choices=("c", "python"), default=None,
                   help="stepping loop: c (compiled, default) or python (the readable reference, bit-identical)")


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m co_sim", description="ABS co-simulation master (FMI 2.0, SSP)")
    sub = ap.add_subparsers(dest="cmd")
    p = sub.add_parser("default", help="default.toml with and without ABS, KPI table, plots in out/default/")
    p.add_argument("--scenario", default=None)
    p.add_argument("--out", default=None)
    _loop_option(p)
    p.set_defaults(func=cmd_default)
    p = sub.add_parser("run", help="run one scenario")
    p.add_argument("scenario")
    p.add_argument("--out", required=True)
    p.add_argument("--plots", action="store_true", help="also write the PNG plots")
    _loop_option(p)
    p.set_defaults(func=cmd_run)
    p = sub.add_parser("compare", help="run two scenarios (or one with and without ABS), KPI table side by side")
    p.add_argument("a")
    p.add_argument("b", nargs="?", default=None, help="second scenario [A with ABS off]")
    p.add_argument("--out", default=None)
    _loop_option(p)
    p.set_defaults(func=cmd_compare)
    p = sub.add_parser("sweep", help="run a sweep on dask.distributed")
    p.add_argument("sweep")
    p.add_argument("--out", required=True)
    p.add_argument("--workers", type=int, default=None, help="local worker processes [2]")
    p.add_argument("--scheduler", default=None, help="address of an existing dask scheduler (its workers run the "
                                                     "cases; not with --workers)")
    p.add_argument("--save-csv", action="store_true", help="keep each case's result.csv under OUT/cases/")
    p.set_defaults(func=cmd_sweep)
    p = sub.add_parser("targets", help="the off-straight-line targets: every stability scenario without ABS and "
                                       "with each algorithm; exit 1 when a target is missed")
    p.add_argument("scenarios", nargs="*", help="scenario files [the stability matrix and the Burckhardt jumps]")
    p.add_argument("--matrix", default=None, help="take the scenarios of this sweep file instead")
    p.add_argument("--algorithms", default="fuzzy,pid,threshold,sliding_mode", help="comma-separated")
    p.add_argument("--workers", type=int, default=2, help="processes (1: in this process)")
    p.add_argument("--out", default=None, help="write targets.json and targets.md into this folder")
    p.add_argument("--md", default=None, help="write the section (heading, table, summary) to this file")
    p.add_argument("--benchmarks", default=None,
                   help="replace the targets section of this Markdown file (e.g. BENCHMARKS.md), keep the rest")
    p.set_defaults(func=cmd_targets)
    p = sub.add_parser("plot", help="plots of the runs in DIR")
    p.add_argument("dir")
    p.set_defaults(func=cmd_plot)
    p = sub.add_parser("tune", help="optimise the fuzzy controller's gains")
    p.add_argument("sweep")
    p.set_defaults(func=cmd_tune)
    p = sub.add_parser("build-ssp", help="write fmus/AbsSystem.ssp from the built FMUs")
    p.add_argument("--fmus", default=str(ROOT / "fmus"))
    p.add_argument("--out", default=None)
    g = p.add_mutually_exclusive_group()
    g.add_argument("--with-driver", dest="with_driver", action="store_const", const=True, default=None,
                   help="require fmus/Driver.fmu as component 'driver' (default: included when it exists)")
    g.add_argument("--no-driver", dest="with_driver", action="store_const", const=False,
                   help="plant and controller only")
    p.set_defaults(func=cmd_build_ssp)
    from .tire.cli import add_parser as add_tire_parser

    add_tire_parser(sub)
    return ap


def main(argv: list[str] | None = None) -> int:
    from .kpi import KpiError
    from .master import SimulationError
    from .recording import RecordingError
    from .scenario import ScenarioError
    from .system import SystemFileError
    from .tire import TireDataError

    ap = parser()
    a = ap.parse_args(argv)
    if a.cmd is None:
        a = ap.parse_args(["default"])
    try:
        return a.func(a)
    except (ScenarioError, UsageError, TireDataError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except (SimulationError, SystemFileError, KpiError, ResultFileError, RecordingError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 3
    except OSError as e:  # e.g. an output folder that cannot be written
        print(f"error: cannot write {e.filename}: {e.strerror}" if e.filename else f"error: {e}", file=sys.stderr)
        return 4
