"""The tracking controller of the co-simulation: the reference's feed-forward, a mass-matrix-shaped PD on the joint
angles and the computed-torque correction, tabulated once per support on the communication grid."""

from __future__ import annotations

import math

import numpy as np

from multibody import Biped
from multibody.kinematics import B_DS

from .reference import ReferenceGait, theta_of
from .settings import Gains
from .state_dynamics import StateDynamics


class Controller:
    """Feed-forward plus mass-matrix-shaped PD on the joint angles (:class:`cosim.settings.Gains`).

    Γ_ref(t_k) = Γ_ff(τ_k + h) + M_θ(τ_k) (ω_n² e + 2ζω_n ė), with τ_k = t_k − t_step the time in the step,
    e = θ_ref(τ_k) − θ(t_k) and ė = θ̇_ref(τ_k) − θ̇(t_k). Why the feed-forward at τ_k + h: Exudyn's trapezoidal rule
    (Newmark γ = ½) uses the accelerations at both ends of a step, and the start-of-step acceleration was
    computed with the previous step's held torque, so a torque held over step k acts as (Γ_k−1 + Γ_k)/2.
    Sampling at τ_k + h makes that mean Γ_ff(τ_k + h/2) + O(h²), the midpoint value.
    Γ_ff is the inverse dynamics (3.9) of the reference; Γ2 is 0 while the stance knee is locked.
    Everything that depends on τ only is tabulated once on the grid τ_k = t0 + k h (every phase starts its
    Exudyn steps at its own start, so the grid is the same for every step).

    Computed torque (:attr:`cosim.settings.CoSimSettings.computed_torque`): in single support the law adds
    ΔΓ = ID(q, q̇, q̈_ref(τ_k)) − ID(q_ref, q̇_ref, q̈_ref)(τ_k), the change of the inverse dynamics (3.9) from the
    reference's state to the measured one (:class:`cosim.state_dynamics.StateDynamics`). Without it the error
    dynamics are ë + 2ζω_n ė + (ω_n² + M_θ⁻¹ ∂G_θ/∂θ) e ≈ 0: gravity's stiffness about the reference adds to the
    feedback's, and on the stance leg it is negative (the stance knee folding under the trunk). With ΔΓ the error
    dynamics are the designed ones up to M_θ's own change, a second-order term. The parallel springs' K e is not
    compensated: it only adds stiffness. With the stance knee locked its row is the lock's and is dropped, as the
    feed-forward's. In double support the law adds the same change of the double-support inverse dynamics
    (3.15)–(3.20), R2x by annex D at each state, so the split of the load between the feet is the measured state's.

    Gait 3 has one controller per support (:class:`cosim.coupling.TorqueLaw`): ``support="double"`` tracks the
    double-support phase in q_ds (θ = T_ds q_ds, (3.28) with the front foot angle q_p1), its feed-forward is
    (3.15)–(3.20) with R2x by annex D, as the optimiser's; the single-support one starts its grid at t0 = T_ds.
    In double support the feedback acts on the free motions of the closed chain (:meth:`_double_support_feedback`).
    """

    def __init__(
        self,
        reference: ReferenceGait,
        h: float,
        gains: Gains,
        feedback: bool,
        horizon: float,
        lead: float = 0.0,
        support: str = "single",
        dynamics: StateDynamics | None = None,
    ) -> None:
        self.ref, self.h = reference, h
        biped = Biped()
        n = math.ceil(horizon / h) + 2
        t0 = reference.double_time if support == "single" else 0.0
        tau = t0 + np.arange(n) * h
        mid = tau + h + lead  # see the class docstring; lead: the actuator's known delay
        T_ss = np.array(biped.joint_angles(np.eye(6), "single")).T  # θ = T q_ss (3.28), as the ZMP guard's
        self.double = support == "double"
        on = feedback and (gains.omega_n > 0 or gains.zeta > 0)
        if self.double:
            self.T = theta_of(np.eye(7)).T  # θ = T_ds q_ds
            q, dq, ddq = reference.double.state(tau)  # type: ignore[union-attr]  # q_ds on the grid
            # The step that ends at the toe impact takes the feed-forward at T_ds, not extrapolated past it.
            self.ff = reference.double_feed_forward(np.minimum(mid, reference.double_time), biped)
        else:
            self.T = T_ss
            q, dq, ddq = reference.state(tau)  # q_ss on the grid
            self.ff = reference.feed_forward(mid, biped)
        self.theta_ref, self.dtheta_ref = reference.theta(tau, support)
        #: the reference's joint accelerations θ̈_ref = T q̈_ref on the grid (n, 6) (the step-mean joints' rate)
        self.ddtheta_ref = ddq @ self.T.T
        if self.double:
            self.q_ref, self.dq_ref = q, dq
            if on:
                self._double_support_feedback(biped, q, gains)
            M = None
        else:
            # M_θ on the grid (computed once: the gains and the interface damper's inertias share it)
            M = self._mass(biped, q, T_ss)
        if M is not None and on:
            self.Kp = gains.omega_n**2 * M
            self.Kd = 2.0 * gains.zeta * gains.omega_n * M
        else:
            self.Kp = self.Kd = None
        #: each joint's own inertia on the grid (n, 6), diag M_θ (the interface damper's criterion); None in
        #: double support, where every FMU's damper is applied
        self.inertia = None if self.double or M is None else np.einsum("nii->ni", M)
        #: the reference's own ZMP on the grid (n,), single support (3.14): the ZMP guard never holds the walk
        #: tighter than the optimum itself goes (cosim.zmp_guard); None in double support
        self.zmp_ref = None
        if not self.double:
            self.zmp_ref = np.asarray(
                biped.single_support(q, dq, ddq, springs=reference.spring_model()).zmp, dtype=float
            )
        self.feedback_ds = self.double and on
        #: the stance knee's feed-forward before the knee lock zeroes it: the lock's torque in a knee-locked gait,
        #: which the knee's actuator takes while a landing knee is on its way to its latch (CoSimSettings.knee_latch)
        self.ff_knee = self.ff[:, 1].copy()
        if reference.knee_locked and not self.double:  # gait 3 locks the stance knee in single support only
            self.ff[:, 1] = 0.0
        self.n = n
        self._computed_torque(biped, dynamics, q, dq, ddq)

    def _double_support_feedback(self, biped: Biped, q_ds: np.ndarray, gains: Gains) -> None:
        """The double-support feedback on the free motions of the closed chain, tabulated on the grid.

        The closed chain (rear toe on the ground) has 5 degrees of freedom for 6 joints: feedback on the θ errors
        would push against the toe constraint (the reactions ring and the heel lifts). The errors are projected on
        the free motions N (null space of the toe Jacobian, orthonormal) and the torques solve Nᵀ B Γ = Nᵀ A N a,
        least norm, with a the critically damped correction of the free coordinates: every free mode gets
        ë + 2ζω ė + ω² e = 0.
        """
        A = biped.mass_matrix(q_ds, "double")  # (n, 7, 7)
        J = biped.jacobian("toe2", q_ds, "double")  # (n, 2, 7)
        Nt = np.linalg.svd(J)[2][:, 2:]  # (n, 5, 7): Nᵀ, the free motions, batched over the grid
        self.P = Nt
        N = np.swapaxes(Nt, 1, 2)
        self.G = np.linalg.pinv(Nt @ B_DS) @ Nt @ A @ N
        self.w2, self.c = gains.omega_n**2, 2.0 * gains.zeta * gains.omega_n

    def _computed_torque(
        self, biped: Biped, dynamics: StateDynamics | None, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray
    ) -> None:
        """Tabulate the computed torque's reference terms (class docstring) on the grid of the phase's coordinates.

        Single support: ``dynamics``, the state's inverse dynamics, with the reference's accelerations and inverse
        dynamics; None where the feedback is off or the correction not asked for. Double support: the biped whose
        inverse dynamics (3.15)–(3.20) with annex D's R2x is taken at the measured state (``biped_ds``), else None.
        """
        self.dynamics = dynamics if self.Kp is not None else None
        if self.dynamics is not None:
            self.ddq_ref = np.ascontiguousarray(ddq)
            self.id_ref = self.dynamics.reference_torques(q, dq, ddq)
        self.biped_ds = None
        if self.feedback_ds and dynamics is not None:
            self.biped_ds = biped
            self.ddq_ref = np.ascontiguousarray(ddq)
            self.id_ref = np.array(biped.double_support(q, dq, ddq).torque)

    @staticmethod
    def _mass(biped: Biped, q_k: np.ndarray, T_ss: np.ndarray) -> np.ndarray:
        """M_θ = T⁻ᵀ A(q) T⁻¹ at the grid states (n, 6, 6), single support (3.28)."""
        A = biped.mass_matrix(q_k, "single")  # (n, 6, 6) in q_ss
        Tinv = np.linalg.inv(T_ss)
        return np.einsum("ji,njk,kl->nil", Tinv, A, Tinv)

    def index(self, tau: float) -> int:
        k = round(tau / self.h)
        return min(max(k, 0), self.n - 1)

    def torque_ref(self, k: int, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Γ_ref at grid point k for the phase's coordinates q, q̇ (q_ss, or q_ds in double support)."""
        out = self.ff[k].copy()
        if self.Kp is not None:
            e = self.theta_ref[k] - self.T @ q
            de = self.dtheta_ref[k] - self.T @ dq
            out += self.Kp[k] @ e + self.Kd[k] @ de
            if self.dynamics is not None:
                out += self.dynamics.joint_torques(q, dq, self.ddq_ref[k]) - self.id_ref[k]
        elif self.feedback_ds:
            a = self.P[k] @ (self.w2 * (self.q_ref[k] - q) + self.c * (self.dq_ref[k] - dq))
            out += self.G[k] @ a
            if self.biped_ds is not None:
                now = self.biped_ds.double_support(q[None], dq[None], self.ddq_ref[k][None]).torque
                out += np.asarray(now)[0] - self.id_ref[k]
        return out


__all__ = ["Controller"]
