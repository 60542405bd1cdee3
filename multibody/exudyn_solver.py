"""Exudyn's solver for the biped: :class:`SolverSettings` and the ``exu.SimulationSettings`` built from them."""

from __future__ import annotations

import math
from dataclasses import dataclass

import exudyn as exu

from ._checks import choice


@dataclass(frozen=True)
class SolverSettings:
    """Settings of Exudyn's solver for :meth:`multibody.exudyn_model.ExudynBiped.simulate`.

    Attributes:
        step: time step h (s); 1 ms keeps the trapezoidal rule's replay error of a walking step near 1e-5 rad.
        method: ``"trapezoidal"`` (default): implicit generalized-α (index 3) on the tree with its contact constraints,
            reactions from the multipliers, second order; every support needs it. ``"rk44"``: explicit RK44 on the
            chain rooted at the stance ankle, single support without knee lock only: fourth order and faster, the
            stance reaction from Exudyn's M and f of the held tree at each sample, not from a multiplier.
        spectral_radius: generalized-α ρ∞; 1 (default) is the trapezoidal Newmark rule, without numerical damping
            and energy-conserving to O(h²).
        index2: Exudyn's ``TrapezoidalIndex2`` (velocity-level constraints) instead of index-3 generalized-α; off, as
            the index-3 form holds the contacts' positions to the Newton tolerance.
        newton_relative_tolerance, newton_absolute_tolerance: Newton tolerances of the implicit solver, near
            rounding so that the multipliers are reactions to 1e-8 of the robot's weight.
    """

    step: float = 1e-3
    method: str = "trapezoidal"
    spectral_radius: float = 1.0
    index2: bool = False
    newton_relative_tolerance: float = 1e-10
    newton_absolute_tolerance: float = 1e-12

    def __post_init__(self) -> None:
        if not (isinstance(self.step, (int, float)) and math.isfinite(self.step) and self.step > 0):
            raise ValueError(f"SolverSettings.step must be a positive number of seconds, got {self.step!r}")
        choice("SolverSettings.method", self.method, ("trapezoidal", "rk44"))
        if not 0.0 <= self.spectral_radius <= 1.0:
            raise ValueError(f"SolverSettings.spectral_radius must be in [0, 1], got {self.spectral_radius!r}")
        for name in ("newton_relative_tolerance", "newton_absolute_tolerance"):
            if not getattr(self, name) > 0:
                raise ValueError(f"SolverSettings.{name} must be positive, got {getattr(self, name)!r}")


def simulation_settings(
    settings: SolverSettings, end_time: float, steps: int, implicit: bool = False
) -> exu.SimulationSettings:
    """Exudyn settings for a run of ``steps`` fixed steps to ``end_time``, quiet and writing no files.

    ``implicit``: the implicit solver whatever ``settings.method`` says (the model's queries of M and f use it).
    """
    s = settings
    ss = exu.SimulationSettings()
    ti = ss.timeIntegration
    ti.endTime = end_time
    ti.numberOfSteps = max(int(steps), 1)
    ti.verboseMode = 0
    ti.generalizedAlpha.spectralRadius = s.spectral_radius
    ti.generalizedAlpha.computeInitialAccelerations = True
    ti.generalizedAlpha.useIndex2Constraints = s.index2
    ti.generalizedAlpha.useNewmark = s.index2
    ti.newton.relativeTolerance = s.newton_relative_tolerance
    ti.newton.absoluteTolerance = s.newton_absolute_tolerance
    ti.automaticStepSize = False
    ti.adaptiveStep = False
    ti.explicit.computeEndOfStepAccelerations = True
    rk44 = s.method == "rk44" and not implicit
    ti.solverType = exu.DynamicSolverType.RK44 if rk44 else exu.DynamicSolverType.GeneralizedAlpha
    ss.solution.file.write = False  # no solution/ folder in the working directory
    ss.solution.file.writeInitialValues = False
    ss.solution.sensors.active = False
    ss.show.statistics = False
    ss.show.computationTime = False
    ss.show.globalTimers = False
    return ss
