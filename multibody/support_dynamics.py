"""Inverse dynamics in single and double support, ground reactions and ZMP, (3.9)–(3.20), annex D.

All functions are vectorised over samples: ``q, dq, ddq`` are ``(n, k)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._arrays import Array, array_namespace
from .chain import PlanarChain
from .kinematics import B_DS, B_SS, joint_angles
from .parameters import BipedParameters
from .springs import Springs

_B_SS_INV = np.linalg.inv(B_SS)

#: |b| below which a contact row a + b R2x ≥ 0 is taken as independent of R2x.
#: With heel 1 and toe 2 both on the ground line, R2x has no moment about
#: heel 1, so N_y (dimensionless) is 0 in exact arithmetic and ~1e-16 in floats;
#: dividing by it would give meaningless bounds of 1e16 N.
_ZERO_COEFFICIENT = 1e-9


@dataclass(frozen=True)
class SingleSupportDynamics:
    """Inverse dynamics of single support (stance foot 1 flat).

    Attributes:
        torque: ``(n, 6)`` actuator torques Γ_1..Γ_6 (N·m); with springs, what the actuators still provide.
        joint_torque: ``(n, 6)`` total joint torques (actuator + spring), the springless Γ of (3.9).
        spring_torque: ``(n, 6)`` K (θ − θ_0), the part the springs provide.
        grf: ``(n, 2)`` stance-foot reaction (R1x, R1y) (N), (3.11).
        zmp: ``(n,)`` x of the ZMP relative to the stance ankle (m), (3.14); meaningless where R1y ≤ 0.
    """

    torque: np.ndarray
    joint_torque: np.ndarray
    spring_torque: np.ndarray
    grf: np.ndarray
    zmp: np.ndarray


@dataclass(frozen=True)
class DoubleSupportDynamics:
    """Inverse dynamics of double support (heel of foot 1 pivoting, toe of foot 2 held), (3.15)–(3.20).

    Attributes:
        torque, joint_torque, spring_torque: as :class:`SingleSupportDynamics`.
        R1: ``(n, 2)`` reaction on the heel of the front foot 1 (N), (3.19).
        R2: ``(n, 2)`` reaction on the toe of the rear foot 2 (N); R2x as given or from annex D.
        zmp: ``(n,)`` ZMP x in the double-support frame (origin at heel 1), (3.20).
        r2x_clamp_feasible: ``(n,)`` True where annex D's interval of R2x satisfying no take-off and
            no slip on both feet was non-empty (always True when R2x is given).
    """

    torque: np.ndarray
    joint_torque: np.ndarray
    spring_torque: np.ndarray
    R1: np.ndarray
    R2: np.ndarray
    zmp: np.ndarray
    r2x_clamp_feasible: np.ndarray


def _spring_torque(springs: Springs | None, chain: PlanarChain, q: np.ndarray) -> np.ndarray:
    if springs is None:
        return np.zeros((q.shape[0], 6))
    angles, _ = chain.split(q)
    return springs.torque(joint_angles(angles))


def zmp_moment(params: BipedParameters, ankle_torque: Array, r_x: Array) -> Array:
    """Numerator of the flat-foot ZMP (3.14): ZMP · R1y = Γ1 + S_px m_p g − h_p R1x (ZMP from the ankle).

    Γ1 is the whole joint torque on the stance ankle (actuator plus spring).
    Constraints use ``−l_p R1y ≤ zmp_moment ≤ (L_p − l_p) R1y``, smooth where R1y → 0.
    """
    p = params
    return ankle_torque + p.S_px * p.m_p * p.g - p.h_p * r_x


def single_support(
    chain: PlanarChain,
    params: BipedParameters,
    q: np.ndarray,
    dq: np.ndarray,
    ddq: np.ndarray,
    springs: Springs | None = None,
) -> SingleSupportDynamics:
    """Γ from (3.9), R1 from the centre-of-mass balance (3.11), ZMP (3.14).

    Γ_joint = B_ss⁻¹ (A q̈ + C q̇ + G); the springs (3.21) spare K (θ − θ_0).
    The ZMP uses the total ankle torque, which is what the foot feels.
    """
    joint_torque, reaction = chain.link_forces(q, dq, ddq, transform=_B_SS_INV)
    r_x, r_y = reaction[:, 0], reaction[:, 1]
    spring = _spring_torque(springs, chain, q)
    with np.errstate(divide="ignore", invalid="ignore"):
        zmp = zmp_moment(params, joint_torque[:, 0], r_x) / r_y
    return SingleSupportDynamics(
        torque=joint_torque + spring if springs is not None else joint_torque,
        joint_torque=joint_torque,
        spring_torque=spring,
        grf=reaction,
        zmp=zmp,
    )


def _double_support_terms(
    chain: PlanarChain, q: Array, dq: Array, ddq: Array
) -> tuple[Array, Array, Array, Array, Array, Array]:
    """Γ = E + F R2x, R2y = M2y + N_y R2x (D.7)–(D.9), (D.15); plus Σ F_k and the toe position.

    Runs on numpy or JAX arrays (the gait-3 optimiser differentiates through it).
    """
    xp = array_namespace(q, dq, ddq)
    tau, sum_f = chain.link_forces(q, dq, ddq)
    toe = chain.point_index("toe2")
    jac = chain.jacobians(q, [toe])[:, 0]  # (n, 2, 7), (C.7)
    n = q.shape[0]
    actuation = xp.broadcast_to(xp.asarray(B_DS, dtype=jac.dtype), (n, 7, 6))
    system = xp.concatenate([actuation, jac[:, 1][:, :, None]], axis=2)
    rhs = xp.stack([tau, -jac[:, 0]], axis=2)  # solve for the R2x-free part and the R2x coefficient
    sol = xp.linalg.solve(system, rhs)
    e_gamma, f_gamma = sol[:, :6, 0], sol[:, :6, 1]
    m2y, n_y = sol[:, 6, 0], sol[:, 6, 1]
    toe_x = chain.positions(q, [toe])[:, 0, 0]
    return e_gamma, f_gamma, m2y, n_y, sum_f, toe_x


def double_support_terms(
    chain: PlanarChain, q: Array, dq: Array, ddq: Array
) -> tuple[Array, Array, Array, Array, Array, Array]:
    """Public name of the annex-D decomposition (E, F, M2y, N_y, Σ F_k, toe-2 x), numpy or JAX."""
    return _double_support_terms(chain, q, dq, ddq)


def optimal_r2x(
    e_gamma: Array,
    f_gamma: Array,
    m2y: Array,
    n_y: Array,
    m1x: Array,
    m1y_total: Array,
    mu: float,
) -> tuple[Array, Array]:
    """R2x minimising ΓᵀΓ, clamped to no take-off and no slip on both feet (annex D).

    With Γ = E + F R2x (D.9) the unconstrained optimum is R2x* = −FᵀE / FᵀF (D.11).
    Every contact condition is linear in R2x, a + b R2x ≥ 0:

        R2y = M2y + N_y R2x ≥ 0,           R1y = Σ_y − M2y − N_y R2x ≥ 0      (no take-off)
        μ R2y ∓ R2x ≥ 0,                  μ R1y ∓ R1x ≥ 0, R1x = Σ_x − R2x   (no slip, (4.19))

    Their intersection is an interval; R2x* is clamped into it (D.13). Where it
    is empty, the no-take-off interval alone is used (the thesis checks take-off
    first, D.1.1.1), and where that is empty too, R2x* itself (D.14); those
    samples are flagged infeasible so the optimiser sees the violation.

    Runs on numpy or JAX arrays (piecewise smooth: the clamps are ``where`` selections).

    Args:
        e_gamma, f_gamma: ``(n, 6)``; m2y, n_y: ``(n,)``; m1x, m1y_total: Σ_k F_k along x and y ``(n,)``
            (R1x = m1x − R2x, R1y = m1y_total − R2y).

    Returns:
        R2x ``(n,)`` and a feasibility flag ``(n,)``.
    """
    xp = array_namespace(e_gamma, f_gamma, m2y, n_y, m1x, m1y_total)
    ff = xp.sum(f_gamma * f_gamma, axis=1)
    fe = xp.sum(f_gamma * e_gamma, axis=1)
    safe_ff = xp.where(ff > 0, ff, 1.0)
    r_opt = xp.where(ff > 0, -fe / safe_ff, 0.0)
    m1y = m1y_total - m2y
    # Rows: (a, b) of a + b R ≥ 0.
    takeoff = [(m2y, n_y), (m1y, -n_y)]
    slip = [
        (mu * m2y, mu * n_y - 1.0),
        (mu * m2y, mu * n_y + 1.0),
        (mu * m1y - m1x, -mu * n_y + 1.0),
        (mu * m1y + m1x, -mu * n_y - 1.0),
    ]

    def interval(rows: list[tuple[Array, Array]]) -> tuple[Array, Array, Array]:
        lo = xp.full(r_opt.shape, -xp.inf, dtype=r_opt.dtype)
        hi = xp.full(r_opt.shape, xp.inf, dtype=r_opt.dtype)
        ok = xp.ones(r_opt.shape, dtype=bool)
        for a, b_raw in rows:
            b = xp.where(xp.abs(b_raw) < _ZERO_COEFFICIENT, 0.0, b_raw)
            bound = -a / xp.where(b != 0, b, 1.0)
            lo = xp.where(b > 0, xp.maximum(lo, bound), lo)
            hi = xp.where(b < 0, xp.minimum(hi, bound), hi)
            ok = ok & ((b != 0) | (a >= 0))
        return lo, hi, ok & (lo <= hi)

    lo_all, hi_all, ok_all = interval(takeoff + slip)
    lo_to, hi_to, ok_to = interval(takeoff)
    r2x = xp.where(
        ok_all,
        xp.clip(r_opt, lo_all, hi_all),
        xp.where(ok_to, xp.clip(r_opt, lo_to, hi_to), r_opt),
    )
    return r2x, ok_all


def double_support(
    chain: PlanarChain,
    params: BipedParameters,
    q: np.ndarray,
    dq: np.ndarray,
    ddq: np.ndarray,
    r2x: np.ndarray | None = None,
    springs: Springs | None = None,
) -> DoubleSupportDynamics:
    """Γ and R2y from (3.18) for a given R2x, R1 from (3.19), ZMP from (3.20).

    With ``r2x=None`` R2x is chosen by :func:`optimal_r2x` (annex D) on the
    actuator torques (springs included).
    """
    e_joint, f_gamma, m2y, n_y, sum_f, toe_x = _double_support_terms(chain, q, dq, ddq)
    spring = _spring_torque(springs, chain, q)
    if r2x is None:
        r2x, feasible = optimal_r2x(e_joint + spring, f_gamma, m2y, n_y, sum_f[:, 0], sum_f[:, 1], params.mu)
    else:
        feasible = np.ones(q.shape[0], dtype=bool)
    joint_torque = e_joint + f_gamma * r2x[:, None]
    r2y = m2y + n_y * r2x
    r1 = np.stack([sum_f[:, 0] - r2x, sum_f[:, 1] - r2y], axis=1)
    r2 = np.stack([r2x, r2y], axis=1)
    heel_x = 0.0  # the double-support frame's origin is heel 1
    with np.errstate(divide="ignore", invalid="ignore"):
        zmp = (heel_x * r1[:, 1] + toe_x * r2y) / (r1[:, 1] + r2y)
    return DoubleSupportDynamics(
        torque=joint_torque + spring,
        joint_torque=joint_torque,
        spring_torque=spring,
        R1=r1,
        R2=r2,
        zmp=zmp,
        r2x_clamp_feasible=feasible,
    )
