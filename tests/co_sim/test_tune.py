"""Gain tuning: cost as documented, never worse than the start, output includable by scenarios."""

import tomllib

import pytest

from co_sim.master import run
from co_sim.scenario import ScenarioError, load_scenario
from co_sim.system import default_system_path
from co_sim.tune import load_tune, tune

SSP = default_system_path()


def test_tune_writes_an_includable_parameter_file(tmp_path):
    (tmp_path / "dry50.toml").write_text(f'system = "{SSP}"\nv0_kmh = 50.0\n[road]\ntire_model = "mf"\n'
                                         '[stop]\nt_max = 3.0\n')
    (tmp_path / "tune.toml").write_text('[sweep]\nscenarios = ["dry50.toml"]\n[tune]\n'
                                        'parameters = { "abs.fz_ke" = [2.0, 40.0] }\n'
                                        'weights = { distance = 1.0, slip = 20.0, lock = 50.0 }\n'
                                        'max_evaluations = 4\noutput = "gains.toml"\n')
    res = tune(tmp_path / "tune.toml", verbose=False)
    assert res["cost_after"] <= res["cost_before"]
    # the documented cost, from the KPIs of a plain run with the defaults
    k = run(load_scenario(tmp_path / "dry50.toml")).kpis
    assert res["cost_before"] == pytest.approx(k["stopping_distance_m"] + 20 * k["slip_rms_error"]
                                               + 50 * k["wheel_lock_time_s"], rel=1e-12)
    with open(tmp_path / "gains.toml", "rb") as f:
        gains = tomllib.load(f)["parameters"]
    assert set(gains) <= {"abs.fz_ke"}
    (tmp_path / "uses.toml").write_text(f'system = "{SSP}"\nv0_kmh = 50.0\ninclude = ["gains.toml"]\n'
                                        '[road]\ntire_model = "mf"\n[stop]\nt_max = 3.0\n')
    scn = load_scenario(tmp_path / "uses.toml")
    if gains:
        assert scn.parameters["abs"]["fz_ke"] == gains["abs.fz_ke"]
        assert 2.0 <= gains["abs.fz_ke"] <= 40.0
        k2 = run(scn).kpis
        assert res["cost_after"] == pytest.approx(k2["stopping_distance_m"] + 20 * k2["slip_rms_error"]
                                                  + 50 * k2["wheel_lock_time_s"], rel=1e-12)


def test_bad_tune_file(tmp_path):
    (tmp_path / "a.toml").write_text(f'system = "{SSP}"\n')
    (tmp_path / "t.toml").write_text('[sweep]\nscenarios = ["a.toml"]\n[tune]\nparameters = {"abs.fz_ke" = [5, 1]}\n')
    with pytest.raises(ScenarioError, match="lo < hi"):
        load_tune(tmp_path / "t.toml")
    (tmp_path / "t.toml").write_text('[sweep]\nscenarios = ["a.toml"]\n[tune]\nparams = {}\n')
    with pytest.raises(ScenarioError, match="'tune.params': unknown key; allowed: parameters, weights"):
        load_tune(tmp_path / "t.toml")
