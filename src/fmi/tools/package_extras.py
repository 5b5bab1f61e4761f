"""Adds documentation and reference results to an assembled FMU tree, and lays out a cross-check tree.

    package_extras.py MODEL_IDENTIFIER FMU_DIR
        Called by the Makefile after FMU_DIR (modelDescription.xml, binaries/linux64/<id>.so,
        resources/, sources/) is assembled and before it is zipped. Reads the model's
        src/<part>/doc/reference.toml and src/<part>/doc/model.html and writes
          documentation/index.html, documentation/fmi-ls-ref.html
          extra/org.fmi-standard.fmi-ls-ref/{fmi-ls-manifest.xml, experiments.xml,
              <id>_ref.csv, <id>_ref.opt, <id>_in.csv (when the model has inputs),
              <id>_ref.ssv (when the experiment sets parameters)}
        The reference result comes from this file's own driver of the unzipped binary
        (co_sim.slave on fmpy's FMU2Slave, not fmpy's simulate_fmu), with the
        fmi-cross-check input rules: Real continuous inputs interpolate linearly
        between rows, discrete ones hold.

    package_extras.py cross-check [--fmus DIR] [--out DIR]
        Copies each built FMU and its reference files into
        OUT/fmus/2.0/cs/linux64/<tool>/<version>/<Model>/ (the fmi-cross-check layout).

Model folders are found by `model_identifier` in src/*/doc/reference.toml.
"""

from __future__ import annotations

import argparse
import hashlib
import html
import math
import shutil
import sys
import tomllib
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException

from co_sim.slave import FMU2NamedSlave  # the one FMU wrapper (co_sim is installed into .venv by `make`)

ROOT = Path(__file__).resolve().parents[3]
LS_DIR = "extra/org.fmi-standard.fmi-ls-ref"
LS_VERSION = "1.0.0-alpha.1"
LS_DESCRIPTION = "Layered Standard providing information on related files included in an FMU."
TOOL_ID = "fs-abs-fmi"
MAX_REF_VARS = 10


class ExtrasError(RuntimeError):
    """A bad reference.toml or a failing reference run; the message names file, key and what is allowed."""


# ------------------------------------------------------------------ configuration
@dataclass
class Experiment:
    path: Path
    model: str
    title: str
    description: str
    start: float
    stop: float
    step: float
    rel_tol: float
    output_interval: float
    outputs: list[str]
    parameters: dict[str, object] = field(default_factory=dict)
    input_time: list[float] = field(default_factory=list)
    inputs: dict[str, list[float]] = field(default_factory=dict)


def find_config(model: str, src: Path = ROOT / "src") -> Path:
    """The reference.toml whose model_identifier is `model`."""
    for cfg in sorted(src.glob("*/doc/reference.toml")):
        with open(cfg, "rb") as f:
            try:
                if tomllib.load(f).get("model_identifier") == model:
                    return cfg
            except tomllib.TOMLDecodeError as e:
                raise ExtrasError(f"{cfg}: not valid TOML: {e}") from e
    raise ExtrasError(f"no src/*/doc/reference.toml with model_identifier = \"{model}\"")


def _num(cfg: Path, d: dict, key: str, default: float | None = None, positive: bool = False) -> float:
    v = d.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ExtrasError(f"{cfg}: key '{key}' must be a finite number, got {v!r}")
    if positive and v <= 0:
        raise ExtrasError(f"{cfg}: key '{key}' must be > 0, got {v!r}")
    return float(v)


