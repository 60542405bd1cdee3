"""The ZMP guard on the torques the actuators deliver over a look-ahead step
(:attr:`cosim.settings.CoSimSettings.zmp_guard_delivered`).

At a leg exchange every joint's demand jumps, and a drive with a lag delivers only part of the jump within the step
(the electric drive's 0.5 ms current loop), so a ZMP that the guard kept inside the foot with the demands
(:mod:`cosim.zmp_guard`) can leave it with the torques that act. This hook checks those torques and corrects the
stance ankle's demand for what its actuator misses.
"""

from __future__ import annotations

import numpy as np

from .fmu_stepping import FmuBank, StepInputs
from .roles import StepRoles
from .zmp_guard import ZmpGuard


def guard_delivered(
    guard: ZmpGuard,
    bank: FmuBank,
    roles: StepRoles,
    step: StepInputs,
    state: tuple[np.ndarray, np.ndarray],
    zmp_ref: float,
) -> float:
    """Hold the ZMP of the delivered torques inside the guard's bounds; returns the change of the stance ankle's
    demand (role, N·m), 0 where none is needed.

    Every FMU has just been stepped over [t, t + h] with its demand. Where the ZMP that the torques they apply over
    the step (``FMUActuator.torque``: the step mean or the end-of-step torque) give at ``state`` = (q, q̇) leaves the
    guard's bounds (``zmp_ref``: the optimum's own ZMP at this grid point), the stance ankle's demand is corrected by
    what its torque misses over the gain its FMU shows over the step: one probe step from the saved state with the
    change itself, then the step again with the corrected demand (a linear drive lands on the bound). The prediction
    is that of those torques at the step's start state; the walk records the ZMP of the torque held over a step at
    the state the step ends in, which the guard's margin takes.
    """
    q, dq = state
    role = np.empty(6)
    role[roles.index] = roles.sign * bank.torques()
    missing = guard.limit(q, dq, role, roles.knee_held, zmp_ref).change
    if missing == 0.0:
        return 0.0
    j = roles.stance_ankle  # its physical joint (index: physical → role)
    sign = float(roles.sign[j])
    delivered = bank.acts[j].torque()
    demand = float(bank.torque_ref_phys[j])
    change = sign * missing
    gain = (bank.restep(j, step, demand + change) - delivered) / change
    if gain > 0.0:
        change /= gain
        bank.restep(j, step, demand + change)
    bank.torque_ref_phys[j] = demand + change
    return sign * change


__all__ = ["guard_delivered"]
