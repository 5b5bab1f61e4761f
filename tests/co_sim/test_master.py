"""Master mechanics: sensor imperfections, ECU delay, stop, parameters, FMU errors and instance lifetime."""

from pathlib import Path

import numpy as np
import pytest

from co_sim import master
from co_sim.master import SimulationError, run
from co_sim.scenario import load_scenario
from co_sim.signals import WHEELS
from co_sim.system import default_system_path, load_system

ROOT = Path(__file__).resolve().parents[2]
SSP = default_system_path()
BASE = f'system = "{SSP}"\nv0_kmh = {{v0}}\n[road]\ntire_model = "mf"\n[driver]\nt_brake = 0.05\n'


@pytest.fixture(scope="module")
def system():
    return load_system(SSP)


def scenario(tmp_path, text, system, name="s.toml", v0=60.0):
    p = tmp_path / name
    p.write_text(BASE.format(v0=v0) + text)
    return load_scenario(p, system=system)


@pytest.fixture(scope="module")
def plain(tmp_path_factory, system):
    return run(scenario(tmp_path_factory.mktemp("m"), "[stop]\nt_max = 0.6\n", system))


def test_accelerometer_bias_and_noise(tmp_path, system, plain):
    bias, sd = 0.5, 0.3
    r = run(scenario(tmp_path, f"[sensors]\naccel_bias = {bias}\naccel_noise = {sd}\nseed = 7\n[stop]\nt_max = 0.6\n",
                     system))
    d = r.data
    err = d["abs.a_x"] - d["plant.a_x"]
    n = len(err)
    assert abs(err.mean() - bias) < 4 * sd / np.sqrt(n)
    assert err.std() == pytest.approx(sd, rel=0.1)
    # uncorrelated from sample to sample
    assert abs(np.corrcoef(err[1:], err[:-1])[0, 1]) < 4 / np.sqrt(n)
    # seeded: the same seed gives the same run, another seed another noise sequence
    r2 = run(scenario(tmp_path, f"[sensors]\naccel_bias = {bias}\naccel_noise = {sd}\nseed = 7\n[stop]\nt_max = 0.6\n",
                      system))
    np.testing.assert_array_equal(r2.data["abs.a_x"], d["abs.a_x"])
    r3 = run(scenario(tmp_path, f"[sensors]\naccel_bias = {bias}\naccel_noise = {sd}\nseed = 8\n[stop]\nt_max = 0.6\n",
                      system))
    e3 = r3.data["abs.a_x"] - r3.data["plant.a_x"]
    assert not np.allclose(e3, err)
    # the plant itself is not touched by sensor errors until the controller reacts: same first samples
    assert d["plant.a_x"][0] == plain.data["plant.a_x"][0]


def test_wheel_speed_quantisation(tmp_path, system):
    q = 0.25
    d = run(scenario(tmp_path, f"[sensors]\nwheel_speed_resolution = {q}\n[stop]\nt_max = 0.4\n", system)).data
    for w in WHEELS:
        meas, true = d[f"abs.omega_{w}"], d[f"plant.omega_{w}"]
        np.testing.assert_allclose(meas / q, np.round(meas / q), atol=1e-9)
        assert np.max(np.abs(meas - true)) <= q / 2 + 1e-12
        assert np.any(meas != true)


def test_ecu_delay_in_whole_samples(tmp_path, system, plain):
    d = run(scenario(tmp_path, "[sensors]\necu_delay_samples = 2\n[stop]\nt_max = 0.6\n", system)).data
    for w in WHEELS:
        u_ctrl, u_plant = d[f"abs.u_valve_{w}"], d[f"plant.u_valve_{w}"]
        np.testing.assert_array_equal(u_plant[2:], u_ctrl[:-2])
        assert np.all(u_plant[:2] == 1.0)  # the controller's output after initialisation: apply
    # without delay the plant gets the command of the same sample
    np.testing.assert_array_equal(plain.data["plant.u_valve_fl"], plain.data["abs.u_valve_fl"])
    # the delay changes the closed loop once ABS acts
    assert not np.array_equal(d["plant.p_fl"], plain.data["plant.p_fl"])


def test_time_limit_and_parameters_reach_the_fmus(tmp_path, system):
    r = run(scenario(tmp_path, "[abs]\nenabled = false\n[stop]\nt_max = 0.25\n", system, v0=36.0))
    d = r.data
    assert len(d) == 251 and d["time"][-1] == pytest.approx(0.25)
    assert d["plant.v_x"][0] == pytest.approx(10.0)
    for w in WHEELS:   # ABS off: pass-through, never active
        assert np.all(d[f"abs.u_valve_{w}"] == 1.0) and np.all(d[f"abs.abs_active_{w}"] == 0.0)
    assert r.meta["parameters"]["abs"] == {"abs_enabled": False}


def test_fresh_and_reused_instances_give_identical_runs(tmp_path, system, plain):
    s = scenario(tmp_path, "[stop]\nt_max = 0.6\n", system)
    a = run(s, reuse_instances=True)
    b = run(s, reuse_instances=True)    # reset instance from the previous run
    for inst in master._POOL.values():   # fresh instances for the next run
        inst.free()
    c = run(s)                          # fresh instance
    for r in (a, b, c):
        np.testing.assert_array_equal(r.data.view(np.float64), plain.data.view(np.float64))


def test_solver_failure_names_fmu_time_and_log_and_frees_instances(tmp_path, system):
    # 10 ms communication steps with at most 10 solver steps each: CVODE gives up once braking starts
    s = scenario(tmp_path, '[parameters]\n"plant.max_steps" = 10\n"abs.Ts" = 0.01\n[stop]\nt_max = 1.0\n', system)
    with pytest.raises(SimulationError) as e:
        run(s, reuse_instances=True)
    msg = str(e.value)
    assert "FMU 'plant' (VehiclePlant)" in msg and "fmi2DoStep returned fmi2Discard" in msg
    assert "at t = 0." in msg and "FMU log:" in msg and "mxstep" in msg
    # every instance was freed although reuse was asked for
    for inst in master._POOL.values():
        assert inst.c is None and inst.state == "none"
    # and the next run works
    assert run(scenario(tmp_path, "[stop]\nt_max = 0.1\n", system)).meta["steps"] == 100


def test_error_at_initialisation_names_the_fmu(tmp_path, system):
    (tmp_path / "broken.tir").write_text("[MODEL]\nFITTYP = 61\n[LONGITUDINAL_COEFFICIENTS]\nPCX1 = abc\n")
    s = scenario(tmp_path, '[parameters]\n"plant.tire_file" = "broken.tir"\n', system)
    with pytest.raises(SimulationError, match=r"FMU 'plant'.*fmi2ExitInitializationMode returned fmi2Error"
                                              r"(.|\n)*broken.tir:4: key PCX1"):
        run(s)
    for inst in master._POOL.values():
        assert inst.c is None
