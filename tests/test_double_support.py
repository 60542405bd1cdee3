"""Double support (3.15)–(3.20) against the general model with two held points, and annex D's R2x."""

from __future__ import annotations

import numpy as np

from multibody import Biped, Springs
from multibody.impacts import point_jacobian

from .conftest import heel_toe_states, random_states

#: Two formulations of O(100) N·m torques agree to rounding; the issue's bound is 1e-9.
AGREE = 1e-9


def test_toe_constraint_of_the_generated_motion(biped: Biped, rng: np.random.Generator) -> None:
    q, dq, ddq = heel_toe_states(biped, rng, 100)
    acc = biped.double.accelerations(q, dq, ddq, [biped.double.point_index("toe2")])
    assert np.max(np.abs(acc)) < 1e-12


def test_double_support_equals_general_model_with_heel_and_toe_held(biped: Biped, rng: np.random.Generator) -> None:
    """General model (3.6): A q̈ + C q̇ + G = B Γ + J_heel1ᵀ R1 + J_toe2ᵀ R2 with R2x given, solved for Γ, R1, R2y."""
    q, dq, ddq = heel_toe_states(biped, rng, 300)
    r2x = rng.uniform(-80.0, 80.0, 300)
    ds = biped.double_support(q, dq, ddq, R2x=r2x)
    qg, dqg, ddqg = biped.to_general(q, dq, ddq, support="double")
    ch = biped.general
    lhs = ch.generalized_forces(qg, dqg, ddqg)
    j_heel = point_jacobian(ch, qg, "heel1")
    j_toe = point_jacobian(ch, qg, "toe2")
    lhs = lhs - j_toe[:, 0] * r2x[:, None]
    system = np.empty((300, 9, 9))
    system[:, :, :6] = biped.actuation_matrix("general")
    system[:, :, 6:8] = np.swapaxes(j_heel, 1, 2)
    system[:, :, 8] = j_toe[:, 1]
    sol = np.linalg.solve(system, lhs[..., None])[..., 0]
    assert np.max(np.abs(sol[:, :6] - ds.torque)) < AGREE
    assert np.max(np.abs(sol[:, 6:8] - ds.R1)) < AGREE  # (3.19)
    assert np.max(np.abs(sol[:, 8] - ds.R2[:, 1])) < AGREE  # (3.18)


def test_double_support_zmp_is_the_weighted_centre_of_pressure(biped: Biped, rng: np.random.Generator) -> None:
    """(3.20) with heel 1 at x = 0 and toe 2 at x = −d equals the whole-robot moment balance about the ground."""
    q, dq, ddq = heel_toe_states(biped, rng, 200)
    ds = biped.double_support(q, dq, ddq, R2x=0.0)
    ch = biped.double
    pts = list(ch.body_points)
    r = ch.positions(q, pts)
    f = ch.masses[:, None] * (ch.accelerations(q, dq, ddq, pts) + np.array([0.0, biped.params.g]))
    angle_acc, _ = ch.split_rate(ddq)
    moment = np.sum(r[..., 0] * f[..., 1] - r[..., 1] * f[..., 0], axis=1) + angle_acc @ ch.inertias
    x_cop = moment / np.sum(f[..., 1], axis=1)
    loaded = np.abs(ds.R1[:, 1] + ds.R2[:, 1]) > 50.0
    assert np.max(np.abs(x_cop[loaded] - ds.zmp[loaded])) < AGREE


def test_annex_d_r2x_minimises_the_torque_criterion(biped: Biped, rng: np.random.Generator) -> None:
    """Where the clamp is inactive, ΓᵀΓ is stationary in R2x (D.11); everywhere feasible, the contacts hold."""
    q, dq, ddq = heel_toe_states(biped, rng, 400)
    springs = Springs.on("ankle", 30.0, legs="both")
    best = biped.double_support(q, dq, ddq, springs=springs)
    r2x = best.R2[:, 0]
    mu = biped.params.mu
    feasible = best.r2x_clamp_feasible
    assert feasible.sum() > 50 and (~feasible).sum() > 0  # both branches are exercised
    r1, r2 = best.R1[feasible], best.R2[feasible]
    slack = 1e-9
    assert np.all(r1[:, 1] >= -slack) and np.all(r2[:, 1] >= -slack)
    assert np.all(np.abs(r1[:, 0]) <= mu * r1[:, 1] + slack) and np.all(np.abs(r2[:, 0]) <= mu * r2[:, 1] + slack)

    def cost(shift: float) -> np.ndarray:
        t = biped.double_support(q, dq, ddq, R2x=r2x + shift, springs=springs).torque
        return np.sum(t * t, axis=1)

    c0, c_plus, c_minus = cost(0.0), cost(1e-3), cost(-1e-3)
    interior = feasible & (np.abs(best.R1[:, 0]) < mu * best.R1[:, 1] - 1.0)
    interior &= np.abs(best.R2[:, 0]) < mu * best.R2[:, 1] - 1.0
    assert interior.sum() > 20
    # Stationary and a minimum: ΓᵀΓ(R2x ± δ) − ΓᵀΓ(R2x) = δ² FᵀF ≥ 0 with no first-order term.
    scale = 1e-9 * (1.0 + c0[interior])
    assert np.max(np.abs(c_plus - c_minus)[interior] / scale) < 1.0
    assert np.all(c_plus[interior] - c0[interior] > -scale)


def test_double_support_springs_shift_actuator_torque_only(biped: Biped, rng: np.random.Generator) -> None:
    q, dq, ddq = random_states(rng, 50, 7, spread=0.3)
    springs = Springs(stiffness=(5.0, 10.0, 15.0, 20.0, 25.0, 30.0), offset=(0.1, -0.1, 0.0, 0.2, 0.0, -0.3))
    plain = biped.double_support(q, dq, ddq, R2x=12.0)
    sprung = biped.double_support(q, dq, ddq, R2x=12.0, springs=springs)
    expected = springs.K * (biped.joint_angles(q, "double") - springs.theta0)
    assert np.max(np.abs(sprung.torque - plain.torque - expected)) < 1e-12
    assert np.array_equal(sprung.R1, plain.R1) and np.array_equal(sprung.zmp, plain.zmp)
