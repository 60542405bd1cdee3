"""The command line: the main job on the embedded defaults, the model summary, one-line errors."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from studies.cli import main


def test_main_job_runs_the_embedded_main_study(monkeypatch: pytest.MonkeyPatch) -> None:
    """``hydroid`` alone runs studies/examples/main.toml (issue #8's main job: gait 2, A against the knee
    locked with storage, 3 speeds, walked with the IEHA) into results/main; its wall time is in the README."""
    import studies.cli as cli
    from studies.study.spec import load_study

    seen = []
    monkeypatch.setattr(cli, "_study", lambda args: seen.append(args) or 0)
    assert main([]) == 0
    (args,) = seen
    assert args.study_command == "run" and args.file == cli.MAIN_STUDY and args.out == cli.MAIN_OUT
    typed = cli._build_parser().parse_args(["study", "run", str(cli.MAIN_STUDY)])
    assert set(vars(typed)) <= set(vars(args))  # every option of `study run` has a value (its default)
    spec = load_study(cli.MAIN_STUDY)
    assert spec.name == "main"
    assert {c.gait for c in spec.cases.values()} == {2} and len(spec.speeds) == 3
    assert spec.cosim is not None and spec.cosim.actuator == "ieha"
    assert any(c.stores_energy for c in spec.cases.values()) and spec.cases[spec.reference].case == "A"


def test_summary_prints_the_model_summary(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["summary"]) == 0
    out = capsys.readouterr().out
    assert "total mass 45.052 kg" in out
    r1y = float(re.search(r"R1 = \(([-\d.]+), ([-\d.]+)\) N", out).group(2))
    assert r1y == pytest.approx(45.052 * 9.81, abs=1e-3)  # at rest the ground carries the weight
    assert len(re.findall(r"Γ\d ", out)) == 6


def test_unknown_command_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["fly"])
    assert exc.value.code == 2
    assert "invalid choice" in capsys.readouterr().err


@pytest.mark.parametrize(
    "args,needle",
    [
        (["optimize", "--gait", "2", "--speed", "-1", "--out", "x"], "--speed must be positive"),
        (["optimize", "--gait", "2", "--speed", "0.5", "--out", "x", "--case", "Z"], "argument --case: invalid choice"),
        (["optimize", "--gait", "4", "--speed", "0.5", "--out", "x"], "argument --gait: invalid choice"),
        (["optimize", "--gait", "2", "--speed", "0.5", "--out", "x", "--joint", "knee"], "does not apply"),
        (["optimize", "--gait", "2", "--speed", "0.5", "--out", "x", "--case", "B1"], "needs joint"),
        (
            [
                "optimize",
                "--gait",
                "2",
                "--speed",
                "0.5",
                "--out",
                "x",
                "--case",
                "B1",
                "--joint",
                "hip",
                "--k",
                "900",
                "--k-max",
                "100",
            ],
            "bounds contradict",
        ),
        (["optimize", "--gait", "2", "--speed", "0.5", "--out", "x", "--starts", "0"], "starts must be"),
        (["optimize", "--gait", "2", "--speed", "0.5", "--out", "x", "--hops", "-1"], "--hops must be ≥ 0"),
        (["optimize", "--gait", "2", "--speed", "0.5", "--out", "x", "--time-limit", "0"], "--time-limit must be"),
        (["optimize", "--gait", "2", "--speed", "0.5", "--out", "x", "--seed-from", "nowhere"], "no result.json"),
    ],
)
def test_bad_optimize_arguments_get_one_line_errors(
    args: list[str], needle: str, capsys: pytest.CaptureFixture[str]
) -> None:
    try:
        code = main(args)
    except SystemExit as exc:
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1


def test_optimize_writes_a_result_and_prints_json(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    import json

    out = tmp_path / "run"
    code = main(["optimize", "--gait", "2", "--speed", "0.5", "--out", str(out), "--quick", "--json"])
    data = json.loads(capsys.readouterr().out)
    assert code == 0 and data["status"] == "optimal"
    assert data["search"]["local_solves"] == 1 and data["search"]["best_found_by"] == "default guess"
    for key in (
        "gait",
        "case",
        "speed",
        "objective",
        "criteria",
        "step_length",
        "step_time",
        "converged",
        "max_violation",
        "knee_lock_angle",
        "springs",
        "wall_time_s",
    ):
        assert key in data
    assert set(data["criteria"]) >= {"torque", "energy", "hydraulic", "storage", "cost_of_transport"}
    assert (out / "result.json").is_file() and (out / "trajectory.csv").is_file()


def test_infeasible_request_exits_non_zero_with_the_reason(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["optimize", "--gait", "2", "--speed", "6", "--out", str(tmp_path), "--starts", "1", "--grid", "21"])
    captured = capsys.readouterr()
    assert code == 1
    assert "infeasible" in captured.err or "not_converged" in captured.err


def test_a_search_cut_short_by_its_time_limit_saves_its_best_gait(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cut"
    code = main(
        ["optimize", "--gait", "2", "--speed", "0.5", "--grid", "21", "--out", str(out), "--time-limit", "0.001"]
    )
    captured = capsys.readouterr()
    assert code == 0 and "cut short" in captured.err and ": cut_short" in captured.out
    from studies.gait.result import GaitResult

    saved = GaitResult.load(out)
    assert saved.status == "cut_short" and saved.is_gait and saved.search["cut_short"]


def test_optimize_refuses_an_output_path_it_cannot_write_before_any_work(tmp_path, capsys) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code = main(["optimize", "--gait", "2", "--speed", "0.5", "--out", str(blocker / "sub"), "--quick"])
    assert code == 2 and "is a file, not a directory" in capsys.readouterr().err


def test_an_interrupt_dropped_by_a_gc_callback_stops_the_walk_at_its_next_progress_point() -> None:
    """A KeyboardInterrupt raised inside a garbage-collection callback is printed and dropped by Python; the recorded
    SIGINT still stops the walk at its progress callback (studies.interrupts), and the next command starts clean."""
    from studies import interrupts
    from studies.cosim_command import _Bar

    bar = _Bar(1.0, 1, shown=False)
    bar(0.1, 0)  # no interrupt: nothing happens
    interrupts.record(2)
    with pytest.raises(KeyboardInterrupt):
        bar(0.2, 0)
    assert main(["summary"]) == 0 and interrupts.RECEIVED == []


def test_an_interrupt_dropped_inside_a_finaliser_prints_no_traceback(monkeypatch: pytest.MonkeyPatch) -> None:
    """While a command runs, the interrupt Python drops inside a finaliser (JAX's gc callback) is not handed to the
    unraisable hook (which prints a traceback): it is recorded, and the next progress point raises it. Any other
    dropped exception still is."""
    import gc
    import sys

    from studies import cli as cli_module
    from studies import interrupts

    class Finalised:
        def __init__(self, exc: type[BaseException]) -> None:
            self.exc = exc

        def __del__(self) -> None:
            raise self.exc

    printed: list[type[BaseException] | None] = []
    monkeypatch.setattr(sys, "unraisablehook", lambda info: printed.append(info.exc_type))
    with cli_module._watching_interrupts() as seen:
        interrupts.record(2)
        Finalised(KeyboardInterrupt)
        gc.collect()
        assert seen == [2] and printed == []
        Finalised(RuntimeError)
        gc.collect()
        assert printed == [RuntimeError]
    interrupts.reset()


def test_quick_with_a_search_budget_is_a_named_error(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """``--quick`` is one local solve: given with ``--starts`` or ``--hops`` it would silently drop them."""
    for budget in (["--starts", "5"], ["--hops", "3"]):
        out = tmp_path / "opt"
        assert main(["optimize", "--gait", "2", "--speed", "0.5", "--quick", *budget, "--out", str(out)]) == 2
        assert "--quick is one local solve" in capsys.readouterr().err and not out.exists()
