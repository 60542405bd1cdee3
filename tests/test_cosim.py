"""Co-simulation master (issue #7): tracking, energy balances, actuator swap, storage, falls.

The gaits come from the optimiser at test time (a few seconds each), never from pinned numbers.
"""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cosim import ActuatorSpec, CoSimSettings, Gains, ReferenceGait, run_cosim
from cosim.actuators import FMU_BUILD, PHYSICAL_JOINTS, ActuatorError, role_of, working_modes
from cosim.diagnosis import IDEAL_WALK, STOP_WINDOW, ideal_walk_summary, torque_shortfall
from cosim.energy import (
    JOINT_BALANCE_TOLERANCE,
    ROBOT_BALANCE_TOLERANCE,
    applied_torque,
    balance_failure,
    coupling_table,
    effective_torque,
    joint_mode_table,
    robot_balance,
)
from cosim.master import STATUSES
from cosim.output import save
from cosim.reference import theta_of
from multibody import HYDROID, Biped
from multibody.exudyn_model import LATCH_LOCATION_TOLERANCE, LATCH_TOLERANCE
from multibody.exudyn_simulation import LATCH_AT_TOUCHDOWN, WalkSettings

#: The walks below are of the gaits of the plain two-start multi-start (no design, no hops), as measured before the
#: global search: their tolerances were set on those gaits.
PLAIN_TWO_STARTS = {"starts": 2, "hops": 0, "design": "perturbed"}  # OptimizerSettings

#: Issue #7: the ideal actuator tracks the optimal trajectory within this over 4 steps (rad).
TRACKING_TOLERANCE = 1e-3

IEHA = FMU_BUILD / "IEHA.fmu"
ELECTRIC = FMU_BUILD / "ElectricDrive.fmu"
needs_fmus = pytest.mark.skipif(not (IEHA.is_file() and ELECTRIC.is_file()), reason="FMUs not built (make -C fmus)")


def _optimum(gait: int, case: str, objective: str, speed: float = 0.5, joint: str | None = None):
    from studies.gait.cases import CaseOptions
    from studies.gait.optimize import OptimizerSettings, optimize_gait

    result = optimize_gait(
        gait, speed, CaseOptions(case, joint=joint), objective, OptimizerSettings(**PLAIN_TWO_STARTS)
    )
    assert result.ok, result.message
    return result


def _reference(result, storage: bool = False) -> ReferenceGait:
    gait, case = result.gait, result.case
    return ReferenceGait.from_trajectory(
        result.trajectory,
        result.step_length,
        knee_locked=result.knee_lock_angle is not None,
        storage=storage,
        springs=tuple(result.springs),
        label=f"gait {gait} {case}",
    )


@pytest.fixture(scope="module")
def gait2_result():
    """The gait-2 optimum at 0.5 m/s, case A, criterion C_Γ (a GaitResult)."""
    return _optimum(2, "A", "torque")


@pytest.fixture(scope="module")
def gait2(gait2_result) -> ReferenceGait:
    return _reference(gait2_result)


@pytest.fixture(scope="module")
def ideal_walk(gait2: ReferenceGait):
    return run_cosim(gait2, CoSimSettings(n_steps=4))


def _tracking_error(frame: pd.DataFrame) -> float:
    theta = frame[[f"theta_{i}" for i in range(1, 7)]].to_numpy()
    ref = frame[[f"theta_ref_{i}" for i in range(1, 7)]].to_numpy()
    return float(np.max(np.abs(theta - ref)))


# ------------------------------------------------------------------ role mapping, pure functions
def test_roles_swap_with_the_stance_leg() -> None:
    for joint in PHYSICAL_JOINTS:
        left, s_left = role_of(joint, "left")
        right, s_right = role_of(joint, "right")
        assert left + right == 5, "a physical joint takes mirrored roles (i ↔ 7 − i) on alternate steps"
        assert s_left == -s_right
    assert working_modes("left", True, True)[PHYSICAL_JOINTS.index("left_knee")] == "storage"
    assert working_modes("left", True, False)[PHYSICAL_JOINTS.index("left_knee")] == "held"
    assert set(working_modes("right", True, True)) - {"normal"} == {"storage"}
    assert set(working_modes("left", False, False)) == {"normal"}


def test_effective_torque_of_the_trapezoidal_rule() -> None:
    rng = np.random.default_rng(7)
    gamma = rng.normal(size=(6, 2))
    phase = np.array([0, 0, 0, 0, 1, 1])
    out = effective_torque(gamma, phase)
    np.testing.assert_array_equal(out[0], gamma[0])  # first step of a phase
    np.testing.assert_array_equal(out[1], 0.5 * (gamma[0] + gamma[1]))
    np.testing.assert_array_equal(out[2], gamma[2])  # located last step
    np.testing.assert_array_equal(out[3], 0.0)  # the impact
    np.testing.assert_array_equal(out[4], gamma[4])


def test_joint_mode_table_is_a_pure_function_of_the_log() -> None:
    t = np.linspace(0.0, 0.01, 11)
    e_mech = np.cumsum(np.r_[0.0, np.tile([1.0, -0.5], 5)])
    log = pd.DataFrame({"t": t})
    for joint in PHYSICAL_JOINTS:
        log[f"{joint}.E_mech"] = e_mech
        log[f"{joint}.E_el"] = 2.0 * t + e_mech
        log[f"{joint}.E_loss"] = 2.0 * t
        log[f"{joint}.E_stored"] = 0.0
        log[f"{joint}.E_unmet"] = 0.0
        log[f"{joint}.working_mode"] = ["", *(["normal"] * 5), *(["storage"] * 5)]
    table = joint_mode_table(log, ("E_el", "E_mech", "E_loss", "E_stored", "E_unmet"))
    assert len(table) == 12
    normal = table[(table.joint == "left_knee") & (table.working_mode == "normal")].iloc[0]
    assert normal.W_pos == pytest.approx(3.0) and normal.W_neg == pytest.approx(-1.0)
    assert table.residual_rel.max() < 1e-12


def test_state_dynamics_is_the_inverse_dynamics_at_the_state() -> None:
    """cosim.state_dynamics: L_Γ + K_Γ q̈ is (3.9) at any acceleration, to rounding; a new state is recomputed even
    when its array is the one asked for before, changed in place (the cache keys on the values)."""
    from cosim.state_dynamics import StateDynamics

    rng = np.random.default_rng(7)
    dynamics = StateDynamics()
    q, dq = rng.uniform(-0.4, 0.4, 6), rng.uniform(-2.0, 2.0, 6)
    for _ in range(2):
        ddq = rng.uniform(-10.0, 10.0, 6)
        direct = dynamics.reference_torques(q[None], dq[None], ddq[None])[0]
        np.testing.assert_allclose(dynamics.joint_torques(q, dq, ddq), direct, rtol=1e-12, atol=1e-10)
        q += 0.1  # in place
    L_G, _, K_G, _ = dynamics.maps(q, dq)
    biped, B = Biped(), Biped.actuation_matrix("single")
    A, C, G = biped.mass_matrix(q, "single"), biped.coriolis_matrix(q, dq, "single"), biped.gravity_vector(q, "single")
    np.testing.assert_allclose(K_G, np.linalg.solve(B, A), rtol=1e-10, atol=1e-10)  # B⁻¹ A
    np.testing.assert_allclose(L_G, np.linalg.solve(B, C @ dq + G), rtol=1e-10, atol=1e-10)  # B⁻¹ (C q̇ + G)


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


