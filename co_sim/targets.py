"""The ABS targets off the straight line, checked on the stability matrix.

Every scenario runs once without ABS and once with ABS per algorithm (fuzzy, pid, threshold,
sliding_mode); each ABS run is compared with the no-ABS run of the same scenario:

    .venv/bin/python -m co_sim targets [SCENARIO ...] [--workers N] [--out DIR] [--md FILE]

Scenarios: by default those of scenarios/stability/matrix.toml plus the Burckhardt friction jumps
scenarios/jump_high_low.toml and jump_low_high.toml (the matrix's jumps use the mf tyre), the checkerboard
scenarios/checkerboard.toml (5 m cells of dry asphalt and snow, left and right in opposite phase) and the FSG laps
scenarios/lap_fsg.toml and lap_fsg_wet.toml. Each has a
category (`CATEGORIES` by file stem, else from the file name's prefix, see `classify`); the
scenario schema has no free key for it.

Checks per (scenario, algorithm), the ABS run against the no-ABS run:

* every category but `lap`:
  - `distance`: stopping distance with ABS <= (1 + 0.5 %) x without ABS;
  - `yaw`: yaw_deviation_deg with ABS <= without ABS + 1 deg;
  - `lock`: wheel_lock_time_s == 0 with ABS (no wheel locked while v > 2 m/s);
  - `fault`: `abs.abs_fault` never true in the ABS run (all matrix runs are healthy ones);
  - `stopped`: the ABS run stopped before the scenario's t_max.
* `lap` (a flying lap of the FSG track drive, dry and wet): `lap_time`: lap time with ABS <= without
  ABS; `on_track`: the ABS lap is completed without leaving the track; `lock`, `fault` as above.
* `uniform` (uniform dry, wet, snow; both tyre models): `adhesion` >= 0.95.
* `jump` (a friction jump mid-stop): `adhesion` >= 0.92.
* `split` (split friction, steering held straight): `adhesion` >= 0.90 and `split_yaw`:
  yaw_deviation_deg < 5 deg.
* `turn` (steady turn): `combined` (combined_utilisation) >= 0.90.
* `trail`, `pressure` (40/60 bar: the driver asks for less than the road gives, so no utilisation
  target), `sensor_bias` (accelerometer bias, a robustness case), `mixed` (the checkerboard: friction
  changing under every wheel every 5 m, both ways): the common checks only.

A value that is missing or NaN fails its check. When the no-ABS run did not stop, its distance is a
lower bound, so a `distance` pass still holds and a fail may be spurious (the `stopped` column of
the no-ABS run is in the JSON results).
"""

from __future__ import annotations

import json
import math
import multiprocessing
import os
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from .kpi import jsonable
from .results import atomic_write_text
from .scenario import ALGORITHMS as ALGORITHM_IDS

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_MATRIX = ROOT / "scenarios" / "stability" / "matrix.toml"
EXTRA_SCENARIOS = tuple(ROOT / "scenarios" / f for f in ("jump_high_low.toml", "jump_low_high.toml",
                                                          "checkerboard.toml", "lap_fsg.toml", "lap_fsg_wet.toml"))
ALGORITHMS = tuple(ALGORITHM_IDS)  # every algorithm the scenario key abs.algorithm names
SECTION_HEADING = "## Off the straight line (issue 10 targets)"

UNIFORM, JUMP, SPLIT, TURN, TRAIL, PRESSURE, SENSOR_BIAS, MIXED, LAP, OTHER = (
    "uniform", "jump", "split", "turn", "trail", "pressure", "sensor_bias", "mixed", "lap", "other")

CATEGORIES: dict[str, str] = {
    "dry_mf": UNIFORM, "dry_burckhardt": UNIFORM, "wet_mf": UNIFORM, "wet_burckhardt": UNIFORM,
    "snow_mf": UNIFORM, "snow_burckhardt": UNIFORM,
    "dry_asphalt": UNIFORM, "wet_asphalt": UNIFORM, "snow": UNIFORM,
    "jump_dry_snow_mf": JUMP, "jump_snow_dry_mf": JUMP, "jump_high_low": JUMP, "jump_low_high": JUMP,
    "split_dry_wet_mf": SPLIT, "split_dry_wet_burckhardt": SPLIT, "split_dry_snow_mf": SPLIT,
    "split_dry_snow_burckhardt": SPLIT, "split_mu": SPLIT,
    "turn_0p5deg": TURN, "turn_1deg": TURN, "turn_2deg": TURN, "turn_3deg": TURN,
    "trail_2deg": TRAIL, "trail_4deg_60kmh": TRAIL,
    "pressure_40bar": PRESSURE, "pressure_60bar": PRESSURE,
    "accel_bias_minus0p5": SENSOR_BIAS, "accel_bias_plus0p5": SENSOR_BIAS,
    "checkerboard": MIXED,
    "lap_fsg": LAP, "lap_fsg_wet": LAP,
}
_PREFIXES = (("turn", TURN), ("trail", TRAIL), ("split", SPLIT), ("jump", JUMP), ("pressure", PRESSURE),
             ("accel_bias", SENSOR_BIAS), ("lap", LAP), ("dry", UNIFORM), ("wet", UNIFORM), ("snow", UNIFORM))

