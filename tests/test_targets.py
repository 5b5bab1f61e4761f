"""co_sim.targets: classification and the off-straight-line rules on hand-made KPIs, the section splice, and one
smoke run of the whole tool on two scenarios (the full matrix is `make targets`, not part of `make test`)."""

from pathlib import Path

import pytest

from co_sim import targets as tg
from co_sim.cli import main

ROOT = Path(__file__).resolve().parent.parent
STABILITY = ROOT / "scenarios" / "stability"


def kpis(**kw):
    """A healthy straight stop; keywords override."""
    k = {"stopping_distance_m": 20.0, "yaw_deviation_deg": 0.5, "adhesion_utilisation": 0.97,
         "combined_utilisation": 0.97, "sideslip_max_deg": 0.5, "wheel_lock_time_s": 0.0, "stopped": True}
    k.update(kw)
    return k


def by_name(checks):
    return {c.name: c.ok for c in checks}


# ------------------------------------------------------------ classification
@pytest.mark.parametrize("stem, cat", [
    ("dry_mf", "uniform"), ("dry_burckhardt", "uniform"), ("wet_mf", "uniform"), ("snow_burckhardt", "uniform"),
    ("jump_dry_snow_mf", "jump"), ("jump_high_low", "jump"), ("split_dry_wet_burckhardt", "split"),
    ("turn_0p5deg", "turn"), ("trail_4deg_60kmh", "trail"), ("pressure_40bar", "pressure"),
    ("accel_bias_minus0p5", "sensor_bias"),
    ("lap_fsg", "lap"), ("lap_fsg_wet", "lap"),
    ("turn_5deg", "turn"), ("split_ice_dry", "split"), ("lap_michigan", "lap"), ("hill_start", "other"),  # by prefix
])
def test_classify(stem, cat):
    assert tg.classify(f"some/dir/{stem}.toml") == cat


def test_every_matrix_scenario_has_a_category():
    files = tg.default_scenarios()
    assert {p.stem for p in files} >= {"dry_mf", "dry_burckhardt", "jump_high_low", "jump_low_high", "lap_fsg",
                                       "lap_fsg_wet"}
    assert all(tg.classify(p) in tg.CATEGORIES.values() for p in files)
    assert len({p for p in files}) == len(files)


def test_applicable_targets_per_category():
    names = {cat: [c.name for c in tg.evaluate(cat, kpis(), kpis(), False)]
             for cat in ("uniform", "jump", "split", "turn", "trail", "pressure", "sensor_bias", "other")}
    common = ["distance", "yaw", "lock", "fault", "stopped"]
    assert names["uniform"] == ["distance", "yaw", "adhesion", *common[2:]]
    assert names["jump"] == names["uniform"]
    assert names["split"] == ["distance", "yaw", "adhesion", "split_yaw", *common[2:]]
    assert names["turn"] == ["distance", "yaw", "combined", *common[2:]]
    for cat in ("trail", "pressure", "sensor_bias", "other"):
        assert names[cat] == common
    assert [c.name for c in tg.evaluate("lap", lap(), lap(), False)] == ["lap_time", "on_track", "lock", "fault"]


def lap(**kw):
    k = {"lap_time_s": 24.2, "lap_completed": True, "off_track": False, "wheel_lock_time_s": 0.0}
    k.update(kw)
    return k


@pytest.mark.parametrize("abs_k, ok", [
    (lap(), True), (lap(lap_time_s=24.199), True), (lap(lap_time_s=24.201), False),
    (lap(lap_completed=False), False), (lap(off_track=True), False), (lap(wheel_lock_time_s=0.01), False),
    (lap(lap_time_s=None), False),
])
def test_lap_targets(abs_k, ok):
    """The ABS lap no slower than the no-ABS lap of 24.2 s, completed on the track, no lock."""
    assert all(c.ok for c in tg.evaluate("lap", abs_k, lap(), False)) is ok


# ------------------------------------------------------------ rules
@pytest.mark.parametrize("factor, ok", [(1.004, True), (1.005, True), (1.006, False), (0.9, True)])
def test_distance_at_most_half_a_percent_longer(factor, ok):
    assert tg.check_distance(kpis(stopping_distance_m=20.0 * factor), kpis()).ok is ok


@pytest.mark.parametrize("yaw, ok", [(1.5, True), (2.5, True), (2.6, False)])
def test_yaw_at_most_one_degree_above_no_abs(yaw, ok):
    assert tg.check_yaw(kpis(yaw_deviation_deg=yaw), kpis(yaw_deviation_deg=1.5)).ok is ok


@pytest.mark.parametrize("cat, adhesion, ok", [
    ("uniform", 0.951, True), ("uniform", 0.949, False), ("jump", 0.921, True), ("jump", 0.919, False),
    ("split", 0.901, True), ("split", 0.899, False)])
def test_adhesion_minimum_per_category(cat, adhesion, ok):
    assert by_name(tg.evaluate(cat, kpis(adhesion_utilisation=adhesion), kpis(), False))["adhesion"] is ok


