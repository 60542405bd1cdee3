"""The FMU coupling: the torque law that :func:`multibody.exudyn_simulation.simulate_walk` calls at the start of every
Exudyn step t_k (``sampling="step"``), holding its torque over [t_k, t_k+1].

At each call the law maps the stance/swing roles onto the physical joints (:mod:`cosim.roles`), computes the demand
(:class:`cosim.controller.Controller`, limited by the ZMP guard (4.18), :mod:`cosim.zmp_guard`), hands it to the
actuators with each joint's working mode, rate and angle (:mod:`cosim.fmu_stepping`) and returns their torque by role.
Two couplings (:attr:`cosim.settings.CoSimSettings.coupling`):

* ``"lookahead"``: every FMU is stepped over [t_k, t_k + h] at once and its torque over the step acts over it; the
  step that an impact cuts to τ < h is redone from the FMU state saved before it. Each step may also probe the FMUs'
  sensitivities (:mod:`cosim.interface_damping`), let the ideal joints take up the FMU joints' errors
  (:mod:`cosim.decoupling`) and check the ZMP of the delivered torques (:mod:`cosim.guard_hook`).
* ``"delayed"``: the FMUs follow the multibody step just taken, [t_k−1, t_k], with its mean rate Δθ/Δt, and their
  torque acts one step later; used for FMUs that cannot save their state.

The ideal built-in acts at once in both. Actuator inertia (the FMUs' ``J_reflected``) is not added to the plant: the
gaits are optimised with the links of Table 3.1 only, and an armature in Exudyn alone would make the tracked optimum
dynamically inconsistent with the plant.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from multibody import HYDROID

from .actuators import ActuatorError
from .controller import Controller
from .decoupling import ideal_joint_demands
from .fmu_stepping import FmuBank, Snapshot, StepInputs
from .guard_hook import guard_delivered
from .recording import Recorder, StepRecord
from .reference import ReferenceGait
from .roles import StepRoles
from .settings import MAX_DAMPING_STEP, CoSimSettings
from .state_dynamics import StateDynamics
from .zmp_guard import ZmpGuard


class AbortError(Exception):
    """Ends the walk from inside the torque law (actuator failure)."""


class _Sample(NamedTuple):
    """The state a call of the law is made at: the phase's coordinates, the controller's grid point, the role
    rates and the physical angles."""

    t: float
    q: np.ndarray
    dq: np.ndarray
    k: int
    dtheta: np.ndarray
    theta_phys: np.ndarray


class TorqueLaw:
    """The torque law handed to ``simulate_walk``: roles, controller and actuators per step.

    The walk calls :meth:`set_knee_lock` and :meth:`start_phase` or :meth:`continue_phase` before each phase,
    the law itself (``law(t, q, dq)`` → Γ by role) at every step, and :meth:`joint_damping` for the interface damper
    of the step just commanded.
    """

    def __init__(self, reference: ReferenceGait, settings: CoSimSettings, actuators: list, mode_inputs: list) -> None:
        self.ref, self.s = reference, settings
        self.roles = StepRoles(reference, mode_inputs)
        self.bank = FmuBank(actuators, settings, self.roles.modes, self.roles.mode_codes)
        self.c_role = np.zeros(6)
        self.omega_role = np.zeros(6)
        lead = settings.feed_forward_lead
        if lead is None:
            lead = 0.0 if (self.bank.ideal or self.bank.lookahead) else settings.h
        #: the single-support inverse dynamics at the measured state, shared by the computed torque and the ZMP guard
        self.dynamics = StateDynamics(HYDROID)
        self.controllers = {
            support: Controller(
                reference,
                settings.h,
                settings.gains,
                settings.feedback,
                settings.max_phase_duration,
                lead,
                support,
                self.dynamics if settings.computed_torque else None,
            )
            for support in (("single", "double") if reference.double is not None else ("single",))
        }
        self.controller = self.controllers["double" if reference.double is not None else "single"]
        self._T_inv = np.linalg.inv(self.controllers["single"].T)  # θ = T q_ss (3.28), for the decoupling
        #: the stance-ankle limit that keeps the ZMP in the foot (cosim.zmp_guard), single support; None: off
        self.guard = (
            None
            if settings.zmp_guard is None
            else ZmpGuard(settings.zmp_guard, reference.spring_model(), HYDROID, self.dynamics)
        )
        self.T = self.controller.T
        self.recorder = Recorder(settings.progress)

    # ------------------------------------------------------------------ the walk's protocol
    def set_knee_lock(self, engaged: bool) -> None:
        """Whether the stance knee's lock is engaged in the coming phase (False while a landing knee is on its way to
        its latch, :attr:`CoSimSettings.knee_latch`): the knee is then driven by its actuator in normal mode, with the
        reference's lock torque as its feed-forward (:attr:`Controller.ff_knee`)."""
        self.roles.set_knee_lock(engaged)

    def start_phase(self, phase: int, support: str, t: float) -> None:
        self.roles.start_phase(phase, support, t)
        self.controller = self.controllers[support]
        self.T = self.controller.T

    def continue_phase(self, phase: int, t: float) -> None:
        """A phase that goes on with the current step (a rear-toe contact taken up or let go)."""
        self.roles.continue_phase(phase, t)

    def joint_damping(self) -> tuple[np.ndarray, np.ndarray]:
        """The interface damper of the step just commanded, by role: (c, ω_k) (multibody.exudyn_model,
        ``_PhaseRun.set_damping``; :mod:`cosim.interface_damping`)."""
        return self.c_role, self.omega_role

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        roles, bank = self.roles, self.bank
        theta = self.T @ q
        dtheta = self.T @ dq
        theta_phys = np.empty(6)
        theta_phys[:] = roles.sign * theta[roles.index]
        k = self.controller.index(t - roles.t_phase)
        ref, guard_change = self._demand(k, q, dq)
        if bank.t_prev is None:  # the warm-up holds the first demand
            bank.torque_ref_phys = roles.sign * ref[roles.index]
        try:
            bank.sync(t, theta_phys, roles.sign * dtheta[roles.index])
        except ActuatorError as exc:
            raise AbortError(str(exc)) from None
        bank.torque_ref_phys = roles.sign * ref[roles.index]
        modes, codes = self._hold_modes(t, ref)
        if bank.lookahead:  # step the FMUs over [t, t + h] now; their torque over it acts over the step
            sample = _Sample(t, q, dq, k, dtheta, theta_phys)
            omega_role, c_phys, guard_change = self._step_ahead(sample, ref, guard_change)
        else:  # delayed coupling (or all ideal): the ideal joints act at once
            bank.set_ideal_demands(roles.mode_codes)
            omega_role, c_phys = np.array(dtheta, dtype=float), np.zeros(6)
        gamma = np.empty(6)
        gamma[roles.index] = roles.sign * bank.torques()
        # The interface damper of this step, by role (Γ_role = s Γ_phys and ω_role = s ω_phys, so c is the same).
        self.c_role = np.zeros(6)
        self.c_role[roles.index] = c_phys
        if roles.knee_held:
            self.c_role[1] = 0.0  # the lock carries the stance knee (simulate_walk gives it no damper either)
        self.omega_role = omega_role
        record = StepRecord(
            phase=roles.phase,
            k=roles.k,
            t=t,
            stance=roles.stance,
            torque_ref=ref.copy(),
            torque=gamma.copy(),
            mode_codes=codes,
            modes=modes,
            c_iface=self.c_role.copy(),
            omega_iface=self.omega_role.copy(),
            zmp_guard=guard_change,
        )
        self.recorder.record(record)
        roles.k += 1
        self.recorder.report(t, roles.steps)
        return gamma

    # ------------------------------------------------------------------ the parts of a call
    def _demand(self, k: int, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, float]:
        """Γ_ref by role at grid point k, with the knee lock's share and the ZMP guard's limit; and the guard's
        change of the stance ankle's demand."""
        controller = self.controller
        ref = controller.torque_ref(k, q, dq)
        if self.roles.knee_held:
            ref[1] = 0.0  # the lock carries the stance knee (model.md §3); its actuator is asked for nothing
        elif self.ref.knee_locked and not controller.double:  # the knee still on its way to the latch
            ref[1] += controller.ff_knee[k]
        guard_change = 0.0
        if self.guard is not None and not controller.double:
            assert controller.zmp_ref is not None  # single support has the reference's ZMP
            limited = self.guard.limit(q, dq, ref, self.roles.knee_held, float(controller.zmp_ref[k]))
            ref, guard_change = limited.torque, limited.change
        return ref, guard_change

    def _hold_modes(self, t: float, ref: np.ndarray) -> tuple[tuple[str, ...], list[int]]:
        """The working modes and FMU mode inputs held over the coming step: the phase's, but for a locked knee's
        actuator that already takes up its next role (:meth:`cosim.roles.StepRoles.unlock_demand`)."""
        roles, bank = self.roles, self.bank
        modes, codes = roles.modes, roles.mode_codes
        first = self.controllers["double" if self.ref.double is not None else "single"].ff[0]
        unlocking = roles.unlock_demand(t, self.s.unlock_lead, bank.is_ideal, first)
        if unlocking is not None:
            j, demand = unlocking
            bank.torque_ref_phys[j] = demand
            ref[1] = roles.sign[j] * demand  # recorded as the stance knee's demand; the lock still carries the knee
            modes = tuple("normal" if i == j else m for i, m in enumerate(modes))
            codes = [roles.mode_inputs[i][m] for i, m in enumerate(modes)]
        bank.held_modes, bank.held_codes = modes, codes
        return modes, codes

    def _step_ahead(
        self, sample: _Sample, ref: np.ndarray, guard_change: float
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """The look-ahead step of every FMU, with the interface damper's probes, the ideal joints' take-up and the
        ZMP guard on the delivered torques (which may change ``ref``'s stance ankle). Returns the damper's offset ω_k
        by role, the damper by physical joint and ``guard_change`` with the delivered torques' guard added."""
        roles, bank, controller = self.roles, self.bank, self.controller
        t, q, dq, k = sample.t, sample.q, sample.dq, sample.k
        acceleration = roles.sign * controller.ddtheta_ref[k][roles.index]
        omega = bank.rates(roles.sign * sample.dtheta[roles.index], roles.k == 0, acceleration)
        step = StepInputs(t, omega.tolist(), sample.theta_phys.tolist())
        # the interface damper's offset, by role: the rate each FMU was given (predicted at the step-mean joints)
        omega_role = np.empty(6)
        omega_role[roles.index] = roles.sign * omega
        # Left explicit where the held coupling is stable (h c / J ≤ MAX_DAMPING_STEP, as the PD).
        inertia = None if controller.inertia is None else controller.inertia[k]
        c_limit = None if inertia is None else (MAX_DAMPING_STEP * inertia[roles.index] / self.s.h).tolist()
        try:
            c_phys = bank.step_ahead(step, c_limit)
            if bank.mixed and self.s.decouple_ideal_joints and not controller.double:
                for j, demand in ideal_joint_demands(bank, roles, self.dynamics, self._T_inv, q, dq):
                    bank.restep(j, step, demand)
            if self.guard is not None and not controller.double and self.s.zmp_guard_delivered:
                assert controller.zmp_ref is not None  # single support has the reference's ZMP
                guard_change += guard_delivered(self.guard, bank, roles, step, (q, dq), float(controller.zmp_ref[k]))
                ref[0] = roles.sign[roles.stance_ankle] * bank.torque_ref_phys[roles.stance_ankle]
        except ActuatorError as exc:
            raise AbortError(str(exc)) from None
        bank.finish_ahead(step)
        return omega_role, c_phys, guard_change

    # ------------------------------------------------------------------ for the result
    @property
    def ideal(self) -> bool:
        return self.bank.ideal

    @property
    def lookahead(self) -> bool:
        return self.bank.lookahead

    @property
    def acts(self) -> list:
        return self.bank.acts

    @property
    def snapshots(self) -> list[Snapshot]:
        return self.bank.snapshots

    @property
    def records(self) -> list[StepRecord]:
        return self.recorder.records

    @property
    def phase_starts(self) -> dict[int, float]:
        return self.roles.phase_starts

    @property
    def steps(self) -> int:
        return self.roles.steps

    def final_sync(self, t: float, phase: int, theta: np.ndarray) -> None:
        """Advance the actuators to the walk's last sample (the walk makes no call there): at ``t`` in ``phase``,
        role angles ``theta``. Raises :class:`ActuatorError`."""
        roles = self.roles
        phys = roles.sign * theta[roles.index] if phase == roles.phase else self.bank.theta_phys_prev
        self.bank.sync(t, phys)


__all__ = ["AbortError", "TorqueLaw"]
