"""Nested cases: a case start from the contained case's optimum, parameters mapped by name, a local optimum
marked, and the nesting closure repairing a planted one."""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import pandas as pd
import pytest

from studies.study.nesting import NESTING_TOLERANCE
from studies.study.report import (
    read_manifest,
    study_table,
)
from studies.study.runner import (
    CASE_START,
    plan_units,
    run_study,
)
from studies.study.spec import load_study
from studies.study.store import RESEED_START, ResultStore
from tests.study_helpers import _bad, _write, tiny_run


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """The tiny study file and its output directory after one uninterrupted run through the CLI (run once per test
    process: :func:`tests.study_helpers.tiny_run`)."""
    return tiny_run(tmp_path_factory)


def test_case_start_begins_from_the_source_cases_optimum(tiny: tuple[Path, Path], tmp_path: Path) -> None:
    """``start_from``: one more start of a spring case from the best optimum of the case without the spring at the
    same speed, K = 0. That point is the source's robot, feasible as it is, so the spring case ends no worse than
    its source: a point the cold starts miss (an infeasible hole in a nested case's speed range) is filled."""
    study, reference_out = tiny
    text = study.read_text().replace("values = [0.4, 0.5]", "values = [0.4]")
    text = text.replace('[cases.C1]\ncase = "C1"\n', '[cases.B1]\ncase = "B1"\njoint = "hip"\nstart_from = "A"\n')
    spec = load_study(_write(tmp_path, text))
    units = {u.ident: u for u in plan_units(spec)}
    assert units[("B1", 0.4, CASE_START)].depends_on == [("A", 0.4, 0)]
    out = tmp_path / "out"
    for r in ResultStore(reference_out).records("tiny"):
        if r.key.case == "A" and r.key.speed == 0.4:
            shutil.copytree(r.path, out / r.path.relative_to(reference_out))
    summary = run_study(spec, out, workers=1, progress=False)
    planned = [r for r in summary.records if r.key.start != RESEED_START]
    assert summary.reused == 1 and summary.computed == len(summary.records) - 1 and len(planned) == 3
    assert summary.closure["closed"], summary.closure
    source = next(r for r in summary.records if r.key.case == "A")
    (start,) = [r for r in summary.records if r.key.start == CASE_START]
    assert start.inputs["x0_named"] == {
        "case": "A",
        "digest": source.key.digest,
        "parameters": source.result().parameters,
        "knee_angle": None,
    }
    # the closure re-seeds B1 from A's optimum all the same: only a re-seed checks the projected point itself
    reseeds = [r for r in summary.records if r.key.start == RESEED_START]
    from_a = [r for r in reseeds if r.key.case == "B1"]
    assert len(from_a) == 1 and from_a[0].inputs["reseeded_from"]["case"] == "A"
    assert from_a[0].inputs["start_point"]["feasible"], "A's optimum at K = 0 is a gait of B1"
    assert start.status == "optimal", start.reason
    # no worse, to the nesting tolerance (measured: K stays 0 here, the objectives equal to 3e-7 relative)
    assert start.inputs["objective_value"] <= source.inputs["objective_value"] * (1 + NESTING_TOLERANCE)
    table, _ = study_table(spec, summary.records)
    assert table.loc[table["case"] == "B1", "starts"].item() == 3  # its search, the case start, the re-seed
    assert table.loc[table["case"] == "A", "reseeded_from"].item() == "B1"
    message = _bad(text.replace('start_from = "A"', 'start_from = "Z"'), tmp_path)
    assert "cases.B1.start_from" in message and "unknown case 'Z'" in message, message
    message = _bad(text.replace('[cases.A]\ncase = "A"', '[cases.A]\ncase = "A"\nstart_from = "B1"'), tmp_path)
    assert "cycle" in message, message
    other_gait = text.replace('start_from = "A"', 'start_from = "A"\ngait = 1')
    message = _bad(other_gait, tmp_path)
    assert "cases.B1.start_from" in message and "gait" in message, message


def test_case_start_maps_the_parameters_by_name() -> None:
    """A case start takes the source's values by name (studies.gait.projection): a spring's K it lacks is 0, a β it
    lacks is the source's lock angle, a β it optimises and the case fixes is left out, peak-power variables are
    set from the motion; anything else missing is an error that names it."""
    import numpy as np

    from studies.gait.layout import Block, ParameterLayout
    from studies.gait.projection import project_parameters

    class Target:
        gait = 2

        def __init__(self, *names: str) -> None:
            self.layout = ParameterLayout((Block("all", names, (-9.0,) * len(names), (9.0,) * len(names), 1.0),))

        def with_motion_peaks(self, x: np.ndarray) -> np.ndarray:
            return x

    source = {"end_q1": 0.1, "end_beta": 0.3, "via_q1": 0.2}
    assert project_parameters(source, Target("end_q1", "via_q1", "K")).tolist() == [0.1, 0.2, 0.0]
    assert project_parameters({"end_q1": 0.1}, Target("end_q1", "end_beta"), knee_angle=0.25).tolist() == [0.1, 0.25]
    assert project_parameters({"ss_q1": 0.1}, Target("ss_q1", "beta"), knee_angle=0.25).tolist() == [0.1, 0.25]
    with pytest.raises(ValueError, match=r"case 'C1' has no end_q2"):
        project_parameters(source, Target("end_q1", "end_q2"), source="case 'C1'")


