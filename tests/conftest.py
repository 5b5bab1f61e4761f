"""Fixtures shared by the test modules."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from plant_run import PlantFmu


@pytest.fixture(scope="module")
def fmu() -> Iterator[PlantFmu]:
    """The built plant FMU, extracted once per module (modules testing another FMU define their own)."""
    f = PlantFmu()
    yield f
    f.cleanup()