DISTANCE_TOL = 0.005        # ABS at most 0.5 % longer than without
YAW_TOL_DEG = 1.0           # ABS yaw deviation at most 1 deg above the no-ABS run's
SPLIT_YAW_MAX_DEG = 5.0     # split friction, steering straight: yaw deviation below this
ADHESION_MIN = {UNIFORM: 0.95, JUMP: 0.92, SPLIT: 0.90}
COMBINED_MIN = {TURN: 0.90}
FAULT_SIGNAL = "abs.abs_fault"

Kpis = Mapping[str, Any]


@dataclass(frozen=True)
class Check:
    name: str
    ok: bool
    detail: str = ""


@dataclass
class CaseResult:
    scenario: str                      # file stem
    category: str
    algorithm: str
    abs_kpis: dict[str, Any]
    no_abs_kpis: dict[str, Any]
    fault: bool | None                 # abs.abs_fault ever true in the ABS run (None: not recorded / failed)
    checks: list[Check] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.checks)


# ------------------------------------------------------------ classification
def classify(path: str | os.PathLike) -> str:
    """Category of a scenario file: `CATEGORIES` by stem, else by the stem's prefix, else `other`."""
    stem = Path(path).stem
    if stem in CATEGORIES:
        return CATEGORIES[stem]
    for prefix, cat in _PREFIXES:
        if stem.startswith(prefix):
            return cat
    return OTHER


# ------------------------------------------------------------ rules
def _num(k: Kpis, name: str) -> float | None:
    v = k.get(name)
    if v is None or isinstance(v, bool):
        return None
    v = float(v)
    return None if math.isnan(v) else v


def _missing(name: str, *values: float | None) -> Check | None:
    return Check(name, False, "no value") if any(v is None for v in values) else None


def check_distance(abs_k: Kpis, no_k: Kpis) -> Check:
    a, b = _num(abs_k, "stopping_distance_m"), _num(no_k, "stopping_distance_m")
    if (m := _missing("distance", a, b)) is not None:
        return m
    assert a is not None and b is not None
    return Check("distance", a <= b * (1.0 + DISTANCE_TOL), f"{a:.3f} m vs {b:.3f} m ({pct(a, b)})")


def check_yaw(abs_k: Kpis, no_k: Kpis) -> Check:
    a, b = _num(abs_k, "yaw_deviation_deg"), _num(no_k, "yaw_deviation_deg")
    if (m := _missing("yaw", a, b)) is not None:
        return m
    assert a is not None and b is not None
    return Check("yaw", a <= b + YAW_TOL_DEG, f"{a:.2f} deg vs {b:.2f} + {YAW_TOL_DEG:g} deg")


def check_minimum(name: str, kpi: str, abs_k: Kpis, lo: float) -> Check:
    a = _num(abs_k, kpi)
    if (m := _missing(name, a)) is not None:
        return m
    assert a is not None
    return Check(name, a >= lo, f"{a:.3f} (>= {lo:g})")


def check_split_yaw(abs_k: Kpis) -> Check:
    a = _num(abs_k, "yaw_deviation_deg")
    if (m := _missing("split_yaw", a)) is not None:
        return m
    assert a is not None
    return Check("split_yaw", a < SPLIT_YAW_MAX_DEG, f"{a:.2f} deg (< {SPLIT_YAW_MAX_DEG:g})")


def check_lock(abs_k: Kpis) -> Check:
    a = _num(abs_k, "wheel_lock_time_s")
    if (m := _missing("lock", a)) is not None:
        return m
    assert a is not None
    return Check("lock", a == 0.0, f"{a:.3f} s")


def check_fault(fault: bool | None) -> Check:
    if fault is None:
        return Check("fault", False, f"{FAULT_SIGNAL} not recorded")
    return Check("fault", not fault, "abs_fault true" if fault else "")


def check_stopped(abs_k: Kpis) -> Check:
    return Check("stopped", abs_k.get("stopped") is True, "" if abs_k.get("stopped") else "did not stop")


def check_lap_time(abs_k: Kpis, no_k: Kpis) -> Check:
    a, b = _num(abs_k, "lap_time_s"), _num(no_k, "lap_time_s")
    if (m := _missing("lap_time", a, b)) is not None:
        return m
    assert a is not None and b is not None
    return Check("lap_time", a <= b, f"{a:.3f} s vs {b:.3f} s")


