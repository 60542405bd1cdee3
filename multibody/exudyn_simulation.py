"""Hybrid forward simulation of walking with the Exudyn model: phases, events, impacts, leg exchange.

:func:`simulate_walk` chains contact phases of :class:`multibody.exudyn_model.ExudynBiped`:

* ``gait="flat"`` (gaits 1 and 2, §4): single support until the swing sole lands (heel 2 or toe 2
  reaching the ground, with the foot flat to ``flat_landing_tolerance``); flat-foot impact (3.35)
  (``"flat_knee_locked"`` (3.45) with the knee lock, or the knee latch below); leg exchange E (3.47)–(3.48);
  next single support.
* ``gait="heel_toe"`` (gait 3): single support until heel 2 strikes; legs exchanged *before* the heel
  impact as (4.12) does, heel impact (3.39) holding heel 1 and toe 2; double support until toe 1 lands;
  toe impact (3.42) (``"toe_knee_locked"`` (3.46) with the knee lock); single support on foot 1.

Every phase is one :meth:`ExudynBiped.simulate`: Exudyn's implicit solver, with the event located
inside the step. The impact map is Exudyn's (``impact_map="exudyn"``, (3.35) solved with Exudyn's
mass matrix and contact Jacobians of the free robot) or the analytic one (``"analytic"``,
:meth:`multibody.Biped.impact`); the other one is evaluated too and their difference recorded in
the events table, so every impact is cross-checked.

The walk is spread over these modules: :mod:`multibody.exudyn_walk_types` (:class:`WalkSettings`,
:class:`WalkResult`, the tables' columns), :mod:`multibody.exudyn_walk` (the walk's state and its phases, with its
parts in :mod:`multibody.exudyn_walk_checks`, :mod:`multibody.exudyn_walk_levelling`,
:mod:`multibody.exudyn_walk_impacts` and :mod:`multibody.exudyn_rear_contact`) and this module, which runs it.

Frames: each phase uses its model's frame (single support: origin on the ground below the stance
ankle; double support: origin at heel 1). ``x_origin`` in the samples is the world x of that origin,
so the hip's world x is ``x_origin + x_h``.

Ground-contact validity is checked on every sample and every impact, with the contact forces of
Exudyn's constraint multipliers (:mod:`multibody.exudyn_walk_checks`):

* normal reaction > 0 on every foot in contact (4.17); friction cone |R_x| ≤ μ R_y (4.19), μ = ``params.mu``;
* ZMP inside the support: −l_p ≤ ZMP ≤ L_p − l_p from the stance ankle in single support (4.18), to the
  optimiser's own tolerance on its scaled row (:data:`ZMP_ROW_TOLERANCE`), between toe 2 and heel 1 in double
  support (to :data:`ZMP_EDGE_TOLERANCE`);
* impacts: normal impulses > 0 inside the friction cone (4.21), the impulse's centre of pressure under
  a flat landing foot (4.22), the foot that leaves the ground leaves upward (4.23);
* swing points above the ground (4.20): a watched point reaching the ground ends the phase.

Rear-toe contact (``WalkSettings.rear_toe_contact``). At the start of single support the old stance foot leaves
the ground; in gaits 1 and 3 it leaves at zero velocity ((4.9), (4.23) active), so a walk whose torques lag the
optimum's can bring its toe back down before it has left. The rigid ground then holds the toe: the located
touchdown of toe 2 is a ``"rear_toe"`` impact (:mod:`multibody.impacts`: foot 1 flat and toe 2 held, knee 1 too
under the knee lock), and the phase goes on with toe 2 held on the ground (the rear-toe model,
``ExudynBiped("single", rear_toe=True)``), foot 2 turning about it, until the toe's normal reaction falls to 0;
then the single support goes on free. Neither is a new step: the torque law's timeline runs on (its method
``continue_phase(phase, t)`` is called instead of ``start_phase``), the leg labels stay. While the toe is held,
its reaction must stay in the friction cone (4.19) (the stance foot's conditions are checked as in any single
support), and heel 2 may not reach the ground; a toe that comes back more than :data:`MAX_REAR_TOE_CONTACTS`
times in one step is a violation. The same holds for a toe that never leaves: a flat touchdown whose impact leaves
the old stance foot turning about its toe, heel up and toe down faster than (4.23) accepts
(``_Walk.catches_rear_toe``), is followed at once by that ``"rear_toe"`` impact, and the new step starts with
toe 2 held. Off (the default), such a toe is a violation, ``"went below the ground without leaving it"`` or
(4.23). (:mod:`multibody.exudyn_rear_contact`.)

Sliding rear toe (``WalkSettings.rear_toe_sliding``, with the contact). Where the held toe's reaction leaves the
friction cone, |R2x| > μ R2y, the held phase ends at that sample and the toe slides from there: the sliding
rear-toe model (``ExudynBiped("single", rear_toe=True, toe_slide=True)``) keeps its height on the ground and
applies the Coulomb force c R2y in x, c = μ with the sign of the R2x the ground could not give (so it opposes the
slip), R2y that of the step's start. The slide ends where the toe stops, c ẋ_toe = 0, located inside the step
(``ExudynBiped.simulate``; a ``"rear_toe"`` impact holds it again, taking up the rounding left of its speed; it counts
as a contact of the step), or where R2y ≤ 0 (it lets go). A rear-toe impact whose no-slip impulse would leave the
cone (a toe that comes back while it still slides, let go where its normal reaction chattered to 0) is a sliding
impact instead (:mod:`multibody.impacts`, "Sliding rear toe"; ``_Walk.hold``): its impulse on the cone's
edge, and the step goes on with the toe sliding. The column ``W_friction`` is the friction work since the walk's
start (J, ≤ 0): the robot's mechanical energy changes by the actuators' work, the impacts and it. While it slides
``R2x`` is the friction force. Off, leaving the cone is a violation (4.19), as for any contact.

Rear-heel contact (``WalkSettings.rear_heel_contact``): the mirror of the rear-toe contact. A leaving foot that
tips back, toe up and heel down, before it has left (a few ms after an exchange), or that a flat impact leaves
turning down about its heel (``_Walk.catches_rear_heel``), is held on its heel: a ``"rear_heel"`` impact
(:mod:`multibody.impacts`), then single support with heel 2 held (the rear-heel model,
``ExudynBiped("single", rear_heel=True)``), foot 2 turning about it, until the heel's normal reaction falls
to 0. Its contacts count with the toe's (:data:`MAX_REAR_TOE_CONTACTS`); with ``rear_toe_sliding`` it slides as the
toe does. Toe 2 may not come down while the heel is held, nor heel 2 while the toe is, except at the sample where the
held end lets go: the foot then rocks onto the other end (``_Walk.rocks_onto``, levelled onto the ground, the
energy booked as ``E_level``). A point let go and caught again at one instant slides (``_Walk.take_up``): its
sticking contact would pull, and free it goes straight back down.

Rocking landing (``WalkSettings.rocking_landing``, with both rear contacts; gaits 1 and 2). A swing foot that
touches down on its toe or heel more than ``flat_landing_tolerance`` off flat is held on that end, with the
rear-point models of foot 2 beside the flat stance foot: the end's no-slip impact (logged ``"landing_toe"``,
``"landing_heel"``), sliding through it where its impulse would leave the friction cone or would pull (stopping
the end's horizontal motion would take a pull: the end slides against that motion). The step goes on (the torque
law's ``continue_phase``) with the foot turning about the held end until its other end reaches the ground: that
touchdown is the flat landing, with its impact (3.35) and the leg exchange. The held end may let go on the way, as a
rear contact does; the foot is then free until it touches again. The model holds the stance foot flat through all
of it, so a landing whose impact would lift the stance foot ((4.21) on I1y) ends the walk: the robot carried by the
landing end alone is not modelled. Off (the default), such a touchdown is a violation, ``"not flat"``.

Knee latch (``WalkSettings.knee_latch`` = β, with the knee lock). The knee-locked flat-foot gaits lock the landing
knee at its touchdown ((3.43)–(3.45)), where the optimum has it reach β with a fast extension (about 7 rad/s in the
chapter-5 gait-1 optima C1, C2, D). A walk's touchdown comes a few ms early or late (gait 1 lands at zero velocity:
tangentially, so 0.2 mm of height moves it by ms), and a lock that engages where the knee then is holds it 10–30
mrad off β for the whole next step, whose swing foot lands off flat. With the latch the lock is a stop at β
that engages when the knee gets there. A touchdown whose landing knee is still more than :data:`LATCH_AT_TOUCHDOWN`
short of β (nearer, it is locked at the touchdown, the knee-locked impact (3.45)) and, after the flat impact (3.35)
without the knee row, turns towards it, leaves the knee free: single support goes on (the torque law's
``set_knee_lock(False)``, then ``continue_phase`` as for a rear-toe contact) until the knee is within
``exudyn_model.LATCH_TOLERANCE`` of β, located inside the step, or for :data:`LATCH_WINDOW` at most. There
the lock engages with its impact (``_Walk.latch_knee``, the knee row of (3.43)–(3.46) with foot 1 held), and
the locked single support goes on in the same step. A knee that has already reached or passed β at the touchdown
(a late one), or that turns away from it, is locked at the touchdown, as without the latch.
(:mod:`multibody.exudyn_walk_impacts`.)

The start. A single-support start state whose foot 2 lies below the ground by at most
:data:`START_LEVEL_TOLERANCE` (the optimiser's accepted landing height) is first levelled onto it
(``_Walk.level_start``, ``WalkResult.start_level``); a deeper one stops at t = 0.

A violation ends the walk with ``status="violation"``, its time and reason (or, with
``stop_on_violation=False``, is collected and the walk goes on); nothing raises from inside the
simulation except a faulty torque law.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ._arrays import Array
from ._checks import as_samples
from .exudyn_events import CONTACT_TOLERANCE, MAX_TANGENTIAL_TOUCHDOWN
from .exudyn_model import ExudynBiped
from .exudyn_phase import PhaseRecord, TorqueLaw
from .exudyn_rear_contact import MAX_REAR_TOE_CONTACTS
from .exudyn_solver import SolverSettings
from .exudyn_walk import _Walk
from .exudyn_walk_checks import ZMP_EDGE_TOLERANCE, ZMP_ROW_TOLERANCE
from .exudyn_walk_impacts import LATCH_AT_TOUCHDOWN, LATCH_WINDOW
from .exudyn_walk_levelling import START_LEVEL_TOLERANCE
from .exudyn_walk_types import EVENT_COLUMNS, GAITS, SAMPLE_COLUMNS, Violation, WalkResult, WalkSettings
from .parameters import HYDROID, BipedParameters
from .springs import Springs

__all__ = [
    "CONTACT_TOLERANCE",
    "EVENT_COLUMNS",
    "GAITS",
    "LATCH_AT_TOUCHDOWN",
    "LATCH_WINDOW",
    "MAX_REAR_TOE_CONTACTS",
    "MAX_TANGENTIAL_TOUCHDOWN",
    "SAMPLE_COLUMNS",
    "START_LEVEL_TOLERANCE",
    "ZMP_EDGE_TOLERANCE",
    "ZMP_ROW_TOLERANCE",
    "ExudynBiped",
    "PhaseRecord",
    "SolverSettings",
    "TorqueLaw",
    "Violation",
    "WalkResult",
    "WalkSettings",
    "simulate_walk",
]


def simulate_walk(
    q0: object,
    dq0: object,
    torque: TorqueLaw | None = None,
    settings: WalkSettings | None = None,
    params: BipedParameters = HYDROID,
    springs: Springs | None = None,
) -> WalkResult:
    """Hybrid forward simulation of walking with the Exudyn model through phases and impacts.

    Args:
        q0, dq0: initial state: ``q_ss (6,)`` to start in single support, or ``q_ds (7,)`` (gait
            ``"heel_toe"`` only) to start in double support, with its rates.
        torque: the torque law ``torque(t, q, dq) -> (6,)`` (N·m), t absolute (s), q, dq in the
            coordinates of the current phase (6 in single, 7 in double support). If it has a method
            ``start_phase(phase: int, support: str, t: float)``, that is called before each phase (or
            ``continue_phase(phase, t)`` for one that goes on with its step), and with a method
            ``set_knee_lock(engaged: bool)`` it is told before each phase whether a knee-locked gait's lock is
            engaged (False while a landing knee is on its way to its latch, ``WalkSettings.knee_latch``).
            None: passive. Γ2 is 0 while the knee is locked.
        settings: :class:`WalkSettings` (gait, steps, solver, impact map, checks).
        params: the robot.
        springs: parallel springs (3.21), the same :class:`multibody.Springs` as the analytic model.

    Returns:
        A :class:`WalkResult` with the samples and events as pandas DataFrames and the status.
    """
    if settings is None:
        settings = WalkSettings()
    support, q, dq = _start_state(q0, dq0, torque, settings)
    walk = _Walk(settings, params, springs, torque)
    start_level = 0.0
    if support == "single":
        q, start_level = walk.level_start(q)
    status, reason, t = _walk_phases(walk, support, q, dq)
    if walk.violations:
        first = walk.violations[0]
        if status in ("ok", "violation"):
            status, reason, t = "violation", first.reason, first.t
    samples = pd.concat(walk.rows, ignore_index=True) if walk.rows else pd.DataFrame(columns=list(SAMPLE_COLUMNS))
    return WalkResult(
        samples=samples,
        events=pd.DataFrame(walk.events, columns=list(EVENT_COLUMNS)),
        status=status,
        reason=reason,
        t_status=t,
        steps=walk.steps,
        violations=walk.violations,
        start_level=start_level,
    )


def _start_state(
    q0: Array, dq0: Array, torque: TorqueLaw | None, settings: WalkSettings
) -> tuple[str, np.ndarray, np.ndarray]:
    """The checked arguments of :func:`simulate_walk`: the start's support and its state ``(k,)``."""
    if not isinstance(settings, WalkSettings):
        raise ValueError(f"settings must be a WalkSettings or None, got {type(settings).__name__}")
    if torque is not None and not callable(torque):
        raise ValueError(f"torque must be a callable torque(t, q, dq) -> (6,) or None, got {type(torque).__name__}")
    width = np.shape(q0)[0] if np.ndim(q0) == 1 else None
    if width not in (6, 7):
        raise ValueError(f"q0: expected q_ss (6,) or q_ds (7,), got shape {np.shape(q0)}")
    support = "single" if width == 6 else "double"
    if support == "double" and settings.gait != "heel_toe":
        raise ValueError("q0: a double-support start (7 coordinates) needs gait='heel_toe'")
    q, _ = as_samples("q0", q0, width)
    dq, _ = as_samples("dq0", dq0, width)
    return support, q[0], dq[0]