def load_experiment(cfg: Path, md) -> Experiment:
    """Read and check reference.toml against the model description."""
    with open(cfg, "rb") as f:
        d = tomllib.load(f)
    known = {"model_identifier", "title", "description", "start_time", "stop_time", "step_size",
             "rel_tol", "output_interval", "outputs", "parameters", "inputs"}
    for k in d:
        if k not in known:
            raise ExtrasError(f"{cfg}: unknown key '{k}' (allowed: {', '.join(sorted(known))})")
    by_name = {v.name: v for v in md.modelVariables}
    ex = Experiment(cfg, d["model_identifier"], str(d.get("title", "Reference experiment")),
                    str(d.get("description", "")), _num(cfg, d, "start_time", 0.0),
                    _num(cfg, d, "stop_time"), _num(cfg, d, "step_size", positive=True),
                    _num(cfg, d, "rel_tol", 1e-6, positive=True), 0.0, [])
    ex.output_interval = _num(cfg, d, "output_interval", ex.step, positive=True)
    if ex.stop <= ex.start:
        raise ExtrasError(f"{cfg}: stop_time must be > start_time")
    ratio = ex.output_interval / ex.step
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise ExtrasError(f"{cfg}: output_interval must be a whole multiple of step_size")
    n = (ex.stop - ex.start) / ex.step
    if abs(n - round(n)) > 1e-9 * max(1.0, n):
        raise ExtrasError(f"{cfg}: stop_time - start_time must be a whole multiple of step_size")
    outs = d.get("outputs")
    if not isinstance(outs, list) or not outs or len(outs) > MAX_REF_VARS:
        raise ExtrasError(f"{cfg}: 'outputs' must list 1 to {MAX_REF_VARS} variables (fmi-cross-check rule)")
    for name in outs:
        v = by_name.get(name)
        if v is None or v.type not in ("Real", "Integer", "Boolean"):
            raise ExtrasError(f"{cfg}: outputs: '{name}' is not a Real/Integer/Boolean variable of {md.modelName}")
    ex.outputs = list(outs)
    for name, value in (d.get("parameters") or {}).items():
        v = by_name.get(name)
        if v is None or v.causality != "parameter" or v.variability not in ("fixed", "tunable"):
            raise ExtrasError(f"{cfg}: parameters: '{name}' is not a fixed or tunable parameter of {md.modelName}")
        ex.parameters[name] = value
    inp = d.get("inputs") or {}
    if inp:
        t = inp.get("time")
        if not isinstance(t, list) or len(t) < 2 or any(b <= a for a, b in zip(t, t[1:], strict=False)):
            raise ExtrasError(f"{cfg}: inputs.time must be a strictly increasing list of at least two times")
        ex.input_time = [float(x) for x in t]
        for name, values in inp.items():
            if name == "time":
                continue
            v = by_name.get(name)
            if v is None or v.causality != "input":
                raise ExtrasError(f"{cfg}: inputs: '{name}' is not an input of {md.modelName}")
            if not isinstance(values, list) or len(values) != len(t):
                raise ExtrasError(f"{cfg}: inputs.{name} must have {len(t)} values (one per inputs.time)")
            ex.inputs[name] = [float(x) for x in values]
    missing = [v.name for v in md.modelVariables if v.causality == "input" and v.name not in ex.inputs]
    if ex.inputs and missing:
        raise ExtrasError(f"{cfg}: inputs: no values for {', '.join(missing)} (every input goes into _in.csv)")
    return ex


# ------------------------------------------------------------------ input rules
def input_values(ex: Experiment, md, t: float) -> dict[str, float]:
    """Inputs at communication point t by the fmi-cross-check rules (as fmpy.simulation.Input does)."""
    by_name = {v.name: v for v in md.modelVariables}
    tt = np.asarray(ex.input_time)
    out = {}
    for name, vals in ex.inputs.items():
        v = by_name[name]
        y = np.asarray(vals)
        continuous = v.type == "Real" and v.variability not in ("discrete", "tunable")
        if t <= tt[0]:
            out[name] = float(y[0])
        elif t >= tt[-1]:
            out[name] = float(y[-1])
        elif continuous:  # linear between the neighbouring rows, in the arithmetic fmpy's Input uses
            i1 = int(np.searchsorted(tt, t))
            i0 = i1 - 1
            w0 = (tt[i1] - t) / (tt[i1] - tt[i0])
            out[name] = float(w0 * y[i0] + (1 - w0) * y[i1])
        else:  # hold the last row at or before t (rows within 1e-9 of t count as reached)
            i = int(np.searchsorted(tt, t + 1e-9 * max(1.0, abs(t)), side="right")) - 1
            out[name] = float(y[i])
    return out


