"""Numerical choices shared by every gait formulation: scales, tuning constants, the spring-role table."""

from __future__ import annotations

from dataclasses import dataclass

#: Joint roles (3.28) of each spring joint: (stance or front leg, swing or rear leg).
SPRING_ROLES: dict[str, tuple[int, int]] = {"ankle": (0, 5), "knee": (1, 4), "hip": (2, 3)}


@dataclass(frozen=True)
class Scales:
    """Scales that make constraints and objectives O(1) for the optimiser (model.md §9)."""

    length: float = 0.1  # m: heights and distances in decimetres
    speed: float = 1.0  # m/s: post-impact point velocities
    power: float = 100.0  # W: peak-power epigraph variables
    stiffness: float = 100.0  # N·m/rad: gait 3's optimised spring stiffness K (gaits 1/2 keep K in N·m/rad)
    peak_objective: float = 1.0e2  # J/m: C_hex and C_s (the integral criteria carry their scale in CRITERIA)

    def objective_scale(self, objective: str) -> float:
        """The scale the objective ``objective`` is divided by (``Criterion.scale``; peak criteria: this gait's)."""
        from .criteria import criterion

        c = criterion(objective)
        return self.peak_objective if c.kind == "peak" else c.scale


#: Gait 3's scales. The peak criteria C_hex, C_s are linear in the epigraph variables (held in units of
#: ``power``), with gradient T / (d · peak_objective) · power = power / (v · peak_objective) per variable:
#: with 1e2 J/m, SLSQP's first step (unit quasi-Newton matrix) cut every role's peak by about 80 W at
#: 1.2 m/s, far beyond where the linearised epigraph rows hold, and it left the feasible region for good
#: (cases A and B2 at 1.2 m/s). 1e3 J/m makes that step about 8 W.
GAIT3_SCALES = Scales(peak_objective=1.0e3)


@dataclass(frozen=True)
class GaitTuning:
    """Numerical choices of the gait formulations (gaits 1/2 and gait 3), each documented.

    Attributes:
        min_step_length: d ≥ this (m), keeps T = d / v away from 0.
        knee_gap: gait 1 needs q3 ≠ q4 at landing (4.9); we ask q3 − q4 ≥ knee_gap (rad), a forward-bent knee.
        power_smoothing: δ (W) of the smooth |p| ≈ √(p² + δ²) − δ in the energy objective (4.15); the
            reported criteria are exact.
        storage_smoothing: width (W) of the softplus standing for max(0, ·) in the storage constraint (6.20).
    """

    min_step_length: float = 0.05
    knee_gap: float = 0.02
    power_smoothing: float = 0.5
    storage_smoothing: float = 0.5
