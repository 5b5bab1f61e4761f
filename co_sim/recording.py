"""Recording: the chosen signals, every n-th step, streamed to disk block by block.

A scenario's `[output]` chooses the signals (glob patterns on the column names
`<component>.<variable>`; `time` is always the first column), the interval
(a whole multiple of the step; the last step of the run is always recorded)
and the format:

* `csv`: the fmi-cross-check CSV of co_sim.results (quoted names, `%.17g`);
* `mat`: a MATLAB 5 MAT-file (scipy.io.loadmat, MATLAB `load`) with `names`, a
  cell array of the column names, and `data`, one row per signal and one column
  per recorded sample (signals x samples, as Dymola's `data_2`; samples are
  appended as the run goes, so they are the fast dimension), float64.

The file is written into an unnamed temporary file (Linux O_TMPFILE) in the
output folder and linked under its final name only when the run has finished,
so a run that is killed leaves neither a partial result under the final name
nor a hidden temporary file behind (elsewhere a named temporary file, removed
when the run fails).
"""

from __future__ import annotations

import errno
import fnmatch
import functools
import io
import os
import struct
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

FORMATS = {"csv": "result.csv", "mat": "result.mat"}
MAT_LIMIT = 2**32 - 1 - 64   # a MAT 5 element's byte count is 32 bits
MAT_HEADER_TEXT = "MATLAB 5.0 MAT-file, written by co_sim (FS ABS FMI toolchain): names, data (signals x samples)"


class RecordingError(ValueError):
    """Output settings that cannot be used, or a result that does not fit its format."""


@dataclass(frozen=True)
class Output:
    signals: tuple[str, ...] = ("*",)     # glob patterns
    interval: int = 1                     # record every n-th step
    format: str = "csv"

    @property
    def file_name(self) -> str:
        return FORMATS[self.format]


def select_columns(names: list[str], patterns: tuple[str, ...]) -> list[int]:
    """Indices of `time` and of every column matching a pattern, in record order."""
    if "*" in patterns:
        return list(range(len(names)))
    return [0] + [i for i, n in enumerate(names) if i and any(fnmatch.fnmatchcase(n, p) for p in patterns)]


@functools.lru_cache(maxsize=32)
def _record_dtype(names: tuple[str, ...]) -> np.dtype:
    return np.dtype([(n, "f8") for n in names])


def unmatched(names: list[str], patterns: tuple[str, ...]) -> list[str]:
    return [p for p in patterns if p != "time" and not any(fnmatch.fnmatchcase(n, p) for n in names[1:])]


class PendingFile:
    """A file that gets its name only at commit()."""

    def __init__(self, path: Path):
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)
        self.named: str | None = None
        try:
            fd = os.open(path.parent, os.O_TMPFILE | os.O_WRONLY, 0o666)
        except (AttributeError, OSError) as e:
            if isinstance(e, OSError) and e.errno not in (errno.EOPNOTSUPP, errno.EISDIR, errno.EINVAL):
                raise
            fd, self.named = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        self.f = os.fdopen(fd, "w+b")

    def commit(self) -> None:
        self.f.flush()
        tmp = self.named
        if tmp is None:
            tmp = tempfile.mktemp(prefix=f".{self.path.name}.", suffix=".tmp", dir=self.path.parent)
            # a dir_fd makes CPython call linkat(AT_SYMLINK_FOLLOW) instead of link(), which would not
            # follow the /proc magic link
            d = os.open(self.path.parent, os.O_RDONLY | os.O_DIRECTORY)
            try:
                os.link(f"/proc/self/fd/{self.f.fileno()}", os.path.basename(tmp), dst_dir_fd=d,
                        follow_symlinks=True)
            finally:
                os.close(d)
        else:
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o666 & ~umask)
        self.f.close()
        try:
            os.replace(tmp, self.path)
        except BaseException:
            os.unlink(tmp)
            raise

    def abort(self) -> None:
        self.f.close()
        if self.named is not None:
            try:
                os.unlink(self.named)
            except FileNotFoundError:
                pass


class CsvWriter:
    def __init__(self, path: Path, names: list[str]):
        self.file = PendingFile(path)
        self.file.f.write((",".join(f'"{n}"' for n in names) + "\n").encode("ascii"))

    def write(self, rows: np.ndarray) -> None:
        if len(rows):
            np.savetxt(self.file.f, rows, fmt="%.17g", delimiter=",")


