"""The ABS core on its ECU (issue 17): the float build cross-compiled for a Cortex-M4F, checked and
replayed under QEMU against the double build.

* `build_core`: the core's objects for the Cortex-M4F (arm-none-eabi-gcc, single-precision FPU,
  -Wdouble-promotion -Werror, -fstack-usage, -fcallgraph-info);
* `helper_calls`: the software floating-point helpers the objects call (`__aeabi_d*`, `__aeabi_f2d`,
  `__aeabi_d2f` must be none), read with arm-none-eabi-nm and counted per call site with objdump;
* `footprint`: code (text + rodata) and RAM (the structs an ECU keeps: parameters, state, inputs,
  outputs) and the worst stack path of abs_step and abs_init from the call graph;
* `record`: controller inputs of co_sim runs (the master's recording of the `abs` component);
* `replay`: the double core on the host and the float core under qemu-system-arm (mps2-an386,
  newlib semihosting) on the same inputs, compared sample by sample.

`python tests/support/ecu_target.py` (make ecu) prints the report and fails on a helper or a missed
comparison bound; tests/c_units/test_ecu.py runs the same checks.
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from co_sim.signals import WHEELS  # noqa: E402
from fmu_build import make_flags  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
SRC = ROOT / "src" / "controller_c"
ECU = SRC / "ecu"
CORE = ["abs_core.c", "abs_estimator.c", "abs_fuzzy.c", "abs_peak.c", "abs_slipctl.c"]
ARM_CC = "arm-none-eabi-gcc"
QEMU = "qemu-system-arm"
ARM_FLAGS = ["-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16", "-std=c99", "-O2", "-Wall",
             "-Wextra", "-Wpedantic", "-Wdouble-promotion", "-Wfloat-conversion", "-Werror", "-DABS_REAL_FLOAT"]
HOST_FLAGS = [*make_flags(), *make_flags("CFLAGS_AbsController")]  # the project's (mk/cflags.mk)
FORBIDDEN = re.compile(r"^__aeabi_(d\w+|f2d|d2f)$")
# the recorded cases: the default stop, a friction jump, a split (as in the README's ECU section)
CASES = {"default": "scenarios/default.toml", "jump_high_low": "scenarios/jump_high_low.toml",
         "split_mu": "scenarios/split_mu.toml"}
INPUTS = [f"omega_{w}" for w in WHEELS] + ["a_x"] + [f"p_{w}" for w in WHEELS] + ["p_master", "yaw_rate", "a_y",
                                                                                  "steer"]
NAME_LEN = 48   # ecu_replay.c's ECU_NAME_LEN
NOUT = 21       # u_valve[4] v_ref slip[4] p_ref[4] active[4] s_tgt[4]
# the same valve command: signed duties (apply +, hold 0, dump -) within one step of a 10-bit PWM, the
# resolution the valve driver has; a command below one step is a hold there. Issue 17's 99.9 % holds
# for each case. The inner loop's dead zone is continuous at its edge (abs_inner_step), so the float
# rounding of the slip (about 1e-7), integrated open loop into p_ref differences of up to about 1 kPa,
# moves a command by pd_kp times that (5e-4 at most), not from hold to a 1 % duty: the recordings of
# this build agree in every sample, the largest difference half a step.
VALVE_TOL = 1.0 / 1024.0
SLIP_TOL = 1e-4
VALVE_SHARE = 0.999
VALVE_SHARE_CASE = 0.999
# PEAK: the valve bounds hold on the fixed slip target. With the online peak search (the default) the
# target is a state of its own, and its float rounding (1e-7) is integrated by the slip controller in an
# open-loop replay with no plant to correct it: p_ref drifts by mbar and flips the inner loop's hold band
# (valve commands are then reported, not bounded); the search itself must agree within TGT_TOL.
TGT_TOL = 1e-4


class EcuError(RuntimeError):
    """A check of the ECU build failed."""


def toolchain_missing() -> str | None:
    """Why the ECU checks cannot run here, or None."""
    for tool in (ARM_CC, "arm-none-eabi-nm", "arm-none-eabi-objdump", QEMU):
        if shutil.which(tool) is None:
            return f"{tool} not found (Debian: gcc-arm-none-eabi, libnewlib-arm-none-eabi, qemu-system-arm)"
    return None


def _run(cmd: list[str], cwd: Path | None = None) -> str:
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=cwd)
    if res.returncode != 0:
        raise EcuError(f"{' '.join(cmd[:3])} ... failed:\n{res.stdout}{res.stderr}")
    return res.stdout


def build_core(out: Path) -> list[Path]:
    """The float core's objects for the Cortex-M4F, with .su and .ci files beside them."""
    out = out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    objs = []
    for c in CORE:
        o = out / c.replace(".c", ".o")
        _run([ARM_CC, *ARM_FLAGS, "-fstack-usage", "-fcallgraph-info", f"-I{SRC}", "-c", str(SRC / c), "-o", str(o)],
             cwd=out)
        objs.append(o)
    return objs


