"""``hydroid fmus check`` (cosim.fmu_check): the shipped FMUs conform; an FMU with a Real ``mode``, one without the
common interface (Reference-FMUs' BouncingBall), one without binaries fail with named reasons, one without FMU-state
support warns; every FMI status is checked (a doStep returning fmi2Error is a named error), and the walk's static
checks refuse a non-conforming FMU before any output exists."""

from __future__ import annotations

from pathlib import Path

import pytest

from cosim import ActuatorSpec, CoSimSettings, run_cosim
from cosim.actuators import FMU_BUILD, FMUActuator, FMUStatusError, make_actuators
from cosim.fmu_check import FMUCheckError, Verdict, check, check_actuator_spec, failures, static_findings
from multibody.errors import FMUError
from studies.cli import main
from tests.cosim_helpers import needs_fmus
from tests.fmu_builders import bouncing_ball, edited_copy, failing_electric, no_state, pythonfmu_build, real_mode

pytestmark = needs_fmus


def _verdicts(path: Path) -> dict[str, Verdict]:
    return {f.item: f.verdict for f in check(path)}


@pytest.mark.parametrize("name", ["electric", "ieha", str(FMU_BUILD / "SEA.fmu")], ids=["electric", "ieha", "sea"])
def test_the_shipped_fmus_pass_every_check(name: str, capsys: pytest.CaptureFixture) -> None:
    assert main(["fmus", "check", name]) == 0
    out = capsys.readouterr().out
    assert "FAIL" not in out and "WARN" not in out
    for item in ("mode", "FMU state", "torque step", "torque sine", "mode switching", "energy balance", "no NaN"):
        assert f"PASS  {item}:" in out


