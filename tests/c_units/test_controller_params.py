"""The ABS core's parameter table (abs_params.h) and its cross-checks, through ctypes."""

from __future__ import annotations

import pytest

from controller_core import SRC, TERMS, Core
from fmu_build import expand_names


def param_names() -> list[str]:
    """Parameter names as the preprocessor expands the X-macro list (the same list model.c expands)."""
    names = expand_names(SRC / "abs_params.h", "#define NAME(name, ...) puts(name);",
                         "ABS_PARAM_LIST(NAME, NAME, NAME)")
    assert {f"tsk_{c}_{a}_{b}" for c in "rpq" for a in TERMS for b in TERMS} <= set(names)  # the rule tables
    return names


def test_defaults_valid_and_every_name_reachable() -> None:
    core = Core()
    assert core.check() == ""
    names = param_names()
    assert len(names) == len(set(names))
    for name in names:
        core.get(name)  # raises KeyError when a row is missing
    assert core.get("algorithm") == 1 and core.get("abs_enabled") == 1
    assert core.get("Ts") == 0.001 and core.get("r_wheel") == pytest.approx(0.229)
    assert core.get("slip_target") == 0.12 and core.get("v_min") == 2.0
    # default rule table: saturated diagonal, r_ij = clip(L_i + L_j)
    levels = [-1.0, -0.5, 0.0, 0.5, 1.0]
    for i, a in enumerate(TERMS):
        for j, b in enumerate(TERMS):
            assert core.get(f"tsk_r_{a}_{b}") == max(-1.0, min(1.0, levels[i] + levels[j]))


@pytest.mark.parametrize(
    ("name", "value"),
    [("slip_target", 0.9), ("Ts", 0.0), ("algorithm", 5), ("algorithm", 2.5), ("est_fc", float("nan"))],
)
def test_set_rejects_out_of_range(name: str, value: float) -> None:
    core = Core()
    assert core.lib.abs_param_set(core.params, name.encode(), value) == -2
    assert core.lib.abs_param_set(core.params, b"no_such_parameter", 1.0) == -1


@pytest.mark.parametrize(
    ("params", "words"),
    [
        # each value inside its declared range (abs_params.h), the pair inconsistent
        ({"fz_e_NB": -0.55, "fz_e_NS": -0.9}, ["fz_e_NS", "fz_e_NB", "increase"]),
        ({"fz_de_ZE": 0.45, "fz_de_PS": 0.05}, ["fz_de_PS", "fz_de_ZE"]),
        ({"act_p_on": 3e5, "act_p_off": 4e5}, ["act_p_off", "act_p_on"]),
        ({"thr_acc": 13.0, "thr_acc_high": 12.0}, ["thr_acc", "thr_acc_high"]),
        ({"slip_target": 0.05, "thr_slip_offset": -0.1}, ["thr_slip_offset"]),
        ({"est_bias_unc": 0.2, "est_bias_floor": 0.3}, ["est_bias_floor", "est_bias_unc"]),
    ],
)
def test_cross_checks_name_the_variable(params: dict[str, float], words: list[str]) -> None:
    core = Core()
    for k, v in params.items():
        core.set(k, v)
    msg = core.check()
    for w in words:
        assert w in msg, msg