class MatWriter:
    """MAT 5: scipy.io writes the header and `names`; `data` is one matrix element whose sizes are
    patched when the run ends."""

    def __init__(self, path: Path, names: list[str]):
        import scipy.io

        self.file = PendingFile(path)
        self.ncol = len(names)
        head = io.BytesIO()
        cell = np.empty(len(names), dtype=object)
        cell[:] = names
        scipy.io.savemat(head, {"names": cell}, oned_as="column")
        f = self.file.f
        # scipy's header text carries the creation time; a fixed one keeps a rerun's file byte-identical
        f.write(MAT_HEADER_TEXT.ljust(116).encode("ascii") + head.getvalue()[116:])
        self.start = f.tell()
        f.write(self._element(0))
        self.rows = 0

    def _element(self, rows: int) -> bytes:
        data = 8 * self.ncol * rows
        name = b"data"
        sub = (struct.pack("<II", 6, 8) + struct.pack("<II", 6, 0)                 # flags: mxDOUBLE_CLASS
               + struct.pack("<II", 5, 8) + struct.pack("<ii", self.ncol, rows)   # dimensions
               + struct.pack("<II", 1, len(name)) + name.ljust(8, b"\0")          # name
               + struct.pack("<II", 9, data))                                      # real part (miDOUBLE)
        return struct.pack("<II", 14, len(sub) + data) + sub

    def write(self, rows: np.ndarray) -> None:
        if not len(rows):
            return
        if 8 * self.ncol * (self.rows + len(rows)) > MAT_LIMIT:
            raise RecordingError(f"{self.file.path}: more than 4 GB of samples do not fit a MAT 5 file; record "
                                 "fewer signals ([output] signals) or fewer samples ([output] interval)")
        self.file.f.write(np.ascontiguousarray(rows, dtype="<f8").tobytes())
        self.rows += len(rows)

    def finish(self) -> None:
        f = self.file.f
        f.seek(self.start)
        f.write(self._element(self.rows))
        f.seek(0, os.SEEK_END)


class Recorder:
    """Takes full-rate blocks of record rows, keeps the chosen columns of every n-th step, streams them to
    the result file (when `out_dir` is given) and keeps them in memory (when `keep`)."""

    def __init__(self, names: list[str], output: Output, out_dir: str | os.PathLike | None, keep: bool):
        self.cols = select_columns(names, output.signals)
        self.names = [names[i] for i in self.cols]
        self.every = output.interval
        self.path = Path(out_dir) / output.file_name if out_dir is not None else None
        self.writer: CsvWriter | MatWriter | None = None
        if self.path is not None:
            self.writer = (MatWriter if output.format == "mat" else CsvWriter)(self.path, self.names)
        self.kept: list[np.ndarray] | None = [] if keep else None
        self.rows = 0

    def add_block(self, block: np.ndarray, k0: int, last: bool) -> None:
        """Rows of steps k0, k0 + 1, ...; `last`: the block ends the run (its last row is recorded, and
        the caller writes no more into it, so it is kept without a copy)."""
        first = (-k0) % self.every
        pick = np.arange(first, len(block), self.every)
        if last and len(block) and (not len(pick) or pick[-1] != len(block) - 1):
            pick = np.append(pick, len(block) - 1)
        if self.writer is None and self.kept is None:
            self.rows += len(pick)
            return
        if self.every > 1 or len(self.cols) < block.shape[1]:
            rows = block[np.ix_(pick, self.cols)]
        else:
            rows = block if last else block.copy()
        self.rows += len(rows)
        if self.writer is not None:
            self.writer.write(rows)
        if self.kept is not None:
            self.kept.append(rows)

    def data(self) -> np.ndarray | None:
        """The kept rows as a structured array, one float field per column."""
        if self.kept is None:
            return None
        if len(self.kept) == 1:
            m = self.kept[0]
        else:
            m = np.concatenate(self.kept) if self.kept else np.zeros((0, len(self.names)))
        return np.ascontiguousarray(m).view(_record_dtype(tuple(self.names))).reshape(len(m))

    def commit(self) -> None:
        if self.writer is not None:
            if isinstance(self.writer, MatWriter):
                self.writer.finish()
            self.writer.file.commit()
            self.writer = None

    def abort(self) -> None:
        if self.writer is not None:
            self.writer.file.abort()
            self.writer = None
