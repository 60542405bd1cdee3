"""The co-simulation step of a study: each best optimum walked, resumed, re-checked and diagnosed; FMU parameters in
the walk's key."""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
from pathlib import Path

import pytest

from studies.study.report import (
    COSIM_COLUMNS,
    study_table,
    write_report,
)
from studies.study.runner import (
    Unit,
    run_study,
)
from studies.study.spec import load_study
from studies.study.store import COSIM_START
from tests.study_helpers import N_UNITS, TINY, _write, tiny_run


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """The tiny study file and its output directory after one uninterrupted run through the CLI (run once per test
    process: :func:`tests.study_helpers.tiny_run`)."""
    return tiny_run(tmp_path_factory)


def test_cosim_step_walks_each_best_optimum_and_resumes(
    tiny: tuple[Path, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    study, reference_out = tiny
    text = study.read_text() + '\n[cosim]\nactuator = "ideal"\nsteps = 1\n'
    spec = load_study(_write(tmp_path, text))
    out = tmp_path / "out"
    shutil.copytree(reference_out / "units", out / "units")  # the optimisations are the same units
    summary = run_study(spec, out, workers=2, progress=False)
    assert summary.planned == 2 * N_UNITS and summary.reused == N_UNITS and summary.computed == N_UNITS
    walks = [r for r in summary.records if r.key.start == COSIM_START]
    assert len(walks) == N_UNITS and all(r.status == "completed" for r in walks), [r.reason for r in walks]
    best = {(r.key.case, r.key.speed): r for r in summary.records if r.key.start == 0}
    for walk in walks:  # each walk names the optimum it walked
        assert walk.inputs["optimum"]["digest"] == best[(walk.key.case, walk.key.speed)].key.digest
    table, _ = study_table(spec, summary.records)
    assert set(COSIM_COLUMNS) <= set(table.columns)
    assert (table["cosim_status"] == "completed").all()
    assert (table["cosim_energy_per_metre"] > 0).all() and (table["cosim_steps"] == 1).all()
    assert (table["cosim_balance_residual"] < 1e-2).all()  # issue #7: the whole robot closes to 1 %
    assert (table["cosim_tracking_error_max_rad"] < 1e-3).all()
    assert (table["cosim_criterion"] == "energy").all()
    report = write_report(spec, summary.records, out).read_text()
    assert "## Co-simulation (ideal, 1 steps" in report
    assert (out / "figures" / "cosim_energy.png").is_file() and (out / "figures" / "cosim_working_modes.png").is_file()
    again = run_study(spec, out, workers=1, progress=False)
    assert again.computed == 0 and again.reused == 2 * N_UNITS
    # The co-simulation's physics check (issue #9): a walk whose robot balance does not close is not reported.
    walk = next(r for r in again.records if r.key.start == COSIM_START)
    summary_path = walk.path / "summary.json"
    data = json.loads(summary_path.read_text())
    data["robot"]["residual_rel"] = 0.5
    summary_path.write_text(json.dumps(data))
    table, _ = study_table(spec, again.records)
    row = table[(table.case == walk.key.case) & (table.speed == walk.key.speed)].iloc[0]
    assert row.cosim_status == "recheck_failed" and "robot energy balance" in row.cosim_reason
    assert math.isnan(row.cosim_vs_criterion_pct)
    # A stopped walk's diagnosis (cosim.diagnosis) reaches the table and the report's list of stopped walks.
    other = next(r for r in again.records if r.key.start == COSIM_START and r is not walk)
    data = json.loads((other.path / "summary.json").read_text())
    data["torque_shortfall"] = {"joint": "right_knee", "t": 0.123, "demand": 10.0, "delivered": 93.1, "unmet_J": 0.2}
    data["ideal_actuator_walk"] = {"status": "completed", "reason": "", "t_status_s": 1.0, "steps_completed": 1}
    (other.path / "summary.json").write_text(json.dumps(data))
    records = [dataclasses.replace(r, status="slip", reason="toe slid") if r is other else r for r in again.records]
    table, _ = study_table(spec, records)
    row = table[(table.case == other.key.case) & (table.speed == other.key.speed)].iloc[0]
    assert (row.cosim_shortfall_joint, row.cosim_shortfall_delivered_Nm, row.cosim_ideal_status) == (
        "right_knee",
        93.1,
        "completed",
    )
    report = write_report(spec, records, out).read_text()
    assert (
        f"- {other.key.case} at {other.key.speed:g} m/s: slip: toe slid; largest actuator torque error in the 20 ms "
        "before the stop: right knee (ideal) 93.1 N·m delivered against 10.0 N·m asked at t = 0.123 s; power limit: "
        "0.2 J asked and not delivered; with the ideal actuator at every joint: completed"
    ) in report, report
    assert "Of the 1 walks that stopped with an actuator FMU at some joint, 1 complete 1 steps" in report
    # An actuator rebuilt from changed sources (cosim.actuators.build_digest) re-runs the walks, and only them.
    import cosim.actuators

    monkeypatch.setattr(cosim.actuators, "build_digest", lambda names, presets=None: "another build")
    rebuilt = run_study(spec, out, workers=1, progress=False)
    assert rebuilt.computed == N_UNITS and rebuilt.reused == N_UNITS
    assert all(r.inputs["build"] == "another build" for r in rebuilt.records if r.key.start == COSIM_START)


def test_cosim_parameters_reach_the_walk_and_its_key(tmp_path: Path) -> None:
    """``[cosim] parameters``: FMU parameters over the presets per joint kind, in the walk's payload (so in its
    key: another value re-runs the walk) and in the report's label."""
    from studies.study.runner import cosim_payload
    from studies.study.store import UnitKey, UnitRecord

    text = TINY + '\n[cosim]\nactuator = "ieha"\nparameters = { knee = { tau_direction = 0.1 } }\n'
    spec = load_study(_write(tmp_path, text))
    assert spec.cosim.parameters == (("knee", (("tau_direction", 0.1),)),)
    assert "knee tau_direction = 0.1" in spec.cosim.label
    best = UnitRecord(UnitKey(spec.name, "A", 0.4, 0, "d0"), "optimal", "", 0.0, "", tmp_path, {})
    walk = Unit("A", 0.4, COSIM_START, [("A", 0.4, 0)])
    payload, key = cosim_payload(spec, walk, best)
    assert payload["parameters"] == {"knee": {"tau_direction": 0.1}}
    other = load_study(_write(tmp_path, text.replace("0.1", "0.2")))
    assert cosim_payload(other, walk, best)[1].digest != key.digest


def test_rocking_landing_reaches_the_walk_and_its_key(tmp_path: Path) -> None:
    """``[cosim] rocking_landing``: in the walk's payload only when set (the stored walks of a file without it keep
    their keys), another key when set, and the walk's CoSimSettings get it; not a boolean is a named error."""
    from studies.study.runner import cosim_payload
    from studies.study.store import UnitKey, UnitRecord
    from studies.study.workers import run_cosim_unit

    text = TINY + '\n[cosim]\nactuator = "ideal"\nsteps = 1\n'
    plain = load_study(_write(tmp_path, text))
    rocking = load_study(_write(tmp_path, text + "rocking_landing = true\n"))
    assert not plain.cosim.rocking_landing and rocking.cosim.rocking_landing
    best = UnitRecord(UnitKey(plain.name, "A", 0.4, 0, "d0"), "optimal", "", 0.0, "", tmp_path, {})
    walk = Unit("A", 0.4, COSIM_START, [("A", 0.4, 0)])
    payload, key = cosim_payload(plain, walk, best)
    assert "rocking_landing" not in payload
    payload_on, key_on = cosim_payload(rocking, walk, best)
    assert payload_on["rocking_landing"] is True and key_on.digest != key.digest
    seen = []
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr("studies.cosim_command.reference_gait", lambda result, storage=None: object())
        mp.setattr("cosim.run_cosim", lambda reference, settings: seen.append(settings) or 1 / 0)
        run_cosim_unit({**payload_on, "result": None})
    assert seen and seen[0].rocking_landing
    with pytest.raises(ValueError, match="rocking_landing"):
        load_study(_write(tmp_path, text + 'rocking_landing = "yes"\n'))


def test_also_every_joint_walks_each_optimum_again_with_the_actuator_everywhere(
    tiny: tuple[Path, Path], tmp_path: Path
) -> None:
    """``[cosim] also_every_joint``: each best optimum is walked a second time with the study's actuator at all six
    joints (the ``joints`` choices dropped); that walk is the one run_cosim gives with the actuator everywhere, and its
    status, energy and stops reach the table, the report and the Findings. Asked without a joint on another actuator,
    or of the ideal actuator, it is a named error."""
    from cosim import ActuatorSpec, CoSimSettings, run_cosim
    from cosim.output import summarise
    from studies.cosim_command import reference_gait
    from studies.gait.result import GaitResult
    from studies.study.columns import EVERY_JOINT_COLUMNS
    from studies.study.every_joint import EVERY_JOINT_WALK

    study, reference_out = tiny
    cosim = '\n[cosim]\nactuator = "electric"\njoints = { knee = "ideal" }\nsteps = 1\n'
    text = study.read_text() + cosim + "also_every_joint = true\n"
    spec = load_study(_write(tmp_path, text))
    assert spec.cosim.also_every_joint and spec.cosim.every_joint_spec().name_for("knee") == "electric"
    out = tmp_path / "out"
    shutil.copytree(reference_out / "units", out / "units")
    summary = run_study(spec, out, workers=2, progress=False)
    walks = [r for r in summary.records if r.key.start == COSIM_START]
    assert len(walks) == N_UNITS
    table, _ = study_table(spec, summary.records)
    assert list(table.columns[-len(EVERY_JOINT_COLUMNS) :]) == list(EVERY_JOINT_COLUMNS)
    assert (table["cosim_every_joint_status"] != "").all(), table["cosim_every_joint_reason"]
    walk = walks[0]
    second = walk.cosim_summary()[EVERY_JOINT_WALK]
    optimum = next(r for r in summary.records if r.key.digest == walk.inputs["optimum"]["digest"])
    direct = run_cosim(
        reference_gait(GaitResult.load(optimum.path)), CoSimSettings(n_steps=1, actuator=ActuatorSpec("electric"))
    )
    assert second["status"] == direct.status and second["steps_completed"] == direct.steps_completed
    per_metre = summarise(direct)[0].get("energy_per_metre_J_per_m")
    if direct.completed:
        assert second["energy_per_metre_J_per_m"] == pytest.approx(per_metre, rel=1e-12)
    report = write_report(spec, summary.records, out).read_text()
    done = int((table["cosim_every_joint_status"] == "completed").sum())
    assert "### With electric at every joint" in report and f"{done} of {N_UNITS} complete 1 steps" in report
    findings = report.split("## Findings")[1].split("\n## ")[0]
    assert f"- With electric at every joint, {done} of {N_UNITS} optima complete 1 steps" in findings
    for bad, said in (
        (study.read_text() + '\n[cosim]\nactuator = "electric"\nalso_every_joint = true\n', "already drives every"),
        (
            study.read_text()
            + '\n[cosim]\nactuator = "ideal"\njoints = { knee = "electric" }\nalso_every_joint = true\n',
            "ideal actuator at every joint",
        ),
        (study.read_text() + cosim + 'also_every_joint = "yes"\n', "also_every_joint"),
    ):
        with pytest.raises(ValueError, match=said):
            load_study(_write(tmp_path, bad))


def test_the_report_counts_the_walks_that_rocked_an_off_flat_touchdown_flat() -> None:
    """``cosim_off_flat_touchdowns`` (``[cosim] rocking_landing``): the report says in how many walks a swing foot
    touched down off flat and rocked, how many of those completed, and the most in one walk; none, nothing."""
    import pandas as pd

    from studies.study.cosim_section import rocking_lines

    statuses = ["completed", "completed", "zmp", "fall"]
    table = pd.DataFrame({"cosim_off_flat_touchdowns": [0, 3, 1, float("nan")], "cosim_status": statuses})
    (line,) = [x for x in rocking_lines(table) if x]
    assert "in 2 walks, 1 of them completed" in line and "up to 3 such touchdowns" in line
    assert rocking_lines(table.assign(cosim_off_flat_touchdowns=0)) == []
