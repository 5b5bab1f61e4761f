"""Run the project's SSP in independent importers (libcosim through libcosimpy, Ecos through ecospy).

Both importers load fmus/AbsSystem.ssp themselves: its components, connections, parameter bindings and the
FMUs under resources/. Only what the SSP cannot carry comes from here, through each importer's public API,
exactly as the project's master feeds it: the inputs that no SSP connection drives (the driver's
master-cylinder pressure ramp and steering, the road friction inputs mu_* of a uniform road) are set before
every step, and scenario parameters that differ from the SSP's bindings are set as initial values.

Both importers use a fixed-step Jacobi scheme: every FMU steps [t_k, t_k+1] with the inputs transferred after
the previous step, so the plant applies on [t_k, t_k+1] the valve commands the controller computed from the
samples at t_(k-1). That is the project's master with one extra sample of ECU delay
(`sensors.ecu_delay_samples = 1`); with that setting the master and the importers run the same discrete
system and must agree closely.

Recorded rows follow the master's result convention (co_sim/master.py): row k holds t_k, the plant's outputs
at t_k, the controller's outputs from its step starting at t_k, and the inputs each FMU used on [t_k, t_k+1].
"""

from __future__ import annotations

import math
import os
import tempfile
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from fmpy import read_model_description
from lxml import etree

W = ("fl", "fr", "rl", "rr")
# Signals compared in the band: everything the KPIs use plus the main states and controller outputs.
# Lateral signals are left out: in a straight, symmetric stop they are numerical noise around zero
# (their KPIs, yaw and lateral deviation, are compared with absolute floors instead).
PHYSICAL = (["plant.v_x", "plant.s", "plant.a_x", "plant.p_master", "abs.v_ref"]
            + [f"plant.{q}_{w}" for q in ("omega", "slip", "p", "Fx", "Fz", "mu_peak", "slip_peak") for w in W]
            + [f"abs.{q}_{w}" for q in ("slip_est", "p_ref", "abs_active") for w in W])
KPIS = ("stopping_distance_m", "stopping_time_s", "mean_decel_mps2", "adhesion_utilisation", "combined_utilisation",
        "slip_rms_error", "wheel_lock_time_s", "yaw_deviation_deg", "yaw_angle_deg", "sideslip_max_deg",
        "lateral_deviation_m", "valve_switches")
CONTINUOUS_KPIS = tuple(k for k in KPIS if k != "valve_switches")
NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
Value = float | int | bool | str


@dataclass
class SspComponent:
    name: str
    source: str
    md: object
    bindings: dict[str, Value] = field(default_factory=dict)

    def var(self, name: str):
        return next(v for v in self.md.modelVariables if v.name == name)


@dataclass
class SspSystem:
    path: Path
    components: dict[str, SspComponent]
    connections: list[tuple[str, str, str, str]]  # (src comp, src var, dst comp, dst var)
    parameter_sets: set[str] = field(default_factory=set)  # names of the inline ssv:ParameterSets

    def unconnected_inputs(self, comp: str) -> list[str]:
        driven = {dv for _, _, dc, dv in self.connections if dc == comp}
        return [v.name for v in self.components[comp].md.modelVariables
                if v.causality == "input" and v.name not in driven]


def _value(el) -> Value:
    kind, text = etree.QName(el).localname, el.get("value")
    if kind == "Real":
        return float(text)
    if kind == "Integer":
        return int(text)
    if kind == "Boolean":
        return text in ("true", "1")
    return text


def read_ssp(path: str | os.PathLike) -> SspSystem:
    """Parse the SSD with lxml (independently of co_sim's reader) and read each FMU's model description."""
    path = Path(path)
    with zipfile.ZipFile(path) as zf, tempfile.TemporaryDirectory(prefix="ssp_") as tmpdir:
        tmp = Path(tmpdir)
        root = etree.fromstring(zf.read("SystemStructure.ssd"))
        comps = {}
        sets = {ps.get("name") for ps in root.iterfind(".//ssv:ParameterSet", NS)}
        for c in root.iterfind(".//ssd:Elements/ssd:Component", NS):
            src = c.get("source")
            fmu = tmp / Path(src).name
            fmu.write_bytes(zf.read(src))
            bindings = {p.get("name"): _value(p[0]) for p in c.iterfind(".//ssv:Parameter", NS)}
            comps[c.get("name")] = SspComponent(c.get("name"), src, read_model_description(str(fmu)), bindings)
    conns = [(k.get("startElement"), k.get("startConnector"), k.get("endElement"), k.get("endConnector"))
             for k in root.iterfind(".//ssd:Connections/ssd:Connection", NS)]
    return SspSystem(path, comps, conns, sets)


