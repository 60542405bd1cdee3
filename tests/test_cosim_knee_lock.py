"""Knee-locked gaits in the walk: the knee latch, the held and storing stance knee (IEHA knees, chapter 7's B2), the
unlock lead, and the ideal joints' take-up of the IEHA knees' errors (cosim.decoupling).

The gaits come from the optimiser at test time (a few seconds each), never from pinned numbers.
"""

from __future__ import annotations

import numpy as np
import pytest

from cosim import ActuatorSpec, CoSimSettings, ReferenceGait, run_cosim
from cosim.actuators import role_of
from cosim.energy import JOINT_BALANCE_TOLERANCE, ROBOT_BALANCE_TOLERANCE, joint_mode_table, robot_balance
from cosim.master import STATUSES
from multibody import Biped
from multibody.exudyn_model import LATCH_LOCATION_TOLERANCE, LATCH_TOLERANCE
from multibody.exudyn_simulation import LATCH_AT_TOUCHDOWN, WalkSettings
from tests.cosim_helpers import _optimum, _reference, needs_fmus


def test_ideal_joints_compensation_keeps_their_accelerations() -> None:
    """cosim.state_dynamics.ideal_joint_compensation: with the FMU joints' torques off by ΔΓ_F and the ideal ones
    changed by its ΔΓ_I, the forward dynamics θ̈ = M_θ⁻¹ (Γ − h) of the ideal joints are those of the demands, to
    rounding; the FMU joints' own accelerations change."""
    from cosim.state_dynamics import StateDynamics, ideal_joint_compensation

    rng = np.random.default_rng(3)
    q, dq = rng.uniform(-0.4, 0.4, 6), rng.uniform(-2.0, 2.0, 6)
    L_G, _, K_G, _ = StateDynamics().maps(q, dq)
    T_inv = np.linalg.inv(Biped().joint_rates(np.eye(6), "single").T)
    M = K_G @ T_inv  # joint space: Γ = M θ̈ + L_Γ
    demand = rng.uniform(-20.0, 20.0, 6)
    ideal, fmu = [2, 3, 5], [1, 4]
    error = np.array([3.0, -1.5])
    applied = demand.copy()
    applied[fmu] += error
    applied[ideal] += ideal_joint_compensation(M, ideal, fmu, error)
    before, after = np.linalg.solve(M, demand - L_G), np.linalg.solve(M, applied - L_G)
    np.testing.assert_allclose(after[ideal], before[ideal], rtol=0, atol=1e-9 * np.abs(before).max())
    assert np.abs(after[fmu] - before[fmu]).min() > 1e-3


@pytest.fixture(scope="module")
def gait2_knee_locked() -> ReferenceGait:
    """Case C1 (stance knee locked, β optimised), stored with chapter 7's storage on (case B2)."""
    return _reference(_optimum(2, "C1", "torque"), storage=True)


@pytest.fixture(scope="module")
def gait1_knee_locked() -> ReferenceGait:
    """Case C1 of gait 1 at 0.5 m/s: the stance knee locked at β (optimised), the landing knee reaching β at about
    7 rad/s, the swing foot landing at zero velocity (tangentially)."""
    return _reference(_optimum(1, "C1", "torque"))


#: How close to β a latched knee is held (rad): the latch's tolerance plus its location's.
LATCHED_KNEE_TOLERANCE = LATCH_TOLERANCE + LATCH_LOCATION_TOLERANCE


