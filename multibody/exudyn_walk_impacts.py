"""The walk's impacts at a touchdown: flat landing, heel strike, toe landing, the knee latch; the leg exchange.

After a phase ends at an event, :meth:`_Touchdowns.transition` turns its last state into the next phase's start:

* single support, gait ``"flat"``: the swing foot lands flat (to ``flat_landing_tolerance``); the state is levelled
  onto the ground, the flat impact (3.35) applied (``"flat_knee_locked"`` (3.45) under the knee lock, or the plain
  one where the landing knee is left free for its latch), then the legs exchanged, E (3.47)–(3.48); a foot that
  lands off flat is held on the end it lands on and rocks onto its sole (``rocking_landing``), or is a violation;
* single support, gait ``"heel_toe"``: heel 2 strikes; the legs are exchanged *before* the heel impact (3.39), as
  (4.12) does, and double support follows;
* double support: toe 1 lands, the toe impact (3.42) (``"toe_knee_locked"`` (3.46) under the knee lock), and
  single support on foot 1 follows;
* a knee that reaches its latch (``contact_event="latch"``): the lock engages with its impact
  (:meth:`_Touchdowns.latch_knee`);
* any other ``contact_event``: a rear-foot contact (:mod:`multibody.exudyn_rear_contact`).

Every impact is logged with the other impact map's difference and checked (4.21)–(4.23).
"""

from __future__ import annotations

import math

import numpy as np

from .exudyn_model import ExudynBiped
from .exudyn_phase import PhaseRecord
from .exudyn_rear_contact import _Next, _RearContacts
from .exudyn_walk_state import _ImpactOutcome
from .kinematics import leg_exchange_matrix

_E = leg_exchange_matrix("general")

#: The longest a landing knee may take to reach its latch after an early touchdown (s), an assumption (an early
#: touchdown is a few ms early); then the lock engages where the knee is (exudyn_simulation, "Knee latch").
LATCH_WINDOW = 0.02
#: A landing knee within this of β (rad) is locked at the touchdown, the thesis' knee-locked impact (3.45), an
#: assumption: half the flat-landing tolerance on the swing foot's angle (2 mrad), and the foot angle at the next
#: landing moves by a fifth of the knee's error.
LATCH_AT_TOUCHDOWN = 1e-3


