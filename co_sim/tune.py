"""PID-type gain optimisation of the fuzzy ABS controller (scipy.optimize).

The tune file holds a [sweep] (the scenarios to tune on, usually ABS on) and a
[tune] table::

    [tune]
    parameters = {"abs.fz_ke" = [2.0, 40.0], "abs.fz_k_pi" = [5e6, 2e8]}   # bounds
    weights = {distance = 1.0, slip = 20.0, lock = 50.0}
    max_evaluations = 40
    output = "tuned_gains.toml"             # relative to the tune file

cost = sum over scenarios of  w_distance * stopping_distance_m
                             + w_slip * slip_rms_error
                             + w_lock * wheel_lock_time_s
(a failed run costs 1e6). Gains whose bounds span more than a decade are searched
on a log scale. Powell's method with bounds; the best gains are written as a
parameter file that scenarios can include (`include = ["tuned_gains.toml"]`).
"""

from __future__ import annotations

import math
import os
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from .kpi import format_table
from .results import atomic_write_text
from .scenario import ScenarioError, load_scenario
from .sweep import load_sweep

TUNE_KEYS = ("parameters", "weights", "max_evaluations", "output")
WEIGHT_KEYS = ("distance", "slip", "lock")


def load_tune(path: str | os.PathLike) -> dict[str, Any]:
    p = Path(path)
    _, cases = load_sweep(p)
    with open(p, "rb") as f:
        data = tomllib.load(f)
    tu = data.get("tune")
    if not isinstance(tu, dict):
        raise ScenarioError(f"{p}: key 'tune': missing table [tune] with keys {', '.join(TUNE_KEYS)}")
    for k in tu:
        if k not in TUNE_KEYS:
            raise ScenarioError(f"{p}: key 'tune.{k}': unknown key; allowed: {', '.join(TUNE_KEYS)}")
    params = tu.get("parameters")
    if not isinstance(params, dict) or not params:
        raise ScenarioError(f"{p}: key 'tune.parameters': expected a table \"<component>.<variable>\" = [lo, hi]")
    for name, b in params.items():
        key = f"tune.parameters.\"{name}\""
        if (not isinstance(b, list) or len(b) != 2 or not all(_is_number(x) for x in b)
                or not b[0] < b[1]):
            raise ScenarioError(f"{p}: key '{key}': expected finite bounds [lo, hi] with lo < hi, got {b!r}")
        for x in b:  # each bound as the scenario loader checks it: name, type, the FMU's declared range
            try:
                load_scenario(cases[0].scenario, overrides={**cases[0].overrides, f"parameters.{name}": float(x)})
            except ScenarioError as e:
                reason = e.reason or str(e)
                raise ScenarioError(f"{p}: key '{key}': bound {x!r}: {reason}") from None
    weights = {"distance": 1.0, "slip": 20.0, "lock": 50.0}
    wt = tu.get("weights", {})
    if not isinstance(wt, dict):
        raise ScenarioError(f"{p}: key 'tune.weights': expected a table {{{' = 1.0, '.join(WEIGHT_KEYS)} = 1.0}}")
    for k, v in wt.items():
        if k not in WEIGHT_KEYS or not _is_number(v) or v < 0:
            raise ScenarioError(f"{p}: key 'tune.weights.{k}': allowed: {', '.join(WEIGHT_KEYS)} = a finite number "
                                f">= 0, got {v!r}")
        weights[k] = float(v)
    n_eval = tu.get("max_evaluations", 40)
    if isinstance(n_eval, bool) or not isinstance(n_eval, int) or not 1 <= n_eval <= 100000:
        raise ScenarioError(f"{p}: key 'tune.max_evaluations': expected an integer 1..100000, got {n_eval!r}")
    output = tu.get("output", "tuned_gains.toml")
    if not isinstance(output, str) or not output:
        raise ScenarioError(f"{p}: key 'tune.output': expected a file name, got {output!r}")
    return {"cases": cases, "parameters": {k: (float(v[0]), float(v[1])) for k, v in params.items()},
            "weights": weights, "max_evaluations": n_eval, "output": (p.parent / output).resolve()}


