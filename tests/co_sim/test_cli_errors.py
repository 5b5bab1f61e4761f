"""Bad input to the command line, table-driven: malformed TOML, unknown keys, wrong types, NaN and infinity
wherever a number goes, missing and corrupted files, impossible output paths, bad tune files, a corrupted
result. Each case must exit non-zero with exactly one line on stderr, starting "error:" and naming the file and
the key (or the line of a TOML syntax error, or the output path), print no traceback, simulate nothing and
leave an earlier run's output untouched. The cases run in this process (cli.main); two also as `python -m
co_sim` from another folder (the editable install), where a traceback would show."""

from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path

import pytest

from co_sim import cli
from fmu_build import ROOT

TIR = ROOT / "src" / "plant_c" / "resources" / "Hoosier_18x7.5-10_R25B.tir"
TRACK = ROOT / "src" / "driver_c" / "resources" / "fsg.csv"
LAP = '[driver]\nmode = 2\ntrack_file = "{track}"\n[stop]\nlaps = 1\n'

# name: (scenario text, extra files {name: bytes}, what stderr must name besides the scenario file)
SCENARIOS: dict[str, tuple[str, dict[str, bytes], list[str]]] = {
    "malformed toml": ("v0_kmh = = 3\n", {}, ["not valid TOML", "line 1"]),
    "unterminated table": ("[road\n", {}, ["not valid TOML"]),
    "unknown key": ("speed = 3\n", {}, ["'speed'", "allowed here"]),
    "unknown section key": ("[abs]\nenabld = true\n", {}, ["'abs.enabld'", "did you mean"]),
    "wrong type": ('v0_kmh = "fast"\n', {}, ["'v0_kmh'", "expected a number"]),
    "bool as number": ("v0_kmh = true\n", {}, ["'v0_kmh'"]),
    "v0 nan": ("v0_kmh = nan\n", {}, ["'v0_kmh'"]),
    "v0 inf": ("v0_kmh = inf\n", {}, ["'v0_kmh'"]),
    "v0 above the FMU": ("v0_kmh = 250\n", {}, ["'v0_kmh'", "km/h"]),
    "pressure nan": ("[driver]\npressure_bar = nan\n", {}, ["'driver.pressure_bar'"]),
    "brake time inf": ("[driver]\nt_brake = inf\n", {}, ["'driver.t_brake'"]),
    "steer -inf": ("[driver]\nsteer_deg = -inf\n", {}, ["'driver.steer_deg'"]),
    "t_max inf": ("[stop]\nt_max = inf\n", {}, ["'stop.t_max'"]),
    "v_min nan": ("[stop]\nv_min = nan\n", {}, ["'stop.v_min'"]),
    "bias nan": ("[sensors]\naccel_bias = nan\n", {}, ["'sensors.accel_bias'"]),
    "noise inf": ("[sensors]\naccel_noise = inf\n", {}, ["'sensors.accel_noise'"]),
    "segment start nan": ('[road]\nsegments = [{start = 0.0, surface = "dry_asphalt"}, {start = nan, '
                          'surface = "ice"}]\n', {}, ["'road.segments[1].start'"]),
    "segment start inf": ('[road]\nsegments = [{start = inf, surface = "ice"}]\n', {}, ["'road.segments[0].start'"]),
    "friction scale nan": ("[road]\nsegments = [{start = 0.0, surface = nan}]\n", {},
                           ["'road.segments[0].surface'"]),
    "checkerboard inf": ('[road]\ncheckerboard = {length = inf, surfaces = ["dry_asphalt", "ice"]}\n', {},
                         ["'road.checkerboard.length'"]),
    "parameter nan": ('[parameters]\n"plant.m" = nan\n', {}, ['parameters."plant.m"']),
    "parameter inf": ('[parameters]\n"abs.slip_target" = inf\n', {}, ['parameters."abs.slip_target"']),
    "scale inf": ('[scale]\n"plant.m" = inf\n', {}, ['scale."plant.m"']),
    "unknown variable": ('[parameters]\n"plant.no_such" = 1.0\n', {}, ['parameters."plant.no_such"']),
    "parameter pair the FMU refuses": ('[parameters]\n"plant.m_u_f" = 60.0\n"plant.m" = 100.0\n', {},
                                       ['parameters."plant.m_u_f"', "VehiclePlant"]),
    "missing include": ('include = ["gone.toml"]\n', {}, ["'include[0]'", "gone.toml"]),
    "missing tyre file": ('[parameters]\n"plant.tire_file" = "gone.tir"\n', {}, ['parameters."plant.tire_file"']),
    "tyre file with a NUL": ('[parameters]\n"plant.tire_file" = "nul.tir"\n',
                             {"nul.tir": TIR.read_bytes().replace(b"PDX1 ", b"PD\0X1", 1)},
                             ['parameters."plant.tire_file"', "NUL byte"]),
    "tyre file 1e300": ('[parameters]\n"plant.tire_file" = "big.tir"\n',
                        {"big.tir": TIR.read_bytes().replace(b"PDX1                         = 2.4722",
                                                             b"PDX1                         = 1e300")},
                        ['parameters."plant.tire_file"', "PDX1", "plausible"]),
    "tyre file truncated": ('[parameters]\n"plant.tire_file" = "cut.tir"\n', {"cut.tir": TIR.read_bytes()[:900]},
                            ['parameters."plant.tire_file"', "cut.tir"]),
    "missing track": (LAP.format(track="gone.csv"), {}, ["'driver.track_file'"]),
    "corrupted track": (LAP.format(track="bad.csv"), {"bad.csv": TRACK.read_bytes()[:400] + b"\0garbage\n"},
                        ["'driver.track_file'", "bad.csv"]),
}
TUNE = ('[sweep]\nscenarios = ["s.toml"]\n[sweep.grid]\n"abs.enabled" = [true]\n[tune]\n'
        'parameters = {{{params}}}\n{extra}')
