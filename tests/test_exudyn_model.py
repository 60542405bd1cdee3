"""The Exudyn model against the analytic Lagrange model: mass matrix, force terms, torques, reactions, impacts.

Two independent formulations (relative-coordinate kinematic tree in Exudyn, absolute-angle Lagrange
equations in :mod:`multibody.chain`) must agree to rounding on every state.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from multibody import HYDROID, IMPACT_KINDS, Biped, Springs
from multibody.exudyn_model import POINTS, ExudynBiped, SolverSettings

from .conftest import heel_toe_states, random_states

#: The issue's bound on the relative disagreement of the two formulations (quantities of O(1–1000)).
AGREE = 1e-9
#: The issue's bound on the stance-foot reaction (relative to its magnitude, ~450 N).
REACTION = 1e-8
#: Impact maps of the two models: post-impact velocities of O(1) rad/s agree to rounding.
IMPACT = 1e-10
#: Positions of O(1) m from two kinematics agree to rounding.
KINEMATICS = 1e-12
N_STATES = 200

ANALYTIC = {"single": "single", "double": "double", "floating": "general"}
WIDTH = {"single": 6, "double": 7, "floating": 9}
SPRINGS = Springs(stiffness=(40.0, 80.0, 20.0, 25.0, 60.0, 10.0), offset=(0.05, -0.1, 0.2, 0.0, 0.1, -0.2))


def relative_error(value: np.ndarray, reference: np.ndarray) -> float:
    """max |value − reference| / max |reference| over all samples and components."""
    return float(np.max(np.abs(value - reference)) / np.max(np.abs(reference)))


@pytest.fixture(scope="module")
def models() -> dict[str, ExudynBiped]:
    return {support: ExudynBiped(support) for support in ANALYTIC}


def states(biped: Biped, rng: np.random.Generator, support: str) -> tuple[np.ndarray, ...]:
    if support == "double":
        return heel_toe_states(biped, rng, N_STATES)
    return random_states(rng, N_STATES, WIDTH[support])


# --------------------------------------------------------------------------------------------- coordinate maps
@pytest.mark.parametrize("support", list(ANALYTIC))
def test_tree_coordinates_give_the_relative_joint_angles(
    biped: Biped, models: dict[str, ExudynBiped], support: str
) -> None:
    """θ = P S q, written out from (3.28) in the Exudyn module, equals Bᵀ q of the analytic model (3.29)."""
    eb = models[support]
    assert np.array_equal(eb.P @ eb.S, biped.actuation_matrix(ANALYTIC[support]).T)
    # z = S q round-trips through the left inverse, and the held root coordinates are 0.
    q = np.random.default_rng(1).uniform(-1, 1, (5, WIDTH[support]))
    assert np.max(np.abs(eb.from_tree_coordinates(eb.tree_coordinates(q)) - q)) < KINEMATICS


@pytest.mark.parametrize("support", list(ANALYTIC))
def test_point_positions_match_the_analytic_kinematics(
    biped: Biped, models: dict[str, ExudynBiped], rng: np.random.Generator, support: str
) -> None:
    q, _, _ = random_states(rng, 20, WIDTH[support])
    exudyn = models[support].point_positions(q)
    analytic = biped.positions(q, ANALYTIC[support], POINTS)
    for name in POINTS:
        assert np.max(np.abs(exudyn[name] - analytic[name])) < KINEMATICS, name


# ------------------------------------------------------------------------------------------ dynamics terms
@pytest.mark.parametrize("support", list(ANALYTIC))
def test_mass_matrix_agrees(
    biped: Biped, models: dict[str, ExudynBiped], rng: np.random.Generator, support: str
) -> None:
    q, _, _ = states(biped, rng, support)
    assert relative_error(models[support].mass_matrix(q), biped.mass_matrix(q, ANALYTIC[support])) < AGREE


@pytest.mark.parametrize("support", list(ANALYTIC))
def test_gravity_and_coriolis_forces_agree(
    biped: Biped, models: dict[str, ExudynBiped], rng: np.random.Generator, support: str
) -> None:
    """−Sᵀ f from Exudyn's right-hand side equals C(q, q̇) q̇ + G(q) (3.30), (3.31)."""
    q, dq, _ = states(biped, rng, support)
    expected = np.einsum("nij,nj->ni", biped.coriolis_matrix(q, dq, ANALYTIC[support]), dq) + biped.gravity_vector(
        q, ANALYTIC[support]
    )
    assert relative_error(models[support].bias_forces(q, dq), expected) < AGREE
    # Gravity alone (q̇ = 0) is compared separately: it dominates the sum above.
    assert (
        relative_error(models[support].bias_forces(q, np.zeros_like(dq)), biped.gravity_vector(q, ANALYTIC[support]))
        < AGREE
    )