def _is_number(x: object) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _cost(kpis: dict[str, Any], w: dict[str, float]) -> float:
    d, s, lk = kpis.get("stopping_distance_m"), kpis.get("slip_rms_error"), kpis.get("wheel_lock_time_s")
    if d is None or s is None or lk is None or not all(math.isfinite(x) for x in (d, s, lk)):
        return 1e6
    return w["distance"] * d + w["slip"] * s + w["lock"] * lk


def tune(path: str | os.PathLike, verbose: bool = True) -> dict[str, Any]:
    from scipy.optimize import minimize

    from .master import SimulationError, run

    cfg = load_tune(path)
    names = list(cfg["parameters"])
    bounds = [cfg["parameters"][n] for n in names]
    logs = [lo > 0 and hi / lo > 10 for lo, hi in bounds]

    def to_values(z: np.ndarray) -> dict[str, float]:
        out = {}
        for n, (lo, hi), lg, zi in zip(names, bounds, logs, np.clip(z, 0, 1), strict=True):
            out[n] = float(math.exp(math.log(lo) + zi * (math.log(hi) - math.log(lo))) if lg else lo + zi * (hi - lo))
        return out

    def evaluate(values: dict[str, float] | None) -> tuple[float, dict[str, dict[str, Any]]]:
        total, table = 0.0, {}
        for c in cfg["cases"]:
            ov = dict(c.overrides)
            for n, v in (values or {}).items():
                ov[f"parameters.{n}"] = v
            try:
                res = run(load_scenario(c.scenario, overrides=ov), reuse_instances=True)
                table[c.case_id] = res.kpis
                total += _cost(res.kpis, cfg["weights"])
            except (SimulationError, ValueError) as e:  # ScenarioError, KpiError are ValueErrors
                table[c.case_id] = {"error": str(e)}
                total += 1e6
        return total, table

    c0, before = evaluate(None)
    failed = {cid: r["error"] for cid, r in before.items() if "error" in r}
    if failed:  # nothing to tune against
        raise SimulationError("the default gains do not run: " + "; ".join(f"{k}: {v}" for k, v in failed.items()))
    history: list[float] = []
    best_seen: list = [math.inf, None]

    def f(z: np.ndarray) -> float:
        val, runs = evaluate(to_values(z))
        history.append(val)
        if val < best_seen[0]:
            best_seen[:] = [val, np.array(z, dtype=float)]
        if verbose:
            print(f"  evaluation {len(history):3d}: cost {val:.4f}  {to_values(z)}", flush=True)
            for cid, r in runs.items():
                if "error" in r:
                    print(f"    {cid} failed: {r['error']}", flush=True)
        return val

    # start from the FMU defaults where they are inside the bounds
    sys_params = load_scenario(cfg["cases"][0].scenario, overrides=cfg["cases"][0].overrides).parameters
    z0 = []
    for n, (lo, hi), lg in zip(names, bounds, logs, strict=True):
        comp, _, var = n.partition(".")
        v = float(sys_params[comp][var])
        v = min(max(v, lo), hi)
        z0.append((math.log(v) - math.log(lo)) / (math.log(hi) - math.log(lo)) if lg else (v - lo) / (hi - lo))
    res = minimize(f, np.array(z0), method="Powell", bounds=[(0.0, 1.0)] * len(names),
                   options={"maxfev": cfg["max_evaluations"], "xtol": 1e-2, "ftol": 1e-3})
    z_best = res.x if best_seen[1] is None or res.fun <= best_seen[0] else best_seen[1]
    best = to_values(z_best)
    c1, after = evaluate(best)
    if c1 > c0:  # never write gains worse than the defaults
        best, c1, after = {}, c0, before
    lines = ["# Fuzzy PID-type gains tuned by `python -m co_sim tune` (include from a scenario).",
             f"# cost {c0:.4f} -> {c1:.4f} over {len(cfg['cases'])} scenario(s)", "", "[parameters]"]
    lines += [f'"{n}" = {v!r}' for n, v in best.items()]
    atomic_write_text(cfg["output"], "\n".join(lines) + "\n")
    if verbose:
        for cid in before:
            print(f"\n{cid}")
            print(format_table({"before": before[cid], "after": after[cid]}))
        print(f"\ncost {c0:.4f} -> {c1:.4f}; wrote {cfg['output']}")
    return {"cost_before": c0, "cost_after": c1, "best": best, "before": before, "after": after,
            "output": str(cfg["output"]), "evaluations": len(history)}
