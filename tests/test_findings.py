"""report.md's Findings (studies.study.findings) and the two-seed replicate (studies.study.replicate): every sentence
read from the table, and the lower of two runs published with their agreement."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from multibody.errors import StoreError
from studies.cli import main
from studies.study.findings import SAME_COST_PCT, equal_cost_speeds, findings_section, speed_ranges
from studies.study.manifest import read_manifest
from studies.study.replicate import AGREE_PCT, REPLICATE_COLUMNS, REPLICATE_JSON
from studies.study.report import report_dir
from studies.study.spec import load_study
from tests.study_helpers import _write, tiny_run

STUDY = """\
[study]
name = "f"
gait = 2
objective = "torque"
reference = "A"

[speeds]
values = [0.2, 0.4, 0.6, 0.8]

[cases.A]
case = "A"

[cases.B]
case = "B1"
joint = "knee"
k_max = 300.0

[cases.C1]
case = "C1"
"""


def _table(saving_b: list[float], saving_c: list[float], k: list[float], beta: list[float]) -> pd.DataFrame:
    speeds = [0.2, 0.4, 0.6, 0.8]
    rows = []
    for label, saving in (("A", [0.0] * 4), ("B", saving_b), ("C1", saving_c)):
        for i, v in enumerate(speeds):
            rows.append(
                {
                    "case": label,
                    "speed": v,
                    "status": "optimal",
                    "saving_pct": saving[i],
                    "K": k[i] if label == "B" else math.nan,
                    "beta": beta[i] if label == "C1" else math.nan,
                }
            )
    return pd.DataFrame(rows)


def test_findings_state_ranges_largest_saving_crossing_and_bounds(tmp_path: Path) -> None:
    spec = load_study(_write(tmp_path, STUDY))
    table = _table([10.0, 30.0, 0.2, -5.0], [-1.0, -2.0, -3.0, -4.0], [0.0, 120.0, 300.0, 299.99], [0.1, 0.2, 1.2, 0.3])
    text = "\n".join(findings_section(spec, table))
    assert text.startswith("\n## Findings")
    assert "B saves more than 0.5 % against A at 0.2–0.4 m/s; its largest saving is 30.0 % at 0.4 m/s" in text
    assert f"it costs the same within {SAME_COST_PCT:g} % at 0.6 m/s" in text
    assert "C1 saves nothing beyond 0.5 % against A at its 4 speeds; it costs least extra (1.0 %) at 0.2 m/s" in text
    assert "B's optimised K lies in 0.0–300.0 N·m/rad, on its lower bound (0) at 0.2 m/s" in text
    assert "and on its upper bound (300) at 0.6, 0.8 m/s" in text  # 299.99 is within 1e-3 of the span from the bound
    assert "C1's optimised β lies in 5.7–68.8°, on its upper bound (68.8°) at 0.6 m/s" in text
    assert "A saves" not in text  # the reference is not compared with itself


def test_a_sign_change_of_the_saving_is_an_equal_cost_speed() -> None:
    speeds = np.array([0.2, 0.4, 0.6, 0.8])
    assert equal_cost_speeds(speeds, np.array([10.0, 2.0, -2.0, -6.0])) == pytest.approx([0.5])
    assert equal_cost_speeds(speeds, np.array([10.0, 0.1, -0.1, 5.0])) == []  # within ±0.5 %: no crossing
    assert speed_ranges([0.2, 0.4, 0.8], [0.2, 0.4, 0.6, 0.8]) == "0.2–0.4, 0.8 m/s"


def test_findings_without_an_optimum_say_so(tmp_path: Path) -> None:
    spec = load_study(_write(tmp_path, STUDY))
    table = _table([1.0] * 4, [1.0] * 4, [1.0] * 4, [0.1] * 4).assign(status="infeasible")
    assert findings_section(spec, table)[-1] == "- No optimal point yet: nothing to state."


def _replicate_of(out: Path, dest: Path, seed: int) -> Path:
    """A copy of a study store presented as the same study run with another seed."""
    shutil.copytree(out, dest)
    manifest = json.loads((dest / "manifest.json").read_text())
    manifest["seed"] = seed  # as `hydroid study run --seed` records it
    (dest / "manifest.json").write_text(json.dumps(manifest))
    return dest


def test_the_replicate_is_compared_point_by_point_and_the_lower_run_published(
    tmp_path_factory: pytest.TempPathFactory, tmp_path: Path
) -> None:
    _, tiny_out = tiny_run(tmp_path_factory)
    out = tmp_path / "a"
    shutil.copytree(tiny_out, out)
    other = _replicate_of(tiny_out, tmp_path / "b", seed=4)
    _, records = read_manifest(other)
    lowered = next(r for r in records if r.key.case == "C1" and r.key.speed == 0.5 and r.key.start == 0)
    unit = json.loads((lowered.path / "unit.json").read_text())
    unit["inputs"]["objective_value"] *= 0.9  # the replicate claims a 10 % lower optimum at C1, 0.5 m/s
    (lowered.path / "unit.json").write_text(json.dumps(unit))
    result = json.loads((lowered.path / "result.json").read_text())
    result["provenance"]["git_commit"] = "f" * 40  # and was computed by another commit
    (lowered.path / "result.json").write_text(json.dumps(result))

    report_dir(out, replicate=other)
    table = pd.read_csv(out / "table.csv")
    assert list(table.columns[-len(REPLICATE_COLUMNS) :]) == list(REPLICATE_COLUMNS)  # the documented order
    assert json.loads((out / REPLICATE_JSON).read_text())["store"] == str(other.resolve())
    point = (table["case"] == "C1") & (table["speed"] == 0.5)
    assert table.loc[point, "published_seed"].tolist() == [4]
    assert table.loc[point, "seed_gap_pct"].iloc[0] == pytest.approx(100 / 9, rel=1e-9)
    assert not table.loc[point, "seeds_agree"].iloc[0]
    assert table.loc[~point, "seeds_agree"].all() and (table.loc[~point, "published_seed"] == 3).all()
    assert (table.loc[~point, "seed_gap_pct"] <= AGREE_PCT).all()
    report = (out / "report.md").read_text()
    assert "two runs with seeds 3 and 4 agree within 0.5 % at 3 of 4 points (75 %)" in report
    assert "- C1 at 0.5 m/s: seed 3" in report and "seed 4 is lower" in report

    report_dir(out)  # the link stays
    assert "published_seed" in pd.read_csv(out / "table.csv")
    # the provenance names the commits of both runs, whose rows the table mixes
    from studies.study.publish import PROVENANCE, publish

    provenance = json.loads((publish(out, tmp_path / "published") / PROVENANCE).read_text())
    assert "f" * 40 in provenance["results_git_commits"] and len(provenance["results_git_commits"]) >= 2


def test_a_replicate_with_the_same_seed_or_of_another_study_is_refused(
    tmp_path_factory: pytest.TempPathFactory, tmp_path: Path
) -> None:
    _, tiny_out = tiny_run(tmp_path_factory)
    same = _replicate_of(tiny_out, tmp_path / "same", seed=3)
    with pytest.raises(StoreError, match="same seed"):
        report_dir(tiny_out, replicate=same)
    assert main(["study", "report", str(tiny_out), "--replicate", str(tmp_path / "nowhere")]) == 4
    assert not (tiny_out / REPLICATE_JSON).exists()


def test_every_replicate_column_is_in_the_data_dictionary() -> None:
    from studies.columns_dictionary import entry_for
    from studies.study.replicate import REPLICATE_COLUMNS

    assert [c for c in REPLICATE_COLUMNS if entry_for(c, "table.csv") is None] == []


def _walk(tmp_path: Path, case: str, speed: float, energy: float, parts: dict | None, periodic: bool = True):
    """A completed walk's unit record with its summary's periodic cycle (``parts`` None: a summary without them)."""
    from studies.study.store import COSIM_START, UnitKey, UnitRecord

    path = tmp_path / f"{case}-{speed:g}"
    path.mkdir()
    summary = {"status": "completed", "periodic": periodic, "periodic_energy_per_metre_J_per_m": energy}
    if parts is not None:
        summary["periodic_parts_J_per_m"] = parts
    (path / "summary.json").write_text(json.dumps(summary))
    return UnitRecord(UnitKey("f", case, speed, COSIM_START, "0"), "completed", "", 0.0, "w", path, {})


def test_measured_savings_set_the_walks_saving_in_parts_beside_the_criterions(tmp_path: Path) -> None:
    """studies.study.measured_savings: per speed the co-simulated saving (periodic E/m) beside the criterion's, and the
    parts in percentage points of the reference's E/m, which add up to the co-simulated saving."""
    from studies.study.measured_savings import measured_savings_section

    spec = load_study(_write(tmp_path, STUDY))
    table = _table([10.0, 30.0, 0.2, -5.0], [-1.0] * 4, [1.0] * 4, [0.1] * 4)
    a = {"E_mech": 10.0, "E_loss_motor": 5.0, "E_loss_pump": 4.0, "E_loss_other": 0.5, "E_stored_delta": 0.5}
    b = {"E_mech": 9.0, "E_loss_motor": 4.0, "E_loss_pump": 1.0, "E_loss_other": 0.0, "E_stored_delta": -1.0}
    walks = [
        _walk(tmp_path, "A", 0.4, 20.0, a),
        _walk(tmp_path, "B", 0.4, 13.0, b),
        _walk(tmp_path, "A", 0.6, 20.0, a),
        _walk(tmp_path, "B", 0.6, 13.0, b, periodic=False),  # not in its periodic steady state: not compared
        _walk(tmp_path, "C1", 0.4, 25.0, None),  # without parts and without a time series to recompute them
    ]
    lines = measured_savings_section(spec, table, walks)
    assert lines[1] == "## Measured savings (co-simulated against A)"
    header = next(line for line in lines if line.startswith("| case"))
    assert header.endswith("| joint work | motor | pump | other losses | stored |")
    rows = [line for line in lines if line.startswith("| B ")]
    # 100 (20 − 13) / 20 = 35 %: joint work 5, motor 5, pump 15, other 2.5, stored 7.5 points
    assert rows == ["| B | 0.4 | 30.0 | 35.0 | 13.000 | 20.000 | 5.0 | 5.0 | 15.0 | 2.5 | 7.5 |"]
    assert not any(line.startswith("| C1 ") for line in lines)
    assert measured_savings_section(spec, table, walks[:1]) == [], "no case walked beside the reference"


def test_the_storage_table_lists_every_joint_with_an_actuator_model(tmp_path: Path) -> None:
    """The working-mode table of a storing walk (studies.study.cosim_section): every physical joint whose actuator
    reports losses or storage, in each working mode, not only the knees; an ideal joint (no losses) is left out."""
    from studies.study.cosim_section import _storage_lines

    walk = _walk(tmp_path, "B", 0.4, 13.0, {})
    row = {"E_el": 1.0, "E_stored_in": 0.0, "E_reused": 0.0, "E_loss": 0.5, "E_loss_motor": 0.5}
    joints = pd.DataFrame(
        [
            {"joint": "left_knee", "working_mode": "storage", **row, "E_stored_in": 0.3},
            {"joint": "left_ankle", "working_mode": "normal", **row},
            {"joint": "left_hip", "working_mode": "normal", **row, "E_loss": 0.0, "E_loss_motor": 0.0},
        ]
    )
    joints.to_csv(walk.path / "energy_joints.csv", index=False)
    shown = [line.split(" | ")[2] for line in _storage_lines([walk]) if line.startswith("| B ")]
    assert shown == ["left_knee", "left_ankle"]