def helper_calls(objs: list[Path]) -> dict[str, int]:
    """Run-time helpers (__aeabi_*) the objects need, with their number of call sites."""
    undefined = set()
    for o in objs:
        for line in _run(["arm-none-eabi-nm", "-u", str(o)]).splitlines():
            sym = line.split()[-1]
            if sym.startswith("__aeabi_"):
                undefined.add(sym)
    calls = dict.fromkeys(sorted(undefined), 0)
    for o in objs:   # one call or tail call relocation per call site
        dis = _run(["arm-none-eabi-objdump", "-dr", str(o)])
        for m in re.finditer(r"R_ARM_THM_(?:CALL|JUMP24)\s+(__aeabi_\w+)", dis):
            calls[m.group(1)] = calls.get(m.group(1), 0) + 1
    return calls


def forbidden(calls: dict[str, int]) -> list[str]:
    return [s for s in calls if FORBIDDEN.match(s)]


@dataclass
class Footprint:
    code: int                 # text + rodata of the core's objects [B]
    ram: dict[str, int]       # sizeof of the structs an ECU keeps [B]
    stack: dict[str, tuple[int, list[str]]]   # entry -> (worst path bytes, the path)
    external: list[str]       # functions called without a stack figure (libc/libm)


def _sizes(out: Path) -> dict[str, int]:
    """sizeof of the core's structs on the target, read from a probe object's symbol sizes."""
    probe = out / "sizes.c"
    probe.write_text('#include "abs_core.h"\nchar params[sizeof(AbsParams)], state[sizeof(AbsState)], '
                     "inputs[sizeof(AbsInputs)], outputs[sizeof(AbsOutputs)];\n")
    obj = out / "sizes.o"
    _run([ARM_CC, *ARM_FLAGS, "-fno-common", f"-I{SRC}", "-c", str(probe), "-o", str(obj)])
    sizes = {}
    for line in _run(["arm-none-eabi-nm", "-S", str(obj)]).splitlines():
        parts = line.split()
        if len(parts) == 4:
            sizes[parts[3]] = int(parts[1], 16)
    return sizes


def _call_graph(out: Path) -> tuple[dict[str, int], dict[str, set[str]]]:
    """Frame sizes (.su) and call edges (.ci) of the compiled core."""
    frames: dict[str, int] = {}
    for su in out.glob("abs_*.su"):
        for line in su.read_text().splitlines():
            loc, size, kind = line.split("\t")
            if kind.strip() not in ("static", "bounded"):
                raise EcuError(f"{su.name}: {loc} has a {kind.strip()} stack frame")
            frames[loc.rsplit(":", 1)[-1]] = int(size)
    edges: dict[str, set[str]] = {}
    for ci in out.glob("abs_*.ci"):
        text = ci.read_text()
        for m in re.finditer(r'edge:\s*\{\s*sourcename:\s*"([^"]+)"\s*targetname:\s*"([^"]+)"', text):
            # a static function's node is titled "file:name"
            edges.setdefault(m.group(1).rsplit(":", 1)[-1], set()).add(m.group(2).rsplit(":", 1)[-1])
    return frames, edges


def _worst(fn: str, frames: dict[str, int], edges: dict[str, set[str]], seen: tuple[str, ...],
           external: set[str]) -> tuple[int, list[str]]:
    if fn in seen:
        raise EcuError(f"recursion through {' -> '.join((*seen, fn))}")
    if fn not in frames:
        external.add(fn)
        return 0, [fn]
    best: tuple[int, list[str]] = (0, [])
    for callee in sorted(edges.get(fn, ())):
        best = max(best, _worst(callee, frames, edges, (*seen, fn), external), key=lambda b: b[0])
    return frames[fn] + best[0], [fn, *best[1]]


def footprint(objs: list[Path], out: Path) -> Footprint:
    code = 0
    for line in _run(["arm-none-eabi-size", *map(str, objs)]).splitlines()[1:]:
        text, data, bss = (int(x) for x in line.split()[:3])
        if data or bss:
            raise EcuError(f"{line.split()[-1]}: {data} B .data, {bss} B .bss: the core keeps no globals")
        code += text
    frames, edges = _call_graph(out)
    external: set[str] = set()
    stack = {fn: _worst(fn, frames, edges, (), external) for fn in ("abs_step", "abs_init", "abs_param_set")}
    return Footprint(code, _sizes(out), stack, sorted(external))


