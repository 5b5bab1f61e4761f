"""Scenario sweeps on dask.distributed.

A sweep file lists scenario files and an optional grid over scenario keys::

    [sweep]
    name = "matrix"
    scenarios = ["dry.toml", "wet.toml"]          # relative to the sweep file
    [sweep.grid]                                  # cartesian product, dotted scenario keys
    "abs.enabled" = [true, false]
    "parameters.abs.slip_target" = [0.10, 0.14]

Cases run on a local cluster (`--workers N` processes, one thread each) or on an
existing scheduler (`--scheduler ADDRESS`; the co_sim package is uploaded to its
workers, which need the Python dependencies and the scenario files, FMUs and SSP
under the same paths, e.g. a shared file system). Each worker process extracts the FMUs
once and keeps one instance per FMU, reset between cases. Every finished case is
appended to `results.jsonl` at once (a failed case with its error; the sweep goes
on); a rerun skips cases already finished successfully whose scenario file and
overrides are unchanged (failed cases run again); `summary.csv` (one row of
KPIs per case) is rewritten at the end.
"""

from __future__ import annotations

import csv
import hashlib
import io
import itertools
import json
import os
import re
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .kpi import KPI_NAMES, LAP_KPI_NAMES, jsonable
from .results import atomic_write_text, csv_bytes
from .scenario import ScenarioError

SWEEP_KEYS = ("name", "scenarios", "grid")


@dataclass
class Case:
    case_id: str
    scenario: str                      # absolute path
    overrides: dict[str, Any] = field(default_factory=dict)
    system: str | None = None          # the client's SSP for scenarios that name none (remote workers)

    def digest(self) -> str:
        """Changes when the scenario file or the overrides change (a rerun then runs the case again)."""
        h = hashlib.sha256(Path(self.scenario).read_bytes())
        h.update(json.dumps(self.overrides, sort_keys=True, default=str).encode())
        return h.hexdigest()[:16]


def _case_id(scenario: Path, overrides: dict[str, Any]) -> str:
    parts = [scenario.stem] + [f"{k}={v}" for k, v in overrides.items()]
    return re.sub(r"[^A-Za-z0-9._=-]+", "_", "__".join(parts))


def load_sweep(path: str | os.PathLike) -> tuple[str, list[Case]]:
    """Cases of a sweep file (scenario files x grid)."""
    p = Path(path)
    if not p.is_file():
        raise ScenarioError(f"{p}: sweep file not found")
    try:
        with open(p, "rb") as f:
            data = tomllib.load(f)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{p}: not valid TOML: {e}") from e
    for k in data:
        if k not in ("sweep", "tune"):
            raise ScenarioError(f"{p}: key '{k}': unknown key; allowed: sweep, tune")
    sw = data.get("sweep")
    if not isinstance(sw, dict):
        raise ScenarioError(f"{p}: key 'sweep': missing table [sweep] with keys {', '.join(SWEEP_KEYS)}")
    for k in sw:
        if k not in SWEEP_KEYS:
            raise ScenarioError(f"{p}: key 'sweep.{k}': unknown key; allowed: {', '.join(SWEEP_KEYS)}")
    files = sw.get("scenarios")
    if not isinstance(files, list) or not files or not all(isinstance(x, str) for x in files):
        raise ScenarioError(f"{p}: key 'sweep.scenarios': expected a non-empty list of scenario files")
    grid = sw.get("grid", {})
    if not isinstance(grid, dict) or not all(isinstance(v, list) and v for v in grid.values()):
        raise ScenarioError(f"{p}: key 'sweep.grid': expected a table of key = [values, ...]")
    cases = []
    for i, fname in enumerate(files):
        sp = (p.parent / fname).resolve()
        if not sp.is_file():
            raise ScenarioError(f"{p}: key 'sweep.scenarios[{i}]': file not found: {sp}")
        for combo in itertools.product(*grid.values()) if grid else [()]:
            ov = dict(zip(grid.keys(), combo, strict=True))
            cases.append(Case(_case_id(sp, ov), str(sp), ov))
    ids = [c.case_id for c in cases]
    if len(set(ids)) != len(ids):
        raise ScenarioError(f"{p}: two cases get the same id (scenario files with the same name?)")
    return str(sw.get("name", p.stem)), cases


def run_case(case: Case, save_csv: bool = False) -> dict[str, Any]:
    """Run one case (in a worker); never raises, a failure is returned as a record."""
    from .master import run
    from .scenario import load_scenario

    t0 = time.perf_counter()
    rec: dict[str, Any] = {"case": case.case_id, "scenario": case.scenario, "overrides": case.overrides,
                           "digest": case.digest(), "pid": os.getpid()}
    try:
        ov = dict(case.overrides)
        if case.system and "system" not in ov:
            with open(case.scenario, "rb") as f:
                if "system" not in tomllib.load(f):
                    ov["system"] = case.system
        scn = load_scenario(case.scenario, overrides=ov)
        res = run(scn, reuse_instances=True, keep_data=save_csv)  # only the KPIs unless the CSV is kept
        rec.update(status="ok", kpi=jsonable(res.kpis), steps=res.meta["steps"])
        if save_csv:
            rec["csv"] = csv_bytes(res.data).decode("ascii")
    except Exception as e:  # recorded, the sweep goes on
        rec.update(status="failed", error=f"{type(e).__name__}: {e}")
    rec["wall_s"] = time.perf_counter() - t0
    return rec