@dataclass
class Stimulus:
    """What the importer gets besides the SSP: per-step inputs and initial values (by component, variable)."""
    inputs: dict[tuple[str, str], Callable[[float], float]]
    initial: dict[tuple[str, str], Value]
    h: float
    steps: int


def stimulus_from_scenario(scn, ssp: SspSystem, steps: int) -> Stimulus:
    """The master's external inputs and parameter choices for scenario `scn` (a co_sim Scenario)."""
    road = scn.road.compile(scn.tire_model, scn.road_reference)
    if not road.uniform:
        raise ValueError(f"{scn.path}: the importer comparison feeds a uniform road only (mu from the road map "
                         "at each contact patch needs the master's road model)")
    mu = float(road.left[0])
    drv = scn.driver
    inputs: dict[tuple[str, str], Callable[[float], float]] = {}
    for comp in ("plant", "abs"):
        for n in ssp.unconnected_inputs(comp):
            if n == "p_master":
                inputs[(comp, n)] = drv.p_master
            elif n == "steer":
                inputs[(comp, n)] = drv.steer_at
            elif n.startswith("mu_"):
                inputs[(comp, n)] = lambda t, m=mu: m
    initial: dict[tuple[str, str], Value] = {}
    for comp, values in scn.parameters.items():
        c = ssp.components[comp]
        for name, value in values.items():
            if name in c.bindings:
                same = c.bindings[name] == value
            else:
                start = c.var(name).start
                same = start is not None and _same_start(c.var(name), start, value)
            if not same:
                initial[(comp, name)] = value
    return Stimulus(inputs, initial, scn.step, steps)


def _same_start(v, start: str, value: Value) -> bool:
    if v.type == "Boolean":
        return (start in ("true", "1")) == bool(value)
    if v.type in ("Integer", "Enumeration"):
        return int(start) == int(value)
    if v.type == "Real":
        return float(start) == float(value)
    return start == value


def _columns(ssp: SspSystem) -> list[tuple[str, str, str, str]]:
    """(component, variable, type, role) for every input and output of every component.

    role: "state" (a continuous output, a value at a time point), "sample" (a discrete output, computed in the
    step that starts at a communication point), "conn" (an input driven by an SSP connection), "fed" (an
    input set from here)."""
    cols = []
    for comp, c in ssp.components.items():
        free = set(ssp.unconnected_inputs(comp))
        for v in c.md.modelVariables:
            if v.causality in ("input", "output") and v.type in ("Real", "Integer", "Boolean"):
                if v.causality == "output":
                    role = "state" if v.variability == "continuous" else "sample"
                else:
                    role = "fed" if v.name in free else "conn"
                cols.append((comp, v.name, v.type, role))
    return cols


def _row_of(role: str, k: int, transferred: bool) -> int:
    """Row of a value observed after step k (see the module docstring).

    After step k the continuous outputs (the plant's) are those at t_(k+1); the discrete ones (the controller's
    and the driver's) come from the step starting at t_k. Connected inputs: Ecos has already set the
    transferred values for the next step (`transferred`); libcosim sets them at the start of the next step, so
    it still reports those used on [t_k, t_(k+1)]. Inputs set from here are those used on [t_k, t_(k+1)]."""
    if role == "state" or (role == "conn" and transferred):
        return k + 1
    return k