# ------------------------------------------------------------------ ideal actuator
def test_ideal_actuator_tracks_gait2_over_four_steps(ideal_walk) -> None:
    assert ideal_walk.status == "completed", ideal_walk.reason
    assert ideal_walk.steps_completed == 4
    assert _tracking_error(ideal_walk.timeseries) < TRACKING_TOLERANCE
    assert ideal_walk.distance_m == pytest.approx(4 * ideal_walk.reference.step_length, rel=0.02)
    # A walk that tracks its optimum never asks the stance ankle for more than the foot carries (cosim.zmp_guard).
    assert (ideal_walk.timeseries["zmp_guard"].fillna(0.0) == 0.0).all()


#: How closely a kicked walk's tracking error follows the designed ë + 2ζω_n ė + ω_n² e = 0, as a share of its peak
#: (sample-and-hold at ω_n h = 0.03 and M_θ's change along the step; measured 4.9 %).
ERROR_DYNAMICS_TOLERANCE = 0.08


def test_tracking_error_follows_the_designed_dynamics(gait2: ReferenceGait, monkeypatch) -> None:
    """Computed torque (cosim.master.Controller): the walk started with the stance thigh's rate 0.1 rad/s off the
    optimum's has, in every joint, the error e(t) = ė0 t exp(−ω_n t) of the critically damped design (ideal actuator,
    contact checks and ZMP guard off: the controller alone). Without the state's inverse dynamics, gravity's negative
    stiffness about the stance leg (eigenvalues of M_θ⁻¹ ∂G_θ/∂θ to −1000 s⁻², against ω_n² = 900) bends it away."""
    kick = np.zeros(6)
    kick[2] = 0.1  # q̇2, the stance thigh (q_ss = q_p2, q1..q5)
    start = ReferenceGait.initial_state
    monkeypatch.setattr(ReferenceGait, "initial_state", lambda self: (start(self)[0], start(self)[1] + kick))
    theta_kick = Biped().joint_rates(kick, "single")
    deviation = {}
    for computed in (True, False):
        settings = CoSimSettings(
            n_steps=1,
            computed_torque=computed,
            check_contacts=False,
            zmp_guard=None,
            rear_toe_contact=False,
            rear_heel_contact=False,
        )
        frame = run_cosim(gait2, settings).timeseries
        early = frame[frame["t"] <= 0.2]
        t = early["t"].to_numpy()
        theta = early[[f"theta_{i}" for i in range(1, 7)]].to_numpy()
        error = theta - early[[f"theta_ref_{i}" for i in range(1, 7)]].to_numpy()
        omega = settings.gains.omega_n
        designed = theta_kick[None, :] * (t * np.exp(-omega * t))[:, None]
        deviation[computed] = float(np.max(np.abs(error - designed)) / np.max(np.abs(designed)))
    assert deviation[True] < ERROR_DYNAMICS_TOLERANCE
    assert deviation[False] > 0.5, "without it gravity's stiffness shows (measured 148 % of the peak)"


def test_ideal_actuator_mechanical_balance_closes(ideal_walk) -> None:
    robot = robot_balance(ideal_walk.timeseries, ideal_walk.events)
    assert robot["E_impact_loss"] > 0, "gait 2 loses kinetic energy at every flat-foot impact"
    assert robot["residual_rel"] < ROBOT_BALANCE_TOLERANCE
    table = joint_mode_table(ideal_walk.actuator_log, ideal_walk.output_names)
    assert set(table.joint) == set(PHYSICAL_JOINTS)
    # The ideal actuator's work is the multibody work of the applied torque, up to the trapezoidal mean.
    assert table.E_mech.sum() == pytest.approx(robot["W_actuators"], rel=ROBOT_BALANCE_TOLERANCE)


def test_energy_per_step_adds_up_to_the_walk(ideal_walk) -> None:
    """The steps' electrical energies add up to the walk's (to rounding); each step of a tracked walk covers the
    optimum's step length; the last step's E/m is its own E_el over its own distance."""
    from cosim.energy import step_table, totals

    steps = step_table(ideal_walk.timeseries, ideal_walk.completed)
    table = joint_mode_table(ideal_walk.actuator_log, ideal_walk.output_names)
    assert len(steps) == 4 and steps["complete"].all()
    assert steps["E_el_J"].sum() == pytest.approx(table["E_el"].sum(), rel=1e-12, abs=1e-12)
    np.testing.assert_allclose(steps["distance_m"], ideal_walk.reference.step_length, rtol=0.02)
    # up to the landings' levelling (the touchdown puts the foot flat, moving the hip by nanometres)
    assert steps["distance_m"].sum() == pytest.approx(ideal_walk.distance_m, abs=1e-6)
    robot = robot_balance(ideal_walk.timeseries, ideal_walk.events)
    tot = totals(table, robot, ideal_walk.steps_completed, ideal_walk.distance_m, 1.0, steps)
    last = steps.iloc[-1]
    assert tot["last_step_energy_per_metre_J_per_m"] == pytest.approx(last["E_el_J"] / last["distance_m"], rel=1e-12)
    # A stopped walk's last step is incomplete: only the steps it went through count.
    stopped = step_table(ideal_walk.timeseries, completed=False)
    assert list(stopped["complete"]) == [True, True, True, False]


def test_flat_touchdown_leaves_both_feet_on_the_ground(ideal_walk) -> None:
    """After every flat touchdown the new swing foot (the old stance foot, flat on the ground) starts at
    y = 0: the landing state is levelled onto the ground with both feet (multibody.exudyn_simulation,
    ``level_flat_landing``). Dropping the new stance foot's small angle alone moved it 0.3–1.4 µm below the
    ground, past the 1e-8 m lift-off check, so an actuator that lifts the foot a little late fell."""
    from multibody.exudyn_model import CONTACT_TOLERANCE

    biped = Biped()
    frame = ideal_walk.timeseries
    starts = frame.groupby("phase").head(1).iloc[1:]  # the first sample of every phase after a touchdown
    assert len(starts) == 3
    q = starts[[f"q_{c}" for c in ("q_p2", "q1", "q2", "q3", "q4", "q5")]].to_numpy()
    assert np.all(np.abs(q[:, 0]) < 1e-15), "the new swing foot starts flat (q_p2 = 0)"
    pos = biped.positions(q, "single", ("heel2", "toe2"))
    heights = np.abs(np.concatenate([pos["heel2"][:, 1], pos["toe2"][:, 1]]))
    assert heights.max() < 1e-3 * CONTACT_TOLERANCE
    events = ideal_walk.events
    for q_minus in events["q_minus"]:  # the impact is taken at the levelled state: foot 2 flat
        assert q_minus[1] == 0.0


