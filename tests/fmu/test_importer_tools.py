"""tests/support/importer_tools.py (make importers): its reading of the Compliance Checker's report and its
comparison with a reference, on hand-made inputs."""

from __future__ import annotations

import numpy as np

from importer_tools import checker_summary, compare


def test_checker_summary() -> None:
    text = "[INFO][FMUCHK] Simulation finished successfully\nChecker reported:\n\t0 Warning(s)\n\t0 Error(s)\n"
    assert checker_summary(text) == (0, 0)
    assert checker_summary("Checker reported:\n\t2 Warning(s)\n\t1 Error(s)\n") == (2, 1)
    assert checker_summary("Segmentation fault") is None


def _signal(t: np.ndarray, offset: float = 0.0) -> np.ndarray:
    return np.rec.fromarrays([t, np.sin(2 * np.pi * t) + offset], names=["time", "y"])


def test_compare_accepts_the_same_and_refuses_a_deviation() -> None:
    t = np.linspace(0.0, 1.0, 1001)
    ref = _signal(t[::10])
    assert compare(_signal(t), ref) == []
    off = compare(_signal(t, 1e-4), ref)
    assert off and "deviates" in off[0]
    assert compare(_signal(t, 1e-4), ref, rel=1e-3) == []
    assert compare(_signal(t, 1e-4), ref, rel=None) == []  # fmpy's band only
    far = compare(_signal(t, 0.5), ref, rel=None)
    assert any("band" in p for p in far)
    short = compare(_signal(t[:500]), ref)
    assert any("ends at" in p for p in short)


def test_compare_measures_a_constant_signal_against_its_size() -> None:
    """A signal constant over the run (the Driver at full torque, 238.434 N.m) has no range: one ulp of
    difference (2.8e-14) is rounding, a part in 1e9 (2.4e-7 N.m) is a deviation."""
    t = np.linspace(0.0, 1.0, 101)

    def const(v: float) -> np.ndarray:
        return np.rec.fromarrays([t, np.full_like(t, v)], names=["time", "y"])

    ref = const(238.43407155100002)
    assert compare(const(np.nextafter(238.43407155100002, 0.0)), ref) == []
    off = compare(const(238.43407155100002 * (1 + 1e-9)), ref)
    assert off and "deviates" in off[0]
