"""Hostile use of the command line and the study runner (issue #29): every case ends with a documented exit status
(README, "Exit codes"), a one-line message and no traceback; nothing of the user's and no finished unit is deleted.

The CLI runs in this process (``studies.cli.main``) wherever it can; the kill, lock and Ctrl-C cases start it as a
process of its own. Fuzzed study files and result files come from ``hypothesis`` with bounded examples.
"""

from __future__ import annotations

import errno
import fcntl
import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from studies.cli import EXIT_FMU, EXIT_INTERRUPTED, EXIT_OS, EXIT_STORE, EXIT_USAGE, main
from studies.gait.result import GaitResult
from studies.gait.result_file import TIME_SPAN_TOLERANCE
from studies.study.lock import LOCK_FILE
from studies.study.store import ResultStore, UnitStatus
from tests.study_helpers import N_UNITS, ROOT, TINY, _write, tiny_run

#: Every exit status the command line documents (README, "Exit codes").
DOCUMENTED = {0, 1, EXIT_USAGE, EXIT_FMU, EXIT_STORE, EXIT_OS, EXIT_INTERRUPTED}
FUZZ = settings(
    max_examples=25,
    deadline=None,
    database=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """The tiny study and its output directory after one run through the CLI (tests.study_helpers)."""
    return tiny_run(tmp_path_factory)


@pytest.fixture
def store(tiny: tuple[Path, Path], tmp_path: Path) -> Path:
    """A copy of the tiny study's output directory, to damage."""
    return Path(shutil.copytree(tiny[1], tmp_path / "store"))


@pytest.fixture
def gait_dir(tiny: tuple[Path, Path], tmp_path: Path) -> Path:
    """A copy of an optimum of the tiny study (case A at 0.5 m/s): result.json and trajectory.csv."""
    unit = _unit_dirs(tiny[1], "A", 0.5)[0]
    out = tmp_path / "gait"
    out.mkdir()
    for name in ("result.json", "trajectory.csv"):
        shutil.copy(unit / name, out / name)
    return out


def _unit_dirs(out: Path, case: str, speed: float) -> list[Path]:
    return sorted((out / "units" / "tiny" / case / f"v{speed!r}").glob("s*"))


def cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """Run the CLI in this process: (exit status, stdout, stderr)."""
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:  # argparse
        code = int(exc.code or 0)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def refused(code: int, err: str, status: int, *needles: str) -> None:
    """An error: the status, one line on stderr that says each of ``needles``, no traceback."""
    assert code == status, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    for needle in needles:
        assert needle in err, err


def _no_work(monkeypatch: pytest.MonkeyPatch) -> None:
    """Any optimisation or walk fails the test: the refusal must come before the work."""

    def work(*args, **kwargs):
        raise AssertionError("the command started its work before checking --out")

    monkeypatch.setattr("studies.gait.optimize.optimize_gait", work)
    monkeypatch.setattr("cosim.run_cosim", work)


# ----------------------------------------------------------------------- 1. publish never deletes the user's files
def test_publish_refuses_a_folder_with_the_users_files(store: Path, tmp_path: Path, capsys) -> None:
    precious = tmp_path / "precious"
    precious.mkdir()
    (precious / "thesis.txt").write_text("draft")
    code, _, err = cli(["study", "report", store, "--publish", precious], capsys)
    refused(code, err, EXIT_USAGE, str(precious), "thesis.txt")
    assert (precious / "thesis.txt").read_text() == "draft" and sorted(os.listdir(precious)) == ["thesis.txt"]


def test_publish_into_the_study_own_store_is_refused(store: Path, capsys) -> None:
    before = sorted(str(p.relative_to(store)) for p in store.rglob("*"))
    for dest in (store, store / "figures", store.parent):
        code, _, err = cli(["study", "report", store, "--publish", dest], capsys)
        refused(code, err, EXIT_USAGE, "own output directory")
    assert sorted(str(p.relative_to(store)) for p in store.rglob("*")) == before


def test_publish_again_replaces_only_its_own_files(store: Path, tmp_path: Path, capsys) -> None:
    dest = tmp_path / "reports" / "tiny"
    code, _, err = cli(["study", "report", store, "--publish", dest], capsys)
    assert code == 0 and "Traceback" not in err
    provenance = json.loads((dest / "provenance.json").read_text())
    assert provenance["files"] == sorted(str(p.relative_to(dest)) for p in dest.rglob("*") if p.is_file())
    stale = dest / "figures" / "gone.png"  # a figure the previous publish wrote, that this one does not
    stale.write_bytes(b"png")
    listed = {**provenance, "files": [*provenance["files"], "figures/gone.png"]}
    (dest / "provenance.json").write_text(json.dumps(listed))
    assert cli(["study", "report", store, "--publish", dest], capsys)[0] == 0
    assert not stale.exists() and (dest / "report.md").is_file() and (dest / "results.csv").is_file()
    (dest / "notes.txt").write_text("mine")  # now the folder holds something that is not a publish's
    code, _, err = cli(["study", "report", store, "--publish", dest], capsys)
    refused(code, err, EXIT_USAGE, "notes.txt")
    assert (dest / "notes.txt").read_text() == "mine" and (dest / "report.md").is_file()


# ----------------------------------------------------------------------- 2. one run per store: the lock
def _hold_lock(out: Path, pid: int, host: str) -> int:
    """Take the store's lock as another process would (a file descriptor of our own, flocked)."""
    out.mkdir(parents=True, exist_ok=True)
    fd = os.open(out / LOCK_FILE, os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    os.write(fd, json.dumps({"pid": pid, "host": host, "command": "hydroid study run"}).encode())
    return fd


def test_a_held_store_is_refused_naming_its_holder(store: Path, tiny: tuple[Path, Path], capsys) -> None:
    fd = _hold_lock(store, 4242, "elsewhere")
    try:
        for args in (["study", "run", tiny[0], "--out", store, "--quiet"], ["study", "report", store]):
            code, _, err = cli(args, capsys)
            refused(code, err, EXIT_STORE, "PID 4242 on host elsewhere", str(store / LOCK_FILE))
            assert ("another --out" in err) == (args[1] == "run"), "only a run has an --out to change"
    finally:
        os.close(fd)


def test_a_report_of_an_unfinished_run_says_to_resume_it(store: Path, capsys) -> None:
    """A run interrupted (or killed) before its last unit leaves units and no manifest: ``study report`` names that
    and the command that finishes it, instead of calling the store's own files someone else's."""
    (store / "manifest.json").unlink()
    code, _, err = cli(["study", "report", store], capsys)
    refused(code, err, EXIT_USAGE, "no manifest.json", "has not finished", f"--out {store}")


@pytest.mark.parametrize(
    ("edit", "named"),
    [(("seed = 3", "seed = 4"), "seed 3 (this run: 4)"), (('name = "tiny"', 'name = "other"'), "study 'tiny'")],
    ids=["another seed", "another study"],
)
def test_a_run_of_another_study_or_seed_into_a_store_is_refused(
    edit: tuple[str, str], named: str, store: Path, tmp_path: Path, capsys, monkeypatch
) -> None:
    """It would replace the store's manifest and report, and another seed's units would pool with this seed's into one
    best: refused before any work, the store untouched."""
    _no_work(monkeypatch)
    other = tmp_path / "other.toml"
    other.write_text(TINY.replace(*edit))
    manifest = (store / "manifest.json").read_bytes()
    code, _, err = cli(["study", "run", other, "--out", store, "--quiet"], capsys)
    refused(code, err, EXIT_USAGE, named, "another --out")
    assert (store / "manifest.json").read_bytes() == manifest
    if "seed" in named:  # a first run that did not finish has no manifest: its stored units give its seed
        (store / "manifest.json").unlink()
        code, _, err = cli(["study", "run", other, "--out", store, "--quiet"], capsys)
        refused(code, err, EXIT_USAGE, named, "another --out")


def test_a_stale_lock_is_taken_over_with_a_message(store: Path, tiny: tuple[Path, Path], capsys) -> None:
    gone = subprocess.Popen(["true"])
    gone.wait()  # a PID of this host that no longer runs
    fd = _hold_lock(store, gone.pid, socket.gethostname())
    os.close(fd)  # its flock dies with it, as a killed run's does; the file stays
    code, out, err = cli(["study", "run", tiny[0], "--out", store, "--quiet", "--workers", "1"], capsys)
    assert code == 0 and f"taking over the lock of `hydroid study run` (PID {gone.pid}" in err, err
    assert f"{N_UNITS} from the store" in out and not (store / LOCK_FILE).exists()


def _start_run(study: Path, out: Path, workers: int = 2) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "studies.cli", "study", "run", str(study), "--out", str(out), "--workers", str(workers)],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )


