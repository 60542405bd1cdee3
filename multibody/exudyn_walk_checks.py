"""The walk's ground-contact conditions: on every sample (4.17)–(4.19) and at every impact (4.21)–(4.23).

A failed condition is a :class:`~multibody.exudyn_walk_types.Violation` whose reason names the condition and the
value that broke it (the reaction, the friction ratio |Rx|/Ry, the ZMP's x and how far past which edge).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .exudyn_events import CONTACT_TOLERANCE
from .exudyn_phase import PhaseRecord
from .exudyn_walk_state import _WalkState
from .parameters import BipedParameters

#: A ZMP this close past an edge of its support (m) is on the edge, not outside it (4.18): 1 nm, the rounding of the
#: ZMP's quotient (1e-14 m for an optimum whose ZMP sits on an edge, (4.18) active), far below a real excursion (µm).
ZMP_EDGE_TOLERANCE = 1e-9
#: In single support the walk accepts the ZMP where the gait optimiser accepts it: its scaled (4.18) row
#: (ZMP + l_p)(L_p − l_p − ZMP) R1y² / (w L_p)² (``studies.gait.single_support_gait.flat_foot_conditions``) down to
#: −``feasibility_tolerance`` = −1e-5 (``studies.gait.optimize.OptimizerSettings``; a test ties the two), as
#: :data:`~multibody.exudyn_simulation.START_LEVEL_TOLERANCE` does for the landing height. Under the robot's weight
#: that is 1e-5 L_p ≈ 2 µm past an edge, where the optima with (4.18) active sit. Double support keeps the 1 nm edge
#: check (the optimiser has no ZMP row there: its ZMP lies between the feet while both normal reactions push).
ZMP_ROW_TOLERANCE = 1e-5

#: A sample check: where it is violated, and the reason at a violating sample k.
_Check = tuple[np.ndarray, Callable[[int], str]]

#: The (tangential, normal) impulse labels of every contact an impact can hold.
_IMPULSE_PAIRS = (
    ("I2x", "I2y"),
    ("I1x", "I1y"),
    ("I1x_heel", "I1y_heel"),
    ("I2x_toe", "I2y_toe"),
    ("I2x_heel", "I2y_heel"),
)
#: The foot an impact's old stance foot leaves from, by impact kind: it must leave upward (4.23).
_LEAVING_FOOT = {"flat": 1, "flat_knee_locked": 1, "toe": 2, "toe_knee_locked": 2, "knee_latch": 2}


def _past_edge(x: float, rear: float, front: float, edges: tuple[str, str]) -> str:
    """Where a ZMP outside its support [rear, front] (4.18) is: its x and how far past which edge, in mm, so that
    a ZMP a few µm past an edge does not read as sitting on it."""
    past, edge = (x - front, edges[1]) if x > front else (rear - x, edges[0])
    return f"x = {x:.4f} m, {1e3 * past:.3g} mm past the {edge}"


def _lift_off(name: str, where: str, r: np.ndarray) -> _Check:
    """(4.17): the normal reaction r_y > 0."""
    return (
        r[:, 1] <= 0.0,
        lambda k: f"{where} normal reaction {name}y = {r[k, 1]:.4g} N ≤ 0 (take-off, (4.17))",
    )


def _cone(name: str, where: str, r: np.ndarray, mu: float) -> _Check:
    """(4.19) for reaction r: |r_x| ≤ μ r_y; the caller may still clear samples of its mask."""
    outside = np.abs(r[:, 0]) > mu * r[:, 1]

    def reason(k: int) -> str:
        ratio = abs(r[k, 0]) / r[k, 1] if r[k, 1] > 0.0 else np.inf
        return f"{where} reaction outside the friction cone μ = {mu}, |{name}x|/{name}y = {ratio:.4g} (4.19)"

    return outside, reason


def _zmp_within(
    zmp: np.ndarray,
    support: tuple[float, float],
    support_text: str,
    edges: tuple[str, str],
    row_scale: tuple[np.ndarray, BipedParameters] | None,
) -> _Check:
    """(4.18): the ZMP in ``support`` = [rear, front], to ZMP_EDGE_TOLERANCE; with ``row_scale`` = (R1, params), to
    the optimiser's tolerance on its scaled row (ZMP_ROW_TOLERANCE)."""
    rear, front = support
    outside = (zmp < rear - ZMP_EDGE_TOLERANCE) | (zmp > front + ZMP_EDGE_TOLERANCE)
    if row_scale is not None:
        r1, p = row_scale
        row = (zmp - rear) * (front - zmp) * (r1[:, 1] / (p.weight * (front - rear))) ** 2
        outside &= row < -ZMP_ROW_TOLERANCE
    return outside, lambda k: f"ZMP outside {support_text}: {_past_edge(zmp[k], rear, front, edges)} (4.18)"


