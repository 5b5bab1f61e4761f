"""Road friction map: surfaces along the path, optional left/right split, checkerboard.

The plant has one reference road per run and a per-wheel friction scale input
(`mu_fl` .. `mu_rr`, 1 = reference surface). The map turns a wheel's contact
patch position into that scale:

* Burckhardt tyre (plant `tire_model` = 2): the plant's `surface` parameter is the
  reference surface (by default the grippiest surface of the road, so every scale
  is at most 1); another surface under a wheel is expressed as the ratio of
  its Burckhardt peak friction to the reference peak (the curve shape of the
  reference is kept, its height follows the surface).
* Magic Formula tyre (`tire_model` = 1): the `.tir` friction is the dry-asphalt
  reference, a surface name maps to its Burckhardt peak relative to dry asphalt,
  and a number is a friction scale directly.

Positions are world coordinates of the plant: x along the initial heading, y to
the left (ISO 8855). Segment starts are x positions in metres; the split line of
left/right surfaces is y = 0. The first segment also covers everything behind
its start (the rear wheels begin behind x = 0).
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .burckhardt_table import BURCKHARDT

# BURCKHARDT (Kiencke and Nielsen, Automotive Control Systems: mu(s) = c1 (1 - exp(-c2 s)) - c3 s) is the
# plant's table (co_sim.surfaces). Order = the plant's `surface` parameter (1..7).
SURFACE_IDS: dict[str, int] = {name: i + 1 for i, name in enumerate(BURCKHARDT)}
SURFACE_NAMES: dict[int, str] = {i: name for name, i in SURFACE_IDS.items()}
MF_REFERENCE = "dry_asphalt"

TIRE_MODELS: dict[str, int] = {"mf": 1, "burckhardt": 2, "nn": 3}


class RoadError(ValueError):
    """A road description that cannot be used (bad surface name, order, value): `key` names the scenario
    key, `reason` says what is wrong and what is allowed."""

    def __init__(self, key: str, reason: str) -> None:
        super().__init__(f"{key}: {reason}")
        self.key = key
        self.reason = reason


def burckhardt_mu(surface: str, slip: np.ndarray | float) -> np.ndarray:
    """Burckhardt friction coefficient of `surface` at longitudinal slip in [0, 1]."""
    c1, c2, c3 = BURCKHARDT[surface]
    s = np.asarray(slip, dtype=float)
    return c1 * (1.0 - np.exp(-c2 * s)) - c3 * s


def burckhardt_peak(surface: str) -> tuple[float, float]:
    """(peak mu, slip at the peak) of a Burckhardt surface, slip limited to [0, 1]."""
    c1, c2, c3 = BURCKHARDT[surface]
    if c3 <= 0.0 or c1 * c2 <= c3:
        s = 1.0
    else:
        s = min(1.0, math.log(c1 * c2 / c3) / c2)
    return float(burckhardt_mu(surface, s)), s


Patch = str | float  # a surface name or a friction scale


def _check_patch(p: object, where: str) -> Patch:
    if isinstance(p, bool):
        raise RoadError(where, f"expected a surface name or a friction scale, got {p!r}")
    if isinstance(p, str):
        if p not in BURCKHARDT:
            raise RoadError(where, f"unknown surface {p!r}; allowed: {', '.join(BURCKHARDT)}")
        return p
    if isinstance(p, (int, float)):
        if not (0.0 <= float(p) <= 3.0) or math.isnan(float(p)):
            raise RoadError(where, f"friction scale {p!r} out of range; allowed: 0 <= scale <= 3")
        return float(p)
    raise RoadError(where, f"expected a surface name or a friction scale, got {p!r}")


@dataclass(frozen=True)
class Segment:
    """Road from `start` (x, m) up to the next segment; left/right halves."""

    start: float
    left: Patch
    right: Patch


@dataclass(frozen=True)
class Checkerboard:
    """Cells of `length` metres along x alternating between surfaces a and b;
    with `split` the right half is in opposite phase to the left half."""

    length: float
    a: Patch
    b: Patch
    split: bool = True
    start: float = 0.0


@dataclass(frozen=True)
class RoadMap:
    segments: tuple[Segment, ...] = (Segment(0.0, MF_REFERENCE, MF_REFERENCE),)
    checkerboard: Checkerboard | None = None

    def __post_init__(self) -> None:
        if self.checkerboard is None:
            if not self.segments:
                raise RoadError("road", "at least one segment is needed")
            starts = [s.start for s in self.segments]
            if any(b <= a for a, b in zip(starts, starts[1:], strict=False)):
                raise RoadError("road", f"segment starts must increase strictly, got {starts}")
        elif not self.checkerboard.length > 0.0:
            raise RoadError("road.checkerboard.length", "must be > 0")

    def patches(self) -> list[Patch]:
        if self.checkerboard is not None:
            return [self.checkerboard.a, self.checkerboard.b]
        out: list[Patch] = []
        for s in self.segments:
            out += [s.left, s.right]
        return out

    def grippiest_surface(self) -> str | None:
        """The named surface with the highest Burckhardt peak (the default reference: scales stay <= 1)."""
        named = [p for p in self.patches() if isinstance(p, str)]
        return max(named, key=lambda p: burckhardt_peak(p)[0]) if named else None

    def compile(self, tire_model: int, reference: str | None = None) -> CompiledRoad:
        """Resolve surface names into friction scales for the plant's tyre model.

        Returns the compiled map; `reference` is the Burckhardt reference surface
        (the plant's `surface` parameter), ignored for the Magic Formula."""
        if tire_model == TIRE_MODELS["burckhardt"]:
            ref = reference or self.grippiest_surface() or MF_REFERENCE
        else:
            ref = MF_REFERENCE
        ref_peak = burckhardt_peak(ref)[0]

        def scale(p: Patch) -> float:
            return burckhardt_peak(p)[0] / ref_peak if isinstance(p, str) else float(p)

        if self.checkerboard is not None:
            cb = self.checkerboard
            return CompiledRoad(ref, np.array([cb.start]), np.array([scale(cb.a)]),
                                np.array([scale(cb.a)]), cb.length, scale(cb.b), cb.split)
        edges = np.array([s.start for s in self.segments], dtype=float)
        return CompiledRoad(ref, edges, np.array([scale(s.left) for s in self.segments]),
                            np.array([scale(s.right) for s in self.segments]))


@dataclass(frozen=True)
class CompiledRoad:
    """Friction scale as a function of contact-patch position (vectorised)."""

    reference: str
    edges: np.ndarray
    left: np.ndarray
    right: np.ndarray
    cell: float = 0.0          # checkerboard cell length; 0 = segments
    other: float = 0.0         # checkerboard second surface scale
    split: bool = False

    @property
    def uniform(self) -> bool:
        if self.cell > 0.0:
            return self.left[0] == self.other
        return bool(np.all(self.left == self.left[0]) and np.all(self.right == self.left[0]))

    def updater(self, buf: memoryview, ncol: int, xcols: list[int], ycols: list[int],
                mucols: list[int]) -> Callable[[int], None]:
        """Per-step friction update on a flat float64 memoryview of the record (row-major, ncol
        columns): row k's mu columns from row k's positions, in plain Python (a few hundred ns
        per wheel, a tenth of the numpy call on four elements)."""
        wheels = list(zip(xcols, ycols, mucols, strict=True))
        if self.cell > 0.0:
            x0, cell, a, b, split = float(self.edges[0]), self.cell, float(self.left[0]), self.other, self.split

            def update_cb(k: int) -> None:
                base = k * ncol
                for xc, yc, mc in wheels:
                    n = math.floor((buf[base + xc] - x0) / cell)
                    if split and buf[base + yc] < 0.0:
                        n += 1
                    buf[base + mc] = a if n % 2 == 0 else b
            return update_cb
        edges = [float(e) for e in self.edges]
        left, right = [float(v) for v in self.left], [float(v) for v in self.right]

        def update_seg(k: int) -> None:
            base = k * ncol
            for xc, yc, mc in wheels:
                i = bisect_right(edges, buf[base + xc]) - 1
                if i < 0:
                    i = 0
                buf[base + mc] = left[i] if buf[base + yc] >= 0.0 else right[i]
        return update_seg

    def mu(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        if self.cell > 0.0:
            n = np.floor((x - self.edges[0]) / self.cell).astype(np.int64)
            if self.split:
                n = n + (y < 0.0)
            return np.where(n % 2 == 0, self.left[0], self.other)
        i = np.searchsorted(self.edges, x, side="right") - 1
        i = np.clip(i, 0, len(self.edges) - 1)
        return np.where(y >= 0.0, self.left[i], self.right[i])


def road_from_dict(d: dict, where: str = "road") -> tuple[RoadMap, str | None]:
    """Build a RoadMap from a scenario's [road] table (already key-checked).

    Returns (map, reference surface or None)."""
    ref = d.get("reference")
    if ref is not None and (not isinstance(ref, str) or ref not in BURCKHARDT):
        raise RoadError(f"{where}.reference", f"unknown surface {ref!r}; allowed: {', '.join(BURCKHARDT)}")
    if "checkerboard" in d:
        cb = d["checkerboard"]
        surfaces = cb.get("surfaces")
        if not isinstance(surfaces, list) or len(surfaces) != 2:
            raise RoadError(f"{where}.checkerboard.surfaces", "expected a list of two surfaces or scales")
        length = cb.get("length")
        if isinstance(length, bool) or not isinstance(length, (int, float)) or not length > 0:
            raise RoadError(f"{where}.checkerboard.length", f"expected a length > 0 in metres, got {length!r}")
        split = cb.get("split", True)
        if not isinstance(split, bool):
            raise RoadError(f"{where}.checkerboard.split", f"expected true or false, got {split!r}")
        start = cb.get("start", 0.0)
        a = _check_patch(surfaces[0], f"{where}.checkerboard.surfaces[0]")
        b = _check_patch(surfaces[1], f"{where}.checkerboard.surfaces[1]")
        return RoadMap(segments=(), checkerboard=Checkerboard(float(length), a, b, split, float(start))), ref
    segs_in = d.get("segments", [{"start": 0.0, "surface": MF_REFERENCE}])
    if not isinstance(segs_in, list) or not segs_in:
        raise RoadError(f"{where}.segments", "expected a non-empty list of tables")
    segs = []
    for i, s in enumerate(segs_in):
        w = f"{where}.segments[{i}]"
        if not isinstance(s, dict):
            raise RoadError(w, "expected a table like {start = 0.0, surface = \"dry_asphalt\"}")
        start = s.get("start", 0.0 if i == 0 else None)
        if isinstance(start, bool) or not isinstance(start, (int, float)):
            raise RoadError(f"{w}.start", "expected the x position in metres where the segment begins")
        if not -1e4 <= float(start) <= 1e4:  # also NaN, which every order comparison lets through
            raise RoadError(f"{w}.start", f"{start!r} is out of range; allowed: -10000 <= start <= 10000 [m]")
        if "surface" in s and ("left" in s or "right" in s):
            raise RoadError(w, "give either surface, or left and right, not both")
        if "surface" in s:
            left = right = _check_patch(s["surface"], f"{w}.surface")
        elif "left" in s and "right" in s:
            left = _check_patch(s["left"], f"{w}.left")
            right = _check_patch(s["right"], f"{w}.right")
        else:
            raise RoadError(w, "missing surface (or left and right)")
        segs.append(Segment(float(start), left, right))
    return RoadMap(segments=tuple(segs)), ref
