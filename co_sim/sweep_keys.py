"""Content-hash keys of sweep cases: everything that determines a case's result.

A case's inputs are labelled content hashes: the scenario file, every file it
includes, the SSP and each FMU inside it, every file a parameter names (tyre,
track, ...), the grid values, and the co_sim sources that compute results. The
key is a hash of those; a rerun compares the inputs with the finished record's
to say which changed.
"""

from __future__ import annotations

import hashlib
import json
import zipfile
from pathlib import Path
from typing import Any

from . import __version__

# co_sim modules that only drive sweeps or present results: editing them changes no KPI.
PRESENTATION_MODULES = frozenset({"__main__", "cli", "bench", "plots", "sweep", "sweep_bench", "sweep_keys",
                                  "sweep_report", "sweep_worker", "targets", "tune", "ssp"})


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


class FileHashes:
    """sha256 of files, read once per (path, size, mtime) in this process."""

    def __init__(self) -> None:
        self._memo: dict[tuple[str, int, int], str] = {}

    def __call__(self, path: str | Path) -> str:
        p = Path(path)
        st = p.stat()
        k = (str(p), st.st_size, st.st_mtime_ns)
        h = self._memo.get(k)
        if h is None:
            h = self._memo[k] = sha256_bytes(p.read_bytes())
        return h


def fmu_hashes(ssp: Path, sources: dict[str, str]) -> dict[str, str]:
    """sha256 of each component's FMU inside the SSP archive (component name -> hash)."""
    out = {}
    with zipfile.ZipFile(ssp) as zf:
        for comp, member in sources.items():
            out[comp] = sha256_bytes(zf.read(member))
    return out


def co_sim_fingerprint() -> str:
    """Version and a hash of the sources of the co_sim modules that compute results, as loaded in this
    process (from files or from the zip a client uploaded)."""
    import importlib.util
    import pkgutil

    import co_sim

    h = hashlib.sha256(__version__.encode())
    names = sorted(m.name for m in pkgutil.walk_packages(co_sim.__path__, "co_sim.")
                   if m.name.split(".")[1] not in PRESENTATION_MODULES)
    for name in ["co_sim", *names]:
        spec = importlib.util.find_spec(name)
        src = spec.loader.get_source(name) if spec and spec.loader and hasattr(spec.loader, "get_source") else None
        h.update(name.encode() + b"\0" + (src or "").encode() + b"\0")
    return f"{__version__}+{h.hexdigest()[:16]}"


def case_key(inputs: dict[str, str]) -> str:
    return sha256_bytes(json.dumps(inputs, sort_keys=True).encode())[:24]


def grid_hash(overrides: dict[str, Any]) -> str:
    return sha256_bytes(json.dumps(overrides, sort_keys=True, default=str).encode())[:24]


def changed_inputs(old: dict[str, str] | None, new: dict[str, str]) -> list[str]:
    """Labels of the inputs that differ (added, removed or edited); ['inputs not recorded'] for records
    from before content keys."""
    if not old:
        return ["inputs not recorded"]
    return sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
