"""What a sweep sends to its workers, and what runs there.

No shared disk: the client validates each scenario itself and sends a Job, the
scenario with every file it needs replaced by a content-hash reference (the SSP,
tyre, track and other files a parameter names; files inside an FMU are taken
from the worker's own extraction). The files themselves travel once per worker
and sweep as a dask worker plugin (`ShipFiles`), which also reaches workers that
join later, and land in the worker's local directory under their hash. A worker
needs only the co_sim package (uploaded by the client) and its dependencies.

Each case runs in a thread of its own under a wall-time limit. A case that
overruns is recorded as failed; its thread cannot be stopped (it may sit inside
an FMU call), so the process refuses further cases until the client replaces it
(`exit_process`; the nanny starts a fresh one), or exits by itself after
BACKSTOP_S if no client does.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from distributed import WorkerPlugin

from .sweep_keys import co_sim_fingerprint, sha256_bytes

FILES_DIR = "co_sim_files"
BACKSTOP_S = 120.0


@dataclass(frozen=True)
class FileRef:
    """A file by content: shipped to <worker dir>/co_sim_files/<sha>/<name>."""
    sha: str
    name: str
    client_path: str          # for messages only


@dataclass(frozen=True)
class FmuFileRef:
    """A file inside a component's extracted FMU (e.g. a shipped .tir in resources/)."""
    component: str
    relpath: str


@dataclass
class Job:
    case_id: str
    key: str
    scenario: Any                            # co_sim.scenario.Scenario with system=None and file references
    ssp: FileRef
    timeout_s: float
    fingerprint: str                         # the client's co_sim_fingerprint()
    record: dict[str, Any] = field(default_factory=dict)   # fields copied into the result record
    save_csv: bool = False


# ---------------------------------------------------------------- client side
def portable(scn: Any, file_sha: Any) -> tuple[Any, list[FileRef], dict[str, str]]:
    """The scenario without its System, every file path in its parameters replaced by a reference.
    Returns (scenario, the files to ship, {label: sha} of the named files for the case key)."""
    system = scn.system
    unzip = {n: Path(c.unzip_dir).resolve() for n, c in system.components.items()}
    files: list[FileRef] = []
    named: dict[str, str] = {}

    def ref(label: str, value: str) -> FileRef | FmuFileRef:
        p = Path(value).resolve()
        for comp, d in unzip.items():
            if p.is_relative_to(d):
                return FmuFileRef(comp, p.relative_to(d).as_posix())  # covered by the FMU's hash
        r = FileRef(file_sha(p), p.name, str(p))
        files.append(r)
        named[label] = r.sha
        return r

    params = {}
    for comp, values in scn.parameters.items():
        params[comp] = {var: (ref(f"file {comp}.{var}", v) if isinstance(v, str) and os.path.isabs(v)
                              and Path(v).is_file() else v) for var, v in values.items()}
    lap = scn.lap
    if lap is not None:
        lap = dataclasses.replace(lap, track_file=ref("file lap track", str(lap.track_file)))
    return dataclasses.replace(scn, system=None, parameters=params, lap=lap), files, named


class ShipFiles(WorkerPlugin):
    """Dask worker plugin: writes the sweep's files into the worker's local directory by content hash
    ({sha: (file names, content)}; one content may be named several ways)."""

    def __init__(self, files: dict[str, tuple[tuple[str, ...], bytes]]):
        self.files = files

    def setup(self, worker: Any) -> None:
        base = Path(worker.local_directory) / FILES_DIR
        for sha, (names, data) in self.files.items():
            for name in names:
                target = base / sha / name
                if target.is_file():
                    continue
                target.parent.mkdir(parents=True, exist_ok=True)
                tmp = target.with_name(f".{name}.{os.getpid()}.tmp")
                tmp.write_bytes(data)
                os.replace(tmp, target)


def shipment(refs: list[FileRef]) -> dict[str, tuple[tuple[str, ...], bytes]]:
    """The plugin's content: each file's bytes once, under every name it goes by."""
    out: dict[str, tuple[tuple[str, ...], bytes]] = {}
    for r in refs:
        names, data = out.get(r.sha, ((), b""))
        if not names:
            data = Path(r.client_path).read_bytes()
            if sha256_bytes(data) != r.sha:
                raise OSError(f"{r.client_path} changed while the sweep was being prepared; run it again")
        if r.name not in names:
            out[r.sha] = (names + (r.name,), data)
    return out


def forget_co_sim() -> None:
    """Run on every worker after the client uploaded co_sim: dask reloads only the package itself, so the
    modules a long-lived worker imported for an earlier sweep are dropped, to be imported afresh."""
    import sys

    if _POISONED.is_set():  # a timed-out case still runs here: a fresh process instead
        exit_process(0.05)
        return
    for name in [n for n in sys.modules if n == "co_sim" or n.startswith("co_sim.")]:
        del sys.modules[name]


def exit_process(delay: float = 0.0) -> None:
    """The process exits (after `delay` s, so that a client's call on the worker returns first); the nanny
    starts a fresh one."""
    if delay <= 0:
        os._exit(70)
    t = threading.Timer(delay, os._exit, (70,))
    t.daemon = True
    t.start()


