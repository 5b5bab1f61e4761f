"""The float core on its ECU (issue 17): cross-compiled for a Cortex-M4F with no double-precision
helper, a bounded stack with no recursion, and under QEMU the same valve commands and slips as the
double core on recorded controller inputs (tests/support/ecu_target.py; `make ecu` prints the report)."""

from __future__ import annotations

from pathlib import Path

import ecu_fmu
import ecu_target as ecu
import pytest

pytestmark = pytest.mark.skipif(ecu.toolchain_missing() is not None,
                                reason=f"ECU toolchain: {ecu.toolchain_missing()} (make apt installs it)")


@pytest.fixture(scope="module")
def work(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("ecu")


@pytest.fixture(scope="module")
def objs(work: Path) -> list[Path]:
    return ecu.build_core(work / "obj")


def test_float_core_calls_no_double_helper(objs: list[Path], work: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    calls = ecu.helper_calls(objs)
    assert ecu.forbidden(calls) == [], calls
    # the check sees them where they are: the same core in double precision needs hundreds
    monkeypatch.setattr(ecu, "ARM_FLAGS", [f for f in ecu.ARM_FLAGS if f != "-DABS_REAL_FLOAT"])
    dbl = ecu.helper_calls(ecu.build_core(work / "obj_double"))
    assert len(ecu.forbidden(dbl)) > 10 and sum(dbl[s] for s in ecu.forbidden(dbl)) > 100, dbl


def test_footprint_and_stack_are_bounded(objs: list[Path], work: Path) -> None:
    fp = ecu.footprint(objs, work / "obj")   # raises on recursion, dynamic frames, .data/.bss
    b, path = fp.stack["abs_step"]
    assert path[0] == "abs_step" and 64 <= b <= 512, (b, path)
    # float structs: half the double ones' reals (parameters 900-odd bytes, state under 896 with the peak
    # search's window of 56 bytes per wheel, the re-anchoring window of 16 samples, 64 bytes, and the
    # threshold algorithm's two front-wheel runs up the curve, 48 bytes)
    assert fp.ram["params"] < 1024 and fp.ram["state"] < 896, fp.ram
    assert set(fp.external) <= {"expf", "logf", "floorf", "memset", "strcmp", "memcpy"}, fp.external
    assert fp.code < 24 * 1024


def test_qemu_float_replay_matches_double(objs: list[Path], work: Path) -> None:
    host, arm = ecu.build_replays(work / "bin")
    worst = ecu.footprint(objs, work / "obj").stack["abs_step"][0]
    cs = []
    for case in ecu.CASES:
        c = ecu.replay(case, ecu.record(case, work / "rec"), host, arm, work / "run")
        assert ecu.check(c) == [], c
        assert c.active_same == 1.0 and c.v_ref_max < 1e-3, c
        assert 0 < c.stack_measured <= worst   # painted and read back on the target: within the static bound
        cs.append(c)
    assert ecu.pooled(cs) >= ecu.VALVE_SHARE


@pytest.mark.parametrize("case", list(ecu.CASES))
def test_qemu_float_peak_search_matches_double(objs: list[Path], work: Path, case: str) -> None:
    """The online peak search (the default) in float under QEMU finds the same slip targets as in double."""
    host, arm = ecu.build_replays(work / "bin_peak")
    c = ecu.replay(case, ecu.record(case, work / "rec", peak=True), host, arm, work / "run")
    assert c.peak and ecu.check(c) == [], c
    assert c.v_ref_max < 1e-3, c


@pytest.mark.parametrize("scenario", ["dry_asphalt.toml", "split_mu.toml"])
def test_float_controller_fmu_kpis_match_double(work: Path, scenario: str) -> None:
    """The FMU on the float core (double variables, model.c converts); make ecu runs the whole matrix."""
    ssp = work / "float_fmu" / "fmus" / "AbsSystem.ssp"
    if not ssp.exists():
        ssp = ecu_fmu.float_system(work / "float_fmu")
    kp = ecu_fmu.compare(ecu_fmu.ROOT / "scenarios" / scenario, ssp)
    assert ecu_fmu.deviations(kp) == [], kp
    # a different core ran: not the double FMU's run copied
    assert any(kp[k][0] != kp[k][1] for k in ecu_fmu.KPIS), kp
