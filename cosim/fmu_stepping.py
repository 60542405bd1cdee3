"""Stepping the six actuators: the warm-up, the look-ahead step and its redo after an impact, the delayed step, the
joint rates the FMUs are given, and a snapshot of every actuator's outputs after each step.

Step-mean torque (look-ahead, :attr:`cosim.settings.CoSimSettings.step_mean_torque`): the plant is given each FMU's
mean torque over the step (its angular impulse / h, the optional output ``torque_mean``), and the FMU the joint rate
predicted for when that torque acts. Exudyn's trapezoidal rule applies a torque held over step k as ½ (Γ_k−1 + Γ_k)
(:mod:`cosim.energy`), so the step means reach the plant h/2 late and the FMU's step k acts there centred on t_k+1:
its rate is the plant's predicted rate there, ω_k + h θ̈_ref (:meth:`FmuBank.rates`), and its ∫ τ ω dt is the plant's
work of its torque to second order in h.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .actuators import IdealActuator
from .interface_damping import applied_damping, probe_delta, probe_sensitivity
from .settings import CoSimSettings

#: Fraction of the warm-up over which the joint rates ramp from 0 to the initial ones (FmuBank.warm_up).
WARMUP_RAMP = 0.5


class StepInputs(NamedTuple):
    """The joint state the FMUs are stepped with over [t, t + h], per physical joint (Python floats for the FMI
    calls: one conversion each, not one per call)."""

    t: float
    omega: list[float]
    theta: list[float]


class Snapshot(NamedTuple):
    """Every actuator at time t; ``modes`` and ``torque_ref`` are those of the interval that ends at t."""

    t: float
    outputs: list[np.ndarray]
    theta: np.ndarray
    modes: tuple[str, ...]
    torque_ref: np.ndarray


class FmuBank:
    """The six actuators (physical joints) and what they were last asked for.

    Attributes:
        acts: the actuators; is_ideal: which are the ideal built-in; ideal: all are; mixed: some are.
        lookahead: the look-ahead coupling is used (every FMU can save its state; :mod:`cosim.coupling`).
        damped: joints whose FMU gets the interface damper; step_mean: joints whose step-mean torque acts.
        torque_ref_phys, held_modes, held_codes: the demand and working modes held over the current step.
        pending: each FMU's inputs of the step taken ahead (redone when an impact cuts the step).
        snapshots: a :class:`Snapshot` after every step.
    """

    def __init__(self, actuators: list, settings: CoSimSettings, modes: tuple[str, ...], codes: list[int]) -> None:
        self.acts, self.s = actuators, settings
        self.is_ideal = [isinstance(a, IdealActuator) for a in actuators]
        self.ideal = all(self.is_ideal)
        self.mixed = any(self.is_ideal) and not self.ideal
        self.lookahead = (
            not self.ideal
            and settings.coupling == "lookahead"
            and all(getattr(a, "can_rollback", False) for a in actuators)
        )
        self.pending: list[tuple] = [()] * len(actuators)
        self.damped = [self.lookahead and settings.interface_damping and not i for i in self.is_ideal]
        self.step_mean = [
            self.lookahead and settings.step_mean_torque and not i and getattr(a, "has_step_mean", False)
            for a, i in zip(actuators, self.is_ideal, strict=True)
        ]
        for act, mean in zip(actuators, self.step_mean, strict=True):
            if mean:
                act.use_step_mean(True)
        #: damped joints whose FMU computes the step-mean probe itself (cosim.actuators.RATE_SENSITIVITY)
        self.own_probe = [
            d and m and getattr(a, "has_rate_sensitivity", False)
            for a, d, m in zip(actuators, self.damped, self.step_mean, strict=True)
        ]
        self._step_mean_phys = np.array(self.step_mean, dtype=bool)
        self._any_step_mean = bool(self._step_mean_phys.any())
        self.omega_prev = [0.0] * 6  # the physical rates at the previous look-ahead step (the probes' secant)
        self.h_pending = settings.h
        self.t_prev: float | None = None
        self.theta_phys_prev = np.zeros(6)
        self.snapshots: list[Snapshot] = []
        self.torque_ref_phys = np.zeros(6)
        self.held_modes, self.held_codes = modes, codes

    def sync(self, t: float, theta_phys: np.ndarray, omega_phys: np.ndarray | None = None) -> None:
        """Advance every actuator from t_prev to t (the joints moved to ``theta_phys``) and snapshot them."""
        if self.t_prev is None:
            self.warm_up(t, theta_phys, np.zeros(6) if omega_phys is None else omega_phys)
            self.snapshot(t, theta_phys, ("",) * 6, np.zeros(6))
        elif self.lookahead:
            # The pending step [t_prev, t_prev + h] was taken ahead; an impact cut it to t − t_prev.
            dt = t - self.t_prev
            if abs(dt - self.h_pending) > 1e-12:
                for j, act in enumerate(self.acts):
                    act.restore_state()
                    if dt > 1e-15:
                        act.set_inputs(*self.pending[j])
                        act.step(self.t_prev, dt, self.pending[j][1] * dt)
            if dt > 1e-15:
                self.snapshot(t, theta_phys, self.held_modes, self.torque_ref_phys)
        elif t > self.t_prev + 1e-15:
            dt = t - self.t_prev
            dtheta = theta_phys - self.theta_phys_prev
            omega = dtheta / dt
            for j, act in enumerate(self.acts):
                act.set_inputs(self.torque_ref_phys[j], float(omega[j]), float(theta_phys[j]), self.held_codes[j])
                act.step(self.t_prev, dt, float(dtheta[j]))
            self.snapshot(t, theta_phys, self.held_modes, self.torque_ref_phys)
        self.t_prev = t
        self.theta_phys_prev = theta_phys

    def warm_up(self, t: float, theta_phys: np.ndarray, omega_phys: np.ndarray) -> None:
        """Run the actuators from t − warmup to t with the first demand and the initial joint rates
        (settings.warmup), so that they start the walk in the steady state of the gait's initial
        torque and motion (pressures built, pump flow matching the vane flow). The FMUs see θ only as
        a range check (the IEHA's chamber volumes are linearised), so ω can be set freely: it ramps
        from 0 to the initial rate over the first half of the warm-up (:data:`WARMUP_RAMP`) and is
        held over the second half. Starting at the full rate would begin with the joint moving while
        the distributor still blocks the chambers (the FMU starts at zero pressure, in S2), a hydraulic
        lock the walk never sees; from rest the pressures build first, then the flow follows."""
        if self.ideal or self.s.warmup <= 0:
            return
        n = max(1, math.ceil(self.s.warmup / self.s.h - 1e-9))
        h = self.s.warmup / n
        n_ramp = WARMUP_RAMP * n
        for i in range(n):
            ramp = min(1.0, (i + 1) / n_ramp)
            for j, act in enumerate(self.acts):
                act.set_inputs(
                    self.torque_ref_phys[j], ramp * float(omega_phys[j]), float(theta_phys[j]), self.held_codes[j]
                )
                act.step(t - self.s.warmup + i * h, h, 0.0)

    def snapshot(self, t: float, theta_phys: np.ndarray, modes: tuple[str, ...], torque_ref: np.ndarray) -> None:
        """Actuator state at t; ``modes`` and ``torque_ref`` are those of the interval that ends at t."""
        outputs = [act.outputs() for act in self.acts]
        self.snapshots.append(Snapshot(t, outputs, theta_phys.copy(), tuple(modes), np.array(torque_ref, dtype=float)))

    def rates(self, rate_phys: np.ndarray, first_step: bool, acceleration_phys: np.ndarray) -> np.ndarray:
        """The joint rates the FMUs are given for the coming look-ahead step, physical joints.

        The measured rate ω_k, but at a step-mean joint the rate at the time its step acts on the plant, h/2 late
        and centred on t_k+1 (module docstring): ω_k + h θ̈_ref(τ_k), ``acceleration_phys`` being the reference's
        (smooth, where an extrapolation of the measured rates would feed their step-to-step noise back into a stiff
        actuator). On a phase's first step the rate is ω_k: Exudyn starts a phase from freshly computed
        accelerations, so that step's torque acts over the step itself (:mod:`cosim.energy`), and the FMU goes on
        from the rate it had (the warm-up's, at the walk's start)."""
        omega = rate_phys.copy()
        if self._any_step_mean and not first_step:
            mean = self._step_mean_phys
            omega[mean] += self.s.h * acceleration_phys[mean]
        return omega

    def step_ahead(self, step: StepInputs, c_limit: list[float] | None) -> np.ndarray:
        """Step every FMU over [t, t + h] with the held demand and ``step``'s joint state, its state saved first (for
        the redo after an impact); where damped, its sensitivity is probed (:mod:`cosim.interface_damping`): by the
        FMU within the step where it can (:attr:`own_probe`, the same central difference), else before it.
        Returns the damper applied at each physical joint (``c_limit``: each joint's stable-held bound, or None)."""
        t, h = step.t, self.s.h
        torque_phys = self.torque_ref_phys.tolist()
        c_phys = np.zeros(6)
        for j, act in enumerate(self.acts):
            pending = (torque_phys[j], step.omega[j], step.theta[j], self.held_codes[j])
            self.pending[j] = pending
            secant = abs(step.omega[j] - self.omega_prev[j])  # the joint's last change of rate
            own = self.own_probe[j]
            if own:  # the FMU probes within its step
                act.set_inputs(*pending, probe_delta(secant))
            else:
                act.set_inputs(*pending)
            act.save_state()
            c = 0.0
            if self.damped[j] and not own:
                c = probe_sensitivity(act, t, h, pending, secant, self.step_mean[j])
            act.step(t, h, step.omega[j] * h)
            if own:
                c = max(0.0, act.rate_sensitivity())  # as probe_sensitivity: a negative one is not applied
            if self.damped[j]:
                c_phys[j] = applied_damping(c, None if c_limit is None else c_limit[j])
        return c_phys

    def finish_ahead(self, step: StepInputs) -> None:
        """The look-ahead step is settled: it is ``h`` long unless an impact cuts it (:meth:`sync`)."""
        self.h_pending = self.s.h
        self.omega_prev = step.omega

    def restep(self, j: int, step: StepInputs, torque_ref: float) -> float:
        """Take joint j's look-ahead step again from its saved state with another demand; returns its torque."""
        act = self.acts[j]
        act.restore_state()
        inputs = (torque_ref, step.omega[j], step.theta[j], self.held_codes[j])
        self.pending[j] = inputs
        act.set_inputs(*inputs)
        act.step(step.t, self.s.h, step.omega[j] * self.s.h)
        return act.torque()

    def set_ideal_demands(self, codes: list[int]) -> None:
        """Delayed coupling: the ideal joints act at once, on the demand just set."""
        for j, act in enumerate(self.acts):
            if self.is_ideal[j]:
                act.set_inputs(self.torque_ref_phys[j], 0.0, 0.0, codes[j])

    def torques(self) -> np.ndarray:
        """The torque each actuator applies over the coming step, physical joints."""
        return np.array([act.torque() for act in self.acts])


__all__ = ["WARMUP_RAMP", "FmuBank", "Snapshot", "StepInputs"]
