"""The actuator FMUs in the walk (cosim.actuators, cosim.coupling): roles, the IEHA and the electric drive, the
interface damper, the step-mean torque's convergence in h, the look-ahead rollback, the build digest.

The gaits come from the optimiser at test time (a few seconds each), never from pinned numbers.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cosim import ActuatorSpec, CoSimSettings, Gains, ReferenceGait, run_cosim
from cosim.actuators import PHYSICAL_JOINTS, ActuatorError, role_of, working_modes
from cosim.energy import (
    JOINT_BALANCE_TOLERANCE,
    ROBOT_BALANCE_TOLERANCE,
    coupling_table,
    joint_mode_table,
    periodic_cycle,
    robot_balance,
    step_table,
)
from cosim.master import STATUSES
from tests.cosim_helpers import (
    ELECTRIC,
    IEHA,
    TRACKING_TOLERANCE,
    _optimum,
    _reference,
    _tracking_error,
    gait2_reference,
    needs_fmus,
)


@pytest.fixture(scope="module")
def gait2() -> ReferenceGait:
    return gait2_reference()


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
    reason="sized from the gait (CoSimSettings.sizing = 'gait', fmus/README.md 'Sizing from a gait') the all-IEHA "
    "walk of this optimum lands its first step 3 ms early and falls in the second (t = 0.615 s at h = 1 and 0.5 ms, "
    "toe first, q_p2 = -0.069 rad): its swing ankle, asked 0.1 N.m against a 0.13 N.m seal friction, is 3 mrad off at "
    "the touchdown, the new stance leg leaves the impact 0.8 rad/s off at the knee, and the feedback then asks the "
    "stance knee and ankle for -47 and -42 N.m against their 4.7 and 16.6 N.m clamps (relief x D_a). With Table 3.2's "
    "presets the walk falls at 0.125 s (the swing ankle asked 0.1-0.8 N.m against its 1.57 N.m seal friction)",
)
def test_ieha_walks_and_halving_h_keeps_the_energy_per_metre(gait2: ReferenceGait) -> None:
    per_metre = []
    for h in (1e-3, 5e-4):
        res = run_cosim(gait2, CoSimSettings(n_steps=2, h=h, actuator=ActuatorSpec("ieha"), sizing="gait"))
        assert res.status == "completed", res.reason
        table = joint_mode_table(res.actuator_log, res.output_names)
        per_metre.append(table.E_el.sum() / res.distance_m)
    assert per_metre[1] == pytest.approx(per_metre[0], rel=1e-2)


#: The rocking landing's all-IEHA walk: its coupling residual Σ_j (W_plant − E_mech) over the gross plant work, first
#: order in h (measured 0.66 % at h = 1 ms, 0.33 % at 0.5 ms).
ROCKING_COUPLING_RESIDUAL = 1e-2


@needs_fmus
@pytest.mark.slow
def test_ieha_at_every_joint_walks_two_steps_with_the_rocking_landing(gait2: ReferenceGait) -> None:
    """Issue #27: the walk of the strict xfail above, with CoSimSettings.rocking_landing: its second touchdown, toe
    first and off flat, is held on the toe and rocks onto the sole, and the walk completes 2 steps at h = 1 and 0.5 ms
    with every balance closed and the coupling residual halving with h (measured 41.67 and 41.64 J/m)."""
    residual = {}
    for h in (1e-3, 5e-4):
        settings = CoSimSettings(n_steps=2, h=h, actuator=ActuatorSpec("ieha"), sizing="gait", rocking_landing=True)
        res = run_cosim(gait2, settings)
        assert res.status == "completed", (res.status, res.reason, res.t_status)
        assert list(res.events["kind"]) == ["flat", "landing_toe", "flat"]
        table = joint_mode_table(res.actuator_log, res.output_names)
        assert table.residual_rel.max() < JOINT_BALANCE_TOLERANCE
        robot = robot_balance(res.timeseries, res.events)
        assert robot["residual_rel"] < ROBOT_BALANCE_TOLERANCE
        coupling = coupling_table(res.timeseries, res.actuator_log)
        residual[h] = abs(coupling.residual.sum()) / (robot["W_pos"] - robot["W_neg"])
        assert residual[h] < ROCKING_COUPLING_RESIDUAL
    assert residual[5e-4] < 0.6 * residual[1e-3], residual


#: Issue #27: the all-IEHA walk sized from the gait stops 0.09 s into its second step at h = 1 ms and 0.5 ms alike
#: (t = 0.6149 s and 0.6151 s measured): its stop is the actuator's, converged in h to within this (s).
SIZED_STOP_AGREEMENT = 5e-3


@needs_fmus
@pytest.mark.slow
def test_ieha_sized_from_the_gait_walks_a_step_at_every_joint(gait2: ReferenceGait) -> None:
    """Issue #27: sized from the gait (the swing ankle's seal friction 0.13 N.m instead of Table 3.2's 1.57) the IEHA
    at all six joints lands the first step at h = 1 ms, where the table presets fall at 0.125 s, with every balance
    closed; the stop in the second step is the same at h = 0.5 ms (the strict xfail above says why it stops)."""
    stops = []
    for h in (1e-3, 5e-4):
        res = run_cosim(gait2, CoSimSettings(n_steps=4, h=h, actuator=ActuatorSpec("ieha"), sizing="gait"))
        assert res.steps_completed >= 1, (res.status, res.reason, res.t_status)
        table = joint_mode_table(res.actuator_log, res.output_names)
        assert table.residual_rel.max() < JOINT_BALANCE_TOLERANCE
        assert robot_balance(res.timeseries, res.events)["residual_rel"] < ROBOT_BALANCE_TOLERANCE
        knee = res.settings.actuator.parameters["knee"]
        assert knee["T_coulomb"] < 0.05 * 1.08, "the knee's seal friction scaled down with its size"
        stops.append(res.t_status)
    assert stops[1] == pytest.approx(stops[0], abs=SIZED_STOP_AGREEMENT)


@needs_fmus
@pytest.mark.slow
def test_ieha_sized_from_the_gait_at_every_joint_walks_four_steps() -> None:
    """Issue #27: the C_hex optimum of gait 2, case A, at 0.4 m/s (the reduced chapter-7 study's: one space-filling
    start, 21 grid points) walks 4 steps at h = 1 ms with the IEHA at all six joints sized from it, every balance
    closed: the first all-IEHA walk that completes. Measured: 46.4 J/m, joint balances 1.4e-14, robot 2.8e-5. It is
    marginal: at h = 0.5 ms its first swing foot lands toe first (t = 0.589 s), and the 0.5 m/s optima do not walk
    (the strict xfail above)."""
    from studies.gait.cases import CaseOptions
    from studies.gait.optimize import OptimizerSettings, optimize_gait

    settings = OptimizerSettings(starts=1, design="space-filling", seed=0, hops=0, n_grid=21)
    result = optimize_gait(2, 0.4, CaseOptions("A"), "hydraulic", settings)
    assert result.ok, result.message
    res = run_cosim(_reference(result), CoSimSettings(n_steps=4, actuator=ActuatorSpec("ieha"), sizing="gait"))
    assert res.status == "completed", (res.status, res.reason, res.t_status)
    table = joint_mode_table(res.actuator_log, res.output_names)
    assert set(table.joint) == set(PHYSICAL_JOINTS)
    assert table.residual_rel.max() < JOINT_BALANCE_TOLERANCE
    assert robot_balance(res.timeseries, res.events)["residual_rel"] < ROBOT_BALANCE_TOLERANCE
    ankle = res.settings.actuator.parameters["ankle"]
    assert ankle["tau_direction"] == 0.0 and ankle["side_hold_time"] == 0.0, "the swing ankle: neither (fmus/sizing.py)"


#: The swing ankle's friction lead (fmus/ieha/variables.toml ``friction_lead``) with which the acceptance walk
#: completes: a value fitted on that optimum (h = 1 ms: 5 ms 1 step, 5.5 ms 3, 6 ms 4, 6.5 and 7 ms 1), not the
#: sizing's default.
ACCEPTANCE_ANKLE_LEAD = 6e-3


@needs_fmus
@pytest.mark.slow
def test_the_acceptance_walk_completes_with_the_ankles_friction_lead() -> None:
    """Issue #27's acceptance walk, ``hydroid cosim --gait 2 --speed 0.5 --actuator ieha --steps 4`` (its own default
    search, T = 0.477 s; the IEHA at every joint sized from the gait), at h = 1 ms: sized as the CLI does it lands its
    first step 2.4 ms early toe first (t = 0.474 s, the swing ankle 11 mrad off: its hydraulic torque reverses with the
    seal friction an S2 passage after the foot does). With the ankle's friction compensated at the rate predicted
    6 ms ahead it completes 4 steps with every balance closed (measured 44.7 J/m, joint balances 1.2e-14, robot
    6.8e-5; also at h = 0.5 ms). The lead is fitted on this optimum and is not the sizing's: it makes the reduced
    chapter-7 A optimum at 0.4 m/s, which walks without it, fall in step 3."""
    from studies.gait.cases import CaseOptions
    from studies.gait.optimize import OptimizerSettings, optimize_gait
    from studies.gait.search import DEFAULT_HOPS, DEFAULT_STARTS

    result = optimize_gait(
        2, 0.5, CaseOptions("A"), "torque", OptimizerSettings(starts=DEFAULT_STARTS, hops=DEFAULT_HOPS)
    )
    assert result.ok, result.message
    reference = _reference(result)
    sized = run_cosim(reference, CoSimSettings(n_steps=4, actuator=ActuatorSpec("ieha"), sizing="gait"))
    assert sized.status != "completed"
    lead = ActuatorSpec("ieha", parameters={"ankle": {"friction_lead": ACCEPTANCE_ANKLE_LEAD}})
    res = run_cosim(reference, CoSimSettings(n_steps=4, actuator=lead, sizing="gait"))
    assert res.status == "completed", (res.status, res.reason, res.t_status)
    table = joint_mode_table(res.actuator_log, res.output_names)
    assert set(table.joint) == set(PHYSICAL_JOINTS)
    assert table.residual_rel.max() < JOINT_BALANCE_TOLERANCE
    assert robot_balance(res.timeseries, res.events)["residual_rel"] < ROBOT_BALANCE_TOLERANCE


#: IEHA knees sized from the gait, ideal ankles and hips (the chapter-7 studies' actuators).
SIZED_KNEES = ActuatorSpec("ieha", joints={"ankle": "ideal", "hip": "ideal"})


@needs_fmus
@pytest.mark.slow
def test_sized_ieha_knees_walk_the_gait_with_their_side_hold(gait2: ReferenceGait) -> None:
    """Issue #27: the gait-2 optimum walks 4 steps with IEHA knees sized from the gait, every balance closed. The swing
    knee's side hold (fmus/sizing.py ``side_hold_time``) carries it through the small sign changes of its demand at the
    end of the swing; without it the knee passes S2 into S3 there, lands the foot off the plan, and the new stance
    knee, asked up to 64 N·m by the feedback against its 4.7 N·m clamp, lets the walk fall in step 2 (t = 0.787 s)."""
    res = run_cosim(gait2, CoSimSettings(n_steps=4, actuator=SIZED_KNEES, sizing="gait"))
    assert res.status == "completed", (res.status, res.reason, res.t_status)
    table = joint_mode_table(res.actuator_log, res.output_names)
    assert table.residual_rel.max() < JOINT_BALANCE_TOLERANCE
    assert robot_balance(res.timeseries, res.events)["residual_rel"] < ROBOT_BALANCE_TOLERANCE
    # The periodic cycle's E/m in parts (the IEHA knees' loss kinds, the ideal joints' work): they add up to it.
    cycle = periodic_cycle(step_table(res.timeseries, res.completed))
    parts = cycle["periodic_parts_J_per_m"]
    assert cycle["periodic"] and {"E_mech", "E_loss_motor", "E_loss_pump", "E_loss_valve"} <= set(parts)
    assert sum(parts.values()) == pytest.approx(cycle["periodic_energy_per_metre_J_per_m"], rel=JOINT_BALANCE_TOLERANCE)
    assert abs(parts["E_loss_other"]) <= JOINT_BALANCE_TOLERANCE * cycle["periodic_energy_per_metre_J_per_m"]
    without = run_cosim(
        gait2,
        CoSimSettings(
            n_steps=2,
            actuator=ActuatorSpec("ieha", parameters={"knee": {"side_hold_time": 0.0}}, joints=SIZED_KNEES.joints),
            sizing="gait",
        ),
    )
    assert without.status != "completed"


@needs_fmus
@pytest.mark.slow
def test_gait3_walks_with_sized_ieha_knees() -> None:
    """Issue #27: the gait-3 optimum (case A, C_Γ, 0.5 m/s; about a minute to optimise) walks 4 steps with IEHA knees
    sized from it, every balance closed. Its swing knee, extending at about 2 rad/s and asked −1.5 to −5.6 N·m, used to
    cycle S1 ↔ S3 every ~20 ms and the heel struck with a negative impulse (fmus/README.md, "Sizing from a gait"):
    the side hold and the wrong-side pilot flow keep it on S3. Without the hold it stops at that heel strike."""
    reference = _reference(_optimum(3, "A", "torque"))
    res = run_cosim(reference, CoSimSettings(n_steps=4, actuator=SIZED_KNEES, sizing="gait"))
    assert res.status == "completed", (res.status, res.reason, res.t_status)
    table = joint_mode_table(res.actuator_log, res.output_names)
    assert table.residual_rel.max() < JOINT_BALANCE_TOLERANCE
    assert robot_balance(res.timeseries, res.events)["residual_rel"] < ROBOT_BALANCE_TOLERANCE
    spec = ActuatorSpec("ieha", parameters={"knee": {"side_hold_time": 0.0}}, joints=SIZED_KNEES.joints)
    without = run_cosim(reference, CoSimSettings(n_steps=4, actuator=spec, sizing="gait"))
    assert without.status == "impact", (without.status, without.reason)


#: The interface damper (cosim.interface_damping) on the all-IEHA walk: the fall is the actuator's, not the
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


#: The step-mean torque coupling's h-convergence on the electric gait-1 walk (cosim.fmu_stepping): halving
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


@needs_fmus
@pytest.mark.parametrize("actuator", ["ieha", "electric", "sea"])
def test_the_fmus_own_rate_sensitivity_is_the_interface_dampers_probe(actuator: str) -> None:
    """cosim.actuators.RATE_SENSITIVITY: asked with ``sensitivity_delta`` = δ, the FMU's step reports the same central
    difference of its step-mean torque that the interface damper takes through fmi2SetFMUstate
    (:meth:`FMUActuator.probe_torques`), bit for bit, leaves the step itself as it is without it, and reports 0 when
    not asked. On the IEHA mid-stroke it is a derivative: δ from 1e-5 to 1e-3 rad/s changes it by < 1e-9 relative."""
    from cosim.actuators import ROOT as PROJECT
    from cosim.actuators import make_actuators

    name = str(PROJECT / "fmus" / "build" / "SEA.fmu") if actuator == "sea" else actuator
    acts, _, _ = make_actuators(ActuatorSpec(name))
    try:
        act = acts[1]
        assert act.has_rate_sensitivity
        act.use_step_mean(True)
        inputs, t, h = (5.0, 0.3, 0.1, 0), 0.0, 1e-3
        for _ in range(200):  # pressures and currents built
            act.set_inputs(*inputs)
            act.step(t, h, inputs[1] * h)
            t += h
        found = []
        for delta in (1e-5, 1e-4, 1e-3):
            act.set_inputs(*inputs, delta)
            act.save_state()
            plus, minus = act.probe_torques(t, h, inputs, (inputs[1] + delta, inputs[1] - delta))
            act.step(t, h, inputs[1] * h)
            own, torque = act.rate_sensitivity(), act.torque()
            assert own == -(plus - minus) / (2.0 * delta)
            act.restore_state()
            act.set_inputs(*inputs)
            act.step(t, h, inputs[1] * h)
            assert act.rate_sensitivity() == 0.0 and act.torque() == torque
            act.restore_state()
            found.append(own)
        assert max(found) - min(found) <= 1e-9 * max(abs(v) for v in found) + 1e-300
        if actuator == "ieha":
            assert found[0] > 0.1, "the IEHA's seal friction and hydraulic spring answer the rate"
    finally:
        for a in acts:
            a.close()
