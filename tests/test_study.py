"""The study runner (issue #8): a tiny study end to end, savings, kill and resume, Dask, bad study files."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from studies.cli import main
from studies.study.nesting import NESTING_TOLERANCE
from studies.study.report import (
    COSIM_COLUMNS,
    FIGURE_FILES,
    K_SWEEP_CSV,
    RECHECK_FAILED,
    TABLE_COLUMNS,
    read_manifest,
    study_table,
    write_report,
)
from studies.study.runner import (
    CASE_START,
    SINGLE_THREAD_ENV,
    WARM_START,
    WARM_START_DOWN,
    AffinityLanes,
    Progress,
    Unit,
    derived_knee_angle,
    plan_units,
    run_study,
    run_unit,
    structure_of,
    unit_payload,
)
from studies.study.spec import load_study
from studies.study.store import COSIM_START, RESEED_START, ResultStore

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


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """The tiny study file and its output directory after one uninterrupted run through the CLI."""
    tmp = tmp_path_factory.mktemp("tiny")
    study = _write(tmp, TINY)
    out = tmp / "out"
    assert main(["study", "run", str(study), "--out", str(out), "--workers", "2", "--quiet"]) == 0
    return study, out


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


def _count_units(out: Path) -> int:
    return len(list((out / "units").rglob("unit.json"))) if (out / "units").is_dir() else 0


def test_a_killed_run_resumes_without_recomputing(tiny: tuple[Path, Path], tmp_path: Path) -> None:
    study, reference_out = tiny
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        [sys.executable, "-m", "studies.cli", "study", "run", str(study), "--out", str(out), "--workers", "1"],
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 120
        while _count_units(out) < 1 and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    done = _count_units(out)
    assert 1 <= done < N_UNITS, "the run must be killed after its first finished unit and before the last"
    store = ResultStore(out)
    assert len(store.records()) == done  # every unit in the store is whole

    spec = load_study(study)
    summary = run_study(spec, out, workers=2, progress=False)
    assert summary.reused == done and summary.computed == N_UNITS - done
    again = run_study(spec, out, workers=2, progress=False)
    assert again.computed == 0 and again.reused == N_UNITS
    resumed, _ = study_table(spec, summary.records)
    uninterrupted = pd.read_parquet(reference_out / "table.parquet")
    pd.testing.assert_frame_equal(resumed.reset_index(drop=True), uninterrupted, check_dtype=False)


def test_dask_local_cluster_gives_the_same_table(tiny: tuple[Path, Path], tmp_path: Path) -> None:
    import distributed

    study, reference_out = tiny
    spec = load_study(study)
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        env=dict(SINGLE_THREAD_ENV),
    ) as cluster:
        address = cluster.scheduler_address  # what `hydroid study run --scheduler ADDRESS` passes
        assert address.startswith("tcp://127.0.0.1:")
        summary = run_study(spec, tmp_path / "dask", scheduler=address, progress=False)
    assert summary.computed == N_UNITS
    workers = {r.worker for r in summary.records}
    assert all(w and not w.endswith(f":{os.getpid()}") for w in workers)  # ran on the cluster's processes
    table, _ = study_table(spec, summary.records)
    pd.testing.assert_frame_equal(
        table.reset_index(drop=True), pd.read_parquet(reference_out / "table.parquet"), check_dtype=False
    )


def test_a_changed_setting_invalidates_only_what_it_changes(tmp_path: Path) -> None:
    base = load_study(_write(tmp_path, TINY, "a.toml"))
    changed = load_study(_write(tmp_path, TINY.replace('case = "C1"', 'case = "C1"\nknee_angle = 5.0'), "b.toml"))
    regrid = load_study(_write(tmp_path, TINY.replace("n_grid = 21", "n_grid = 25"), "c.toml"))

    def digests(spec) -> dict:
        return {u.ident: unit_payload(spec, u, None, None)[1].digest for u in plan_units(spec)}

    a, b, c = digests(base), digests(changed), digests(regrid)
    assert a.keys() == b.keys() == c.keys() and len(a) == N_UNITS
    for ident in a:
        assert (a[ident] == b[ident]) == (ident[0] == "A")  # only C1's units change
        assert a[ident] != c[ident]  # the grid changes every unit
    assert len(set(a.values())) == N_UNITS


def test_a_failing_unit_is_recorded_with_its_reason(tmp_path: Path) -> None:
    spec = load_study(_write(tmp_path, TINY))
    payload, key = unit_payload(spec, plan_units(spec)[0], None, None)
    outcome = run_unit({**payload, "gait": 7})
    assert outcome["status"] == "error" and outcome["result"] is None
    assert "gait" in outcome["reason"]
    store = ResultStore(tmp_path / "out")
    rec = store.put(key, payload, None, outcome["status"], outcome["reason"], outcome["wall_time_s"])
    assert rec.status == "error" and "gait" in rec.reason
    assert not store.has(key)  # errors are retried on the next run
    assert store.has(key, retry_errors=False)


def test_progress_line_has_an_eta() -> None:
    bar = Progress(4, enabled=False)
    assert "ETA --:--" in bar.line()
    bar.step(reused=True)  # a unit from the store says nothing about the time per unit
    assert "1/4 units" in bar.line() and "ETA --:--" in bar.line()
    bar.step()
    line = bar.line("A v=0.4 s0 optimal")
    assert re.search(r"2/4 units\s+50%.*ETA \d+:\d\d", line) and line.endswith("A v=0.4 s0 optimal")


def test_units_of_one_case_share_a_structure_and_cases_do_not(tmp_path: Path) -> None:
    spec = load_study(_write(tmp_path, TINY))
    units = plan_units(spec)
    structures = {u.ident: structure_of(unit_payload(spec, u, None, None if u.start == 0 else [0.0])[0]) for u in units}
    assert len(set(structures.values())) == 2
    for ident, structure in structures.items():
        assert all((structure == other) == (ident[0] == i[0]) for i, other in structures.items())


def test_affinity_lanes_balance_structures_and_steal_when_idle() -> None:
    lanes: AffinityLanes[str] = AffinityLanes(2)
    # Four structures, 3 units each, added as the run loop submits them (round-robin over the cases).
    homes = {s: lanes.add(s, f"{s}{k}") for k in range(3) for s in "ABCD"}
    assert homes == {"A": 0, "B": 1, "C": 0, "D": 1}  # two structures, six units a lane
    assert [len(q) for q in lanes.queues] == [6, 6]
    # Each lane runs its own units, oldest first, one at a time.
    assert (lanes.take(0), lanes.take(1)) == ("A0", "B0") and lanes.idle() == []
    for _ in range(5):  # lane 0 finishes the rest of its six (A and C) while lane 1 is still on B0
        lanes.free(0)
        lanes.take(0)
    lanes.free(0)
    # Lane 0 is out of work: it steals the newest of lane 1's units, not waiting for lane 1 to finish.
    assert lanes.take(0) == "D2" and lanes.queues[1][-1][1] == "B2"
    lanes.free(0)
    assert lanes.take(0) == "D1"  # a structure it has already run comes first (no second trace) ...
    lanes.free(0)
    assert lanes.take(0) == "D0"
    lanes.free(0)
    assert lanes.take(0) == "B2"  # ... then the newest
    lanes.free(0)
    lanes.free(1)
    assert lanes.take(1) == "B1" and lanes.take(0) is None  # nothing left to steal: idle, not an error
    assert lanes.idle() == [0]
    # A structure first seen later goes to the lane with the least work (queued + running).
    assert lanes.add("E", "E0") == 0


def _bad(text: str, tmp_path: Path) -> str:
    path = _write(tmp_path, text)
    with pytest.raises(ValueError) as exc:
        load_study(path)
    message = str(exc.value)
    assert str(path) in message and len(message.splitlines()) == 1
    return message


def _line_of(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), start=1) if needle in line)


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


def test_warm_start_adds_a_start_from_the_previous_speeds_optimum(tiny: tuple[Path, Path], tmp_path: Path) -> None:
    study, reference_out = tiny
    text = study.read_text().replace("seed = 3", "seed = 3\nwarm_start = true")
    text = text.replace('[cases.C1]\ncase = "C1"\n', "")
    spec = load_study(_write(tmp_path, text))
    out = tmp_path / "out"
    cold = ResultStore(reference_out)
    for r in cold.records("tiny"):
        if r.key.case == "A":  # the cold starts are the same units: reused
            shutil.copytree(r.path, out / r.path.relative_to(reference_out))
    summary = run_study(spec, out, workers=1, progress=False)
    assert summary.reused == 2 and summary.computed == 1
    (warm,) = [r for r in summary.records if r.key.start == WARM_START]
    first = next(r for r in summary.records if r.key.speed == 0.4)
    assert warm.key.speed == 0.5 and warm.inputs["x0"] == first.inputs["x"]  # from the optimum at 0.4 m/s
    assert warm.status == "optimal", warm.reason
    table, _ = study_table(spec, summary.records)
    row = table[table["speed"] == 0.5].iloc[0]
    assert row["starts"] == 2 and row["best_start"] in (0, WARM_START)
    assert row["objective_value"] == min(r.inputs["objective_value"] for r in summary.records if r.key.speed == 0.5)


def test_downward_warm_start_starts_from_the_next_speeds_best_optimum(tiny: tuple[Path, Path], tmp_path: Path) -> None:
    """``warm_start_down``: one more start at every speed but the last, from the best optimum at the next speed
    (its upward warm start included); the upward chain never waits for it."""
    study, reference_out = tiny
    text = study.read_text().replace("seed = 3", "seed = 3\nwarm_start = true\nwarm_start_down = true")
    text = text.replace('[cases.C1]\ncase = "C1"\n', "")
    spec = load_study(_write(tmp_path, text))
    units = {u.ident: u for u in plan_units(spec)}
    down = units[("A", 0.4, WARM_START_DOWN)]
    assert set(down.depends_on) == {("A", 0.5, 0), ("A", 0.5, WARM_START)}
    assert ("A", 0.5, WARM_START_DOWN) not in units  # nothing above the last speed to come down from
    assert all(d[2] != WARM_START_DOWN for d in units[("A", 0.5, WARM_START)].depends_on)
    out = tmp_path / "out"
    for r in ResultStore(reference_out).records("tiny"):
        if r.key.case == "A":
            shutil.copytree(r.path, out / r.path.relative_to(reference_out))
    summary = run_study(spec, out, workers=1, progress=False)
    assert summary.computed == 2  # the upward warm start at 0.5 m/s, then the downward one at 0.4 m/s
    at_05 = [r for r in summary.records if r.key.speed == 0.5 and r.key.start != COSIM_START]
    best = min((r for r in at_05 if r.status == "optimal"), key=lambda r: r.inputs["objective_value"])
    (warm_down,) = [r for r in summary.records if r.key.start == WARM_START_DOWN]
    assert warm_down.key.speed == 0.4 and warm_down.inputs["x0"] == best.inputs["x"]
    table, _ = study_table(spec, summary.records)
    assert table[table["speed"] == 0.4].iloc[0]["starts"] == 2
    bad = _bad(text.replace("warm_start_down = true", 'warm_start_down = "yes"'), tmp_path)
    assert "warm_start_down" in bad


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
    # the closure does not start B1 from A's optimum again: the case start did
    assert all(r.inputs["reseeded_from"]["case"] == "B1" for r in summary.records if r.key.start == RESEED_START)
    assert start.status == "optimal", start.reason
    # no worse, to the nesting tolerance (measured: K stays 0 here, the objectives equal to 3e-7 relative)
    assert start.inputs["objective_value"] <= source.inputs["objective_value"] * (1 + NESTING_TOLERANCE)
    table, _ = study_table(spec, summary.records)
    assert table.loc[table["case"] == "B1", "starts"].item() == 2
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


def test_derived_beta_is_the_mean_of_the_source_cases_best_optima(tiny: tuple[Path, Path]) -> None:
    _, out = tiny
    spec, records = read_manifest(out)
    table, _ = study_table(spec, records)
    beta = derived_knee_angle([r for r in records if r.key.case == "C1"])
    assert beta == pytest.approx(table.loc[table["case"] == "C1", "beta"].mean(), rel=1e-12)
    assert derived_knee_angle([r for r in records if r.key.case == "A"]) is None  # no knee lock, no β
    c2 = dataclasses.replace(spec.cases["C1"], label="C2", case="C2", knee_angle_from="C1")
    derived = dataclasses.replace(spec, cases={**spec.cases, "C2": c2})
    payload, _ = unit_payload(derived, Unit("C2", 0.4, 0, needs_case="C1"), beta, None)
    assert payload["case_options"]["knee_angle"] == beta and payload["case_options"]["case"] == "C2"


@pytest.mark.parametrize("path", sorted((ROOT / "studies" / "examples").glob("*.toml")), ids=lambda p: p.name)
def test_example_study_files_are_valid(path: Path) -> None:
    spec = load_study(path)
    units = plan_units(spec)
    walks = len(spec.cases) * len(spec.speeds) if spec.cosim is not None else 0
    warm = len(spec.cases) * (len(spec.speeds) - 1) * (int(spec.warm_start) + int(spec.warm_start_down))
    case_starts = sum(c.start_from is not None for c in spec.cases.values()) * len(spec.speeds)
    assert len(units) == len(spec.cases) * len(spec.speeds) + walks + warm + case_starts  # one search unit each
    assert spec.reference in spec.cases


def _initial_environment(_payload: object = None) -> dict[str, str]:
    """The environment this process was started with (Linux: /proc/self/environ), not what it set later."""
    raw = Path("/proc/self/environ").read_bytes().split(b"\0")
    return dict(item.decode().split("=", 1) for item in raw if b"=" in item)


@pytest.mark.skipif(not Path("/proc/self/environ").exists(), reason="needs /proc")
def test_a_local_worker_starts_with_one_compute_thread(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The lanes' workers inherit the one-thread environment when they are spawned, before any import: set
    only by their initializer it came after numpy's OpenBLAS had started its threads, and two workers then ran
    3–4× slower side by side (runner._spawning_with). The main process's environment is left as it was.
    The test process sets the same environment itself (tests/conftest.py), so it is removed here first."""
    from studies.study import runner

    for key in runner.SINGLE_THREAD_ENV:
        monkeypatch.delenv(key, raising=False)
    before = {k: os.environ.get(k) for k in runner.SINGLE_THREAD_ENV}
    old = runner.COMPILATION_CACHE
    runner.COMPILATION_CACHE = tmp_path / "cache"
    try:
        executor = runner._LocalExecutor(1)
        env = executor._start(0, None, task=_initial_environment).result(timeout=120)
        executor.close()
    finally:
        runner.COMPILATION_CACHE = old
    for key, value in runner.SINGLE_THREAD_ENV.items():
        assert env.get(key) == value, key
    assert env.get("JAX_COMPILATION_CACHE_DIR") == str(tmp_path / "cache")
    assert {k: os.environ.get(k) for k in runner.SINGLE_THREAD_ENV} == before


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


def test_an_optimiser_option_added_later_leaves_old_unit_keys_unchanged(monkeypatch: pytest.MonkeyPatch) -> None:
    """A unit's key holds its optimiser settings; a field added after stores were written (``ADDED_SETTINGS``) is left
    out at its old-behaviour value, so adding the option invalidates no stored unit, and kept where it is set."""
    from studies.gait.optimize import OptimizerSettings
    from studies.study import runner

    monkeypatch.setattr(runner, "ADDED_SETTINGS", {"grid_refinements": 0})
    plain = runner.settings_payload(OptimizerSettings())
    assert "grid_refinements" not in plain
    assert OptimizerSettings(**plain) == OptimizerSettings(), "the worker rebuilds the same settings"
    refined = runner.settings_payload(OptimizerSettings(grid_refinements=1))
    assert refined["grid_refinements"] == 1 and OptimizerSettings(**refined).grid_refinements == 1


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