class _ContactChecks(_WalkState):
    """The ground-contact conditions of the walk (module docstring)."""

    def check_samples(self, support: str, rec: PhaseRecord, forces: dict[str, np.ndarray], toe_x: float) -> int:
        """Index of the first sample that violates a contact condition, or −1. Each reason names the condition
        and the value that broke it at that sample (the reaction, the friction ratio |Rx|/Ry, the ZMP's x)."""
        if not self.s.check_contacts or rec.t.size == 0:
            return -1
        checks = self._single_checks(rec, forces) if support == "single" else self._double_checks(forces, toe_x)
        return self._report(rec, checks)

    def _single_checks(self, rec: PhaseRecord, forces: dict[str, np.ndarray]) -> list[_Check]:
        """Single support: the stance foot's reaction (4.17), (4.19), a held rear point's cone, the ZMP (4.18)."""
        p, r1 = self.p, forces["R1"]
        checks = [_lift_off("R1", "stance-foot", r1), _cone("R1", "stance-foot", r1, p.mu)]
        if self.toe_held or self.heel_held:
            rear = _cone("R2", f"rear-{'toe' if self.toe_held else 'heel'} contact:", forces["R2"], p.mu)
            if rec.contact_event in ("release", "slide"):
                rear[0][-1] = False  # R2y ≤ 0 there: it lets go; or it starts to slide from there
            if self.toe_slide:
                rear[0][:] = False  # sliding: the friction force is on the cone, μ R2y of the step's start
            checks.append(rear)
        text = f"the stance foot [−l_p, L_p − l_p] = [{-p.l_p:.4f}, {p.toe_length:.4f}] m"
        checks.append(_zmp_within(forces["zmp"], (-p.l_p, p.toe_length), text, ("heel", "toe"), (r1, p)))
        return checks

    def _double_checks(self, forces: dict[str, np.ndarray], toe_x: float) -> list[_Check]:
        """Double support: both reactions (4.17), (4.19) and the ZMP between toe 2 and heel 1 (4.18)."""
        mu, r1, r2 = self.p.mu, forces["R1"], forces["R2"]
        text = f"the support [toe 2, heel 1] = [{toe_x:.4f}, 0] m"
        return [
            _lift_off("R1", "front-heel", r1),
            _cone("R1", "front-heel", r1, mu),
            _lift_off("R2", "rear-toe", r2),
            _cone("R2", "rear-toe", r2, mu),
            _zmp_within(forces["zmp"], (toe_x, 0.0), text, ("toe 2", "heel 1"), None),
        ]

    def _report(self, rec: PhaseRecord, checks: list[_Check]) -> int:
        """Record the violations of ``checks``: stopping on violation, the earliest one only (the first check's at
        equal samples); else each check's first violation with its count. Returns the earliest sample, or −1."""
        first = -1
        for mask, reason in checks:
            hits = np.flatnonzero(mask)
            if hits.size:
                k = int(hits[0])
                if self.s.stop_on_violation:
                    if first < 0 or k < first:
                        first, why = k, reason(k)
                else:
                    self.violate(rec.t[k], f"{reason(k)} (first of {hits.size} samples)")
        if first >= 0:
            self.violate(rec.t[first], why)
        return first

    def lift_off_tolerance(self) -> float:
        """The downward speed (m/s) up to which a point of the old stance foot counts as leaving after an impact
        (4.23): see :meth:`check_impact`."""
        return max(CONTACT_TOLERANCE, self.s.impulse_tolerance / self.p.total_mass)

    def check_impact(
        self,
        t: float,
        kind: str,
        impulse: np.ndarray,
        labels: tuple[str, ...],
        qg: np.ndarray,
        dq_plus: np.ndarray,
        caught: str | None = None,
        grounded_only: bool = False,
    ) -> bool:
        """(4.21)–(4.23) for one impact; False when a violation was recorded. ``caught``: a point of the leaving
        foot that the ground catches right after (a rear-toe or rear-heel contact), left out of (4.23).
        ``grounded_only``: (4.23) only for the leaving foot's points still on the ground (to ``CONTACT_TOLERANCE``):
        the knee latch's impact comes a few ms after the touchdown, when the leaving foot may already be in the
        air."""
        if not self.s.check_contacts:
            return True
        found = self._impulse_findings(kind, impulse, labels)
        leaving = _LEAVING_FOOT.get(kind)
        if leaving is not None:
            found += self._lift_off_findings(kind, leaving, qg, dq_plus, caught, grounded_only)
        for reason in found:
            self.violate(t, reason)
        return not found

    def _impulse_findings(self, kind: str, impulse: np.ndarray, labels: tuple[str, ...]) -> list[str]:
        """(4.21): every normal impulse > 0 and inside the friction cone; (4.22): a flat foot's impulse centre of
        pressure under it. An impulse within ``impulse_tolerance`` is a touchdown without impact: not checked."""
        mu, found = self.p.mu, []
        for fx_label, fy_label in _IMPULSE_PAIRS:
            if fy_label in labels:
                ix, iy = impulse[labels.index(fx_label)], impulse[labels.index(fy_label)]
                if self.s.impulse_tolerance > 0 and abs(iy) <= self.s.impulse_tolerance:
                    continue  # a touchdown without impact: no impulse to check
                if iy <= 0.0:
                    found.append(f"{kind} impact: normal impulse {fy_label} = {iy:.4g} N·s ≤ 0 (4.21)")
                elif abs(ix) > mu * iy:
                    found.append(
                        f"{kind} impact: impulse {fx_label}, {fy_label} outside the friction cone μ = {mu}, "
                        f"|{fx_label}|/{fy_label} = {abs(ix) / iy:.4g} (4.21)"
                    )
        for m_label, fy_label in (("M2", "I2y"), ("M1", "I1y")):
            if m_label in labels and impulse[labels.index(fy_label)] > self.s.impulse_tolerance:
                cop = impulse[labels.index(m_label)] / impulse[labels.index(fy_label)]
                if not -self.p.l_p <= cop <= self.p.toe_length:
                    found.append(f"{kind} impact: impulse centre of pressure {cop:.4f} m outside the foot (4.22)")
        return found

    def _lift_off_findings(
        self,
        kind: str,
        leaving: int,
        qg: np.ndarray,
        dq_plus: np.ndarray,
        caught: str | None,
        grounded_only: bool,
    ) -> list[str]:
        """(4.23): the old stance foot ``leaving`` leaves upward, to within :meth:`lift_off_tolerance`.

        That tolerance is the velocity an impulse of ``impulse_tolerance`` gives the robot (1.1 mm/s at 0.05 N·s).
        After a touchdown without impact the foot leaves from rest, (4.9), and the next phase's acceleration makes
        the lift-off. After an impact whose optimum leaves (4.23) active (the rear foot leaving at 0 m/s), a walk's
        tracking errors give a few µm/s of either sign; a downward one of that size would, in the rigid model, take
        a rear-foot impulse of the same tolerance. Whether the foot then really leaves is the next phase's ground
        check: a point that goes below the ground before it has left it ends the walk.
        """
        points = tuple(p for p in (f"heel{leaving}", f"toe{leaving}") if p != caught)
        if grounded_only:
            height = self.models["floating"].point_positions(qg, points)
            points = tuple(p for p in points if height[p][1] <= CONTACT_TOLERANCE)
        vel = self.models["floating"].point_velocities(qg, dq_plus, points) if points else {}
        v_min = min((vel[p][1] for p in points), default=0.0)
        if v_min < -self.lift_off_tolerance():
            return [
                f"{kind} impact: foot {leaving} does not leave the ground upward (4.23): "
                f"its heel or toe moves at {v_min:.3g} m/s"
            ]
        return []