def check_on_track(abs_k: Kpis) -> Check:
    ok = abs_k.get("lap_completed") is True and abs_k.get("off_track") is False
    return Check("on_track", ok, "" if ok else "lap not completed or off track")


def evaluate(category: str, abs_k: Kpis, no_k: Kpis, fault: bool | None) -> list[Check]:
    """Every target that applies to a scenario of `category`, the ABS run's KPIs against the no-ABS run's."""
    if category == LAP:
        return [check_lap_time(abs_k, no_k), check_on_track(abs_k), check_lock(abs_k), check_fault(fault)]
    checks = [check_distance(abs_k, no_k), check_yaw(abs_k, no_k)]
    if category in ADHESION_MIN:
        checks.append(check_minimum("adhesion", "adhesion_utilisation", abs_k, ADHESION_MIN[category]))
    if category in COMBINED_MIN:
        checks.append(check_minimum("combined", "combined_utilisation", abs_k, COMBINED_MIN[category]))
    if category == SPLIT:
        checks.append(check_split_yaw(abs_k))
    checks += [check_lock(abs_k), check_fault(fault), check_stopped(abs_k)]
    return checks


# ------------------------------------------------------------ running
@dataclass(frozen=True)
class Job:
    scenario: str                      # path
    algorithm: str | None              # None: ABS off


def _overrides(job: Job) -> dict[str, Any]:
    if job.algorithm is None:
        return {"abs.enabled": False}
    return {"abs.enabled": True, "abs.algorithm": job.algorithm}


def run_job(job: Job, reuse: bool = False) -> dict[str, Any]:
    """Run one job; never raises (a failure is returned with its error)."""
    from .master import run
    from .scenario import load_scenario

    try:
        res = run(load_scenario(job.scenario, overrides=_overrides(job)), reuse_instances=reuse)
    except Exception as e:  # reported as a failing check, the others go on
        return {"kpis": {}, "fault": None, "error": f"{type(e).__name__}: {e}"}
    names = res.data.dtype.names or ()
    fault = bool((res.data[FAULT_SIGNAL] > 0.5).any()) if FAULT_SIGNAL in names else None
    return {"kpis": jsonable(res.kpis), "fault": fault, "error": None}


def _run_pooled(job: Job) -> dict[str, Any]:
    return run_job(job, reuse=True)


def run_jobs(jobs: Sequence[Job], workers: int = 2) -> list[dict[str, Any]]:
    """Results in the order of `jobs`: in this process for workers <= 1, else on a spawned Pool."""
    if workers <= 1 or len(jobs) <= 1:
        return [run_job(j) for j in jobs]
    with multiprocessing.get_context("spawn").Pool(min(workers, len(jobs))) as pool:
        return pool.map(_run_pooled, jobs, chunksize=1)


def default_scenarios(matrix: str | os.PathLike | None = None, extra: bool = True) -> list[Path]:
    """The matrix's scenario files (the default matrix plus `EXTRA_SCENARIOS` when `matrix` is None)."""
    from .sweep import load_sweep

    _, cases = load_sweep(matrix or DEFAULT_MATRIX)
    files = list(dict.fromkeys(Path(c.scenario) for c in cases))
    if matrix is None and extra:
        files += [p for p in EXTRA_SCENARIOS if p.is_file() and p not in files]
    return files


def _case(path: Path, alg: str, on: dict[str, Any], off: dict[str, Any]) -> CaseResult:
    cat = classify(path)
    res = CaseResult(path.stem, cat, alg, on["kpis"], off["kpis"], on["fault"])
    errors = [f"{lbl}: {r['error']}" for lbl, r in (("ABS", on), ("no ABS", off)) if r["error"]]
    res.checks = [Check("run", False, "; ".join(errors))] if errors else evaluate(cat, on["kpis"], off["kpis"],
                                                                                   on["fault"])
    return res


def evaluate_targets(scenarios: Iterable[str | os.PathLike] | None = None, algorithms: Sequence[str] = ALGORITHMS,
                     workers: int = 2) -> list[CaseResult]:
    """Run every scenario without ABS once and with ABS per algorithm; one CaseResult per (scenario, algorithm)."""
    files = [Path(p).resolve() for p in scenarios] if scenarios is not None else default_scenarios()
    from .scenario import load_scenario

    for p in files:  # validate every file before running any
        load_scenario(p)
    jobs = [Job(str(p), a) for p in files for a in (None, *algorithms)]
    out = dict(zip(jobs, run_jobs(jobs, workers), strict=True))
    return [_case(p, a, out[Job(str(p), a)], out[Job(str(p), None)]) for p in files for a in algorithms]


