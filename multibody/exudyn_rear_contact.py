"""The rear-toe and rear-heel contacts of the walk: a leaving foot held on the ground by its toe or heel.

:mod:`multibody.exudyn_simulation` ("Rear-toe contact", "Sliding rear toe", "Rear-heel contact") describes the
contacts. Here is how the walk takes them up, lets them go and slides them: a phase of the rear-toe (rear-heel)
model ends with a ``contact_event`` (:class:`~multibody.exudyn_phase.PhaseRecord`), and
:meth:`_RearContacts.rear_foot_event` continues the single support, held or free; a flat touchdown or the knee
latch's impact whose leaving foot turns down about one of its ends is caught there (:meth:`_RearContacts.hold`).
"""

from __future__ import annotations

import math

import numpy as np

from .exudyn_events import CONTACT_TOLERANCE
from .exudyn_phase import PhaseRecord
from .exudyn_walk_checks import _ContactChecks
from .exudyn_walk_levelling import _Levelling
from .exudyn_walk_state import _ImpactOutcome

#: At most this many rear-toe contacts in one step (WalkSettings.rear_toe_contact), a slide's stop included; more is a
#: violation.
MAX_REAR_TOE_CONTACTS = 20

#: The next phase, ("single", q_ss, q̇_ss), or a terminal status of the walk.
_Next = tuple[str, np.ndarray, np.ndarray] | str


