"""Swapping an actuator FMU (issue #28): one registry resolves names and paths in the CLI, a study's ``[cosim]
actuator`` and its per-joint tables; per-joint parameters and mode mapping from a study file, checked against the FMU
before anything runs; an FMU exported by a third-party tool (pythonfmu) checked and walked through a study file."""

from __future__ import annotations

import shutil
from pathlib import Path

import pandas as pd
import pytest

from cosim import ActuatorSpec
from cosim.actuators import ACTUATORS, FMU_BUILD, ActuatorError, make_actuators, resolve_actuator
from studies.cli import main
from studies.study.spec import load_study
from tests.cosim_helpers import needs_fmus
from tests.fmu_builders import edited_copy, pythonfmu_build, real_mode

pytestmark = needs_fmus

STUDY = """\
[study]
name = "swap"
gait = 2
objective = "torque"
reference = "A"
starts = 1

[speeds]
values = [0.5]

[optimizer]
n_grid = 21
hops = 0

[cases.A]
case = "A"

"""


def test_names_resolve_to_files_and_anything_else_is_a_path(tmp_path: Path) -> None:
    assert resolve_actuator("ideal") is None
    for name, named in ACTUATORS.items():
        if named.fmu is not None:
            assert resolve_actuator(name) == FMU_BUILD / named.fmu
    drive = tmp_path / "drives" / "Drive.fmu"
    drive.parent.mkdir()
    shutil.copy(FMU_BUILD / "ElectricDrive.fmu", drive)
    assert resolve_actuator("drives/Drive.fmu", base=tmp_path) == drive
    with pytest.raises(ActuatorError, match=r"must be one of ideal, ieha, electric or a path to an \.fmu file"):
        resolve_actuator("iehaa")
    with pytest.raises(ActuatorError, match="no FMU at"):
        resolve_actuator("drives/Missing.fmu", base=tmp_path)


def test_a_study_takes_fmu_paths_per_joint_parameters_and_modes(tmp_path: Path) -> None:
    drive = tmp_path / "drives" / "Drive.fmu"
    drive.parent.mkdir()
    shutil.copy(FMU_BUILD / "ElectricDrive.fmu", drive)
    text = STUDY + (
        '[cosim]\nactuator = "drives/Drive.fmu"\nsteps = 1\n\n'
        '[cosim.joints.knee]\nfmu = "ieha"\nparameters = { tau_direction = 0.1 }\nstorage_mode = 1\nheld_mode = 0\n\n'
        "[cosim.joints.hip]\nparameters = { i_max = 20.0 }\nheld_mode = 2\n"
    )
    (tmp_path / "study.toml").write_text(text)
    cosim = load_study(tmp_path / "study.toml").cosim
    assert cosim is not None
    assert cosim.actuator == str(drive.resolve())  # relative to the study file
    assert dict(cosim.joints) == {"knee": "ieha"}
    assert cosim.parameters == (("hip", (("i_max", 20.0),)), ("knee", (("tau_direction", 0.1),)))
    assert cosim.label.startswith("Drive.fmu, knee: ieha, hip i_max = 20")
    spec = cosim.actuator_spec()
    assert spec.joint_modes == {"hip": {"held": 2}, "knee": {"storage": 1, "held": 0}}
    acts, modes, _ = make_actuators(spec)
    try:
        by_joint = dict(zip((a.joint for a in acts), modes, strict=True))
        assert by_joint["left_hip"] == {"normal": 0, "storage": 1, "held": 2}
        assert by_joint["right_knee"] == {"normal": 0, "storage": 1, "held": 0}
        assert by_joint["left_ankle"] == {"normal": 0, "storage": 1, "held": 1}  # ElectricDrive's defaults
    finally:
        for act in acts:
            act.close()


@pytest.mark.parametrize(
    ("cosim", "problem"),
    [
        ('[cosim]\nactuator = "electric"\n[cosim.joints.knee]\nparameters = { P_nope = 1.0 }\n', "no parameter P_nope"),
        ('[cosim]\nactuator = "ieha"\nparameters = { knee = { P_limit = -3.0 } }\n', "P_limit = -3.0 (declared range"),
        ('[cosim]\nactuator = "electric"\nsizing = "gait"\n', "'gait' sizes IEHA joints only"),
        ('[cosim]\nactuator = "ideal"\nparameters = { knee = { i_max = 1.0 } }\n', "the ideal actuator has no param"),
        ('[cosim]\nactuator = "Missing.fmu"\n', "no FMU at"),
        ('[cosim]\nactuator = "RealMode.fmu"\n', "mode: type Real, must be Integer"),
        ('[cosim]\nactuator = "ideal"\n[cosim.joints.knee]\nwhat = 1\n', "unknown key"),
    ],
)
def test_a_bad_actuator_in_a_study_is_a_named_error_at_its_line(tmp_path: Path, cosim: str, problem: str) -> None:
    edited_copy(tmp_path / "RealMode.fmu", real_mode)
    path = tmp_path / "study.toml"
    path.write_text(STUDY + cosim)
    with pytest.raises(ValueError, match=r"study\.toml:[0-9]+: cosim") as exc:
        load_study(path)
    assert problem in str(exc.value)


