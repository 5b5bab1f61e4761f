"""Read TTC/Calspan tyre test run files into SI units and ISO/TYDEX axes.

Layouts, as the Tire Test Consortium distributes them:

* ASCII `.dat`: a title line, a line of channel names, a line of units, then tab-separated rows;
* `.csv`: the same three header lines (title optional), comma-separated;
* MATLAB `.mat`: one column array per channel (`ET V N SA IA RL RE P FX FY FZ MX MZ SR SL ...`)
  and a struct `channel` whose fields `name` and `units` list the channels and their units.

Units are converted by the units line: SI as TTC writes it (kph, cm, kPa, N, N-m, deg) or USCS
(mph, in, psi, lb, ft-lb, deg). A file mixing the two systems is refused.

Axes: TTC data is in SAE axes (x forward, y right, z down): a loaded tyre has FZ < 0, braking gives
SR < 0 and FX < 0, and a positive slip angle SA gives FY < 0. The `.tir` coefficients use ISO/TYDEX
axes (x forward, y left, z up), a rotation by pi about x: Fz = -FZ, Fy = -FY, alpha = -SA, Mz = -MZ,
while Fx, SR, IA and Mx keep their signs. `axes="iso"` takes a file already in ISO axes as it is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import TireDataError

# unit (lower case) -> (quantity, factor to SI, system: "si", "us" or "" for both)
UNITS: dict[str, tuple[str, float, str]] = {
    "s": ("time", 1.0, ""), "sec": ("time", 1.0, ""),
    "kph": ("speed", 1 / 3.6, "si"), "km/h": ("speed", 1 / 3.6, "si"), "m/s": ("speed", 1.0, "si"),
    "mph": ("speed", 0.44704, "us"),
    "rpm": ("angular speed", 2 * math.pi / 60, ""), "rad/s": ("angular speed", 1.0, ""),
    "deg": ("angle", math.pi / 180, ""), "rad": ("angle", 1.0, ""),
    "cm": ("length", 0.01, "si"), "mm": ("length", 0.001, "si"), "m": ("length", 1.0, "si"),
    "in": ("length", 0.0254, "us"),
    "kpa": ("pressure", 1e3, "si"), "pa": ("pressure", 1.0, "si"), "bar": ("pressure", 1e5, "si"),
    "psi": ("pressure", 6894.757293168, "us"),
    "n": ("force", 1.0, "si"), "kn": ("force", 1e3, "si"),
    "lb": ("force", 4.4482216152605, "us"), "lbf": ("force", 4.4482216152605, "us"),
    "n-m": ("moment", 1.0, "si"), "nm": ("moment", 1.0, "si"), "n*m": ("moment", 1.0, "si"),
    "ft-lb": ("moment", 1.3558179483314004, "us"), "lb-ft": ("moment", 1.3558179483314004, "us"),
    "in-lb": ("moment", 0.1129848290276167, "us"), "lb-in": ("moment", 0.1129848290276167, "us"),
    "none": ("dimensionless", 1.0, ""), "-": ("dimensionless", 1.0, ""), "1": ("dimensionless", 1.0, ""),
    "": ("dimensionless", 1.0, ""),
}
# TTC channel -> quantity its unit must have
QUANTITY = {"ET": "time", "V": "speed", "N": "angular speed", "SA": "angle", "IA": "angle",
            "RL": "length", "RE": "length", "P": "pressure", "FX": "force", "FY": "force", "FZ": "force",
            "MX": "moment", "MZ": "moment", "SR": "dimensionless", "SL": "dimensionless"}
REQUIRED = ("ET", "FZ")
SUFFIXES = (".dat", ".csv", ".mat")


@dataclass
class Run:
    """One run file in SI units and ISO axes. Channels the file lacks are None."""

    source: str
    t: np.ndarray                      # elapsed time ET [s]
    Fz: np.ndarray                     # vertical load [N], > 0 loaded
    kappa: np.ndarray | None = None    # longitudinal slip ratio SR [1], < 0 braking
    alpha: np.ndarray | None = None    # slip angle [rad] (ISO sign)
    gamma: np.ndarray | None = None    # inclination angle IA [rad]
    p: np.ndarray | None = None        # inflation pressure [Pa]
    V: np.ndarray | None = None        # road speed [m/s]
    Fx: np.ndarray | None = None       # [N]
    Fy: np.ndarray | None = None       # [N] (ISO: positive left)
    Mz: np.ndarray | None = None       # [N m] (ISO)
    RL: np.ndarray | None = None       # loaded radius [m]
    RE: np.ndarray | None = None       # effective rolling radius [m]

    def __len__(self) -> int:
        return len(self.t)

    def select(self, mask: np.ndarray) -> Run:
        kw = {k: (v[mask] if isinstance(v, np.ndarray) else v) for k, v in self.__dict__.items()}
        return Run(**kw)

    def require(self, *names: str) -> None:
        missing = [n for n in names if getattr(self, n) is None]
        if missing:
            ttc = {"kappa": "SR", "alpha": "SA", "gamma": "IA", "p": "P", "V": "V", "Fx": "FX", "Fy": "FY",
                   "Mz": "MZ"}
            raise TireDataError(f"{self.source}: missing channel(s) {', '.join(ttc.get(n, n) for n in missing)} "
                                "needed for this fit")


def _unit(source: str, ch: str, unit: str) -> tuple[float, str]:
    u = unit.strip().strip('"').lower()
    if u not in UNITS:
        allowed = sorted({k for k, v in UNITS.items() if v[0] == QUANTITY[ch] and k})
        raise TireDataError(f"{source}: channel {ch}: unknown unit '{unit}'; allowed for {QUANTITY[ch]}: "
                            f"{', '.join(allowed) or 'none'}")
    q, f, system = UNITS[u]
    if q != QUANTITY[ch]:
        raise TireDataError(f"{source}: channel {ch}: unit '{unit}' is a {q}, expected a {QUANTITY[ch]}")
    return f, system


def _columns_text(path: Path, sep: str | None) -> tuple[list[str], list[str], np.ndarray]:
    lines = path.read_text(encoding="latin-1").splitlines()
    # the title line is optional in CSV; the names line is the first that holds ET
    hdr = next((i for i, ln in enumerate(lines[:3]) if "ET" in {c.strip().strip('"') for c in ln.split(sep)}), None)
    if hdr is None:
        raise TireDataError(f"{path}: no channel-name line with ET in the first three lines "
                            "(expected: title, channel names, units, then rows)")
    names = [c.strip().strip('"') for c in lines[hdr].split(sep)]
    if hdr + 1 >= len(lines):
        raise TireDataError(f"{path}: the units line after the channel names is missing")
    units = [c.strip().strip('"') for c in lines[hdr + 1].split(sep)]
    if len(units) != len(names):
        raise TireDataError(f"{path}:{hdr + 2}: {len(units)} units for {len(names)} channels")
    rows = [ln for ln in lines[hdr + 2:] if ln.strip()]
    if not rows:
        raise TireDataError(f"{path}: no data rows")
    try:
        data = np.array([[float(x) for x in ln.split(sep)] for ln in rows], dtype=float)
    except ValueError as e:
        raise TireDataError(f"{path}: a data row is not numeric ({e})") from e
    if data.ndim != 2 or data.shape[1] != len(names):
        bad = next(i for i, ln in enumerate(rows) if len(ln.split(sep)) != len(names))
        raise TireDataError(f"{path}: data row {bad + 1} has {len(rows[bad].split(sep))} values for "
                            f"{len(names)} channels")
    return names, units, data


def _columns_mat(path: Path) -> tuple[list[str], list[str], np.ndarray]:
    from scipy.io import loadmat

    try:
        m = loadmat(str(path), squeeze_me=True, struct_as_record=False)
    except Exception as e:  # scipy raises several types for a file that is not a .mat
        raise TireDataError(f"{path}: not a readable MATLAB .mat file ({e})") from e
    ch = m.get("channel")
    if ch is None or not hasattr(ch, "units") or not hasattr(ch, "name"):
        raise TireDataError(f"{path}: no struct 'channel' with fields 'name' and 'units' (TTC layout); "
                            "the units of the channels are unknown")
    names = [str(n).strip() for n in np.atleast_1d(ch.name)]
    units = [str(u).strip() for u in np.atleast_1d(ch.units)]
    if len(names) != len(units):
        raise TireDataError(f"{path}: channel.name has {len(names)} entries, channel.units {len(units)}")
    cols, keep_n, keep_u = [], [], []
    for n, u in zip(names, units, strict=True):
        if n in m:
            cols.append(np.asarray(m[n], dtype=float).ravel())
            keep_n.append(n)
            keep_u.append(u)
    lens = {len(c) for c in cols}
    if len(lens) > 1:
        raise TireDataError(f"{path}: channels of different lengths {sorted(lens)}")
    return keep_n, keep_u, np.column_stack(cols) if cols else np.zeros((0, 0))


def read_run(path: str | Path, axes: str = "sae") -> Run:
    """Read one run file (.dat, .csv, .mat) into SI units and ISO axes (see the module docstring)."""
    path = Path(path)
    if axes not in ("sae", "iso"):
        raise TireDataError(f"axes: '{axes}' is not 'sae' or 'iso'")
    if path.suffix.lower() not in SUFFIXES:
        raise TireDataError(f"{path}: unknown run file type '{path.suffix}'; allowed: {', '.join(SUFFIXES)}")
    if not path.is_file():
        raise TireDataError(f"{path}: file not found")
    suf = path.suffix.lower()
    names, units, data = (_columns_mat(path) if suf == ".mat"
                          else _columns_text(path, "," if suf == ".csv" else "\t"))
    src = str(path)
    missing = [c for c in REQUIRED if c not in names]
    if missing:
        raise TireDataError(f"{src}: missing channel(s) {', '.join(missing)}; found: {' '.join(names)}")
    cols: dict[str, np.ndarray] = {}
    systems: dict[str, list[str]] = {"si": [], "us": []}
    for j, (n, u) in enumerate(zip(names, units, strict=True)):
        if n not in QUANTITY:
            continue  # temperatures, run counters, ...: not used
        f, system = _unit(src, n, u)
        if system:
            systems[system].append(f"{n} [{u}]")
        cols[n] = data[:, j] * f
    if systems["si"] and systems["us"]:
        raise TireDataError(f"{src}: mixed units: SI {', '.join(systems['si'])} and USCS {', '.join(systems['us'])}; "
                            "a run file uses one system")
    if not np.all(np.isfinite(data)):
        bad = int(np.argwhere(~np.isfinite(data))[0, 0])
        raise TireDataError(f"{src}: data row {bad + 1} holds a value that is not a finite number")
    sgn = -1.0 if axes == "sae" else 1.0
    fz = sgn * cols["FZ"]
    if len(fz) and np.median(fz) < 0:
        raise TireDataError(f"{src}: the load is negative in {axes.upper()} axes (median Fz {np.median(fz):.0f} N); "
                            f"{'TTC SAE data has FZ < 0 under load' if axes == 'sae' else 'ISO data has Fz > 0'}"
                            f": read it with axes='{'iso' if axes == 'sae' else 'sae'}'")

    def get(n: str, s: float = 1.0) -> np.ndarray | None:
        return s * cols[n] if n in cols else None

    return Run(source=src, t=cols["ET"], Fz=fz, kappa=get("SR"), alpha=get("SA", sgn), gamma=get("IA"),
               p=get("P"), V=get("V"), Fx=get("FX"), Fy=get("FY", sgn), Mz=get("MZ", sgn), RL=get("RL"),
               RE=get("RE"))
