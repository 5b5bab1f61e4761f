"""Scenario sweeps on dask.distributed.

A sweep file lists scenario files and an optional grid over scenario keys::

    [sweep]
    name = "matrix"
    scenarios = ["dry.toml", "wet.toml"]          # relative to the sweep file
    case_timeout_s = 60.0                         # wall-time limit per case [30 s + the scenario's t_max]
    [sweep.grid]                                  # cartesian product, dotted scenario keys
    "abs.enabled" = [true, false]
    "parameters.abs.slip_target" = [0.10, 0.14]

Cases run on a local cluster (`--workers N` processes, one thread each) or on an
existing scheduler (`--scheduler ADDRESS`). The client validates every case
before any runs and keys it by the content of everything that determines its
result (co_sim.sweep_keys); the co_sim package and the files the cases need go
to the workers through dask (co_sim.sweep_worker), so workers share no disk
with the client. Every finished case is appended to `results.jsonl` at once (a
failed or timed-out case with its error; the sweep goes on); a rerun skips the
cases whose last record finished with the same key and says why it runs the
others. `summary.csv` (one row of KPIs per case) and `report.html` are written
at the end, also after Ctrl-C.
"""

from __future__ import annotations

import contextlib
import csv
import io
import itertools
import json
import os
import re
import signal
import sys
import time
import tomllib
import uuid
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .kpi import KPI_NAMES, LAP_KPI_NAMES
from .results import atomic_write_text
from .scenario import ALGORITHMS, ScenarioError
from .sweep_keys import FileHashes, case_key, changed_inputs, co_sim_fingerprint, fmu_hashes, grid_hash

SWEEP_KEYS = ("name", "scenarios", "grid", "case_timeout_s")
TIMEOUT_BASE_S = 30.0          # default limit: this plus the scenario's t_max (a case as slow as real time)


class SweepInterrupted(Exception):
    """Ctrl-C (or SIGTERM) during a sweep; finished cases are kept and summarised."""


@dataclass
class Case:
    case_id: str
    scenario: str                      # absolute path
    overrides: dict[str, Any] = field(default_factory=dict)


@dataclass
class SweepFile:
    path: Path
    name: str
    cases: list[Case]
    case_timeout_s: float | None = None


@dataclass
class Planned:
    """A validated case: its job for a worker, its inputs and why it runs (None: skipped)."""
    case: Case
    job: Any
    inputs: dict[str, str]
    files: list[Any] = field(default_factory=list)     # FileRefs the job needs
    reason: str | None = None


def _case_id(scenario: Path, overrides: dict[str, Any]) -> str:
    parts = [scenario.stem] + [f"{k}={v}" for k, v in overrides.items()]
    return re.sub(r"[^A-Za-z0-9._=-]+", "_", "__".join(parts))


def read_sweep(path: str | os.PathLike) -> SweepFile:
    """Cases of a sweep file (scenario files x grid) and its settings."""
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
    timeout = sw.get("case_timeout_s")
    if timeout is not None and (isinstance(timeout, bool) or not isinstance(timeout, (int, float))
                                or not 0 < timeout <= 1e6):
        raise ScenarioError(f"{p}: key 'sweep.case_timeout_s': {timeout!r} is out of range; allowed: "
                            "0 < value <= 1e6 [s]")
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
    return SweepFile(p, str(sw.get("name", p.stem)), cases, None if timeout is None else float(timeout))


def load_sweep(path: str | os.PathLike) -> tuple[str, list[Case]]:
    """Name and cases of a sweep file."""
    sf = read_sweep(path)
    return sf.name, sf.cases


def default_timeout(t_max: float) -> float:
    return TIMEOUT_BASE_S + float(t_max)


