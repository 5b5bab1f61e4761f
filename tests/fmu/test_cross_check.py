"""Cross-check layout, FMI-LS-REF manifest and documentation of every built FMU.

- The fmi-cross-check tree laid out by src/fmi/tools/package_extras.py validates with fmpy's own
  validate_vendor_repo (no problems).
- ZIP entries use forward slashes, with no leading '/' or '.', no '..', no duplicates.
- The manifest parses, carries the fixed FMI-LS-REF attributes, uses only roles the schema allows, and every
  source it names exists inside the FMU with the stated SHA3-256 checksum; experiments.xml likewise.
- documentation/index.html has one table row per model variable, with the unit and causality of the
  modelDescription, and sections for assumptions and limits.
"""

from __future__ import annotations

import hashlib
import importlib.util
import posixpath
import re
import sys
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.cross_check.validate_vendor_repo import validate_repo, validate_test_fmu
from lxml import etree
from lxml import html as lhtml

from project_fmus import IDENTIFIERS, fmu_path

ROOT = Path(__file__).resolve().parents[2]
LS = "extra/org.fmi-standard.fmi-ls-ref"
# role pattern of schema/fmi3LayeredStandardReferenceManifest.xsd (modelica/fmi-ls-ref)
ROLE = re.compile(r"(document|requirement|specification|model|parameter|system|testcase|"
                  r"experiment(/(smoke-test|validation|uncertainty-analysis))?|result|method|rationale|report|"
                  r"request|delivery|configuration|signature|serialized-state(/.*)?|meta-data|other)")