def _walk_phases(walk: _Walk, support: str, q: np.ndarray, dq: np.ndarray) -> tuple[str, str, float]:
    """Run phase after phase, each followed by its impact or contact change, until the walk ends: its status, the
    reason and the time reached."""
    settings = walk.s
    t, status, reason = 0.0, "ok", f"{settings.n_steps} steps completed"
    continuing = False
    while walk.steps < settings.n_steps:
        if t >= settings.t_end - 1e-12:
            reason = "end time reached"
            break
        rec, terminal = walk.run_phase(support, q, dq, t, continuing)
        if rec.t.size:
            t = float(rec.t[-1])
        if terminal is not None:
            return terminal, _terminal_reason(terminal, rec, settings, support, reason), t
        nxt = walk.transition(support, rec)
        # the same step goes on after a rear contact's change, and after a swing foot's landing on one end
        continuing = rec.contact_event is not None or walk.rocking is not None
        walk.phase += 1
        if isinstance(nxt, str):
            return nxt, reason, t
        support, q, dq = nxt
    return status, reason, t


def _terminal_reason(terminal: str, rec: PhaseRecord, settings: WalkSettings, support: str, reason: str) -> str:
    """Why a phase ended the walk (a violation's reason comes from the walk's violations)."""
    if terminal == "ok":
        return "end time reached"
    if terminal == "no_event":
        return f"no event in {settings.max_phase_duration} s of {support} support"
    if terminal == "solver_failure":
        return rec.reason
    return reason
