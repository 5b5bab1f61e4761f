"""The Driver's target-speed profile never asks for more than the g-g limit allows.

The profile comes from the Driver's own C code (tests/c/driver_profile.c prints it);
the limits are recomputed here from the track geometry (the exact curvature of the
rules layout, a numpy curvature for the converted tracks) and the car figures."""

from __future__ import annotations

import math
import subprocess
from pathlib import Path

import numpy as np
import pytest

from fmi_helpers import LoggedSlave
from fmu_build import compile_c
from scenarios.tracks import convert

ROOT = Path(__file__).resolve().parents[2]
DRV = ROOT / "src" / "driver_c"
TRACKS = ROOT / "scenarios" / "tracks"
G = 9.80665

# The Driver FMU's defaults (modelDescription start values; k_b = aggressiveness, the
# braking semi-axis of the g-g ellipse over mu), a friction circle (k_b = 1) and a
# wet/low-grip set with a very aggressive driver.
DRY = dict(mu=1.3, mass=280.0, ClA=3.2, CdA=1.3, rho=1.2, wf=0.47, T_max=300.0, P_max=80e3, r=0.229,
           a_brake=120e5 * 2 * (5.3e-5 + 3.2e-5) / (0.229 * 280.0), v_max=33.0, k_b=1.25)
CIRCLE = dict(DRY, k_b=1.0)
WET = dict(DRY, mu=0.75, ClA=1.0, T_max=150.0, k_b=1.6)


@pytest.fixture(scope="module")
def harness(tmp_path_factory) -> Path:
    exe = tmp_path_factory.mktemp("profile") / "driver_profile"
    compile_c([ROOT / "tests" / "c" / "driver_profile.c", DRV / "track.c", DRV / "speed_profile.c"], exe,
              include=[DRV])
    return exe


def run_profile(exe: Path, track: Path, p: dict, v_start: float = 10.0, track_type: int = 0) -> tuple[bool, np.ndarray]:
    args = [str(exe), str(track), str(track_type)] + [repr(p[k]) for k in
                                                      ("mu", "mass", "ClA", "CdA", "rho", "wf", "T_max", "P_max", "r",
                                                       "a_brake", "v_max")] + [repr(v_start), repr(p["k_b"])]
    out = subprocess.run(args, check=True, capture_output=True, text=True).stdout.splitlines()
    n, closed, _ = out[0].split()
    rows = np.array([[float(x) for x in ln.split()] for ln in out[1:]])
    assert len(rows) == int(n)
    return closed == "1", rows  # columns: s x y kappa k_eff v apex


def menger(x: np.ndarray, y: np.ndarray, closed: bool) -> np.ndarray:
    """Curvature of the circle through each point and its neighbours (ends copy their neighbour)."""
    xp, yp, xn, yn = np.roll(x, 1), np.roll(y, 1), np.roll(x, -1), np.roll(y, -1)
    a = np.hypot(x - xp, y - yp)
    b = np.hypot(xn - x, yn - y)
    c = np.hypot(xn - xp, yn - yp)
    k = 2 * ((x - xp) * (yn - y) - (y - yp) * (xn - x)) / (a * b * c)
    if not closed:
        k[0], k[-1] = k[1], k[-2]
    return k


def check_gg(v: np.ndarray, x: np.ndarray, y: np.ndarray, kappa: np.ndarray, closed: bool, p: dict,
             k_used: np.ndarray, eps: float = 1e-7, circle_only: bool = False) -> float:
    """Asserts every limit at both ends of every step for curvature `kappa` (only the lateral
    limit and the friction circle with `circle_only`); returns the share of steps where a
    limit is active for the curvature the Driver used (`k_used`)."""
    m = p["mass"]

    def a_tot(u: np.ndarray) -> np.ndarray:
        return p["mu"] * (G + p["rho"] * p["ClA"] * u / (2 * m))

    def drag(u: np.ndarray) -> np.ndarray:
        return p["rho"] * p["CdA"] * u / (2 * m)

    u = v * v
    nxt = np.roll(np.arange(len(v)), -1) if closed else np.arange(1, len(v))
    cur = np.arange(len(nxt))
    ds = np.hypot(x[nxt] - x[cur], y[nxt] - y[cur])
    ax = (u[nxt] - u[cur]) / (2 * ds)
    tight = np.zeros(len(cur), bool)
    for j in (cur, nxt):
        ay = u[j] * np.abs(kappa[j])
        at = a_tot(u[j])
        assert (ay <= at * (1 + eps)).all(), "lateral demand above the friction circle"
        t = ax + drag(u[j])  # longitudinal acceleration the tyres must give
        # the g-g limit itself: the friction circle, stretched by k_b in braking
        tx = np.where(t < 0, t / p["k_b"], t)
        assert (tx * tx + ay * ay <= at * at * (1 + eps) + eps).all(), "outside the g-g limit"
        rem = np.sqrt(np.maximum(at * at - ay * ay, 0.0))
        f_hw = np.minimum(2 * p["T_max"] / p["r"], p["P_max"] / np.maximum(v[j], 1e-9)) / m
        drive = np.minimum((1 - p["wf"]) * rem, f_hw)
        brake = np.minimum(p["k_b"] * rem, p["a_brake"])
        if not circle_only:
            assert (t <= drive + eps).all(), "more drive than traction/torque/power allow"
            assert (-t <= brake + eps).all(), "more braking than grip/brakes allow"
        ay_u = u[j] * k_used[j]
        rem_u = np.sqrt(np.maximum(at * at - ay_u * ay_u, 0.0))
        drive_u, brake_u = np.minimum((1 - p["wf"]) * rem_u, f_hw), np.minimum(p["k_b"] * rem_u, p["a_brake"])
        tight |= (ay_u >= 0.99 * at) | ((t > 0) & (t >= 0.99 * drive_u)) | ((t < 0) & (-t >= 0.99 * brake_u))
        tight |= v[j] >= 0.99 * p["v_max"]
    return float(tight.mean())