class _RearContacts(_ContactChecks, _Levelling):
    """Taking up, letting go and sliding the rear-toe and rear-heel contacts (module docstring)."""

    def rear_foot_event(self, rec: PhaseRecord) -> _Next:
        """A rear-foot contact (toe or heel) taken up (its impact), let go, starting or ending a slide: the single
        support goes on, held or free."""
        t = float(rec.t[-1])
        if rec.contact_event == "release":
            return self._release(rec, t)
        if rec.contact_event == "slide":  # the held point's reaction left the cone: it slides against R2x's pull
            r2 = self.model("single").reactions(rec.lam[-1:])["R2"][0]
            self.toe_slide, self.toe_normal = math.copysign(self.p.mu, float(r2[0])), float(r2[1])
            # The held point's speed at a sample is zero only to the index-3 solver's rounding (µm/s): its no-slip
            # impact map takes it up before the slide starts from rest, as the sliding model needs.
            qg, dqg = self.models["single"].general_state(rec.q[-1], rec.dq[-1])
            dq_plus = self.point_impact(t, str(rec.event), qg, dqg).dq_plus
            return ("single", qg[1:7], dq_plus[1:7])
        if rec.contact_event == "stick":  # the sliding point stopped: held again (the impact takes its last speed)
            self.toe_slide = 0.0
        return self.take_up(rec, str(rec.event))

    def _release(self, rec: PhaseRecord, t: float) -> _Next:
        """The held point let go (R2y ≤ 0): the single support goes on free, or rocks onto the foot's other end."""
        held = "toe2" if self.toe_held else "heel2"
        if not self.toe_slide:  # what the sticking contact asked of the ground as it let go (see take_up)
            r2 = self.model("single").reactions(rec.lam[-1:])["R2"][0]
            self.released = (t, held, float(r2[0]))
        self.toe_held, self.heel_held, self.toe_slide = False, False, 0.0
        rocked = self.rocks_onto(held, rec)
        if rocked is not None:
            return self.take_up(rec, *rocked)
        return ("single", rec.q[-1], rec.dq[-1])

    @staticmethod
    def landing_label(point: str) -> str:
        """The events table's name of a landing foot's impact on ``point`` (``"toe2"``, ``"heel2"``):
        ``landing_toe``, ``landing_heel``."""
        return f"landing_{point[:-1]}"

    def rear_kind(self, point: str) -> str:
        """The impact kind that holds ``point`` of foot 2 (``"toe2"``, ``"heel2"``) beside foot 1: knee-locked under
        the lock."""
        kind = {"toe2": "rear_toe", "heel2": "rear_heel"}[point]
        return f"{kind}_knee_locked" if self.s.knee_lock and not self.latching else kind

    def point_impact(self, t: float, point: str, qg: np.ndarray, dqg: np.ndarray) -> _ImpactOutcome:
        """The no-slip impact holding ``point`` at the general state (qg, q̇g), logged."""
        kind = self.rear_kind(point)
        hit = self.impact(kind, qg, dqg)
        self.log_event(t, kind, point, qg, dqg, hit)
        return hit

    def rocks_onto(self, held: str, rec: PhaseRecord) -> tuple[str, np.ndarray, float] | None:
        """Where the held ``point`` of foot 2 lets go at the sample where the other end of the foot has come down to
        the ground (to :data:`CONTACT_TOLERANCE`, or within that last step below it: the phase's watch is not read at
        the sample that ends it) and still moves down, the foot rocks onto that end: (point, the state with it levelled
        onto the ground, the energy the levelling adds (J)); None otherwise, or with one contact off."""
        if not (self.s.rear_toe_contact and self.s.rear_heel_contact):
            return None
        other = "heel2" if held == "toe2" else "toe2"
        qg, dqg = self.models["single"].general_state(rec.q[-1], rec.dq[-1])
        floating = self.models["floating"]
        y = float(floating.point_positions(qg, (other,))[other][1])
        v = float(floating.point_velocities(qg, dqg, (other,))[other][1])
        if y > CONTACT_TOLERANCE or v > 0.0:
            return None
        q_level = self._put_at_height(np.array(rec.q[-1], dtype=float), other, 0.0, keep_foot_angle=False)
        qg_level, _ = self.models["single"].general_state(q_level, rec.dq[-1])
        return other, q_level, self.level_energy(qg_level, qg, dqg)

    def take_up(self, rec: PhaseRecord, point: str, q_ss: np.ndarray | None = None, level: float = 0.0) -> _Next:
        """Hold foot 2 by ``point`` (``"toe2"``, ``"heel2"``) at the phase's last sample (or at ``q_ss``, the state
        levelled by :meth:`rocks_onto`, which adds ``level`` J), in the mode the rigid, Coulomb-frictional ground's
        complementarity conditions leave:

        * A point let go at this very instant (:attr:`released`; the free foot went straight back down, so it does
          not leave), whose sticking contact pulled, slides (with ``rear_toe_sliding``): the ground can neither
          hold it in place nor let it go, so it holds its height and gives the friction μ R2y against the pull.
        * Otherwise the point itself (:meth:`hold`), sliding through the impact where its no-slip impulse leaves the
          cone.

        A point found above the ground there (:data:`CONTACT_TOLERANCE`) is not taken up: the single support goes on
        free. That happens where the event search's restarted step, its initial accelerations recomputed after the
        held torque jumped, did not reach the crossing the continued step did (the phase then ends at the step's
        end): nothing touches, and holding the point would take a pulling impulse (4.21)."""
        t = float(rec.t[-1])
        self.rear_toe_contacts += 1
        if self.rear_toe_contacts > MAX_REAR_TOE_CONTACTS:
            self.violate(
                t,
                f"the rear foot was taken up more than {MAX_REAR_TOE_CONTACTS} times in one step (its toe or heel "
                "back onto the ground, or stopped after a slide)",
            )
            return "violation"
        qg, dqg = self.models["single"].general_state(rec.q[-1] if q_ss is None else q_ss, rec.dq[-1])
        height = float(self.models["floating"].point_positions(qg, (point,))[point][1])
        if height > CONTACT_TOLERANCE:
            return ("single", rec.q[-1], rec.dq[-1])
        released, self.released = self.released, None
        label = self.landing_label(point) if self.rocking is not None else None  # the landing foot, touching again
        if self.s.rear_toe_sliding and released is not None and released[1] == point and abs(released[0] - t) <= 1e-12:
            return self.hold(t, point, qg, dqg, slide=math.copysign(self.p.mu, released[2]), level=level, label=label)
        return self.hold(t, point, qg, dqg, level=level, label=label)

    def hold(
        self,
        t: float,
        point: str,
        qg: np.ndarray,
        dqg: np.ndarray,
        slide: float | None = None,
        level: float = 0.0,
        label: str | None = None,
    ) -> _Next:
        """Take up the rear-toe (rear-heel) contact: its impact, checked ((4.21)–(4.22)), then single support with
        ``point`` held; ``slide`` = c: it starts sliding from rest after its no-slip impact (:meth:`take_up`);
        ``label``: a swing foot's landing end (its impact's name in the events table and the checks; the kind
        otherwise). While :attr:`rocking` (a landing foot's end), it also slides where sticking would pull
        (:meth:`sliding_coefficient`).

        With ``rear_toe_sliding``, a point whose no-slip impulse would leave the friction cone slides through the
        impact instead (:mod:`multibody.impacts`, "Sliding rear toe": the impulse on the cone's edge, c = ±μ with
        the no-slip impulse's sign) and the step goes on with it sliding (``toe_slide = c``; the first step's
        friction from R2y = 0, the next ones' from the reaction at each step's start). This is the toe let go while
        it slides, which comes straight back: sliding through the impact costs µJ, where sticking would take an
        impulse outside the cone."""
        kind = self.rear_kind(point)
        name = label or kind
        hit = self.impact(kind, qg, dqg)
        c = None
        if slide is None:  # a landing end may slide where sticking would pull; a rear contact's pull is a violation
            landing = self.rocking is not None
            slip = float(self.models["floating"].point_velocities(qg, dqg, (point,))[point][0]) if landing else 0.0
            c = self.sliding_coefficient(hit.impulse, hit.labels, point, slip)
        if c is not None:
            hit = self.impact(kind, qg, dqg, friction=c)
            slip = float(self.models["floating"].point_velocities(qg, hit.dq_plus, (point,))[point][0])
            if c * slip >= 0.0:  # the friction would have stopped it within the impact, yet sticking needs more
                self.log_event(t, name, point, qg, dqg, hit, level)
                self.violate(
                    t, f"{name} impact: the {point[:-1]} neither sticks (outside the cone) nor slides ({slip:.3g} m/s)"
                )
                return "violation"
        self.log_event(t, name, point, qg, dqg, hit, level)
        if not self.check_impact(t, name, hit.impulse, hit.labels, qg, hit.dq_plus) and self.s.stop_on_violation:
            return "violation"
        self.toe_held, self.heel_held = point == "toe2", point == "heel2"
        c = slide if slide is not None else c
        self.toe_slide, self.toe_normal = (c, 0.0) if c is not None else (0.0, 0.0)
        return ("single", qg[1:7], hit.dq_plus[1:7])

    def sliding_coefficient(
        self, impulse: np.ndarray, labels: tuple, point: str = "toe2", slip: float = 0.0
    ) -> float | None:
        """c = ±μ where the point may slide (``rear_toe_sliding``) and a rear-toe (rear-heel) impact's no-slip impulse
        is one the ground cannot give, as :meth:`check_impact` would find it (normal impulse beyond
        ``impulse_tolerance``): outside the friction cone, c with the no-slip tangential impulse's sign; or pulling,
        because stopping the point's horizontal ``slip`` (m/s, before the impact) would take a pull, c against
        that slip (a swing foot's end that touches the ground moving forward). None where it sticks."""
        if not self.s.rear_toe_sliding:
            return None
        name = point[:-1]
        ix, iy = float(impulse[labels.index(f"I2x_{name}")]), float(impulse[labels.index(f"I2y_{name}")])
        if abs(iy) <= self.s.impulse_tolerance:
            return None  # a contact without impact: (4.21) checks none
        if iy < 0.0:
            return -math.copysign(self.p.mu, slip) if slip != 0.0 else None
        if abs(ix) <= self.p.mu * iy:
            return None  # it sticks
        return math.copysign(self.p.mu, ix)

    # ------------------------------------------------------- caught after an impact
    def catches_rear_toe(self, qg: np.ndarray, dq_plus: np.ndarray) -> bool:
        """Whether the ground catches the old stance foot's toe right after a flat touchdown
        (``WalkSettings.rear_toe_contact``): the impact leaves that toe moving down (below −
        :meth:`lift_off_tolerance`, which (4.23) would reject) while its heel rises, the foot turning about the
        toe (mm/s down, ten times that up, in gait-1 walks with the electric drive)."""
        return self.s.rear_toe_contact and self._turns_down_about(qg, dq_plus, "toe1", "heel1")

    def catches_rear_heel(self, qg: np.ndarray, dq_plus: np.ndarray) -> bool:
        """The mirror of :meth:`catches_rear_toe` (``WalkSettings.rear_heel_contact``): the impact leaves the old
        stance foot's heel moving down while its toe rises, the foot tipping back about its heel."""
        return self.s.rear_heel_contact and self._turns_down_about(qg, dq_plus, "heel1", "toe1")

    def _turns_down_about(self, qg: np.ndarray, dq_plus: np.ndarray, down: str, up: str) -> bool:
        """After an impact, foot 1's point ``down`` moves down faster than (4.23) accepts
        (:meth:`lift_off_tolerance`) while its other end ``up`` does not."""
        vel = self.models["floating"].point_velocities(qg, dq_plus, (down, up))
        v_tol = self.lift_off_tolerance()
        return bool(vel[down][1] < -v_tol <= vel[up][1])

    def caught_point(self, qg: np.ndarray, dq_plus: np.ndarray) -> str | None:
        """The point of the old stance foot 1 that the ground catches right after a flat touchdown: ``"toe1"``
        (:meth:`catches_rear_toe`), ``"heel1"`` (:meth:`catches_rear_heel`) or None."""
        if self.catches_rear_toe(qg, dq_plus):
            return "toe1"
        return "heel1" if self.catches_rear_heel(qg, dq_plus) else None

    def catch_rear(self, t: float, point: str, qg: np.ndarray, dqg: np.ndarray) -> _Next:
        """The rear-toe (rear-heel) impact right after a flat touchdown whose old stance toe (heel) moves down
        (:meth:`caught_point`), in the new labels (``point``, toe 2 or heel 2, the old stance foot's): the new step
        starts with it held, as after a point that comes back onto the ground (:meth:`rear_foot_event`). Two impacts
        in sequence at one instant: the flat one, then this one, each checked ((4.21)–(4.23)) and each never
        creating kinetic energy."""
        self.rear_toe_contacts = 1
        return self.hold(t, point, qg, dqg)

    def caught_rear_point(self, qg: np.ndarray, dq_plus: np.ndarray) -> str | None:
        """The point of the leaving foot 2 that the ground catches right after the latch's impact: on the ground
        (to :data:`CONTACT_TOLERANCE`, or below it) and moving down faster than (4.23) accepts
        (:meth:`lift_off_tolerance`), with the rear-toe (rear-heel) contact on; None otherwise. A foot that left at
        0 m/s is still on the ground a few ms later, when the latch's impulse can send its toe down."""
        floating = self.models["floating"]
        pos = floating.point_positions(qg, ("toe2", "heel2"))
        vel = floating.point_velocities(qg, dq_plus, ("toe2", "heel2"))
        v_tol = self.lift_off_tolerance()
        for point, on in (("toe2", self.s.rear_toe_contact), ("heel2", self.s.rear_heel_contact)):
            if on and pos[point][1] <= CONTACT_TOLERANCE and vel[point][1] < -v_tol:
                return point
        return None
