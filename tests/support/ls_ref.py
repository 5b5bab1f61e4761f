"""An FMU's reference experiment (extra/org.fmi-standard.fmi-ls-ref: _ref.csv, _ref.opt, _in.csv, _ref.ssv),
read here rather than by the packager that wrote it (src/fmi/tools/package_extras.py)."""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

LS = "extra/org.fmi-standard.fmi-ls-ref"


def extract_reference(fmu: Path, model: str, tmp: Path) -> dict[str, Path]:
    """The experiment's files unpacked into `tmp`, by suffix ("_ref.csv", "_ref.opt", "_in.csv")."""
    out = {}
    with zipfile.ZipFile(fmu) as zf:
        for suffix in ("_ref.csv", "_ref.opt", "_in.csv"):
            name = f"{LS}/{model}{suffix}"
            if name in zf.namelist():
                out[suffix] = tmp / f"{model}{suffix}"
                out[suffix].write_bytes(zf.read(name))
    return out


def reference_parameters(fmu: Path, model: str) -> dict[str, object]:
    """Start values of the experiment's SSV parameter set."""
    from lxml import etree

    with zipfile.ZipFile(fmu) as zf:
        name = f"{LS}/{model}_ref.ssv"
        if name not in zf.namelist():
            return {}
        root = etree.parse(io.BytesIO(zf.read(name))).getroot()
    ns = {"ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
    values: dict[str, object] = {}
    for p in root.iterfind("ssv:Parameters/ssv:Parameter", ns):
        (v,) = list(p)
        kind, text = etree.QName(v).localname, v.get("value")
        values[p.get("name")] = {"Real": float, "Integer": int, "Boolean": lambda s: s == "true"}.get(kind, str)(text)
    return values
