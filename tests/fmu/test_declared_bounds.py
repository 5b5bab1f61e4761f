"""Every Real and Integer parameter of every FMU at its declared minimum and
maximum (the others at their start values) initialises and takes one step:
modelDescription.xml declares inclusive bounds (FMI 2.0 has no other kind), so
an importer may use each bound and the FMU must accept it. The start value of
each is checked the same way by the default run."""

from __future__ import annotations

from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException

from fmi_helpers import LoggedSlave
from project_fmus import FMUS as PROJECT_FMUS

FMUS = [f.path for f in PROJECT_FMUS]


def bound_cases(fmu: Path) -> list[tuple[str, str, float | int]]:
    md = read_model_description(str(fmu))
    cases = []
    for v in md.modelVariables:
        if v.causality != "parameter" or v.type not in ("Real", "Integer"):
            continue
        for which, b in (("min", v.min), ("max", v.max), ("start", v.start)):
            if b is not None:
                cases.append((v.name, which, float(b) if v.type == "Real" else int(b)))
    return cases


@pytest.mark.parametrize("fmu", FMUS, ids=lambda p: p.stem)
def test_every_declared_bound_initialises(fmu: Path, tmp_path: Path) -> None:
    unzip = extract(str(fmu), unzipdir=str(tmp_path / "u"))
    cases = bound_cases(fmu)
    assert len(cases) > 20
    refused = []
    for name, which, value in cases:
        s = LoggedSlave(fmu, unzip_dir=unzip)
        try:
            s.initialize(**{name: value})
            # one communication step of the controller period (the controller refuses steps that are not k * Ts)
            h = value if name == "Ts" else 1e-3
            s.slave.doStep(0.0, h)
        except FMICallException:
            refused.append(f"{name} = {value!r} ({which}): {s.log_text()[-300:]}")
        finally:
            s.free()
    assert not refused, "declared bounds the FMU refuses:\n" + "\n".join(refused)
