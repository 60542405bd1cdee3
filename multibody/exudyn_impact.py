"""Exudyn's own impact map for the floating model, (3.35), (3.39), (3.42), (3.45), (3.46).

Exudyn has no impact map for kinematic trees (its contact elements are penalty or restitution models), so
:meth:`multibody.exudyn_model.ExudynBiped.impact` solves the thesis' impact equations

    ``[M, −Jᵀ; J, 0] [ż⁺; I] = [M ż⁻; 0]``

with Exudyn's mass matrix M of the free robot and the Jacobian J of what is held after the impact, built column by
column from Exudyn's marker velocities (points) and link angular velocities (foot angles); knee rows are the
tree's knee coordinates. The kinds and the impulse labels are those of :mod:`multibody.impacts`.
"""

from __future__ import annotations

import numpy as np

from .impacts import REAR_KINDS, solve_sliding_impact


def impact_rows(kind: str) -> tuple[list[tuple[str, str]], tuple[str, ...], tuple[int, ...]]:
    """Held quantities of an impact: Jacobian rows, impulse labels and knee rows (θ index 1..6).

    A row is ``(point, "x"|"y")`` for a point velocity component or ``(link, "angle")`` for a link's angular velocity.
    """
    flat2 = [("sole2", "x"), ("sole2", "y"), ("foot2", "angle")]
    flat1 = [("sole1", "x"), ("sole1", "y"), ("foot1", "angle")]
    if kind == "flat":
        return flat2, ("I2x", "I2y", "M2"), ()
    if kind == "heel":
        rows = [("heel1", "x"), ("heel1", "y"), ("toe2", "x"), ("toe2", "y")]
        return rows, ("I1x_heel", "I1y_heel", "I2x_toe", "I2y_toe"), ()
    if kind == "toe":
        return flat1, ("I1x", "I1y", "M1"), ()
    if kind == "flat_knee_locked":
        return flat2, ("I2x", "I2y", "M2", "Ik2"), (5,)
    if kind in REAR_KINDS:
        point = REAR_KINDS[kind]
        rows = [*flat1, (f"{point}2", "x"), (f"{point}2", "y")]
        labels = ("I1x", "I1y", "M1", f"I2x_{point}", f"I2y_{point}")
        if kind.endswith("_knee_locked"):
            return rows, (*labels, "Ik1"), (2,)
        return rows, labels, ()
    return flat1, ("I1x", "I1y", "M1", "Ik1"), (2,)


def solve_impact(
    mass: np.ndarray,
    jac: np.ndarray,
    dz: np.ndarray,
    kind: str,
    labels: tuple[str, ...],
    friction: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Post-impact tree velocity ż⁺ ``(9,)`` and impulses ``(m,)`` of one sample (module docstring).

    ``friction``: c = ±μ, the rear toe or heel slides through the impact (:mod:`multibody.impacts`, "Sliding rear
    toe"): its tangential velocity free, its tangential impulse c times the normal one.
    """
    if friction is not None:
        point = REAR_KINDS[kind]
        dz_plus, impulse = solve_sliding_impact(
            mass[None], jac[None], dz[None], labels.index(f"I2x_{point}"), labels.index(f"I2y_{point}"), friction
        )
        return dz_plus[0], impulse[0]
    n_z, m = mass.shape[0], jac.shape[0]
    system = np.zeros((n_z + m, n_z + m))
    system[:n_z, :n_z] = mass
    system[:n_z, n_z:] = -jac.T
    system[n_z:, :n_z] = jac
    rhs = np.concatenate([mass @ dz, np.zeros(m)])
    sol = np.linalg.solve(system, rhs)
    return sol[:n_z], sol[n_z:]