# ------------------------------------------------------------------ FMUs
@needs_fmus
def test_ieha_balances_close_per_joint_and_for_the_robot(gait2: ReferenceGait) -> None:
    res = run_cosim(gait2, CoSimSettings(n_steps=1, actuator=ActuatorSpec("ieha")))
    assert res.status in STATUSES
    table = joint_mode_table(res.actuator_log, res.output_names)
    assert set(table.joint) == set(PHYSICAL_JOINTS)
    assert {"E_loss_motor", "E_loss_pump", "E_loss_leak", "E_loss_valve"} <= set(table.columns)
    assert (table.E_loss > 0).all(), "the spinning pump has losses whatever the joint does"
    assert table.residual_rel.max() < JOINT_BALANCE_TOLERANCE
    robot = robot_balance(res.timeseries, res.events)
    assert robot["residual_rel"] < ROBOT_BALANCE_TOLERANCE


@needs_fmus
@pytest.mark.xfail(
    strict=True,
    reason="at h ≤ 0.5 ms the coupling is stable and converged in h (interface damper, test_ieha_at_every_joint_is_"
    "stable_with_the_interface_damper), but the IEHA does not track the swing leg's small torques: swing knee 2.0 N·m "
    "rms "
    "(stuck in its seal friction, 1.08 N·m, while asked 2–3.8 N·m), swing ankle 0.19 N·m rms on 0.1–0.8 N·m "
    "demands (below its seal friction, 1.57 N·m, and inside the controller's 0.79 N·m 'no torque' band where the "
    "distributor S2 locks the vane); the foot drifts and its heel scuffs the ground mid-swing at t = 0.278 s "
    "(53 % of the swing, where the optimum clears it by 4 mm; q_p2 = 0.059 rad) at h = 0.5 ms and 0.25 ms alike; at "
    "1 ms the interface damper does not hold the swing ankle and the walk falls at 0.125 s "
    "(fmus/README.md, co-simulation limits)",
)
def test_ieha_walks_and_halving_h_keeps_the_energy_per_metre(gait2: ReferenceGait) -> None:
    per_metre = []
    for h in (1e-3, 5e-4):
        res = run_cosim(gait2, CoSimSettings(n_steps=2, h=h, actuator=ActuatorSpec("ieha")))
        assert res.status == "completed", res.reason
        table = joint_mode_table(res.actuator_log, res.output_names)
        per_metre.append(table.E_el.sum() / res.distance_m)
    assert per_metre[1] == pytest.approx(per_metre[0], rel=1e-2)


@needs_fmus
def test_a_stopped_walk_names_its_largest_actuator_torque_error(
    gait2: ReferenceGait, ideal_walk, tmp_path: Path
) -> None:
    """cosim.diagnosis: the all-IEHA gait-2 walk stops in its first swing (the strict xfail above). Its torque
    shortfall is the largest |delivered − demanded| of the FMU steps in normal mode that end in the window before the
    stop (recomputed here from the actuator log), the delivered torque is the one the plant was given over that step
    (the timeseries' Γ of the joint's role at the step's start), and the same walk with the ideal actuator at every
    joint completes: the stop is the actuator's."""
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
    res = run_cosim(gait2, CoSimSettings(n_steps=1, actuator=ActuatorSpec("electric"), check_contacts=False))
    assert res.settings.coupling == "lookahead" and res.coupling == "delayed"
    stopped = dataclasses.replace(res, status="fall", t_status=float(res.actuator_log["t"].iloc[-1]))
    shortfall = torque_shortfall(stopped)
    log = stopped.actuator_log
    i = int(np.flatnonzero(np.isclose(log["t"], shortfall.t, rtol=0, atol=1e-12))[-1])
    assert shortfall.delivered == log[f"{shortfall.joint}.torque"].iloc[i - 1]
    assert shortfall.demand == log[f"{shortfall.joint}.torque_ref"].iloc[i]


#: The interface damper (cosim.master, "Interface damping") on the all-IEHA walk: the fall is the actuator's, not the
#: coupling's, when halving h moves it by less than this (s); measured 0.3 ms between h = 0.5 ms and 0.25 ms.
CONVERGED_FALL_TIME = 2e-3
#: The coupling residual Σ_j (W_plant − E_mech) over the gross plant work (cosim.energy.coupling_table); measured
#: 0.43 % at h = 0.5 ms, 0.23 % at 0.25 ms (first order in h: the FMUs integrate the given ω_k, the plant the
#: trapezoid).
COUPLING_RESIDUAL_TOLERANCE = 1e-2


@needs_fmus
def test_ieha_at_every_joint_is_stable_with_the_interface_damper(gait2: ReferenceGait) -> None:
    """Issue #7: with ω held over the step the IEHA swing ankle (seal friction T_c/ω_s = 157 N·m·s/rad near rest,
    hydraulic spring 2β D_a²/V_c = 2.9e4 N·m/rad) on the 2.6e-3 kg·m² foot is unstable (h c/J ≈ 60 at h = 1 ms): the
    walk falls within 20 ms at h = 1 ms, within 60 ms at 0.5 ms. With the FMU's sensitivity c = −∂τ/∂ω applied as an
    implicit joint damper the coupling is stable at h = 0.5 and 0.25 ms, and what remains is the IEHA's own tracking
    (the strict xfail above), the same at both. At h = 1 ms the damper lasts ten times longer than the explicit
    coupling but does not hold the swing ankle: there the chambers' spring acts as a stiffness (k h²/J ≈ 11), which a
    damper measured over one step cannot stand in for (fmus/README.md, limitations)."""
    explicit = {}
    for h in (1e-3, 5e-4):
        res = run_cosim(gait2, CoSimSettings(n_steps=1, h=h, actuator=ActuatorSpec("ieha"), interface_damping=False))
        assert res.status != "completed", res.reason
        explicit[h] = res.t_status
    assert explicit[1e-3] < 0.02 and explicit[5e-4] < 0.06, explicit
    damped = run_cosim(gait2, CoSimSettings(n_steps=1, actuator=ActuatorSpec("ieha")))
    assert damped.t_status > 5 * explicit[1e-3], (damped.status, damped.reason, damped.t_status)
    runs = {}
    for h in (5e-4, 2.5e-4):
        res = run_cosim(gait2, CoSimSettings(n_steps=1, h=h, actuator=ActuatorSpec("ieha")))
        assert res.status in STATUSES
        assert res.t_status > 0.25, (res.status, res.reason, res.t_status)
        frame = res.timeseries
        assert (frame["c_iface_6"].dropna() > 0).mean() > 0.5, "the damper acts on the swing ankle"
        assert (frame[["c_iface_1", "c_iface_2", "c_iface_3"]].fillna(0.0) == 0).all().all(), (
            "the stance joints' held coupling is stable (h c / J ≤ MAX_DAMPING_STEP): left explicit"
        )
        table = joint_mode_table(res.actuator_log, res.output_names)
        assert table.residual_rel.max() < JOINT_BALANCE_TOLERANCE
        robot = robot_balance(frame, res.events)
        assert robot["residual_rel"] < ROBOT_BALANCE_TOLERANCE
        coupling = coupling_table(frame, res.actuator_log)
        assert coupling.W_plant.sum() == pytest.approx(robot["W_actuators"], rel=1e-12), "one work, two tables"
        gross = robot["W_pos"] - robot["W_neg"]
        assert abs(coupling.residual.sum()) < COUPLING_RESIDUAL_TOLERANCE * gross
        runs[h] = res
    assert runs[2.5e-4].t_status == pytest.approx(runs[5e-4].t_status, abs=CONVERGED_FALL_TIME)