def test_a_real_mode_fails_by_name_and_never_reaches_the_fmu(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    path = edited_copy(tmp_path / "RealMode.fmu", real_mode)
    assert main(["fmus", "check", str(path)]) == 1
    out = capsys.readouterr().out
    assert "FAIL  mode: type Real, must be Integer or Enumeration" in out
    assert "torque step" not in out  # the driven run is not started on a failing interface
    # The walk refuses it before any FMI call (fmi2SetInteger on a Real crashed the process: exit 139).
    with pytest.raises(Exception, match="mode: type Real"):
        make_actuators(ActuatorSpec(str(path)))


def test_an_fmu_without_the_common_interface_names_what_it_lacks(tmp_path: Path) -> None:
    found = static_findings(bouncing_ball(tmp_path / "BouncingBall.fmu"))
    missing = {f.item for f in failures(found)}
    assert missing == {"torque_ref", "omega", "theta", "mode", "torque", "P_el", "E_el", "E_mech", "E_loss", "E_stored"}
    assert all("missing: the common interface needs" in f.detail for f in failures(found))


def test_an_fmu_without_binaries_fails_by_name(tmp_path: Path) -> None:
    found = failures(static_findings(edited_copy(tmp_path / "NoBinaries.fmu", drop_binaries=True)))
    assert [f.item for f in found] == ["binary"]
    assert "no binaries/linux64/ElectricDrive.so" in found[0].detail and "no binaries/ folder" in found[0].detail


def test_an_fmu_without_state_support_warns_and_says_which_coupling(tmp_path: Path) -> None:
    verdicts = _verdicts(edited_copy(tmp_path / "NoState.fmu", no_state))
    assert verdicts["FMU state"] == Verdict.WARN
    assert Verdict.FAIL not in verdicts.values()


def test_the_cosim_command_refuses_a_failing_fmu_before_any_output(tmp_path: Path) -> None:
    path = edited_copy(tmp_path / "RealMode.fmu", real_mode)
    out = tmp_path / "walk"
    assert main(["cosim", "--result", str(tmp_path / "none"), "--actuator", str(path), "--out", str(out)]) == 2
    assert not out.exists()
    with pytest.raises(FMUCheckError, match=r"knee actuator .*no parameter P_nope"):
        check_actuator_spec(ActuatorSpec("electric", parameters={"knee": {"P_nope": 1.0}}))


def test_a_parameter_outside_its_declared_range_is_named_before_any_walk(tmp_path: Path) -> None:
    """FMI 2.0 makes a value outside a variable's declared [min, max] an error: the static check names it (kind,
    FMU, parameter, value, range) before any optimisation or output; a value inside the range passes."""
    with pytest.raises(
        FMUCheckError, match=r"knee actuator IEHA.fmu: outside .*P_limit = -3.0 \(declared range \[0, inf\]\)"
    ):
        check_actuator_spec(ActuatorSpec("ieha", parameters={"knee": {"P_limit": -3.0}}))
    with pytest.raises(FMUCheckError, match=r"eta_motor = 1.5 \(declared range \[0, 1\]\)"):
        check_actuator_spec(ActuatorSpec("ieha", parameters={"hip": {"eta_motor": 1.5}}))
    assert "knee" in check_actuator_spec(ActuatorSpec("ieha", parameters={"knee": {"P_limit": 40.0}}))
    out = tmp_path / "walk"
    args = ["cosim", "--gait", "2", "--speed", "0.5", "--actuator", "ieha", "--param", "knee.P_limit=-3"]
    assert main([*args, "--out", str(out)]) == 2
    assert not out.exists()


def test_a_failed_initialisation_names_every_bad_parameter_the_fmu_logged() -> None:
    """An FMU that rejects its parameters at fmi2ExitInitializationMode logs each one, then a summary: the error names
    them all, not only the summary's "see the messages above"."""
    with pytest.raises(FMUStatusError) as exc:
        FMUActuator(FMU_BUILD / "IEHA.fmu", "left_knee", {"P_limit": -3.0, "T_drag": -1.0}, 0.0)
    message = str(exc.value)
    assert "fmi2ExitInitializationMode" in message and "2 invalid parameter value(s)" in message
    assert "P_limit" in message and "T_drag" in message


@pytest.fixture(scope="module")
def failing_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """ElectricDrive rebuilt around a doStep that returns fmi2Error from t = 0.05 s on."""
    return failing_electric(tmp_path_factory.mktemp("failing") / "Failing.fmu")


def test_a_dostep_error_is_a_named_error_with_the_fmus_message(failing_fmu: Path) -> None:
    act = FMUActuator(failing_fmu, "right_knee", {}, 0.0)
    try:
        act.set_inputs(1.0, 0.0, 0.0, 0)
        act.step(0.0, 0.05, 0.0)  # before 0.05 s: OK
        with pytest.raises(FMUStatusError) as exc:
            act.step(0.05, 1e-3, 0.0)
    finally:
        act.close()
    message = str(exc.value)
    assert isinstance(exc.value, FMUError)  # the command line's exit status 3
    assert "Failing.fmu, joint right_knee: fmi2DoStep(0.050000, 1.000e-03) returned fmi2Error" in message
    assert "the FMU logged: misbehaving drive: doStep fails at t = 0.05 s" in message
    verdicts = {f.item: f for f in check(failing_fmu)}
    assert verdicts["driven run"].verdict == Verdict.FAIL and "fmi2Error" in verdicts["driven run"].detail


def test_a_pythonfmu_discard_is_a_named_error_too(tmp_path: Path) -> None:
    path = pythonfmu_build(tmp_path, behaviour="error_at")
    act = FMUActuator(path, "left_hip", {}, 0.0)
    try:
        act.step(0.0, 0.05, 0.0)
        with pytest.raises(FMUStatusError, match=r"fmi2DoStep.*returned fmi2Discard; the FMU logged: GearedDC: a "):
            act.step(0.05, 1e-3, 0.0)
    finally:
        act.close()


def test_a_walk_on_a_failing_fmu_ends_as_an_actuator_failure(failing_fmu: Path) -> None:
    from tests.cosim_helpers import gait2_reference

    settings = CoSimSettings(n_steps=1, actuator=ActuatorSpec("ideal", joints={"knee": str(failing_fmu)}))
    walk = run_cosim(gait2_reference(), settings)
    assert walk.status == "actuator_failure"
    assert "returned fmi2Error" in walk.reason and "misbehaving drive" in walk.reason
