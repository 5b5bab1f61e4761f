"""Every scenario of the off-straight-line matrix (scenarios/stability) loads and validates; no simulation."""

from pathlib import Path

import pytest

from co_sim.scenario import load_scenario
from co_sim.sweep import load_sweep
from co_sim.system import default_system_path, load_system

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def system():
    return load_system(default_system_path())


STABILITY = sorted((ROOT / "scenarios" / "stability").glob("*.toml"))


@pytest.mark.parametrize("path", [p for p in STABILITY if p.name != "matrix.toml"],
                         ids=[p.stem for p in STABILITY if p.name != "matrix.toml"])
def test_stability_scenarios_are_valid(path, system):
    scn = load_scenario(path, system=system)
    assert scn.t_max > 0 and scn.lap is None
    assert scn.driver.pressure > 0 and 0 < scn.v0 <= 100 / 3.6 + 1e-9


def test_stability_matrix_lists_every_stability_scenario(system):
    _, cases = load_sweep(ROOT / "scenarios" / "stability" / "matrix.toml")
    listed = {Path(c.scenario).name for c in cases}
    assert listed == {p.name for p in STABILITY if p.name != "matrix.toml"}
    for c in cases:
        load_scenario(c.scenario, overrides=c.overrides, system=system)