def test_applied_torque_adds_the_interface_damper() -> None:
    """The torque that acted on the plant with the damper c (ω_k − θ̇): F_k = Γ_k + c_k (ω_k − θ̇_k+1) at the end of
    step k, the trapezoidal mean ½ (F_k−1 + F_k) inside a phase, ½ (Γ_k + F_k) on its first and located last step."""
    rng = np.random.default_rng(3)
    n = 6
    frame = pd.DataFrame({"phase": [0, 0, 0, 0, 1, 1]})
    gamma, c, w, rate = (rng.normal(size=(n, 6)) for _ in range(4))
    c = np.abs(c)
    for i in range(6):
        frame[f"Gamma_{i + 1}"] = gamma[:, i]
        frame[f"c_iface_{i + 1}"] = c[:, i]
        frame[f"omega_iface_{i + 1}"] = w[:, i]
        frame[f"dtheta_{i + 1}"] = rate[:, i]
    out = applied_torque(frame)
    end = gamma[:-1] + c[:-1] * (w[:-1] - rate[1:])
    np.testing.assert_allclose(out[0], 0.5 * (gamma[0] + end[0]))
    np.testing.assert_allclose(out[1], 0.5 * (end[0] + end[1]))
    np.testing.assert_allclose(out[2], 0.5 * (gamma[2] + end[2]))  # located last step
    np.testing.assert_array_equal(out[3], 0.0)  # the impact
    np.testing.assert_allclose(out[4], 0.5 * (gamma[4] + end[4]))
    frame[[f"c_iface_{i + 1}" for i in range(6)]] = 0.0
    np.testing.assert_array_equal(applied_torque(frame), effective_torque(gamma, frame["phase"].to_numpy()))


def _electric_table(
    reference: ReferenceGait, spec: ActuatorSpec, coupling: str = "lookahead"
) -> tuple[pd.DataFrame, object]:
    settings = CoSimSettings(n_steps=1, actuator=spec, gains=Gains(omega_n=60.0), coupling=coupling)
    res = run_cosim(reference, settings)
    assert res.status == "completed", res.reason
    assert _tracking_error(res.timeseries) < TRACKING_TOLERANCE
    table = joint_mode_table(res.actuator_log, res.output_names)
    assert table.residual_rel.max() < JOINT_BALANCE_TOLERANCE
    assert robot_balance(res.timeseries, res.events)["residual_rel"] < ROBOT_BALANCE_TOLERANCE
    return table, res


@needs_fmus
def test_electric_and_a_third_fmu_swap_in(gait2: ReferenceGait, tmp_path: Path) -> None:
    electric, res = _electric_table(gait2, ActuatorSpec("electric"))
    assert {"E_loss_joule", "E_loss_gear", "E_loss_brake"} <= set(electric.columns)
    assert (electric.E_loss > 0).all()
    assert "left_knee.current" in res.timeseries
    third = tmp_path / "ElectricDriveLossy.fmu"
    shutil.copy(ELECTRIC, third)
    other = {kind: {"eta_gear": 0.6, "regen": 1} for kind in ("ankle", "knee", "hip")}
    table, _ = _electric_table(gait2, ActuatorSpec(str(third), parameters=other))
    assert table.E_loss_gear.sum() > electric.E_loss_gear.sum(), "a worse gearbox loses more"
    delayed, _ = _electric_table(gait2, ActuatorSpec("electric"), coupling="delayed")
    assert delayed.E_el.sum() == pytest.approx(electric.E_el.sum(), rel=0.05), "both couplings: one physics"


@needs_fmus
def test_electric_drive_walks_through_the_touchdowns(gait2: ReferenceGait) -> None:
    """The electric drive lags the demand by its current loop, so the new swing foot leaves the ground a
    little late after a touchdown. Before the landing state was levelled onto both feet
    (test_flat_touchdown_leaves_both_feet_on_the_ground) the foot started 1.4 µm below the ground and the
    walk fell at the first touchdown ("heel2 went below the ground")."""
    res = run_cosim(gait2, CoSimSettings(n_steps=2, actuator=ActuatorSpec("electric")))
    assert res.status == "completed", res.reason
    assert res.steps_completed == 2
    table = joint_mode_table(res.actuator_log, res.output_names)
    assert table.residual_rel.max() < JOINT_BALANCE_TOLERANCE
    assert robot_balance(res.timeseries, res.events)["residual_rel"] < ROBOT_BALANCE_TOLERANCE


def test_missing_or_bad_actuator_is_a_status(gait2: ReferenceGait, tmp_path: Path) -> None:
    res = run_cosim(gait2, CoSimSettings(n_steps=1, actuator=ActuatorSpec(str(tmp_path / "none.fmu"))))
    assert res.status == "actuator_failure" and "none.fmu" in res.reason
    with pytest.raises(ActuatorError, match="actuator must be one of"):
        ActuatorSpec("hydraulic").resolve()
    with pytest.raises(ValueError, match=r"CoSimSettings\.h"):
        CoSimSettings(h=0.0)
    for lead in (-1e-3, 0.1, float("nan")):
        with pytest.raises(ValueError, match=r"CoSimSettings\.unlock_lead"):
            CoSimSettings(unlock_lead=lead)
    with pytest.raises(ValueError, match=r"CoSimSettings\.gains"):
        CoSimSettings(h=1e-2, gains=Gains(omega_n=100.0))


