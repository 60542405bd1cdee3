"""Hybrid walks with the Exudyn model (:func:`simulate_walk`): impacts and leg exchange, the knee lock, gait 3,
contact violations and their reasons, (4.23) after an impact, the ZMP's tolerances, the levelled start, bad input.

The test motion is the designed walking step of :mod:`tests.exudyn_helpers`.
"""

from __future__ import annotations

import numpy as np
import pytest

from multibody import Biped, leg_exchange_matrix
from multibody.exudyn_model import ExudynBiped, SolverSettings
from multibody.exudyn_simulation import EVENT_COLUMNS, SAMPLE_COLUMNS, WalkSettings, simulate_walk

from .exudyn_helpers import LOCK, DesignedStep

#: Post-impact velocities of the walk against :meth:`Biped.impact` at the recorded pre-impact state: the issue's
#: bound; measured 3e-13 rad/s (Exudyn's impact map, from Exudyn's mass matrix and Jacobians).
IMPACT = 1e-10
#: The pre-impact state found by the event search is the designed landing state up to the integration error:
#: measured 3.8e-6 rad and 1.2e-4 rad/s (trapezoidal, 1 ms), 4e-11 rad and 7e-10 rad/s (RK44, 1 ms).
LANDING_STATE = 1e-4


@pytest.fixture
def step(biped: Biped) -> DesignedStep:
    return DesignedStep(biped)


# ------------------------------------------------------------------------------------------------- walking
@pytest.mark.parametrize(
    ("method", "impact_map"), [("trapezoidal", "exudyn"), ("rk44", "exudyn"), ("trapezoidal", "analytic")]
)
def test_hybrid_walk_through_a_known_impact(biped: Biped, step: DesignedStep, method: str, impact_map: str) -> None:
    """Two-step walk: the step lands at the designed state; the post-impact velocity is Biped.impact's; the
    next step starts from it with the legs exchanged; Exudyn's own impact map agrees with the analytic one."""
    q_landing, dq_landing = step.landing()
    exchange = leg_exchange_matrix("general")
    law = DesignedStep(biped, corrections={1: step.second_step_correction()})
    q0, dq0, _ = law.motion(0.0)
    solver = SolverSettings(step=1e-3, method=method)
    settings = WalkSettings(gait="flat", n_steps=2, t_end=step.T + 0.15, solver=solver, impact_map=impact_map)
    result = simulate_walk(q0[0], dq0[0], law, settings)
    assert result.status == "ok", result.reason
    assert result.reason == "end time reached" and result.steps == 1
    assert [p[1] for p in law.phases] == ["single", "single"]
    assert list(result.samples.columns) == list(SAMPLE_COLUMNS)
    assert len(result.events) == 1
    event = result.events.iloc[0]
    assert event.kind == "flat" and event.point in ("heel2", "toe2")
    assert event.t == pytest.approx(step.T, abs=1e-4)
    assert np.max(np.abs(event.q_minus - q_landing)) < LANDING_STATE
    assert np.max(np.abs(event.dq_minus - dq_landing)) < 10 * LANDING_STATE
    analytic = biped.impact("flat", event.q_minus, event.dq_minus)
    assert np.max(np.abs(event.dq_plus - analytic.dq_plus)) < IMPACT
    assert event.impact_map_difference < IMPACT
    assert event.ke_plus < event.ke_minus
    # The next phase starts from E q⁻, E q̇⁺ in the frame of the new stance ankle.
    samples = result.samples
    first = samples[samples.phase == 1].iloc[0]
    expected_q, expected_dq = exchange @ event.q_minus, exchange @ event.dq_plus
    names = ["q_p2", "q1", "q2", "q3", "q4", "q5"]
    assert np.max(np.abs(first[names].to_numpy(float) - expected_q[1:7])) < 1e-12
    assert np.max(np.abs(first[[f"d{n}" for n in names]].to_numpy(float) - expected_dq[1:7])) < 1e-12
    assert first.stance_leg != samples.iloc[0].stance_leg
    ankle2 = biped.positions(samples[samples.phase == 0].iloc[-1][names].to_numpy(float), "single", ("ankle2",))
    assert first.x_origin == pytest.approx(ankle2["ankle2"][0], abs=1e-12)
    # Reactions of the walk are Exudyn's multipliers; they satisfy the contact conditions throughout.
    assert np.all(samples.R1y > 0) and np.all(np.abs(samples.R1x) < biped.params.mu * samples.R1y)
    assert result.violations == []