def _to_struct(names: list[str], rec: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(rec).view(np.dtype([(n, "f8") for n in names])).reshape(len(rec))


def run_libcosim(ssp_path: str | os.PathLike, stim: Stimulus) -> np.ndarray:
    """Run the SSP in libcosim (OSP), rows 1..steps (row 0 is not observable before the first step)."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    ssp = read_ssp(ssp_path)
    ex = CosimExecution.from_ssp_file(str(ssp_path), step_size=int(round(stim.h * 1e9)))
    assert ex is not None
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    man = CosimManipulator.create_override()
    ex.add_manipulator(man)
    idx = {s.name.decode(): s.index for s in ex.slave_infos()}
    vref = {c: {v.name.decode(): v.reference for v in ex.slave_variables(i)} for c, i in idx.items()}
    for (comp, name), value in stim.initial.items():
        typ = ssp.components[comp].var(name).type
        f = {"Real": ex.real_initial_value, "Integer": ex.integer_initial_value,
             "Boolean": ex.boolean_initial_value, "String": ex.string_initial_value}[typ]
        f(idx[comp], vref[comp][name], {"Real": float, "Integer": int, "Boolean": bool}.get(typ, str)(value))
    cols = _columns(ssp)
    names = ["time"] + [f"{c}.{n}" for c, n, _, _ in cols]
    rec = np.full((stim.steps + 1, len(names)), np.nan)
    rec[:, 0] = stim.h * np.arange(stim.steps + 1)
    groups: dict[tuple[str, str], list[tuple[int, int, str]]] = {}
    for j, (c, n, typ, role) in enumerate(cols, start=1):
        groups.setdefault((c, typ), []).append((j, vref[c][n], role))
    readers = {"Real": obs.last_real_values, "Integer": obs.last_integer_values, "Boolean": obs.last_boolean_values}
    feeds = [(idx[c], vref[c][n], f) for (c, n), f in stim.inputs.items()]
    for k in range(stim.steps):
        t = k * stim.h
        for slave, vr, f in feeds:
            man.slave_real_values(slave, [vr], [float(f(t))])
        if not ex.step():
            raise RuntimeError(f"libcosim: step {k} (t = {t:g} s) failed")
        for (c, typ), items in groups.items():
            values = readers[typ](idx[c], [vr for _, vr, _ in items])
            for (j, _, role), val in zip(items, values, strict=True):
                r = _row_of(role, k, transferred=False)
                if r <= stim.steps:
                    rec[r, j] = float(val)
    return _to_struct(names, rec[1:stim.steps])


def run_ecos(ssp_path: str | os.PathLike, stim: Stimulus) -> np.ndarray:
    """Run the SSP in Ecos (ecospy), rows 1..steps-1 (same rows as run_libcosim)."""
    from ecospy import EcosLib, EcosSimulation

    EcosLib.set_log_level("err")
    ssp = read_ssp(ssp_path)
    cols = _columns(ssp)
    names = ["time"] + [f"{c}.{n}" for c, n, _, _ in cols]
    rec = np.full((stim.steps + 1, len(names)), np.nan)
    rec[:, 0] = stim.h * np.arange(stim.steps + 1)
    # Ecos applies the SSP's parameter set at init, over values set before: parameters the SSP binds get
    # their scenario values in a copy of the SSP, the others are set before init
    bound = {k: v for k, v in stim.initial.items() if k[1] in ssp.components[k[0]].bindings}
    tmp = tempfile.TemporaryDirectory(prefix="ecos_ssp_")
    if bound:
        ssp_path = with_bindings(Path(ssp_path), bound, Path(tmp.name) / "variant.ssp")
    sim = EcosSimulation(ssp_path=str(ssp_path), step_size=stim.h)
    try:
        setters = {"Real": sim.set_real, "Integer": sim.set_integer, "Boolean": sim.set_bool,
                   "String": sim.set_string}
        for (comp, name), value in stim.initial.items():
            if (comp, name) in bound:
                continue
            typ = ssp.components[comp].var(name).type
            setters[typ](f"{comp}::{name}", {"Real": float, "Integer": int, "Boolean": bool}.get(typ, str)(value))
        getters = {"Real": sim.get_real, "Integer": sim.get_integer, "Boolean": sim.get_bool}
        ids = [(j, f"{c}::{n}", getters[typ], role) for j, (c, n, typ, role) in enumerate(cols, start=1)]
        feeds = [(f"{c}::{n}", f) for (c, n), f in stim.inputs.items()]
        # Ecos merges the inline parameter sets of all components by their ssv:ParameterSet name and
        # applies one named set at init (none without a name): the SSP must use a single name.
        if len(ssp.parameter_sets) > 1:
            names = ", ".join(sorted(ssp.parameter_sets))
            raise RuntimeError(f"ecos applies one named parameter set at init, but {ssp_path} has "
                               f"{len(ssp.parameter_sets)} differently named ones ({names}): "
                               "give every component's inline ssv:ParameterSet the same name")
        pset = next(iter(ssp.parameter_sets), None)
        if not sim.init(parameter_set=pset):
            raise RuntimeError(f"ecos: initialisation failed: {EcosLib.get_last_error()}")
        for k in range(stim.steps):
            t = k * stim.h  # from the step index, as the master: Ecos itself accumulates t += h
            for ident, f in feeds:
                sim.set_real(ident, float(f(t)))
            sim.step()
            for j, ident, get, role in ids:
                r = _row_of(role, k, transferred=True)
                if r <= stim.steps:
                    rec[r, j] = float(get(ident))
        sim.terminate()
    finally:
        sim.free()
        tmp.cleanup()
    return _to_struct(names, rec[1:stim.steps])


def with_bindings(ssp_path: Path, values: dict[tuple[str, str], Value], out: Path) -> Path:
    """A copy of the SSP with the given bound parameters' values replaced (edited with lxml)."""
    import io

    with zipfile.ZipFile(ssp_path) as zin, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zout:
        root = etree.fromstring(zin.read("SystemStructure.ssd"))
        for (comp, name), value in values.items():
            (c,) = root.xpath(f".//ssd:Component[@name='{comp}']", namespaces=NS)
            (par,) = c.xpath(f".//ssv:Parameter[@name='{name}']", namespaces=NS)
            typ = etree.QName(par[0]).localname
            par[0].set("value", ("true" if value else "false") if typ == "Boolean" else
                       str(int(value)) if typ == "Integer" else repr(float(value)) if typ == "Real" else str(value))
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "SystemStructure.ssd":
                buf = io.BytesIO()
                etree.ElementTree(root).write(buf, xml_declaration=True, encoding="UTF-8")
                data = buf.getvalue()
            zout.writestr(item, data)
    return out


# ------------------------------------------------------------------ comparison
def signal_map(data: np.ndarray) -> dict[str, np.ndarray]:
    return {n: np.asarray(data[n], dtype=float) for n in data.dtype.names}


def common(a: np.ndarray, b: np.ndarray, names: list[str] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Both results on their common rows (same time grid) and columns."""
    ta, tb = np.asarray(a["time"]), np.asarray(b["time"])
    t0, t1 = max(ta[0], tb[0]), min(ta[-1], tb[-1])
    ma = (ta >= t0 - 1e-12) & (ta <= t1 + 1e-12)
    mb = (tb >= t0 - 1e-12) & (tb <= t1 + 1e-12)
    cols = names or [n for n in a.dtype.names if n in b.dtype.names]
    if "time" not in cols:
        cols = ["time"] + cols
    dt = np.dtype([(n, "f8") for n in cols])
    out = []
    for arr, m in ((a, ma), (b, mb)):
        s = np.zeros(int(m.sum()), dtype=dt)
        for n in cols:
            s[n] = np.asarray(arr[n], dtype=float)[m]
        out.append(s)
    if len(out[0]) != len(out[1]) or not np.allclose(out[0]["time"], out[1]["time"], rtol=0, atol=1e-9):
        raise ValueError("the two results do not share a time grid")
    return out[0], out[1]


def outlier_fractions(res: np.ndarray, ref: np.ndarray, names: list[str]) -> dict[str, float]:
    """fmpy's band comparison per signal: fraction of samples of `res` outside the band around `ref`."""
    from fmpy.util import validate_signal

    out = {}
    for n in names:
        _, _, _, o = validate_signal(t=np.asarray(res["time"]), y=np.asarray(res[n], dtype=float),
                                     t_ref=np.array(ref["time"]), y_ref=np.asarray(ref[n], dtype=float))
        out[n] = float(np.mean(o))
    return out


def max_relative_deviation(res: np.ndarray, ref: np.ndarray) -> dict[str, float]:
    """Per signal: max |res - ref| over the common rows, relative to the reference's range (or magnitude)."""
    out = {}
    for n in ref.dtype.names[1:]:
        y, r = np.asarray(res[n], dtype=float), np.asarray(ref[n], dtype=float)
        span = float(np.ptp(r)) or max(float(np.max(np.abs(r))), 1.0)
        out[n] = float(np.max(np.abs(y - r))) / span
    return out


def kpi_differences(a: dict[str, object], b: dict[str, object], names: tuple[str, ...]) -> dict[str, float]:
    """Relative difference |a - b| / max(|b|, floor) per KPI.

    The floors make 1 % of them an absolute tolerance for KPIs that are near zero in a straight stop:
    0.01 deg of yaw and of sideslip, 1 mm of lateral deviation, 1 ms (one sample) of wheel lock, 1e-4 of slip RMS
    error."""
    floor = {"yaw_deviation_deg": 1.0, "yaw_angle_deg": 1.0, "sideslip_max_deg": 1.0, "lateral_deviation_m": 0.1,
             "wheel_lock_time_s": 0.1, "slip_rms_error": 0.01}
    out = {}
    for n in names:
        x, y = float(a[n]), float(b[n])
        if math.isnan(x) and math.isnan(y):
            out[n] = 0.0
            continue
        out[n] = abs(x - y) / max(abs(y), floor.get(n, 1e-12))
    return out


def main(argv: list[str] | None = None) -> int:
    """Print the agreement figures of both importers with the master for one scenario."""
    import argparse
    import time

    from co_sim import master
    from co_sim.kpi import compute_kpis
    from co_sim.scenario import load_scenario

    root = Path(__file__).resolve().parents[2]
    ap = argparse.ArgumentParser(description="run the SSP in libcosim and Ecos and compare with co_sim's master")
    ap.add_argument("--ssp", default=str(root / "fmus" / "AbsSystem.ssp"))
    ap.add_argument("--scenario", default=str(root / "scenarios" / "default.toml"))
    a = ap.parse_args(argv)
    refs = {}
    for delay in (0, 1):
        scn = load_scenario(a.scenario, {"system": a.ssp, "sensors.ecu_delay_samples": delay})
        refs[delay] = master.run(scn).data
    ssp = read_ssp(a.ssp)
    stim = stimulus_from_scenario(scn, ssp, len(refs[1]))
    print(f"{a.ssp}: {len(refs[1])} samples of {stim.h:g} s; fed inputs {sorted(f'{c}.{n}' for c, n in stim.inputs)}")
    results = {}
    for name, fn in (("libcosim", run_libcosim), ("ecos", run_ecos)):
        t0 = time.perf_counter()
        try:
            results[name] = fn(a.ssp, stim)
        except Exception as e:
            print(f"{name}: FAILED: {e}")
            continue
        print(f"{name}: {time.perf_counter() - t0:.2f} s wall")
    pairs = [(n, f"master (ECU delay {d})", results[n], refs[d][1:]) for n in results for d in (1, 0)]
    if len(results) == 2:
        pairs.append(("libcosim", "ecos", results["libcosim"], results["ecos"]))
    for an, bn, ra, rb in pairs:
        x, y = common(ra, rb)
        frac = outlier_fractions(x, y, PHYSICAL)
        dev = max_relative_deviation(x[["time"] + PHYSICAL], y[["time"] + PHYSICAL])
        ka, kb = compute_kpis(signal_map(x)), compute_kpis(signal_map(y))
        diff = kpi_differences(ka, kb, KPIS)
        worst = max(dev, key=dev.get)
        print(f"\n{an} vs {bn}: band outliers max {max(frac.values()):.4f} ({max(frac, key=frac.get)}); "
              f"max deviation / range {dev[worst]:.2e} ({worst}); v_x {dev['plant.v_x']:.2e}, "
              f"p_fl {dev['plant.p_fl']:.2e}")
        for k in KPIS:
            print(f"  {k:22s} {float(ka[k]):12.6g} {float(kb[k]):12.6g}  rel diff {diff[k]:.2e}")
    return 0


if __name__ == "__main__":
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
    raise SystemExit(main())