# ------------------------------------------------------------ reporting
def pct(a: float, b: float) -> str:
    return f"{100.0 * (a / b - 1.0):+.2f} %" if b > 0 else "-"


def _f(k: Kpis, name: str, fmt: str) -> str:
    v = _num(k, name)
    return "-" if v is None else format(v, fmt)


def _pair(r: CaseResult, name: str, fmt: str) -> str:
    return f"{_f(r.abs_kpis, name, fmt)} / {_f(r.no_abs_kpis, name, fmt)}"


def _distance_cell(r: CaseResult) -> str:
    a, b = _num(r.abs_kpis, "stopping_distance_m"), _num(r.no_abs_kpis, "stopping_distance_m")
    extra = f" ({pct(a, b)})" if a is not None and b is not None else ""
    return _pair(r, "stopping_distance_m", ".2f") + extra


def _targets_cell(r: CaseResult) -> str:
    return ", ".join(f"{c.name} ok" if c.ok else f"FAIL({c.name})" for c in r.checks)


HEADER = ("scenario", "category", "algorithm", "distance ABS / no ABS [m]", "lap time ABS / no ABS [s]",
          "yaw dev. ABS / no ABS [deg]",
          "adhesion", "combined", "sideslip [deg]", "lock [s]", "fault", "targets")


def row(r: CaseResult) -> list[str]:
    k = r.abs_kpis
    fault = "-" if r.fault is None else ("yes" if r.fault else "no")
    lap = _pair(r, "lap_time_s", ".3f") if r.category == LAP else "-"
    dist = "-" if r.category == LAP else _distance_cell(r)
    yaw = "-" if r.category == LAP else _pair(r, "yaw_deviation_deg", ".2f")
    return [r.scenario, r.category, r.algorithm, dist, lap, yaw,
            _f(k, "adhesion_utilisation", ".3f"), _f(k, "combined_utilisation", ".3f"),
            _f(k, "sideslip_max_deg", ".2f"), _f(k, "wheel_lock_time_s", ".3f"), fault, _targets_cell(r)]


def summary(results: Sequence[CaseResult]) -> str:
    checks = [c for r in results for c in r.checks]
    n_ok = sum(c.ok for c in checks)
    cases_ok = sum(r.ok for r in results)
    return f"{n_ok} of {len(checks)} checks pass ({cases_ok} of {len(results)} cases meet every target)"


def markdown_table(results: Sequence[CaseResult]) -> str:
    lines = ["| " + " | ".join(HEADER) + " |", "|" + "---|" * len(HEADER)]
    lines += ["| " + " | ".join(row(r)) + " |" for r in results]
    return "\n".join(lines) + "\n\n" + summary(results) + "\n"


def section(results: Sequence[CaseResult], wall_s: float | None = None) -> str:
    """The BENCHMARKS.md section: heading, how it was made, the table and the summary line."""
    when = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    took = f" in {wall_s:.0f} s" if wall_s is not None else ""
    intro = (f"`make targets` (`python -m co_sim targets`), {when}{took}: each scenario without ABS once and with "
             "ABS per algorithm; distance and yaw deviation are ABS / no ABS, the other columns the ABS run. "
             "Targets and categories: `co_sim/targets.py`.")
    return f"{SECTION_HEADING}\n\n{intro}\n\n{markdown_table(results)}"


def replace_section(text: str, body: str, heading: str = SECTION_HEADING, subsections: tuple[str, ...] = ()) -> str:
    """`text` with the section under `heading` (up to the next heading of level 1 or 2 that does not start
    with one of `subsections`, the section's own subheadings) replaced by `body` (which starts with the
    heading); appended at the end when there is no such section. Other writers' sections are kept."""
    lines = text.splitlines(keepends=True)
    start = next((i for i, ln in enumerate(lines) if ln.rstrip() == heading), None)
    body = body.rstrip("\n") + "\n"
    if start is None:
        return (text.rstrip("\n") + "\n\n" if text.strip() else "") + body
    end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith(("# ", "## "))
                and not lines[i].startswith(subsections)), len(lines))
    rest = "".join(lines[end:])
    return "".join(lines[:start]) + body + ("\n" + rest if rest else "")


def update_markdown(path: str | os.PathLike, body: str, heading: str = SECTION_HEADING,
                    subsections: tuple[str, ...] = ()) -> None:
    p = Path(path)
    atomic_write_text(p, replace_section(p.read_text(encoding="utf-8") if p.is_file() else "", body, heading,
                                         subsections))


def write_json(path: str | os.PathLike, results: Sequence[CaseResult]) -> None:
    doc = [dict(asdict(r), ok=r.ok) for r in results]
    atomic_write_text(path, json.dumps(doc, indent=1, default=str) + "\n")
