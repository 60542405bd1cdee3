"""The data dictionary (studies/columns_dictionary.py, docs/columns.csv) covers every column the project writes: a
study's table.csv and units.csv, a walk's time series, energy tables, FMU log and summary keys. A column without an
entry fails here with the line to add."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import pandas as pd
import pytest

from studies.columns_dictionary import as_csv, entry_for, missing, what_to_add
from tests.cosim_helpers import needs_fmus

ROOT = Path(__file__).resolve().parents[1]


def test_docs_columns_csv_is_generated_from_the_dictionary() -> None:
    assert (ROOT / "docs" / "columns.csv").read_text() == as_csv(), (
        "docs/columns.csv is stale: .venv/bin/python -m studies.columns_dictionary > docs/columns.csv"
    )


def test_role_and_physical_joint_columns_are_told_apart() -> None:
    role, joint = entry_for("theta_2", "timeseries.csv"), entry_for("right_knee.theta", "timeseries.csv")
    assert role is not None and "role" in role.meaning
    assert joint is not None and "physical" in joint.meaning
    assert entry_for("theta_7", "timeseries.csv") is None  # roles are 1..6
    assert what_to_add(["timeseries.csv: new_column"]).splitlines()[1] == (
        '    ("new_column", "timeseries.csv", "<unit, or –>", "<what it is>"),'
    )


def test_every_study_table_column_has_an_entry() -> None:
    from studies.study.columns import table_columns
    from studies.study.table import units_table

    record = SimpleNamespace(
        key=SimpleNamespace(case="A", speed=0.5, start=0, digest="d"),
        status="optimal",
        inputs={},
        wall_time_s=1.0,
        worker="w",
        reason="",
    )
    units = list(units_table([record]).columns)  # type: ignore[list-item]
    written = {"table.csv": table_columns(cosim=True, every_joint=True), "units.csv": units}
    absent = missing(written)
    assert not absent, what_to_add(absent)


@needs_fmus
@pytest.mark.slow
def test_every_column_a_walk_writes_has_an_entry(tmp_path: Path) -> None:
    from cosim import ActuatorSpec, CoSimSettings, run_cosim
    from cosim.output import save
    from tests.cosim_helpers import gait2_optimum, gait2_reference

    actuator = ActuatorSpec("ideal", joints={"knee": "ieha", "hip": "electric"})
    save(run_cosim(gait2_reference(), CoSimSettings(n_steps=1, actuator=actuator)), tmp_path, plots=False)
    written = {f.name: list(pd.read_csv(f, nrows=0).columns) for f in sorted(tmp_path.glob("*.csv"))}
    assert {"timeseries.csv", "energy_joints.csv", "energy_steps.csv", "energy_robot.csv"} <= set(written)
    summary = json.loads((tmp_path / "summary.json").read_text())
    written["summary.json"] = list(summary)
    written["summary.json robot"] = list(summary["robot"])
    written["summary.json joints"] = sorted({k for row in summary["joints"] for k in row})
    written["summary.json steps"] = sorted({k for row in summary["steps"] for k in row})
    written["trajectory.csv"] = list(gait2_optimum().trajectory.columns)  # the walked optimum's
    absent = missing(written)
    assert not absent, what_to_add(absent)
