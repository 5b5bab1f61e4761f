"""Solver behaviour of the VehiclePlant FMU: tolerance handling and convergence, the
re-initialisation policy, FMU state save/restore/serialisation (also across processes),
independent instances and reset."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from co_sim.signals import WHEELS
from plant_run import REPO, Plant, PlantFmu

OUT = ["v_x", "s", "a_x", "pitch"] + [f"{q}_{w}" for q in ("omega", "p", "Fx", "Fz", "slip") for w in WHEELS]
STATS = ["n_steps", "n_rhs", "n_jac", "n_reinit", "n_roots"]


def valve_pattern(n: int) -> list[float]:
    """A deterministic ABS-like command sequence: apply/hold/dump phases plus PWM-like
    duties, a new value every step."""
    out = []
    for k in range(4):
        phase = ((n + 5 * k) // 6) % 4
        out.append([1.0, 0.0, -1.0, 0.3 + 0.05 * ((n + k) % 5)][phase])
    return out


def drive(p: Plant, n_steps: int, h: float, n0: int = 0) -> np.ndarray:
    """Steps with the valve pattern (p_master set by the caller), returns outputs per step."""
    uv = p.vr([f"u_valve_{w}" for w in WHEELS])
    ov = p.vr(OUT)
    rows = []
    for n in range(n0, n0 + n_steps):
        p.slave.setReal(uv, valve_pattern(n))
        p.step(h)
        rows.append(p.slave.getReal(ov))
    return np.array(rows)


def braking_run(fmu: PlantFmu, tolerance: float | None, n: int = 150, h: float = 2e-3) -> tuple[np.ndarray, list]:
    p = Plant(fmu)
    try:
        p.init(tolerance=tolerance, v0=20.0)
        p.set(p_master=40e5)
        y = drive(p, n, h)
        return y, p.get(*STATS)
    finally:
        p.free()


def test_tolerance_is_used_and_converges(fmu: PlantFmu) -> None:
    ref, st_ref = braking_run(fmu, 1e-9)
    errs, steps = [], []
    scale = np.max(np.abs(ref), axis=0) + 1e-9
    for tol in (1e-3, 1e-5, 1e-7):
        y, st = braking_run(fmu, tol)
        errs.append(float(np.max(np.abs(y - ref) / scale)))
        steps.append(st[0])
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] < 1e-4 and errs[0] < 0.1
    assert steps[0] < steps[1] < steps[2] < st_ref[0]
    # no tolerance given: the default (1e-4) applies, between 1e-3 and 1e-5
    _, st_def = braking_run(fmu, None)
    assert steps[0] < st_def[0] < steps[1]


def test_valve_changes_do_not_reinit(fmu: PlantFmu) -> None:
    """Valve commands changing every step are smoothed by the valve lag: no re-initialisation
    unless a wheel locks/unlocks or the command jumps beyond reinit_du."""
    p = Plant(fmu)
    try:
        p.init(v0=20.0)
        p.set(p_master=40e5)
        drive(p, 200, 1e-3)
        n_steps, n_rhs, n_jac, n_reinit, n_roots = p.get(*STATS)
    finally:
        p.free()
    assert n_reinit <= 1 + n_roots + 0.1 * 200
    assert n_steps >= 200 and n_rhs >= n_steps and n_jac >= 1
    p = Plant(fmu)
    try:
        p.init(v0=20.0, reinit_du=0.0)  # every command change re-initialises
        p.set(p_master=40e5)
        drive(p, 200, 1e-3)
        assert p.get("n_reinit")[0] > 150
    finally:
        p.free()


def test_get_set_state_continues_bit_identically(fmu: PlantFmu) -> None:
    p = Plant(fmu)
    try:
        p.init(v0=25.0)
        p.set(p_master=60e5)
        drive(p, 60, 1e-3)
        state = p.slave.getFMUstate()
        t_snap = p.t
        a = drive(p, 80, 1e-3, 60)
        st_a = p.get(*STATS)
        p.slave.setFMUstate(state)
        p.t = t_snap
        b = drive(p, 80, 1e-3, 60)
        st_b = p.get(*STATS)
        p.slave.freeFMUstate(state)
    finally:
        p.free()
    assert np.array_equal(a, b)
    assert st_a == st_b


def test_serialized_state_in_new_instance_and_process(fmu: PlantFmu, tmp_path: Path) -> None:
    p = Plant(fmu, "origin")
    try:
        p.init(v0=25.0)
        p.set(p_master=60e5)
        drive(p, 60, 1e-3)
        state = p.slave.getFMUstate()
        blob = bytes(p.slave.serializeFMUstate(state))
        p.slave.freeFMUstate(state)
        t_snap = p.t
        a = drive(p, 80, 1e-3, 60)
    finally:
        p.free()
    # a second instance in this process
    q = Plant(fmu, "copy")
    try:
        q.init(v0=5.0)  # different parameters: all of it comes from the state
        st = q.slave.deSerializeFMUstate(blob)
        q.slave.setFMUstate(st)
        q.slave.freeFMUstate(st)
        q.t = t_snap
        b = drive(q, 80, 1e-3, 60)
    finally:
        q.free()
    assert np.array_equal(a, b)
    # and a fresh Python process
    (tmp_path / "state.bin").write_bytes(blob)
    script = textwrap.dedent(f"""
        import sys
        import numpy as np
        sys.path.insert(0, {str(REPO / 'tests')!r})
        from plant_run import Plant, PlantFmu
        from test_plant_solver import drive
        f = PlantFmu({str(fmu.path)!r})
        q = Plant(f, "other_process")
        q.init()
        st = q.slave.deSerializeFMUstate(open({str(tmp_path / 'state.bin')!r}, "rb").read())
        q.slave.setFMUstate(st)
        q.t = {t_snap!r}
        np.save({str(tmp_path / 'out.npy')!r}, drive(q, 80, 1e-3, 60))
        q.free()
        f.cleanup()
    """)
    subprocess.run([sys.executable, "-c", script], check=True, cwd=REPO, timeout=120)
    c = np.load(tmp_path / "out.npy")
    assert np.array_equal(a, c)


def test_corrupt_serialized_state_is_rejected(fmu: PlantFmu) -> None:
    from fmpy.fmi1 import FMICallException

    p = Plant(fmu)
    try:
        p.init()
        state = p.slave.getFMUstate()
        blob = bytearray(p.slave.serializeFMUstate(state))
        p.slave.freeFMUstate(state)
        blob[0] ^= 0xFF
        with pytest.raises(FMICallException):
            p.slave.deSerializeFMUstate(bytes(blob))
        assert p.log and any(s >= 3 for s, _, _ in p.log)
    finally:
        p.free()


def test_two_instances_are_independent(fmu: PlantFmu) -> None:
    def alone() -> np.ndarray:
        p = Plant(fmu, "alone")
        try:
            p.init(v0=25.0)
            p.set(p_master=60e5)
            return drive(p, 100, 1e-3)
        finally:
            p.free()

    a = alone()
    p, q = Plant(fmu, "one"), Plant(fmu, "two")
    try:
        p.init(v0=25.0)
        q.init(v0=12.0, tire_model=2, surface=6)
        p.set(p_master=60e5)
        q.set(p_master=150e5)
        uv = p.vr([f"u_valve_{w}" for w in WHEELS])
        ov = p.vr(OUT)
        rows = []
        for n in range(100):
            p.slave.setReal(uv, valve_pattern(n))
            q.slave.setReal(uv, valve_pattern(n + 3))
            q.step(1e-3)
            p.step(1e-3)
            rows.append(p.slave.getReal(ov))
        other = q.slave.getReal(ov)
    finally:
        p.free()
        q.free()
    assert np.array_equal(a, np.array(rows))
    assert other[0] < 12.0 and other[0] != rows[-1][0]


def test_reset_gives_the_same_run(fmu: PlantFmu) -> None:
    p = Plant(fmu)
    try:
        p.init(v0=25.0, mu_scale_tire=0.6)
        p.set(p_master=60e5)
        a = drive(p, 100, 1e-3)
        st_a = p.get(*STATS)
        p.slave.reset()
        p.init(v0=25.0, mu_scale_tire=0.6)
        p.set(p_master=60e5)
        b = drive(p, 100, 1e-3)
        st_b = p.get(*STATS)
        # after reset the start values are back
        p.slave.reset()
        p.init()
        assert p.get("v_x")[0] == pytest.approx(100 / 3.6)
    finally:
        p.free()
    assert np.array_equal(a, b)
    assert st_a == st_b


def test_variable_communication_steps(fmu: PlantFmu) -> None:
    """Different communication grids give the same physics (within the tolerance)."""
    res = []
    for grid in ([1e-3] * 200, [5e-3] * 40, [2e-3, 3e-3, 5e-3] * 20):
        p = Plant(fmu)
        try:
            p.init(tolerance=1e-6, v0=20.0)
            p.set(p_master=30e5)
            for h in grid:
                p.step(h)
            res.append(p.get("v_x", "s", "omega_fl", "p_rl"))
        finally:
            p.free()
    assert np.allclose(res[0], res[1], rtol=1e-4) and np.allclose(res[0], res[2], rtol=1e-4)


@pytest.mark.parametrize("options", [{"fast_kernels": 0}, {"analytic_jac": 0}, {"fast_kernels": 0, "analytic_jac": 0}])
def test_own_kernels_and_jacobian_agree_with_sundials(fmu: PlantFmu, options: dict) -> None:
    """The structured Jacobian and the optimised LU/vector kernels change the cost, not the
    answer: SUNDIALS' own dense LU and difference-quotient Jacobian give the same run."""
    def run(**kw: int) -> np.ndarray:
        p = Plant(fmu)
        try:
            p.init(tolerance=1e-7, v0=20.0, **kw)
            p.set(p_master=40e5)
            return drive(p, 150, 1e-3)
        finally:
            p.free()

    ref = run()
    y = run(**options)
    scale = np.max(np.abs(ref), axis=0) + 1e-9
    assert np.max(np.abs(y - ref) / scale) < 1e-4  # the global error at rtol 1e-7 (see above)


def test_block_solver_matches_gaussian_elimination(tmp_path: Path) -> None:
    """tests/c/block_solve.c: the Newton-matrix block solver (structured axle blocks, and the
    dense fallback when an axle block leaves the structured pattern) against Gaussian
    elimination on random matrices of the plant's block pattern: backward errors at round-off
    level and the path each case was built for."""
    from fmu_build import compile_plant_program

    exe = compile_plant_program(REPO / "tests" / "c" / "block_solve.c", tmp_path / "block_solve",
                                plant_sources=["plant_block.c"])
    r = subprocess.run([str(exe)], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "case 0: structured 1 1" in r.stdout and "case 1: structured 0 0" in r.stdout, r.stdout
