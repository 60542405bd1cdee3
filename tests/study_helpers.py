"""Shared by the study tests (tests/test_study_*.py): the tiny study file, its one run through the CLI (once per test
process; each test file's ``tiny`` fixture returns it), and the checks of a bad study file's error."""

from __future__ import annotations

from pathlib import Path

import pytest

from studies.cli import main
from studies.study.spec import load_study

ROOT = Path(__file__).resolve().parents[1]
#: 2 cases × 2 speeds × 1 start on a coarse grid: 4 optimisations.
TINY = """\
[study]
name = "tiny"
gait = 2
objective = "torque"
reference = "A"
starts = 1
seed = 3

[speeds]
values = [0.4, 0.5]

[optimizer]
n_grid = 21

[cases.A]
case = "A"

[cases.C1]
case = "C1"
"""
N_UNITS = 4


def _write(tmp: Path, text: str, name: str = "study.toml") -> Path:
    path = tmp / name
    path.write_text(text)
    return path


#: The tiny study's run of this test process (:func:`tiny_run`).
_TINY_RUN: list[tuple[Path, Path]] = []


def tiny_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """The tiny study file and its output directory after one uninterrupted run through the CLI (the first call runs
    it, the later ones return the same)."""
    if not _TINY_RUN:
        tmp = tmp_path_factory.mktemp("tiny")
        study = _write(tmp, TINY)
        out = tmp / "out"
        assert main(["study", "run", str(study), "--out", str(out), "--workers", "2", "--quiet"]) == 0
        _TINY_RUN.append((study, out))
    return _TINY_RUN[0]


def _bad(text: str, tmp_path: Path) -> str:
    path = _write(tmp_path, text)
    with pytest.raises(ValueError) as exc:
        load_study(path)
    message = str(exc.value)
    assert str(path) in message and len(message.splitlines()) == 1
    return message


def _line_of(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), start=1) if needle in line)


GAIT3 = """\
[study]
name = "g3"
gait = 3
objective = "torque"
reference = "A"
starts = 1

[speeds]
values = [1.2]

[cases.A]
case = "A"

[k_sweep]
speeds = [1.2]
joints = ["knee"]
modes = [1, 3]
stiffnesses = [0.0, 20.0, 40.0]
"""
