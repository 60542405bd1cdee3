"""The stance-ankle torque limit that keeps the ZMP inside the stance foot (4.18) while a walk is tracked.

Why
---
The optimum keeps its ZMP inside the foot, but a walk is not the optimum: after a touchdown that came a few
ms early or late (a real actuator's tracking errors move the swing foot by tens of µm near the ground), the
next step starts 10–20 mrad and some 0.1 rad/s off the reference, and the tracking feedback asks the stance
ankle for tens of N·m more at once (measured with the electric drive on the chapter-5 gait-2 optimum, case
B2-knee at 0.7 m/s: +69 N·m instead of the reference's −5 N·m, the ZMP at 0.186 m beyond the toe edge at
0.117 m). A foot cannot take that: it would tip about its toe. A walking controller therefore limits the
stance-ankle torque to what the foot can carry, and lets the other joints correct the posture.

How (single support, stance foot flat)
--------------------------------------
At the sample's state (q, q̇) the joint torques and the ground reaction are affine in the accelerations
(the inverse dynamics (3.9) and the centre-of-mass balance (3.11)): Γ_joint = L_Γ + K_Γ q̈ and
R1 = L_R + K_R q̈ (:class:`cosim.state_dynamics.StateDynamics`, shared with the controller's computed torque).
With q̈ = K_Γ⁻¹ (Γ_joint − L_Γ) the reaction is affine in the torques, R1 = L_R + D (Γ_joint − L_Γ),
D = K_R K_Γ⁻¹, and so is the ZMP condition (3.14), (4.18) with a margin m:

    (−l_p + m) R1y ≤ Γ1 + S_px m_p g − h_p R1x ≤ (L_p − l_p − m) R1y.

Where the reference's own ZMP comes nearer an edge than m (the optimum may press it against the toe), that
side's bound moves out to the reference's ZMP plus m, at most to the edge itself: the guard then only cuts
what would tip the foot, and never trims an optimum that uses its foot to the edge (measured: a 5 mm bound on
the chapter-7 gait-3 optimum A at 1.2 m/s, whose ZMP runs along the toe, trimmed 74 samples of the ideal
actuator's walk and it missed its heel strike; it walks 4 steps untouched). Where the
demand violates the bounds, only the stance ankle's demand Γ1 is moved, to the nearest bound (each side
is affine in Γ1 with the other torques fixed). Γ_joint is the actuator torque less the K (θ − θ0) the
parallel springs spare it (3.21), (3.24). With the stance knee locked (chapter 7) the motion keeps θ̈2 = 0
and Γ2 is the lock's reaction: the map is taken on the 5 free accelerations and without the knee row.
The guard acts on the demand; with the look-ahead coupling the master also applies it to the torques the actuators
deliver over the step and corrects the stance ankle's demand for what its drive misses
(``cosim.guard_hook.guard_delivered``); the margin covers what is left.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from multibody import HYDROID, Biped, BipedParameters, Springs

from .state_dynamics import StateDynamics

#: Default margin (m) kept from the heel and toe edges: 2.5 % of the foot's 0.207 m length (Table 3.1).
ZMP_GUARD_MARGIN = 0.005


@dataclass
class GuardResult:
    """The limited demand and how much the stance ankle's demand was moved (N·m, 0 when the ZMP was inside)."""

    torque: np.ndarray
    change: float