def test_knee_latch_locks_an_early_landing_knee_at_beta(gait1_knee_locked: ReferenceGait) -> None:
    """CoSimSettings.knee_latch: with the electric drive every touchdown comes a few ms early, the landing knee still
    short of β. The latch lets it reach β and locks it there with an impact that stops the knee and takes kinetic
    energy; the walk completes. Locked at the touchdown instead, the knee stays 17 mrad off β for the next step and
    its swing foot lands off flat (a fall without the rocking landing)."""
    beta = float(gait1_knee_locked.theta(np.zeros(1))[0][0, 1])
    walks = {
        latch: run_cosim(
            gait1_knee_locked,
            CoSimSettings(n_steps=4, actuator=ActuatorSpec("electric"), knee_latch=latch, rocking_landing=latch),
        )
        for latch in (True, False)
    }
    walk = walks[True]
    assert walk.completed, walk.reason
    latches = walk.events[walk.events["point"] == "knee"]
    assert len(latches) >= 1 and set(latches["kind"]) <= {"knee_latch", "knee_latch_rear_toe", "knee_latch_rear_heel"}
    for _, latch in latches.iterrows():
        q, dq_minus, dq_plus = (np.asarray(latch[c]) for c in ("q_minus", "dq_minus", "dq_plus"))
        assert abs(q[3] - q[2] - beta) <= LATCHED_KNEE_TOLERANCE  # θ2 = q2 − q1 (general coordinates)
        assert abs(dq_minus[3] - dq_minus[2]) > 0.1, "the knee arrives moving"
        assert abs(dq_plus[3] - dq_plus[2]) < 1e-9, "the lock stops it"
        assert latch["ke_plus"] <= latch["ke_minus"] * (1.0 + 1e-12), "an impact never creates kinetic energy"
    frame = walk.timeseries
    locked = frame["knee_lock_torque"] != 0.0
    # every lock holds the knee at β: to the latch's tolerance, or where a landing knee was that near, at the touchdown
    assert np.abs(frame.loc[locked, "theta_2"] - beta).max() <= max(LATCHED_KNEE_TOLERANCE, LATCH_AT_TOUCHDOWN)
    assert robot_balance(frame, walk.events)["residual_rel"] < ROBOT_BALANCE_TOLERANCE
    old = walks[False]
    assert old.status == "fall" and "not flat" in old.reason, old.reason
    held = old.timeseries[old.timeseries["knee_lock_torque"] != 0.0]
    assert np.abs(held["theta_2"] - beta).max() > 100 * LATCHED_KNEE_TOLERANCE  # measured 16.7 mrad
    with pytest.raises(ValueError, match="knee_latch needs knee_lock"):
        WalkSettings(knee_latch=beta)


def test_knee_locked_gait_holds_the_stance_knee(gait2_knee_locked: ReferenceGait) -> None:
    res = run_cosim(gait2_knee_locked, CoSimSettings(n_steps=2))
    assert res.status == "completed", res.reason
    frame = res.timeseries
    for phase, part in frame.groupby("phase"):
        stance = part["stance_leg_phys"].dropna().iloc[0]
        knee = part[f"{stance}_knee.working_mode"]
        assert (knee[part["k"] < part["k"].max()] == "storage").all(), f"phase {phase}"
        assert np.ptp(part["theta_2"]) < 1e-9, "the lock holds θ2"
    table = joint_mode_table(res.actuator_log, res.output_names)
    assert set(table[table.working_mode == "storage"].joint) == {"left_knee", "right_knee"}


#: IEHA knees, ideal ankles and hips; the knee motor at a modest constant power (a study sets P of (6.20)).
IEHA_KNEES = ActuatorSpec("ideal", joints={"knee": "ieha"}, parameters={"knee": {"P_limit": 60.0}})


@needs_fmus
def test_ieha_stance_knee_charges_its_accumulator_in_storage_mode(gait2_knee_locked: ReferenceGait) -> None:
    res = run_cosim(gait2_knee_locked, CoSimSettings(n_steps=1, actuator=IEHA_KNEES))
    assert res.status in STATUSES
    log = res.actuator_log
    storing = log["left_knee.working_mode"] == "storage"
    assert storing.sum() > 0.9 * (len(log) - 1), "the stance knee stores through single support"
    assert (res.timeseries["left_knee.mode"] == 1).any(), "the IEHA gets mode 1 (distributor D: storage)"
    table = joint_mode_table(log, res.output_names).set_index(["joint", "working_mode"])
    assert table.loc[("left_knee", "storage"), "E_stored_in"] > 0, "the accumulator charges"
    assert table.loc[("left_knee", "storage"), "dE_stored"] > 0
    assert table.residual_rel.max() < JOINT_BALANCE_TOLERANCE
    assert robot_balance(res.timeseries, res.events)["residual_rel"] < ROBOT_BALANCE_TOLERANCE


#: The warm-up (CoSimSettings.warmup) ends with the IEHA on its first demand: its torque loop settles in about
#: 20 ms (fmus/README.md), the warm-up lasts 0.3 s. Measured 3e-5 N·m; without warm-up 1.75 N·m.
WARM_START_TOLERANCE = 0.01  # N·m


