"""The study runner: a killed run resumes, Dask gives the same table, unit keys and structures, the worker
processes and their lanes, warm starts and derived β."""

from __future__ import annotations

import dataclasses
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

from studies.study.report import (
    read_manifest,
    study_table,
)
from studies.study.runner import (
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
from studies.study.store import COSIM_START, ResultStore
from tests.study_helpers import N_UNITS, ROOT, TINY, _bad, _write, tiny_run


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """The tiny study file and its output directory after one uninterrupted run through the CLI (run once per test
    process: :func:`tests.study_helpers.tiny_run`)."""
    return tiny_run(tmp_path_factory)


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


def test_the_manifest_keeps_the_study_text_that_ran(tiny: tuple[Path, Path], tmp_path: Path) -> None:
    """A study file edited while its study runs: the manifest (and so the report and its provenance) keeps the text
    the run was read from, not the edited file's."""
    import json

    from studies.study.report import write_manifest

    study, reference_out = tiny
    copy = _write(tmp_path, study.read_text())
    spec = load_study(copy)
    copy.write_text(copy.read_text() + '\n[cosim]\nactuator = "ieha"\n')  # edited after the run read it
    out = tmp_path / "out"
    shutil.copytree(reference_out / "units", out / "units")
    summary = run_study(spec, out, workers=1, progress=False)
    write_manifest(spec, out, summary.records)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["study_text"] == study.read_text()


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
        workers = [p for pool in executor.pools for p in pool._processes.values()]
        executor.close()
        assert workers and not any(p.is_alive() for p in workers), "close() returns once its workers have exited"
    finally:
        runner.COMPILATION_CACHE = old
    for key, value in runner.SINGLE_THREAD_ENV.items():
        assert env.get(key) == value, key
    assert env.get("JAX_COMPILATION_CACHE_DIR") == str(tmp_path / "cache")
    assert {k: os.environ.get(k) for k in runner.SINGLE_THREAD_ENV} == before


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
