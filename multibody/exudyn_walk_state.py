"""The state of one walk of :func:`multibody.exudyn_simulation.simulate_walk`: the base of ``_Walk``.

``multibody.exudyn_walk._Walk`` is built up in layers over :class:`_WalkState` (listed in :mod:`multibody.exudyn_walk`),
each adding one concept. :class:`_WalkState` holds what they all share: the settings, the Exudyn models, the walk's
counters and contact flags, the tables being filled, and the impact map with its cross-check.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np
import pandas as pd

from .biped import Biped
from .exudyn_model import ExudynBiped
from .exudyn_phase import TorqueLaw
from .exudyn_walk_types import Violation, WalkSettings
from .parameters import BipedParameters
from .springs import Springs


class _ImpactOutcome(NamedTuple):
    """An impact of the walk: the post-impact general velocity, the impulses by label, and the largest difference
    between the Exudyn and the analytic impact map."""

    dq_plus: np.ndarray
    impulse: np.ndarray
    labels: tuple
    difference: float


def _walk_models(settings: WalkSettings, params: BipedParameters, springs: Springs | None) -> dict[str, ExudynBiped]:
    """The Exudyn models a walk with these settings needs, by role."""
    solver = settings.solver
    models = {
        "single": ExudynBiped("single", params, springs, solver),
        "floating": ExudynBiped("floating", params, springs, solver),
    }
    if settings.rear_toe_contact:  # single support with toe 2 held (exudyn_simulation, "Rear-toe contact")
        models["rear_toe"] = ExudynBiped("single", params, springs, solver, rear_toe=True)
    if settings.rear_toe_sliding:  # and with toe 2 sliding on the ground
        models["rear_toe_slide"] = ExudynBiped("single", params, springs, solver, rear_toe=True, toe_slide=True)
    if settings.rear_heel_contact:  # single support with heel 2 held (exudyn_simulation, "Rear-heel contact")
        models["rear_heel"] = ExudynBiped("single", params, springs, solver, rear_heel=True)
        if settings.rear_toe_sliding:  # and with heel 2 sliding on the ground
            models["rear_heel_slide"] = ExudynBiped("single", params, springs, solver, rear_heel=True, toe_slide=True)
    if settings.gait == "heel_toe":  # the closed loop needs the implicit solver whatever single support uses
        implicit = dataclasses.replace(solver, method="trapezoidal")
        models["double"] = ExudynBiped("double", params, springs, implicit)
    return models


class _WalkState:
    """State of one :func:`~multibody.exudyn_simulation.simulate_walk` call (module docstring)."""

    def __init__(
        self,
        settings: WalkSettings,
        params: BipedParameters,
        springs: Springs | None,
        torque: TorqueLaw | None,
    ) -> None:
        self.s, self.p, self.torque, self.springs = settings, params, torque, springs
        #: the Exudyn models by role: "single", "floating", and as the settings ask "double", "rear_toe",
        #: "rear_toe_slide", "rear_heel", "rear_heel_slide"
        self.models = _walk_models(settings, params, springs)
        #: the analytic model: the cross-checking impact map, levelling and energies
        self.biped = Biped(params)
        #: the tables being filled: sample rows per phase, impact rows, violations found
        self.rows: list[pd.DataFrame] = []
        self.events: list[dict] = []
        self.violations: list[Violation] = []
        #: phases run, touchdowns completed, world x of the current frame's origin, stance leg label ("A", "B")
        self.phase = 0
        self.steps = 0
        self.x_origin = 0.0
        self.stance_leg = "A"
        #: a knee-locked landing came before its knee reached β: the knee is free until its latch
        #: (exudyn_simulation, "Knee latch"), (β, side, deadline) for PhaseOptions.latch; None otherwise
        self.latch: tuple[float, float, float] | None = None
        #: the phase holds the rear toe (WalkSettings.rear_toe_contact); contacts taken up in this step
        self.toe_held = False
        self.rear_toe_contacts = 0
        #: the phase holds the rear heel (WalkSettings.rear_heel_contact); its contacts count with the toe's
        self.heel_held = False
        #: (t, point, R2x) of the last sticking rear contact let go, for a take-up at that instant
        self.released: tuple[float, str, float] | None = None
        #: the held toe slides (WalkSettings.rear_toe_sliding): its signed friction coefficient c = ±μ, 0 when it
        #: sticks; and the normal reaction the slide starts with (N)
        self.toe_slide = 0.0
        self.toe_normal = 0.0
        #: the swing foot is landing on this end ("toe2", "heel2") and rocks onto its sole, whose other end's
        #: touchdown is the flat landing (WalkSettings.rocking_landing); None otherwise
        self.rocking: str | None = None
        #: the friction work of the sliding toe since the walk's start (J, ≤ 0)
        self.w_friction = 0.0

    @property
    def latching(self) -> bool:
        """A landing knee is on its way to its latch: free, its lock not yet engaged."""
        return self.latch is not None

    def violate(self, t: float, reason: str) -> None:
        self.violations.append(Violation(float(t), self.phase, reason))

    def model(self, support: str) -> ExudynBiped:
        """The model of a phase: the support's, or the rear-toe model while toe 2 is held (sliding or not), or the
        rear-heel model while heel 2 is."""
        if support == "single" and self.toe_held:
            return self.models["rear_toe_slide" if self.toe_slide else "rear_toe"]
        if support == "single" and self.heel_held:
            return self.models["rear_heel_slide" if self.toe_slide else "rear_heel"]
        return self.models[support]

    def impact(self, kind: str, qg: np.ndarray, dqg: np.ndarray, friction: float | None = None) -> _ImpactOutcome:
        """Both impact maps at the general state (qg, q̇g): the one of ``WalkSettings.impact_map`` moves the walk on,
        the other one cross-checks it (``difference``)."""
        exudyn_plus, exudyn_impulse, labels = self.models["floating"].impact(kind, qg, dqg, friction)
        analytic = self.biped.impact(kind, qg, dqg, friction)
        difference = float(np.max(np.abs(exudyn_plus - analytic.dq_plus)))
        if self.s.impact_map == "exudyn":
            return _ImpactOutcome(exudyn_plus, exudyn_impulse, labels, difference)
        return _ImpactOutcome(analytic.dq_plus, analytic.impulse, analytic.labels, difference)

    def log_event(
        self,
        t: float,
        kind: str,
        point: str,
        qg: np.ndarray,
        dqg: np.ndarray,
        hit: _ImpactOutcome,
        level: float = 0.0,
    ) -> None:
        """Record an impact; ``level``: the change of mechanical energy (J) by putting the touchdown state on the
        ground before it (``level_flat_landing``, ``level_heel_strike``), 0 for the other impacts."""
        ke = self.models["floating"].kinetic_energy
        self.events.append(
            {
                "t": t,
                "phase": self.phase,
                "step": self.steps,
                "kind": kind,
                "point": point,
                "q_minus": qg.copy(),
                "dq_minus": dqg.copy(),
                "dq_plus": hit.dq_plus.copy(),
                "impulse": dict(zip(hit.labels, hit.impulse.tolist(), strict=True)),
                "ke_minus": float(ke(qg, dqg)),
                "ke_plus": float(ke(qg, hit.dq_plus)),
                "impact_map_difference": hit.difference,
                "x_origin": self.x_origin,
                "E_level": level,
            }
        )
