"""The converted tracks in scenarios/tracks/: geometry against the source data,
the rules compliance of the defined layout, and reproducibility of convert.py."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from scenarios.tracks import convert

ROOT = Path(__file__).resolve().parents[2]
TRACKS = ROOT / "scenarios" / "tracks"
RES = ROOT / "src" / "driver_c" / "resources"
SRC = convert.DEFAULT_SRC


def load(name: str) -> np.ndarray:
    lines = (TRACKS / name).read_text().splitlines()
    assert lines[0] == "s_m,x_m,y_m,w_left_m,w_right_m"
    return np.loadtxt(TRACKS / name, delimiter=",", skiprows=1)


def signed_offset(px: np.ndarray, py: np.ndarray, cx: np.ndarray, cy: np.ndarray, closed: bool) -> np.ndarray:
    """Signed distance (+ left) of points from the polyline (cx, cy), brute force."""
    ax, ay = cx, cy
    bx, by = (np.roll(cx, -1), np.roll(cy, -1)) if closed else (cx[1:], cy[1:])
    if not closed:
        ax, ay = cx[:-1], cy[:-1]
    ex, ey = bx - ax, by - ay
    u = np.clip(((px[:, None] - ax) * ex + (py[:, None] - ay) * ey) / (ex * ex + ey * ey), 0, 1)
    qx, qy = ax + u * ex, ay + u * ey
    d = np.hypot(px[:, None] - qx, py[:, None] - qy)
    k = np.argmin(d, axis=1)
    i = np.arange(len(px))
    side = np.sign(ex[k] * (py - ay[k]) - ey[k] * (px - ax[k]))
    return side * d[i, k]


def test_all_tracks_start_at_origin_along_x_and_are_resampled_at_1m():
    for name in ("fsg.csv", "michigan.csv", "rules_layout.csv"):
        a = load(name)
        assert np.hypot(a[0, 1], a[0, 2]) < 1e-6, name
        assert abs(math.atan2(a[1, 2] - a[0, 2], a[1, 1] - a[0, 1])) < 1e-3, name
        ds = np.hypot(np.diff(a[:, 1]), np.diff(a[:, 2]))
        assert 0.98 < ds.min() and ds.max() < 1.02, name
        assert np.allclose(np.diff(a[:, 0]), ds, atol=3e-3), name  # chord vs arc in a 5 m hairpin
        assert (a[:, 3] > 0).all() and (a[:, 4] > 0).all()
        # shipped copy in the Driver FMU's resources is the same file
        assert (RES / name).read_bytes() == (TRACKS / name).read_bytes()


@pytest.mark.skipif(not (SRC / "FSG.yaml").is_file(), reason="source data folder not available")
def test_fsg_centre_line_lies_between_the_cones():
    a = load("fsg.csv")
    d = yaml.safe_load((SRC / "FSG.yaml").read_text())
    left = np.asarray(d["cones_left"])[:-1]
    right = np.asarray(d["cones_right"])[:-1]
    # the CSV is in a frame shifted/rotated from the cone map: undo with a rigid fit of the
    # start (the cone-map centre point nearest the car's start pose (0, 0))
    length = a[-1, 0] + math.hypot(a[-1, 1] - a[0, 1], a[-1, 2] - a[0, 2])
    assert abs(length - 309.0) < 0.03 * 309.0  # README: "about 309 m"
    # Fit the rigid transform cone-map -> CSV by least squares (Kabsch) on the cone midpoints.
    mid_l = 0.5 * (left + right[np.argmin(np.linalg.norm(left[:, None] - right[None], axis=2), axis=1)])
    cx, cy = a[:, 1], a[:, 2]

    def residual(theta: float, tx: float, ty: float) -> np.ndarray:
        c, s = math.cos(theta), math.sin(theta)
        p = mid_l @ np.array([[c, s], [-s, c]]) + [tx, ty]
        return signed_offset(p[:, 0], p[:, 1], cx, cy, True)

    from scipy.optimize import least_squares

    fit = least_squares(lambda q: residual(*q), [0.0, 0.0, 0.5])
    theta, tx, ty = fit.x
    assert abs(theta) < 0.1 and math.hypot(tx, ty) < 1.5  # a small shift and rotation, as documented
    c, s = math.cos(theta), math.sin(theta)
    lft = left @ np.array([[c, s], [-s, c]]) + [tx, ty]
    rgt = right @ np.array([[c, s], [-s, c]]) + [tx, ty]
    off_l = signed_offset(lft[:, 0], lft[:, 1], cx, cy, True)
    off_r = signed_offset(rgt[:, 0], rgt[:, 1], cx, cy, True)
    # every left cone left of the centre line, every right cone right of it, 1.2..3.5 m away
    assert (off_l > 1.2).all() and (off_l < 3.5).all(), (off_l.min(), off_l.max())
    assert (off_r < -1.2).all() and (off_r > -3.5).all(), (off_r.min(), off_r.max())
    # the widths in the CSV are at least the perpendicular cone distances minus the cone spacing sag
    assert np.median(a[:, 3] + a[:, 4]) == pytest.approx(np.median(off_l) - np.median(off_r), rel=0.15)


@pytest.mark.skipif(not (SRC / "michigan_endurance_centerline.csv").is_file(), reason="source data not available")
def test_michigan_is_the_source_centre_line_kept_open_with_rules_widths():
    a = load("michigan.csv")
    src = np.loadtxt(SRC / "michigan_endurance_centerline.csv", delimiter=",", skiprows=1)
    # open: the ends are about 35 m apart, as in the source
    gap = math.hypot(a[-1, 1] - a[0, 1], a[-1, 2] - a[0, 2])
    assert 30 < gap < 40
    assert a[-1, 0] == pytest.approx(src[-1, 0], rel=0.01)
    assert (a[:, 3] + a[:, 4] >= 3.0).all()
    # same shape: a rigid fit of the source points onto the converted polyline leaves
    # only the spline's interpolation error
    from scipy.optimize import least_squares

    def residual(q: np.ndarray) -> np.ndarray:
        c, s = math.cos(q[0]), math.sin(q[0])
        px = c * src[:, 1] - s * src[:, 2] + q[1]
        py = s * src[:, 1] + c * src[:, 2] + q[2]
        return signed_offset(px, py, a[:, 1], a[:, 2], False)

    h = math.atan2(src[1, 2] - src[0, 2], src[1, 1] - src[0, 1])
    fit = least_squares(residual, [-h, 0.0, 0.0])
    off = residual(fit.x)
    assert abs(fit.x[1]) < 0.2 and abs(fit.x[2]) < 0.2  # the start stays at the origin
    assert np.abs(off).max() < 0.05
    # the source's own curvature column against the converted geometry: same minimum radius
    kappa_src = np.abs(src[:, 3]).max()
    x, y = a[:, 1], a[:, 2]
    d1 = np.hypot(x[1:-1] - x[:-2], y[1:-1] - y[:-2])
    d2 = np.hypot(x[2:] - x[1:-1], y[2:] - y[1:-1])
    d3 = np.hypot(x[2:] - x[:-2], y[2:] - y[:-2])
    cr = (x[1:-1] - x[:-2]) * (y[2:] - y[1:-1]) - (y[1:-1] - y[:-2]) * (x[2:] - x[1:-1])
    assert np.abs(2 * cr / (d1 * d2 * d3)).max() == pytest.approx(kappa_src, rel=0.1)


def test_rules_layout_obeys_the_rules_and_closes_exactly():
    lengths = convert.segment_lengths()
    for seg in convert.LAYOUT:
        if seg[0] == "straight":
            assert seg[1] <= convert.RULES["max_straight_m"]
        elif seg[0] == "arc" and abs(seg[2]) >= 180:  # hairpin
            outside = 2 * (seg[1] + convert.LAYOUT_HALF_WIDTH)
            assert outside >= convert.RULES["hairpin_min_outside_diameter_m"]
        elif seg[0] == "arc":
            lo, hi = convert.RULES["turn_diameter_m"]
            assert lo <= 2 * seg[1] <= hi
        else:
            lo, hi = convert.RULES["slalom_spacing_m"]
            assert lo <= seg[2] <= hi
    total = sum(lengths)
    # closed: the end pose is the start pose after one full turn (hand-summed: 90+90+180-90-90+180)
    x, y, h, _ = convert.layout_eval(np.array([total - 1e-9]))
    assert abs(x[0]) < 1e-6 and abs(y[0]) < 1e-6
    assert h[0] == pytest.approx(2 * math.pi, abs=1e-6)
    # hand-computed length: straights 170 m; arcs 2 (20 pi/2) + 2 (15 pi/2) + 2 (5 pi); slalom of
    # radius 8 m: half + 5 full + half arcs of theta = 2 asin(10 / 16), i.e. 6 theta R
    arcs = 2 * 20 * math.pi / 2 + 2 * 15 * math.pi / 2 + 2 * 5 * math.pi
    slalom = 6 * 2 * math.asin(10 / 16) * 8
    assert total == pytest.approx(170 + arcs + slalom, abs=1e-9)
    # the CSV points lie on the exact geometry
    a = load("rules_layout.csv")
    ex, ey, _, _ = convert.layout_eval(a[:, 0])
    assert np.hypot(a[:, 1] - ex, a[:, 2] - ey).max() < 1e-5
    # no part of the track comes near another part (edges at least 2 m apart)
    p = np.column_stack([a[:, 1], a[:, 2]])
    d = np.linalg.norm(p[:, None] - p[None], axis=2)
    i, j = np.meshgrid(np.arange(len(p)), np.arange(len(p)), indexing="ij")
    sep = np.minimum(np.abs(i - j), len(p) - np.abs(i - j))
    far = sep > 40  # more than 40 m apart along the track
    assert d[far].min() > 2 * convert.LAYOUT_HALF_WIDTH + 2.0


def test_slalom_cones_are_passed_alternately_at_the_same_distance():
    lengths = convert.segment_lengths()
    s0 = sum(lengths[:4])
    _, radius, spacing, n_cones, side = convert.LAYOUT[4]
    s = np.linspace(s0, s0 + lengths[4], 40001)
    x, y, _, _ = convert.layout_eval(s)
    x_in, y_in, h_in, _ = convert.layout_eval(np.array([s0 + 1e-9]))
    x_out, y_out, h_out, _ = convert.layout_eval(np.array([s0 + lengths[4] - 1e-9]))
    assert h_in[0] == pytest.approx(math.pi) and h_out[0] == pytest.approx(math.pi)  # along -x, in and out
    assert y_out[0] == pytest.approx(y_in[0], abs=1e-9)  # back on the entry line
    assert x_in[0] - x_out[0] == pytest.approx(spacing * (n_cones + 1), abs=1e-6)
    half = math.asin(spacing / (2 * radius))
    gap = radius * (1 - math.cos(half))
    # cone line: offset `gap` to the first side (side -1 = right of heading 180 deg = +y)
    cone_y = y_in[0] + (-side) * gap
    sides = []
    for j in range(n_cones):
        cx = x_in[0] - spacing * (j + 1)
        i = int(np.argmin(np.hypot(x - cx, y - cone_y)))
        assert np.hypot(x[i] - cx, y[i] - cone_y) == pytest.approx(gap, rel=1e-4)
        sides.append(np.sign(y[i] - cone_y))
    assert all(a == -b for a, b in zip(sides, sides[1:], strict=False))


@pytest.mark.skipif(not (SRC / "FSG.yaml").is_file(), reason="source data folder not available")
def test_convert_reproduces_the_shipped_files(tmp_path):
    convert.main(["--src", str(SRC), "--out", str(tmp_path / "out"), "--resources", str(tmp_path / "res")])
    for name in ("fsg.csv", "michigan.csv", "rules_layout.csv"):
        assert (tmp_path / "out" / name).read_bytes() == (TRACKS / name).read_bytes()
        assert (tmp_path / "res" / name).read_bytes() == (TRACKS / name).read_bytes()
    prov = (TRACKS / "PROVENANCE.md").read_text()
    assert "MIT License" in prov and "Akademischer Motorsportverein" in prov and "NUS_LTS" in prov
    assert (RES / "PROVENANCE.md").read_text() == prov
