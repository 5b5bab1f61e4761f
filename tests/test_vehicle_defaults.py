"""The plant's default vehicle parameters against their documented source
(data/PROVENANCE-vehicle.md): every vehicle and brake-gain parameter has a row,
each default equals the FMU's start value and lies in the range its source
allows, and the derived defaults reproduce their targets (brake gains
5.3 / 3.2 N m/bar, corner ride frequency about 3.5 Hz, damping ratio about
0.6), recomputed here by hand."""

from __future__ import annotations

import math
import re

import pytest
from fmpy import read_model_description

from fmu_build import ROOT

DOC = ROOT / "data" / "PROVENANCE-vehicle.md"
PLANT = ROOT / "fmus" / "VehiclePlant.fmu"
# numerical regularisation in the vehicle section: solver settings, not figures of a car
NUMERICS = {"kappa_half", "alpha_half", "v_low", "v_slip_damp", "v_damp"}
BRAKE_GAIN = {"A_piston_f", "A_piston_r", "mu_pad_f", "mu_pad_r", "r_eff_f", "r_eff_r"}
ROW = re.compile(r"^\| (\w+) \| ([-+0-9.e]+) \| ([^|]+) \| ([-+0-9.e]+) \.\. ([-+0-9.e]+) \| (\w+)")


def documented() -> dict[str, tuple[float, float, float, str]]:
    rows = {}
    for line in DOC.read_text().splitlines():
        m = ROW.match(line)
        if m:
            assert m[1] not in rows, f"{m[1]} twice in {DOC.name}"
            rows[m[1]] = (float(m[2]), float(m[4]), float(m[5]), m[6])
    return rows


def vehicle_section() -> set[str]:
    """Parameter names of the plant's vehicle parameter list (veh_params.h, the rows of model.c's vehicle section)."""
    text = (ROOT / "src" / "plant_c" / "veh_params.h").read_text()
    return set(re.findall(r'XR\("(\w+)"', text))


@pytest.fixture(scope="module")
def start() -> dict[str, float]:
    md = read_model_description(str(PLANT))
    return {v.name: float(v.start) for v in md.modelVariables if v.causality == "parameter" and v.type == "Real"}


def test_every_vehicle_parameter_is_documented() -> None:
    rows = documented()
    expected = (vehicle_section() - NUMERICS) | BRAKE_GAIN
    assert len(expected) > 30
    assert sorted(expected - set(rows)) == [], f"undocumented defaults; add them to {DOC.name}"
    assert sorted(set(rows) - expected) == []
    assert {r[3] for r in rows.values()} <= {"FS", "tyre", "derived", "assumed", "physics"}


def test_defaults_equal_the_fmu_and_lie_in_their_source_range(start: dict[str, float]) -> None:
    for name, (value, lo, hi, source) in documented().items():
        assert start[name] == value, f"{name}: FMU start {start[name]} but {DOC.name} documents {value}"
        assert lo <= value <= hi, f"{name} = {value} outside its {source} range {lo}..{hi}"


def test_derived_defaults_reproduce_their_targets(start: dict[str, float]) -> None:
    p = start
    # brake torque per caliper pressure: p * A_piston * 2 pads * mu_pad * r_eff, in N m/bar
    gain_f = p["A_piston_f"] * 2 * p["mu_pad_f"] * p["r_eff_f"] * 1e5
    gain_r = p["A_piston_r"] * 2 * p["mu_pad_r"] * p["r_eff_r"] * 1e5
    assert gain_f == pytest.approx(5.3, rel=0.01) and gain_r == pytest.approx(3.2, rel=0.01)
    # corner sprung masses: the axle's static load less its two unsprung masses, shared by two corners
    ms_f = (p["weight_front"] * p["m"] - 2 * p["m_u_f"]) / 2
    ms_r = ((1 - p["weight_front"]) * p["m"] - 2 * p["m_u_r"]) / 2
    for k, c, ms in ((p["k_spring_f"], p["c_damper_f"], ms_f), (p["k_spring_r"], p["c_damper_r"], ms_r)):
        f = math.sqrt(k / ms) / (2 * math.pi)
        zeta = c / (2 * math.sqrt(k * ms))
        assert 3.3 <= f <= 3.7, f"ride frequency {f:.2f} Hz"
        assert 0.55 <= zeta <= 0.65, f"damping ratio {zeta:.2f}"
