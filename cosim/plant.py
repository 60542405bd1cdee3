"""The Exudyn plant's options for a co-simulated walk: :class:`multibody.exudyn_simulation.WalkSettings` from the
reference and :class:`cosim.settings.CoSimSettings`."""

from __future__ import annotations

import numpy as np

from multibody import Biped
from multibody.exudyn_model import SolverSettings
from multibody.exudyn_simulation import WalkSettings

from .reference import ReferenceGait
from .settings import CoSimSettings

#: The reference's swing foot arrives at rest when its heel and toe move slower than this at the touchdown (m/s).
AT_REST_SPEED = 1e-6


def lands_at_rest(reference: ReferenceGait) -> bool:
    """Whether the reference's swing foot touches down with its contact point at rest: gait 1's whole foot
    ((4.9)), gait 3's heel (its null heel velocity, model.md §4). Only then is a tangential touchdown
    (CoSimSettings.tangential_touchdown) looked for, so that a foot skimming the ground mid-swing in gait 2 is
    not taken for a landing."""
    q, dq, _ = reference.state(np.array([reference.step_time]))
    biped = Biped()
    speeds = {point: np.abs(biped.jacobian(point, q, "single")[0] @ dq[0]).max() for point in ("heel2", "toe2")}
    if reference.double is not None:  # gait 3 strikes with the heel
        return speeds["heel2"] < AT_REST_SPEED
    return max(speeds.values()) < AT_REST_SPEED


def walk_settings(reference: ReferenceGait, settings: CoSimSettings) -> WalkSettings:
    """The walk of ``reference`` with the plant's step h, one torque-law call per step (``sampling="step"``) and the
    contacts, tolerances and knee latch of ``settings``."""
    latch = settings.knee_latch and reference.knee_locked and reference.double is None
    return WalkSettings(
        gait="flat" if reference.double is None else "heel_toe",
        n_steps=settings.n_steps,
        max_phase_duration=settings.max_phase_duration,
        knee_lock=reference.knee_locked,
        impact_map="exudyn",
        sampling="step",
        solver=SolverSettings(step=settings.h),
        flat_landing_tolerance=settings.flat_landing_tolerance,
        check_contacts=settings.check_contacts,
        tangential_touchdown=settings.tangential_touchdown if lands_at_rest(reference) else 0.0,
        impulse_tolerance=settings.impulse_tolerance,
        rear_toe_contact=settings.rear_toe_contact,
        rear_toe_sliding=settings.rear_toe_sliding and settings.rear_toe_contact,
        rear_heel_contact=settings.rear_heel_contact,
        rocking_landing=settings.rocking_landing
        and reference.double is None
        and settings.rear_toe_contact
        and settings.rear_heel_contact,
        # β: the stance knee's angle, constant while locked
        knee_latch=float(reference.theta(np.zeros(1))[0][0, 1]) if latch else None,
    )


__all__ = ["AT_REST_SPEED", "lands_at_rest", "walk_settings"]