def test_single_support_torques_and_reaction_agree(
    biped: Biped, models: dict[str, ExudynBiped], rng: np.random.Generator
) -> None:
    """Γ (3.9) from Exudyn's M q̈ − f on the joint rows; R1 (3.11) and its moment from the held root rows; ZMP (3.14)."""
    q, dq, ddq = random_states(rng, N_STATES, 6)
    exudyn = models["single"].contact_forces(q, dq, ddq)
    analytic = biped.single_support(q, dq, ddq)
    assert relative_error(exudyn.torque, analytic.torque) < AGREE
    assert relative_error(exudyn.R1, analytic.grf) < REACTION
    assert np.max(np.abs(exudyn.zmp - analytic.zmp)) < REACTION  # m, |ZMP| ≲ 1 m where R1y is not small
    assert np.array_equal(models["single"].inverse_dynamics(q, dq, ddq), exudyn.torque)


@pytest.mark.parametrize("r2x", ["given", "annex D"])
def test_double_support_torques_and_reactions_agree(
    biped: Biped, models: dict[str, ExudynBiped], rng: np.random.Generator, r2x: str
) -> None:
    """Γ and R2y for a given R2x (3.18), R1 (3.19), ZMP (3.20); with R2x = None both choose it by annex D."""
    q, dq, ddq = heel_toe_states(biped, rng, N_STATES)
    given = rng.uniform(-80.0, 80.0, N_STATES) if r2x == "given" else None
    exudyn = models["double"].contact_forces(q, dq, ddq, R2x=given)
    analytic = biped.double_support(q, dq, ddq, R2x=given)
    assert relative_error(exudyn.torque, analytic.torque) < AGREE
    assert relative_error(exudyn.R1, analytic.R1) < AGREE
    assert relative_error(exudyn.R2, analytic.R2) < AGREE
    assert relative_error(exudyn.zmp, analytic.zmp) < AGREE


def test_floating_generalized_forces_split_into_torques_and_base(
    biped: Biped, models: dict[str, ExudynBiped], rng: np.random.Generator
) -> None:
    """Free robot: Sᵀ (M S q̈ − f) = A q̈ + C q̇ + G (3.6), and B Γ plus the base rows rebuild it."""
    q, dq, ddq = random_states(rng, N_STATES, 9)
    eb = models["floating"]
    expected = biped.general.generalized_forces(q, dq, ddq)
    assert relative_error(eb.generalized_forces(q, dq, ddq), expected) < AGREE
    forces = eb.contact_forces(q, dq, ddq)
    # The base rows are tree coordinates z0, z1, z2 = x_h, y_h, q5: Sᵀ maps them back.
    rebuilt = forces.torque @ biped.actuation_matrix("general").T + forces.base @ eb.S[:3]
    assert relative_error(rebuilt, expected) < AGREE


@pytest.mark.parametrize("support", ["single", "double"])
def test_springs_are_exudyns_joint_control_and_agree(biped: Biped, rng: np.random.Generator, support: str) -> None:
    """Parallel springs (3.21)–(3.24) as Exudyn P-control: the actuators' share and the energy (3.23) agree."""
    eb = ExudynBiped(support, springs=SPRINGS)
    q, dq, ddq = states(biped, rng, support)
    if support == "single":
        analytic = biped.single_support(q, dq, ddq, springs=SPRINGS).torque
        torque = eb.inverse_dynamics(q, dq, ddq)
    else:
        r2x = rng.uniform(-80.0, 80.0, N_STATES)
        analytic = biped.double_support(q, dq, ddq, R2x=r2x, springs=SPRINGS).torque
        torque = eb.inverse_dynamics(q, dq, ddq, R2x=r2x)
    assert relative_error(torque, analytic) < AGREE
    assert relative_error(eb.energy(q, dq), biped.energy(q, dq, support, SPRINGS)) < AGREE