# ------------------------------------------------------------------ reference run
def reference_run(fmu_dir: Path, md, ex: Experiment) -> tuple[list[str], np.ndarray]:
    """Drive binaries/linux64/<id>.so in fmu_dir through the experiment; rows = output times."""
    model = md.coSimulation.modelIdentifier
    so = fmu_dir / "binaries" / "linux64" / f"{model}.so"
    slave = FMU2NamedSlave(fmu_dir, md, "reference")

    def log_tail() -> str:
        return "; ".join(f"[{st}] {m}" for st, _, m in list(slave.log)[-5:])

    try:
        slave.instantiate()
    except Exception:  # fmpy: "Failed to instantiate model"
        raise ExtrasError(f"{so}: fmi2Instantiate failed: {log_tail()}") from None

    def checked(call: str, f, *args: object, t: float | None = None) -> object:
        try:
            return f(*args)
        except FMICallException as e:
            when = f" at t = {t:g} s" if t is not None else ""
            raise ExtrasError(f"{model}: reference run ({ex.path}): {call} returned {e.status}{when}: "
                              f"{log_tail()}") from None

    def set_inputs(values: dict[str, object]) -> None:
        for name, value in values.items():
            checked(f"setting {name}", slave.set_value, name, value)

    def read(names: list[str]) -> list[float]:
        return [checked(f"reading {name}", slave.get_value, name) for name in names]

    rows: list[list[float]] = []
    n = int(round((ex.stop - ex.start) / ex.step))
    every = int(round(ex.output_interval / ex.step))
    try:
        checked("fmi2SetupExperiment", slave.setupExperiment, ex.rel_tol, ex.start, ex.stop)
        set_inputs(ex.parameters)
        checked("fmi2EnterInitializationMode", slave.enterInitializationMode)
        set_inputs(input_values(ex, md, ex.start))
        checked("fmi2ExitInitializationMode", slave.exitInitializationMode)
        rows.append([ex.start] + read(ex.outputs))
        for k in range(n):
            t = ex.start + k * ex.step  # as fmpy: t_k = t0 + k h, not accumulated
            set_inputs(input_values(ex, md, t))
            checked("fmi2DoStep", slave.doStep, t, (ex.start + (k + 1) * ex.step) - t, t=t)
            if (k + 1) % every == 0 or k + 1 == n:
                rows.append([ex.start + (k + 1) * ex.step] + read(ex.outputs))
        checked("fmi2Terminate", slave.terminate)
    finally:
        slave.freeInstance()
    return ["time"] + ex.outputs, np.array(rows)


# ------------------------------------------------------------------ files
def _csv(names: list[str], rows: np.ndarray) -> str:
    """fmi-cross-check CSV: comma separated, first column time, quoted variable names."""
    head = ",".join(["time"] + [f'"{n}"' for n in names[1:]])
    lines = [head] + [",".join(repr(float(x)) for x in r) for r in rows]
    return "\n".join(lines) + "\n"


def _opt(ex: Experiment) -> str:
    return (f"StartTime,{ex.start!r}\nStopTime,{ex.stop!r}\nStepSize,{ex.step!r}\nRelTol,{ex.rel_tol!r}\n")


def _ssv(model: str, ex: Experiment, md) -> str:
    by_name = {v.name: v for v in md.modelVariables}
    w = ['<?xml version="1.0" encoding="UTF-8"?>',
         '<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
         f'version="1.0" name={quoteattr(model + "_reference")}>', "  <ssv:Parameters>"]
    for name, value in ex.parameters.items():
        typ = by_name[name].type
        txt = ("true" if value else "false") if typ == "Boolean" else repr(value) if typ == "Real" else str(value)
        w.append(f"    <ssv:Parameter name={quoteattr(name)}><ssv:{typ} value={quoteattr(txt)}/></ssv:Parameter>")
    w += ["  </ssv:Parameters>", "</ssv:ParameterSet>", ""]
    return "\n".join(w)


def _experiments(model: str, ex: Experiment, has_in: bool, has_ssv: bool) -> str:
    w = ['<?xml version="1.0" encoding="UTF-8"?>', "<Experiments>",
         f"  <Experiment name={quoteattr(model + '_reference')} description={quoteattr(ex.title)} "
         f'startTime="{ex.start!r}" stopTime="{ex.stop!r}" stepSize="{ex.step!r}" tolerance="{ex.rel_tol!r}">']
    if has_ssv:
        w.append(f'    <Parameters source="{model}_ref.ssv"/>')
    if has_in:
        w.append(f'    <Stimuli source="{model}_in.csv"/>')
    w += [f'    <References source="{model}_ref.csv"/>', "  </Experiment>", "</Experiments>", ""]
    return "\n".join(w)