# ---------------------------------------------------------------- planning (client)
def plan_cases(sf: SweepFile, save_csv: bool = False) -> list[Planned]:
    """Validate every case (a bad one stops the sweep before anything runs), key it by content and build its
    job."""
    from .scenario import load_scenario
    from .sweep_worker import FileRef, Job, portable

    file_sha = FileHashes()
    fingerprint = co_sim_fingerprint()
    fmus: dict[str, dict[str, str]] = {}
    out = []
    for c in sf.cases:
        try:
            scn = load_scenario(c.scenario, overrides=c.overrides)
        except ScenarioError as e:
            raise ScenarioError(f"{sf.path}: case '{c.case_id}': {e}") from e
        ssp = Path(scn.system.path).resolve()
        ssp_sha = file_sha(ssp)
        if ssp_sha not in fmus:
            fmus[ssp_sha] = fmu_hashes(ssp, {n: comp.source for n, comp in scn.system.components.items()})
        ssp_ref = FileRef(ssp_sha, ssp.name, str(ssp))
        inputs = {"scenario": file_sha(c.scenario), "ssp": ssp_sha, "grid": grid_hash(c.overrides),
                  "co_sim": fingerprint}
        for inc in scn.raw.get("include", []):
            ip = Path(inc) if Path(inc).is_absolute() else Path(c.scenario).parent / inc
            inputs[f"include {ip.resolve()}"] = file_sha(ip)
        inputs.update({f"fmu {n}": h for n, h in fmus[ssp_sha].items()})
        pscn, shipped, named = portable(scn, file_sha)
        inputs.update(named)
        key = case_key(inputs)
        abs_p = scn.parameters.get("abs", {})
        alg = {v: k for k, v in ALGORITHMS.items()}.get(int(abs_p.get("algorithm", 0) or 0))
        record = {"scenario": c.scenario, "overrides": c.overrides, "inputs": inputs,
                  "abs": scn.abs_enabled, "algorithm": alg if "abs" in scn.parameters else None}
        timeout = sf.case_timeout_s if sf.case_timeout_s is not None else default_timeout(scn.t_max)
        job = Job(c.case_id, key, pscn, ssp_ref, timeout, fingerprint, record, save_csv)
        out.append(Planned(c, job, inputs, [ssp_ref, *shipped]))
    return out


def _short(label: str) -> str:
    kind, _, what = label.partition(" ")
    return f"{kind} {Path(what).name}" if "/" in what else label


def decide(planned: list[Planned], records: dict[str, dict[str, Any]], out: Path, save_csv: bool) -> str:
    """Set each case's reason to run (None: skipped); returns the line that says what and why."""
    skipped = 0
    why: Counter[str] = Counter()
    for p in planned:
        prev = records.get(p.case.case_id)
        if prev is None:
            p.reason = "new"
        elif prev.get("status") != "ok":
            p.reason = "failed before"
        elif prev.get("key") != p.job.key:
            p.reason = "changed: " + ", ".join(_short(x) for x in changed_inputs(prev.get("inputs"), p.inputs))
        elif save_csv and not (out / "cases" / p.case.case_id / "result.csv").is_file():
            p.reason = "no result.csv yet"
        else:
            skipped += 1
            continue
        why[p.reason] += 1
    n = len(planned)
    line = f"{n} case(s): "
    line += f"{skipped} finished earlier with identical inputs, skipped" if skipped else "none finished earlier"
    if why:
        line += f"; running {sum(why.values())}: " + "; ".join(f"{k} ({v})" for k, v in why.most_common())
    return line


# ---------------------------------------------------------------- records
def finished_cases(out_dir: Path) -> dict[str, dict[str, Any]]:
    """Latest record per case from results.jsonl."""
    return {r["case"]: r for r in history(out_dir)}


def history(out_dir: Path) -> Iterator[dict[str, Any]]:
    """Every record of results.jsonl in order (lines cut by a crash are skipped)."""
    path = out_dir / "results.jsonl"
    if path.is_file():
        with open(path, encoding="utf-8") as f:
            for line in f:
                line = line.strip()
                if line:
                    try:
                        r = json.loads(line)
                    except json.JSONDecodeError:
                        continue
                    if isinstance(r, dict) and "case" in r:
                        yield r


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