class _Touchdowns(_RearContacts):
    """The impacts and leg exchanges after a phase's event (module docstring)."""

    def transition(self, support: str, rec: PhaseRecord) -> _Next:
        """Impact and relabelling after a phase's event: the next phase, or a terminal status."""
        if rec.contact_event == "latch":
            return self.latch_knee(rec)
        if rec.contact_event is not None:
            return self.rear_foot_event(rec)
        self.toe_held, self.heel_held, self.rocking = False, False, None
        self.rear_toe_contacts, self.toe_slide, self.released = 0, 0.0, None
        model = self.models[support]
        qg, dqg = model.general_state(rec.q[-1], rec.dq[-1])
        if support == "double":
            return self._toe_landing(rec, model, qg, dqg)
        if self.s.gait == "flat":
            return self._flat_landing(rec, model, qg, dqg)
        return self._heel_strike(rec, model, qg, dqg)

    def _exchange_legs(self, dx: float) -> None:
        """A touchdown completed: the frame moves by dx to the new stance foot, whose leg label changes."""
        self.x_origin += dx
        self.steps += 1
        self.stance_leg = "B" if self.stance_leg == "A" else "A"

    def _flat_landing(self, rec: PhaseRecord, model: ExudynBiped, qg: np.ndarray, dqg: np.ndarray) -> _Next:
        """Gaits 1, 2: the swing foot lands flat; levelled, impact, legs exchanged; a leaving foot that turns down
        about its toe or heel is caught there."""
        t, point = float(rec.t[-1]), str(rec.event)
        if abs(qg[1]) > self.s.flat_landing_tolerance:
            if self.s.rocking_landing:
                return self._land_on_end(t, point, qg, dqg)
            self.violate(t, f"swing foot lands at q_p2 = {qg[1]:.4g} rad ({point} first), not flat")
            return "violation"
        q_level = self.level_flat_landing(rec.q[-1])
        q_raw = qg
        qg, _ = model.general_state(q_level, rec.dq[-1])
        kind, hit = self._landing_impact(t, qg, dqg)
        level = self.level_energy(qg, q_raw, dqg)
        self.log_event(t, kind, point, qg, dqg, hit, level)
        caught = self.caught_point(qg, hit.dq_plus)
        ok = self.check_impact(t, kind, hit.impulse, hit.labels, qg, hit.dq_plus, caught)
        ankle2 = model.point_positions(q_level, ("ankle2",))["ankle2"]
        q_next, dq_next = _E @ qg, _E @ hit.dq_plus
        self._exchange_legs(float(ankle2[0]))
        if caught and (ok or not self.s.stop_on_violation):
            return self.catch_rear(t, f"{caught[:-1]}2", q_next, dq_next)
        if not ok and self.s.stop_on_violation:
            return "violation"
        return ("single", q_next[1:7], dq_next[1:7])

    def _land_on_end(self, t: float, point: str, qg: np.ndarray, dqg: np.ndarray) -> _Next:
        """Gaits 1, 2 with ``rocking_landing``: the swing foot touches down off flat on ``point`` (its toe or heel),
        held there by the point's impact beside the stance foot (the rear-point model's, logged ``landing_toe`` or
        ``landing_heel``), and the step goes on until the foot's other end lands, the flat landing."""
        self.rocking = point
        self.rear_toe_contacts = 1
        return self.hold(t, point, qg, dqg, label=self.landing_label(point))

    def _landing_impact(self, t: float, qg: np.ndarray, dqg: np.ndarray) -> tuple[str, _ImpactOutcome]:
        """The flat landing's impact kind and outcome: knee-locked under the knee lock, except where the landing knee
        (θ2 in the new labels) is short of its latch β and still turns towards it after a flat impact without the
        knee row: then that impact, the knee left free until it gets there (exudyn_simulation, "Knee latch")."""
        kind = "flat_knee_locked" if self.s.knee_lock else "flat"
        hit = self.impact(kind, qg, dqg)
        if self.s.knee_lock and self.s.knee_latch is not None:
            free = self.impact("flat", qg, dqg)
            knee = float(self.biped.joint_angles((_E @ qg)[1:7], "single")[1])
            knee_rate = float(self.biped.joint_rates((_E @ free.dq_plus)[1:7], "single")[1])
            gap = self.s.knee_latch - knee
            if abs(gap) > LATCH_AT_TOUCHDOWN and gap * knee_rate > 0.0:
                kind, hit = "flat", free
                self.latch = (self.s.knee_latch, math.copysign(1.0, gap), t + LATCH_WINDOW)
        return kind, hit

    def _heel_strike(self, rec: PhaseRecord, model: ExudynBiped, qg: np.ndarray, dqg: np.ndarray) -> _Next:
        """Gait 3: heel 2 strikes (put on the ground after a tangential strike); legs exchanged, then the heel impact
        (4.12); double support follows."""
        t, point = float(rec.t[-1]), str(rec.event)
        if point != "heel2":
            self.violate(t, f"gait 3 expects a heel strike, but {point} reached the ground first")
            return "violation"
        q_ss = rec.q[-1]
        level = 0.0
        if self.s.tangential_touchdown > 0:  # a tangential strike leaves the heel up to that high
            q_ss = self.level_heel_strike(q_ss)
            q_raw = qg
            qg, _ = model.general_state(q_ss, rec.dq[-1])
            level = self.level_energy(qg, q_raw, dqg)
        heel2 = model.point_positions(q_ss, ("heel2",))["heel2"]
        q_ex, dq_ex = _E @ qg, _E @ dqg  # relabel before the heel impact (4.12)
        hit = self.impact("heel", q_ex, dq_ex)
        self.log_event(t, "heel", point, q_ex, dq_ex, hit, level)
        ok = self.check_impact(t, "heel", hit.impulse, hit.labels, q_ex, hit.dq_plus)
        self._exchange_legs(float(heel2[0]))
        if not ok and self.s.stop_on_violation:
            return "violation"
        return ("double", q_ex[:7], hit.dq_plus[:7])

    def _toe_landing(self, rec: PhaseRecord, model: ExudynBiped, qg: np.ndarray, dqg: np.ndarray) -> _Next:
        """Gait 3, the end of double support: toe 1 lands, the toe impact; single support on foot 1 follows."""
        t, point = float(rec.t[-1]), str(rec.event)
        kind = "toe_knee_locked" if self.s.knee_lock else "toe"
        hit = self.impact(kind, qg, dqg)
        self.log_event(t, kind, point, qg, dqg, hit)
        ok = self.check_impact(t, kind, hit.impulse, hit.labels, qg, hit.dq_plus)
        ankle1 = model.point_positions(rec.q[-1], ("ankle1",))["ankle1"]
        self.x_origin += float(ankle1[0])
        if not ok and self.s.stop_on_violation:
            return "violation"
        return ("single", qg[1:7], hit.dq_plus[1:7])

    def latch_knee(self, rec: PhaseRecord) -> _Next:
        """The stance knee reached its latch (exudyn_simulation, "Knee latch"): the lock engages with its impact, the
        knee row of (3.43)–(3.46) with foot 1 held, beside the rear toe or heel where one is held (sliding through the
        impact where it slides), and the step goes on. Logged as ``knee_latch`` (``knee_latch_rear_toe``,
        ``knee_latch_rear_heel``), point ``knee``, and checked (4.21)–(4.23); a point of the leaving foot that the
        impulse sends down on the ground is caught there (:meth:`caught_rear_point`)."""
        t = float(rec.t[-1])
        self.latch = None
        qg, dqg = self.models["single"].general_state(rec.q[-1], rec.dq[-1])
        held = "toe2" if self.toe_held else "heel2" if self.heel_held else None
        kind = "toe_knee_locked" if held is None else self.rear_kind(held)  # the lock now engaged: knee-locked rows
        label = "knee_latch" if held is None else f"knee_latch_{kind.removesuffix('_knee_locked')}"
        hit = self.impact(kind, qg, dqg, self.toe_slide if held and self.toe_slide else None)
        self.log_event(t, label, "knee", qg, dqg, hit)
        caught = None if held is not None else self.caught_rear_point(qg, hit.dq_plus)
        ok = self.check_impact(t, label, hit.impulse, hit.labels, qg, hit.dq_plus, caught, True)
        if not ok and self.s.stop_on_violation:
            return "violation"
        if caught is not None:
            return self._catch_after_latch(t, caught, qg, hit.dq_plus)
        return ("single", qg[1:7], hit.dq_plus[1:7])

    def _catch_after_latch(self, t: float, caught: str, qg: np.ndarray, dq_plus: np.ndarray) -> _Next:
        """Hold the leaving foot's point that the latch's impulse sends down, levelled onto the ground if below it."""
        level = 0.0
        if float(self.models["floating"].point_positions(qg, (caught,))[caught][1]) < 0.0:
            q_level = self._put_at_height(np.array(qg[1:7], dtype=float), caught, 0.0, keep_foot_angle=False)
            q_raw = qg
            qg, _ = self.models["single"].general_state(q_level, dq_plus[1:7])
            level = self.level_energy(qg, q_raw, dq_plus)
        self.rear_toe_contacts = 1
        return self.hold(t, caught, qg, dq_plus, level=level)