def _wait_for(condition, proc: subprocess.Popen, what: str, limit: float = 120.0) -> None:
    deadline = time.monotonic() + limit
    while not condition():
        assert proc.poll() is None, f"the run ended before {what}: {proc.stderr.read().decode()[-2000:]}"
        assert time.monotonic() < deadline, f"no {what} after {limit} s"
        time.sleep(0.05)


def _lock_holder(out: Path) -> int | None:
    try:
        return json.loads((out / LOCK_FILE).read_text()).get("pid")
    except (OSError, ValueError):
        return None


@pytest.mark.slow
def test_a_second_concurrent_run_refuses_at_once_naming_the_first(tiny: tuple[Path, Path], tmp_path: Path) -> None:
    out = tmp_path / "out"
    first = _start_run(tiny[0], out, workers=1)
    try:
        _wait_for(lambda: _lock_holder(out) == first.pid, first, "lock")
        second = subprocess.run(
            [sys.executable, "-m", "studies.cli", "study", "run", str(tiny[0]), "--out", str(out), "--quiet"],
            cwd=ROOT,
            env={**os.environ, "PYTHONPATH": str(ROOT)},
            capture_output=True,
            text=True,
        )
        refused(second.returncode, second.stderr, EXIT_STORE, f"PID {first.pid} on host {socket.gethostname()}")
        assert first.poll() is None, "the first run goes on"
    finally:
        os.killpg(first.pid, signal.SIGKILL)
        first.wait()