def _packager():
    spec = importlib.util.spec_from_file_location("package_extras", ROOT / "src/fmi/tools/package_extras.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up while the class is built
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def tree(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("xc")
    for m in IDENTIFIERS:
        fmu_path(m)
    made = _packager().cross_check_tree(ROOT / "fmus", out)
    assert {d.name for d in made} == set(IDENTIFIERS)
    return out


@pytest.mark.parametrize("model", IDENTIFIERS)
def test_cross_check_tree_validates(tree: Path, model: str):
    md = read_model_description(str(fmu_path(model)))
    d = tree / "fmus" / "2.0" / "cs" / "linux64" / "fs-abs-fmi" / md.version / model
    for f in (f"{model}.fmu", f"{model}_ref.csv", f"{model}_ref.opt", "README.md"):
        assert (d / f).is_file(), f"{d / f} missing"
    has_inputs = any(v.causality == "input" for v in md.modelVariables)
    assert (d / f"{model}_in.csv").is_file() == has_inputs
    assert validate_test_fmu(str(d)) == []


def test_whole_tree_validates(tree: Path):
    fmu_count, result_count, problems = validate_repo(str(tree))
    assert problems == []
    assert fmu_count == len(IDENTIFIERS) and result_count == 0


@pytest.mark.parametrize("model", IDENTIFIERS)
def test_zip_entry_names(model: str):
    with zipfile.ZipFile(fmu_path(model)) as zf:
        names = zf.namelist()
    assert len(names) == len(set(names)), "duplicate ZIP entries"
    for n in names:
        assert "\\" not in n, f"backslash in ZIP entry {n!r}"
        assert not n.startswith(("/", ".")), f"ZIP entry {n!r} starts with '/' or '.'"
        assert ".." not in n.split("/"), f"ZIP entry {n!r} climbs out of the archive"
    for required in ("modelDescription.xml", f"binaries/linux64/{model}.so", "documentation/index.html",
                     f"{LS}/fmi-ls-manifest.xml"):
        assert required in names, f"{model}.fmu lacks {required}"


def _resolve(base_entry: str, source: str) -> str:
    assert "://" not in source and not source.startswith("/"), f"non-relative source {source!r}"
    return posixpath.normpath(posixpath.join(posixpath.dirname(base_entry), source))


@pytest.mark.parametrize("model", IDENTIFIERS)
def test_manifest_points_to_files_inside_the_fmu(model: str):
    with zipfile.ZipFile(fmu_path(model)) as zf:
        names = set(zf.namelist())
        manifest = f"{LS}/fmi-ls-manifest.xml"
        root = etree.fromstring(zf.read(manifest))
        ns = "{http://fmi-standard.org/fmi-ls-manifest}"
        assert root.tag == "fmiReferences"
        assert root.get(ns + "fmi-ls-name") == "org.fmi-standard.fmi-ls-ref"
        assert root.get(ns + "fmi-ls-description") == ("Layered Standard providing information on related "
                                                       "files included in an FMU.")
        assert re.fullmatch(r"\d+\.\d+\.\d+(-[0-9A-Za-z.]+)?", root.get(ns + "fmi-ls-version") or "")
        related = root.findall("Related")
        assert related, "manifest lists no related files"
        roles = set()
        for r in related:
            assert set(r.attrib) <= {"type", "source", "role", "description", "checksum", "checksumType"}
            assert ROLE.fullmatch(r.get("role")), f"role {r.get('role')!r} not allowed by the schema"
            roles.add(r.get("role"))
            entry = _resolve(manifest, r.get("source"))
            assert entry in names, f"manifest source {r.get('source')} -> {entry} not in the FMU"
            assert r.get("checksumType", "SHA3-256") == "SHA3-256"
            assert hashlib.sha3_256(zf.read(entry)).hexdigest() == r.get("checksum"), f"checksum of {entry}"
        assert {"result", "experiment/validation"} <= roles
        exp_entry = next(_resolve(manifest, r.get("source")) for r in related
                         if r.get("role").startswith("experiment"))
        exps = etree.fromstring(zf.read(exp_entry))
        assert exps.tag == "Experiments"
        opt = dict(line.split(",") for line in zf.read(f"{LS}/{model}_ref.opt").decode().split())
        for e in exps.findall("Experiment"):
            assert e.get("name")
            assert float(e.get("startTime")) == float(opt["StartTime"])
            assert float(e.get("stopTime")) == float(opt["StopTime"])
            assert float(e.get("stepSize")) == float(opt["StepSize"])
            assert float(e.get("tolerance")) == float(opt["RelTol"])
            assert e.find("References") is not None
            for child in e:
                assert child.tag in ("Parameters", "Stimuli", "References")
                assert _resolve(exp_entry, child.get("source")) in names


@pytest.mark.parametrize("model", IDENTIFIERS)
def test_documentation_lists_every_variable_with_unit(model: str):
    fmu = fmu_path(model)
    md = read_model_description(str(fmu))
    with zipfile.ZipFile(fmu) as zf:
        doc = lhtml.fromstring(zf.read("documentation/index.html"))
    table = doc.xpath("//table[contains(@class, 'vars')]")
    assert len(table) == 1
    head = [th.text_content().strip() for th in table[0].xpath(".//tr[1]/th")]
    for col in ("name", "causality", "variability", "type", "unit", "display unit", "start", "min", "max",
                "description"):
        assert col in head, f"documentation table lacks column {col!r}"
    rows = {}
    for tr in table[0].xpath(".//tr[td]"):
        cells = [td.text_content().strip() for td in tr.xpath("td")]
        rows[cells[head.index("name")]] = dict(zip(head, cells, strict=True))
    assert set(rows) == {v.name for v in md.modelVariables}
    for v in md.modelVariables:
        r = rows[v.name]
        unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None) or ""
        assert r["unit"] == unit, f"{v.name}: unit {r['unit']!r} in the documentation, {unit!r} in the model"
        assert r["causality"] == v.causality and r["variability"] == v.variability and r["type"] == v.type
        assert r["description"] == (v.description or "")
        if v.start is not None:
            assert r["start"] == str(v.start)
    text = doc.text_content().lower()
    for section in ("assumptions", "limits", "reference experiment"):
        assert section in text, f"documentation has no section on {section}"
    # every unit used by a variable is explained in the unit table
    units = doc.xpath("//table[contains(@class, 'units')]//tr/td[1]")
    declared = {td.text_content().strip() for td in units}
    used = {v.unit for v in md.modelVariables if v.unit}
    assert used <= declared