def _manifest(related: list[tuple[str, str, str, str, bytes]]) -> str:
    w = ['<?xml version="1.0" encoding="UTF-8"?>',
         '<fmiReferences xmlns:fmi-ls="http://fmi-standard.org/fmi-ls-manifest"',
         '    fmi-ls:fmi-ls-name="org.fmi-standard.fmi-ls-ref"',
         f'    fmi-ls:fmi-ls-version="{LS_VERSION}"',
         f"    fmi-ls:fmi-ls-description={quoteattr(LS_DESCRIPTION)}>"]
    for source, mime, role, desc, content in related:
        digest = hashlib.sha3_256(content).hexdigest()
        w.append(f"  <Related type={quoteattr(mime)} source={quoteattr(source)} role={quoteattr(role)} "
                 f"description={quoteattr(desc)} checksum=\"{digest}\" checksumType=\"SHA3-256\"/>")
    w += ["</fmiReferences>", ""]
    return "\n".join(w)


def _flag(x: object) -> str:
    return "true" if x else "false"


def _fmt(x: object) -> str:
    return "" if x is None else html.escape(str(x))


def variable_table(md) -> str:
    """HTML table of every model variable."""
    cols = ["name", "value reference", "causality", "variability", "type", "unit", "display unit",
            "start", "min", "max", "description"]
    w = ['<table class="vars">', "<tr>" + "".join(f"<th>{c}</th>" for c in cols) + "</tr>"]
    for v in md.modelVariables:
        unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None)
        disp = v.displayUnit or (v.declaredType.displayUnit if v.declaredType is not None else None)
        cells = [v.name, v.valueReference, v.causality, v.variability, v.type, unit, disp, v.start, v.min, v.max,
                 v.description]
        w.append(f'<tr id="var-{html.escape(v.name)}">' + "".join(f"<td>{_fmt(x)}</td>" for x in cells) + "</tr>")
    w.append("</table>")
    return "\n".join(w)


def unit_table(md) -> str:
    w = ['<table class="units">', "<tr><th>unit</th><th>SI base</th><th>display units (factor, offset)</th></tr>"]
    for u in md.unitDefinitions:
        base = u.baseUnit
        exps = []
        if base is not None:
            for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad"):
                e = getattr(base, k, 0)
                if e:
                    exps.append(f"{k}^{e}")
        disp = ", ".join(f"{d.name} ({d.factor:g}, {d.offset:g})" for d in u.displayUnits)
        w.append(f"<tr><td>{_fmt(u.name)}</td><td>{_fmt(' '.join(exps) or '1')}</td><td>{_fmt(disp)}</td></tr>")
    w.append("</table>")
    return "\n".join(w)


_STYLE = ("body{font-family:sans-serif;max-width:75em;margin:2em auto;line-height:1.4}"
          "table{border-collapse:collapse;font-size:90%}td,th{border:1px solid #bbb;padding:2px 6px;"
          "vertical-align:top}th{background:#eee}code{background:#f4f4f4}")