# ----------------------------------------------------------------------- 3. no orphaned workers
def _children(pid: int) -> set[int]:
    """The processes whose parent is ``pid``."""
    found = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rpartition(")")[2].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            found.add(int(stat.parent.name))
    return found


def _running(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.slow
def test_kill_9_of_a_run_leaves_no_process_of_it(tiny: tuple[Path, Path], tmp_path: Path) -> None:
    """Its two workers and the resource tracker end with it (workers: Linux's parent-death signal, a watchdog)."""
    run = _start_run(tiny[0], tmp_path / "out", workers=2)
    family: set[int] = set()
    try:
        _wait_for(lambda: len(_workers(run.pid)) >= 2, run, "two workers")
        time.sleep(1.0)  # the workers' initializer (the parent-death signal) has run
        family = _children(run.pid)
        assert len(family) >= 2
        os.kill(run.pid, signal.SIGKILL)
        run.wait()
        deadline = time.monotonic() + 5.0
        while any(_running(p) for p in family) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not [p for p in family if _running(p)], "processes of the killed run still alive 5 s later"
    finally:
        for pid in (family | {run.pid}) - {os.getpid()}:
            if _running(pid):
                os.kill(pid, signal.SIGKILL)


@pytest.mark.slow
def test_ctrl_c_of_a_run_is_130_keeps_its_units_and_stops_its_workers(tiny: tuple[Path, Path], tmp_path: Path) -> None:
    """SIGINT to the run's main process alone (not its process group): the workers are terminated, not left to
    finish their units; what was stored stays whole; the next run resumes from it."""
    out = tmp_path / "out"
    run = _start_run(tiny[0], out, workers=2)
    try:
        _wait_for(lambda: len(_workers(run.pid)) >= 2, run, "two workers")
        family = set(_workers(run.pid))
        time.sleep(1.0)
        run.send_signal(signal.SIGINT)
        _, err = run.communicate(timeout=60)
    finally:
        if run.poll() is None:
            os.killpg(run.pid, signal.SIGKILL)
    text = err.decode()
    assert run.returncode == EXIT_INTERRUPTED and "Traceback" not in text and "interrupted" in text, text
    deadline = time.monotonic() + 5.0
    while any(_running(p) for p in family) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not [p for p in family if _running(p)]
    records = ResultStore(out).records()
    assert all(r.status != UnitStatus.DAMAGED for r in records) and not (out / LOCK_FILE).exists()


def _workers(pid: int) -> list[int]:
    """The spawned worker processes among the children of ``pid``."""
    out = []
    for child in _children(pid):
        try:
            cmdline = Path(f"/proc/{child}/cmdline").read_bytes()
        except OSError:
            continue
        if b"spawn_main" in cmdline:
            out.append(child)
    return out


# ----------------------------------------------------------------------- 4. a truncated trajectory is named
def _truncate_trajectory(directory: Path, keep: float = 0.35) -> None:
    path = directory / "trajectory.csv"
    frame = pd.read_csv(path)
    frame.iloc[: int(len(frame) * keep)].to_csv(path, index=False, float_format="%.17g")


def test_cosim_refuses_a_truncated_trajectory(gait_dir: Path, tmp_path: Path, capsys, monkeypatch) -> None:
    _no_work(monkeypatch)
    _truncate_trajectory(gait_dir)
    code, _, err = cli(["cosim", "--result", gait_dir, "--actuator", "ideal", "--out", tmp_path / "walk"], capsys)
    refused(code, err, EXIT_USAGE, str(gait_dir / "trajectory.csv"), "truncated")


@pytest.mark.slow
def test_a_damaged_unit_is_reported_then_computed_again(store: Path, tiny: tuple[Path, Path], capsys) -> None:
    """A unit whose trajectory was cut short: the report names it and shows its row as damaged (rc 0); the next run
    computes it again, moving the damaged folder aside (nothing deleted) and reusing the other units."""
    unit = _unit_dirs(store, "C1", 0.4)[0]
    _truncate_trajectory(unit)
    code, _, err = cli(["study", "report", store], capsys)
    assert code == 0 and "Traceback" not in err
    assert "damaged unit, reported as damaged" in err and str(unit / "trajectory.csv") in err
    table = pd.read_csv(store / "table.csv")
    assert table.set_index(["case", "speed"]).loc[("C1", 0.4), "status"] == UnitStatus.DAMAGED
    code, out, err = cli(["study", "run", tiny[0], "--out", store, "--quiet", "--workers", "1"], capsys)
    assert code == 0 and "damaged unit, computed again" in err
    assert f"1 computed, {N_UNITS - 1} from the store" in out
    aside = list(unit.parent.glob(f".damaged-{unit.name}-*"))
    assert len(aside) == 1 and (aside[0] / "unit.json").is_file()
    fresh = pd.read_csv(store / "table.csv").set_index(["case", "speed"])
    reference = pd.read_csv(tiny[1] / "table.csv").set_index(["case", "speed"])
    assert fresh.loc[("C1", 0.4), "status"] == reference.loc[("C1", 0.4), "status"]
    assert fresh.loc[("C1", 0.4), "objective_value"] == pytest.approx(reference.loc[("C1", 0.4), "objective_value"])


# ----------------------------------------------------------------------- 5. --out is checked before the work
@pytest.mark.parametrize("where", ["file", "file/sub", "proc"])
@pytest.mark.parametrize("command", ["optimize", "cosim", "study"])
def test_an_unwritable_out_is_refused_before_any_work(
    where: str, command: str, gait_dir: Path, tiny: tuple[Path, Path], tmp_path: Path, capsys, monkeypatch
) -> None:
    _no_work(monkeypatch)
    monkeypatch.setattr("studies.study.runner.run_study", lambda *a, **k: pytest.fail("the study ran"))
    (tmp_path / "file").write_text("x")
    out = Path("/proc/hydroid-out") if where == "proc" else tmp_path / where
    argv = {
        "optimize": ["optimize", "--gait", "2", "--speed", "0.5", "--quick", "--out", out],
        "cosim": ["cosim", "--result", gait_dir, "--actuator", "ideal", "--out", out],
        "study": ["study", "run", tiny[0], "--out", out, "--quiet"],
    }[command]
    code, _, err = cli(argv, capsys)
    refused(code, err, EXIT_USAGE, str(out))
    assert (tmp_path / "file").read_text() == "x"


def test_an_out_holding_other_files_is_refused(tiny: tuple[Path, Path], tmp_path: Path, capsys, monkeypatch) -> None:
    _no_work(monkeypatch)
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "report.md").write_text("my own report")
    for argv in (
        ["optimize", "--gait", "2", "--speed", "0.5", "--quick", "--out", mine],
        ["study", "run", tiny[0], "--out", mine, "--quiet"],
    ):
        code, _, err = cli(argv, capsys)
        refused(code, err, EXIT_USAGE, "holds files hydroid did not write", "report.md")
    assert (mine / "report.md").read_text() == "my own report"


