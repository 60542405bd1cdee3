"""Shared by the Exudyn simulation tests: the designed walking step and the tolerances two test files use.

The test motion is a designed walking step (:class:`DesignedStep`): joint-space interpolation between two
flat-feet configurations (annex B.1) with a swing-leg bump, swing foot kept flat, landing flat at T with
the sole moving down. Its analytic inverse dynamics (3.9) is the open-loop torque; along it the stance
reaction stays positive, inside the friction cone and with the ZMP on the foot, and the flat-foot impact
at T satisfies (4.21)–(4.23) (checked with the analytic model in ``test_exudyn_phase.py``, so a failure of
the Exudyn side is not a design accident).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from multibody import Biped, leg_exchange_matrix

#: The knee lock (an index-3 coordinate constraint) holds the angle to the Newton tolerance (rad).
LOCK = 1e-9
#: Closed-loop (double support) passive drift over 0.05 s at h = 1 ms: measured 1.3e-7.
ENERGY_DRIFT_DOUBLE = 1e-6


@dataclass
class DesignedStep:
    """A walking step q_ss(t), t in [0, T], and its open-loop torque from the analytic inverse dynamics.

    Phase time t restarts at every phase (``start_phase``). ``corrections[phase]`` adds ``c · t (1 − t/T)²``
    in that phase (0 at both ends, rate c at the start, 0 at T): the second step of a walk starts from the
    post-impact velocity instead of the designed one. ``tilt`` raises the swing toe, q_p2 = tilt (t/T)², so
    that the heel lands first (gait 3).
    """

    biped: Biped
    T: float = 0.35  # s, step duration
    bump: float = 0.55  # rad, swing-leg lift amplitude
    hip_share: float = 0.42  # of the bump on the swing hip q3
    knee_share: float = -0.96  # of the bump on the swing shin q4
    tilt: float = 0.0  # rad, swing-foot angle at landing
    corrections: dict[int, np.ndarray] = field(default_factory=dict)
    t_start: float = 0.0
    phases: list[tuple[int, str, float]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.q_start = self.biped.flat_feet_configuration(x_h=-0.07, y_h=0.70, q5=0.0, d=-0.14)[0]
        self.q_end = self.biped.flat_feet_configuration(x_h=0.07, y_h=0.70, q5=0.0, d=0.14)[0]
        self.correction = np.zeros(6)

    def motion(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, q̇, q̈) ``(n, 6)`` at phase times t."""
        s = np.atleast_1d(np.asarray(t, dtype=float))
        u, T = s / self.T, self.T
        w = np.pi / T
        lift = self.bump * np.stack([np.sin(np.pi * u), w * np.cos(np.pi * u), -(w**2) * np.sin(np.pi * u)])
        span = self.q_end - self.q_start
        q = self.q_start + span * u[:, None]
        dq = np.broadcast_to(span / T, q.shape).copy()
        ddq = np.zeros_like(q)
        for j, share in ((3, self.hip_share), (4, self.knee_share)):
            q[:, j] += share * lift[0]
            dq[:, j] += share * lift[1]
            ddq[:, j] += share * lift[2]
        q[:, 0] += self.tilt * u**2
        dq[:, 0] += 2 * self.tilt * u / T
        ddq[:, 0] += 2 * self.tilt / T**2
        phi = np.stack([s * (1 - u) ** 2, (1 - u) ** 2 - 2 * u * (1 - u), -4 / T * (1 - u) + 2 * u / T])
        c = self.correction
        return q + np.outer(phi[0], c), dq + np.outer(phi[1], c), ddq + np.outer(phi[2], c)

    def start_phase(self, phase: int, support: str, t: float) -> None:
        self.t_start = t
        self.correction = self.corrections.get(phase, np.zeros(6))
        self.phases.append((phase, support, t))

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        motion = self.motion(t - self.t_start)
        return self.biped.single_support(*motion).torque[0]

    def second_step_correction(self) -> np.ndarray:
        """Rates of the second step's start: the designed landing through the analytic flat impact, exchanged."""
        q_landing, dq_landing = self.landing()
        after = leg_exchange_matrix("general") @ self.biped.impact("flat", q_landing, dq_landing).dq_plus
        return after[1:7] - self.motion(0.0)[1][0]

    def landing(self) -> tuple[np.ndarray, np.ndarray]:
        """The designed pre-impact state, general coordinates ``(9,)`` and rates."""
        q, dq, _ = self.motion(self.T)
        return self.biped.to_general(q[0], dq[0], support="single")