# ---------------------------------------------------------------- recording and replay
def record(case: str, out: Path, peak: bool = False) -> Path:
    """The `abs` component's inputs and parameters of one co_sim run, and its recorded outputs.
    peak: the controller's default, the online peak search on; else the fixed slip target (see PEAK)."""
    from co_sim.cli import _run_scenario
    from co_sim.scenario import load_scenario

    over = {} if peak else {"parameters.abs.tgt_peak": False}
    res = _run_scenario(str(ROOT / CASES[case]), {"output.signals": ["abs.*"], **over})
    d = out / (case + ("_peak" if peak else ""))
    d.mkdir(parents=True, exist_ok=True)
    cols = [f"abs.{n}" for n in INPUTS]
    np.save(d / "inputs.npy", np.column_stack([res.data[c] for c in cols]).astype(np.float64))
    np.save(d / "cosim_u_valve.npy", np.column_stack([res.data[f"abs.u_valve_{w}"] for w in WHEELS]))
    scn = load_scenario(ROOT / CASES[case], over)   # the controller's parameters as the run set them
    params = {k: float(v) for k, v in scn.parameters["abs"].items() if isinstance(v, (int, float, bool))}
    (d / "params.txt").write_text("".join(f"{k} {v!r}\n" for k, v in params.items()))
    return d


def _write_inputs(d: Path, work: Path, dtype: type, sensor_float: bool = True) -> None:
    """Inputs and parameters for a replay in `dtype`; `sensor_float`: the recorded values as the ECU
    senses them, in float (the double build then gets the same numbers)."""
    work.mkdir(parents=True, exist_ok=True)
    x = np.load(d / "inputs.npy")
    (x.astype(np.float32) if sensor_float else x).astype(dtype).tofile(work / "inputs.bin")
    with open(work / "params.bin", "wb") as f:
        for line in (d / "params.txt").read_text().splitlines():
            name, value = line.split()
            f.write(name.encode().ljust(NAME_LEN, b"\0")[:NAME_LEN])
            f.write(np.array([float(value)], dtype=dtype).tobytes())


def build_replays(out: Path) -> tuple[Path, Path]:
    """ecu_replay.c for the host (double) and for the Cortex-M4F (float, newlib semihosting)."""
    out.mkdir(parents=True, exist_ok=True)
    core = [str(SRC / c) for c in CORE]
    host = out / "replay_double"
    _run(["gcc", *HOST_FLAGS, f"-I{SRC}", str(ECU / "ecu_replay.c"), *core, "-o", str(host), "-lm"])
    arm = out / "replay_float.elf"
    _run([ARM_CC, *ARM_FLAGS, "--specs=rdimon.specs", "-T", str(ECU / "mps2_an386.ld"), f"-I{SRC}",
          str(ECU / "ecu_replay.c"), str(ECU / "startup_m4.c"), *core, "-o", str(arm), "-lm"])
    return host, arm


@dataclass
class Comparison:
    case: str
    ticks: int
    valve_identical: float    # share of (tick, wheel) samples with the same command (within VALVE_TOL)
    valve_max: float          # largest duty difference
    valve_exact: float        # ... bit for bit
    slip_max: float           # largest slip difference
    v_ref_max: float          # largest speed estimate difference [m/s]
    active_same: float        # share of samples with the same ABS activity
    cosim_match: float        # double replay against the co-simulation's own commands (recording check)
    stack_measured: int       # the float run's stack below the replay's frame, painted and read back [B]
    tgt_max: float = 0.0      # largest slip target difference
    peak: bool = False        # recorded and replayed with the peak search on


def replay(case: str, rec: Path, host: Path, arm: Path, out: Path) -> Comparison:
    tag = rec.name   # the case, with _peak for the peak-search recording
    wc, wd, wf = out / tag / "double_cosim", out / tag / "double", out / tag / "float"
    _write_inputs(rec, wc, np.float64, sensor_float=False)
    _write_inputs(rec, wd, np.float64)
    _write_inputs(rec, wf, np.float32)
    for w in (wc, wd):
        msg = _run([str(host)], cwd=w)
        if "ticks" not in msg:
            raise EcuError(f"host replay of {case}: {msg}")
    msg = subprocess.run([QEMU, "-M", "mps2-an386", "-cpu", "cortex-m4", "-nographic", "-monitor", "none",
                          "-serial", "none", "-semihosting-config", "enable=on,target=native", "-kernel", str(arm)],
                         cwd=wf, capture_output=True, text=True, timeout=300).stdout
    m = re.search(r"at most (\d+) bytes", msg)
    if "ticks" not in msg or not m:
        raise EcuError(f"QEMU replay of {case}: {msg}")
    yd = np.fromfile(wd / "outputs.bin", dtype=np.float64).reshape(-1, NOUT)
    yf = np.fromfile(wf / "outputs.bin", dtype=np.float32).reshape(-1, NOUT).astype(np.float64)
    if yd.shape != yf.shape or len(yd) != len(np.load(rec / "inputs.npy")):
        raise EcuError(f"{case}: {len(yd)} double and {len(yf)} float ticks")
    du = np.abs(yd[:, 0:4] - yf[:, 0:4])
    same = du <= VALVE_TOL
    # row k of the recording: the inputs of the step whose outputs it holds
    cosim = np.load(rec / "cosim_u_valve.npy")
    yc = np.fromfile(wc / "outputs.bin", dtype=np.float64).reshape(-1, NOUT)
    return Comparison(case, len(yd), float(np.mean(same)), float(np.max(du)), float(np.mean(du == 0.0)),
                      float(np.max(np.abs(yd[:, 5:9] - yf[:, 5:9]))), float(np.max(np.abs(yd[:, 4] - yf[:, 4]))),
                      float(np.mean(yd[:, 13:17] == yf[:, 13:17])),
                      float(np.mean(yc[:, 0:4] == cosim)), int(m.group(1)),
                      float(np.max(np.abs(yd[:, 17:21] - yf[:, 17:21]))), rec.name.endswith("_peak"))