# ----------------------------------------------------------------------- 6. result.json is validated
def _edit_result(directory: Path, edit) -> None:
    path = directory / "result.json"
    data = json.loads(path.read_text())
    path.write_text(json.dumps(edit(data)))


BAD_RESULTS = {
    "a list": (lambda d: [1, 2, 3], "expected a JSON object"),
    "no parameters": (lambda d: {k: v for k, v in d.items() if k != "parameters"}, "missing keys ['parameters']"),
    "speed 'fast'": (lambda d: {**d, "speed": "fast"}, "speed must be a positive speed"),
    "NaN speed": (lambda d: {**d, "speed": math.nan}, "non-finite number NaN"),
    "NaN parameter": (lambda d: {**d, "parameters": {**d["parameters"], "end_q1": math.nan}}, "NaN"),
    "null parameter": (lambda d: {**d, "parameters": {**d["parameters"], "end_q1": None}}, "parameters must be"),
    "gait 7": (lambda d: {**d, "gait": 7}, "gait must be one of 1, 2, 3"),
    "negative step_time": (lambda d: {**d, "step_time": -d["step_time"]}, "step_time must be a positive"),
    "other step_time": (lambda d: {**d, "step_time": 2 * d["step_time"]}, "not the step's"),
    "unknown status": (lambda d: {**d, "status": "great"}, "status must be one of"),
    "unknown key": (lambda d: {**d, "colour": "red"}, "unknown keys ['colour']"),
    "springs text": (lambda d: {**d, "springs": "none"}, "springs must be"),
}


