"""Inverse dynamics of the Exudyn model: joint torques, contact reactions and ZMP for a given motion.

:meth:`multibody.exudyn_model.ExudynBiped.contact_forces` computes the residual r = M(z) z̈ − f(z, ż) of Exudyn's
equations in tree coordinates (z = S q, ż = S q̇, z̈ = S q̈) and splits it here:

* single support (3.9), (3.11), (3.14): Γ = r on the θ rows; (R1x, R1y, M1) = r on the held root rows (the
  constraint forces on the foot); ZMP = (M1 − h_p R1x) / R1y from the ankle.
* double support (3.15)–(3.20): the toe force R2 enters through Exudyn's toe Jacobian J (2 × 9):
  r = Pᵀ Γ + [R1; 0] + Jᵀ R2. The φ1 row (no actuator) gives R2y for the given R2x, the θ rows Γ = E + F R2x;
  R2x = None chooses it as the analytic model does (annex D, :func:`multibody.support_dynamics.optimal_r2x` on
  Exudyn's E, F).
* floating: Γ from the joint rows, the base rows in ``base``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import exudyn as exu
import numpy as np

from .support_dynamics import optimal_r2x

if TYPE_CHECKING:
    from .exudyn_model import ExudynBiped


@dataclass(frozen=True)
class ContactForces:
    """Joint torques and contact reactions from Exudyn's equations for a given motion.

    Attributes:
        torque: ``(n, 6)`` actuator torques Γ1..Γ6 (N·m); with springs, what the actuators still provide.
        R1: ``(n, 2)`` reaction on foot 1 (N): the flat stance foot in single support (3.11), the heel pivot
            in double support (3.19); zeros when floating.
        M1: ``(n,)`` moment of the ground on foot 1 about the stance ankle (N·m), single support; else zeros.
        R2: ``(n, 2)`` reaction on toe 2 (N) in double support (3.18); zeros otherwise.
        zmp: ``(n,)`` x of the ZMP (m): from the stance ankle in single support (3.14), in the double-support
            frame (origin heel 1) in double support (3.20); NaN when floating or where the normal force is 0.
        base: ``(n, 3)`` floating only: the generalised force the motion asks of the unactuated base
            coordinates (x_h, y_h, q5 rows of the tree), zero for a motion the free robot can perform.
    """

    torque: np.ndarray
    R1: np.ndarray
    M1: np.ndarray
    R2: np.ndarray
    zmp: np.ndarray
    base: np.ndarray


def checked_r2x(R2x: object | None, n: int, support: str) -> np.ndarray | None:
    """The given R2x as ``(n,)`` (a scalar broadcast), or None; a ValueError outside double support."""
    if R2x is not None and support != "double":
        raise ValueError("R2x: only the double-support model has a rear-toe reaction")
    if R2x is None:
        return None
    r2x = np.asarray(R2x, dtype=float).reshape(-1)
    if r2x.size not in (1, n):
        raise ValueError(f"R2x: expected a scalar or {n} values (one per sample), got {r2x.size}")
    if not np.all(np.isfinite(r2x)):
        raise ValueError("R2x: non-finite value")
    return np.broadcast_to(r2x, (n,)).copy()


def forces_from_residual(model: ExudynBiped, q: np.ndarray, r: np.ndarray, r2x: np.ndarray | None) -> ContactForces:
    """The residual r ``(n, 9)`` at the states q ``(n, k)`` of ``model`` split into torques and reactions (module
    docstring); ``r2x``: double support's given R2x ``(n,)``, or None for annex D's choice."""
    n = q.shape[0]
    zeros2 = np.zeros((n, 2))
    if model.support == "single":
        torque = r @ model.P.T
        R1, M1 = r[:, 0:2], r[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            zmp = (M1 - model.params.h_p * R1[:, 0]) / R1[:, 1]
        return ContactForces(torque, R1, M1, zeros2, zmp, np.zeros((n, 3)))
    if model.support == "double":
        return _double_support_forces(model, q, r, r2x)
    torque = r @ model.P.T
    return ContactForces(torque, zeros2, np.zeros(n), zeros2, np.full(n, np.nan), r[:, 0:3])


def _double_support_forces(model: ExudynBiped, q: np.ndarray, r: np.ndarray, r2x: np.ndarray | None) -> ContactForces:
    n = q.shape[0]
    z = q @ model.S.T
    toe_x = np.empty(n)
    e_gamma, f_gamma = np.empty((n, 6)), np.empty((n, 6))
    m2y, n_y = np.empty(n), np.empty(n)
    phi = 2  # the foot-1 rotation about the heel
    for i in range(n):
        model._set_state(z[i], np.zeros(model.n_z))
        jac = model._tree_jacobian([("toe2", "x"), ("toe2", "y")])  # (2, 9)
        toe_x[i] = model._marker("toe2", exu.OutputVariableType.Position)[0]
        # φ row: r_φ = J_φx R2x + J_φy R2y  →  R2y = M2y + N_y R2x.
        m2y[i] = r[i, phi] / jac[1, phi]
        n_y[i] = -jac[0, phi] / jac[1, phi]
        # θ rows: Γ = r_θ − J_θᵀ R2 = E + F R2x.
        j_theta = jac @ model.P.T  # (2, 6)
        e_gamma[i] = r[i] @ model.P.T - j_theta[1] * m2y[i]
        f_gamma[i] = -j_theta[0] - j_theta[1] * n_y[i]
    total = r[:, 0:2]  # the x, y rows carry R1 + R2 (both points move with the base)
    if r2x is None:
        r2x, _ = optimal_r2x(e_gamma, f_gamma, m2y, n_y, total[:, 0], total[:, 1], model.params.mu)
    torque = e_gamma + f_gamma * r2x[:, None]
    R2 = np.stack([r2x, m2y + n_y * r2x], axis=1)
    R1 = total - R2
    with np.errstate(divide="ignore", invalid="ignore"):
        zmp = (0.0 * R1[:, 1] + toe_x * R2[:, 1]) / (R1[:, 1] + R2[:, 1])
    return ContactForces(torque, R1, np.zeros(n), R2, zmp, np.zeros((n, 3)))
