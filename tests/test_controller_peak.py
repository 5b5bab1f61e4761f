"""The online peak search (tgt_peak) finds the peak of a mu-slip curve it is not told.

The plant is the quarter car of test_controller_algorithms (written there independently of
the project's plant FMU) on Burckhardt roads, whose curves the controller does not know.
The yardstick is analytic: the search holds the elasticity d ln mu / d ln s at pk_e_ref, so
on mu(s) = c1 (1 - exp(-c2 s)) - c3 s the slip it should settle at solves
s (c1 c2 exp(-c2 s) - c3) = pk_e_ref mu(s), found here with scipy's brentq; the peak itself
is at ln(c1 c2 / c3) / c2.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq
from test_controller_algorithms import DRY, WET, G, mu_burckhardt, simulate_wheel
from test_controller_lib import Core

SNOW = (0.1946, 94.129, 0.0646)  # Burckhardt snow (Kiencke & Nielsen)
ROADS = {"dry": DRY, "wet": WET, "snow": SNOW}


def settle_slip(road: tuple[float, float, float], e_ref: float) -> float:
    """Slip where the curve's elasticity equals e_ref (just below the peak for e_ref > 0)."""
    c1, c2, c3 = road
    s_peak = math.log(c1 * c2 / c3) / c2

    def elasticity_error(s: float) -> float:
        return s * (c1 * c2 * math.exp(-c2 * s) - c3) / mu_burckhardt(s, road) - e_ref

    return brentq(elasticity_error, 1e-4, s_peak)


@pytest.mark.parametrize("road", ["dry", "wet", "snow"])
@pytest.mark.parametrize("algorithm", [1, 2, 4])
@pytest.mark.parametrize("kb_scale", [1.0, 1.2])
def test_peak_search_finds_the_curves_peak(road: str, algorithm: int, kb_scale: float) -> None:
    """From slip_target 0.12 the search moves to the slip the curve's own shape asks for
    (just below the peak: dry 0.128 of 0.170, wet 0.095 of 0.131, snow 0.037 of 0.060) within
    10 %, and the stop is within 5 % of one at the curve's peak friction all the way.
    kb_scale 1.2: the caliper brakes 20 % harder than the controller's brake gain assumes
    (worn-in pads). The force's scale cancels in the elasticity, but the wheel-inertia term
    no longer does: the search settles within 10 % of that slip or above it (on snow, where
    the tyre force is small beside both, up to 0.05 for 0.037), and never beyond the peak."""
    coeffs = ROADS[road]
    core = Core(algorithm=algorithm, tgt_peak=1, est_anchor=0)
    s_expect = settle_slip(coeffs, core.get("pk_e_ref"))
    run = simulate_wheel(core, road=coeffs, kb=5.3e-5 * kb_scale, t_end=12.0)
    on = run.active > 0
    # where the search sets the target: after a second, and above the speed at which the low-speed
    # floor pk_dv / v would reach the expected slip (with 20 % margin)
    v_floor = max(4.0, 1.2 * core.get("pk_dv") / s_expect)
    late = on & (run.t > run.t[np.flatnonzero(on)[0]] + 1.0) & (run.v > v_floor)
    mean = float(np.mean(run.slip[late]))
    c1, c2, c3 = coeffs
    s_peak = math.log(c1 * c2 / c3) / c2
    d_ideal = (run.v[0] ** 2 - 1.0) / (2 * mu_burckhardt(s_peak, coeffs) * G)
    print(f"{road} alg {algorithm} kb x{kb_scale}: mean slip {mean:.4f} (expected {s_expect:.4f}, peak {s_peak:.4f}), "
          f"distance {run.distance:.2f} m, at the peak {d_ideal:.2f} m")
    if kb_scale == 1.0:
        assert mean == pytest.approx(s_expect, rel=0.10)
    else:
        assert 0.9 * s_expect < mean < s_peak
    assert d_ideal < run.distance < 1.05 * d_ideal


def test_fixed_target_stays_available() -> None:
    """tgt_peak off: the wheel holds slip_target on snow, far beyond the snow curve's peak."""
    core = Core(algorithm=1, tgt_peak=0, est_anchor=0)
    run = simulate_wheel(core, road=SNOW, t_end=12.0)
    on = run.active > 0
    late = on & (run.t > run.t[np.flatnonzero(on)[0]] + 1.0) & (run.v > 4.0)
    assert float(np.mean(run.slip[late])) == pytest.approx(core.get("slip_target"), abs=0.01)
