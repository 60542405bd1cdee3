"""``hydroid cosim``: the files and JSON it writes, a stop explained, one-line errors.

The gaits come from the optimiser at test time (a few seconds each), never from pinned numbers.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from cosim.actuators import PHYSICAL_JOINTS
from cosim.diagnosis import IDEAL_WALK
from cosim.energy import ROBOT_BALANCE_TOLERANCE
from tests.cosim_helpers import gait2_optimum, needs_fmus


@pytest.fixture(scope="module")
def gait2_result():
    """The gait-2 optimum at 0.5 m/s, case A, criterion C_Γ (a GaitResult)."""
    return gait2_optimum()


def test_cli_cosim_writes_the_balance_and_prints_json(gait2_result, tmp_path: Path, capsys) -> None:
    import json

    from studies.cli import main

    gait_dir = gait2_result.save(tmp_path / "gait")
    out = tmp_path / "cosim"
    code = main(
        ["cosim", "--result", str(gait_dir), "--actuator", "ideal", "--steps", "2", "--out", str(out), "--json"]
    )
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    keys = [
        "status",
        "steps_completed",
        "distance_m",
        "tracking_error_max_rad",
        "E_el_J",
        "E_mech_J",
        "E_stored_delta_J",
        "E_loss_J",
        "energy_per_metre_J_per_m",
        "cost_of_transport",
        "balance_residual",
        "joints",
        "steps",
        "last_step_energy_per_metre_J_per_m",
    ]
    assert set(keys) <= set(summary)
    assert summary["status"] == "completed" and summary["steps_completed"] == 2
    assert summary["balance_residual"] < ROBOT_BALANCE_TOLERANCE
    assert len(summary["joints"]) == 6
    assert len(summary["steps"]) == 2 and all(step["complete"] for step in summary["steps"])
    for name in ("timeseries", "energy_joints", "energy_robot", "energy_steps"):
        assert (out / f"{name}.csv").is_file() and (out / f"{name}.parquet").is_file()
    assert (out / "energy_balance.png").stat().st_size > 0 and (out / "torque_tracking.png").stat().st_size > 0
    table = pd.read_parquet(out / "energy_joints.parquet")
    assert set(table.joint) == set(PHYSICAL_JOINTS)


@needs_fmus
def test_cli_cosim_explains_a_stop(gait2_result, tmp_path: Path, capsys) -> None:
    """A stopped walk exits 1 and prints its reason, its largest actuator torque error and, with --compare-ideal, the
    same walk's status with the ideal actuator at every joint (cosim.diagnosis); summary.json has both."""
    import json

    from studies.cli import main

    gait_dir = gait2_result.save(tmp_path / "gait")
    out = tmp_path / "cosim"
    # Table 3.2's IEHAs at every joint stop in the first swing (the swing ankle's demand is below its seal friction;
    # sized from the gait, this one step completes).
    args = ["cosim", "--result", str(gait_dir), "--actuator", "ieha", "--sizing", "table", "--steps", "1"]
    args += ["--out", str(out)]
    assert main([*args, "--quiet", "--compare-ideal"]) == 1
    err = capsys.readouterr().err.splitlines()
    assert err[1].startswith("  largest actuator torque error in the 20 ms before the stop: ") and "(ieha)" in err[1]
    assert err[2] == "  with the ideal actuator at every joint: completed", err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["torque_shortfall"]["actuator"] == "ieha" and summary[IDEAL_WALK]["steps_completed"] == 1


def test_cli_cosim_bad_arguments_are_one_line_errors(tmp_path: Path, capsys) -> None:
    from studies.cli import main

    code = main(["cosim", "--result", str(tmp_path / "missing"), "--out", str(tmp_path / "o")])
    assert code == 2
    err = capsys.readouterr().err
    assert "no result.json" in err and len(err.strip().splitlines()) == 1