@pytest.mark.parametrize("name", BAD_RESULTS)
def test_a_bad_result_file_is_named(name: str, gait_dir: Path, tmp_path: Path, capsys, monkeypatch) -> None:
    _no_work(monkeypatch)
    edit, needle = BAD_RESULTS[name]
    _edit_result(gait_dir, edit)
    code, _, err = cli(["cosim", "--result", gait_dir, "--actuator", "ideal", "--out", tmp_path / "walk"], capsys)
    refused(code, err, EXIT_USAGE, str(gait_dir), needle)
    argv = ["optimize", "--gait", "2", "--speed", "0.5", "--seed-from", gait_dir, "--out", tmp_path]
    code, _, err = cli(argv, capsys)
    refused(code, err, EXIT_USAGE, needle)


def test_the_trajectory_time_span_is_the_step_time(gait_dir: Path) -> None:
    result = GaitResult.load(gait_dir)
    t = result.trajectory["t"]
    assert t.iloc[0] == pytest.approx(0.0, abs=TIME_SPAN_TOLERANCE)
    assert t.iloc[-1] == pytest.approx(result.step_time, abs=TIME_SPAN_TOLERANCE)


JSON = st.recursive(
    st.none() | st.booleans() | st.integers(-10, 10) | st.floats(allow_nan=True) | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4), inner, max_size=3),
    max_leaves=6,
)