# ---------------------------------------------------------------- worker side
def dask_setup(worker: Any) -> None:
    """Preload of the local cluster's workers: Ctrl-C in the terminal reaches the whole process group, and the
    client alone handles it (the workers would print tracebacks)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


_RUN_LOCK = threading.Lock()           # one case at a time per process (the FMU instance pool is shared)
_POISONED = threading.Event()          # a timed-out case still runs in this process


def _local_dir() -> Path:
    from distributed import get_worker

    return Path(get_worker().local_directory) / FILES_DIR


_VERIFIED: dict[tuple[str, int, int], str] = {}   # (path, size, mtime) -> sha, checked once per process


def _local_file(base: Path, r: FileRef) -> Path:
    p = base / r.sha / r.name
    if not p.is_file():
        raise FileNotFoundError(f"{r.client_path} (content {r.sha[:12]}) was not shipped to this worker")
    st = p.stat()
    k = (str(p), st.st_size, st.st_mtime_ns)
    if _VERIFIED.get(k) != r.sha:
        if sha256_bytes(p.read_bytes()) != r.sha:
            raise OSError(f"{p}: content does not match its hash (the worker's copy of {r.client_path} is damaged)")
        _VERIFIED[k] = r.sha
    return p


def _resolve(value: Any, base: Path, system: Any) -> Any:
    if isinstance(value, FileRef):
        return str(_local_file(base, value))
    if isinstance(value, FmuFileRef):
        return str(Path(system.components[value.component].unzip_dir) / value.relpath)
    return value


def _prepare(job: Job, base: Path, out: dict[str, Any]) -> Any:
    """The case's scenario on this worker; out["files_s"]: time spent finding and checking the shipped files
    (what a shared disk would save; the FMU extraction is needed either way)."""
    from .system import load_system

    t0 = time.perf_counter()
    ssp = _local_file(base, job.ssp)
    t1 = time.perf_counter()
    system = load_system(ssp)
    t2 = time.perf_counter()
    scn = job.scenario
    params = {c: {k: _resolve(v, base, system) for k, v in vals.items()} for c, vals in scn.parameters.items()}
    lap = scn.lap
    if lap is not None:
        lap = dataclasses.replace(lap, track_file=Path(_resolve(lap.track_file, base, system)))
    out["files_s"] = (t1 - t0) + (time.perf_counter() - t2)
    return dataclasses.replace(scn, system=system, parameters=params, lap=lap)


def _work(job: Job, base: Path, out: dict[str, Any]) -> None:
    from .kpi import jsonable
    from .master import run
    from .results import csv_bytes

    try:
        t0 = time.perf_counter()
        scn = _prepare(job, base, out)
        out["prep_s"] = time.perf_counter() - t0
        from . import cloop

        # the compiled loop where this worker has it (built by make); else the Python loop, bit-identical
        loop = "c" if cloop.LIBRARY.is_file() else "python"
        out["loop"] = loop
        res = run(scn, reuse_instances=True, keep_data=job.save_csv, loop=loop)
        out.update(status="ok", kpi=jsonable(res.kpis), steps=res.meta["steps"],
                   simulated_s=res.meta.get("simulated_s"))
        if job.save_csv:
            out["csv"] = csv_bytes(res.data).decode("ascii")
    except Exception as e:  # recorded, the sweep goes on
        out.update(status="failed", error=f"{type(e).__name__}: {e}")


def run_job(job: Job, base: Path | None = None) -> dict[str, Any]:
    """Run one case on a worker; never raises: a failure, also a timeout, is returned as a record."""
    while _POISONED.is_set():  # the client is about to replace this process; the scheduler then reassigns
        time.sleep(0.2)
    rec: dict[str, Any] = {**job.record, "case": job.case_id, "key": job.key, "pid": os.getpid()}
    try:
        from distributed import get_worker

        rec["worker"] = get_worker().address
    except ValueError:  # not on a dask worker
        pass
    with _RUN_LOCK:
        t0 = time.perf_counter()
        mine = co_sim_fingerprint()
        if mine != job.fingerprint:
            rec.update(status="failed", wall_s=0.0,
                       error=f"this worker runs co_sim {mine}, the client {job.fingerprint}: a worker process "
                             "started before co_sim changed keeps the old modules; restart the workers")
            return rec
        out: dict[str, Any] = {}
        th = threading.Thread(target=_work, args=(job, base or _local_dir(), out), daemon=True,
                              name=f"co_sim case {job.case_id}")
        th.start()
        th.join(job.timeout_s)
        rec["wall_s"] = time.perf_counter() - t0
        if th.is_alive():
            _POISONED.set()
            backstop = threading.Timer(BACKSTOP_S, exit_process)
            backstop.daemon = True
            backstop.start()
            rec.update(status="failed", timed_out=True,
                       error=f"timed out: no result after {job.timeout_s:g} s (case_timeout_s); the worker "
                             "process running it is replaced")
            return rec
        rec.update(out)
    return rec
