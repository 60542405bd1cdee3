"""Mixed actuators (an FMU at some joints, the ideal actuator at the others): the ideal joints take up the FMU joints'
torque errors over each look-ahead step, so that an FMU knee's error does not drag the light swing foot with it
(:attr:`cosim.settings.CoSimSettings.decouple_ideal_joints`)."""

from __future__ import annotations

import numpy as np

from .fmu_stepping import FmuBank
from .roles import StepRoles
from .state_dynamics import StateDynamics, ideal_joint_compensation


def ideal_joint_demands(
    bank: FmuBank, roles: StepRoles, dynamics: StateDynamics, T_inv: np.ndarray, q: np.ndarray, dq: np.ndarray
) -> list[tuple[int, float]]:
    """The ideal joints' corrected demands ``(physical joint, torque_ref)`` for the step just taken ahead (single
    support); empty where there is nothing to take up.

    With W = M_θ⁻¹ at the measured state (on the free joints: without the locked stance knee), the ideal joints'
    accelerations are unchanged by the FMU joints' errors ΔΓ_F = Γ_F,delivered − Γ_F,demand when the ideal torques
    change by ΔΓ_I = −W_II⁻¹ W_IF ΔΓ_F (:func:`cosim.state_dynamics.ideal_joint_compensation`); a controller with
    torque sensors on the FMU joints can do that. The stance ankle keeps its demand: it carries the foot's ZMP, which
    the ZMP guard then checks with the torques that act. ``T_inv``: θ = T q_ss (3.28) inverted.
    """
    roles_free = [r for r in range(6) if not (roles.knee_held and r == 1)]
    delta = np.zeros(6)
    fmu_roles, ideal = [], []  # ideal: (role, physical joint)
    for j in range(6):
        r = int(roles.index[j])
        if r not in roles_free:
            continue
        if bank.is_ideal[j]:
            if r != 0:  # the stance ankle carries the foot's ZMP (cosim.zmp_guard): it keeps its demand
                ideal.append((r, j))
        else:
            fmu_roles.append(r)
            delta[r] = roles.sign[j] * (bank.acts[j].torque() - bank.torque_ref_phys[j])
    if not fmu_roles or not ideal or not np.any(delta):
        return []
    M = dynamics.maps(q, dq)[2] @ T_inv  # M_θ = K_Γ T⁻¹ (θ = T q_ss)
    pos = {r: i for i, r in enumerate(roles_free)}
    change = ideal_joint_compensation(
        M[np.ix_(roles_free, roles_free)], [pos[r] for r, _ in ideal], [pos[r] for r in fmu_roles], delta[fmu_roles]
    )
    return [(j, bank.torque_ref_phys[j] + roles.sign[j] * c) for (_, j), c in zip(ideal, change, strict=True)]


__all__ = ["ideal_joint_demands"]