# ---------------------------------------------------------------- running (client)
def _upload_package(client: Any) -> None:
    """Ship co_sim to the cluster's workers (they need its dependencies: fmpy, numpy, scipy, lxml, dask)."""
    import tempfile
    import zipfile

    pkg = Path(__file__).resolve().parent
    with tempfile.TemporaryDirectory() as d:
        z = Path(d) / "co_sim.zip"
        with zipfile.ZipFile(z, "w") as zf:
            for f in sorted(pkg.rglob("*.py")):
                if "__pycache__" not in f.parts:
                    zf.write(f, f"co_sim/{f.relative_to(pkg).as_posix()}")
        client.upload_file(str(z))


@contextlib.contextmanager
def _signals_as_interrupt() -> Iterator[None]:
    """SIGTERM (a batch system ending the job) is handled like Ctrl-C while the sweep runs."""
    if sys.platform == "win32" or signal.getsignal(signal.SIGTERM) is None:
        yield
        return
    try:
        old = signal.signal(signal.SIGTERM, signal.default_int_handler)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


@contextlib.contextmanager
def _no_interrupts() -> Iterator[None]:
    """A second Ctrl-C while closing the cluster would leave it half shut down."""
    try:
        old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def _record_of(fut: Any, p: Planned) -> dict[str, Any]:
    try:
        return fut.result()
    except Exception as e:  # e.g. the worker process died (KilledWorker) or the task was lost
        return {**p.job.record, "case": p.case.case_id, "key": p.job.key, "status": "failed",
                "error": f"{type(e).__name__}: {e}"}


def _replace_worker(client: Any, fut: Any, address: str | None, log: Callable[[str], None]) -> None:
    """Stop the process that still runs a timed-out case; its nanny starts a fresh one. The scheduler must
    forget the case's result first, or it would recompute the case on the fresh process."""
    from .sweep_worker import exit_process

    if not address:
        return
    key = fut.key
    fut.release()
    deadline = time.monotonic() + 10.0
    try:
        while time.monotonic() < deadline and client.run_on_scheduler(
                lambda dask_scheduler: key in dask_scheduler.tasks):
            time.sleep(0.05)
        client.run(exit_process, 0.05, workers=[address])
    except Exception as e:  # already gone
        log(f"note: could not stop worker {address} after a timeout: {type(e).__name__}: {e}")


def run_sweep(path: str | os.PathLike, out_dir: str | os.PathLike, workers: int | None = None,
              scheduler: str | None = None, save_csv: bool = False, progress: bool = True,
              log: Callable[[str], None] | None = print) -> dict[str, dict[str, Any]]:
    """Run the sweep's cases that are new, failed or changed; returns the latest record per case.
    Ctrl-C raises SweepInterrupted after summary.csv and report.html are written."""
    if workers is not None and scheduler:
        raise ScenarioError("--workers and --scheduler exclude each other: the scheduler's workers run the cases")
    say = log or (lambda _msg: None)
    sf = read_sweep(path)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    records = finished_cases(out)
    interrupted = False
    t_start = time.time()
    try:
        with _signals_as_interrupt():
            planned = plan_cases(sf, save_csv)
            say(f"sweep '{sf.name}': " + decide(planned, records, out, save_csv))
            todo = [p for p in planned if p.reason is not None]
            if todo:
                _run(todo, out, records, workers, scheduler, progress, say)
    except KeyboardInterrupt:
        interrupted = True
    cases = sf.cases
    write_summary(out, cases, records)
    from .sweep_report import write_report

    write_report(out, sf, records, list(history(out)), time.time() - t_start)
    if interrupted:
        done = sum(1 for c in cases if c.case_id in records)
        raise SweepInterrupted(f"interrupted: {done} of {len(cases)} case(s) have a result, summary in "
                               f"{out / 'summary.csv'}; run the same command again to continue")
    return records