@pytest.mark.parametrize("support", list(ANALYTIC))
def test_energy_agrees(biped: Biped, models: dict[str, ExudynBiped], rng: np.random.Generator, support: str) -> None:
    """½ żᵀ M ż + Σ m g y from Exudyn equals the analytic (3.3) + (3.5)."""
    q, dq, _ = random_states(rng, 50, WIDTH[support])
    assert relative_error(models[support].energy(q, dq), biped.energy(q, dq, ANALYTIC[support])) < AGREE


def test_other_parameters_flow_through(rng: np.random.Generator) -> None:
    """Every number comes from BipedParameters: a robot with distinct link parameters still agrees."""
    params = dataclasses.replace(
        HYDROID, m1=2.5, l1=0.41, s1=0.2, I1=0.031, m2=4.6, l2=0.37, s2=0.15, m_p=0.9, S_px=0.02
    )
    q, dq, ddq = random_states(rng, 50, 6)
    other = Biped(params)
    eb = ExudynBiped("single", params=params)
    assert relative_error(eb.inverse_dynamics(q, dq, ddq), other.single_support(q, dq, ddq).torque) < AGREE
    assert relative_error(eb.mass_matrix(q), other.mass_matrix(q, "single")) < AGREE


# ----------------------------------------------------------------------------------------------------- impacts
@pytest.mark.parametrize("kind", IMPACT_KINDS)
def test_exudyn_impact_map_agrees_with_the_analytic_one(
    biped: Biped, models: dict[str, ExudynBiped], rng: np.random.Generator, kind: str
) -> None:
    """(3.35)–(3.46) solved with Exudyn's mass matrix and marker Jacobians equals :meth:`Biped.impact`."""
    q, dq, _ = random_states(rng, 40, 9)
    dq_plus, impulse, labels = models["floating"].impact(kind, q, dq)
    analytic = biped.impact(kind, q, dq)
    assert labels == analytic.labels
    assert np.max(np.abs(dq_plus - analytic.dq_plus)) < IMPACT
    assert relative_error(impulse, analytic.impulse) < AGREE


