"""How a walk stops (cosim.outcome, cosim.diagnosis): statuses with the record kept, the reason's context, the largest
actuator torque error and the same walk with the ideal actuator.

The gaits come from the optimiser at test time (a few seconds each), never from pinned numbers.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from cosim import ActuatorSpec, CoSimSettings, ReferenceGait, run_cosim
from cosim.actuators import PHYSICAL_JOINTS, role_of
from cosim.diagnosis import IDEAL_WALK, STOP_WINDOW, ideal_walk_summary, torque_shortfall
from cosim.energy import ROBOT_BALANCE_TOLERANCE, robot_balance
from cosim.master import STATUSES, CouplingWarning
from cosim.output import save
from multibody import HYDROID, Biped
from tests.cosim_helpers import TRACKING_TOLERANCE, _tracking_error, gait2_ideal_walk, gait2_reference, needs_fmus


@pytest.fixture(scope="module")
def gait2() -> ReferenceGait:
    return gait2_reference()


@pytest.fixture(scope="module")
def ideal_walk():
    """The gait-2 optimum walked 4 steps with the ideal actuator (default settings)."""
    return gait2_ideal_walk()


@needs_fmus
def test_a_stopped_walk_names_its_largest_actuator_torque_error(
    gait2: ReferenceGait, ideal_walk, tmp_path: Path
) -> None:
    """cosim.diagnosis: the all-IEHA gait-2 walk stops in its first swing (the strict xfail of test_cosim_fmus.py).
    Its torque shortfall is the largest |delivered − demanded| of the FMU steps in normal mode that end in the window
    before the stop (recomputed here from the actuator log), the delivered torque is the one the plant was given over
    that step (the timeseries' Γ of the joint's role at the step's start), and the same walk with the ideal actuator
    at every joint completes: the stop is the actuator's."""
    res = run_cosim(gait2, CoSimSettings(n_steps=1, actuator=ActuatorSpec("ieha")))
    assert res.status != "completed"
    shortfall = torque_shortfall(res)
    assert shortfall is not None and shortfall.actuator == "ieha" and shortfall.window_s == STOP_WINDOW
    log = res.actuator_log
    window = log.iloc[1:][log["t"].iloc[1:] >= res.t_status - STOP_WINDOW - 1e-12]
    errors = {
        joint: (window[f"{joint}.torque_mean"] - window[f"{joint}.torque_ref"])[
            window[f"{joint}.working_mode"] == "normal"
        ].abs()
        for joint in PHYSICAL_JOINTS
    }
    worst = max(errors, key=lambda joint: errors[joint].max())
    assert shortfall.joint == worst and abs(shortfall.error) == errors[worst].max() > 0
    # The plant's record of the same steps: Γ_role = s Γ_phys, sampled where each step starts (the log's row before);
    # the walk's last step, cut short where the stop was located, is stepped again by the FMU over the shorter span.
    frame = res.timeseries.drop_duplicates("t", keep="last").set_index("t")
    t_log = log["t"].to_numpy()
    full = [i for i in window.index if t_log[i] - t_log[i - 1] > res.settings.h * (1 - 1e-9)]
    assert len(full) >= 0.9 * STOP_WINDOW / res.settings.h
    for i in full:
        start = frame.loc[t_log[i - 1]]
        role, sign = role_of(shortfall.joint, start["stance_leg_phys"])
        assert start[f"Gamma_{role + 1}"] == pytest.approx(sign * log[f"{shortfall.joint}.torque_mean"][i], abs=1e-9)
        assert start[f"Gamma_ref_{role + 1}"] == pytest.approx(sign * log[f"{shortfall.joint}.torque_ref"][i], abs=1e-9)
    unmet = log[f"{shortfall.joint}.E_unmet"]
    assert shortfall.unmet_J == pytest.approx(max(unmet.iloc[-1] - unmet[log["t"] < window["t"].iloc[0]].iloc[-1], 0))
    # The power limit is named where it left work unmet, not for the FMU's rounding of E_unmet (UNMET_NOTED).
    assert "power limit: 0.1 J asked" in dataclasses.replace(shortfall, unmet_J=0.1).describe()
    assert "power limit" not in dataclasses.replace(shortfall, unmet_J=2e-18).describe()
    ideal = ideal_walk_summary(res)
    assert ideal is not None and ideal["status"] == "completed", ideal
    summary = save(res, tmp_path, plots=False, extra={IDEAL_WALK: ideal})
    assert summary["torque_shortfall"]["joint"] == shortfall.joint and summary[IDEAL_WALK]["status"] == "completed"
    # Nothing to diagnose on a completed walk, nor on a stopped walk with the ideal actuator at every joint.
    assert torque_shortfall(ideal_walk) is None and ideal_walk_summary(ideal_walk) is None
    fall = run_cosim(gait2.time_scaled(2.0), CoSimSettings(n_steps=1, feedback=False))
    assert fall.status != "completed" and torque_shortfall(fall) is None and ideal_walk_summary(fall) is None


def test_the_ideal_counterpart_of_a_walk_sized_from_its_gait_walks() -> None:
    """The ideal-actuator diagnosis keeps the walk's settings but its actuator, and so its sizing: an IEHA walk sized
    from the gait (sizing = "gait") gets an ideal walk with the table sizing, not a refusal of gait sizing without an
    IEHA (a stopped chapter-7 walk's diagnosis said "error" so)."""
    from types import SimpleNamespace

    from cosim.diagnosis import ideal_counterpart

    sized = CoSimSettings(n_steps=1, actuator=ActuatorSpec("ieha"), sizing="gait")
    ideal = ideal_counterpart(SimpleNamespace(settings=sized, reference=gait2_reference()))  # type: ignore[arg-type]
    assert ideal.status == "completed" and ideal.settings.sizing == "table", ideal.reason


@needs_fmus
def test_torque_shortfall_follows_the_coupling_the_walk_used(gait2: ReferenceGait, monkeypatch) -> None:
    """An FMU that cannot save its state gets the delayed coupling whatever CoSimSettings.coupling says (its torque at a
    step's start acts over the step): the walk records that choice (CoSimResult.coupling), and torque_shortfall takes
    the delivered torque from the log's row before, not the step mean."""
    from cosim.actuators import FMUActuator

    init = FMUActuator.__init__

    def without_states(self, *args, **kwargs) -> None:
        init(self, *args, **kwargs)
        self.can_rollback = False

    monkeypatch.setattr(FMUActuator, "__init__", without_states)
    with pytest.warns(CouplingWarning, match="downgraded to delayed"):  # never silent
        res = run_cosim(gait2, CoSimSettings(n_steps=1, actuator=ActuatorSpec("electric"), check_contacts=False))
    assert res.settings.coupling == "lookahead" and res.coupling == "delayed"
    stopped = dataclasses.replace(res, status="fall", t_status=float(res.actuator_log["t"].iloc[-1]))
    shortfall = torque_shortfall(stopped)
    log = stopped.actuator_log
    i = int(np.flatnonzero(np.isclose(log["t"], shortfall.t, rtol=0, atol=1e-12))[-1])
    assert shortfall.delivered == log[f"{shortfall.joint}.torque"].iloc[i - 1]
    assert shortfall.demand == log[f"{shortfall.joint}.torque_ref"].iloc[i]


def test_a_fall_is_a_status_with_the_record_kept(gait2: ReferenceGait) -> None:
    fast = gait2.time_scaled(2.0)  # 4× the accelerations: the ZMP leaves the foot at once
    res = run_cosim(fast, CoSimSettings(n_steps=4, feedback=False))
    assert res.status in set(STATUSES) - {"completed"}
    assert res.reason and 0 <= res.t_status < fast.step_time
    assert len(res.timeseries) >= 1
    # The reason names the value that broke the condition and when in its step: here the ZMP past the foot's edge.
    assert res.status == "zmp", res.reason
    last = res.timeseries.iloc[-1]
    assert last["t"] == res.t_status and not -HYDROID.l_p <= last["zmp"] <= HYDROID.toe_length
    single = fast.step_time - fast.double_time
    when = f"step 1, {last['t_rel']:.3f} s into the {single:.3f} s single support"
    edge, past = ("toe", last["zmp"] - HYDROID.toe_length) if last["zmp"] > 0 else ("heel", -HYDROID.l_p - last["zmp"])
    assert f"x = {last['zmp']:.4f} m, {1e3 * past:.3g} mm past the {edge} (4.18); {when}" in res.reason
    # Open loop at the optimal speed: the unstable walk drifts until a contact condition fails.
    res = run_cosim(gait2, CoSimSettings(n_steps=4, feedback=False))
    assert res.status in set(STATUSES) - {"completed"}, res.reason
    assert 0 < res.t_status < 4 * gait2.step_time
    frame = res.timeseries
    assert len(frame) > 10 and frame["t"].iloc[-1] <= res.t_status + 1e-9
    assert _tracking_error(frame) > TRACKING_TOLERANCE, "without feedback the walk drifts off the reference"
    assert robot_balance(frame, res.events)["residual_rel"] < ROBOT_BALANCE_TOLERANCE


def test_an_early_touchdown_is_reported_as_a_scuff_with_the_optimum_clearance(gait2: ReferenceGait) -> None:
    """The walk's "swing foot lands at q_p2 = …, not flat" says where in the reference's swing it happened: mid-swing
    (before SCUFF_FRACTION of single support) it is a scuff, given with the optimum's own clearance there."""
    from cosim.master import SCUFF_FRACTION, _touchdown_context

    T = gait2.step_time
    tau = 0.3 * T
    q, _, _ = gait2.state(np.array([tau]))
    feet = Biped().positions(q, "single", ("heel2", "toe2"))
    clearance = min(feet["heel2"][0, 1], feet["toe2"][0, 1])
    note = _touchdown_context(gait2, tau)
    assert "mid-swing" in note and "(30 %)" in note and note.endswith("a scuff")
    assert f"{1e3 * clearance:.2g} mm" in note
    assert _touchdown_context(gait2, T - 2e-3) == "; 2.0 ms before the reference's touchdown"
    assert _touchdown_context(gait2, T + 1e-3) == "; 1.0 ms after the reference's touchdown"
    assert "scuff" not in _touchdown_context(gait2, SCUFF_FRACTION * T + 1e-9)
