"""The ABS core as embeddable C: it compiles alone (no FMI headers), needs nothing but a
few libm/string functions, keeps no global mutable state, runs identically as a
standalone program (tests/c/abs_replay.c), and survives failed sensor readings."""

from __future__ import annotations

import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
from test_controller_lib import CFLAGS, CORE_SOURCES, MSG_SOURCES, ROOT, SRC, Core

R = 0.229
BAR = 1e5
# exp: the filters' coefficients when parameters change (abs_derive_params) and, with tgt_mu_sched, the
# slip target's power law (with log); floor/fabs: rounding; strcmp: parameter lookup. No formatted output:
# parameter errors are codes (the messages are abs_param_msg.c's, outside the core).
ALLOWED_UNDEFINED = {"exp", "log", "floor", "fabs", "strcmp", "memcpy", "memset"}


def compile_object(src: Path, out: Path) -> None:
    res = subprocess.run(
        ["gcc", *CFLAGS, "-fvisibility=hidden", "-c", f"-I{SRC}", str(src), "-o", str(out)],
        capture_output=True,
        text=True,
    )
    assert res.returncode == 0, res.stderr


def symbols(obj: Path) -> list[tuple[str, str, str]]:
    """(nm type letter, section, name) of every symbol."""
    out = subprocess.run(["nm", "--format=sysv", str(obj)], capture_output=True, text=True, check=True).stdout
    rows = []
    for line in out.splitlines():
        parts = [x.strip() for x in line.split("|")]
        if len(parts) >= 7 and parts[2]:
            rows.append((parts[2], parts[6], parts[0]))
    return rows


def test_core_needs_no_fmi_no_allocation_no_io(tmp_path: Path) -> None:
    own = set()
    undefined: set[str] = set()
    for name in CORE_SOURCES:
        obj = tmp_path / (name + ".o")
        compile_object(SRC / name, obj)  # include path: the core folder only, no FMI headers
        for kind, section, sym in symbols(obj):
            if kind == "U":
                undefined.add(sym)
            else:
                own.add(sym)
            # no writable globals: nothing in .data/.bss/common (.data.rel.ro is read-only after relocation)
            writable = section in {".data", ".bss", "*COM*"} or kind == "C"
            assert not writable, f"{name}: writable global {sym} in {section}"
    external = undefined - own
    assert external <= ALLOWED_UNDEFINED, external - ALLOWED_UNDEFINED
    for src in CORE_SOURCES:
        assert "fmu.h" not in (SRC / src).read_text() and "fmi2" not in (SRC / src).read_text()


def abs_sequence(n: int) -> list[list[float]]:
    """Sensor rows of an ABS-like stop: front wheels cycle into lock and back."""
    rows = []
    for k in range(n):
        t = k * 0.001
        v = 22.0 - 10.0 * t
        cyc = (t % 0.1) / 0.1
        s = 0.03 + 0.3 * cyc if cyc < 0.8 else 0.27 - 1.2 * (cyc - 0.8)
        slips = (s, 0.7 * s, 0.04, 0.05)
        pm = min(1.0, t / 0.03) * 90 * BAR
        rows.append(
            [v * (1 - si) / R for si in slips] + [-10.0] + [pm * (0.6 + 0.2 * math.sin(30 * t + i)) for i in range(4)]
        )
        rows[-1].append(pm)
    return rows


def run_core(core: Core, rows: list[list[float]]) -> list[list[float]]:
    res = []
    for i, r in enumerate(rows):
        core.set_inputs(r[0:4], r[4], r[5:9], r[9])
        if i == 0:
            core.init()
        o = core.step()
        res.append(
            list(o.u_valve) + [o.v_ref] + [x for w in range(4) for x in (o.slip[w], o.p_ref[w], float(o.active[w]))]
        )
    return res


@pytest.mark.parametrize("algorithm", [1, 2, 3, 4])
def test_standalone_program_matches_library(tmp_path: Path, algorithm: int) -> None:
    exe = tmp_path / "abs_replay"
    res = subprocess.run(
        ["gcc", *CFLAGS, f"-I{SRC}", "-o", str(exe), str(ROOT / "tests" / "c" / "abs_replay.c")]
        + [str(SRC / f) for f in CORE_SOURCES + MSG_SOURCES]
        + ["-lm"],
        capture_output=True,
        text=True,
    )
    assert res.returncode == 0, res.stderr
    rows = abs_sequence(800)
    text = "\n".join(" ".join(repr(x) for x in r) for r in rows) + "\n"
    out = subprocess.run([str(exe), f"algorithm={algorithm}"], input=text, capture_output=True, text=True, check=True)
    got = [
        [float.fromhex(x) if ("0x" in x or "p" in x) else float(x) for x in line.split()]
        for line in out.stdout.splitlines()
    ]
    ref = run_core(Core(algorithm=algorithm), rows)
    assert got == ref
    assert any(r[7] == 1.0 for r in ref)  # ABS active on the front left at some point
    bad = subprocess.run([str(exe), "algorithm=7"], input="", capture_output=True, text=True)
    assert bad.returncode == 2 and "algorithm" in bad.stderr


def test_instances_do_not_share_state() -> None:
    rows = abs_sequence(400)
    alone = run_core(Core(), rows)
    a, b = Core(), Core(algorithm=3)
    ra, rb = [], []
    for i, r in enumerate(rows):  # interleaved with a different instance
        for core, acc in ((a, ra), (b, rb)):
            core.set_inputs(r[0:4], r[4], r[5:9], r[9])
            if i == 0:
                core.init()
            o = core.step()
            acc.append(
                list(o.u_valve) + [o.v_ref] + [x for w in range(4) for x in (o.slip[w], o.p_ref[w], float(o.active[w]))]
            )
    assert ra == alone


def test_failed_sensor_readings_are_contained() -> None:
    """A NaN wheel speed is treated as the last reading, a NaN accelerometer as 0, a NaN
    caliper pressure as the driver's, a NaN driver pressure as released. Afterwards all
    outputs are finite and the run equals one fed those substitutes."""
    rows = abs_sequence(500)
    bad = [list(r) for r in rows]
    subst = [list(r) for r in rows]
    bad[200][0] = math.nan
    subst[200][0] = rows[199][0]
    bad[250][4] = math.inf
    subst[250][4] = 0.0
    bad[300][6] = math.nan
    subst[300][6] = rows[300][9]
    got, ref = run_core(Core(), bad), run_core(Core(), subst)
    assert got == ref
    assert np.all(np.isfinite(np.array(got)))
    nan_pm = [list(r) for r in rows]
    nan_pm[350][9] = math.nan
    out = run_core(Core(), nan_pm)
    assert out[350][0] == 1.0 and out[350][7] == 0.0  # released: valve passes the driver through