def index_html(md, ex: Experiment, narrative: str, has_in: bool) -> str:
    model = md.coSimulation.modelIdentifier
    caps = md.coSimulation
    de = md.defaultExperiment
    counts: dict[str, int] = {}
    for v in md.modelVariables:
        counts[v.causality] = counts.get(v.causality, 0) + 1
    summary = ", ".join(f"{n} {c}" for c, n in sorted(counts.items()))
    ref = f"../{LS_DIR}"
    files = [f'<li><a href="{ref}/{model}_ref.csv">{model}_ref.csv</a>: reference result '
             f'({", ".join(ex.outputs)})</li>',
             f'<li><a href="{ref}/{model}_ref.opt">{model}_ref.opt</a>: start, stop, step size, '
             'relative tolerance</li>']
    if has_in:
        files.append(f'<li><a href="{ref}/{model}_in.csv">{model}_in.csv</a>: input signals (linear between rows '
                     "for continuous Real inputs, held for discrete ones)</li>")
    if ex.parameters:
        files.append(f'<li><a href="{ref}/{model}_ref.ssv">{model}_ref.ssv</a>: parameters of the experiment: '
                     + html.escape(", ".join(f"{k} = {v}" for k, v in ex.parameters.items())) + "</li>")
    files.append(f'<li><a href="{ref}/experiments.xml">experiments.xml</a> and '
                 f'<a href="{ref}/fmi-ls-manifest.xml">fmi-ls-manifest.xml</a>: FMI-LS-REF manifest</li>')
    de_txt = "none" if de is None else (f"start {de.startTime}, stop {de.stopTime}, step {de.stepSize}, "
                                        f"tolerance {de.tolerance}")
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(md.modelName)}</title>
<style>{_STYLE}</style></head><body>
<h1>{html.escape(md.modelName)}</h1>
<p>{_fmt(md.description)}</p>
<p>FMI {md.fmiVersion} co-simulation, model identifier <code>{html.escape(model)}</code>, version {_fmt(md.version)},
GUID <code>{_fmt(md.guid)}</code>, generated by {_fmt(md.generationTool)}.
Capabilities: variable communication step size {_flag(caps.canHandleVariableCommunicationStepSize)},
get/set FMU state {_flag(caps.canGetAndSetFMUstate)}, serialize FMU state {_flag(caps.canSerializeFMUstate)},
only one instance per process {_flag(caps.canBeInstantiatedOnlyOncePerProcess)}.
Default experiment: {de_txt}.</p>
{narrative}
<h2>Variables</h2>
<p>{len(md.modelVariables)} variables ({summary}). Units are SI; display units are what tools may show.
Setting a parameter outside [min, max] or to NaN returns fmi2Error with a message naming the variable.</p>
{variable_table(md)}
<h2>Units</h2>
{unit_table(md)}
<h2>Reference experiment</h2>
<p>{html.escape(ex.title)}. {html.escape(ex.description)}</p>
<p>Start {ex.start:g} s, stop {ex.stop:g} s, communication step {ex.step:g} s, relative tolerance {ex.rel_tol:g},
result sampled every {ex.output_interval:g} s. Files (fmi-cross-check rules, also described by the
FMI-LS-REF manifest, see <a href="fmi-ls-ref.html">fmi-ls-ref.html</a>):</p>
<ul>
{chr(10).join(files)}
</ul>
</body></html>
"""


def ls_ref_html(md, ex: Experiment) -> str:
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(md.modelName)}: reference files</title>
<style>{_STYLE}</style></head><body>
<h1>Reference files of {html.escape(md.modelName)}</h1>
<p>The folder <code>{LS_DIR}/</code> follows FMI-LS-REF {LS_VERSION}: <code>fmi-ls-manifest.xml</code> lists
every related file with its role and SHA3-256 checksum; <code>experiments.xml</code> describes one experiment
({html.escape(ex.title)}) with its stimuli and reference result. The same files, renamed by the fmi-cross-check
rules, are <code>{md.modelName}_ref.csv</code>, <code>_ref.opt</code> and <code>_in.csv</code>.</p>
<p>The reference result was computed by the project's own driver of the linux64 binary (fmpy's FMU2Slave
calls, not an importing tool's simulation loop). Expect an importer to match it within the fmi-cross-check
band (10 % of each signal's range, 20 of 1000 samples in time); running the FMU alone with the given inputs
and tolerance reproduces it to rounding. <a href="index.html">Model documentation</a>.</p>
</body></html>
"""