#: As IEHA_KNEES, with the energy manager spending the accumulator first in normal mode (fmus/README.md,
#: ``reuse_in_normal``): the swing knee of this gait needs about 20 W, mostly the pump's idle drag, so the
#: deficit rule of (6.20) alone (storage motors only above P_limit) would never draw on the stored energy.
IEHA_KNEES_REUSE = ActuatorSpec(
    "ideal", joints={"knee": "ieha"}, parameters={"knee": {"P_limit": 60.0, "reuse_in_normal": 1}}
)


@needs_fmus
def test_ieha_stance_knee_stores_then_reuses(gait2_knee_locked: ReferenceGait) -> None:
    """Chapter 7, case B2: the left knee is the stance knee of step 1 (locked, its IEHA in storage mode: the
    pump charges the accumulator) and the swing knee of step 2 (normal mode: the accumulator gives it back)."""
    res = run_cosim(gait2_knee_locked, CoSimSettings(n_steps=2, actuator=IEHA_KNEES_REUSE))
    assert res.status == "completed", res.reason
    first = res.timeseries.iloc[0]  # the warm-up starts the swing knee in the steady state of its first demand
    assert abs(first["Gamma_cmd_5"] - first["Gamma_ref_5"]) < WARM_START_TOLERANCE
    log = res.actuator_log
    step1 = (log["t"] > 0) & (log["t"] <= res.events["t"].iloc[0])
    # Storage through single support, but for the last unlock_lead before the reference's touchdown, where the
    # IEHA is already in normal mode with its swing demand (the lock still holding the knee).
    h, lead = res.settings.h, res.settings.unlock_lead
    # (a row holds the interval that ends at its t: the arming intervals start at or after T − lead)
    arming = step1 & (log["t"] >= gait2_knee_locked.step_time - lead + h - 1e-9)
    assert (log.loc[step1 & ~arming, "left_knee.working_mode"] == "storage").all(), "storage through single support"
    assert (log.loc[arming, "left_knee.working_mode"] == "normal").all() and arming.sum() >= round(lead / h) - 2
    # ... asked for the swing knee's first feed-forward (Controller: Γ_ff at τ_0 + h), signed for the left knee
    swing_role, sign = role_of("left_knee", "right")
    first = sign * gait2_knee_locked.feed_forward(np.array([h]))[0, swing_role]
    np.testing.assert_allclose(log.loc[arming, "left_knee.torque_ref"], first, rtol=1e-12)
    assert (log.loc[~step1 & (log["t"] > 0), "left_knee.working_mode"] == "normal").all()
    table = joint_mode_table(log, res.output_names).set_index(["joint", "working_mode"])
    stored = table.loc[("left_knee", "storage")]
    assert stored.E_stored_in > 0 and stored.dE_stored > 0, "the accumulator charges while the knee is locked"
    reused = table.loc[("left_knee", "normal")]
    assert reused.E_reused > 0 and reused.dE_stored < 0, "and discharges in the next swing"
    # The right knee swings first with an empty accumulator: the same swing costs it more electricity.
    assert reused.E_el < table.loc[("right_knee", "normal"), "E_el"]
    assert table.residual_rel.max() < JOINT_BALANCE_TOLERANCE
    assert robot_balance(res.timeseries, res.events)["residual_rel"] < ROBOT_BALANCE_TOLERANCE


@needs_fmus
def test_ideal_joints_take_up_the_ieha_knees_errors(gait2_knee_locked: ReferenceGait) -> None:
    """CoSimSettings.decouple_ideal_joints: with IEHA knees and ideal ankles and hips, the ideal joints take up the
    knees' torque errors, so that over the first step their own tracking errors are a tenth or less of those
    without (measured on this walk: the ideal swing ankle 5.1e-6 rad against 1.0e-2, every ideal joint ≤ 5.1e-6
    against ≥ 6.7e-5), and the IEHA swing knee's own error falls too (1.5e-3 against 6.0e-3 rad). The walk with the
    take-up completes its 2 steps; without it, the swing foot lands heel first, 2.1 mrad off flat (at h = 1, 0.5 and
    0.25 ms alike; the coupling before the step-mean torque had it complete at 1 ms only)."""
    errors = {}
    for decouple in (True, False):
        res = run_cosim(
            gait2_knee_locked, CoSimSettings(n_steps=2, actuator=IEHA_KNEES_REUSE, decouple_ideal_joints=decouple)
        )
        if decouple:
            assert res.status == "completed", res.reason
        else:
            assert res.status in STATUSES and res.steps_completed >= 1, res.reason
        frame = res.timeseries
        single = frame[(frame["support"] == "single") & (frame["step"] == 0)]
        theta = single[[f"theta_{i}" for i in range(1, 7)]].to_numpy()
        errors[decouple] = np.abs(theta - single[[f"theta_ref_{i}" for i in range(1, 7)]].to_numpy()).max(axis=0)
    ideal_roles = [0, 2, 3, 5]  # stance ankle, stance hip, swing hip, swing ankle (θ1, θ3, θ4, θ6)
    assert np.all(errors[True][ideal_roles] < 0.15 * errors[False][ideal_roles]), errors
    assert errors[True][4] < errors[False][4], "the IEHA swing knee (θ5) tracks better too"


