"""The plain, versioned TOML files of fitted Burckhardt and NN tyres (read by the plant in C too,
so they keep to a subset: `key = number | "string" | [arrays of numbers]`, `#` comments)."""

from __future__ import annotations

import tomllib
from pathlib import Path

from . import TireDataError


def toml_number(x: float) -> str:
    return repr(float(x))


def read_toml_model(path: str | Path, fmt: str, version: int) -> dict:
    path = Path(path)
    try:
        d = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
        raise TireDataError(f"{path}: not a readable TOML file ({e})") from e
    if d.get("format") != fmt:
        raise TireDataError(f"{path}: format {d.get('format')!r}, expected {fmt!r}")
    if d.get("version") != version:
        raise TireDataError(f"{path}: version {d.get('version')!r}, this reader knows version {version}")
    return d