# ------------------------------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "call,match",
    [
        (lambda: ExudynBiped("triple"), "support must be one of"),
        (lambda: ExudynBiped("single", params={"m1": 1}), "params must be a BipedParameters"),
        (lambda: ExudynBiped("single", springs=3), "springs must be a multibody.Springs"),
        (lambda: ExudynBiped("single", settings=1e-3), "settings must be a SolverSettings"),
        (lambda: SolverSettings(step=0.0), "SolverSettings.step must be a positive"),
        (lambda: SolverSettings(spectral_radius=1.5), "SolverSettings.spectral_radius"),
        (lambda: SolverSettings(method="euler"), "SolverSettings.method must be one of"),
    ],
)
def test_bad_construction_is_a_value_error(call, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        call()


def test_rk44_is_refused_where_constraints_are_needed() -> None:
    rk44 = SolverSettings(method="rk44")
    with pytest.raises(ValueError, match="method 'rk44' integrates the unconstrained single-support chain"):
        ExudynBiped("double", settings=rk44).simulate(np.zeros(7), np.zeros(7), 0.1)
    with pytest.raises(ValueError, match="the knee lock and the rear-toe contact need method 'trapezoidal'"):
        ExudynBiped("single", settings=rk44).simulate(np.zeros(6), np.zeros(6), 0.1, knee_lock=True)
    with pytest.raises(ValueError, match="the rear-toe contact need method 'trapezoidal'"):
        ExudynBiped("single", settings=rk44, rear_toe=True).simulate(np.zeros(6), np.zeros(6), 0.1)


@pytest.mark.parametrize(
    "support,kwargs,match",
    [
        ("single", {"events": ("toe1",), "contacts": ("toe1",)}, "contacts: only 'toe2' and 'heel2'"),
        ("single", {"contacts": ("toe2",)}, "contacts: only 'toe2' and 'heel2', as events"),
        ("single", {"events": ("toe2",), "contacts": ("heel2",)}, "contacts: only 'toe2' and 'heel2', as events"),
    ],
)
def test_bad_rear_toe_contact_input_is_a_value_error(support: str, kwargs: dict, match: str) -> None:
    width = 6 if support == "single" else 7
    with pytest.raises(ValueError, match=match):
        ExudynBiped(support).simulate(np.zeros(width), np.zeros(width), 0.1, **kwargs)


def test_a_rear_toe_contact_needs_the_toe_on_the_ground_and_at_rest(biped: Biped) -> None:
    q = biped.flat_feet_configuration(x_h=0.15, y_h=0.65, q5=0.0, d=0.3)[0]
    eb = ExudynBiped("single", rear_toe=True)
    with pytest.raises(ValueError, match="toe 2 must be on the ground for the rear-toe contact"):
        eb.simulate(q + np.array([0.05, 0, 0, 0, 0, 0]), np.zeros(6), 0.1)
    with pytest.raises(ValueError, match="toe 2 must be at rest for the rear-toe contact"):
        eb.simulate(q, np.array([1.0, 0, 0, 0, 0, 0]), 0.1)
    with pytest.raises(ValueError, match="rear_toe: the rear-toe contact belongs to the single-support model"):
        ExudynBiped("double", rear_toe=True)


@pytest.mark.parametrize(
    "support,call,match",
    [
        ("single", lambda eb: eb.mass_matrix(np.zeros(7)), r"q: expected shape \(n, 6\)"),
        ("double", lambda eb: eb.inverse_dynamics(np.zeros(7), np.zeros(7), np.zeros(6)), r"ddq: expected shape"),
        ("single", lambda eb: eb.inverse_dynamics(np.zeros(6), np.full(6, np.nan), np.zeros(6)), "dq: non-finite"),
        ("single", lambda eb: eb.contact_forces(np.zeros(6), np.zeros(6), np.zeros(6), R2x=1.0), "R2x: only"),
        (
            "double",
            lambda eb: eb.contact_forces(np.zeros((2, 7)), np.zeros((2, 7)), np.zeros((2, 7)), R2x=[1, 2, 3]),
            "R2x",
        ),
        ("single", lambda eb: eb.impact("flat", np.zeros(9), np.zeros(9)), "impact: the impact map needs"),
        ("floating", lambda eb: eb.impact("bounce", np.zeros(9), np.zeros(9)), "kind must be one of"),
        ("single", lambda eb: eb.point_jacobian(np.zeros(6), "nose"), "point must be one of"),
        ("single", lambda eb: eb.simulate(np.zeros(6), np.zeros(6), -1.0), "duration must be a positive"),
        ("single", lambda eb: eb.simulate(np.zeros(6), np.zeros(6), 0.1, sampling="often"), "sampling must be one of"),
        ("single", lambda eb: eb.simulate(np.zeros(6), np.zeros(6), 0.1, torque=5.0), "torque must be a callable"),
        ("floating", lambda eb: eb.simulate(np.zeros(9), np.zeros(9), 0.1, knee_lock=True), "knee_lock"),
        ("double", lambda eb: eb.simulate(np.full(7, 0.1), np.zeros(7), 0.1), "q0: toe 2 must be on the ground"),
        ("floating", lambda eb: eb.simulate(np.zeros(9), np.zeros(9), 0.1, events=("nose",)), "events/watch point"),
        (
            "single",
            lambda eb: eb.simulate(np.zeros(6), np.array([0, 0, 1.0, 0, 0, 0]), 0.1, knee_lock=True),
            "dq0: the knee lock needs the stance knee at rest",
        ),
    ],
)
def test_bad_input_is_a_value_error_naming_the_argument(
    models: dict[str, ExudynBiped], support: str, call, match: str
) -> None:
    with pytest.raises(ValueError, match=match):
        call(models[support])


def test_point_jacobian_matches_the_analytic_one(
    biped: Biped, models: dict[str, ExudynBiped], rng: np.random.Generator
) -> None:
    q, _, _ = heel_toe_states(biped, rng, 10)
    exudyn = models["double"].point_jacobian(q, "toe2")
    analytic = biped.jacobian("toe2", q, "double")
    assert np.max(np.abs(exudyn - analytic)) < KINEMATICS