def _run(todo: list[Planned], out: Path, records: dict[str, dict[str, Any]],
         workers: int | None, scheduler: str | None, progress: bool, say: Callable[[str], None],
         own_client: Any = None) -> dict[str, float]:
    """Run the cases (on own_client if given: kept open); returns {"ship_s": time to send the files to the
    workers, "ship_bytes": their size}."""
    from dask.distributed import Client, LocalCluster, as_completed
    from tqdm import tqdm

    from .results import atomic_write_text as write_text
    from .sweep_worker import ShipFiles, run_job, shipment

    cluster = client = bar = None
    futs: dict[Any, Planned] = {}
    plugin = f"co_sim-files-{uuid.uuid4().hex[:12]}"
    try:
        if own_client is not None:
            client = own_client
        elif scheduler:
            try:
                client = Client(scheduler, timeout="30s")
            except OSError as e:
                raise OSError(f"--scheduler {scheduler}: cannot reach the dask scheduler: {e}") from e
            _upload_package(client)
            from .sweep_worker import forget_co_sim

            client.run(forget_co_sim)
            info = client.scheduler_info().get("workers", {})
            multi = sorted({w.get("nthreads", 1) for w in info.values()} - {1})
            if multi:
                say(f"note: workers with {multi[-1]} threads run one case at a time (the FMU instances are shared "
                    "per process); start them with --nthreads 1 --nworkers N")
            if not info:
                say(f"waiting for workers to connect to {scheduler} ...")
        else:
            cluster = LocalCluster(n_workers=max(1, workers or 2), threads_per_worker=1, processes=True,
                                   dashboard_address=":0", silence_logs=40, preload=["co_sim.sweep_worker"])
            client = Client(cluster)
        t_ship = time.perf_counter()
        files = shipment([r for p in todo for r in p.files])
        shipped = client.register_plugin(ShipFiles(files), name=plugin) or {}
        stats = {"ship_s": time.perf_counter() - t_ship, "ship_bytes": float(sum(len(d) for _, d in files.values()))}
        for addr, res in shipped.items():
            if res.get("status") != "OK":  # that worker's cases fail with a message naming the missing file
                say(f"note: worker {addr} could not store the sweep's files: {res.get('exception', res)}")
        # cases start in the order of the sweep file
        futs = {client.submit(run_job, p.job, pure=False, priority=len(todo) - i,
                              key=f"co_sim-{p.case.case_id}-{uuid.uuid4().hex[:8]}"): p for i, p in enumerate(todo)}
        n_ok = n_bad = 0
        bar = tqdm(total=len(futs), desc="sweep", unit="case", disable=None if progress else True)
        with open(out / "results.jsonl", "a", encoding="utf-8") as logf:
            for fut in as_completed(futs):
                p = futs.pop(fut)
                r = _record_of(fut, p)
                if r.get("timed_out"):
                    _replace_worker(client, fut, r.get("worker"), say)
                fut.release()  # the record is here now; the cluster need not keep it
                csv_text = r.pop("csv", None)
                if csv_text is not None:
                    write_text(out / "cases" / p.case.case_id / "result.csv", csv_text)
                r["finished"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
                logf.write(json.dumps(r, default=str) + "\n")
                logf.flush()
                records[p.case.case_id] = r
                n_ok, n_bad = n_ok + (r["status"] == "ok"), n_bad + (r["status"] != "ok")
                bar.set_postfix_str(f"ok {n_ok}, failed {n_bad}, left {len(futs)}", refresh=False)
                bar.update()
        return stats
    finally:
        with _no_interrupts():
            if bar is not None:
                bar.close()
            if client is not None:
                with contextlib.suppress(Exception):
                    client.cancel(list(futs))
                if cluster is None:  # a shared scheduler keeps plugins; a local cluster ends here
                    with contextlib.suppress(Exception):
                        client.unregister_worker_plugin(plugin)
                if own_client is None:
                    with contextlib.suppress(Exception):
                        client.close()
            if cluster is not None:
                with contextlib.suppress(Exception):
                    cluster.close()