@pytest.mark.slow
@FUZZ
@given(data=st.data())
def test_fuzzed_result_files_end_in_a_named_error_or_a_walk(
    data: st.DataObject, gait_dir: Path, tmp_path: Path, capsys, monkeypatch
) -> None:
    """A result.json with one field replaced or dropped, cut short, or a trajectory cell replaced: ``cosim --result``
    refuses it with one line (2) or reaches the walk (here an interrupt: 130), never a traceback."""
    monkeypatch.setattr("cosim.run_cosim", lambda *a, **k: (_ for _ in ()).throw(KeyboardInterrupt))
    case = Path(tempfile.mkdtemp(dir=tmp_path)) / "gait"
    shutil.copytree(gait_dir, case)
    text = (case / "result.json").read_text()
    kind = data.draw(st.sampled_from(["replace", "drop", "cut", "cell"]))
    if kind in ("replace", "drop"):
        doc = json.loads(text)
        key = data.draw(st.sampled_from(sorted(doc)))
        if kind == "drop":
            del doc[key]
        else:
            doc[key] = data.draw(JSON)
        (case / "result.json").write_text(json.dumps(doc))
    elif kind == "cut":
        (case / "result.json").write_text(text[: data.draw(st.integers(0, len(text) - 1))])
    else:
        frame = pd.read_csv(case / "trajectory.csv")
        row, col = data.draw(st.integers(0, len(frame) - 1)), data.draw(st.sampled_from(list(frame.columns)))
        frame[col] = frame[col].astype(object)
        frame.loc[row, col] = data.draw(st.sampled_from(["", "nan", "inf", "x", "1e400"]))
        frame.to_csv(case / "trajectory.csv", index=False)
    code, _, err = cli(["cosim", "--result", case, "--actuator", "ideal", "--out", tmp_path / "walk"], capsys)
    assert code in (EXIT_USAGE, EXIT_INTERRUPTED) and "Traceback" not in err, err
    if code == EXIT_USAGE:
        refused(code, err, EXIT_USAGE)


