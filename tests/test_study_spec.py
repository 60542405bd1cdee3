"""Study files: one clear error per bad file or table, derived cases ordered after their source, the example files
valid."""

from __future__ import annotations

from pathlib import Path

import pytest

from studies.study.runner import (
    plan_units,
)
from studies.study.spec import load_study
from tests.study_helpers import GAIT3, ROOT, TINY, _bad, _line_of, _write


@pytest.mark.parametrize(
    "edit,needle,key,problem",
    [
        (('objective = "torque"', 'objective = "torque"\nspeed = 0.5'), "speed = 0.5", "study.speed", "unknown key"),
        (('[cases.C1]\ncase = "C1"', '[cases.C1]\ncase = "C9"'), 'case = "C9"', "cases.C1.case", "unknown case"),
        (("values = [0.4, 0.5]", "values = []"), "values = []", "speeds.values", "empty"),
        (
            ('[cases.C1]\ncase = "C1"', '[cases.B1]\ncase = "B1"\njoint = "hip"\nstiffness = 900.0\nk_max = 100.0'),
            "stiffness = 900.0",
            "cases.B1.stiffness",
            "bounds contradict",
        ),
        (("values = [0.4, 0.5]", "start = 0.8\nstop = 0.2\nstep = 0.1"), "stop = 0.2", "speeds.stop", "contradict"),
        (('reference = "A"', 'reference = "Z"'), 'reference = "Z"', "study.reference", "unknown case 'Z'"),
        (('reference = "A"\n', ""), "[study]", "study.reference", "missing"),
        (
            ('[cases.C1]\ncase = "C1"', '[cases.C1]\ncase = "C1"\n\n[cases.C2]\ncase = "C2"\nknee_angle_from = "X"'),
            'knee_angle_from = "X"',
            "cases.C2.knee_angle_from",
            "unknown case 'X'",
        ),
        (('[cases.A]\ncase = "A"', '[cases.A]\ncase = "A"\nmode = 3'), "mode = 3", "cases.A.mode", "only for gait 3"),
    ],
)
def test_bad_study_files_get_one_clear_error(
    edit: tuple[str, str], needle: str, key: str, problem: str, tmp_path: Path
) -> None:
    old, new = edit
    assert old in TINY
    text = TINY.replace(old, new)
    message = _bad(text, tmp_path)
    assert f":{_line_of(text, needle)}:" in message, message
    assert key in message and problem in message, message


@pytest.mark.parametrize(
    "text,needle,key,problem",
    [
        (TINY + "\n[k_sweep]\nspeeds = [0.4]\nstiffnesses = [0.0]\n", "[k_sweep]", "k_sweep", "only for gait 3"),
        (GAIT3.replace("speeds = [1.2]", "speeds = [0.7]"), "speeds = [0.7]", "k_sweep.speeds", "not on the speed"),
        (GAIT3.replace("modes = [1, 3]", "modes = [7]"), "modes = [7]", "k_sweep.modes", "among 1–6"),
        (TINY + '\n[cosim]\nactuator = "hydrogen"\n', 'actuator = "hydrogen"', "cosim.actuator", "must be one of"),
        (TINY + '\n[cosim]\nactuator = "ieha"\nh = 1.0\n', "h = 1.0", "cosim.h", "must lie in"),
        (
            TINY + '\n[cosim]\nactuator = "ieha"\njoints = { toe = "ieha" }\n',
            "joints = {",
            "cosim.joints",
            "joint kinds are",
        ),
        (
            TINY + '\n[cosim]\nactuator = "ieha"\nparameters = { toe = { tau_direction = 0.1 } }\n',
            "parameters = {",
            "cosim.parameters",
            "joint kinds are",
        ),
        (
            TINY + '\n[cosim]\nactuator = "ieha"\nparameters = { knee = { tau_direction = "yes" } }\n',
            "parameters = {",
            "cosim.parameters",
            "a table of numbers",
        ),
    ],
)
def test_bad_k_sweep_and_cosim_tables_are_named(text: str, needle: str, key: str, problem: str, tmp_path: Path) -> None:
    message = _bad(text, tmp_path)
    assert f":{_line_of(text, needle)}:" in message, message
    assert key in message and problem in message, message


def test_derived_cases_run_after_their_source(tmp_path: Path) -> None:
    head = TINY[: TINY.index("[cases.A]")]
    text = (
        head + '[cases.C2]\ncase = "C2"\nknee_angle_from = "C1"\n\n[cases.A]\ncase = "A"\n\n[cases.C1]\ncase = "C1"\n'
    )
    spec = load_study(_write(tmp_path, text))
    assert list(spec.cases) == ["C2", "A", "C1"]
    order = spec.order()
    assert order.index("C1") < order.index("C2")
    assert all(u.needs_case == "C1" for u in plan_units(spec) if u.case == "C2")
    cycle = text.replace('[cases.C1]\ncase = "C1"', '[cases.C1]\ncase = "C1"\nknee_angle_from = "C2"')
    message = _bad(cycle, tmp_path)
    assert "cycle" in message


@pytest.mark.parametrize("path", sorted((ROOT / "studies" / "examples").glob("*.toml")), ids=lambda p: p.name)
def test_example_study_files_are_valid(path: Path) -> None:
    spec = load_study(path)
    units = plan_units(spec)
    walks = len(spec.cases) * len(spec.speeds) if spec.cosim is not None else 0
    warm = len(spec.cases) * (len(spec.speeds) - 1) * (int(spec.warm_start) + int(spec.warm_start_down))
    case_starts = sum(c.start_from is not None for c in spec.cases.values()) * len(spec.speeds)
    assert len(units) == len(spec.cases) * len(spec.speeds) + walks + warm + case_starts  # one search unit each
    assert spec.reference in spec.cases