class ZmpGuard:
    """Limits the stance ankle's demand so that the predicted ZMP stays inside the stance foot (module docstring).

    Args:
        margin: distance (m) kept from the heel and toe edges, ≥ 0 and less than half the foot.
        springs: the walk's parallel springs (their torque is part of the ankle's), or None.
        params: the robot.
        dynamics: the state's inverse dynamics, shared with the walk's controller (None: the guard's own).
    """

    def __init__(
        self,
        margin: float,
        springs: Springs | None = None,
        params: BipedParameters = HYDROID,
        dynamics: StateDynamics | None = None,
    ) -> None:
        foot = params.L_p
        if not (np.isfinite(margin) and 0.0 <= margin < 0.5 * foot):
            raise ValueError(f"ZMP guard margin must be in [0, {0.5 * foot:.4f}) m (half the foot), got {margin!r}")
        self.p = params
        self.springs = springs
        self.biped = Biped(params)
        self.dynamics = StateDynamics(params) if dynamics is None else dynamics
        self.heel, self.toe = -params.l_p, params.L_p - params.l_p  # the foot's edges from the ankle (4.18)
        self.margin = margin
        self.lo, self.hi = self.heel + margin, self.toe - margin
        self.c = params.S_px * params.m_p * params.g
        # θ = T q_ss (3.28): the knee lock keeps θ̈2 = T[1] q̈ = 0; its null space holds the free accelerations.
        ex_T = np.array(self.biped.joint_angles(np.eye(6), "single"))  # rows: θ of each unit q_ss
        self.T = ex_T.T
        row = self.T[1]
        self.N_lock = np.linalg.svd(row[None, :])[2][1:].T  # (6, 5)
        self._free = [0, 2, 3, 4, 5]  # the joint rows without the locked knee
        #: D = K_R K_Γ⁻¹ of the last state's maps, per knee lock (the master asks twice per state)
        self._reaction_maps: tuple | None = None
        self._reaction_map: dict[bool, np.ndarray] = {}
        #: the spring torque of the last state asked for (the master asks twice per step)
        self._spring_state: bytes | None = None
        self._spring: np.ndarray | None = None

    def _maps(self, q: np.ndarray, dq: np.ndarray) -> tuple:
        """(L_Γ, L_R, K_Γ, K_R, spring torque) at the state (q, q̇) (module docstring)."""
        L_G, L_R, K_G, K_R = self.dynamics.maps(q, dq)
        if self.springs is None:
            return L_G, L_R, K_G, K_R, None
        key = np.asarray(q, dtype=float).tobytes()
        if key != self._spring_state:
            self._spring_state, self._spring = key, self.springs.torque((self.T @ q)[None, :])[0]
        return L_G, L_R, K_G, K_R, self._spring

    def _reaction_matrix(self, knee_locked: bool) -> np.ndarray:
        """D = K_R K_Γ⁻¹ (2, 6) at the state of the last :meth:`_maps`, or with the knee locked K_R N (K_Γ,free N)⁻¹
        (2, 5) on the free torques (module docstring); computed once per state and lock."""
        maps = self.dynamics.maps_now()
        if maps is not self._reaction_maps:
            self._reaction_maps, self._reaction_map = maps, {}
        D = self._reaction_map.get(knee_locked)
        if D is None:
            _, _, K_G, K_R = maps
            if knee_locked:
                D = K_R @ self.N_lock @ np.linalg.inv(K_G[self._free] @ self.N_lock)
            else:
                D = K_R @ np.linalg.inv(K_G)
            self._reaction_map[knee_locked] = D
        return D

    def limit(
        self,
        q: np.ndarray,
        dq: np.ndarray,
        torque: np.ndarray,
        knee_locked: bool = False,
        zmp_ref: float | None = None,
    ) -> GuardResult:
        """The demand ``torque`` (6 role torques, actuators only) limited at the state ``q, dq`` (q_ss).

        ``zmp_ref``: the reference's own ZMP at this instant (m from the ankle); where the optimum goes nearer
        an edge than the margin, the bound on that side is moved out to it plus the margin, never past the
        edge (module docstring)."""
        L_G, L_R, _, _, spring = self._maps(q, dq)
        gamma = np.array(torque, dtype=float)
        joint = gamma.copy()
        if spring is not None:
            joint -= spring  # the springs spare K (θ − θ0), (3.24)
        # R1 = L_R + D (Γ − L_Γ), and its derivative in Γ1 is D's first column (Γ1 is the first free torque).
        D = self._reaction_matrix(knee_locked)
        R = L_R + D @ ((joint - L_G)[self._free] if knee_locked else joint - L_G)
        if R[1] <= 0.0:  # the foot lifts off whatever the ankle does: that is (4.17)'s failure, not the ZMP's
            return GuardResult(gamma, 0.0)
        d_ankle = D[:, 0]
        lo, hi = self.lo, self.hi
        if zmp_ref is not None and np.isfinite(zmp_ref):
            lo = max(min(lo, zmp_ref - self.margin), self.heel)
            hi = min(max(hi, zmp_ref + self.margin), self.toe)
        moment = joint[0] + self.c - self.p.h_p * R[0]
        # Each side as a + b Γ1 ≥ 0, b the derivative in Γ1 with the other torques fixed.
        f_lo, b_lo = moment - lo * R[1], 1.0 - self.p.h_p * d_ankle[0] - lo * d_ankle[1]
        f_hi, b_hi = hi * R[1] - moment, -1.0 + self.p.h_p * d_ankle[0] + hi * d_ankle[1]
        change = 0.0
        if f_lo < 0.0 and b_lo > 0.0:
            change = -f_lo / b_lo
        elif f_hi < 0.0 and b_hi < 0.0:
            change = -f_hi / b_hi
        gamma[0] += change
        return GuardResult(gamma, float(change))


__all__ = ["ZMP_GUARD_MARGIN", "GuardResult", "ZmpGuard"]
