"""Lagrange dynamics: properties of A, C, G; single support against the constrained general model; ZMP; energy."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from multibody import Biped, Springs
from multibody.chain import PlanarChain

from .conftest import random_states

SUPPORTS = ("general", "single", "double")
WIDTH = {"general": 9, "single": 6, "double": 7}

#: Complex-step derivatives are exact to rounding: compare at 1e-10 relative to the entries (~1–40).
COMPLEX_STEP = 1e-30
TIGHT = 1e-10
#: Torques and forces of O(100) computed by two formulations agree to rounding; the issue asks 1e-9.
AGREE = 1e-9


def _complex_step(f, x: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """d/dε f(x + ε direction) at ε = 0, exact to rounding."""
    return np.imag(f(x + 1j * COMPLEX_STEP * direction)) / COMPLEX_STEP


@pytest.mark.parametrize("support", SUPPORTS)
def test_mass_matrix_symmetric_positive_definite(biped: Biped, rng: np.random.Generator, support: str) -> None:
    q, _, _ = random_states(rng, 500, WIDTH[support], spread=np.pi)
    a = biped.mass_matrix(q, support)
    assert np.max(np.abs(a - np.swapaxes(a, 1, 2))) < 1e-13
    assert np.min(np.linalg.eigvalsh(a)) > 1e-4  # the smallest inertia is a foot's, 1.75e-3 kg·m²


@pytest.mark.parametrize("support", SUPPORTS)
def test_mdot_minus_2c_is_skew(biped: Biped, rng: np.random.Generator, support: str) -> None:
    ch = biped.chain(support)
    q, dq, _ = random_states(rng, 200, WIDTH[support])
    m_dot = _complex_step(ch.mass_matrix, q, dq)
    s = m_dot - 2.0 * ch.coriolis_matrix(q, dq)
    assert np.max(np.abs(s + np.swapaxes(s, 1, 2))) < TIGHT


@pytest.mark.parametrize("support", SUPPORTS)
def test_coriolis_matrix_equals_christoffel_symbols(biped: Biped, rng: np.random.Generator, support: str) -> None:
    """(3.30) evaluated with complex-step derivatives of A equals the closed form C."""
    ch = biped.chain(support)
    k = WIDTH[support]
    q, dq, _ = random_states(rng, 20, k)
    d_a = np.stack([_complex_step(ch.mass_matrix, q, np.eye(k)[col]) for col in range(k)], axis=-1)  # ∂A_ij/∂q_l
    christoffel = 0.5 * (d_a + np.swapaxes(d_a, 2, 3) - np.transpose(d_a, (0, 3, 2, 1)))
    c_ref = np.einsum("nijl,nl->nij", christoffel, dq)
    assert np.max(np.abs(c_ref - ch.coriolis_matrix(q, dq))) < TIGHT


@pytest.mark.parametrize("support", SUPPORTS)
def test_gravity_is_gradient_of_potential(biped: Biped, rng: np.random.Generator, support: str) -> None:
    ch = biped.chain(support)
    k = WIDTH[support]
    q, _, _ = random_states(rng, 50, k)
    grad = np.stack([_complex_step(ch.potential_energy, q, np.eye(k)[i]) for i in range(k)], axis=1)
    assert np.max(np.abs(grad - ch.gravity_vector(q))) < TIGHT


def _matrix_form(ch: PlanarChain, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
    """A q̈ + C q̇ + G from the independently coded A (3.25), C (3.30) and G (3.31)."""
    return (
        np.einsum("nij,nj->ni", ch.mass_matrix(q), ddq)
        + np.einsum("nij,nj->ni", ch.coriolis_matrix(q, dq), dq)
        + ch.gravity_vector(q)
    )


@pytest.mark.parametrize("support", SUPPORTS)
def test_fast_inverse_dynamics_equals_matrix_form(biped: Biped, rng: np.random.Generator, support: str) -> None:
    ch = biped.chain(support)
    q, dq, ddq = random_states(rng, 300, WIDTH[support])
    assert np.max(np.abs(ch.generalized_forces(q, dq, ddq) - _matrix_form(ch, q, dq, ddq))) < TIGHT


@pytest.mark.parametrize("support", SUPPORTS)
def test_mass_matrix_is_hessian_of_kinetic_energy_from_link_velocities(
    biped: Biped, rng: np.random.Generator, support: str
) -> None:
    """(3.4): ½ Σ (m v² + I ω²) from the point Jacobians equals ½ q̇ᵀ A q̇."""
    ch = biped.chain(support)
    q, dq, _ = random_states(rng, 100, WIDTH[support])
    v = ch.velocities(q, dq, list(ch.body_points))
    omega, _ = ch.split_rate(dq)
    ke = 0.5 * np.einsum("npi,npi,p->n", v, v, ch.masses) + 0.5 * omega**2 @ ch.inertias
    assert np.max(np.abs(ke - ch.kinetic_energy(q, dq))) < TIGHT


def _general_with_foot1_held(biped: Biped, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
    """Solve A q̈ + C q̇ + G = B Γ + J1ᵀ R1 of the general model (3.6) for [Γ (6), R1x, R1y, M1]."""
    qg, dqg, ddqg = biped.to_general(q, dq, ddq, support="single")
    lhs = biped.general.generalized_forces(qg, dqg, ddqg)
    system = np.empty((q.shape[0], 9, 9))
    system[:, :, :6] = biped.actuation_matrix("general")
    system[:, :, 6:] = np.swapaxes(biped.foot_jacobian(qg, 1), 1, 2)
    return np.linalg.solve(system, lhs[..., None])[..., 0]


def test_single_support_equals_general_model_held_by_constraint_forces(biped: Biped, rng: np.random.Generator) -> None:
    q, dq, ddq = random_states(rng, 400, 6)
    ss = biped.single_support(q, dq, ddq)
    sol = _general_with_foot1_held(biped, q, dq, ddq)
    assert np.max(np.abs(sol[:, :6] - ss.torque)) < AGREE
    assert np.max(np.abs(sol[:, 6:8] - ss.grf)) < AGREE  # the constraint forces are (3.11)


def test_grf_is_centre_of_mass_balance(biped: Biped, rng: np.random.Generator) -> None:
    """R1 = m (G̈ + g ŷ), (3.11), with G̈ from the second complex-step derivative along the motion."""
    q, dq, ddq = random_states(rng, 50, 6)
    h = 1e-4

    # G(q(t)) along q(t) = q + dq t + ½ ddq t², by a fourth-order central difference in t.
    def com_at(t: float) -> np.ndarray:
        return biped.single.centre_of_mass(q + dq * t + 0.5 * ddq * t * t)

    acc = (-com_at(2 * h) + 16 * com_at(h) - 30 * com_at(0.0) + 16 * com_at(-h) - com_at(-2 * h)) / (12 * h * h)
    m = biped.params.total_mass
    expected = m * (acc + np.array([0.0, biped.params.g]))
    # Finite differences in t: accurate to ~1e-6 N on forces of O(500) N.
    assert np.max(np.abs(biped.single_support(q, dq, ddq).grf - expected)) < 1e-5


def test_zmp_equals_centre_of_pressure_from_whole_robot_moment_balance(biped: Biped, rng: np.random.Generator) -> None:
    """Moment balance of all links about a ground point P: (Z − P) × R = Σ (p_k − P) × m_k (p̈_k + g ŷ) + I_k ä_k."""
    q, dq, ddq = random_states(rng, 400, 6, spread=0.4)
    ch = biped.single
    res = biped.single_support(q, dq, ddq)
    pts = list(ch.body_points)
    p = ch.positions(q, pts)
    acc = ch.accelerations(q, dq, ddq, pts)
    angle_acc, _ = ch.split_rate(ddq)
    ground_point = np.array([0.37, 0.0])  # any point on the ground line
    r = p - ground_point
    f = ch.masses[:, None] * (acc + np.array([0.0, biped.params.g]))
    moment = np.sum(r[..., 0] * f[..., 1] - r[..., 1] * f[..., 0], axis=1) + angle_acc @ ch.inertias
    x_cop = ground_point[0] + moment / np.sum(f[..., 1], axis=1)
    keep = np.abs(res.grf[:, 1]) > 50.0  # the ZMP is defined where the foot is loaded
    assert keep.sum() > 100
    assert np.max(np.abs(x_cop[keep] - res.zmp[keep])) < AGREE


def _passive_energy_drift(biped: Biped, q0: np.ndarray, dq0: np.ndarray, springs: Springs | None) -> float:
    def rhs(_t: float, y: np.ndarray) -> np.ndarray:
        q, dq = y[:6], y[6:]
        acc = biped.forward_dynamics(q, dq, np.zeros(6), "single", springs).ddq
        return np.concatenate([dq, acc])

    sol = solve_ivp(rhs, (0.0, 2.0), np.concatenate([q0, dq0]), method="DOP853", rtol=1e-10, atol=1e-10)
    assert sol.success, sol.message
    energy = biped.energy(sol.y[:6].T, sol.y[6:].T, "single", springs)
    return float(np.max(np.abs(energy - energy[0])) / abs(energy[0]))


@pytest.mark.parametrize("springs", [None, Springs(stiffness=(40.0, 80.0, 20.0, 20.0, 80.0, 40.0))])
def test_passive_single_support_conserves_energy(
    biped: Biped, rng: np.random.Generator, springs: Springs | None
) -> None:
    """2 s of passive motion from random states, solve_ivp rtol 1e-10: relative drift < 1e-7 (issue #2)."""
    for _ in range(2):
        q0 = rng.uniform(-0.5, 0.5, 6)
        dq0 = rng.uniform(-1.0, 1.0, 6)
        assert _passive_energy_drift(biped, q0, dq0, springs) < 1e-7


@pytest.mark.parametrize("support", SUPPORTS)
def test_forward_dynamics_inverts_inverse_dynamics(biped: Biped, rng: np.random.Generator, support: str) -> None:
    q, dq, _ = random_states(rng, 100, WIDTH[support])
    torque = rng.uniform(-100, 100, (100, 6))
    springs = Springs(stiffness=(10.0, 0.0, 30.0, 0.0, 50.0, 5.0), offset=(0.1, 0, 0, 0, -0.2, 0))
    fwd = biped.forward_dynamics(q, dq, torque, support, springs)
    if support == "single":
        back = biped.single_support(q, dq, fwd.ddq, springs)
        assert np.max(np.abs(back.torque - torque)) < AGREE
    elif support == "double":
        back = biped.double_support(q, dq, fwd.ddq, R2x=fwd.R2[:, 0], springs=springs)
        assert np.max(np.abs(back.torque - torque)) < AGREE
        assert np.max(np.abs(back.R2[:, 1] - fwd.R2[:, 1])) < AGREE
        toe_acc = biped.double.accelerations(q, dq, fwd.ddq, [biped.double.point_index("toe2")])
        assert np.max(np.abs(toe_acc)) < TIGHT  # the toe stays held
    else:
        ch = biped.general
        lhs = ch.generalized_forces(q, dq, fwd.ddq)
        theta = biped.joint_angles(q, "general")
        expected = (torque - springs.torque(theta)) @ biped.actuation_matrix("general").T
        assert np.max(np.abs(lhs - expected)) < AGREE


def test_parallel_kernel_equals_matrix_form(biped: Biped, rng: np.random.Generator) -> None:
    """Large batches take the multi-threaded compiled loop; it must agree with the matrix form too."""
    from multibody._kernels import PARALLEL_MIN_SAMPLES

    ch = biped.general
    q, dq, ddq = random_states(rng, PARALLEL_MIN_SAMPLES + 123, 9)
    assert np.max(np.abs(ch.generalized_forces(q, dq, ddq) - _matrix_form(ch, q, dq, ddq))) < TIGHT


@pytest.mark.parametrize("support", SUPPORTS)
def test_generic_link_forces_equal_the_compiled_kernel(biped: Biped, rng: np.random.Generator, support: str) -> None:
    """The array-generic path (used for complex steps and JAX) and the numba kernel compute the same forces."""
    ch = biped.chain(support)
    q, dq, ddq = random_states(rng, 100, WIDTH[support])
    compiled, reaction = ch.link_forces(q, dq, ddq)
    generic, generic_reaction = ch.link_forces(q + 0j, dq + 0j, ddq + 0j)
    assert np.max(np.abs(generic - compiled)) < TIGHT
    assert np.max(np.abs(generic_reaction - reaction)) < TIGHT
