"""Putting a state of the walk onto the ground: a flat landing, a tangential heel strike, the start, a rocking foot.

Events are located to a tolerance, a tangential touchdown is taken within its height, and the optimised start lies
on the ground only to the optimiser's tolerance; the impact maps and the phases that follow assume the contact
exact. Each levelling is the least-norm correction of the link angles (Newton steps on one scalar height
constraint) that puts one point at its height, foot 1 staying where it is. The energy it adds is booked
(``E_level``): it is neither an impact nor work.
"""

from __future__ import annotations

import numpy as np

from .exudyn_walk_state import _WalkState

#: A single-support start whose leaving foot (foot 2) lies below the ground by at most this (m) is levelled onto it
#: (:meth:`_Levelling.level_start`): the gait optimiser's tolerance on its equality "swing foot on the ground at
#: landing", ``feasibility_tolerance`` × ``Scales.length`` = 1e-5 × 0.1 m (studies.gait.optimize,
#: studies.gait.tuning; a test ties the two), a hundred times the contact check's ``CONTACT_TOLERANCE``. Deeper is
#: not levelled: the walk stops there.
START_LEVEL_TOLERANCE = 1e-6


class _Levelling(_WalkState):
    """The levelling of touchdown and start states (module docstring)."""

    def level_energy(self, q_level: np.ndarray, q_raw: np.ndarray, dqg: np.ndarray) -> float:
        """The mechanical energy (3.3), (3.5), (3.23) that levelling a touchdown state adds (J, general coordinates,
        the same rates): not an impact, not work; the robot balance books it (``E_level``)."""
        energy = self.biped.energy(
            np.stack([q_level, q_raw]), np.stack([dqg, dqg]), support="general", springs=self.springs
        )
        return float(energy[0] - energy[1])

    def level_flat_landing(self, q_ss: np.ndarray) -> np.ndarray:
        """The single-support state ``(q_p2, q1..q5)`` at a flat touchdown, levelled onto the ground.

        The event fires when heel 2 or toe 2 reaches y = 0 (located to the event tolerance), with foot 2
        inclined by q_p2 (at most ``flat_landing_tolerance``). The flat impact (3.32)–(3.35) and the next single
        support, rooted at foot 2 flat, assume foot 2 flat on the ground. Dropping q_p2 alone would shift the whole
        chain, and with it foot 1, which is flat on the ground, by the height error of ankle 2 (µm), and foot 1
        would start its swing below the ground. Here q_p2 is set to 0 and the link angles q1..q5 get the least-norm
        correction that puts ankle 2 at the height of a flat foot on the ground, y = h_p: both feet are then flat
        on the ground, and after the leg exchange foot 1 starts at y = 0 to rounding. The correction is of the
        order of the touchdown tolerance (|q_p2| ≤ 2e-3 rad, sub-µm positions).
        """
        q = np.array(q_ss, dtype=float)
        q[0] = 0.0
        return self._put_at_height(q, "ankle2", self.p.h_p, keep_foot_angle=True)

    def level_heel_strike(self, q_ss: np.ndarray) -> np.ndarray:
        """Gait 3: the single-support state at a tangential heel strike (``tangential_touchdown``), heel 2 put on
        the ground. The heel arrives at zero velocity, its lowest point found within the tangential height of
        the ground; the double support that follows pivots on it at y = 0, so the link angles get the least-norm
        correction (as :meth:`level_flat_landing`) that puts it there, foot 1 staying where it is."""
        return self._put_at_height(np.array(q_ss, dtype=float), "heel2", 0.0, keep_foot_angle=False)

    def level_start(self, q_ss: np.ndarray) -> tuple[np.ndarray, float]:
        """A single-support start state with foot 2 put on the ground where its lowest point lies below it by at most
        :data:`START_LEVEL_TOLERANCE`, and the height it was raised by (m, 0 where it was not below the ground).

        As at a flat landing (:meth:`level_flat_landing`), the link angles get the least-norm correction that raises
        foot 2's lowest point (heel 2 or toe 2) to y = 0, its angle q_p2 and foot 1 staying where they are."""
        q = np.array(q_ss, dtype=float)
        heights = {name: float(y[1]) for name, y in self.biped.positions(q, "single", ("heel2", "toe2")).items()}
        lowest = min(heights, key=heights.__getitem__)
        depth = -heights[lowest]
        if not 0.0 < depth <= START_LEVEL_TOLERANCE:
            return q, 0.0
        return self._put_at_height(q, lowest, 0.0, keep_foot_angle=True), depth

    def _put_at_height(self, q: np.ndarray, point: str, height: float, keep_foot_angle: bool) -> np.ndarray:
        """Newton steps on the one scalar constraint y_point(q) = height, least norm in q (q_p2 frozen if asked)."""
        for _ in range(4):
            y = float(self.biped.positions(q, "single", (point,))[point][1]) - height
            if abs(y) < 1e-13:
                break
            row = self.biped.jacobian(point, q, "single")[1].copy()
            if keep_foot_angle:
                row[0] = 0.0  # q_p2 stays as it is
            q -= row * (y / float(row @ row))
        return q