@pytest.fixture(scope="module")
def geared_dc(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """GearedDC (studies/examples/swap/geared_dc.py) exported by pythonfmu, with FMU-state support."""
    return pythonfmu_build(tmp_path_factory.mktemp("pythonfmu"))


EXAMPLE = Path(__file__).resolve().parents[1] / "studies" / "examples" / "swap" / "geared_dc.toml"


@pytest.mark.slow
def test_the_example_swap_study_checks_and_walks_a_pythonfmu_fmu(
    geared_dc: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    assert main(["fmus", "check", str(geared_dc)]) == 0
    assert "FAIL" not in capsys.readouterr().out
    (tmp_path / "build").mkdir()
    shutil.copy(geared_dc, tmp_path / "build" / "GearedDC.fmu")
    study = tmp_path / EXAMPLE.name
    shutil.copy(EXAMPLE, study)  # the example as it is, next to its FMU
    spec = load_study(study)
    assert spec.cosim is not None and spec.cosim.actuator == str((tmp_path / "build" / "GearedDC.fmu").resolve())
    out = tmp_path / "out"
    assert main(["study", "run", str(study), "--out", str(out), "--workers", "2", "--quiet"]) == 0
    table = pd.read_csv(out / "table.csv")
    assert len(table) == 2 and (table["cosim_status"] == "completed").all(), table["cosim_reason"].tolist()
    assert (table["cosim_steps"] == 2).all()
    assert (table["cosim_balance_residual"] < 1e-2).all()  # the whole robot's balance (issue #7)
    report = (out / "report.md").read_text()
    assert "GearedDC.fmu" in report
    for case in ("A", "C1"):  # one animation per case at the figures' speed, embedded in the report
        assert (out / "figures" / f"walk_{case}_v0.5.gif").is_file() and f"(figures/walk_{case}_v0.5.gif)" in report


def test_a_downgraded_coupling_warns_and_is_in_the_summary(tmp_path: Path) -> None:
    from cosim import CoSimSettings, run_cosim
    from cosim.master import CouplingWarning
    from cosim.output import FMU_LOG, save
    from tests.cosim_helpers import gait2_reference

    path = pythonfmu_build(tmp_path / "nostate", state=False)
    settings = CoSimSettings(n_steps=1, actuator=ActuatorSpec("ideal", joints={"knee": str(path)}))
    with pytest.warns(CouplingWarning, match="coupling downgraded to delayed: GearedDC.fmu \\(knee\\)"):
        walk = run_cosim(gait2_reference(), settings)
    assert walk.coupling == "delayed" and walk.notes
    summary = save(walk, tmp_path / "walk", plots=False)
    assert summary["coupling"] == "delayed" and "canGetAndSetFMUstate" in summary["coupling_notes"][0]
    assert summary["fmu_warnings"] == walk.fmu_warnings
    assert (summary["fmu_log"] == FMU_LOG) == (tmp_path / "walk" / FMU_LOG).is_file()
    frame = pd.read_csv(tmp_path / "walk" / "timeseries.csv")
    assert set(frame["right_knee.limited"].unique()) <= {0, 1}  # the FMU's Integer output, in the time series


def test_the_report_names_a_downgraded_coupling_and_the_fmu_warnings() -> None:
    from types import SimpleNamespace

    from studies.study.cosim_section import _coupling_lines

    note = "coupling downgraded to delayed: GearedDC.fmu (knee) cannot get and set its FMU state"
    walks = [
        SimpleNamespace(
            key=SimpleNamespace(case=case, speed=0.5),
            cosim_summary=lambda n=n: {"coupling_notes": [note], "fmu_warnings": n},
        )
        for case, n in (("A", 0), ("C1", 3))
    ]
    lines = _coupling_lines(walks)  # type: ignore[arg-type]
    assert f"- {note} (A at 0.5 m/s, C1 at 0.5 m/s)" in lines
    assert lines[-1] == "FMU warnings (each walk's `fmu_log.csv` lists them): C1 at 0.5 m/s (3)."


def test_the_sea_example_swaps_in_the_third_fmu_by_its_path() -> None:
    spec = load_study(EXAMPLE.parents[1] / "sea.toml")
    assert spec.cosim is not None and spec.cosim.actuator == str((FMU_BUILD / "SEA.fmu").resolve())
    assert spec.cosim.parameters == (("knee", (("k_s", 1500.0),)),)
    assert spec.cosim.label == "SEA.fmu, knee k_s = 1500, knee held mode 1"


@pytest.mark.slow
def test_the_sea_walks_the_gait_with_balances_that_close() -> None:
    from cosim import CoSimSettings, run_cosim
    from cosim.output import summarise
    from tests.cosim_helpers import gait2_reference

    walk = run_cosim(gait2_reference(), CoSimSettings(n_steps=2, actuator=ActuatorSpec(str(FMU_BUILD / "SEA.fmu"))))
    assert walk.status == "completed" and walk.coupling == "lookahead" and not walk.notes
    _, joints, robot = summarise(walk)
    assert (joints["residual_rel"] < 1e-9).all()  # every joint × mode balance of the SEA closes to rounding
    assert robot["residual_rel"] < 1e-2  # the whole robot (issue #7)
    assert {"E_loss_joule", "E_loss_gear"} <= set(joints.columns)  # its losses join the breakdown


def test_a_study_with_a_failing_fmu_stops_before_any_output(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    edited_copy(tmp_path / "RealMode.fmu", real_mode)
    study = tmp_path / "study.toml"
    study.write_text(STUDY + '[cosim]\nactuator = "RealMode.fmu"\n')
    out = tmp_path / "out"
    assert main(["study", "run", str(study), "--out", str(out), "--quiet"]) == 2
    assert not out.exists()
    assert "mode: type Real, must be Integer or Enumeration" in capsys.readouterr().err
