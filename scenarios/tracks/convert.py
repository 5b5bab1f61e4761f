"""Convert public track data into the Driver FMU's track format and define the
rules-compliant test layout.

Track CSV format (one header line, one point per line, metres):

    s_m,x_m,y_m,w_left_m,w_right_m

`s_m` is the distance along the centre line, `w_left_m`/`w_right_m` the distances
from the centre line to the left/right track edge. A closed track does not
repeat its first point (the Driver closes it from the last point back to the
first when the gap is about one spacing). Every track written here starts at the
origin heading along +x, because the plant starts at x = y = psi = 0.

Sources (see PROVENANCE.md): FSG.yaml (AMZ fssim cone map, MIT licence) and
michigan_endurance_centerline.csv (nusfsae/NUS_LTS) from scenarios/tracks/source/ (copies of the
project's shared data, with their licence and provenance in PROVENANCE.md).

Usage: .venv/bin/python scenarios/tracks/convert.py [--src DIR] [--out DIR]
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from scipy.interpolate import splev, splprep

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_SRC = ROOT / "scenarios" / "tracks" / "source"  # copies of ../shared/data/tracks
OUT_DIR = Path(__file__).resolve().parent
RESOURCES = ROOT / "src" / "driver_c" / "resources"
SPACING = 1.0  # resampling step [m]
MICHIGAN_HALF_WIDTH = 2.0  # [m]: 4 m total, above the 3 m rules minimum
LAYOUT_HALF_WIDTH = 1.5  # [m]: 3 m total, the rules minimum (the hardest case)


@dataclass(frozen=True)
class Track:
    s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    w_left: np.ndarray
    w_right: np.ndarray


def write_track_csv(path: Path, t: Track, comment: str | None = None) -> None:
    del comment  # the format has exactly one header line; provenance lives in PROVENANCE.md
    lines = ["s_m,x_m,y_m,w_left_m,w_right_m"]
    lines += [f"{s:.6f},{x:.6f},{y:.6f},{wl:.4f},{wr:.4f}"
              for s, x, y, wl, wr in zip(t.s, t.x, t.y, t.w_left, t.w_right, strict=True)]
    path.write_text("\n".join(lines) + "\n")


def read_track_csv(path: Path) -> Track:
    a = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return Track(a[:, 0], a[:, 1], a[:, 2], a[:, 3], a[:, 4])


# ---- helpers -----------------------------------------------------------------

def _point_polyline_distance(p: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Distance of each point p[k] to the closed polyline poly (segments poly[i] -> poly[i+1])."""
    a = poly
    b = np.roll(poly, -1, axis=0)
    ab = b - a
    ap = p[:, None, :] - a[None, :, :]
    t = np.clip(np.einsum("kij,ij->ki", ap, ab) / np.einsum("ij,ij->i", ab, ab), 0.0, 1.0)
    proj = a[None, :, :] + t[..., None] * ab[None, :, :]
    return np.min(np.linalg.norm(p[:, None, :] - proj, axis=2), axis=1)


def _nearest_on_polyline(p: np.ndarray, poly: np.ndarray) -> np.ndarray:
    a = poly
    b = np.roll(poly, -1, axis=0)
    ab = b - a
    ap = p[:, None, :] - a[None, :, :]
    t = np.clip(np.einsum("kij,ij->ki", ap, ab) / np.einsum("ij,ij->i", ab, ab), 0.0, 1.0)
    proj = a[None, :, :] + t[..., None] * ab[None, :, :]
    k = np.argmin(np.linalg.norm(p[:, None, :] - proj, axis=2), axis=1)
    return proj[np.arange(len(p)), k]


def _resample_spline(xy: np.ndarray, closed: bool, smooth: float, spacing: float) -> np.ndarray:
    """Smoothing spline through xy, resampled at (nearly) equal arc length `spacing`."""
    tck, _ = splprep([xy[:, 0], xy[:, 1]], s=smooth, per=1 if closed else 0, k=3)
    u = np.linspace(0.0, 1.0, 200 * len(xy) + 1)
    px, py = splev(u, tck)
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(px), np.diff(py)))])
    n = max(int(round(arc[-1] / spacing)), 4)
    s_new = np.linspace(0.0, arc[-1], n + 1)
    if closed:
        s_new = s_new[:-1]  # the first point is not repeated
    qx, qy = splev(np.interp(s_new, arc, u), tck)
    return np.column_stack([qx, qy])


def _chord_s(xy: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])


