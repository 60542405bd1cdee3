"""What :func:`multibody.exudyn_simulation.simulate_walk` takes and gives: its settings, its result and the columns
of the result's tables."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import pandas as pd

from ._checks import choice
from .exudyn_events import MAX_TANGENTIAL_TOUCHDOWN
from .exudyn_solver import SolverSettings
from .kinematics import GENERAL_COORDINATES
from .parameters import JOINT_NAMES

GAITS: tuple[str, ...] = ("flat", "heel_toe")


@dataclass(frozen=True)
class WalkSettings:
    """Options of :func:`~multibody.exudyn_simulation.simulate_walk`.

    The defaults are the plain rigid walk of the thesis: contacts checked, every violation ending the walk, the
    impacts of the Exudyn model, and none of the extensions (tangential touchdown, rear-foot contacts, knee latch).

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
        check_contacts: check the ground-contact conditions listed in :mod:`multibody.exudyn_simulation`.
        stop_on_violation: end the walk at the first violation (else collect them all).
        tangential_touchdown: 0, or a height h (m): a swing foot that comes down to within h of the ground and
            turns up again touches down there (:class:`~multibody.exudyn_phase.PhaseOptions`), for the
            zero-velocity landings of gait 1 (model.md §5) and of gait 3's heel (model.md §4), which meet the ground
            tangentially and, with any tracking error, can skim just above it; a flat landing is then levelled onto
            the ground, a heel strike put on it (:meth:`_Walk.level_heel_strike`).
        impulse_tolerance: an impact whose normal impulse lies within ± this (N·s) is a touchdown without
            impact (the zero-velocity landing): the sign of its normal impulse and its friction cone and centre
            of pressure are not checked, (4.21)–(4.22) being conditions on an impulse that is not there. The
            old stance foot's lift-off velocity (4.23) is checked to within the velocity such an impulse gives
            the robot (impulse_tolerance / total mass), after any impact; whether the foot then leaves is the
            next phase's ground check.
        rear_toe_contact: a leaving foot whose toe comes back onto the ground before it has left, or that a flat
            impact leaves turning down about its toe, is held there (:mod:`multibody.exudyn_simulation`, "Rear-toe
            contact"); False: that is a violation.
        rear_toe_sliding: with ``rear_toe_contact``: where the held toe's reaction leaves the friction cone it
            slides, with Coulomb friction μ R2y against the slip, until it stops (held again) or lets go
            (:mod:`multibody.exudyn_simulation`, "Sliding rear toe"); False: leaving the cone is a violation (4.19).
        rear_heel_contact: the mirror of ``rear_toe_contact`` for a leaving foot that comes back onto its heel (it
            tips toe up), or that a flat impact leaves turning down about its heel: heel 2 is held
            (:mod:`multibody.exudyn_simulation`, "Rear-heel contact"); with ``rear_toe_sliding`` it slides as the
            toe does. False: that heel is a violation.
        knee_latch: with ``knee_lock`` (gait ``"flat"``): the knee's latch angle β (rad), the angle the stance knee
            is locked at (:mod:`multibody.exudyn_simulation`, "Knee latch"); None: the lock engages at the
            touchdown, where the knee is.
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
        self._check_solver_and_contacts()

    def _check_solver_and_contacts(self) -> None:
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
    """Outcome of :func:`~multibody.exudyn_simulation.simulate_walk`.

    Attributes:
        samples: one row per integration step of every phase (see :data:`SAMPLE_COLUMNS`).
        events: one row per impact (:data:`EVENT_COLUMNS`): time, kind, the point that struck, the pre- and
            post-impact general state (arrays ``(9,)`` in the pre-impact frame and leg labels; the heel impact
            of gait 3 after the relabelling), impulses by label, kinetic energies (J), the largest difference
            between the Exudyn and the analytic impact map (rad/s, m/s), the frame's world x, and the energy
            (J) that levelling the touchdown state onto the ground added (``E_level``).
        status: ``"ok"``, ``"violation"``, ``"no_event"`` or ``"solver_failure"``.
        reason: why the walk ended.
        t_status: time of the status (s).
        steps: touchdowns completed.
        violations: every violation found (the first one only when stopping on violation).
        start_level: how far (m) the start state's foot 2 was raised onto the ground
            (:data:`~multibody.exudyn_simulation.START_LEVEL_TOLERANCE`), 0 where it was not below it.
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