def pooled(cs: list[Comparison]) -> float:
    """Share of identical valve commands over every sample of the cases."""
    return sum(c.valve_identical * c.ticks for c in cs) / sum(c.ticks for c in cs)


def check(c: Comparison) -> list[str]:
    bad = []
    if c.peak:
        if c.tgt_max > TGT_TOL:
            bad.append(f"{c.case} (peak search): slip target differs by up to {c.tgt_max:.3g} (> {TGT_TOL:g})")
    elif c.valve_identical < VALVE_SHARE_CASE:
        bad.append(f"{c.case}: valve commands identical in {c.valve_identical:.4%} of samples "
                   f"(< {VALVE_SHARE_CASE:.1%})")
    if c.slip_max > SLIP_TOL:
        bad.append(f"{c.case}: slip differs by up to {c.slip_max:.3g} (> {SLIP_TOL:g})")
    if c.cosim_match < 1.0:
        bad.append(f"{c.case}: the double replay reproduces the co-simulation's commands in only "
                   f"{c.cosim_match:.4%} of samples (recording misaligned)")
    return bad


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(ROOT / "build" / "ecu"))
    a = ap.parse_args(argv)
    out = Path(a.out).resolve()
    why = toolchain_missing()
    if why:
        print(f"make ecu: {why}", file=sys.stderr)
        return 1
    try:
        objs = build_core(out / "obj")
        calls = helper_calls(objs)
        fp = footprint(objs, out / "obj")
        print("ABS core, float build for Cortex-M4F (-mfpu=fpv4-sp-d16 -mfloat-abi=hard -O2)")
        print(f"  code (text + rodata): {fp.code} B; RAM: " + ", ".join(f"{k} {v} B" for k, v in fp.ram.items())
              + f" (total {sum(fp.ram.values())} B)")
        print("  run-time helpers: " + (", ".join(f"{k} x{v}" for k, v in calls.items()) or "none"))
        for fn, (b, path) in fp.stack.items():
            print(f"  worst stack path of {fn}: {b} B: {' -> '.join(path)}")
        print(f"  called without a stack figure (libc/libm): {', '.join(fp.external) or 'none'}")
        bad = [f"double-precision helper {s} in the float core" for s in forbidden(calls)]
        host, arm = build_replays(out)
        print("  replay on recorded controller inputs, float core under QEMU (mps2-an386) against the double core:")
        cs = []
        for peak in (False, True):
            print("    the online peak search on (the default; valve commands reported, see PEAK):" if peak else
                  "    the fixed slip target (tgt_peak false):")
            for case in CASES:
                c = replay(case, record(case, out / "rec", peak), host, arm, out / "run")
                print(f"    {case:14s} {c.ticks:5d} ticks: valve commands identical {c.valve_identical:.4%} "
                      f"(bit for bit {c.valve_exact:.2%}, max |duty diff| {c.valve_max:.1e}), "
                      f"max |slip diff| {c.slip_max:.2e}, max |v_ref diff| {c.v_ref_max:.2e} m/s, "
                      f"max |slip target diff| {c.tgt_max:.2e}, activity same "
                      f"{c.active_same:.4%}, stack {c.stack_measured} B; double replay = co-simulation "
                      f"{c.cosim_match:.2%}")
                bad += check(c)
                if not peak:
                    cs.append(c)
        n = sum(c.ticks for c in cs)
        print(f"    all cases, fixed slip target: valve commands identical {pooled(cs):.4%} of {n} ticks x 4 wheels")
        if pooled(cs) < VALVE_SHARE:
            bad.append(f"valve commands identical in {pooled(cs):.4%} of all samples (< {VALVE_SHARE:.1%})")
    except EcuError as e:
        print(f"make ecu: {e}", file=sys.stderr)
        return 1
    for b in bad:
        print(f"make ecu: FAILED: {b}", file=sys.stderr)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