def _to_start_frame(xy: np.ndarray, start: int) -> np.ndarray:
    """Shift and rotate so that point `start` is at the origin and the track leaves it along +x."""
    xy = np.roll(xy, -start, axis=0)
    h = math.atan2(xy[1, 1] - xy[0, 1], xy[1, 0] - xy[0, 0])
    c, s = math.cos(-h), math.sin(-h)
    d = xy - xy[0]
    return np.column_stack([c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1]])


# ---- FSG: cone map -> centre line -----------------------------------------------

def convert_fsg(src: Path) -> Track:
    """Centre line of the FSG track drive from its cone map.

    Midpoints between each left cone and the nearest point of the right boundary
    (cones joined in file order) give the raw centre line; a periodic smoothing
    spline (about 0.1 m RMS) resampled at 1 m gives the final one. Widths are
    the distances from each centre point to the left/right cone polylines. The
    start is the centre point nearest the car's starting pose (0, 0).
    """
    d = yaml.safe_load((src / "FSG.yaml").read_text())
    left = np.asarray(d["cones_left"], float)
    right = np.asarray(d["cones_right"], float)
    if np.allclose(left[0], left[-1]):
        left = left[:-1]
    if np.allclose(right[0], right[-1]):
        right = right[:-1]
    mid = 0.5 * (left + _nearest_on_polyline(left, right))
    c = _resample_spline(mid, closed=True, smooth=len(mid) * 0.1**2, spacing=SPACING)
    start = int(np.argmin(np.hypot(c[:, 0], c[:, 1])))
    c = np.roll(c, -start, axis=0)
    wl = _point_polyline_distance(c, left)
    wr = _point_polyline_distance(c, right)
    # Frame: origin at the start point, +x along the track (the cone map is already
    # nearly so: this is a shift of about 0.5 m and a rotation of a few degrees).
    c = _to_start_frame(c, 0)
    return Track(_chord_s(c), c[:, 0], c[:, 1], wl, wr)


# ---- Michigan: centre line, widths from the rules -----------------------------

def convert_michigan(src: Path) -> Track:
    """FSAE Michigan endurance centre line, resampled at 1 m. Kept OPEN: the source
    ends 35 m from its start and closing it would invent geometry."""
    a = np.loadtxt(src / "michigan_endurance_centerline.csv", delimiter=",", skiprows=1)
    xy = a[:, 1:3]
    # The source is already smooth (2 m spacing); the spline only interpolates (s tiny).
    c = _resample_spline(xy, closed=False, smooth=len(xy) * 0.01**2, spacing=SPACING)
    c = _to_start_frame(c, 0)
    w = np.full(len(c), MICHIGAN_HALF_WIDTH)
    return Track(_chord_s(c), c[:, 0], c[:, 1], w, w.copy())


# ---- the rules-compliant layout ---------------------------------------------------

# (kind, parameters): ("straight", length), ("arc", centre-line radius, turn angle deg,
# + = left), ("slalom", arc radius R, cone spacing d, number of cones n, first side
# +1/-1). A slalom is a chain of arcs of radius R: a half arc, n full arcs of angle
# theta = 2 asin(d / 2R) turning alternately, and a closing half arc; it ends on the
# line it started on with the same heading. The cones stand on the line offset by
# R (1 - cos(theta/2)) to the first side, d apart, each at the apex of a full arc,
# so the path passes each cone at that distance, alternately left and right.
LAYOUT: tuple[tuple, ...] = (
    ("straight", 70.0),
    ("arc", 20.0, 90.0),       # constant turn, 40 m diameter
    ("straight", 20.0),
    ("arc", 20.0, 90.0),
    ("slalom", 8.0, 10.0, 5, -1),  # 5 cones 10 m apart, passed at 1.76 m
    ("straight", 20.0),
    ("arc", 5.0, 180.0),       # hairpin, outside diameter 2 (5 + 1.5) = 13 m
    ("straight", 20.0),
    ("arc", 15.0, -90.0),      # constant turn, 30 m diameter
    ("straight", 10.0),
    ("arc", 15.0, -90.0),
    ("straight", 20.0),
    ("arc", 5.0, 180.0),
    ("straight", 10.0),
)
RULES = {"max_straight_m": 80.0, "turn_diameter_m": (30.0, 54.0), "hairpin_min_outside_diameter_m": 9.0,
         "slalom_spacing_m": (7.5, 12.0)}


