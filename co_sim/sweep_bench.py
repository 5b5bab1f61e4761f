"""`make bench` rows of the sweep: throughput on a local cluster with 1 and 2 worker processes,
and what shipping the files to the workers costs per case of the default stop.

Each measurement runs the sweep machinery as `co_sim sweep --scheduler` does (client, package upload, files
shipped by the worker plugin, one task per case) on a LocalCluster that was started and warmed (FMUs
extracted in every worker) before the clock starts.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
# cases long enough (2-15 s simulated) that the per-task cost of dask does not dominate
THROUGHPUT_FILES = ("snow.toml", "jump_high_low.toml", "wet_asphalt.toml", "jump_low_high.toml",
                    "checkerboard.toml", "split_mu.toml", "wet_60kmh.toml", "dry_asphalt.toml")


def _sweep(files: list[str], n: int, name: str) -> Any:
    from .sweep import Case, SweepFile

    cases = []
    for i in range(n):
        f = files[i % len(files)]
        on = (i // len(files)) % 2 == 0
        cases.append(Case(f"{Path(f).stem}-{i}", str(ROOT / "scenarios" / f), {"abs.enabled": on}))
    return SweepFile(ROOT / "scenarios" / f"{name}.toml", name, cases)


def _timed_sweep(sf: Any, client: Any, out: Path) -> tuple[float, dict[str, float], list[dict[str, Any]]]:
    from .sweep import _run, plan_cases

    todo = plan_cases(sf)
    for p in todo:
        p.reason = "bench"
    records: dict[str, dict[str, Any]] = {}
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    stats = _run(todo, out, records, None, None, False, lambda _m: None, own_client=client)
    wall = time.perf_counter() - t0
    bad = [r for r in records.values() if r["status"] != "ok"]
    if bad:
        raise RuntimeError(f"sweep benchmark case {bad[0]['case']} failed: {bad[0].get('error')}")
    return wall, stats, list(records.values())


def bench_sweep(n_cases: int = 16) -> dict[str, Any]:
    from dask.distributed import Client, LocalCluster

    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for workers in (1, 2):
            with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                              silence_logs=40) as cluster, Client(cluster) as client:
                warm, warm_stats, _ = _timed_sweep(_sweep(list(THROUGHPUT_FILES), 2 * workers, "warm"), client,
                                                   Path(tmp) / f"warm{workers}")
                wall, _, _ = _timed_sweep(_sweep(list(THROUGHPUT_FILES), n_cases, "throughput"), client,
                                          Path(tmp) / f"tp{workers}")
                out[workers] = {"cases": n_cases, "wall_s": wall, "cases_per_s": n_cases / wall}
                if workers == 1:  # shipping against the case time, default stop
                    d_wall, d_stats, recs = _timed_sweep(_sweep(["default.toml"], n_cases, "default"), client,
                                                         Path(tmp) / "default")
                    case_s = statistics.fmean(r["wall_s"] for r in recs)
                    files_s = statistics.fmean(r["files_s"] for r in recs)
                    ship_s = max(warm_stats["ship_s"], d_stats["ship_s"])   # the first shipment wrote the files
                    per_case = ship_s / n_cases + files_s
                    out["shipping"] = {"cases": n_cases, "case_s": case_s, "ship_s": ship_s, "files_s": files_s,
                                       "bytes": d_stats["ship_bytes"], "per_case_s": per_case,
                                       "fraction": per_case / case_s, "wall_s": d_wall}
    out["speedup"] = out[2]["cases_per_s"] / out[1]["cases_per_s"]
    return out


def rows(sw: dict[str, Any]) -> list[tuple[str, str]]:
    s = sw["shipping"]
    return [
        ("Sweep throughput, 1 worker", f"{sw[1]['cases']} cases in {sw[1]['wall_s']:.2f} s: "
         f"{sw[1]['cases_per_s']:.2f} cases/s (files shipped, package uploaded)"),
        ("Sweep throughput, 2 workers", f"{sw[2]['cases']} cases in {sw[2]['wall_s']:.2f} s: "
         f"{sw[2]['cases_per_s']:.2f} cases/s (speed-up {sw['speedup']:.2f})"),
        ("Sweep file shipping per case, default stop (1 worker)",
         f"{s['files_s'] * 1e3:.2f} ms per case finding and checking the files: "
         f"**{s['files_s'] / s['case_s']:.1%}** of a {s['case_s'] * 1e3:.0f} ms case (target < 5 %); "
         f"plus {s['bytes'] / 1e3:.0f} kB sent to each worker once per sweep in {s['ship_s'] * 1e3:.0f} ms: "
         f"{s['per_case_s'] * 1e3:.2f} ms per case = {s['fraction']:.1%} when shared by this run's {s['cases']} "
         f"cases, {(s['ship_s'] / 1000 + s['files_s']) / s['case_s']:.1%} by a thousand"),
    ]
