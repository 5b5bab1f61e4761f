"""Bad track files and parameters make fmi2ExitInitializationMode fail with a message
that names the file and line (and the column or value), never a crash."""

from __future__ import annotations

from pathlib import Path

import pytest
from fmpy.fmi1 import FMICallException

from fmi_helpers import LoggedSlave

ROOT = Path(__file__).resolve().parents[2]
FMU = ROOT / "fmus" / "Driver.fmu"
pytestmark = pytest.mark.skipif(not FMU.is_file(), reason="fmus/Driver.fmu not built (make fmus)")

GOOD = ["s_m,x_m,y_m,w_left_m,w_right_m"] + [f"{i}.0,{i}.0,0.0,1.5,1.5" for i in range(6)]


def init_error(track: str | Path, **params) -> str:
    """Runs initialisation with track_file = track; returns the error log (asserts it failed)."""
    d = LoggedSlave(FMU)
    try:
        d.set(track_file=str(track), **params)
        d.slave.setupExperiment(startTime=0.0)
        d.slave.enterInitializationMode()
        with pytest.raises(FMICallException):
            d.slave.exitInitializationMode()
        errors = [m for st, _, m in d.messages if st >= 3]
        assert errors, "no error message logged"
        return "\n".join(errors)
    finally:
        d.free()


def write(tmp_path: Path, lines: list[str], name: str = "track.csv") -> Path:
    p = tmp_path / name
    p.write_text("\n".join(lines) + "\n")
    return p


def test_missing_column_names_file_line_and_column(tmp_path):
    p = write(tmp_path, ["s_m,x_m,y_m,w_left_m"] + [f"{i},{i},0,1.5" for i in range(6)])
    msg = init_error(p)
    assert str(p) in msg and "line 1" in msg and "'w_right_m'" in msg


def test_non_number_names_line_and_column(tmp_path):
    lines = list(GOOD)
    lines[4] = "3.0,3.0,abc,1.5,1.5"  # file line 5
    p = write(tmp_path, lines)
    msg = init_error(p)
    assert str(p) in msg and "line 5" in msg and "'y_m'" in msg and "'abc'" in msg


def test_comment_and_blank_lines_count_in_line_numbers(tmp_path):
    lines = ["# a comment", ""] + list(GOOD)
    lines[5] = "2.0,2.0,0.0,1.5"  # file line 6: a field short
    p = write(tmp_path, lines)
    msg = init_error(p)
    assert "line 6" in msg and "expected 5" in msg


def test_too_few_points(tmp_path):
    p = write(tmp_path, GOOD[:3])  # header + 2 points
    msg = init_error(p)
    assert str(p) in msg and "line 3" in msg and "only 2" in msg and "at least 4" in msg
    p2 = write(tmp_path, GOOD[:1], "header_only.csv")
    assert "no points" in init_error(p2)


def test_empty_file(tmp_path):
    p = write(tmp_path, [], "empty.csv")
    msg = init_error(p)
    assert str(p) in msg and "empty" in msg


def test_bad_width_and_station_and_duplicate_point(tmp_path):
    lines = list(GOOD)
    lines[3] = "2.0,2.0,0.0,-1.0,1.5"
    msg = init_error(write(tmp_path, lines, "w.csv"))
    assert "line 4" in msg and "w_left_m must be > 0" in msg
    lines = list(GOOD)
    lines[3] = "0.5,2.0,0.0,1.5,1.5"
    msg = init_error(write(tmp_path, lines, "s.csv"))
    assert "line 4" in msg and "does not increase" in msg
    lines = list(GOOD)
    lines[3] = "2.0,1.0,0.0,1.5,1.5"  # same point as line 3
    msg = init_error(write(tmp_path, lines, "dup.csv"))
    assert "line 4" in msg and "coincides" in msg
    lines = list(GOOD)
    lines[2] = "1.0,inf,0.0,1.5,1.5"
    msg = init_error(write(tmp_path, lines, "inf.csv"))
    assert "line 3" in msg and "finite" in msg