def test_a_nested_case_cheaper_than_its_container_marks_a_local_optimum(tiny: tuple[Path, Path]) -> None:
    """``beaten_by_nested``: a case that contains another (a spring case contains A at K = 0, β optimised
    contains β fixed) cannot have a dearer global optimum; where its optimum is dearer, that one is local and
    the row says which case shows it. Cases that differ in gait or criterion are never compared."""
    from studies.study.nesting import NESTING_TOLERANCE, beaten_by_nested, contains

    _, out = tiny
    spec, records = read_manifest(out)
    a, c1 = spec.cases["A"], spec.cases["C1"]
    spring = dataclasses.replace(a, label="B1", case="B1", joint="hip")
    fixed = dataclasses.replace(c1, label="C2", case="C2", knee_angle_from="C1")
    assert contains(spring, a) and not contains(a, spring)
    assert contains(c1, fixed) and not contains(fixed, c1)
    assert not contains(c1, a) and not contains(spring, c1)
    assert not contains(dataclasses.replace(spring, stiffness=50.0), a), "a fixed K ≠ 0 is another robot"
    assert not contains(dataclasses.replace(spring, objective="energy"), a), "another criterion"
    assert not contains(dataclasses.replace(spring, gait=1), a), "another gait"
    assert not contains(dataclasses.replace(fixed, objective="energy"), c1)
    nested = dataclasses.replace(spec, cases={**spec.cases, "C2": fixed})
    table, _ = study_table(spec, records)
    assert (table["beaten_by_nested"] == "").all(), "the tiny study has no nested pair"
    rows = table[table["case"] == "C1"].assign(case="C2")
    c1_value = table.loc[table["case"] == "C1", "objective_value"].to_numpy()
    both = pd.concat([table, rows], ignore_index=True)
    both.loc[both["case"] == "C1", "objective_value"] = c1_value * (1 + 10 * NESTING_TOLERANCE)
    beaten = beaten_by_nested(nested, both)
    assert list(beaten[both["case"] == "C1"]) == ["C2", "C2"]
    assert (beaten[both["case"] != "C1"] == "").all()
    both.loc[both["case"] == "C1", "objective_value"] = c1_value * (1 + 0.1 * NESTING_TOLERANCE)
    assert (beaten_by_nested(nested, both) == "").all(), "within the optimiser's tolerance: the same optimum"


def test_the_nesting_closure_reseeds_a_planted_dearer_case_and_ends_clean(tmp_path: Path) -> None:
    """A spring case contains case A (K = 0). Planted: from its default guess alone (one start, no hops) B1 with the
    hip spring ends infeasible at 0.4 m/s, where A has an optimum: the table marks the nesting broken. With the
    closure on, the same store is reused and B1 is re-seeded from A's optimum: it ends no dearer than A, the row says
    where its best came from, and the study is nested-clean."""
    text = (
        '[study]\nname = "planted"\ngait = 2\nobjective = "torque"\nreference = "A"\nstarts = 1\n'
        "nesting_closure = false\n\n[speeds]\nvalues = [0.4]\n\n[optimizer]\nn_grid = 21\nhops = 0\n\n"
        '[cases.A]\ncase = "A"\n\n[cases.B1-hip]\ncase = "B1"\njoint = "hip"\n'
    )
    out = tmp_path / "out"
    spec = load_study(_write(tmp_path, text))
    open_run = run_study(spec, out, workers=1, progress=False)
    assert open_run.closure is None
    table, _ = study_table(spec, open_run.records)
    planted = table.set_index("case").loc["B1-hip"]
    assert planted["status"] == "infeasible" and planted["beaten_by_nested"] == "A", planted
    closed_spec = load_study(_write(tmp_path, text.replace("nesting_closure = false", "nesting_closure = true")))
    closed = run_study(closed_spec, out, workers=1, progress=False)
    assert closed.reused == 2, "the planned units are the same: reused"
    assert closed.closure["closed"] and closed.closure["rounds"] >= 1
    table, _ = study_table(closed_spec, closed.records)
    rows = table.set_index("case")
    b1, a = rows.loc["B1-hip"], rows.loc["A"]
    assert b1["status"] == "optimal" and b1["best_from"] == "re-seeded from A" and b1["reseeded_from"] == "A"
    assert b1["objective_value"] <= a["objective_value"] * (1 + NESTING_TOLERANCE)
    assert (table["beaten_by_nested"] == "").all() and (table["cheaper_elsewhere"] == "").all()
    reseeds = [r for r in closed.records if r.key.start == RESEED_START]
    from_a = [r for r in reseeds if r.inputs["reseeded_from"]["case"] == "A"]
    assert from_a and from_a[0].inputs["start_point"]["feasible"], "A's optimum is a feasible point of B1 (K = 0)"
    again = run_study(closed_spec, out, workers=1, progress=False)
    assert again.computed == 0 and again.closure == closed.closure, "a resumed closure recomputes nothing"
