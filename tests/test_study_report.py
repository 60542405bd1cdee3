"""Study reports: the documented columns and figures, a rebuilt table, savings, the physics re-check, gait 3's
K sweep, the reasons given for a walk that differs from its criterion."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import pandas as pd
import pytest

from studies.cli import main
from studies.study.report import (
    FIGURE_FILES,
    K_SWEEP_CSV,
    RECHECK_FAILED,
    TABLE_COLUMNS,
    read_manifest,
    study_table,
)
from tests.study_helpers import GAIT3, N_UNITS, _write, tiny_run


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """The tiny study file and its output directory after one uninterrupted run through the CLI (run once per test
    process: :func:`tests.study_helpers.tiny_run`)."""
    return tiny_run(tmp_path_factory)


def test_tiny_study_report_has_the_documented_columns_and_figures(tiny: tuple[Path, Path]) -> None:
    _, out = tiny
    table = pd.read_csv(out / "table.csv")
    assert list(table.columns) == list(TABLE_COLUMNS)
    assert len(table) == 4 and set(table["case"]) == {"A", "C1"} and set(table["speed"]) == {0.4, 0.5}
    assert (table["status"] == "optimal").all(), table[["case", "speed", "status", "reason"]]
    assert table[["torque", "energy", "hydraulic", "storage", "d", "T"]].notna().all().all()
    assert table.loc[table["case"] == "C1", "beta"].notna().all()
    assert table.loc[table["case"] == "A", "beta"].isna().all()
    assert table["foot_impulse_y"].notna().all()  # gait 2 ends with a flat-foot impact
    assert table.loc[table["case"] == "C1", "knee_impulse"].notna().all()
    assert (table["T"] - table["d"] / table["speed"]).abs().max() < 1e-9
    parquet = pd.read_parquet(out / "table.parquet")
    assert list(parquet.columns) == list(TABLE_COLUMNS) and len(parquet) == 4
    figures = {p.name for p in (out / "figures").glob("*.png")}
    assert set(FIGURE_FILES) <= figures
    for kind in ("stick", "joints", "reactions"):
        assert {f"{kind}_A_v0.4.png", f"{kind}_C1_v0.4.png"} & figures or {
            f"{kind}_A_v0.5.png",
            f"{kind}_C1_v0.5.png",
        } <= figures
    report = (out / "report.md").read_text()
    for name in figures:
        assert f"(figures/{name})" in report
    assert report.count("| optimal |") == 4
    assert len(list((out / "units" / "tiny").rglob("unit.json"))) == N_UNITS


def test_report_command_rebuilds_the_same_table(tiny: tuple[Path, Path], capsys: pytest.CaptureFixture) -> None:
    _, out = tiny
    before = pd.read_csv(out / "table.csv")
    assert main(["study", "report", str(out)]) == 0
    assert "report.md" in capsys.readouterr().out
    pd.testing.assert_frame_equal(pd.read_csv(out / "table.csv"), before)


def test_savings_are_against_the_reference_rows_at_the_same_speed(tiny: tuple[Path, Path]) -> None:
    _, out = tiny
    spec, records = read_manifest(out)
    for reference in ("A", "C1"):
        table, _ = study_table(dataclasses.replace(spec, reference=reference), records)
        for row in table.itertuples(index=False):
            ref = table[(table["case"] == reference) & (table["speed"] == row.speed)]
            assert len(ref) == 1
            expected = 100.0 * (ref["torque"].iloc[0] - row.torque) / ref["torque"].iloc[0]
            assert row.reference_value == ref["torque"].iloc[0]
            assert row.saving_pct == pytest.approx(expected, rel=1e-12, abs=1e-12)
        assert (table.loc[table["case"] == reference, "saving_pct"] == 0.0).all()
        other = table[table["case"] != reference]
        assert (other["reference_value"] != other["torque"]).all()  # a distinct row, not the row itself


def test_a_tampered_optimum_fails_the_recheck_and_is_not_reported(tiny: tuple[Path, Path], tmp_path: Path) -> None:
    _, reference_out = tiny
    out = tmp_path / "out"
    shutil.copytree(reference_out, out)
    spec, records = read_manifest(out)
    victim = next(r for r in records if r.key.case == "C1" and r.key.speed == 0.5)
    data = json.loads((victim.path / "result.json").read_text())
    data["parameters"][next(iter(data["parameters"]))] += 0.05  # the stored point no longer is the optimum
    (victim.path / "result.json").write_text(json.dumps(data))
    spec, records = read_manifest(out)
    table, _ = study_table(spec, records)
    row = table[(table["case"] == "C1") & (table["speed"] == 0.5)].iloc[0]
    assert row["status"] == RECHECK_FAILED, row["reason"]
    assert "re-check" in row["reason"] or "criterion" in row["reason"]
    assert pd.isna(row["torque"]) and pd.isna(row["saving_pct"])
    others = table[~((table["case"] == "C1") & (table["speed"] == 0.5))]
    assert (others["status"] == "optimal").all()


def test_a_gait3_study_runs_with_its_k_sweep(tmp_path: Path) -> None:
    study = _write(tmp_path, GAIT3)
    out = tmp_path / "out"
    assert main(["study", "run", str(study), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    table = pd.read_csv(out / "table.csv")
    assert table["status"].tolist() == ["optimal"] and table["T_ds"].iloc[0] > 0
    sweep = pd.read_csv(out / K_SWEEP_CSV)
    assert len(sweep) == 2 * 3 and set(sweep["mode"]) == {1, 3} and (sweep["status"] == "evaluated").all()
    k0 = sweep[sweep["K"] == 0.0]["torque"].to_numpy()
    assert k0 == pytest.approx(table["torque"].iloc[0], rel=1e-9)  # K = 0 is the basic optimum itself
    report = (out / "report.md").read_text()
    assert "Preliminary study" in report and (out / "figures" / "k_sweep_knee.png").is_file()
    assert (out / "figures" / "t_ds_vs_speed.png").is_file()


def test_disagreement_reasons_follow_the_sign_of_the_gap() -> None:
    """The report's reason for a walk that differs from its criterion: losses explain a walk that spends more,
    never "tracking effort" one that spends less; energy left in the accumulators is listed."""
    from types import SimpleNamespace

    from studies.study.report import _disagreement

    def row(measured: float, **extra: float) -> SimpleNamespace:
        base = dict(
            cosim_distance_m=1.0,
            cosim_energy_per_metre=measured,
            cosim_criterion_value=10.0,
            cosim_vs_criterion_pct=10.0 * (measured - 10.0),
            cosim_E_loss_J=8.0,
            cosim_E_impact_J=0.5,
            cosim_E_spring_switch_J=0.0,
            cosim_E_stored_delta_J=0.0,
            cosim_E_el_J=measured,
            cosim_tracking_error_max_rad=0.02,
            cosim_E_unmet_J=0.0,
        )
        return SimpleNamespace(**(base | extra))

    assert "Reason: actuator losses" in _disagreement(row(20.0), None)
    less = _disagreement(row(5.0, cosim_E_loss_J=0.0), None)
    assert "Reason: tracking effort" not in less and "tracking effort: the joints left the plan" in less
    stored = _disagreement(row(20.0, cosim_E_stored_delta_J=4.0), None)
    assert "left in the accumulators (ΔE_stored) 4" in stored
    # losses 8 of the 10 J excess: they alone are the reason; 4 J of losses and 5 J still in the accumulators:
    # both, the larger first; 3 J and 2 J explain too little: tracking effort (0.02 rad) is named instead
    assert stored.endswith("Reason: actuator losses the criterion does not count.")
    both = _disagreement(row(20.0, cosim_E_loss_J=4.0, cosim_E_stored_delta_J=5.0), None)
    assert "Reason: energy charged into the IEHA accumulators" in both
    assert both.endswith("and actuator losses the criterion does not count.")
    assert "Reason: tracking effort" in _disagreement(row(20.0, cosim_E_loss_J=3.0, cosim_E_stored_delta_J=2.0), None)


def test_the_k_column_shows_the_stiffness_of_the_cases_mode() -> None:
    """Gait 3's mode 6 engages its spring in double support only: K is that stiffness, not the single support's 0."""
    from types import SimpleNamespace

    from studies.study.table import _stiffness

    mode6 = SimpleNamespace(springs=[0.0] * 6, springs_double_support=[198.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert _stiffness(mode6) == 198.0  # type: ignore[arg-type]
    single = SimpleNamespace(springs=[0.0, 80.0, 0.0, 0.0, 80.0, 0.0], springs_double_support=None)
    assert _stiffness(single) == 80.0  # type: ignore[arg-type]
