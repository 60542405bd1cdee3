"""The look-ahead coupling's interface damper: each FMU's sensitivity to its joint rate, applied by Exudyn implicitly.

With ω held over the step the coupling is explicit in the joint rate: an FMU whose torque answers a change of ω within
the step like a damper c acts on the plant a step late, which diverges when h c / J > 2 (J the joint's inertia; the
IEHA's seal friction and hydraulic spring on the light swing foot). So at each step every damped FMU's sensitivity
over the coming step, c_j = −∂τ/∂ω, is measured on copies of its state (:func:`probe_sensitivity`), and Exudyn applies

    τ_applied(ω) = τ_fmu + c_j (ω_k − ω),

the tree's joint D-control with velocity offset ω_k (``multibody.exudyn_phase._PhaseRun.set_damping``): zero at the
step's start and in the implicit solver's Jacobian, so the loop is stable for any c h / J. A joint whose held coupling
is stable, h c_j ≤ MAX_DAMPING_STEP · J_j (J_j = diag M_θ, the margin of the PD gains), keeps c_j = 0
(:func:`applied_damping`); c_j < 0 is never applied. The FMU is not told of the correction. The robot balance uses the
torque that acted (:func:`cosim.energy.applied_torque`) and the difference to the FMUs' own work is the coupling
residual (:func:`cosim.energy.coupling_table`).
"""

from __future__ import annotations

#: Rate perturbation of the sensitivity's central difference (rad/s): small against the IEHA's friction smoothing
#: (omega_smooth = 0.01 rad/s), so the tanh is differenced to (δ/ω_s)² = 1e-6 relative; the torques' rounding
#: (1e-14 × 100 N·m) gives c to 1e-7 N·m·s/rad.
SENSITIVITY_DELTA = 1e-5


def probe_delta(secant: float) -> float:
    """The probes' rate perturbation δ (rad/s): the joint's last change of rate ``secant`` (a secant across the
    friction's kink), at least :data:`SENSITIVITY_DELTA`."""
    return max(SENSITIVITY_DELTA, secant)


def probe_sensitivity(act: object, t: float, h: float, inputs: tuple, delta: float = 0.0, mean: bool = False) -> float:
    """c = −∂τ/∂ω of one FMU over the coming step [t, t + h], by central difference on copies of its state: of its
    end-of-step torque τ(t + h), or with ``mean`` of its step-mean torque (CoSimSettings.step_mean_torque).

    The FMU's state was just saved (``save_state``) with ``inputs`` set. End-of-step torque: it is stepped over
    [t, t + h/2] with ω and that state kept in the probe slot; from there, for each sign, over [t + h/2, t + h]
    with ω ± δ, then back to the probe slot; finally back to the saved state, inputs set again. The late
    perturbation weighs a response that integrates ω (the chambers' spring: ½ δ h at the step's end) as the
    plant's linear rate change over the step does, and a direct one (the friction) fully. Step-mean torque:
    for each sign it is stepped over [t, t + h] with ω ± δ from the saved state; the mean weighs the friction
    fully and the spring by ½ δ h (the linear rate change gives ⅓ δ h: the damper errs on the stable side).
    δ = max(``delta``, :data:`SENSITIVITY_DELTA`), ``delta`` being the joint's last change of rate (a secant
    across the friction's kink). A negative value (the actuator pushing along an unexpected motion) is not
    applied: returns max(c, 0). The FMU is left at the saved state with ``inputs`` set: an FMU state holds its
    input values (FMI 2.0, §2.1.8), so the restore sets them back."""
    torque_ref, omega, theta, code = inputs
    delta = probe_delta(delta)
    probe = getattr(act, "probe_torques", None)
    if mean and probe is not None:  # the two steps in one call, reading the torque alone
        tau_plus, tau_minus = probe(t, h, inputs, (omega + delta, omega - delta))
        return max(0.0, -(tau_plus - tau_minus) / (2.0 * delta))
    if mean:  # the whole step perturbed, from the saved state
        start, span, slot = t, h, 0
    else:  # its second half perturbed, from the state at t + h/2 kept in the probe slot
        act.step(t, 0.5 * h, omega * 0.5 * h)  # type: ignore[attr-defined]
        act.save_state(1)  # type: ignore[attr-defined]
        start, span, slot = t + 0.5 * h, 0.5 * h, 1
    act.set_inputs(torque_ref, omega + delta, theta, code)  # type: ignore[attr-defined]
    act.step(start, span, (omega + delta) * span)  # type: ignore[attr-defined]
    tau_plus = act.torque()  # type: ignore[attr-defined]
    act.restore_state(slot, read_outputs=False)  # type: ignore[attr-defined]
    act.set_inputs(torque_ref, omega - delta, theta, code)  # type: ignore[attr-defined]
    act.step(start, span, (omega - delta) * span)  # type: ignore[attr-defined]
    tau_minus = act.torque()  # type: ignore[attr-defined]
    act.restore_state(0, read_outputs=False)  # type: ignore[attr-defined]  # with the inputs (FMI 2.0 §2.1.8)
    return max(0.0, -(tau_plus - tau_minus) / (2.0 * delta))


def applied_damping(c: float, limit: float | None) -> float:
    """The damper applied for sensitivity ``c``: 0 where the held coupling is stable (c ≤ ``limit``, the joint's
    MAX_DAMPING_STEP · J / h; None in double support, where every damped FMU's damper is applied)."""
    return 0.0 if limit is not None and c <= limit else c


__all__ = ["SENSITIVITY_DELTA", "applied_damping", "probe_delta", "probe_sensitivity"]