def package(model: str, fmu_dir: Path, src: Path = ROOT / "src") -> list[Path]:
    """Write documentation/ and the reference files into an assembled FMU tree; returns written files."""
    fmu_dir = Path(fmu_dir)
    md_file = fmu_dir / "modelDescription.xml"
    if not md_file.is_file():
        raise ExtrasError(f"{md_file} not found: assemble the FMU tree first")
    md = read_model_description(str(md_file))
    if md.coSimulation is None or md.coSimulation.modelIdentifier != model:
        raise ExtrasError(f"{md_file}: not a co-simulation FMU with model identifier {model}")
    cfg = find_config(model, src)
    ex = load_experiment(cfg, md)
    narrative_file = cfg.parent / "model.html"
    if not narrative_file.is_file():
        raise ExtrasError(f"{narrative_file} not found: the model narrative (HTML fragment) is required")
    narrative = narrative_file.read_text(encoding="utf-8")
    names, rows = reference_run(fmu_dir, md, ex)
    has_in = bool(ex.inputs)
    ls = fmu_dir / LS_DIR
    ls.mkdir(parents=True, exist_ok=True)
    files: dict[str, tuple[str, str, str, bytes]] = {}  # name -> (mime, role, description, content)
    files[f"{model}_ref.csv"] = ("text/csv", "result", "Reference result (fmi-cross-check CSV)",
                                 _csv(names, rows).encode())
    files[f"{model}_ref.opt"] = ("text/plain", "configuration", "Reference options: start, stop, step, tolerance",
                                 _opt(ex).encode())
    if has_in:
        t = np.asarray(ex.input_time)
        table = np.column_stack([t] + [np.asarray(ex.inputs[n]) for n in ex.inputs])
        files[f"{model}_in.csv"] = ("text/csv", "testcase", "Input signals of the reference experiment",
                                    _csv(["time"] + list(ex.inputs), table).encode())
    if ex.parameters:
        files[f"{model}_ref.ssv"] = ("application/x-ssp-parameter-set", "parameter",
                                     "Parameters of the reference experiment", _ssv(model, ex, md).encode())
    files["experiments.xml"] = ("application/xml", "experiment/validation", ex.title,
                                _experiments(model, ex, has_in, bool(ex.parameters)).encode())
    doc = fmu_dir / "documentation"
    doc.mkdir(exist_ok=True)
    index = index_html(md, ex, narrative, has_in).encode()
    lsdoc = ls_ref_html(md, ex).encode()
    written = []
    for name, (_, _, _, content) in files.items():
        (ls / name).write_bytes(content)
        written.append(ls / name)
    (doc / "index.html").write_bytes(index)
    (doc / "fmi-ls-ref.html").write_bytes(lsdoc)
    written += [doc / "index.html", doc / "fmi-ls-ref.html"]
    related = [(n, m, r, d, c) for n, (m, r, d, c) in files.items()]
    related.append(("../../documentation/index.html", "text/html", "document", "Model documentation", index))
    related.append(("../../documentation/fmi-ls-ref.html", "text/html", "document", "About the reference files",
                    lsdoc))
    (ls / "fmi-ls-manifest.xml").write_text(_manifest(related), encoding="utf-8")
    written.append(ls / "fmi-ls-manifest.xml")
    return written


# ------------------------------------------------------------------ cross-check tree
def cross_check_tree(fmus: Path, out: Path) -> list[Path]:
    """OUT/fmus/2.0/cs/linux64/<tool>/<version>/<Model>/ for every FMU in `fmus` that carries reference files."""
    made = []
    for fmu in sorted(Path(fmus).glob("*.fmu")):
        md = read_model_description(str(fmu))
        model = md.coSimulation.modelIdentifier if md.coSimulation else None
        if model is None:
            continue
        with zipfile.ZipFile(fmu) as zf:
            names = set(zf.namelist())
            if f"{LS_DIR}/{model}_ref.csv" not in names:
                continue
            dest = Path(out) / "fmus" / md.fmiVersion / "cs" / "linux64" / TOOL_ID / (md.version or "0") / model
            if dest.exists():
                shutil.rmtree(dest)
            dest.mkdir(parents=True)
            shutil.copyfile(fmu, dest / f"{model}.fmu")
            for suffix in ("_ref.csv", "_ref.opt", "_in.csv"):
                entry = f"{LS_DIR}/{model}{suffix}"
                if entry in names:
                    (dest / f"{model}{suffix}").write_bytes(zf.read(entry))
        (dest / "README.md").write_text(
            f"# {md.modelName}\n\n{md.description or ''}\n\nExported by {TOOL_ID} {md.version} "
            f"({md.generationTool}). FMI {md.fmiVersion} co-simulation, linux64.\n\n"
            f"`{model}_ref.csv` is the reference result of the experiment in `{model}_ref.opt`"
            + (f" driven by `{model}_in.csv`" if (dest / f"{model}_in.csv").exists() else "")
            + ". The FMU's `documentation/index.html` describes the model, its variables and limits.\n",
            encoding="utf-8")
        made.append(dest)
    return made


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    try:
        if argv and argv[0] == "cross-check":
            ap = argparse.ArgumentParser(prog="package_extras.py cross-check")
            ap.add_argument("--fmus", default=str(ROOT / "fmus"))
            ap.add_argument("--out", default=str(ROOT / "build" / "cross-check"))
            a = ap.parse_args(argv[1:])
            for d in cross_check_tree(Path(a.fmus), Path(a.out)):
                print(f"cross-check: {d}")
            return 0
        if len(argv) != 2:
            print("usage: package_extras.py MODEL_IDENTIFIER FMU_DIR | cross-check [--fmus DIR] [--out DIR]",
                  file=sys.stderr)
            return 2
        for p in package(argv[0], Path(argv[1])):
            print(f"package_extras: {p}")
        return 0
    except (ExtrasError, OSError, KeyError, ValueError) as e:
        print(f"package_extras: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