@needs_fmus
def test_cli_cosim_counts_the_fmu_warnings_on_the_console(gait2_result, tmp_path: Path, capsys) -> None:
    """The FMUs' warnings (here the ankle drives' current limit, cut to 0.5 A) are counted in the printed summary, and
    their messages are in fmu_log.csv."""
    import json

    from studies.cli import main

    gait_dir = gait2_result.save(tmp_path / "gait")
    out = tmp_path / "cosim"
    args = ["cosim", "--result", str(gait_dir), "--actuator", "electric", "--param", "ankle.i_max=0.5", "--steps", "1"]
    assert main([*args, "--out", str(out), "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["fmu_warnings"] > 0 and (out / "fmu_log.csv").is_file()
    assert f"  {summary['fmu_warnings']} FMU warning(s), listed in fmu_log.csv" in capsys.readouterr().out


def test_storage_asked_of_a_gait_without_a_locked_knee_is_a_named_error(gait2_result, tmp_path: Path) -> None:
    """``--storage`` on a case whose stance knee is never locked (here A) is refused before any optimisation or output,
    not walked without storage; the default (storage for a C_s optimum with a locked knee) stays silent."""
    from studies.cli import main
    from studies.cosim_command import reference_gait

    out = tmp_path / "walk"
    assert main(["cosim", "--gait", "2", "--speed", "0.5", "--storage", "--out", str(out), "--quiet"]) == 2
    assert not out.exists()
    with pytest.raises(ValueError, match="case A has no locked stance knee"):
        reference_gait(gait2_optimum(), storage=True)
    assert not reference_gait(gait2_optimum()).storage


def test_gait_sizing_asked_of_a_walk_without_an_ieha_is_a_named_error(tmp_path: Path) -> None:
    """Only IEHA joints are sized from the gait: ``--sizing gait`` with the electric drive everywhere is refused before
    any work (its summary would claim a sizing nothing had)."""
    from studies.cli import main

    out = tmp_path / "walk"
    args = ["cosim", "--gait", "2", "--speed", "0.5", "--actuator", "electric", "--sizing", "gait", "--out", str(out)]
    assert main([*args, "--quiet"]) == 2
    assert not out.exists()


def test_the_options_of_an_optimisation_given_with_a_saved_result_are_a_named_error(
    gait2_result, tmp_path: Path, capsys
) -> None:
    """``--result`` walks the saved optimum at its own case, speed and criterion: ``--speed 0.8`` with it is refused
    (before, the walk ran at the optimum's 0.5 m/s), naming every such option given."""
    from studies.cli import main

    saved = tmp_path / "gait"
    gait2_result.save(saved)
    out = tmp_path / "walk"
    args = ["cosim", "--result", str(saved), "--speed", "0.8", "--objective", "energy", "--out", str(out), "--quiet"]
    assert main(args) == 2
    assert not out.exists()
    assert "--speed, --objective: only with --gait" in capsys.readouterr().err


@needs_fmus
@pytest.mark.slow
def test_cli_rocking_landing_walks_through_an_off_flat_touchdown(gait2_result, tmp_path: Path) -> None:
    """``--rocking-landing``: the all-IEHA walk of this optimum (sized from the gait) touches down toe first on its
    second step; without the flag that is a fall, with it the foot rocks flat and the 2 steps complete, the summary
    counting the one off-flat touchdown."""
    import json

    from studies.cli import main

    gait_dir = gait2_result.save(tmp_path / "gait")
    args = ["cosim", "--result", str(gait_dir), "--actuator", "ieha", "--steps", "2", "--quiet"]
    assert main([*args, "--out", str(tmp_path / "plain")]) == 1
    plain = json.loads((tmp_path / "plain" / "summary.json").read_text())
    assert plain["status"] == "fall" and "not flat" in plain["reason"] and plain["off_flat_touchdowns"] == 0
    assert main([*args, "--rocking-landing", "--out", str(tmp_path / "rocking")]) == 0
    rocking = json.loads((tmp_path / "rocking" / "summary.json").read_text())
    assert rocking["status"] == "completed" and rocking["off_flat_touchdowns"] == 1