def test_missing_file_and_empty_name(tmp_path):
    msg = init_error(tmp_path / "nope.csv")
    assert "nope.csv" in msg and "cannot open" in msg
    msg = init_error("no_such_track.csv")
    assert "no_such_track.csv" in msg and "not found" in msg and "resources" in msg
    assert "track_file is empty" in init_error("")


def test_too_many_points(tmp_path):
    lines = ["s_m,x_m,y_m,w_left_m,w_right_m"] + [f"{i},{i},0,1,1" for i in range(5000)]
    msg = init_error(write(tmp_path, lines, "long.csv"))
    assert "line 4098" in msg and "more than 4096" in msg


def test_bad_geometry_parameter():
    d = LoggedSlave(FMU)
    try:
        d.set(wheelbase=1.0, l_rear=1.2)
        d.slave.setupExperiment(startTime=0.0)
        d.slave.enterInitializationMode()
        with pytest.raises(FMICallException):
            d.slave.exitInitializationMode()
        assert "l_rear" in d.log_text() and "wheelbase" in d.log_text()
    finally:
        d.free()


def test_good_file_by_absolute_and_cwd_relative_path(tmp_path, monkeypatch):
    # a square loop of 4 m sides, 1 m spacing: closed by the 1 m end gap
    pts = [(0, 0)] + [(i, 0) for i in range(1, 4)] + [(4, i) for i in range(0, 4)] + [(4 - i, 4) for i in range(0, 4)] \
        + [(0, 4 - i) for i in range(0, 4)]
    lines = ["w_right_m,x_m,y_m,s_m,w_left_m,extra"] + [f"1.0,{x},{y},{k},1.0,7" for k, (x, y) in enumerate(pts)]
    p = write(tmp_path, lines, "square.csv")
    for name in (str(p), "square.csv"):
        monkeypatch.chdir(tmp_path)
        d = LoggedSlave(FMU)
        try:
            d.set(track_file=name)
            d.initialize()
            # 16 distinct points, the last 1 m from the first: closed, 16 segments of 1 m
            assert d.real("track_length")[0] == pytest.approx(16.0)
        finally:
            d.free()


def test_bad_track_in_initialization_mode_reads_zeros_then_fails(tmp_path):
    d = LoggedSlave(FMU)
    try:
        d.set(track_file=str(tmp_path / "missing.csv"))
        d.slave.setupExperiment(startTime=0.0)
        d.slave.enterInitializationMode()
        assert d.real("T_drive_rl", "steer", "p_master") == [0.0, 0.0, 0.0]
        assert not [m for st, _, m in d.messages if st >= 3]  # reported once, at exit
        with pytest.raises(FMICallException):
            d.slave.exitInitializationMode()
        assert "missing.csv" in d.log_text()
    finally:
        d.free()


@pytest.mark.parametrize("mode", [1, 2])
def test_huge_communication_step_refused(mode: int, tmp_path: Path) -> None:
    """The driver decides once per step: a step of 1e30 s is an importer's mistake, refused with a message;
    1 s (the limit) is taken."""
    d = LoggedSlave(FMU)
    try:
        if mode == 2:
            d.set(track_file=str(write(tmp_path, GOOD)))
        d.initialize(mode=mode)
        d.slave.doStep(0.0, 1.0)
        with pytest.raises(FMICallException):
            d.slave.doStep(1.0, 1e30)
        assert "1e+30 s" in d.log_text() and "at most 1 s" in d.log_text()
    finally:
        d.free()


@pytest.mark.parametrize("content", [b"\0" * 64, b"s_m,x_m,y_m,w_left_m,w_right_m\n0.0,0.0,0\0.0,1.5,1.5\n"])
def test_nul_bytes_refused_with_the_line(content: bytes, tmp_path: Path) -> None:
    p = tmp_path / "nul.csv"
    p.write_bytes(content)
    msg = init_error(p)
    assert "nul.csv" in msg and ("line 1" in msg or "line 2" in msg)
    assert "NUL byte" in msg


def test_dev_zero_track_does_not_hang() -> None:
    assert "NUL byte" in init_error("/dev/zero")
