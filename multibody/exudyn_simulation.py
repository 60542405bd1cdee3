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

Frames: each phase uses its model's frame (single support: origin on the ground below the stance
ankle; double support: origin at heel 1). ``x_origin`` in the samples is the world x of that origin,
so the hip's world x is ``x_origin + x_h``.

Ground-contact validity is checked on every sample and every impact, with the contact forces of
Exudyn's constraint multipliers:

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
(:meth:`_Walk.catches_rear_toe`), is followed at once by that ``"rear_toe"`` impact, and the new step starts with
toe 2 held. Off (the default), such a toe is a violation, ``"went below the ground without leaving it"`` or
(4.23).

Sliding rear toe (``WalkSettings.rear_toe_sliding``, with the contact). Where the held toe's reaction leaves the
friction cone, |R2x| > μ R2y, the held phase ends at that sample and the toe slides from there: the sliding
rear-toe model (``ExudynBiped("single", rear_toe=True, toe_slide=True)``) keeps its height on the ground and
applies the Coulomb force c R2y in x, c = μ with the sign of the R2x the ground could not give (so it opposes the
slip), R2y that of the step's start. The slide ends where the toe stops, c ẋ_toe = 0, located inside the step
(``ExudynBiped.simulate``; a ``"rear_toe"`` impact holds it again, taking up the rounding left of its speed; it counts
as a contact of the step), or where R2y ≤ 0 (it lets go). A rear-toe impact whose no-slip impulse would leave the
cone (a toe that comes back while it still slides, let go where its normal reaction chattered to 0) is a sliding
impact instead (:mod:`multibody.impacts`, "Sliding rear toe"; :meth:`_Walk.hold`): its impulse on the cone's
edge, and the step goes on with the toe sliding. The column ``W_friction`` is the friction work since the walk's
start (J, ≤ 0): the robot's mechanical energy changes by the actuators' work, the impacts and it. While it slides
``R2x`` is the friction force. Off, leaving the cone is a violation (4.19), as for any contact.

Rear-heel contact (``WalkSettings.rear_heel_contact``): the mirror of the rear-toe contact. A leaving foot that
tips back, toe up and heel down, before it has left (chapter-5 gait-1 walks with the electric drive, 1–2 ms after an
exchange), or that a flat impact leaves turning down about its heel (:meth:`_Walk.catches_rear_heel`), is held on
its heel: a ``"rear_heel"`` impact (:mod:`multibody.impacts`), then single support with heel 2 held (the rear-heel
model, ``ExudynBiped("single", rear_heel=True)``), foot 2 turning about it, until the heel's normal reaction falls
to 0. Its contacts count with the toe's (:data:`MAX_REAR_TOE_CONTACTS`); with ``rear_toe_sliding`` it slides as the
toe does. Toe 2 may not come down while the heel is held, nor heel 2 while the toe is, except at the sample where the
held end lets go: the foot then rocks onto the other end (:meth:`_Walk.rocks_onto`, levelled onto the ground, the
energy booked as ``E_level``). A point let go and caught again at one instant slides (:meth:`_Walk.take_up`): its
sticking contact would pull, and free it goes straight back down.

Knee latch (``WalkSettings.knee_latch`` = β, with the knee lock). The knee-locked flat-foot gaits lock the landing
knee at its touchdown ((3.43)–(3.45)), where the optimum has it reach β with a fast extension (about 7 rad/s in the
chapter-5 gait-1 optima C1, C2, D). A walk's touchdown comes a few ms early or late (gait 1 lands at zero velocity:
tangentially, so 0.2 mm of height moves it by ms), and a lock that engages where the knee then is holds it 10–30
mrad off β for the whole next step, whose swing foot lands off flat (measured: every one of those optima at
0.4–0.9 m/s, walked with the electric drive, stopped so in its second step). With the latch the lock is a stop at β
that engages when the knee gets there. A touchdown whose landing knee is still more than :data:`LATCH_AT_TOUCHDOWN`
short of β (nearer, it is locked at the touchdown, the knee-locked impact (3.45)) and, after the flat impact (3.35)
without the knee row, turns towards it, leaves the knee free: single support goes on (the torque law's
``set_knee_lock(False)``, then ``continue_phase`` as for a rear-toe contact) until the knee is within
``exudyn_model.LATCH_TOLERANCE`` of β, located inside the step, or for :data:`LATCH_WINDOW` at most. There
the lock engages with its impact (:meth:`_Walk.latch_knee`, the knee row of (3.43)–(3.46) with foot 1 held), and
the locked single support goes on in the same step. A knee that has already reached or passed β at the touchdown
(a late one), or that turns away from it, is locked at the touchdown, as without the latch.

