"""Forward dynamics: q̈ from Γ, for the passive (Γ = 0) and the actuated model.

* single support (3.9): A q̈ = B_ss (Γ − K(θ − θ_0)) − C q̇ − G;
* double support (3.15)–(3.16): the toe of foot 2 held by its reaction R2,
  [A, −J2ᵀ; J2, 0] [q̈; R2] = [B (Γ − K(θ − θ_0)) − C q̇ − G; −J̇2 q̇];
* general (floating, no contact): A q̈ = B (Γ − K(θ − θ_0)) − C q̇ − G.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .chain import PlanarChain
from .kinematics import B_DS, B_GENERAL, B_SS, joint_angles
from .springs import Springs

_ACTUATION = {"single": B_SS, "double": B_DS, "general": B_GENERAL}


@dataclass(frozen=True)
class ForwardDynamics:
    """Accelerations ``ddq (n, k)`` and, in double support, the toe reaction ``R2 (n, 2)`` (else None)."""

    ddq: np.ndarray
    R2: np.ndarray | None


def forward_dynamics(
    chain: PlanarChain,
    support: str,
    q: np.ndarray,
    dq: np.ndarray,
    torque: np.ndarray,
    springs: Springs | None = None,
) -> ForwardDynamics:
    """Accelerations produced by the actuator torques ``torque (n, 6)``."""
    joint_torque = torque
    if springs is not None:
        angles, _ = chain.split(q)
        joint_torque = torque - springs.torque(joint_angles(angles))
    bias = chain.generalized_forces(q, dq, np.zeros_like(dq))  # C q̇ + G
    rhs = joint_torque @ _ACTUATION[support].T - bias
    mass = chain.mass_matrix(q)
    if support != "double":
        return ForwardDynamics(ddq=np.linalg.solve(mass, rhs[..., None])[..., 0], R2=None)
    toe = [chain.point_index("toe2")]
    jac = chain.jacobians(q, toe)[:, 0]
    bias_acc = chain.accelerations(q, dq, np.zeros_like(dq), toe)[:, 0]  # J̇2 q̇
    n, k = q.shape
    system = np.zeros((n, k + 2, k + 2))
    system[:, :k, :k] = mass
    system[:, :k, k:] = -np.swapaxes(jac, 1, 2)
    system[:, k:, :k] = jac
    full_rhs = np.concatenate([rhs, -bias_acc], axis=1)
    sol = np.linalg.solve(system, full_rhs[..., None])[..., 0]
    return ForwardDynamics(ddq=sol[:, :k], R2=sol[:, k:])