@pytest.mark.parametrize("yaw, ok", [(4.9, True), (5.0, False), (5.1, False)])
def test_split_yaw_below_five_degrees(yaw, ok):
    # the no-ABS run spins: the relative yaw check passes, the absolute one decides
    checks = by_name(tg.evaluate("split", kpis(yaw_deviation_deg=yaw), kpis(yaw_deviation_deg=200.0), False))
    assert checks["yaw"] and checks["split_yaw"] is ok


@pytest.mark.parametrize("combined, ok", [(0.90, True), (0.899, False)])
def test_combined_utilisation_in_turns(combined, ok):
    checks = by_name(tg.evaluate("turn", kpis(combined_utilisation=combined, adhesion_utilisation=0.5), kpis(), False))
    assert checks["combined"] is ok and "adhesion" not in checks


def test_lock_fault_and_stop():
    assert by_name(tg.evaluate("trail", kpis(), kpis(), False)) == dict.fromkeys(
        ("distance", "yaw", "lock", "fault", "stopped"), True)
    assert not by_name(tg.evaluate("trail", kpis(wheel_lock_time_s=0.001), kpis(), False))["lock"]
    assert not by_name(tg.evaluate("trail", kpis(), kpis(), True))["fault"]
    assert not by_name(tg.evaluate("trail", kpis(), kpis(), None))["fault"]       # not recorded
    assert not by_name(tg.evaluate("trail", kpis(stopped=False), kpis(), False))["stopped"]


def test_missing_or_nan_values_fail():
    assert not tg.check_distance(kpis(stopping_distance_m=None), kpis()).ok
    assert not tg.check_yaw(kpis(), kpis(yaw_deviation_deg=float("nan"))).ok
    assert not by_name(tg.evaluate("uniform", kpis(adhesion_utilisation=float("nan")), kpis(), False))["adhesion"]
    assert not tg.check_lock({}).ok


def test_a_failed_run_is_a_failing_check():
    on = {"kpis": {}, "fault": None, "error": "SimulationError: boom"}
    off = {"kpis": kpis(), "fault": False, "error": None}
    r = tg._case(Path("x/dry_mf.toml"), "pid", on, off)
    assert not r.ok and r.checks[0].name == "run" and "boom" in r.checks[0].detail


# ------------------------------------------------------------ report
def _result(cat="uniform", **kw):
    r = tg.CaseResult("dry_mf", cat, "fuzzy", kpis(**kw), kpis(), False)
    r.checks = tg.evaluate(cat, r.abs_kpis, r.no_abs_kpis, r.fault)
    return r


def test_table_and_summary():
    good, bad = _result(), _result(stopping_distance_m=20.2)   # +1.0 %
    text = tg.markdown_table([good, bad])
    lines = text.splitlines()
    assert lines[0].startswith("| scenario | category | algorithm | distance ABS / no ABS [m]")
    assert "20.00 / 20.00 (+0.00 %)" in lines[2] and "FAIL" not in lines[2]
    assert "20.20 / 20.00 (+1.00 %)" in lines[3] and "FAIL(distance)" in lines[3] and "yaw ok" in lines[3]
    assert lines[-1] == "11 of 12 checks pass (1 of 2 cases meet every target)"


def test_replace_section_keeps_the_rest():
    body = f"{tg.SECTION_HEADING}\n\nnew table\n"
    doc = "# Benchmarks\n\nintro\n\n## Plant\n\nplant table\n"
    once = tg.replace_section(doc, body)
    assert once == doc + "\n" + body
    assert tg.replace_section(once, body.replace("new", "newer")) == doc + "\n" + body.replace("new", "newer")
    middle = f"# A\n\n{tg.SECTION_HEADING}\n\nold\n\n## B\n\nb text\n"
    assert tg.replace_section(middle, body) == f"# A\n\n{body}\n## B\n\nb text\n"
    assert tg.replace_section("", body) == body


# ------------------------------------------------------------ smoke: the whole tool on two scenarios
def test_targets_cli_on_two_scenarios(tmp_path, capsys):
    bench = tmp_path / "BENCH.md"
    bench.write_text("# Benchmarks\n\nkeep me\n")
    files = [str(STABILITY / "dry_mf.toml"), str(STABILITY / "turn_1deg.toml")]
    rc = main(["targets", *files, "--algorithms", "fuzzy,threshold", "--workers", "2", "--md",
               str(tmp_path / "t.md"), "--benchmarks", str(bench), "--out", str(tmp_path / "out")])
    out = capsys.readouterr().out
    rows = [ln for ln in out.splitlines() if ln.startswith(("| dry_mf", "| turn_1deg"))]
    assert len(rows) == 4 and rc in (0, 1)
    assert "| turn_1deg | turn | threshold |" in out and "combined" in out
    summary = next(ln for ln in out.splitlines() if "checks pass" in ln)
    n_ok, n_all = (int(x) for x in summary.split()[0:3:2])
    assert n_all == 2 * 6 + 2 * 6 and (rc == 0) == (n_ok == n_all)
    text = bench.read_text()
    assert text.startswith("# Benchmarks\n\nkeep me\n") and tg.SECTION_HEADING in text
    assert (tmp_path / "t.md").read_text().startswith(tg.SECTION_HEADING)
    assert (tmp_path / "out" / "targets.json").is_file()