def slalom_arcs(radius: float, spacing: float, n: int, side: int) -> list[tuple]:
    theta = math.degrees(2.0 * math.asin(spacing / (2.0 * radius)))
    arcs = [("arc", radius, side * theta / 2)]
    sign = -side
    for _ in range(n):
        arcs.append(("arc", radius, sign * theta))
        sign = -sign
    arcs.append(("arc", radius, sign * theta / 2))
    return arcs


def expand(layout: tuple[tuple, ...] = LAYOUT) -> list[tuple]:
    """The layout as straights and arcs only."""
    out: list[tuple] = []
    for seg in layout:
        out += slalom_arcs(*seg[1:]) if seg[0] == "slalom" else [seg]
    return out


def segment_lengths(layout: tuple[tuple, ...] = LAYOUT) -> list[float]:
    """Length of each entry of `layout` (a slalom counts as one)."""
    out = []
    for seg in layout:
        parts = slalom_arcs(*seg[1:]) if seg[0] == "slalom" else [seg]
        out.append(sum(p[1] if p[0] == "straight" else p[1] * math.radians(abs(p[2])) for p in parts))
    return out


def layout_eval(s: np.ndarray, layout: tuple[tuple, ...] = LAYOUT) -> tuple[np.ndarray, ...]:
    """Exact x, y, heading and curvature (+ = left) of the layout's centre line at arc length s."""
    s = np.asarray(s, float)
    parts = expand(layout)
    x, y, h, k = (np.zeros_like(s) for _ in range(4))
    px = py = ph = 0.0
    s0 = 0.0
    for seg in parts:
        if seg[0] == "straight":
            seg_len = seg[1]
        else:
            seg_len = seg[1] * math.radians(abs(seg[2]))
        m = (s >= s0) & (s <= s0 + seg_len)
        q = s[m] - s0
        if seg[0] == "straight":
            lx, ly, lh, lk = q, np.zeros_like(q), np.zeros_like(q), np.zeros_like(q)
            ex, ey, eh = seg_len, 0.0, 0.0
        else:
            r, sign = seg[1], math.copysign(1.0, seg[2])
            a = q / r
            lx, ly, lh, lk = r * np.sin(a), sign * r * (1.0 - np.cos(a)), sign * a, np.full_like(q, sign / r)
            ae = math.radians(abs(seg[2]))
            ex, ey, eh = r * math.sin(ae), sign * r * (1.0 - math.cos(ae)), sign * ae
        c, sn = math.cos(ph), math.sin(ph)
        x[m] = px + c * lx - sn * ly
        y[m] = py + sn * lx + c * ly
        h[m] = ph + lh
        k[m] = lk
        px, py, ph = px + c * ex - sn * ey, py + sn * ex + c * ey, ph + eh
        s0 += seg_len
    return x, y, h, k


def convert_layout() -> Track:
    total = sum(segment_lengths())
    n = int(round(total / SPACING))
    s = np.linspace(0.0, total, n + 1)[:-1]
    x, y, _, _ = layout_eval(s)
    w = np.full(n, LAYOUT_HALF_WIDTH)
    return Track(s, x, y, w, w.copy())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--src", type=Path, default=DEFAULT_SRC, help="folder with FSG.yaml and the Michigan CSV")
    ap.add_argument("--out", type=Path, default=OUT_DIR)
    ap.add_argument("--resources", type=Path, default=RESOURCES, help="Driver FMU resources folder")
    a = ap.parse_args(argv)
    tracks = {"fsg.csv": convert_fsg(a.src), "michigan.csv": convert_michigan(a.src),
              "rules_layout.csv": convert_layout()}
    a.out.mkdir(parents=True, exist_ok=True)
    for name, t in tracks.items():
        write_track_csv(a.out / name, t)
        n, length = len(t.s), t.s[-1] + math.hypot(t.x[-1] - t.x[0], t.y[-1] - t.y[0])
        print(f"{name}: {n} points, centre line {t.s[-1]:.1f} m (+ {length - t.s[-1]:.1f} m back to start), "
              f"width {np.min(t.w_left + t.w_right):.2f}..{np.max(t.w_left + t.w_right):.2f} m")
    a.resources.mkdir(parents=True, exist_ok=True)
    # The MIT notice of the fssim data must travel with the FSG track inside the FMU.
    for name in [*tracks, "PROVENANCE.md"]:
        (a.resources / name).write_bytes((OUT_DIR / name if name == "PROVENANCE.md" else a.out / name).read_bytes())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