def finished_cases(out_dir: Path) -> dict[str, dict[str, Any]]:
    """Latest record per case from results.jsonl."""
    done: dict[str, dict[str, Any]] = {}
    path = out_dir / "results.jsonl"
    if path.is_file():
        with open(path, encoding="utf-8") as f:
            for line in f:
                line = line.strip()
                if line:
                    try:
                        r = json.loads(line)
                    except json.JSONDecodeError:
                        continue  # a line cut by a crash
                    done[r["case"]] = r
    return done


def write_summary(out_dir: Path, cases: list[Case], records: dict[str, dict[str, Any]]) -> Path:
    buf = io.StringIO()
    w = csv.writer(buf)
    keys = sorted({k for c in cases for k in c.overrides})
    kpi_sets = [set((records.get(c.case_id) or {}).get("kpi") or {}) for c in cases]
    lap = [*LAP_KPI_NAMES, "lap_completed", "max_wheel_offset_m"]
    any_lap = any("lap_time_s" in s for s in kpi_sets)
    all_lap = any_lap and all("lap_time_s" in s for s in kpi_sets if s)
    kpi_names = ([] if all_lap else list(KPI_NAMES)) + (lap if any_lap else [])
    w.writerow(["case", "scenario", *keys, "status", *kpi_names, "error"])
    for c in cases:
        r = records.get(c.case_id)
        if r is None:
            continue
        kp = r.get("kpi") or {}
        w.writerow([c.case_id, Path(c.scenario).name, *[c.overrides.get(k, "") for k in keys], r["status"],
                    *["" if kp.get(k) is None else kp.get(k) for k in kpi_names], r.get("error", "")])
    path = out_dir / "summary.csv"
    atomic_write_text(path, buf.getvalue())
    return path


def _upload_package(client: Any) -> None:
    """Ship co_sim to the cluster's workers (they need fmpy, numpy, scipy, lxml, dask installed, and the
    scenario files, FMUs and SSP under the same paths, e.g. on a shared file system)."""
    import tempfile
    import zipfile

    pkg = Path(__file__).resolve().parent
    with tempfile.TemporaryDirectory() as d:
        z = Path(d) / "co_sim.zip"
        with zipfile.ZipFile(z, "w") as zf:
            for f in sorted(pkg.glob("*.py")):
                zf.write(f, f"co_sim/{f.name}")
        client.upload_file(str(z))


def run_sweep(path: str | os.PathLike, out_dir: str | os.PathLike, workers: int = 2, scheduler: str | None = None,
              save_csv: bool = False, progress: bool = True) -> dict[str, dict[str, Any]]:
    """Run the sweep's unfinished cases; returns the latest record per case."""
    from dask.distributed import Client, LocalCluster, as_completed
    from tqdm import tqdm

    from .system import default_system_path

    _, cases = load_sweep(path)
    for c in cases:
        c.system = str(default_system_path().resolve())
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    records = finished_cases(out)
    todo = [c for c in cases if records.get(c.case_id, {}).get("status") != "ok"
            or records[c.case_id].get("digest") != c.digest()]
    if todo:
        cluster = None
        if scheduler:
            client = Client(scheduler)
            _upload_package(client)
        else:
            cluster = LocalCluster(n_workers=max(1, workers), threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=40)
            client = Client(cluster)
        try:
            futs = {client.submit(run_case, c, save_csv, pure=False, key=f"case-{c.case_id}-{time.time_ns()}"): c
                    for c in todo}
            with open(out / "results.jsonl", "a", encoding="utf-8") as log:
                bar = tqdm(total=len(futs), desc="sweep", unit="case", disable=not progress)
                for fut in as_completed(futs):
                    c = futs[fut]
                    try:
                        r = fut.result()
                    except Exception as e:  # e.g. the worker process died
                        r = {"case": c.case_id, "scenario": c.scenario, "overrides": c.overrides,
                             "status": "failed", "error": f"{type(e).__name__}: {e}"}
                    csv_text = r.pop("csv", None)
                    if csv_text is not None:
                        atomic_write_text(out / "cases" / c.case_id / "result.csv", csv_text)
                    log.write(json.dumps(r, default=str) + "\n")
                    log.flush()
                    records[c.case_id] = r
                    bar.set_postfix_str(f"{c.case_id}: {r['status']}", refresh=False)
                    bar.update()
                bar.close()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    write_summary(out, cases, records)
    return records
