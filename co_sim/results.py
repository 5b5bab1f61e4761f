"""Result files: CSV per the fmi-cross-check rules, kpi.json, atomic writes.

CSV: first line the quoted column names, `"time"` first, then
`"<component>.<variable>"`; one row per communication point, values
comma-separated, full double precision (`%.17g`), Booleans as 0/1.
Every file is written to a temporary file in the same directory and moved into
place with os.replace, so a failing run never leaves a half-written file or
clobbers an earlier result.
"""

from __future__ import annotations

import io
import json
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from .kpi import jsonable


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        # mkstemp creates 0600; results are ordinary files for the user's tools
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def csv_bytes(data: np.ndarray) -> bytes:
    """CSV text of a structured array whose first field is `time`."""
    names = list(data.dtype.names or ())
    if not names or names[0] != "time":
        raise ValueError("result must be a structured array whose first column is 'time'")
    buf = io.StringIO()
    buf.write(",".join(f'"{n}"' for n in names) + "\n")
    mat = np.column_stack([np.asarray(data[n], dtype=float) for n in names])
    np.savetxt(buf, mat, fmt="%.17g", delimiter=",")
    return buf.getvalue().encode("ascii")


class ResultFileError(ValueError):
    """A result file that cannot be read back; the message names the file and what is wrong."""


def read_csv(path: str | os.PathLike) -> np.ndarray:
    """Read a result CSV back into a structured float array (names unquoted)."""
    try:
        with open(path, encoding="ascii") as f:
            header = f.readline().rstrip("\n")
            names = [h.strip().strip('"') for h in header.split(",")]
            mat = np.loadtxt(f, delimiter=",", ndmin=2)
    except (UnicodeDecodeError, ValueError) as e:
        raise ResultFileError(f"{path}: not a result CSV of this toolchain ({e})") from None
    if not names or names[0] != "time" or len(set(names)) != len(names):
        raise ResultFileError(f"{path}: the header must name the columns, \"time\" first, each once")
    if mat.shape[1] != len(names):
        raise ResultFileError(f"{path}: {len(names)} column names but {mat.shape[1]} values per row")
    out = np.empty(mat.shape[0], dtype=[(n, "f8") for n in names])
    for i, n in enumerate(names):
        out[n] = mat[:, i]
    return out


def read_mat(path: str | os.PathLike) -> np.ndarray:
    """Read a result.mat (co_sim.recording: `names`, `data` signals x samples) into a structured float array."""
    import scipy.io

    m = scipy.io.loadmat(path)
    names = [str(n[0]) for n in m["names"].ravel()]
    data = np.asarray(m["data"], dtype=float)
    if data.shape[0] != len(names):
        raise ValueError(f"{path}: {len(names)} names but {data.shape[0]} signals")
    return np.ascontiguousarray(data.T).view(np.dtype([(n, "f8") for n in names])).reshape(data.shape[1])


def read_result(path: str | os.PathLike) -> np.ndarray:
    """result.csv or result.mat."""
    return read_mat(path) if str(path).endswith(".mat") else read_csv(path)


def kpi_document(kpis: Mapping[str, object], meta: Mapping[str, object]) -> dict[str, object]:
    return {"kpi": jsonable(kpis), "meta": dict(meta)}


# Wall-clock figures and the stepping loop used: kept out of kpi.json so that running a scenario
# twice (or with either loop) gives byte-identical result files.
TIMING_KEYS = ("wall_s", "loop_s", "init_s", "real_time_factor", "loop", "record_s", "stepping_real_time_factor",
               "cpu_s", "loop_cpu_s")


def _kpi_timing_docs(kpis: Mapping[str, object], meta: Mapping[str, object]) -> tuple[str, str]:
    fixed = {k: v for k, v in meta.items() if k not in TIMING_KEYS}
    timing = {k: meta[k] for k in TIMING_KEYS if k in meta}
    return (json.dumps(kpi_document(kpis, fixed), indent=2, default=str) + "\n",
            json.dumps(jsonable(timing), indent=2) + "\n")


def write_kpi_timing(out_dir: str | os.PathLike, kpis: Mapping[str, object], meta: Mapping[str, object]) -> None:
    """kpi.json and timing.json into out_dir (after the result file: a run is complete once kpi.json is)."""
    doc, timing = _kpi_timing_docs(kpis, meta)
    atomic_write_text(Path(out_dir) / "kpi.json", doc)
    atomic_write_text(Path(out_dir) / "timing.json", timing)


def write_run(out_dir: str | os.PathLike, data: np.ndarray, kpis: Mapping[str, object],
              meta: Mapping[str, object]) -> None:
    """result.csv, kpi.json and timing.json into out_dir (all produced before any is moved in)."""
    out = Path(out_dir)
    csv = csv_bytes(data)
    doc, timing = _kpi_timing_docs(kpis, meta)
    atomic_write_bytes(out / "result.csv", csv)
    atomic_write_text(out / "kpi.json", doc)
    atomic_write_text(out / "timing.json", timing)
