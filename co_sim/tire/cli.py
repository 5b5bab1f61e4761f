"""`python -m co_sim tire {fit,synth,compare}`."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ..results import atomic_write_text
from . import TireDataError

MODELS = ("mf61", "burckhardt", "nn")


def fit_model(data, model: str, fnomin: float, hidden: tuple[int, ...] = (10, 10), seed: int = 0) -> tuple:
    """(fitted object, fx curve, fy curve or None); raises TireDataError when the fit fails."""
    if model == "mf61":
        from .fit_mf import fit_mf61
        from .mf import fx0, fy0

        if len(data.lat.F) == 0:
            raise TireDataError("MF 6.1: the runs hold no cornering sweeps (slip angle swept at SR = 0); the .tir "
                                "needs lateral coefficients: add a cornering run")
        f = fit_mf61(data, fnomin)
        return f, (lambda k, fz: fx0(f.coeffs, k, fz)), (lambda a, fz: fy0(f.coeffs, a, fz))
    if model == "burckhardt":
        from .fit_burckhardt import fit_burckhardt

        b = fit_burckhardt(data, fnomin)
        return b, b.fx, None
    if model == "nn":
        from .nn import train_nn

        net = train_nn(data, fnomin, hidden=hidden, seed=seed)
        return net, net.fx, net.fy
    raise TireDataError(f"model '{model}': allowed {', '.join(MODELS)}")


def write_model(path: Path, model: str, obj, header: list[str]) -> None:
    if model == "mf61":
        from .mf import tir_text

        atomic_write_text(path, tir_text(obj.coeffs, header))
    elif model == "burckhardt":
        from .fit_burckhardt import write_burckhardt

        write_burckhardt(path, obj, header)
    else:
        from .nn import write_nn

        write_nn(path, obj, header)


def default_fnomin(loads: np.ndarray) -> float:
    """The load level nearest the mean level, rounded to 10 N (TTC's steps are round numbers)."""
    return float(np.round(loads[np.argmin(np.abs(loads - np.mean(loads)))] / 10.0) * 10.0)


def header_of(data, model: str, fnomin: float) -> list[str]:
    return [f"Tyre fit: {model} from {', '.join(Path(s).name for s in data.sources)}",
            f"zero camber, {data.pressure / 1e3:.1f} kPa; loads {', '.join(f'{x:.0f}' for x in data.loads)} N; "
            f"FNOMIN {fnomin:g} N; ISO/TYDEX axes"]


def cmd_fit(a: argparse.Namespace) -> int:
    from .dataset import build
    from .report import format_errors, load_errors, plot_fit

    data = build(a.runs, axes=a.axes, pressure=a.pressure * 1e3 if a.pressure else None, warmup_s=a.warmup)
    data.check(need_lat=a.model == "mf61")
    fnomin = a.fnomin or default_fnomin(data.loads)
    hidden = tuple(int(x) for x in a.hidden.split(","))
    obj, fx, fy = fit_model(data, a.model, fnomin, hidden, a.seed)
    rows = load_errors(data, fx, fy, braking_only=a.model == "burckhardt")
    print(f"{a.model}: {len(data.long.F)} longitudinal and {len(data.lat.F)} lateral samples at zero camber and "
          f"{data.pressure / 1e3:.0f} kPa, loads {', '.join(f'{x:.0f}' for x in data.loads)} N, FNOMIN {fnomin:g} N")
    print(format_errors(rows))
    out = Path(a.out)
    if a.plots:
        for p in plot_fit(data, fx, fy, Path(a.plots), a.model):
            print(f"wrote {p}")
    write_model(out, a.model, obj, header_of(data, a.model, fnomin))
    print(f"wrote {out}")
    return 0


def cmd_synth(a: argparse.Namespace) -> int:
    from .mf import read_tir
    from .synth import synth_run, write_run

    tir = read_tir(a.tir)
    if not isinstance(tir.get("FNOMIN"), float):
        raise TireDataError(f"{a.tir}: no FNOMIN: not a Magic Formula .tir")
    out = Path(a.out)
    for kind in ("long", "lat"):
        p = out / f"synthetic_{'brake_drive' if kind == 'long' else 'cornering'}.{a.layout}"
        write_run(p, synth_run(tir, kind, seed=a.seed + (kind == "lat"), noise=a.noise), a.units,
                  title=f"synthetic {kind} run from {Path(a.tir).name} (not TTC data)")
        print(f"wrote {p}")
    return 0


def cmd_compare(a: argparse.Namespace) -> int:
    from .compare import compare

    print(compare(a.runs, Path(a.out), reference=a.reference, axes=a.axes))
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser("tire", help="tyre data: fit MF 6.1 / Burckhardt / NN to TTC run files, synthesise, compare")
    ts = p.add_subparsers(dest="tire_cmd", required=True)
    f = ts.add_parser("fit", help="fit a tyre model to run files (.dat, .csv, .mat in the TTC layouts)")
    f.add_argument("runs", nargs="+")
    f.add_argument("--model", required=True, choices=MODELS)
    f.add_argument("--out", required=True, help=".tir (mf61) or .toml (burckhardt, nn) file to write")
    f.add_argument("--plots", default=None, help="folder for the PNG plots of data against fit per load")
    f.add_argument("--fnomin", type=float, default=None, help="nominal load [N] [the middle load level]")
    f.add_argument("--pressure", type=float, default=None, help="pressure to fit [kPa] [the most used level]")
    f.add_argument("--axes", choices=("sae", "iso"), default="sae", help="axes of the files [sae, as TTC]")
    f.add_argument("--warmup", type=float, default=None, help="seconds of warm-up to drop [detected]")
    f.add_argument("--hidden", default="10,10", help="nn: units per hidden layer [10,10]")
    f.add_argument("--seed", type=int, default=0, help="nn: initial weights")
    f.set_defaults(func=cmd_fit)
    s = ts.add_parser("synth", help="synthetic TTC-layout run files from a .tir (for tests and demos)")
    s.add_argument("--tir", required=True)
    s.add_argument("--out", required=True, help="folder")
    s.add_argument("--layout", choices=("dat", "csv", "mat"), default="dat")
    s.add_argument("--units", choices=("si", "uscs"), default="si")
    s.add_argument("--noise", type=float, default=1.0, help="noise scale [1]")
    s.add_argument("--seed", type=int, default=1)
    s.set_defaults(func=cmd_synth)
    c = ts.add_parser("compare", help="fit all three models to the runs, run the default stop and a friction "
                                      "jump with each; table of fit error, distance, adhesion, plant speed")
    c.add_argument("runs", nargs="+")
    c.add_argument("--out", required=True, help="folder for the fitted files and compare.md")
    c.add_argument("--reference", default=None, help="the .tir that generated the runs, as a fourth row")
    c.add_argument("--axes", choices=("sae", "iso"), default="sae")
    c.set_defaults(func=cmd_compare)