@pytest.mark.parametrize("params", [DRY, CIRCLE, WET], ids=["dry", "circle", "wet"])
def test_rules_layout_profile_within_gg_limit_of_exact_curvature(harness, params):
    closed, r = run_profile(harness, TRACKS / "rules_layout.csv", params)
    assert closed
    s, x, y, v = r[:, 0], r[:, 1], r[:, 2], r[:, 5]
    # exact curvature at each point; at a point within 0.5 m of a joint take the larger
    # of both sides (the sampled polyline cannot say which side the point belongs to)
    k_exact = np.maximum.reduce([np.abs(convert.layout_eval(s + d)[3]) for d in (-0.5, 0.0, 0.5)])
    # the CSV's 1e-6 m rounding moves the curvature of 1 m chords by up to ~4e-6 1/m
    share = check_gg(v, x, y, k_exact, closed, params, r[:, 4], eps=2e-4, circle_only=True)
    # and strictly against the curvature of the points the Driver was given
    check_gg(v, x, y, menger(x, y, closed), closed, params, r[:, 4])
    assert share > 0.95  # the profile is at a limit almost everywhere: not just slow
    # in the 5 m hairpins the profile is at the lateral limit: v^2/R = mu (g + c v^2)
    c = params["mu"] * params["rho"] * params["ClA"] / (2 * params["mass"])
    v_hairpin = math.sqrt(params["mu"] * G / (1 / 5.0 - c))
    lengths = convert.segment_lengths()
    s_h = sum(lengths[:6]) + lengths[6] / 2  # middle of the first hairpin
    i = int(np.argmin(np.abs(s - s_h)))
    assert v[i] == pytest.approx(v_hairpin, rel=0.02)
    assert v.min() == pytest.approx(v_hairpin, rel=0.03)


@pytest.mark.parametrize("name", ["fsg.csv", "michigan.csv"])
@pytest.mark.parametrize("params", [DRY, CIRCLE], ids=["dry", "circle"])
def test_converted_tracks_profile_within_gg_limit(harness, name, params):
    closed, r = run_profile(harness, TRACKS / name, params, v_start=12.0)
    assert closed == (name == "fsg.csv")
    x, y, v = r[:, 1], r[:, 2], r[:, 5]
    k = menger(x, y, closed)
    assert np.allclose(k, r[:, 3], atol=1e-9)  # the C curvature is the circle through neighbours
    share = check_gg(v, x, y, k, closed, params, r[:, 4])
    assert share > 0.95
    if not closed:
        assert v[0] == pytest.approx(12.0)  # an open track starts at the given speed


def apex_reference(v: np.ndarray, closed: bool) -> np.ndarray:
    """Per segment i (points i -> i+1): the speed at the end of the non-increasing run of the profile that
    starts at point i+1, walked point by point (open tracks stop at the last point)."""
    n, out = len(v), np.empty(len(v))
    for i in range(n):
        j = (i + 1) % n if closed else min(i + 1, n - 1)
        for _ in range(n):
            nx = j + 1
            if nx == n:
                if not closed:
                    break
                nx = 0
            if v[nx] > v[j]:
                break
            j = nx
        out[i] = v[j]
    return out


@pytest.mark.parametrize("name", ["fsg.csv", "michigan.csv"])
def test_apex_ahead_of_every_segment(harness, name):
    """sp_apex (the speed the driver brakes to on a braking branch) against a walk over the printed profile;
    on every braking branch it is a local minimum of the profile and below the branch's speeds."""
    closed, r = run_profile(harness, TRACKS / name, DRY, v_start=12.0)
    v, apex = r[:, 5], r[:, 6]
    np.testing.assert_array_equal(apex, apex_reference(v, closed))
    nxt = np.roll(v, -1)
    braking = (nxt < v)[: len(v) - (0 if closed else 1)]
    assert braking.sum() > 20
    idx = np.flatnonzero(braking)
    assert np.all(apex[idx] <= nxt[idx]) and np.all(apex[idx] >= v.min())
    assert len(np.unique(apex[idx])) >= 5  # several corners, each with its own apex


def test_profile_of_the_fmu_is_the_same(harness, tmp_path):
    fmu = ROOT / "fmus" / "Driver.fmu"
    if not fmu.is_file():
        pytest.skip("fmus/Driver.fmu not built")
    _, r = run_profile(harness, TRACKS / "rules_layout.csv", DRY)
    d = LoggedSlave(fmu)
    try:
        d.set(track_file="rules_layout.csv")
        d.initialize()
        vmin, vmax, length = d.real("v_profile_min", "v_profile_max", "track_length")
    finally:
        d.free()
    assert vmin == pytest.approx(r[:, 5].min(), rel=1e-12)
    assert vmax == pytest.approx(r[:, 5].max(), rel=1e-12)
    total = sum(convert.segment_lengths())
    assert length == pytest.approx(total, rel=2e-3)  # chords are a little shorter than arcs
