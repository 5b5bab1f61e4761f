"""Hardening: every scenario is deterministic, extreme but legal plant
parameters either simulate or end with fmi2Discard/fmi2Error and a message
within a bounded number of solver steps, and huge communication steps are
refused instead of hanging."""

from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path

import pytest
from fmpy.fmi1 import FMICallException

from co_sim import master
from co_sim.results import write_run
from co_sim.scenario import load_scenario
from fmi_helpers import LoggedSlave
from fmu_build import ROOT

SCENARIOS = sorted(p for p in (ROOT / "scenarios").glob("*.toml") if p.name not in ("matrix.toml", "tune.toml"))
PLANT = ROOT / "fmus" / "VehiclePlant.fmu"
CONTROLLER = ROOT / "fmus" / "AbsController.fmu"


def digest(d: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(d.iterdir())
            if p.name in ("result.csv", "kpi.json")}


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_scenario_twice_gives_identical_result_files(path: Path, tmp_path: Path) -> None:
    scn = load_scenario(path)
    for run in ("a", "b"):
        r = master.run(scn)
        write_run(tmp_path / run, r.data, r.kpis, r.meta)
    a, b = digest(tmp_path / "a"), digest(tmp_path / "b")
    assert set(a) == {"result.csv", "kpi.json"} and a == b


def test_same_result_from_two_processes(tmp_path: Path) -> None:
    for run in ("a", "b"):
        subprocess.run([sys.executable, "-m", "co_sim", "run", str(ROOT / "scenarios" / "wet_asphalt.toml"),
                        "--out", str(tmp_path / run)], check=True, capture_output=True, cwd=ROOT)
    assert digest(tmp_path / "a") == digest(tmp_path / "b")


# Extreme but legal: each value lies inside the variable's declared range.
STRESS = {
    "light car": {"m": 120.0, "m_u_f": 5.0, "m_u_r": 5.0, "Izz": 30.0, "Iyy_s": 25.0, "Ixx_s": 6.0},
    "heavy car": {"m": 2000.0, "m_u_f": 60.0, "m_u_r": 60.0, "Izz": 3000.0, "Iyy_s": 2500.0, "Ixx_s": 600.0},
    "near-zero friction": {"mu_fl": 1e-3, "mu_fr": 1e-3, "mu_rl": 1e-3, "mu_rr": 1e-3},
    "very stiff tyres": {"k_tire": 1e7, "sigma_kappa": 0.005, "sigma_alpha": 0.005},
    "light wheels": {"J_wheel_f": 0.01, "J_wheel_r": 0.01},
    "fast and stiff brakes": {"v0": 60.0, "tau_in": 1e-5, "tau_out": 1e-5, "C0_f": 1e-15, "C0_r": 1e-15},
}


@pytest.mark.parametrize("case", sorted(STRESS))
def test_extreme_parameters_simulate_or_fail_cleanly(case: str) -> None:
    s = LoggedSlave(PLANT)
    max_steps = 20000
    try:
        s.slave.setupExperiment(startTime=0.0)
        s.set(max_steps=max_steps, **STRESS[case])
        s.slave.enterInitializationMode()
        try:
            s.slave.exitInitializationMode()
        except FMICallException:
            assert s.log_text(), f"{case}: initialisation failed without a message"
            return
        t, h, n_prev = 0.0, 0.005, 0
        for k in range(300):
            u = 1.0 if (k // 4) % 2 == 0 else -1.0  # ABS-like apply/dump cycling at full driver pressure
            s.set(p_master=1.2e7, u_valve_fl=u, u_valve_fr=-u, u_valve_rl=u, u_valve_rr=-u)
            try:
                s.slave.doStep(t, h)
            except FMICallException as e:
                assert "discard" in str(e) and s.log_text(), f"{case}: {e} without a message"
                return
            t += h
            n = s.slave.getInteger([s.vr["n_steps"]])[0]
            assert n - n_prev <= max_steps, f"{case}: {n - n_prev} internal steps in one communication step"
            n_prev = n
            v_x, omega = s.real("v_x", "omega_fl")
            assert v_x == v_x and omega >= 0.0
    finally:
        s.free()


def test_controller_refuses_unbounded_steps() -> None:
    s = LoggedSlave(CONTROLLER)
    s.initialize()
    with pytest.raises(FMICallException):
        s.slave.doStep(0.0, 1e7)
    assert "ticks" in s.log_text() and "at most" in s.log_text()
    s.free()