def test_walk_with_the_stance_knee_locked_records_the_lock_torque(biped: Biped, step: DesignedStep) -> None:
    q0, dq0, _ = step.motion(0.0)
    dq0 = dq0[0].copy()
    dq0[2] = dq0[1]  # the stance knee at rest when it locks
    settings = WalkSettings(knee_lock=True, t_end=0.1, check_contacts=False, sampling="step")
    result = simulate_walk(q0[0], dq0, step, settings)
    assert result.status == "ok", result.reason
    samples = result.samples
    knee = samples.q2 - samples.q1
    assert np.max(np.abs(knee - knee.iloc[0])) < LOCK
    assert np.all(samples.Gamma2 == 0.0) and np.all(np.isfinite(samples.knee_lock_torque))
    q = samples[["q_p2", "q1", "q2", "q3", "q4", "q5"]].to_numpy(float)
    dq = samples[["dq_p2", "dq1", "dq2", "dq3", "dq4", "dq5"]].to_numpy(float)
    # The lock torque equals the knee torque of (3.9) for the recorded motion; the accelerations come from central
    # differences of the recorded rates (O(h²), measured 2e-6 relative), hence the bound.
    ddq = np.gradient(dq, samples.t.to_numpy(), axis=0)
    required = biped.single_support(q, dq, ddq).joint_torque[:, 1]
    inner = slice(5, -5)
    error = np.max(np.abs(samples.knee_lock_torque.to_numpy()[inner] - required[inner]))
    assert error < 1e-4 * np.max(np.abs(required))