@needs_fmus
def test_ieha_knees_halving_h_keeps_the_energy_per_metre(gait2_knee_locked: ReferenceGait) -> None:
    """Issue #7's step-size check on the walk the IEHA can do (knees, case B2): h = 1 ms → 0.5 ms moves the
    electrical energy per metre by less than 1 % (measured 0.21 %; 0.07 % before the computed torque and the
    ideal joints' take-up of the knees' errors)."""
    per_metre = []
    for h in (1e-3, 5e-4):
        res = run_cosim(gait2_knee_locked, CoSimSettings(n_steps=2, h=h, actuator=IEHA_KNEES_REUSE))
        assert res.status == "completed", res.reason
        table = joint_mode_table(res.actuator_log, res.output_names)
        assert table.residual_rel.max() < JOINT_BALANCE_TOLERANCE
        per_metre.append(table.E_el.sum() / res.distance_m)
    assert per_metre[1] == pytest.approx(per_metre[0], rel=1e-2)


#: The IEHA knees sized from the gait (CoSimSettings.sizing = "gait") for C_s physical: ideal ankles and hips.
SIZED_IEHA_KNEES = ActuatorSpec("ieha", joints={"ankle": "ideal", "hip": "ideal"})


@needs_fmus
@pytest.mark.slow
def test_ieha_knees_sized_for_c_s_store_and_give_back() -> None:
    """Issue #27: the C_s optimum of case C1 at 0.4 m/s (the main job's storage case) walked with IEHA knees sized
    from it: each knee's motor at the P of (6.20) (0.39 W electrical), so in storage mode the motor's power charges the
    accumulator and in the swing the accumulator covers the demand above it. Measured at h = 1 ms: 4 steps, E_stored_in
    0.036 and 0.072 J, E_reused 0.063 and 0.032 J (left, right knee), 6.43 J/m (6.45 at 0.5 ms); over the periodic
    cycle (steps 3 and 4, after a settling walk of two) 6.58 J/m with the stored energy back to 2.7e-5 of its E_el.
    The first swing knee's accumulator starts with what one stance stores.
    With Table 3.2's presets (756 W) the same walk re-uses nothing and draws 527 J/m."""
    reference = _reference(_optimum(2, "C1", "storage", speed=0.4), storage=True)
    res = run_cosim(reference, CoSimSettings(n_steps=4, actuator=SIZED_IEHA_KNEES, sizing="gait"))
    assert res.status == "completed", res.reason
    table = joint_mode_table(res.actuator_log, res.output_names).set_index(["joint", "working_mode"])
    for knee in ("left_knee", "right_knee"):
        assert table.loc[(knee, "storage"), "E_stored_in"] > 0, f"{knee}: the motor's power charges the accumulator"
        assert table.loc[(knee, "normal"), "E_reused"] > 0, f"{knee}: the accumulator gives it back in the swing"
    assert table.residual_rel.max() < JOINT_BALANCE_TOLERANCE
    assert robot_balance(res.timeseries, res.events)["residual_rel"] < ROBOT_BALANCE_TOLERANCE
    assert res.settings.actuator.parameters["knee"]["P_limit"] < 1.0, "the knee motor sized for (6.20), not 756 W"
    assert res.settings.actuator.parameters["right_knee"]["V_acc_start"] > 0, "the first swing knee starts charged"
    from cosim.output import summarise

    summary = summarise(res)[0]
    assert summary["periodic"] and summary["periodic_steps"] == [2, 3], "the settling walk's cycle is periodic"
    assert summary["periodic_energy_per_metre_J_per_m"] > 0