# ----------------------------------------------------------------------- 7. a corrupted store file is named
def test_a_corrupted_unit_file_is_named_and_never_blocks(store: Path, capsys) -> None:
    unit = _unit_dirs(store, "A", 0.4)[0]
    text = (unit / "unit.json").read_text()
    (unit / "unit.json").write_text(text[: len(text) // 2])
    code, _, err = cli(["study", "report", store], capsys)
    assert code == 0 and str(unit / "unit.json") in err and "Traceback" not in err
    assert pd.read_csv(store / "table.csv").set_index(["case", "speed"]).loc[("A", 0.4), "status"] == "damaged"


def test_a_corrupted_manifest_is_named(store: Path, capsys) -> None:
    (store / "manifest.json").write_text('{"study": "tiny", "units": ["units/ti')
    code, _, err = cli(["study", "report", store], capsys)
    refused(code, err, EXIT_STORE, str(store / "manifest.json"))


@FUZZ
@given(data=st.data())
def test_fuzzed_store_files_read_as_damaged_never_raise(data: st.DataObject, store: Path) -> None:
    """unit.json, result.json, trajectory.csv or summary.json replaced by fuzz: the store reads a record, damaged
    (its reason naming the file) unless the file still is what a run writes."""
    unit = _unit_dirs(store, "A", 0.5)[0]
    name = data.draw(st.sampled_from(["unit.json", "result.json", "trajectory.csv"]))
    original = (unit / name).read_bytes()
    mode = data.draw(st.sampled_from(["cut", "bytes", "json"]))
    if mode == "cut":
        damaged = original[: data.draw(st.integers(0, len(original) - 1))]
    elif mode == "bytes":
        damaged = data.draw(st.binary(max_size=40))
    else:
        damaged = json.dumps(data.draw(JSON)).encode()
    try:
        (unit / name).write_bytes(damaged)
        record = ResultStore.read_unit(unit)
        assert record is not None
        if record.status == UnitStatus.DAMAGED:
            assert str(unit) in record.reason and len(record.reason.splitlines()) == 1
        else:
            assert record.result() is not None or name == "unit.json"
    finally:
        (unit / name).write_bytes(original)


# ----------------------------------------------------------------------- 8. an FMU without binaries for this platform
def test_an_fmu_without_binaries_for_this_platform_is_named(gait_dir: Path, tmp_path: Path, capsys) -> None:
    from cosim.actuators import ActuatorSpec

    source = ActuatorSpec("ieha").resolve()
    if source is None or not source.is_file():
        pytest.skip("the FMUs are not built (./dev lint builds them)")
    fmu = tmp_path / "NoBinaries.fmu"
    with zipfile.ZipFile(source) as src, zipfile.ZipFile(fmu, "w") as dst:
        for item in src.infolist():
            if not item.filename.startswith("binaries/"):
                dst.writestr(item, src.read(item))
    argv = ["cosim", "--result", gait_dir, "--actuator", fmu, "--steps", "1", "--out", tmp_path / "walk", "--quiet"]
    code, _, err = cli(argv, capsys)
    refused(code, err, EXIT_USAGE, "NoBinaries.fmu", "binaries")  # checked before any output (cosim.fmu_check)
    assert not (tmp_path / "walk").exists()


# ----------------------------------------------------------------------- 9. interrupts and a full disk
def test_ctrl_c_is_interrupted_130(tmp_path: Path, capsys, monkeypatch) -> None:
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("studies.gait.optimize.optimize_gait", interrupted)
    code, _, err = cli(["optimize", "--gait", "2", "--speed", "0.5", "--quick", "--out", tmp_path / "o"], capsys)
    refused(code, err, EXIT_INTERRUPTED, "interrupted")


def test_an_exception_made_of_a_ctrl_c_is_interrupted_130(gait_dir: Path, tmp_path: Path, capsys, monkeypatch) -> None:
    """Exudyn turns the KeyboardInterrupt raised in its Python callback into a SystemError: still an interrupt, not
    the status of a walk that stopped (1)."""

    def exudyn_like(*args, **kwargs):
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1.0)  # the signal is handled here
        except KeyboardInterrupt:
            raise SystemError("<built-in method SolveDynamic> returned a result with an exception set") from None

    monkeypatch.setattr("cosim.run_cosim", exudyn_like)
    code, _, err = cli(["cosim", "--result", gait_dir, "--actuator", "ideal", "--out", tmp_path / "walk"], capsys)
    refused(code, err, EXIT_INTERRUPTED, "interrupted")


def test_a_full_disk_is_one_line_naming_the_file(store: Path, capsys) -> None:
    (store / "table.csv.tmp").symlink_to("/dev/full")  # the report's first write goes there: ENOSPC
    code, _, err = cli(["study", "report", store], capsys)
    refused(code, err, EXIT_OS, str(store / "table.csv"), os.strerror(errno.ENOSPC))
    assert (store / "manifest.json").is_file() and len(ResultStore(store).records()) == N_UNITS


def _popen(argv: list[str]) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "studies.cli", *argv],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


@pytest.mark.slow
def test_ctrl_c_during_optimize_keeps_the_finished_starts(tmp_path: Path) -> None:
    out = tmp_path / "o"
    proc = _popen(["optimize", "--gait", "2", "--speed", "0.5", "--grid", "21", "--starts", "40", "--out", str(out)])
    first = proc.stderr.readline()  # "[1/N] default guess: ..." once the first start is solved
    assert first.startswith("[1/"), first
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == EXIT_INTERRUPTED and "Traceback" not in err and "interrupted" in err, err
    saved = GaitResult.load(out)
    assert saved.search["local_solves"] >= 1 and "interrupted" in saved.search["stop_reason"]
    assert saved.status == "cut_short" and saved.is_gait


