"""Fixtures shared by the test modules."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from plant_run import PlantFmu


@pytest.fixture(scope="module")
def fmu() -> Iterator[PlantFmu]:
    """The built plant FMU, extracted once per module (modules testing another FMU define their own)."""
    f = PlantFmu()
    yield f
    f.cleanup()


@pytest.fixture
def figures(monkeypatch: pytest.MonkeyPatch) -> dict[str, object]:
    """Every figure co_sim.plots saves, by file name, the last of each name (readable after plots closes it)."""
    from co_sim import plots

    seen: dict[str, object] = {}
    save = plots._save

    def keep(fig, path: Path) -> Path:  # noqa: ANN001
        seen[Path(path).name] = fig
        return save(fig, path)

    monkeypatch.setattr(plots, "_save", keep)
    return seen