# ------------------------------------------------------------------ knee lock and storage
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
    its swing foot lands off flat."""
    beta = float(gait1_knee_locked.theta(np.zeros(1))[0][0, 1])
    walks = {
        latch: run_cosim(
            gait1_knee_locked, CoSimSettings(n_steps=4, actuator=ActuatorSpec("electric"), knee_latch=latch)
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


#: The step-mean torque coupling's h-convergence on the electric gait-1 walk (cosim.master, "Step-mean torque"): halving
#: h from 1 ms moves E_el per metre over 2 steps by less than this (measured 0.02 %; 3.2 % with the end-of-step torque).
STEP_MEAN_H_TOLERANCE = 5e-3
#: ... and the first (tangential) touchdown by less than this (s; measured 0.05 ms, 1.8 ms with the end-of-step torque).
STEP_MEAN_TOUCHDOWN_TOLERANCE = 2e-4
#: ... and the coupling residual Σ_j (W_plant − E_mech) stays below this share of the gross work (measured 0.20 %; 1.2 %
#: with the end-of-step torque).
STEP_MEAN_COUPLING_TOLERANCE = 5e-3


@needs_fmus
def test_step_mean_torque_converges_the_electric_gait1_walk_in_h() -> None:
    """CoSimSettings.step_mean_torque: the plant gets each FMU's mean torque over the step (its impulse, h/2 late under
    Exudyn's trapezoidal rule) and the FMU the rate predicted for when it acts. On gait 1 (A, 0.5 m/s), whose
    tangential landing makes the touchdown time ill-conditioned, halving h then leaves the energy per metre and the
    touchdown where they were; the end-of-step torque with the measured rate moves them at first order, by more than
    ten times as much. The actuators' own work and the plant's agree to the stated share of the gross work."""
    reference = _reference(_optimum(1, "A", "torque"))
    walks = {
        (mean, h): run_cosim(
            reference, CoSimSettings(n_steps=2, h=h, actuator=ActuatorSpec("electric"), step_mean_torque=mean)
        )
        for mean in (True, False)
        for h in (1e-3, 5e-4)
    }
    per_metre, touchdown = {}, {}
    for key, res in walks.items():
        assert res.status == "completed", (key, res.reason)
        per_metre[key] = joint_mode_table(res.actuator_log, res.output_names).E_el.sum() / res.distance_m
        touchdown[key] = float(res.events["t"].iloc[0])
    change = {mean: abs(per_metre[mean, 5e-4] / per_metre[mean, 1e-3] - 1.0) for mean in (True, False)}
    shift = {mean: abs(touchdown[mean, 5e-4] - touchdown[mean, 1e-3]) for mean in (True, False)}
    assert change[True] < STEP_MEAN_H_TOLERANCE and change[False] > 10 * change[True], change
    assert shift[True] < STEP_MEAN_TOUCHDOWN_TOLERANCE and shift[False] > 5 * shift[True], shift
    res = walks[True, 1e-3]
    robot = robot_balance(res.timeseries, res.events)
    assert robot["residual_rel"] < ROBOT_BALANCE_TOLERANCE
    residual = coupling_table(res.timeseries, res.actuator_log).residual.sum()
    assert abs(residual) < STEP_MEAN_COUPLING_TOLERANCE * (robot["W_pos"] - robot["W_neg"])


# ------------------------------------------------------------------ gait 3 (double support)
@pytest.fixture(scope="module")
def gait3() -> ReferenceGait:
    """A gait-3 optimum (heel strike, double support, toe impact, single support), case A, 1.2 m/s."""
    from studies.gait.cases import CaseOptions
    from studies.gait.optimize import OptimizerSettings, optimize_gait

    result = optimize_gait(3, 1.2, CaseOptions("A"), "torque", OptimizerSettings(starts=1, hops=0))
    assert result.ok, result.message
    return ReferenceGait.from_trajectory(result.trajectory, result.step_length, label="gait 3 A")


#: The optimum's rear-toe reaction reaches the friction cone at the toe impact (an active constraint,
#: |R2x|/R2y = μ); the walk's held torques move it by O(h): measured 0.19 % over μ at h = 1 ms, 0.07 % at 0.5 ms.
ACTIVE_CONE_EXCESS = 5e-3
#: One communication step at the default settings (s): the toe impact is located within the step it falls in.
STEP = CoSimSettings().h


def test_ideal_actuator_walks_a_gait3_step(gait3: ReferenceGait) -> None:
    """The walk starts in double support from the optimum's state after the heel strike, follows the
    double-support reference (feed-forward (3.15)–(3.20) with annex D's R2x, feedback on the free motions of
    the closed chain), then single support after the toe impact, and ends at the next heel strike."""
    assert gait3.double is not None and 0 < gait3.double_time < gait3.step_time
    res = run_cosim(gait3, CoSimSettings(n_steps=1, check_contacts=False))
    assert res.status == "completed", res.reason
    assert list(res.events["kind"]) == ["toe", "heel"]
    assert res.timeseries.groupby("phase")["support"].first().tolist() == ["double", "single"]
    assert res.events["t"].iloc[0] == pytest.approx(gait3.double_time, abs=STEP)
    assert _tracking_error(res.timeseries) < TRACKING_TOLERANCE
    assert res.distance_m == pytest.approx(gait3.step_length, rel=0.02)
    assert robot_balance(res.timeseries, res.events)["residual_rel"] < ROBOT_BALANCE_TOLERANCE
    # With the contact checks on, the walk may stop at the toe impact: the rear toe sits on its friction cone.
    checked = run_cosim(gait3, CoSimSettings(n_steps=1))
    assert checked.status in ("completed", "slip"), checked.reason
    if checked.status == "slip":
        assert checked.t_status == pytest.approx(gait3.double_time, abs=STEP)
        last = checked.timeseries.iloc[-1]
        assert abs(last["R2x"]) / last["R2y"] < HYDROID.mu * (1 + ACTIVE_CONE_EXCESS)


#: As ERROR_DYNAMICS_TOLERANCE, in gait 3's double support at h = 0.25 ms (ω_n h = 0.0075; measured 7.2 %; at 1 ms the
#: sample-and-hold of the 56 ms phase alone leaves 17 %).
DOUBLE_SUPPORT_ERROR_TOLERANCE = 0.10


def test_double_support_tracking_error_follows_the_designed_dynamics(gait3: ReferenceGait, monkeypatch) -> None:
    """Computed torque in double support (cosim.master.Controller): the gait-3 walk started with its rates 0.1 rad/s
    off the optimum's along a free motion of the closed chain (rear toe held, front heel a pivot) has, in every
    joint, the error e(t) = ė0 t exp(−ω_n t) of the critically damped design (ideal actuator, checks off). Without
    the inverse dynamics at the measured state (annex D's split of the load included) it deviates (measured 26 %)."""
    q0 = gait3.initial_state()[0]
    free = np.linalg.svd(Biped().jacobian("toe2", q0[None], "double")[0])[2][2:]  # (5, 7): J_toe2 N = 0
    kick = 0.1 * free[0] / np.abs(free[0]).max()
    start = ReferenceGait.initial_state
    monkeypatch.setattr(ReferenceGait, "initial_state", lambda self: (start(self)[0], start(self)[1] + kick))
    theta_kick = theta_of(kick[None])[0]
    deviation = {}
    for computed in (True, False):
        settings = CoSimSettings(n_steps=1, h=2.5e-4, computed_torque=computed, check_contacts=False, zmp_guard=None)
        frame = run_cosim(gait3, settings).timeseries
        double = frame[frame["support"] == "double"]
        t = double["t"].to_numpy()
        error = double[[f"theta_{i}" for i in range(1, 7)]].to_numpy()
        error -= double[[f"theta_ref_{i}" for i in range(1, 7)]].to_numpy()
        designed = theta_kick[None, :] * (t * np.exp(-settings.gains.omega_n * t))[:, None]
        deviation[computed] = float(np.max(np.abs(error - designed)) / np.max(np.abs(designed)))
    assert deviation[True] < DOUBLE_SUPPORT_ERROR_TOLERANCE, deviation
    assert deviation[False] > 2 * DOUBLE_SUPPORT_ERROR_TOLERANCE, deviation


# ------------------------------------------------------------------ falls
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


# ------------------------------------------------------------------ CLI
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
    args = ["cosim", "--result", str(gait_dir), "--actuator", "ieha", "--steps", "1", "--out", str(out)]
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
@pytest.mark.parametrize("fmu", [IEHA, ELECTRIC])
def test_lookahead_rollback_equals_a_direct_short_step(fmu: Path) -> None:
    """The look-ahead coupling redoes a step cut by an impact: save, step h, restore, step τ must equal
    stepping τ directly (bit for bit: the FMU state is copied, fmus/README.md)."""
    from cosim.actuators import FMUActuator

    rng = np.random.default_rng(11)
    a, b = FMUActuator(fmu, "left_knee", {}), FMUActuator(fmu, "left_knee", {})
    try:
        t, h = 0.0, 1e-3
        for _ in range(50):
            inputs = (float(rng.uniform(-30, 30)), float(rng.uniform(-2, 2)), float(rng.uniform(-0.5, 0.5)), 0)
            tau = float(rng.uniform(0.1, 1.0)) * h
            a.set_inputs(*inputs)
            a.save_state()
            a.step(t, h, 0.0)
            a.restore_state()
            a.set_inputs(*inputs)
            a.step(t, tau, 0.0)
            b.set_inputs(*inputs)
            b.step(t, tau, 0.0)
            t += tau
        np.testing.assert_array_equal(a.outputs(), b.outputs())
    finally:
        a.close()
        b.close()


@needs_fmus
def test_build_digest_follows_the_fmu_content_not_its_zip_dates(tmp_path: Path) -> None:
    """The study runner keys walks by cosim.actuators.build_digest: an FMU rebuilt from changed sources re-runs its
    walks, one re-packed with the same content (new zip dates) does not."""
    import time
    import zipfile

    from cosim.actuators import build_digest

    def repack(dest: Path, change: bytes = b"") -> Path:
        with zipfile.ZipFile(ELECTRIC) as src, zipfile.ZipFile(dest, "w") as out:
            for info in src.infolist():
                data = src.read(info.filename)
                if info.filename == "modelDescription.xml":
                    data += change
                out.writestr(zipfile.ZipInfo(info.filename, date_time=time.localtime()[:6]), data)
        return dest

    same = repack(tmp_path / "same.fmu")
    changed = repack(tmp_path / "changed.fmu", b"<!-- changed -->")
    assert build_digest([str(same)]) != build_digest([str(changed)])
    time.sleep(1.1)  # another zip date
    again = repack(tmp_path / "again.fmu")
    assert _digest_of(again) == _digest_of(same)
    assert build_digest(["ideal"]) == build_digest(["ideal"])
    assert build_digest(["ideal", "electric"]) != build_digest(["ideal", "ieha"])
    presets = tmp_path / "presets.toml"
    presets.write_text("# another sizing\n")
    assert build_digest(["electric"], presets) != build_digest(["electric"])


def _digest_of(path: Path) -> str:
    from cosim.actuators import _fmu_digest

    stat = path.stat()
    return _fmu_digest(path.resolve(), stat.st_mtime_ns, stat.st_size)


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


def test_balance_failure_names_the_row_that_does_not_close() -> None:
    """The study report's physics check of a walk (issue #9): the issue's tolerances, per joint × mode and robot."""
    good = {
        "joints": [{"joint": "left_knee", "working_mode": "storage", "residual_rel": 1e-12}],
        "robot": {"residual_rel": 3e-3},
    }
    assert balance_failure(good) == ""
    bad_joint = {
        **good,
        "joints": [*good["joints"], {"joint": "right_hip", "working_mode": "normal", "residual_rel": 2e-6}],
    }
    assert "right_hip (normal)" in balance_failure(bad_joint) and "> 1e-06" in balance_failure(bad_joint)
    assert "robot energy balance" in balance_failure({**good, "robot": {"residual_rel": 2e-2}})
    assert "robot energy balance" in balance_failure({**good, "robot": {}}), "a missing residual is not a pass"


def test_support_leg_spring_engagement_is_booked_in_the_robot_balance() -> None:
    """Case B1 (a spring on the support ankle only): at every leg exchange the spring is released with its
    deflection and engaged on the new stance ankle at its angle, so the stored energy (3.23) jumps. The robot
    balance books that as E_spring_switch, the jumps of ½ K (θ1 − θ0)², and then closes; without it the
    residual is the jumps themselves."""
    from studies.gait.cases import CaseOptions
    from studies.gait.optimize import OptimizerSettings, optimize_gait

    result = optimize_gait(2, 0.5, CaseOptions("B1", joint="ankle"), "torque", OptimizerSettings(**PLAIN_TWO_STARTS))
    assert result.ok, result.message
    reference = _reference(result)
    K = reference.springs[0]
    assert K > 0 and not any(reference.springs[1:]), reference.springs
    res = run_cosim(reference, CoSimSettings(n_steps=3))
    assert res.status == "completed", res.reason
    frame = res.timeseries
    robot = robot_balance(frame, res.events)
    assert robot["residual_rel"] < ROBOT_BALANCE_TOLERANCE
    theta0 = reference.spring_model().theta0[0]
    stored = 0.5 * K * (frame["theta_1"].to_numpy() - theta0) ** 2
    np.testing.assert_allclose(frame["E_springs"], stored, rtol=1e-12, atol=1e-12)
    boundary = np.flatnonzero(frame["phase"].to_numpy()[1:] != frame["phase"].to_numpy()[:-1])
    jumps = stored[boundary + 1] - stored[boundary]
    assert len(boundary) >= 2 and robot["E_spring_switch"] == pytest.approx(jumps.sum(), rel=1e-12)
    assert abs(robot["E_spring_switch"]) > 10 * abs(robot["residual"]), "the term is what closes the balance"


def _assert_exchanges_are_booked(frame: pd.DataFrame, events: pd.DataFrame) -> None:
    """Across every exchange with a recorded post-impact row, the jump of E_robot is what the events book: the
    levelling of the touchdown state (E_level) minus the kinetic energy of each impact at that instant, to 1e-9 of the
    robot's energy (about 380 J; measured 1.9e-7 J: the next phase's start state against the impact's, rounding)."""
    t = frame["t"].to_numpy()
    energy = frame["E_robot"].to_numpy()
    instant = np.concatenate([[0], np.cumsum(np.diff(events["t"].to_numpy()) > 1e-12)])  # events of one instant
    for _, group in events.groupby(instant):
        t_e = float(group["t"].iloc[0])
        rows = np.flatnonzero(np.abs(t - t_e) <= 1e-12)  # the pre-impact sample, then the phases that start there
        if rows.size < 2:  # the walk ended there: no post-impact row
            continue
        booked = float((group["E_level"] - (group["ke_minus"] - group["ke_plus"])).sum())
        jump = energy[rows[-1]] - energy[rows[0]]
        assert jump == pytest.approx(booked, abs=1e-9 * abs(energy[rows[0]])), (t_e, list(group["kind"]))


def test_gait1_lands_at_rest_by_the_tangential_touchdown() -> None:
    """Gait 1 lands with zero foot velocity ((4.9), model.md §5): the foot meets the ground tangentially, and a walk
    that tracks it to 1e-5 rad skims 1e-6 m above the ground without crossing it. The co-simulation looks for the
    tangential touchdown (CoSimSettings.tangential_touchdown) for such references only; the first landing is then
    an impact without impulse (−0.03 N·s measured, within CoSimSettings.impulse_tolerance), and the walk goes on."""
    from cosim.master import _lands_at_rest

    reference = _reference(_optimum(1, "A", "torque"))
    assert _lands_at_rest(reference)
    res = run_cosim(reference, CoSimSettings(n_steps=2))
    assert res.status == "completed", res.reason
    settings = CoSimSettings()
    touchdowns = res.events["t"].to_numpy()
    assert len(touchdowns) == 2
    assert abs(touchdowns[0] - reference.step_time) < 2 * settings.h, "it lands when the reference does"
    first = res.events["impulse"].iloc[0]  # by label: I2x, I2y, M2 of the landing foot
    assert abs(first["I2y"]) <= settings.impulse_tolerance, ("the first landing is without impact", first)
    # (later landings come with the walk's own tracking errors and may be small impacts: 0.36 N·s measured)
    robot = robot_balance(res.timeseries, res.events)
    assert robot["residual_rel"] < ROBOT_BALANCE_TOLERANCE
    _assert_exchanges_are_booked(res.timeseries, res.events)
    missed = run_cosim(reference, CoSimSettings(n_steps=2, tangential_touchdown=0.0))
    assert missed.status != "completed" and missed.t_status > reference.step_time + 2 * settings.h, (
        "without it the foot passes its landing"
    )


def test_a_gait2_reference_does_not_land_at_rest(gait2: ReferenceGait) -> None:
    from cosim.master import _lands_at_rest

    assert not _lands_at_rest(gait2)


def test_a_leaving_toe_that_comes_back_is_held_by_the_ground() -> None:
    """Gait 1's old stance foot leaves at zero velocity ((4.9)); behind the electric drive's lag its toe comes back
    below the ground a few ms after the exchange. With the rear-toe contact (default) the ground holds it: a
    ``"rear_toe"`` impact that leaves toe 2 at rest and creates no energy, the step held on its timeline, and the
    walk goes on (measured at 0.2 m/s: 4 steps, a contact after every exchange). The robot's balance closes with
    those impacts. Without the contact the same walk falls at the first one."""
    reference = _reference(_optimum(1, "A", "torque", speed=0.2))
    electric = ActuatorSpec("electric")
    res = run_cosim(reference, CoSimSettings(n_steps=4, actuator=electric))
    assert res.status == "completed", res.reason
    contacts = res.events[res.events["kind"] == "rear_toe"]
    assert len(contacts) >= 1 and (res.events["kind"] == "flat").sum() == 4
    biped = Biped()
    for _, row in contacts.iterrows():
        toe = biped.jacobian("toe2", row["q_minus"]) @ row["dq_plus"]
        assert np.max(np.abs(toe)) < 1e-10 and row["ke_plus"] <= row["ke_minus"] * (1 + 1e-12)
    held = res.timeseries["R2y"].notna()
    assert held.any() and (res.timeseries.loc[held, "support"] == "single").all()
    assert robot_balance(res.timeseries, res.events)["residual_rel"] < ROBOT_BALANCE_TOLERANCE
    off = run_cosim(reference, CoSimSettings(n_steps=4, actuator=electric, rear_toe_contact=False))
    assert off.status == "fall" and "toe2 went below the ground" in off.reason
    assert off.t_status == pytest.approx(float(contacts["t"].iloc[0]), abs=2e-3)


def test_a_held_toe_that_leaves_its_friction_cone_slides_and_the_walk_goes_on() -> None:
    """The gait-1 optimum at 0.9 m/s with the electric drive: after every exchange the old stance toe is held, and its
    reaction leaves the friction cone (4.19) within the first ms (|R2x|/R2y ≈ 1.1 against μ = 0.9). With the sliding
    rear toe (default) it slides with Coulomb friction μ R2y, the force of each step from the normal reaction at its
    start, and stops or lets go; the walk completes 4 steps, the friction work (≤ 0, micro-joules for a slide of
    micrometres) is booked in the robot balance, which closes. Without sliding the same walk stops there as a slip."""
    reference = _reference(_optimum(1, "A", "torque", speed=0.9))
    electric = ActuatorSpec("electric")
    res = run_cosim(reference, CoSimSettings(n_steps=4, actuator=electric))
    assert res.status == "completed", res.reason
    frame = res.timeseries
    robot = robot_balance(frame, res.events)
    assert robot["W_friction"] < 0.0 and robot["residual_rel"] < ROBOT_BALANCE_TOLERANCE
    assert robot["W_friction"] == pytest.approx(frame["W_friction"].iloc[-1] - frame["W_friction"].iloc[0], abs=0)
    _assert_exchanges_are_booked(frame, res.events)
    sliding = frame["W_friction"].diff().fillna(0.0) != 0.0  # the samples a slide moved the toe to
    assert sliding.any()
    # In a sliding phase the force held from each sample on is μ R2y there; the first sample's is the held toe's last
    # normal reaction, from which the slide starts, and the last (where it stops or lets go) repeats the one before.
    slides = frame[frame["phase"].isin(frame.loc[sliding, "phase"])]
    inner = (slides.groupby("phase").cumcount() > 0) & (slides.groupby("phase").cumcount(ascending=False) > 0)
    later = slides[inner]
    assert len(later) >= 3
    np.testing.assert_allclose(later["R2x"].abs(), HYDROID.mu * later["R2y"].clip(lower=0.0), rtol=1e-12, atol=1e-12)
    stick = run_cosim(reference, CoSimSettings(n_steps=4, actuator=electric, rear_toe_sliding=False))
    assert stick.status == "slip" and "rear-toe contact" in stick.reason and stick.steps_completed == 1


def test_a_toe_that_comes_back_while_sliding_slides_through_its_impact() -> None:
    """Gait 1, case B2 (identical knee springs) at 0.6 m/s, electric drive: in every step the old stance toe slides,
    its normal reaction chatters down to 0 at one sample (a release), and the toe comes back onto the ground at
    once, still sliding at about 0.15 m/s. The no-slip impact would stop it with an impulse outside the friction
    cone (4.21) (it stopped 7 chapter-5 gait-1 walks there); the toe slides through the impact instead, its impulse
    on the cone's edge (I2x = c I2y, c = ±μ), and the walk completes 4 steps with its balance closed.

    The walk uses the coupling before the step-mean torque (``step_mean_torque=False``): this sequence of events
    arises with it at h = 1 ms. With the default coupling no chapter-5 gait-1 walk takes a sliding impact (52 walks of
    the B cases and A at 0.2–1.1 m/s scanned on 2026-12-15), and this one stops in its second step at the ZMP limit,
    as it does with the old coupling at h = 0.5 and 0.25 ms; the impact itself is tested in ``tests/test_impacts.py``
    and ``tests/test_exudyn_simulation.py``."""
    reference = _reference(_optimum(1, "B2", "torque", speed=0.6, joint="knee"))
    res = run_cosim(reference, CoSimSettings(n_steps=4, actuator=ActuatorSpec("electric"), step_mean_torque=False))
    assert res.status == "completed", res.reason
    robot = robot_balance(res.timeseries, res.events)
    assert robot["residual_rel"] < ROBOT_BALANCE_TOLERANCE
    biped, mu = Biped(), HYDROID.mu
    toe = [e for e in res.events.itertuples() if "I2x_toe" in e.impulse]
    sliding = [e for e in toe if 0 < mu * e.impulse["I2y_toe"] == abs(e.impulse["I2x_toe"])]
    assert len(sliding) >= 3
    for e in sliding:
        assert e.ke_plus <= e.ke_minus
        stick = biped.impact("rear_toe", e.q_minus, e.dq_minus)  # what the no-slip contact would have needed
        assert stick.component("I2y_toe") > CoSimSettings().impulse_tolerance
        assert abs(stick.component("I2x_toe")) > mu * stick.component("I2y_toe")


def test_a_leaving_foot_that_comes_back_from_a_few_micrometres_is_no_touchdown() -> None:
    """Gait 1, case C1 (knee locked) at 0.2 m/s, electric drive: the old stance foot leaves the ground flat and at
    rest (4.9), rises a few µm and comes back onto its toe 1.6 ms after the exchange. Armed at 1 µm, that counted as
    the next touchdown: a second step 1.6 ms long, whose knee-locked impact gave a normal impulse of −2.6 N·s (4.21)
    and stopped the walk. A point has now left the ground only once 0.1 mm high (EVENT_ARM_HEIGHT); below it the
    toe's return is a rear-toe contact, and the walk completes 4 steps of the optimum's length."""
    reference = _reference(_optimum(1, "C1", "torque", speed=0.2))
    res = run_cosim(reference, CoSimSettings(n_steps=4, actuator=ActuatorSpec("electric")))
    assert res.status == "completed", res.reason
    steps = res.timeseries.groupby("step")["t"].min().diff().dropna()
    np.testing.assert_allclose(steps, reference.step_time, rtol=0.01)
    assert robot_balance(res.timeseries, res.events)["residual_rel"] < ROBOT_BALANCE_TOLERANCE


def test_impacts_at_the_walks_last_instant_count_only_with_their_post_impact_row() -> None:
    """A walk that ends at its last touchdown records no post-impact row, so the impacts of that instant are not in
    its energy change and not in the balance: there may be two (a flat touchdown, then the rear-toe impact of the
    old stance toe the ground catches). With the post-impact row recorded, they count."""
    n = 4
    frame = pd.DataFrame({"t": [0.0, 0.001, 0.002, 0.002], "phase": [0, 0, 0, 1], "E_robot": [10.0, 10.0, 10.0, 7.0]})
    for i in range(1, 7):
        frame[f"theta_{i}"] = 0.0
        frame[f"Gamma_{i}"] = 0.0
    events = pd.DataFrame({"t": [0.002, 0.002], "ke_minus": [5.0, 3.0], "ke_plus": [3.0, 2.0]})
    with_row = robot_balance(frame, events)
    assert with_row["E_impact_loss"] == 3.0 and with_row["residual"] == 0.0
    without_row = robot_balance(frame.iloc[: n - 1], events)
    assert without_row["E_impact_loss"] == 0.0 and without_row["residual"] == 0.0


def test_the_zmp_guard_also_holds_the_torques_the_drive_delivers() -> None:
    """Gait 1, case B1-ankle at 0.7 m/s, electric drive. At each exchange every demand jumps and the drive delivers
    only part of a jump over the first 1 ms step, so the ZMP that the guard kept inside with the demands comes out
    past the heel with the torques that act, and the walk stops at its first sample. The guard also checks the
    delivered torques (the look-ahead step tells them) and corrects the stance ankle's demand by what its drive
    misses: the walk completes 4 steps, its ZMP inside the foot at every sample, its balance closed. (Until the
    step-mean torque coupling this test walked B1-ankle at 0.5 m/s, which completed at h = 1 ms only: at 0.25 ms
    it fell mid-swing, and with the step-mean torque it stops 0.03 mm past the heel early in its second step.)"""
    reference = _reference(_optimum(1, "B1", "torque", speed=0.7, joint="ankle"))
    electric = ActuatorSpec("electric")
    res = run_cosim(reference, CoSimSettings(n_steps=4, actuator=electric))
    assert res.status == "completed", res.reason
    frame = res.timeseries
    single = frame[frame["support"] == "single"]
    assert single["zmp"].between(-HYDROID.l_p, HYDROID.toe_length).all()
    assert robot_balance(frame, res.events)["residual_rel"] < ROBOT_BALANCE_TOLERANCE
    demands_only = run_cosim(reference, CoSimSettings(n_steps=4, actuator=electric, zmp_guard_delivered=False))
    assert demands_only.status == "zmp" and demands_only.steps_completed == 1, demands_only.reason
    first = demands_only.timeseries.iloc[-1]
    assert first["t_rel"] == 0.0 and first["zmp"] < -HYDROID.l_p, "at the first sample after the exchange"
