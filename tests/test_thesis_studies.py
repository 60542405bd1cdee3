"""The thesis studies (issue #9): every study file's reduced variant end to end, and every published report
re-read and validated against the current study files and table format.

The reduced variants (each file's ``[reduced]`` table: its speeds, 1 start, fewer walking steps) run
the same pipeline as the full studies: optimisation, physics re-check, co-simulation, report.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from studies.cli import main
from studies.gait.optimize import OptimizerSettings
from studies.study.columns import EVERY_JOINT_COLUMNS
from studies.study.nesting import beaten_by_nested
from studies.study.publish import PROVENANCE, RESULTS_CSV
from studies.study.replicate import REPLICATE_COLUMNS
from studies.study.report import COSIM_COLUMNS, REPORT_MD, TABLE_COLUMNS
from studies.study.spec import StudySpec, load_study, parse_study

ROOT = Path(__file__).resolve().parents[1]
THESIS = ROOT / "studies" / "thesis"
REPORTS = ROOT / "studies" / "reports"
#: Issue #9: the six report folders.
STUDIES = ("ch5-gait1", "ch5-gait2", "ch5-gait3", "gait-comparison", "ch7-gait2", "ch7-gait3")
#: Row statuses a report may show (studies.study.report; studies.gait.optimize).
ROW_STATUSES = {"optimal", "infeasible", "not_converged", "error", "missing", "recheck_failed"}


def test_every_thesis_study_has_a_file_with_a_reduced_variant() -> None:
    for name in STUDIES:
        spec = load_study(THESIS / f"{name}.toml")
        assert spec.name == name and (THESIS / f"{name}.toml").stem == spec.name
        assert spec.reduced_speeds is not None and len(spec.reduced_speeds) == 2
        reduced = spec.reduced()
        assert reduced.starts == 1 and reduced.name == f"{name}-reduced" and reduced.variant == "reduced"


#: Columns the global search added to the table (issue #26); the reports published before it lack them, until they
#: are republished on the global search (issue #31).
SEARCH_COLUMNS = ("cheaper_elsewhere", "best_from", "reseeded_from", "local_solves", "local_optima", "best_reached")


def _expected_columns(spec: StudySpec) -> list[str]:
    if spec.cosim is None:
        return list(TABLE_COLUMNS)
    return [*TABLE_COLUMNS, *COSIM_COLUMNS, *(EVERY_JOINT_COLUMNS if spec.cosim.also_every_joint else ())]


#: Table columns added since some committed reports were published (the walks' periodic E/m, their off-flat
#: touchdowns).
LATER_COLUMNS = ("cosim_periodic_energy_per_metre", "cosim_off_flat_touchdowns")


def _check_table(spec: StudySpec, table: pd.DataFrame, report: str, published: bool = False) -> None:
    """One row per case × speed (nothing dropped), the documented columns, and every point that is not
    optimal named in report.md with its speed."""
    expected = _expected_columns(spec)
    if published and not set(SEARCH_COLUMNS) & set(table.columns):
        expected = [c for c in expected if c not in SEARCH_COLUMNS]
    if published:  # a report published before a later column is checked without it until it is republished
        expected = [c for c in expected if c in table.columns or c not in LATER_COLUMNS]
    if set(REPLICATE_COLUMNS) & set(table.columns):  # published with its two-seed replicate
        expected += list(REPLICATE_COLUMNS)
    assert list(table.columns) == expected
    if not published or set(SEARCH_COLUMNS) <= set(table.columns):  # reports made since the Findings section
        assert "\n## Findings\n" in report
    keys = sorted(zip(table["case"], table["speed"], strict=True))
    assert keys == sorted((c, v) for c in spec.cases for v in spec.speeds)
    assert set(table["status"]) <= ROW_STATUSES, set(table["status"])
    for row in table.itertuples(index=False):
        if row.status != "optimal":
            assert math.isnan(row.objective_value), f"{row.case} {row.speed}: a failed point has numbers"
            assert f"- {row.case} at {row.speed:g} m/s: {row.status}" in report, (row.case, row.speed)
        else:  # optimal means: every constraint holds on the fine grid within the optimiser's tolerance
            tolerance = spec.optimizer.get("feasibility_tolerance", OptimizerSettings().feasibility_tolerance)
            assert row.max_violation <= tolerance and math.isfinite(row.objective_value), (row.case, row.speed)
    if spec.cosim is not None:
        for row in table.itertuples(index=False):
            if row.cosim_status != "completed":
                assert f"- {row.case} at {row.speed:g} m/s: {row.cosim_status}" in report, (row.case, row.speed)
            elif abs(row.cosim_vs_criterion_pct) > 10.0:
                assert f"- {row.case} at {row.speed:g} m/s: {row.cosim_vs_criterion_pct:+.1f} %" in report
                assert "Reason:" in report


@pytest.mark.parametrize("name", STUDIES)
def test_reduced_variant_runs_end_to_end(name: str, tmp_path: Path) -> None:
    out = tmp_path / name
    args = ["study", "run", str(THESIS / f"{name}.toml"), "--reduced", "--out", str(out), "--workers", "2"]
    assert main([*args, "--quiet"]) == 0
    spec = load_study(THESIS / f"{name}.toml").reduced()
    table = pd.read_csv(out / "table.csv")
    report = (out / REPORT_MD).read_text()
    _check_table(spec, table, report)
    # A pipeline check on a coarse grid (n_grid 21): some gait-3 points fail there that the full study
    # solves; what must hold is that optimal points exist and everything else is reported (above).
    assert (table["status"] == "optimal").any(), table[["case", "speed", "status", "reason"]]
    _same_as_reference(name, table)
    for figure in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", report):
        assert (out / figure).is_file(), figure


#: The reduced variants' tables as the code computes them (``tests/data``): a change meant to alter a result
#: regenerates its table in the same commit and says why; any other change must give the same statuses and numbers.
REFERENCE_TABLES = Path(__file__).resolve().parent / "data" / "reduced_tables"
#: Numbers of a run against its reference: the same code path on the same kind of machine, so to rounding.
REFERENCE_RTOL = 1e-9


def _same_as_reference(name: str, table: pd.DataFrame) -> None:
    reference = pd.read_csv(REFERENCE_TABLES / f"{name}.csv")
    mine = table[list(reference.columns)].reset_index(drop=True)
    assert list(mine["case"]) == list(reference["case"]) and list(mine["speed"]) == list(reference["speed"])
    for column in reference.columns:
        if pd.api.types.is_numeric_dtype(reference[column]):
            np.testing.assert_allclose(mine[column], reference[column], rtol=REFERENCE_RTOL, err_msg=column)
        else:
            assert list(mine[column].fillna("")) == list(reference[column].fillna("")), column


def _published() -> list[Path]:
    return sorted(p for p in REPORTS.iterdir() if p.is_dir()) if REPORTS.is_dir() else []


@pytest.mark.parametrize("folder", _published(), ids=lambda p: p.name)
def test_no_published_row_is_dearer_than_a_case_it_contains_or_a_feasible_point_of_another(folder: Path) -> None:
    """Nested-clean: the nesting relation re-derived from the published table itself (studies.study.nesting), and
    the re-seeds' record of other cases' optima that are feasible and cheaper here (``cheaper_elsewhere``)."""
    import tomllib

    provenance = json.loads((folder / PROVENANCE).read_text())
    spec = parse_study(tomllib.loads(provenance["study_text"]), THESIS / provenance["study_file"], "")
    table = pd.read_csv(folder / RESULTS_CSV)
    beaten = beaten_by_nested(spec, table)
    assert [(r.case, r.speed, b) for r, b in zip(table.itertuples(), beaten, strict=True) if b] == []
    if "cheaper_elsewhere" in table:  # reports published on the global search
        open_rows = table[table["cheaper_elsewhere"].astype("string").fillna("") != ""]
        assert open_rows[["case", "speed", "cheaper_elsewhere"]].values.tolist() == []


def test_published_report_folders_are_the_thesis_studies() -> None:
    assert {p.name for p in _published()} <= set(STUDIES)


@pytest.mark.parametrize("folder", _published(), ids=lambda p: p.name)
def test_published_report_is_valid_for_the_current_study_file(folder: Path) -> None:
    provenance = json.loads((folder / PROVENANCE).read_text())
    assert provenance["study"] == folder.name and provenance["variant"] == "full"
    assert re.fullmatch(r"[0-9a-f]{40}", provenance["git_commit"]), "published from a clean checkout"
    assert provenance["results_git_commits"] and all(
        re.fullmatch(r"[0-9a-f]{40}", c) for c in provenance["results_git_commits"]
    ), "every optimisation made by committed code"
    current = THESIS / provenance["study_file"]
    assert current.is_file() and provenance["study_text"] == current.read_text(encoding="utf-8")
    import tomllib

    spec = parse_study(tomllib.loads(provenance["study_text"]), current, provenance["study_text"])
    table = pd.read_csv(folder / RESULTS_CSV)
    report = (folder / REPORT_MD).read_text()
    _check_table(spec, table, report, published=True)
    for figure in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", report):
        assert (folder / figure).is_file(), figure