def test_hybrid_walk_of_gait_three_through_heel_and_toe_impacts(biped: Biped) -> None:
    """Single support → heel strike (legs exchanged first, (4.12)) → double support → toe landing → single."""
    tilted = DesignedStep(biped, tilt=0.15)  # the swing toe rises: the heel lands first

    def law(t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        if len(q) == 7:  # double support: push the rear heel up with the rear ankle
            return np.array([0.0, 0.0, 0.0, 0.0, 0.0, -30.0])
        return tilted(t, q, dq) if t < tilted.T else np.zeros(6)

    q0, dq0, _ = tilted.motion(0.0)
    settings = WalkSettings(gait="heel_toe", n_steps=3, t_end=0.37, check_contacts=False)
    result = simulate_walk(q0[0], dq0[0], law, settings)
    assert result.status == "ok", result.reason
    assert list(result.events.kind) == ["heel", "toe"]
    assert list(result.events.point) == ["heel2", "toe1"]
    for _, event in result.events.iterrows():
        analytic = biped.impact(event.kind, event.q_minus, event.dq_minus)
        assert np.max(np.abs(event.dq_plus - analytic.dq_plus)) < IMPACT
        assert event.impact_map_difference < IMPACT
    supports = result.samples.groupby("phase").support.first().tolist()
    assert supports == ["single", "double", "single"]
    double = result.samples[result.samples.support == "double"]
    # Double support: both contacts carry load (R1 heel, R2 toe from Exudyn's multipliers).
    assert np.all(np.isfinite(double[["R1x", "R1y", "R2x", "R2y"]].to_numpy()))
    heel = result.events.iloc[0]
    first = double.iloc[0]
    assert (
        np.max(np.abs(first[["q_p1", "q_p2", "q1", "q2", "q3", "q4", "q5"]].to_numpy(float) - heel.q_minus[:7])) < 1e-12
    )


def test_a_contact_violation_is_a_status_with_time_and_reason(biped: Biped) -> None:
    """The second step of the designed walk, continued open loop, drives the ZMP past the toe: the walk stops
    with status "violation" at the first sample where the analytic ZMP of the recorded motion is outside."""
    correction = {1: DesignedStep(biped).second_step_correction()}
    law = DesignedStep(biped, corrections=correction)
    q0, dq0, _ = law.motion(0.0)
    result = simulate_walk(q0[0], dq0[0], law, WalkSettings(n_steps=2, t_end=1.0))
    assert result.status == "violation"
    assert "ZMP outside the stance foot" in result.reason
    assert len(result.violations) == 1 and result.violations[0].phase == 1
    last = result.samples.iloc[-1]
    assert last.t == result.t_status
    assert last.zmp > biped.params.toe_length
    past = 1e3 * (last.zmp - biped.params.toe_length)
    assert result.reason.endswith(f"x = {last.zmp:.4f} m, {past:.3g} mm past the toe (4.18)"), "names the ZMP (4.18)"
    assert np.all(result.samples.zmp.iloc[:-1] <= biped.params.toe_length)
    # Collecting instead of stopping: the walk goes on and lists every violated condition once.
    again = DesignedStep(biped, corrections=correction)
    relaxed = simulate_walk(q0[0], dq0[0], again, WalkSettings(n_steps=2, t_end=0.75, stop_on_violation=False))
    assert relaxed.status == "violation" and relaxed.samples.t.iloc[-1] > result.t_status
    assert any("ZMP" in v.reason for v in relaxed.violations)


def test_a_violation_in_double_support_matches_the_recorded_reactions(biped: Biped) -> None:
    """The passive robot buckles at once: the walk reports the first violated contact condition, and the
    recorded reactions (Exudyn's multipliers) at the reported time show it."""
    q0 = biped.heel_toe_configuration(q_p1=0.1, q_p2=-0.2, q1=0.2, q2=0.25, q5=0.0, d=0.2)[0]
    result = simulate_walk(q0, np.zeros(7), None, WalkSettings(gait="heel_toe", n_steps=1))
    assert result.status == "violation" and "front-heel reaction outside the friction cone" in result.reason
    assert list(result.events.columns) == list(EVENT_COLUMNS) and result.events.empty
    row = result.samples.iloc[-1]
    assert row.t == result.t_status and row.support == "double"
    assert abs(row.R1x) > biped.params.mu * row.R1y
    assert f"|R1x|/R1y = {abs(row.R1x) / row.R1y:.4g} (4.19)" in result.reason


@pytest.mark.parametrize(
    "call,match",
    [
        (lambda: simulate_walk(np.zeros(5), np.zeros(5)), r"q0: expected q_ss \(6,\) or q_ds \(7,\)"),
        (lambda: simulate_walk(np.zeros(7), np.zeros(7)), "needs gait='heel_toe'"),
        (lambda: simulate_walk(np.zeros(6), np.zeros(5)), r"dq0: expected shape"),
        (lambda: simulate_walk(np.zeros(6), np.zeros(6), torque=3), "torque must be a callable"),
        (lambda: simulate_walk(np.zeros(6), np.zeros(6), settings={"gait": "flat"}), "settings must be a WalkSettings"),
        (lambda: WalkSettings(gait="run"), "WalkSettings.gait must be one of"),
        (lambda: WalkSettings(n_steps=-1), "WalkSettings.n_steps"),
        (lambda: WalkSettings(impact_map="guess"), "WalkSettings.impact_map"),
        (lambda: WalkSettings(max_phase_duration=0.0), "WalkSettings.max_phase_duration"),
        (
            lambda: WalkSettings(knee_lock=True, solver=SolverSettings(method="rk44")),
            "WalkSettings.knee_lock needs solver method 'trapezoidal'",
        ),
        (
            lambda: WalkSettings(rear_toe_contact=True, solver=SolverSettings(method="rk44")),
            "WalkSettings.rear_toe_contact needs solver method 'trapezoidal'",
        ),
        (lambda: WalkSettings(rear_toe_sliding=True), "rear_toe_sliding needs rear_toe_contact"),
        (lambda: ExudynBiped("single", toe_slide=True), "toe_slide: only the rear-toe and rear-heel models"),
        (
            lambda: WalkSettings(rear_heel_contact=True, solver=SolverSettings(method="rk44")),
            "WalkSettings.rear_heel_contact needs solver method 'trapezoidal'",
        ),
        (lambda: ExudynBiped("double", rear_heel=True), "rear_heel: the rear-heel contact belongs to the single"),
        (lambda: ExudynBiped("single", rear_toe=True, rear_heel=True), "without rear_toe"),
        (
            lambda: ExudynBiped("single", rear_toe=True, toe_slide=True).simulate(np.zeros(6), np.zeros(6), 0.01),
            r"toe_friction: \(c, N0\) is required",
        ),
        (
            lambda: ExudynBiped("single", rear_toe=True).simulate(np.zeros(6), np.zeros(6), 0.01, toe_cone=-1.0),
            "toe_cone: a friction coefficient > 0",
        ),
    ],
)
def test_bad_walk_input_is_a_value_error(call, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        call()


@pytest.mark.parametrize("impulse_tolerance", [0.0, 0.05])
def test_lift_off_velocity_4_23_is_checked_to_the_speed_of_the_impulse_tolerance(impulse_tolerance: float) -> None:
    """(4.23) after a real flat impact (I2y = 3 N·s): the old stance foot may leave at −v only for
    v ≤ impulse_tolerance / total mass (1.1 mm/s at 0.05 N·s; 1e-8 m/s with no tolerance)."""
    from multibody import GENERAL_COORDINATES, HYDROID
    from multibody.exudyn_simulation import CONTACT_TOLERANCE, _Walk

    walk = _Walk(WalkSettings(impulse_tolerance=impulse_tolerance), HYDROID, None, None)
    q_ss = Biped().flat_feet_configuration(0.1, 0.7, 0.0, 0.3)[0]
    qg, _ = walk.models["single"].general_state(q_ss, np.zeros(6))
    v_tol = max(CONTACT_TOLERANCE, impulse_tolerance / HYDROID.total_mass)
    labels, impulse = ("I2x", "I2y", "M2"), np.array([0.0, 3.0, 0.0])
    for factor, accepted in ((0.5, True), (2.0, False)):
        dq_plus = np.zeros(9)
        dq_plus[GENERAL_COORDINATES.index("y_h")] = -factor * v_tol  # every point, foot 1 too, moves down at v
        walk.violations.clear()
        assert walk.check_impact(0.0, "flat", impulse, labels, qg, dq_plus) is accepted
        if not accepted:
            assert "(4.23)" in walk.violations[-1].reason


def test_a_zmp_on_the_edge_to_rounding_is_on_it_and_a_micrometre_past_it_is_named() -> None:
    """(4.18) in double support, with ZMP_EDGE_TOLERANCE (1 nm): a ZMP past heel 1 by its quotient's rounding
    (1.5e-14 m, that of an optimum with its ZMP on the heel edge) or by half the tolerance is on the edge; 2 µm past it
    is a violation whose reason gives the ZMP and its distance past the heel."""
    from types import SimpleNamespace

    from multibody import HYDROID
    from multibody.exudyn_simulation import ZMP_EDGE_TOLERANCE, _Walk

    walk = _Walk(WalkSettings(), HYDROID, None, None)
    heel, toe2 = 0.0, -0.3
    rec = SimpleNamespace(t=np.array([0.0, 1e-3, 2e-3]), contact_event=None)
    forces = {"R1": np.tile([0.0, 300.0], (3, 1)), "R2": np.tile([0.0, 300.0], (3, 1))}
    on_edge = np.array([heel - 0.01, heel + 1.5e-14, heel + 0.5 * ZMP_EDGE_TOLERANCE])
    assert walk.check_samples("double", rec, forces | {"zmp": on_edge}, toe_x=toe2) == -1 and not walk.violations
    past = on_edge.copy()
    past[2] = heel + 2e-6
    assert walk.check_samples("double", rec, forces | {"zmp": past}, toe_x=toe2) == 2
    assert walk.violations[-1].t == 2e-3
    assert walk.violations[-1].reason.endswith(f"x = {past[2]:.4f} m, 0.002 mm past the heel 1 (4.18)")


def test_the_walk_accepts_the_single_support_zmp_where_the_optimiser_accepts_it() -> None:
    """(4.18) in single support: the walk stops where the optimiser's own scaled row (ZMP + l_p)(L_p − l_p − ZMP)
    R1y² / (w L_p)² (flat_foot_conditions, the same function) is below −feasibility_tolerance, no sooner: under the
    robot's weight 1.9 µm past the heel is accepted (where the optima with (4.18) active sit), 2.2 µm is not;
    under half the weight the accepted distance is four times longer (the row goes with R1y²)."""
    from types import SimpleNamespace

    from multibody import HYDROID
    from multibody.exudyn_simulation import ZMP_ROW_TOLERANCE, _Walk
    from studies.gait.optimize import OptimizerSettings
    from studies.gait.single_support_gait import flat_foot_conditions

    assert OptimizerSettings().feasibility_tolerance == ZMP_ROW_TOLERANCE
    p, heel = HYDROID, -HYDROID.l_p
    limit = ZMP_ROW_TOLERANCE * p.L_p  # m past an edge at R1y = w, to first order
    rec = SimpleNamespace(t=np.array([0.0, 1e-3, 2e-3]), contact_event=None)
    for load, factor in ((p.weight, 1.0), (0.5 * p.weight, 4.0)):
        walk = _Walk(WalkSettings(), p, None, None)
        r1 = np.tile([0.0, load], (3, 1))
        zmp = np.array([heel + 0.01, heel - 0.95 * factor * limit, heel - 1.05 * factor * limit])
        rows = dict(flat_foot_conditions(p, r1, zmp * r1[:, 1]))["ZMP in the foot (4.18)"]
        assert rows[1] > -ZMP_ROW_TOLERANCE > rows[2]
        assert walk.check_samples("single", rec, {"R1": r1, "zmp": zmp}, toe_x=0.0) == 2
        assert walk.violations[-1].reason.endswith(f"{1e3 * 1.05 * factor * limit:.3g} mm past the heel (4.18)")
        toe_past = np.array([0.0, p.toe_length + 0.95 * factor * limit, 0.0])
        assert walk.check_samples("single", rec, {"R1": r1, "zmp": toe_past}, toe_x=0.0) == -1
    assert limit == pytest.approx(2.07e-6)


def test_a_start_with_the_leaving_foot_a_rounding_in_the_ground_is_levelled_onto_it(biped: Biped) -> None:
    """The optimised start has the old stance foot on the ground to the optimiser's tolerance (µm in it), a hundred
    times the contact check's: :func:`simulate_walk` raises foot 2 onto the ground there (``start_level``), foot 1
    and foot 2's angle unchanged, and the designed step walks. Deeper than :data:`START_LEVEL_TOLERANCE` it still
    stops at t = 0. The constant is the optimiser's accepted landing height."""
    from multibody import HYDROID
    from multibody.exudyn_simulation import START_LEVEL_TOLERANCE, _Walk
    from studies.gait.optimize import OptimizerSettings
    from studies.gait.tuning import Scales

    assert pytest.approx(OptimizerSettings().feasibility_tolerance * Scales().length) == START_LEVEL_TOLERANCE
    step = DesignedStep(biped)
    q0, dq0, _ = step.motion(0.0)
    walk = _Walk(WalkSettings(), HYDROID, None, None)
    settings = WalkSettings(gait="flat", n_steps=1, t_end=0.05)
    for depth, levelled in ((6e-7, True), (2 * START_LEVEL_TOLERANCE, False)):
        sunk = walk._put_at_height(q0[0].copy(), "heel2", -depth, keep_foot_angle=True)
        assert biped.positions(sunk, "single", ("toe2",))["toe2"][1] == pytest.approx(-depth, abs=1e-12)
        result = simulate_walk(sunk, dq0[0], DesignedStep(biped), settings)
        if levelled:
            assert result.status == "ok", result.reason
            assert result.start_level == pytest.approx(depth, rel=1e-9)
            first = result.samples.iloc[0]
            q_first = first[["q_p2", "q1", "q2", "q3", "q4", "q5"]].to_numpy(float)
            feet = biped.positions(q_first, "single", ("heel2", "toe2"))
            assert min(feet["heel2"][1], feet["toe2"][1]) == pytest.approx(0.0, abs=1e-12)
            assert q_first[0] == pytest.approx(sunk[0], abs=1e-15), "foot 2 keeps its angle"
            assert np.max(np.abs(q_first - sunk)) < 1e-5, "a correction of the order of the depth"
        else:
            assert result.status == "violation" and result.t_status == 0.0 and result.start_level == 0.0
            assert "heel2 went below the ground" in result.reason