TUNES: dict[str, tuple[str, list[str]]] = {
    "tune unknown parameter": (TUNE.format(params='"abs.no_such" = [1.0, 2.0]', extra=""),
                               ["tune.parameters.\"abs.no_such\"", "unknown variable"]),
    "tune bound inf": (TUNE.format(params='"abs.fz_ke" = [2.0, inf]', extra=""), ['tune.parameters."abs.fz_ke"']),
    "tune bound beyond the FMU": (TUNE.format(params='"abs.slip_target" = [0.05, 0.9]', extra=""),
                                  ['tune.parameters."abs.slip_target"', "out of range"]),
    "tune max_evaluations text": (TUNE.format(params='"abs.fz_ke" = [2.0, 40.0]', extra='max_evaluations = "x"\n'),
                                  ["'tune.max_evaluations'"]),
    "tune max_evaluations negative": (TUNE.format(params='"abs.fz_ke" = [2.0, 40.0]', extra="max_evaluations = -1\n"),
                                      ["'tune.max_evaluations'"]),
    "tune weight nan": (TUNE.format(params='"abs.fz_ke" = [2.0, 40.0]', extra="weights = {slip = nan}\n"),
                        ["'tune.weights.slip'"]),
}


def digest(d: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(d.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def earlier(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("earlier") / "out"
    good = out.parent / "good.toml"
    good.write_text("v0_kmh = 20\n[stop]\nt_max = 0.2\n")
    assert cli.main(["run", str(good), "--out", str(out)]) == 0
    return out


def one_error_line(err: str, *names: str) -> None:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert "Traceback" not in err
    assert len(lines) >= 1 and lines[0].startswith("error: "), err
    # one error line; a wrapped FMU log may continue it indented
    assert all(ln.startswith("    ") for ln in lines[1:]), err
    for n in names:
        assert n in err, (n, err)


@pytest.mark.parametrize("case", sorted(SCENARIOS))
def test_bad_scenario(case: str, tmp_path: Path, earlier: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text, files, names = SCENARIOS[case]
    for name, data in files.items():
        (tmp_path / name).write_bytes(data)
    p = tmp_path / "s.toml"
    p.write_text(text)
    before = digest(earlier)
    capsys.readouterr()
    assert cli.main(["run", str(p), "--out", str(earlier)]) != 0
    one_error_line(capsys.readouterr().err, str(p), *names)
    assert digest(earlier) == before


@pytest.mark.parametrize("case", sorted(TUNES))
def test_bad_tune_file(case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "s.toml").write_text("v0_kmh = 20\n[stop]\nt_max = 0.2\n")
    p = tmp_path / "tune.toml"
    p.write_text(TUNES[case][0])
    capsys.readouterr()
    assert cli.main(["tune", str(p)]) != 0
    one_error_line(capsys.readouterr().err, str(p), *TUNES[case][1])
    assert not (tmp_path / "tuned_gains.toml").exists()


@pytest.mark.parametrize("where", ["an existing file", "under a file"])
def test_impossible_output_path_refused_before_running(where: str, tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "a_file"
    blocker.write_text("keep me")
    out = blocker if where == "an existing file" else blocker / "sub"
    p = tmp_path / "s.toml"
    p.write_text("v0_kmh = 20\n[stop]\nt_max = 0.2\n")
    capsys.readouterr()
    assert cli.main(["run", str(p), "--out", str(out)]) != 0
    captured = capsys.readouterr()
    one_error_line(captured.err, f"--out {out}")
    assert captured.out == "" and blocker.read_text() == "keep me"  # nothing ran, nothing written


@pytest.mark.parametrize("damage", ["binary", "short row", "no header"])
def test_plot_of_a_corrupted_result(damage: str, tmp_path: Path, earlier: Path,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    run = tmp_path / "run"
    run.mkdir()
    csv = (earlier / "result.csv").read_bytes()
    bad = {"binary": csv[:500] + b"\xff\x00\x17" + csv[500:], "short row": csv + b"1.0,2.0\n",
           "no header": csv.split(b"\n", 1)[1]}[damage]
    (run / "result.csv").write_bytes(bad)
    capsys.readouterr()
    assert cli.main(["plot", str(run)]) != 0
    one_error_line(capsys.readouterr().err, str(run / "result.csv"))
    assert not list(run.glob("*.png"))


@pytest.mark.parametrize("args", [["run", "{s}", "--out", "{tmp}/x"], ["plot", "{tmp}/nothing"]])
def test_from_another_folder_without_traceback(args: list[str], tmp_path: Path) -> None:
    """`python -m co_sim` from outside the project (the editable install): errors, not tracebacks."""
    s = tmp_path / "s.toml"
    s.write_text("v0_kmh = nan\n")
    (tmp_path / "nothing").mkdir()
    argv = [a.format(s=s, tmp=tmp_path) for a in args]
    r = subprocess.run([sys.executable, "-m", "co_sim", *argv], capture_output=True, text=True, cwd=tmp_path,
                       timeout=120)
    assert r.returncode != 0 and "No module named" not in r.stderr
    one_error_line(r.stderr)
