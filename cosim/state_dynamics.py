"""The single-support inverse dynamics at a measured state, affine in the accelerations: :class:`StateDynamics`.

At a state (q, q̇) of single support (stance foot flat on the ground, q_ss of model.md §1) the joint torques
and the ground reaction that an acceleration q̈ takes are affine in q̈ (the inverse dynamics (3.9) and the
centre-of-mass balance (3.11)):

    Γ_joint = L_Γ + K_Γ q̈,    R1 = L_R + K_R q̈,

with L_Γ = B_ss⁻¹ (C q̇ + G) and K_Γ = B_ss⁻¹ A. Both are evaluated in one batch of 7 accelerations (0 and the
unit vectors) with the analytic chain (``multibody.chain.PlanarChain.link_forces``), once per state: the
walk's controller (:class:`cosim.master.Controller`, computed torque) and the ZMP guard
(:class:`cosim.zmp_guard.ZmpGuard`) ask for the same state at every communication step and share one
instance. Γ_joint is the torque across each joint, the parallel springs' part included (3.21).
"""

from __future__ import annotations

import numpy as np

from multibody import HYDROID, Biped, BipedParameters
from multibody.kinematics import B_SS

_BATCH_DDQ = np.vstack([np.zeros(6), np.eye(6)])
#: Joint torques from the chain's generalised forces in single support, Γ = B_ss⁻¹ Q (3.9).
B_SS_INV = np.linalg.inv(B_SS)


class StateDynamics:
    """L_Γ, L_R, K_Γ, K_R of the module docstring at a state, computed once per state.

    Args:
        params: the robot.
    """

    def __init__(self, params: BipedParameters = HYDROID) -> None:
        self.chain = Biped(params).chain("single")
        self._q7, self._dq7 = np.empty((7, 6)), np.empty((7, 6))
        self._state: tuple[bytes, bytes] | None = None
        self._map: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] = ()  # type: ignore[assignment]

    def maps(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(L_Γ (6,), L_R (2,), K_Γ (6, 6), K_R (2, 6))`` at the state (q, q̇), q_ss (module docstring)."""
        key = (np.asarray(q, dtype=float).tobytes(), np.asarray(dq, dtype=float).tobytes())
        if key != self._state:
            self._q7[:] = q
            self._dq7[:] = dq
            jt, reaction = self.chain.link_forces(self._q7, self._dq7, _BATCH_DDQ, transform=B_SS_INV)
            L_G, L_R = jt[0], reaction[0]
            self._state, self._map = key, (L_G, L_R, (jt[1:] - L_G).T, (reaction[1:] - L_R).T)
        return self._map

    def maps_now(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The maps of the last state :meth:`maps` was asked for (the same object while the state is the same)."""
        return self._map

    def joint_torques(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        """Γ_joint (6,) that gives the accelerations ``ddq`` (q_ss) at the state (q, q̇): the inverse dynamics (3.9)."""
        L_G, _, K_G, _ = self.maps(q, dq)
        return L_G + K_G @ ddq

    def reference_torques(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        """Γ_joint ``(n, 6)`` of the inverse dynamics (3.9) along ``n`` states and accelerations, batched."""
        return self.chain.link_forces(q, dq, ddq, transform=B_SS_INV)[0]


def ideal_joint_compensation(mass: np.ndarray, ideal: list[int], fmu: list[int], fmu_error: np.ndarray) -> np.ndarray:
    """The change ΔΓ_I of the ideal joints' torques that keeps their accelerations when the FMU joints deliver
    ``fmu_error`` (ΔΓ_F = delivered − demanded) more than asked: ΔΓ_I = −W_II⁻¹ W_IF ΔΓ_F with W = M⁻¹.

    From M θ̈ = Γ − h: θ̈_I changes by W_II ΔΓ_I + W_IF ΔΓ_F, which is 0 for that ΔΓ_I.

    Args:
        mass: the joint-space mass matrix M ``(m, m)`` of the free joints (symmetric positive definite).
        ideal, fmu: positions in ``mass`` of the ideal joints that compensate and of the FMU joints.
        fmu_error: ``(len(fmu),)`` ΔΓ_F.
    """
    W = np.linalg.inv(mass)
    return -np.linalg.solve(W[np.ix_(ideal, ideal)], W[np.ix_(ideal, fmu)] @ np.asarray(fmu_error, dtype=float))


__all__ = ["B_SS_INV", "StateDynamics", "ideal_joint_compensation"]
