"""Fixed-seed fuzzing of the .tir and track readers on mutated copies of the
shipped files, under ASan/UBSan (the long run is `make fuzz`): each copy is
refused with a message naming the file (and the line of a .tir) or accepted
with every value finite and plausible, within 1 s, nothing leaked."""

from __future__ import annotations

from pathlib import Path

import pytest

from file_fuzz import SEEDS, build, run

COPIES = 300
CASES = [(kind, f) for kind, files in SEEDS.items() for f in files]


@pytest.fixture(scope="module")
def exe(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build(tmp_path_factory.mktemp("file_fuzz"))


@pytest.mark.parametrize(("kind", "seed_file"), CASES, ids=lambda x: x.name if isinstance(x, Path) else x)
def test_mutated_files_refused_or_plausible(kind: str, seed_file: Path, exe: Path, tmp_path: Path) -> None:
    r = run(kind, seed_file, COPIES, 11, tmp_path, exe)
    assert r.returncode == 0, r.stdout + r.stderr[-4000:]
    assert f"{kind} fuzz: {COPIES} copies" in r.stdout and " 0 failures" in r.stdout
    assert "ERROR: AddressSanitizer" not in r.stderr and "runtime error" not in r.stderr
    # the mutations reach both outcomes
    accepted = int(r.stdout.split(" accepted")[0].rsplit(" ", 1)[1])
    assert 0 < accepted < COPIES