The start. A single-support start state whose foot 2 lies below the ground by at most
:data:`START_LEVEL_TOLERANCE` (the optimiser's accepted landing height) is first levelled onto it
(:meth:`_Walk.level_start`, ``WalkResult.start_level``); a deeper one stops at t = 0.

A violation ends the walk with ``status="violation"``, its time and reason (or, with
``stop_on_violation=False``, is collected and the walk goes on); nothing raises from inside the
simulation except a faulty torque law.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ._checks import as_samples, choice
from .biped import Biped
from .exudyn_model import (
    CONTACT_TOLERANCE,
    MAX_TANGENTIAL_TOUCHDOWN,
    ExudynBiped,
    PhaseRecord,
    SolverSettings,
    TorqueLaw,
)
from .kinematics import GENERAL_COORDINATES, leg_exchange_matrix
from .parameters import HYDROID, JOINT_NAMES, BipedParameters
from .springs import Springs

GAITS: tuple[str, ...] = ("flat", "heel_toe")
#: At most this many rear-toe contacts in one step (WalkSettings.rear_toe_contact), a slide's stop included; more is a
#: violation.
MAX_REAR_TOE_CONTACTS = 20

_E = leg_exchange_matrix("general")
#: A ZMP this close past an edge of its support (m) is on the edge, not outside it (4.18): the rounding of the ZMP's
#: quotient. An optimum whose ZMP sits on the heel edge at a leg exchange ((4.18) active) was walked with its ZMP
#: 1.5e-14 m past the heel there and stopped (chapter 5, gait 1, D at 1.1 m/s); a real excursion is µm and more.
ZMP_EDGE_TOLERANCE = 1e-9
#: In single support the walk accepts the ZMP where the gait optimiser accepts it: its scaled (4.18) row
#: (ZMP + l_p)(L_p − l_p − ZMP) R1y² / (w L_p)² (``studies.gait.single_support_gait.flat_foot_conditions``) down to
#: −``feasibility_tolerance`` = −1e-5 (``studies.gait.optimize.OptimizerSettings``; a test ties the two), as
#: :data:`START_LEVEL_TOLERANCE` does for the landing height. Under the robot's weight that is 1e-5 L_p ≈ 2 µm past
#: an edge. The optima sit on that tolerance where (4.18) is active: chapter 5's gait-2 C1 and C2 at 1.4 m/s were walked
#: by ideal actuators with the ZMP 1.4–1.9 µm past the heel and stopped at the 1 nm edge tolerance that was the only
#: check until COSIM format 34. Double support keeps the 1 nm edge check (the optimiser has no ZMP row there: its
#: ZMP lies between the feet while both normal reactions push).
ZMP_ROW_TOLERANCE = 1e-5
#: A single-support start whose leaving foot (foot 2) lies below the ground by at most this (m) is levelled onto it
#: (:meth:`_Walk.level_start`). The gait optimiser accepts its equality "swing foot on the ground at landing" to
#: ``feasibility_tolerance`` × ``Scales.length`` = 1e-5 × 0.1 m (studies.gait.optimize, studies.gait.tuning; a test
#: ties the two): chapter 5's gait-1 optima at 1.3 m/s start with foot 2 0.6 µm in the ground, which the contact check
#: (``CONTACT_TOLERANCE``, 1e-8 m) stopped at t = 0 as a fall. Deeper is not levelled: the walk stops there, as before.
START_LEVEL_TOLERANCE = 1e-6


def _past_edge(x: float, rear: float, front: float, edges: tuple[str, str]) -> str:
    """Where a ZMP outside its support [rear, front] (4.18) is: its x and how far past which edge, in mm, so that
    a ZMP a few µm past an edge does not read as sitting on it."""
    past, edge = (x - front, edges[1]) if x > front else (rear - x, edges[0])
    return f"x = {x:.4f} m, {1e3 * past:.3g} mm past the {edge}"


#: The longest a landing knee may take to reach its latch after an early touchdown (s), an assumption (an early
#: touchdown is a few ms early); then the lock engages where the knee is (module docstring, "Knee latch").
LATCH_WINDOW = 0.02
#: A landing knee within this of β (rad) is locked at the touchdown, the thesis' knee-locked impact (3.45), an
#: assumption: half the flat-landing tolerance on the swing foot's angle (2 mrad), and the foot angle at the next
#: landing moves by a fifth of the knee's error (measured: 2.9 mrad for 16.7 mrad).
LATCH_AT_TOUCHDOWN = 1e-3


@dataclass(frozen=True)
class WalkSettings:
    """Options of :func:`simulate_walk`.

    Attributes:
        gait: ``"flat"`` (gaits 1, 2) or ``"heel_toe"`` (gait 3).
        n_steps: stop after this many touchdowns of the swing foot (leg exchanges).
        t_end: stop at this time (s), status ``"ok"``.
        max_phase_duration: a phase without event after this long (s) ends the walk with ``"no_event"``.
        knee_lock: lock the stance knee during every single-support phase, with the knee-locked impact maps.
        impact_map: ``"exudyn"`` or ``"analytic"``: whose impact map moves the state on (the other is the cross-check).
        sampling: ``"continuous"`` or ``"step"`` torque sampling (see :meth:`ExudynBiped.simulate`).
        solver: Exudyn solver settings (step h, method): ``method="rk44"`` applies to single support; double
            support always uses the implicit trapezoidal rule with the same step.
        flat_landing_tolerance: gait "flat": largest |q_p2| (rad) at touchdown for a flat landing; the new
            stance foot is then taken as flat (its angle set to 0).
        check_contacts: check the ground-contact conditions listed in the module docstring.
        stop_on_violation: end the walk at the first violation (else collect them all).
        tangential_touchdown: 0, or a height h (m): a swing foot that comes down to within h of the ground and
            turns up again touches down there (:meth:`ExudynBiped.simulate`), for the zero-velocity landings of
            gait 1 (model.md §5) and of gait 3's heel (model.md §4), which meet the ground tangentially and,
            with any tracking error, can skim just above it; a flat landing is then levelled onto the ground,
            a heel strike put on it (:meth:`_Walk.level_heel_strike`).
        impulse_tolerance: an impact whose normal impulse lies within ± this (N·s) is a touchdown without
            impact (the zero-velocity landing): the sign of its normal impulse and its friction cone and centre
            of pressure are not checked, (4.21)–(4.22) being conditions on an impulse that is not there. The
            old stance foot's lift-off velocity (4.23) is checked to within the velocity such an impulse gives
            the robot (impulse_tolerance / total mass), after any impact; whether the foot then leaves is the
            next phase's ground check.
        rear_toe_contact: a leaving foot whose toe comes back onto the ground before it has left, or that a flat
            impact leaves turning down about its toe, is held there (module docstring, "Rear-toe contact"); False:
            that is a violation.
        rear_toe_sliding: with ``rear_toe_contact``: where the held toe's reaction leaves the friction cone it
            slides, with Coulomb friction μ R2y against the slip, until it stops (held again) or lets go (module
            docstring, "Sliding rear toe"); False: leaving the cone is a violation (4.19).
        rear_heel_contact: the mirror of ``rear_toe_contact`` for a leaving foot that comes back onto its heel (it
            tips toe up), or that a flat impact leaves turning down about its heel: heel 2 is held (module
            docstring, "Rear-heel contact"); with ``rear_toe_sliding`` it slides as the toe does. False: that heel is
            a violation.
        knee_latch: with ``knee_lock`` (gait ``"flat"``): the knee's latch angle β (rad), the angle the stance knee
            is locked at (module docstring, "Knee latch"); None: the lock engages at the touchdown, where the knee is.
    """

    gait: str = "flat"
    n_steps: int = 2
    t_end: float = math.inf
    max_phase_duration: float = 2.0
    knee_lock: bool = False
    impact_map: str = "exudyn"
    sampling: str = "continuous"
    solver: SolverSettings = field(default_factory=SolverSettings)
    flat_landing_tolerance: float = 1e-3
    check_contacts: bool = True
    stop_on_violation: bool = True
    tangential_touchdown: float = 0.0
    impulse_tolerance: float = 0.0
    rear_toe_contact: bool = False
    rear_toe_sliding: bool = False
    rear_heel_contact: bool = False
    knee_latch: float | None = None

    def __post_init__(self) -> None:
        choice("WalkSettings.gait", self.gait, GAITS)
        choice("WalkSettings.impact_map", self.impact_map, ("exudyn", "analytic"))
        choice("WalkSettings.sampling", self.sampling, ("continuous", "step"))
        if not (isinstance(self.n_steps, int) and self.n_steps >= 0):
            raise ValueError(f"WalkSettings.n_steps must be a non-negative integer, got {self.n_steps!r}")
        if not self.t_end > 0:
            raise ValueError(f"WalkSettings.t_end must be positive, got {self.t_end!r}")
        if not (math.isfinite(self.max_phase_duration) and self.max_phase_duration > 0):
            raise ValueError(f"WalkSettings.max_phase_duration must be positive, got {self.max_phase_duration!r}")
        if not self.flat_landing_tolerance >= 0:
            raise ValueError(f"WalkSettings.flat_landing_tolerance must be ≥ 0, got {self.flat_landing_tolerance!r}")
        if not (0.0 <= self.tangential_touchdown < MAX_TANGENTIAL_TOUCHDOWN):
            raise ValueError(
                f"WalkSettings.tangential_touchdown must be in [0, {MAX_TANGENTIAL_TOUCHDOWN:g}) m, "
                f"got {self.tangential_touchdown!r}"
            )
        if not (math.isfinite(self.impulse_tolerance) and self.impulse_tolerance >= 0):
            raise ValueError(f"WalkSettings.impulse_tolerance must be ≥ 0 N·s, got {self.impulse_tolerance!r}")
        if not isinstance(self.solver, SolverSettings):
            raise ValueError(f"WalkSettings.solver must be a SolverSettings, got {type(self.solver).__name__}")
        if self.solver.method == "rk44" and self.knee_lock:
            raise ValueError("WalkSettings.knee_lock needs solver method 'trapezoidal' (the lock is a constraint)")
        if self.rear_toe_sliding and not self.rear_toe_contact:
            raise ValueError("WalkSettings.rear_toe_sliding needs rear_toe_contact (a toe must be held to slide)")
        if self.solver.method == "rk44" and self.rear_toe_contact:
            raise ValueError("WalkSettings.rear_toe_contact needs solver method 'trapezoidal' (a constraint)")
        if self.solver.method == "rk44" and self.rear_heel_contact:
            raise ValueError("WalkSettings.rear_heel_contact needs solver method 'trapezoidal' (a constraint)")
        if self.knee_latch is not None:
            if not (self.knee_lock and self.gait == "flat"):
                raise ValueError(
                    "WalkSettings.knee_latch needs knee_lock and gait 'flat' (a knee-locked flat-foot gait)"
                )
            if not (isinstance(self.knee_latch, (int, float)) and math.isfinite(self.knee_latch)):
                raise ValueError(f"WalkSettings.knee_latch must be a finite angle in rad, got {self.knee_latch!r}")


@dataclass(frozen=True)
class Violation:
    """A ground-contact condition that failed: when, in which phase, and why."""

    t: float
    phase: int
    reason: str


@dataclass
class WalkResult:
    """Outcome of :func:`simulate_walk`.

    Attributes:
        samples: one row per integration step of every phase (see :data:`SAMPLE_COLUMNS`).
        events: one row per impact (:data:`EVENT_COLUMNS`): time, kind, the point that struck, the pre- and
            post-impact general state (arrays ``(9,)`` in the pre-impact frame and leg labels; the heel impact
            of gait 3 after the relabelling), impulses by label, kinetic energies (J), the largest difference
            between the Exudyn and the analytic impact map (rad/s, m/s), and the frame's world x.
        status: ``"ok"``, ``"violation"``, ``"no_event"`` or ``"solver_failure"``.
        reason: why the walk ended.
        t_status: time of the status (s).
        steps: touchdowns completed.
        violations: every violation found (the first one only when stopping on violation).
        start_level: how far (m) the start state's foot 2 was raised onto the ground (:data:`START_LEVEL_TOLERANCE`),
            0 where it was not below it.
    """

    samples: pd.DataFrame
    events: pd.DataFrame
    status: str
    reason: str
    t_status: float
    steps: int
    violations: list[Violation]
    start_level: float = 0.0


#: Columns of :attr:`WalkResult.samples`.
SAMPLE_COLUMNS: tuple[str, ...] = (
    "t",
    "phase",
    "step",
    "support",
    "stance_leg",
    "x_origin",
    *GENERAL_COORDINATES,
    *(f"d{c}" for c in GENERAL_COORDINATES),
    *(f"Gamma{i + 1}" for i in range(len(JOINT_NAMES))),
    "R1x",
    "R1y",
    "M1",
    "R2x",
    "R2y",
    "zmp",
    "knee_lock_torque",
    "W_friction",
)


#: Columns of :attr:`WalkResult.events`.
EVENT_COLUMNS: tuple[str, ...] = (
    "t",
    "phase",
    "step",
    "kind",
    "point",
    "q_minus",
    "dq_minus",
    "dq_plus",
    "impulse",
    "ke_minus",
    "ke_plus",
    "impact_map_difference",
    "x_origin",
    "E_level",
)


class _Walk:
    """State of one :func:`simulate_walk` call."""

    def __init__(
        self,
        settings: WalkSettings,
        params: BipedParameters,
        springs: Springs | None,
        torque: TorqueLaw | None,
    ) -> None:
        self.s, self.p, self.torque, self.springs = settings, params, torque, springs
        self.models = {
            "single": ExudynBiped("single", params, springs, settings.solver),
            "floating": ExudynBiped("floating", params, springs, settings.solver),
        }
        if settings.rear_toe_contact:  # single support with toe 2 held (module docstring, "Rear-toe contact")
            self.models["rear_toe"] = ExudynBiped("single", params, springs, settings.solver, rear_toe=True)
        if settings.rear_toe_sliding:  # and with toe 2 sliding on the ground
            self.models["rear_toe_slide"] = ExudynBiped(
                "single", params, springs, settings.solver, rear_toe=True, toe_slide=True
            )
        if settings.rear_heel_contact:  # single support with heel 2 held (module docstring, "Rear-heel contact")
            self.models["rear_heel"] = ExudynBiped("single", params, springs, settings.solver, rear_heel=True)
            if settings.rear_toe_sliding:  # and with heel 2 sliding on the ground
                self.models["rear_heel_slide"] = ExudynBiped(
                    "single", params, springs, settings.solver, rear_heel=True, toe_slide=True
                )
        if settings.gait == "heel_toe":  # the closed loop needs the implicit solver whatever single support uses
            implicit = dataclasses.replace(settings.solver, method="trapezoidal")
            self.models["double"] = ExudynBiped("double", params, springs, implicit)
        self.biped = Biped(params)
        self.rows: list[pd.DataFrame] = []
        self.events: list[dict] = []
        self.violations: list[Violation] = []
        self.phase = 0
        self.steps = 0
        self.x_origin = 0.0
        self.stance_leg = "A"
        #: a knee-locked landing came before its knee reached β: the knee is free until its latch (module docstring,
        #: "Knee latch"), (β, side, deadline) for ExudynBiped.simulate; None otherwise (see :attr:`latching`)
        self.latch: tuple[float, float, float] | None = None
        #: the phase holds the rear toe (WalkSettings.rear_toe_contact); contacts taken up in this step
        self.toe_held = False
        self.rear_toe_contacts = 0
        #: the phase holds the rear heel (WalkSettings.rear_heel_contact); its contacts count with the toe's
        self.heel_held = False
        #: (t, point, R2x) of the last sticking rear contact let go, for a take-up at that instant (take_up)
        self.released: tuple[float, str, float] | None = None
        #: the held toe slides (WalkSettings.rear_toe_sliding): its signed friction coefficient c = ±μ, 0 when it
        #: sticks; and the normal reaction the slide starts with (N)
        self.toe_slide = 0.0
        self.toe_normal = 0.0
        #: the friction work of the sliding toe since the walk's start (J, ≤ 0)
        self.w_friction = 0.0

    # -------------------------------------------------------------- checks
    @property
    def latching(self) -> bool:
        """A landing knee is on its way to its latch: free, its lock not yet engaged."""
        return self.latch is not None

    def violate(self, t: float, reason: str) -> None:
        self.violations.append(Violation(float(t), self.phase, reason))

    def check_samples(self, support: str, rec: PhaseRecord, forces: dict[str, np.ndarray], toe_x: float) -> int:
        """Index of the first sample that violates a contact condition, or −1. Each reason names the condition
        and the value that broke it at that sample (the reaction, the friction ratio |Rx|/Ry, the ZMP's x)."""
        if not self.s.check_contacts or rec.t.size == 0:
            return -1
        mu, p, zmp = self.p.mu, self.p, forces["zmp"]
        #: (violated at each sample, the reason at a sample k)
        bad: list[tuple[np.ndarray, Callable[[int], str]]] = []

        def lift_off(name: str, where: str, r: np.ndarray) -> None:
            bad.append(
                (r[:, 1] <= 0.0, lambda k: f"{where} normal reaction {name}y = {r[k, 1]:.4g} N ≤ 0 (take-off, (4.17))")
            )

        def cone(name: str, where: str, r: np.ndarray) -> np.ndarray:
            """(4.19) for reaction r; returns its mask, which the caller may still clear samples of."""
            outside = np.abs(r[:, 0]) > mu * r[:, 1]

            def reason(k: int) -> str:
                ratio = abs(r[k, 0]) / r[k, 1] if r[k, 1] > 0.0 else np.inf
                return f"{where} reaction outside the friction cone μ = {mu}, |{name}x|/{name}y = {ratio:.4g} (4.19)"

            bad.append((outside, reason))
            return outside

        def zmp_within(rear: float, front: float, support_text: str, edges: tuple[str, str], scaled: bool) -> None:
            """(4.18): the ZMP in [rear, front], to ZMP_EDGE_TOLERANCE; with ``scaled``, to the optimiser's
            tolerance on its scaled row (ZMP_ROW_TOLERANCE)."""
            outside = (zmp < rear - ZMP_EDGE_TOLERANCE) | (zmp > front + ZMP_EDGE_TOLERANCE)
            if scaled:
                row = (zmp - rear) * (front - zmp) * (r1[:, 1] / (p.weight * (front - rear))) ** 2
                outside &= row < -ZMP_ROW_TOLERANCE
            bad.append(
                (outside, lambda k: f"ZMP outside {support_text}: {_past_edge(zmp[k], rear, front, edges)} (4.18)")
            )

        r1 = forces["R1"]
        where = "stance-foot" if support == "single" else "front-heel"
        lift_off("R1", where, r1)
        cone("R1", where, r1)
        if support == "single" and (self.toe_held or self.heel_held):
            outside = cone("R2", f"rear-{'toe' if self.toe_held else 'heel'} contact:", forces["R2"])
            if rec.contact_event in ("release", "slide"):
                outside[-1] = False  # R2y ≤ 0 there: it lets go; or it starts to slide from there
            if self.toe_slide:
                outside[:] = False  # sliding: the friction force is on the cone, μ R2y of the step's start
        if support == "single":
            zmp_within(
                -p.l_p,
                p.toe_length,
                f"the stance foot [−l_p, L_p − l_p] = [{-p.l_p:.4f}, {p.toe_length:.4f}] m",
                ("heel", "toe"),
                scaled=True,
            )
        else:
            r2 = forces["R2"]
            lift_off("R2", "rear-toe", r2)
            cone("R2", "rear-toe", r2)
            zmp_within(
                toe_x, 0.0, f"the support [toe 2, heel 1] = [{toe_x:.4f}, 0] m", ("toe 2", "heel 1"), scaled=False
            )
        first = -1
        for mask, reason in bad:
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
        foot that the ground catches right after (a rear-toe or rear-heel contact, :meth:`catch_rear`), left out of
        (4.23). ``grounded_only``: (4.23) only for the leaving foot's points still on the ground (to
        ``CONTACT_TOLERANCE``): the knee latch's impact comes a few ms after the touchdown, when the leaving foot may
        already be in the air (:meth:`latch_knee`)."""
        if not self.s.check_contacts:
            return True
        mu, found = self.p.mu, []
        for fx_label, fy_label in (
            ("I2x", "I2y"),
            ("I1x", "I1y"),
            ("I1x_heel", "I1y_heel"),
            ("I2x_toe", "I2y_toe"),
            ("I2x_heel", "I2y_heel"),
        ):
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
        leaving = {"flat": 1, "flat_knee_locked": 1, "toe": 2, "toe_knee_locked": 2, "knee_latch": 2}.get(kind)
        if leaving is not None:
            points = tuple(p for p in (f"heel{leaving}", f"toe{leaving}") if p != caught)
            if grounded_only:
                height = self.models["floating"].point_positions(qg, points)
                points = tuple(p for p in points if height[p][1] <= CONTACT_TOLERANCE)
            vel = self.models["floating"].point_velocities(qg, dq_plus, points) if points else {}
            v_min = min((vel[p][1] for p in points), default=0.0)
            # The old stance foot's lift-off velocity is checked to within the velocity an impulse of impulse_tolerance
            # gives the robot, impulse_tolerance / total mass (1.1 mm/s at 0.05 N·s). After a touchdown without
            # impact it leaves from rest, (4.9), and the next phase's acceleration makes the lift-off. After an
            # impact whose optimum leaves (4.23) active (the rear foot leaving at 0 m/s), a walk's tracking errors
            # give a few µm/s of either sign; a downward one of that size would, in the rigid model, take a
            # rear-foot impulse of the same tolerance. Whether the foot then really leaves is the next phase's
            # ground check: a point that goes below the ground before it has left it ends the walk.
            v_tol = self.lift_off_tolerance()
            if v_min < -v_tol:
                found.append(
                    f"{kind} impact: foot {leaving} does not leave the ground upward (4.23): "
                    f"its heel or toe moves at {v_min:.3g} m/s"
                )
        for reason in found:
            self.violate(t, reason)
        return not found

    # -------------------------------------------------------------- phases
    def model(self, support: str) -> ExudynBiped:
        """The model of a phase: the support's, or the rear-toe model while toe 2 is held (sliding or not), or the
        rear-heel model while heel 2 is."""
        if support == "single" and self.toe_held:
            return self.models["rear_toe_slide" if self.toe_slide else "rear_toe"]
        if support == "single" and self.heel_held:
            return self.models["rear_heel_slide" if self.toe_slide else "rear_heel"]
        return self.models[support]

    def record(self, support: str, rec: PhaseRecord) -> tuple[dict, float]:
        """Append the phase's samples to the table; returns the contact forces and the rear-toe ground x."""
        model = self.model(support)
        n = rec.t.size
        forces = model.reactions(rec.lam[:n]) if n else {}
        qg, dqg = model.general_state(rec.q[:n], rec.dq[:n]) if n else (np.zeros((0, 9)), np.zeros((0, 9)))
        toe_x = model.toe_ground_x() if support == "double" else 0.0
        if support == "single":
            r1, m1 = forces["R1"], forces["M1"]
            with np.errstate(divide="ignore", invalid="ignore"):
                zmp = (m1 - self.p.h_p * r1[:, 0]) / r1[:, 1]  # the stance foot's own (4.18)
            r2 = forces["R2"] if (self.toe_held or self.heel_held) else np.full((n, 2), np.nan)
            if self.toe_slide and n:
                r2 = np.column_stack([rec.toe_force[:n], r2[:, 1]])  # the friction force is the ground's x force
        else:
            r1, r2, m1 = forces["R1"], forces["R2"], np.full(n, np.nan)
            with np.errstate(divide="ignore", invalid="ignore"):
                zmp = toe_x * r2[:, 1] / (r1[:, 1] + r2[:, 1])
        knee = forces["knee"] if self.s.knee_lock and support == "single" else np.full(n, np.nan)
        data = {
            "t": rec.t[:n],
            "phase": np.full(n, self.phase),
            "step": np.full(n, self.steps),
            "support": [support] * n,
            "stance_leg": [self.stance_leg] * n,
            "x_origin": np.full(n, self.x_origin),
        }
        for j, c in enumerate(GENERAL_COORDINATES):
            data[c] = qg[:, j]
        for j, c in enumerate(GENERAL_COORDINATES):
            data[f"d{c}"] = dqg[:, j]
        for i in range(6):
            data[f"Gamma{i + 1}"] = rec.torque[:n, i]
        data.update(R1x=r1[:, 0], R1y=r1[:, 1], M1=m1, R2x=r2[:, 0], R2y=r2[:, 1], zmp=zmp, knee_lock_torque=knee)
        data["W_friction"] = self.friction_work(model, rec, n)
        self.rows.append(pd.DataFrame(data, columns=list(SAMPLE_COLUMNS)))
        return {"R1": r1, "R2": r2, "zmp": zmp}, toe_x

    def friction_work(self, model: ExudynBiped, rec: PhaseRecord, n: int) -> np.ndarray:
        """The sliding toe's friction work since the walk's start at each of the phase's n samples (J).

        The force F_k is held from sample k on; the trapezoidal rule takes the accelerations at both ends of a
        step, the start's with the previous step's force, so step k's force acts as ½ (F_k−1 + F_k) (F_−1 = F_0:
        the solver starts with F_0 in place), over the toe's displacement Δx_k."""
        work = np.full(n, self.w_friction)
        if self.toe_slide and n > 1:
            point = str(model.held_point)
            x = model.point_positions(rec.q[:n], (point,))[point][:, 0]
            force = rec.toe_force[:n]
            mean = 0.5 * (np.concatenate([force[:1], force[:-2]]) + force[:-1])
            work[1:] += np.cumsum(mean * np.diff(x))
            self.w_friction = float(work[-1])
        return work

    def run_phase(
        self, support: str, q: np.ndarray, dq: np.ndarray, t: float, continuing: bool = False
    ) -> tuple[PhaseRecord, str | None]:
        """Integrate, record and check one phase; returns the record and a terminal status (or None).

        ``continuing``: the phase goes on with the previous one's step (a rear-toe contact taken up or let go): the
        torque law's ``continue_phase`` is called instead of its ``start_phase``."""
        model = self.model(support)
        knee = self.s.knee_lock and support == "single" and not self.latching
        if hasattr(self.torque, "set_knee_lock"):  # a landing knee on its way to its latch is free (knee latch)
            self.torque.set_knee_lock(not self.latching)
        if continuing:
            if hasattr(self.torque, "continue_phase"):
                self.torque.continue_phase(self.phase, t)
        elif hasattr(self.torque, "start_phase"):
            self.torque.start_phase(self.phase, support, t)
        contacts: tuple[str, ...] = ()
        if support == "single" and self.toe_held:
            events, watch = (), ("heel2",)
        elif support == "single" and self.heel_held:
            events, watch = (), ("toe2",)
        elif support == "single":
            events, watch = ("heel2", "toe2"), ()
            contacts = (("toe2",) if self.s.rear_toe_contact else ()) + (("heel2",) if self.s.rear_heel_contact else ())
        else:
            events, watch = ("toe1",), ("heel2",)
        duration = min(self.s.max_phase_duration, self.s.t_end - t)
        tangential = self.s.tangential_touchdown if support == "single" else 0.0
        cone = friction = None
        if support == "single" and (self.toe_held or self.heel_held) and self.s.rear_toe_sliding:
            if self.toe_slide:
                friction = (self.toe_slide, self.toe_normal)
            else:
                cone = self.p.mu
        rec = model.simulate(
            q,
            dq,
            duration,
            self.torque,
            self.s.sampling,
            t0=t,
            events=events,
            watch=watch,
            knee_lock=knee,
            ground_check=self.s.check_contacts,
            tangential_touchdown=tangential,
            contacts=contacts,
            toe_cone=cone,
            toe_friction=friction,
            latch=self.latch if (self.latching and support == "single") else None,
        )
        forces, toe_x = self.record(support, rec)
        first = self.check_samples(support, rec, forces, toe_x)
        if first >= 0 and self.s.stop_on_violation:
            self.rows[-1] = self.rows[-1].iloc[: first + 1]
            return rec, "violation"
        if rec.status != "ok":
            if rec.status == "violation":
                self.violate(rec.t[-1] if rec.t.size else t, rec.reason)
            return rec, rec.status
        if rec.event is None:
            if rec.t[-1] >= self.s.t_end - 1e-12:
                return rec, "ok"
            return rec, "no_event"
        return rec, None

    # -------------------------------------------------------------- impacts
    def impact(
        self, kind: str, qg: np.ndarray, dqg: np.ndarray, friction: float | None = None
    ) -> tuple[np.ndarray, np.ndarray, tuple, float]:
        exudyn_plus, exudyn_impulse, labels = self.models["floating"].impact(kind, qg, dqg, friction)
        analytic = self.biped.impact(kind, qg, dqg, friction)
        difference = float(np.max(np.abs(exudyn_plus - analytic.dq_plus)))
        if self.s.impact_map == "exudyn":
            return exudyn_plus, exudyn_impulse, labels, difference
        return analytic.dq_plus, analytic.impulse, analytic.labels, difference

    def log_event(
        self,
        t: float,
        kind: str,
        point: str,
        qg: np.ndarray,
        dqg: np.ndarray,
        dq_plus: np.ndarray,
        impulse: np.ndarray,
        labels: tuple,
        difference: float,
        level: float = 0.0,
    ) -> None:
        """Record an impact; ``level``: the change of mechanical energy (J) by putting the touchdown state on the
        ground before it (:meth:`level_flat_landing`, :meth:`level_heel_strike`), 0 for the other impacts."""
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
                "dq_plus": dq_plus.copy(),
                "impulse": dict(zip(labels, impulse.tolist(), strict=True)),
                "ke_minus": float(ke(qg, dqg)),
                "ke_plus": float(ke(qg, dq_plus)),
                "impact_map_difference": difference,
                "x_origin": self.x_origin,
                "E_level": level,
            }
        )

    def level_energy(self, q_level: np.ndarray, q_raw: np.ndarray, dqg: np.ndarray) -> float:
        """The mechanical energy (3.3), (3.5), (3.23) that levelling a touchdown state adds (J, general coordinates,
        the same rates): not an impact, not work. Up to 0.1 mm of height (the tangential touchdown), measured up to
        0.03 J at the knee-locked gait-1 landings; the robot balance books it (``E_level``)."""
        energy = self.biped.energy(
            np.stack([q_level, q_raw]), np.stack([dqg, dqg]), support="general", springs=self.springs
        )
        return float(energy[0] - energy[1])

    def level_flat_landing(self, q_ss: np.ndarray) -> np.ndarray:
        """The single-support state ``(q_p2, q1..q5)`` at a flat touchdown, levelled onto the ground.

        The event fires when heel 2 or toe 2 reaches y = 0 (located to the event tolerance), with foot 2
        inclined by q_p2 (at most ``flat_landing_tolerance``). The
        flat impact (3.32)–(3.35) and the next single support, rooted at foot 2 flat, assume foot 2 flat
        on the ground. Dropping q_p2 alone would shift the whole chain, and with it foot 1, which is
        flat on the ground, by the height error of ankle 2 (0.3–1.4 µm were measured), and foot 1 would
        start its swing below the ground. Here q_p2 is set to 0 and the link angles q1..q5 get the
        least-norm correction (Newton steps on the one scalar constraint) that puts ankle 2 at the
        height of a flat foot on the ground, y = h_p, foot 1 staying where it is: both feet are then flat
        on the ground, and after the leg exchange foot 1 starts at y = 0 to rounding. The correction is of
        the order of the touchdown tolerance (|q_p2| ≤ 2e-3 rad, sub-µm positions).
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

        The optimised periodic gait starts with the old stance foot on the ground to the optimiser's tolerance; the
        walk's contact check is a hundred times tighter. As at a flat landing (:meth:`level_flat_landing`), the link
        angles get the least-norm correction that raises foot 2's lowest point (heel 2 or toe 2) to y = 0, its angle
        q_p2 and foot 1 staying where they are."""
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

    def rear_toe(self, rec: PhaseRecord) -> tuple[str, np.ndarray, np.ndarray] | str:
        """A rear-foot contact (toe or heel) taken up (its impact), let go, starting or ending a slide: the single
        support goes on, held or free."""
        t = float(rec.t[-1])
        if rec.contact_event == "release":
            held = "toe2" if self.toe_held else "heel2"
            if not self.toe_slide:  # what the sticking contact asked of the ground as it let go (see take_up)
                r2 = self.model("single").reactions(rec.lam[-1:])["R2"][0]
                self.released = (t, held, float(r2[0]))
            self.toe_held, self.heel_held, self.toe_slide = False, False, 0.0
            rocked = self.rocks_onto(held, rec)
            if rocked is not None:
                return self.take_up(rec, *rocked)
            return ("single", rec.q[-1], rec.dq[-1])
        if rec.contact_event == "slide":  # the held point's reaction left the cone: it slides against R2x's pull
            r2 = self.model("single").reactions(rec.lam[-1:])["R2"][0]
            self.toe_slide, self.toe_normal = math.copysign(self.p.mu, float(r2[0])), float(r2[1])
            # The held point's speed at a sample is zero only to the index-3 solver's rounding (measured 1.5e-6 m/s):
            # its no-slip impact map takes it up before the slide starts from rest, as the sliding model needs.
            qg, dqg = self.models["single"].general_state(rec.q[-1], rec.dq[-1])
            dq_plus = self.point_impact(t, str(rec.event), qg, dqg)[0]
            return ("single", qg[1:7], dq_plus[1:7])
        if rec.contact_event == "stick":  # the sliding point stopped: held again (the impact takes its last speed)
            self.toe_slide = 0.0
        return self.take_up(rec, str(rec.event))

    def rear_kind(self, point: str) -> str:
        """The impact kind that holds ``point`` of foot 2 (``"toe2"``, ``"heel2"``) beside foot 1: knee-locked under
        the lock."""
        kind = {"toe2": "rear_toe", "heel2": "rear_heel"}[point]
        return f"{kind}_knee_locked" if self.s.knee_lock and not self.latching else kind

    def point_impact(
        self, t: float, point: str, qg: np.ndarray, dqg: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, tuple, str]:
        """The no-slip impact holding ``point`` at the general state (qg, q̇g), logged: (q̇g⁺, impulse, labels, kind)."""
        kind = self.rear_kind(point)
        dq_plus, impulse, labels, diff = self.impact(kind, qg, dqg)
        self.log_event(t, kind, point, qg, dqg, dq_plus, impulse, labels, diff)
        return dq_plus, impulse, labels, kind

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

    def take_up(
        self, rec: PhaseRecord, point: str, q_ss: np.ndarray | None = None, level: float = 0.0
    ) -> tuple[str, np.ndarray, np.ndarray] | str:
        """Hold foot 2 by ``point`` (``"toe2"``, ``"heel2"``) at the phase's last sample (or at ``q_ss``, the state
        levelled by :meth:`rocks_onto`, which adds ``level`` J), in the mode the rigid, Coulomb-frictional ground's
        complementarity conditions leave:

        * A point let go at this very instant (:attr:`released`; the free foot went straight back down, so it does
          not leave), whose sticking contact pulled, slides (with ``rear_toe_sliding``): the ground can neither
          hold it in place nor let it go, so it holds its height and gives the friction μ R2y against the pull.
          Without this rule the walk took it up and let it go again at one instant, found in chapter-5 gait-1
          walks with the electric drive at the first exchange (the old stance heel, its no-slip reaction (−118, −73) N,
          on the ground with 6.5 N in y alone).
        * Otherwise the point itself (:meth:`hold`), sliding through the impact where its no-slip impulse leaves the
          cone.

        A point found above the ground there (:data:`CONTACT_TOLERANCE`) is not taken up: the single support goes on
        free."""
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
            # The located contact is above the ground: the event search's restarted step, its initial accelerations
            # recomputed after the held torque jumped, did not reach the crossing the continued step did
            # (ExudynBiped.simulate takes the step's end then). Nothing touches: the single support goes on free.
            # Found in chapter 5's gait-1 B1-knee at 1.1 m/s: the heel 1.6 µm below the ground at the sample, 3.7 µm
            # above it and rising after the restarted step, where holding it took a pulling impulse (4.21).
            return ("single", rec.q[-1], rec.dq[-1])
        released, self.released = self.released, None
        if self.s.rear_toe_sliding and released is not None and released[1] == point and abs(released[0] - t) <= 1e-12:
            return self.hold(t, point, qg, dqg, slide=math.copysign(self.p.mu, released[2]), level=level)
        return self.hold(t, point, qg, dqg, level=level)

    def hold(
        self, t: float, point: str, qg: np.ndarray, dqg: np.ndarray, slide: float | None = None, level: float = 0.0
    ) -> tuple[str, np.ndarray, np.ndarray] | str:
        """Take up the rear-toe (rear-heel) contact: its impact, checked ((4.21)–(4.22)), then single support with
        ``point`` held; ``slide`` = c: it starts sliding from rest after its no-slip impact (:meth:`take_up`).

        With ``rear_toe_sliding``, a point whose no-slip impulse would leave the friction cone slides through the
        impact instead (:mod:`multibody.impacts`, "Sliding rear toe": the impulse on the cone's edge, c = ±μ with
        the no-slip impulse's sign) and the step goes on with it sliding (``toe_slide = c``; the first step's
        friction from R2y = 0, the next ones' from the reaction at each step's start). Measured: a toe let go
        while sliding at 0.15 m/s (its normal reaction 0.5 N, down to 0 at one sample) comes back at once, where
        the no-slip impulse was 0.15 N·s against 0.06 N·s normal, outside the cone, and stopped 7 chapter-5 gait-1
        walks; sliding, the impact takes 2e-6 J and the toe slides on at 0.1477 m/s."""
        kind = self.rear_kind(point)
        dq_plus, impulse, labels, diff = self.impact(kind, qg, dqg)
        c = self.sliding_coefficient(impulse, labels, point) if slide is None else None
        if c is not None:
            dq_plus, impulse, labels, diff = self.impact(kind, qg, dqg, friction=c)
            slip = float(self.models["floating"].point_velocities(qg, dq_plus, (point,))[point][0])
            if c * slip >= 0.0:  # the friction would have stopped it within the impact, yet sticking needs more
                self.log_event(t, kind, point, qg, dqg, dq_plus, impulse, labels, diff, level)
                self.violate(
                    t, f"{kind} impact: the {point[:-1]} neither sticks (outside the cone) nor slides ({slip:.3g} m/s)"
                )
                return "violation"
        self.log_event(t, kind, point, qg, dqg, dq_plus, impulse, labels, diff, level)
        if not self.check_impact(t, kind, impulse, labels, qg, dq_plus) and self.s.stop_on_violation:
            return "violation"
        self.toe_held, self.heel_held = point == "toe2", point == "heel2"
        c = slide if slide is not None else c
        self.toe_slide, self.toe_normal = (c, 0.0) if c is not None else (0.0, 0.0)
        return ("single", qg[1:7], dq_plus[1:7])

    def sliding_coefficient(self, impulse: np.ndarray, labels: tuple, point: str = "toe2") -> float | None:
        """c = ±μ (the no-slip tangential impulse's sign) where a rear-toe (rear-heel) impact's no-slip impulse leaves
        the friction cone, as :meth:`check_impact` would find it (normal impulse above ``impulse_tolerance``), and
        the point may slide (``rear_toe_sliding``); None where it sticks."""
        if not self.s.rear_toe_sliding:
            return None
        name = point[:-1]
        ix, iy = float(impulse[labels.index(f"I2x_{name}")]), float(impulse[labels.index(f"I2y_{name}")])
        if abs(iy) <= self.s.impulse_tolerance or iy <= 0.0 or abs(ix) <= self.p.mu * iy:
            return None  # a contact without impact ((4.21) checks none), a pull ((4.21) rejects it), or it sticks
        return math.copysign(self.p.mu, ix)

    def catches_rear_toe(self, qg: np.ndarray, dq_plus: np.ndarray) -> bool:
        """Whether the ground catches the old stance foot's toe right after a flat touchdown
        (``WalkSettings.rear_toe_contact``): the impact leaves that toe moving down (below −
        :meth:`lift_off_tolerance`, which (4.23) would reject) while its heel rises, the foot turning about the
        toe. Measured on chapter-5 gait-1 optima at 1.2–1.4 m/s with the electric drive: toe 1.2–5 mm/s down,
        heel 10–30 mm/s up."""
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

    def catch_rear(
        self, t: float, point: str, qg: np.ndarray, dqg: np.ndarray
    ) -> tuple[str, np.ndarray, np.ndarray] | str:
        """The rear-toe (rear-heel) impact right after a flat touchdown whose old stance toe (heel) moves down
        (:meth:`caught_point`), in the new labels (``point``, toe 2 or heel 2, the old stance foot's): the new step
        starts with it held, as after a point that comes back onto the ground (:meth:`rear_toe`). Two impacts in
        sequence at one instant: the flat one, then this one, each checked ((4.21)–(4.23)) and each never creating
        kinetic energy."""
        self.rear_toe_contacts = 1
        return self.hold(t, point, qg, dqg)

    def latch_knee(self, rec: PhaseRecord) -> tuple[str, np.ndarray, np.ndarray] | str:
        """The stance knee reached its latch (module docstring, "Knee latch"): the lock engages with its impact, the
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
        dq_plus, impulse, labels, diff = self.impact(kind, qg, dqg, self.toe_slide if held and self.toe_slide else None)
        self.log_event(t, label, "knee", qg, dqg, dq_plus, impulse, labels, diff)
        caught = None if held is not None else self.caught_rear_point(qg, dq_plus)
        if not self.check_impact(t, label, impulse, labels, qg, dq_plus, caught, True) and self.s.stop_on_violation:
            return "violation"
        if caught is not None:
            level = 0.0
            if float(self.models["floating"].point_positions(qg, (caught,))[caught][1]) < 0.0:
                q_level = self._put_at_height(np.array(qg[1:7], dtype=float), caught, 0.0, keep_foot_angle=False)
                q_raw = qg
                qg, _ = self.models["single"].general_state(q_level, dq_plus[1:7])
                level = self.level_energy(qg, q_raw, dq_plus)
            self.rear_toe_contacts = 1
            return self.hold(t, caught, qg, dq_plus, level=level)
        return ("single", qg[1:7], dq_plus[1:7])

    def caught_rear_point(self, qg: np.ndarray, dq_plus: np.ndarray) -> str | None:
        """The point of the leaving foot 2 that the ground catches right after the latch's impact: on the ground
        (to :data:`CONTACT_TOLERANCE`, or below it) and moving down faster than (4.23) accepts
        (:meth:`lift_off_tolerance`), with the rear-toe (rear-heel) contact on; None otherwise. Found in the ideal
        actuator's chapter-5 gait-1 walks: the foot that left at 0 m/s is still on the ground a ms later, and the
        latch's impulse sends its toe down at mm/s."""
        floating = self.models["floating"]
        pos = floating.point_positions(qg, ("toe2", "heel2"))
        vel = floating.point_velocities(qg, dq_plus, ("toe2", "heel2"))
        v_tol = self.lift_off_tolerance()
        for point, on in (("toe2", self.s.rear_toe_contact), ("heel2", self.s.rear_heel_contact)):
            if on and pos[point][1] <= CONTACT_TOLERANCE and vel[point][1] < -v_tol:
                return point
        return None

    def transition(self, support: str, rec: PhaseRecord) -> tuple[str, np.ndarray, np.ndarray] | str:
        """Impact and relabelling after a phase's event: the next phase, or a terminal status."""
        if rec.contact_event == "latch":
            return self.latch_knee(rec)
        if rec.contact_event is not None:
            return self.rear_toe(rec)
        self.toe_held, self.heel_held = False, False
        self.rear_toe_contacts, self.toe_slide, self.released = 0, 0.0, None
        t, point = float(rec.t[-1]), rec.event
        model = self.models[support]
        qg, dqg = model.general_state(rec.q[-1], rec.dq[-1])
        if support == "single":
            if self.s.gait == "flat":
                if abs(qg[1]) > self.s.flat_landing_tolerance:
                    self.violate(t, f"swing foot lands at q_p2 = {qg[1]:.4g} rad ({point} first), not flat")
                    return "violation"
                kind = "flat_knee_locked" if self.s.knee_lock else "flat"
                q_level = self.level_flat_landing(rec.q[-1])
                q_raw = qg
                qg, _ = model.general_state(q_level, rec.dq[-1])
                dq_plus, impulse, labels, diff = self.impact(kind, qg, dqg)
                if self.s.knee_lock and self.s.knee_latch is not None:
                    # The landing knee (θ2 in the new labels) short of β and still turning towards it after a flat
                    # impact without the knee row: the knee stays free until it gets there (module docstring).
                    free = self.impact("flat", qg, dqg)
                    knee = float(self.biped.joint_angles((_E @ qg)[1:7], "single")[1])
                    knee_rate = float(self.biped.joint_rates((_E @ free[0])[1:7], "single")[1])
                    gap = self.s.knee_latch - knee
                    if abs(gap) > LATCH_AT_TOUCHDOWN and gap * knee_rate > 0.0:
                        kind = "flat"
                        dq_plus, impulse, labels, diff = free
                        self.latch = (self.s.knee_latch, math.copysign(1.0, gap), t + LATCH_WINDOW)
                level = self.level_energy(qg, q_raw, dqg)
                self.log_event(t, kind, point, qg, dqg, dq_plus, impulse, labels, diff, level)
                caught = self.caught_point(qg, dq_plus)
                ok = self.check_impact(t, kind, impulse, labels, qg, dq_plus, caught)
                ankle2 = model.point_positions(q_level, ("ankle2",))["ankle2"]
                q_next, dq_next = _E @ qg, _E @ dq_plus
                self.x_origin += float(ankle2[0])
                self.steps += 1
                self.stance_leg = "B" if self.stance_leg == "A" else "A"
                nxt = ("single", q_next[1:7], dq_next[1:7])
                if caught and (ok or not self.s.stop_on_violation):
                    return self.catch_rear(t, f"{caught[:-1]}2", q_next, dq_next)
            else:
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
                dq_plus, impulse, labels, diff = self.impact("heel", q_ex, dq_ex)
                self.log_event(t, "heel", point, q_ex, dq_ex, dq_plus, impulse, labels, diff, level)
                ok = self.check_impact(t, "heel", impulse, labels, q_ex, dq_plus)
                self.x_origin += float(heel2[0])
                self.steps += 1
                self.stance_leg = "B" if self.stance_leg == "A" else "A"
                nxt = ("double", q_ex[:7], dq_plus[:7])
        else:
            kind = "toe_knee_locked" if self.s.knee_lock else "toe"
            dq_plus, impulse, labels, diff = self.impact(kind, qg, dqg)
            self.log_event(t, kind, point, qg, dqg, dq_plus, impulse, labels, diff)
            ok = self.check_impact(t, kind, impulse, labels, qg, dq_plus)
            ankle1 = model.point_positions(rec.q[-1], ("ankle1",))["ankle1"]
            self.x_origin += float(ankle1[0])
            nxt = ("single", qg[1:7], dq_plus[1:7])
        if not ok and self.s.stop_on_violation:
            return "violation"
        return nxt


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
    q, dq = q[0], dq[0]
    walk = _Walk(settings, params, springs, torque)
    start_level = 0.0
    if support == "single":
        q, start_level = walk.level_start(q)
    t, status, reason = 0.0, "ok", f"{settings.n_steps} steps completed"
    continuing = False
    while True:
        if walk.steps >= settings.n_steps:
            break
        if t >= settings.t_end - 1e-12:
            reason = "end time reached"
            break
        rec, terminal = walk.run_phase(support, q, dq, t, continuing)
        if rec.t.size:
            t = float(rec.t[-1])
        if terminal is not None:
            status = terminal
            if terminal == "ok":
                reason = "end time reached"
            elif terminal == "no_event":
                reason = f"no event in {settings.max_phase_duration} s of {support} support"
            elif terminal == "solver_failure":
                reason = rec.reason
            break
        continuing = rec.contact_event is not None
        nxt = walk.transition(support, rec)
        walk.phase += 1
        if isinstance(nxt, str):
            status = nxt
            break
        support, q, dq = nxt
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