@pytest.mark.slow
def test_ctrl_c_during_cosim_is_130_not_a_stopped_walk(gait_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "walk"
    proc = _popen(["cosim", "--result", str(gait_dir), "--actuator", "ideal", "--steps", "400", "--out", str(out)])
    time.sleep(12.0)  # imports, the reference gait, then the walk of 400 steps (minutes) is under way
    assert proc.poll() is None, proc.communicate()[1]
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    refused(proc.returncode, err, EXIT_INTERRUPTED, "interrupted")
    assert not (out / "summary.json").exists()


# ----------------------------------------------------------------------- 10. minor
def test_grid_has_an_upper_bound(tmp_path: Path, capsys) -> None:
    code, _, err = cli(["optimize", "--gait", "2", "--speed", "0.5", "--grid", "100000", "--out", tmp_path], capsys)
    refused(code, err, EXIT_USAGE, "--grid must be ≤ 401")


def test_speeds_equal_within_1e_9_are_duplicates(tmp_path: Path, capsys) -> None:
    study = _write(tmp_path, TINY.replace("values = [0.4, 0.5]", "values = [0.4, 0.40000000001, 0.5]"))
    code, _, err = cli(["study", "run", study, "--out", tmp_path / "o"], capsys)
    refused(code, err, EXIT_USAGE, f"{study}:", "speeds repeat")


def test_the_knee_angle_error_is_in_degrees(tmp_path: Path, capsys) -> None:
    argv = ["optimize", "--gait", "2", "--speed", "0.5", "--case", "C2", "--knee-angle", "100", "--out", tmp_path]
    code, _, err = cli(argv, capsys)
    refused(code, err, EXIT_USAGE, "[0, 90) degrees", "got 100")
    assert "rad" not in err


def test_temporary_folders_stay_in_pytest_tmp(tmp_path_factory: pytest.TempPathFactory) -> None:
    base = tmp_path_factory.getbasetemp().resolve()
    assert base in Path(tempfile.gettempdir()).resolve().parents and os.environ["TMPDIR"] == tempfile.gettempdir()


# ----------------------------------------------------------------------- fuzzed study files
STUDY_LINES = TINY.splitlines()


@FUZZ
@given(data=st.data())
def test_fuzzed_study_files_end_in_a_named_error_or_a_run(
    data: st.DataObject, tmp_path: Path, capsys, monkeypatch
) -> None:
    """The tiny study with a line dropped, duplicated or given another value: ``study run`` refuses it with one line
    naming the file (2) or starts the run (here an interrupt: 130), never a traceback."""
    monkeypatch.setattr("studies.study.runner.run_study", lambda *a, **k: (_ for _ in ()).throw(KeyboardInterrupt))
    lines = list(STUDY_LINES)
    i = data.draw(st.integers(0, len(lines) - 1))
    kind = data.draw(st.sampled_from(["drop", "twice", "value", "garbage"]))
    if kind == "drop":
        del lines[i]
    elif kind == "twice":
        lines.insert(i, lines[i])
    elif kind == "value" and "=" in lines[i]:
        key = lines[i].split("=")[0]
        value = data.draw(st.sampled_from(['"x"', "-1", "0", "1e9", "nan", "[]", "{}", "true", "[0.4, 0.4]", '"A"']))
        lines[i] = f"{key}= {value}"
    else:
        lines[i] = data.draw(st.text(max_size=12))
    folder = Path(tempfile.mkdtemp(dir=tmp_path))
    study = _write(folder, "\n".join(lines) + "\n")
    code, _, err = cli(["study", "run", study, "--out", folder / "out", "--quiet"], capsys)
    assert code in (EXIT_USAGE, EXIT_INTERRUPTED) and "Traceback" not in err, err
    if code == EXIT_USAGE:
        refused(code, err, EXIT_USAGE, str(study))
