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

    The defaults are the plain rigid walk of the thesis: contacts checked, the first violation ending the walk,
    Exudyn's impact map, and none of the extensions (tangential touchdown, rear-foot contacts, knee latch).

    Attributes:
        gait: ``"flat"`` (gaits 1, 2, the default) or ``"heel_toe"`` (gait 3).
        n_steps: stop after this many touchdowns of the swing foot (leg exchanges); 2: a step and the one after it.
        t_end: stop at this time (s), status ``"ok"``; no limit by default.
        max_phase_duration: a phase without event after this long (s) ends the walk with ``"no_event"``; 2 s, a few
            times a step's duration.
        knee_lock: lock the stance knee in every single-support phase, with the knee-locked impact maps; off.
        impact_map: ``"exudyn"`` (default, the simulated model's own) or ``"analytic"``: whose impact map moves the
            state on; the other one cross-checks it.
        sampling: ``"continuous"`` (default) or ``"step"`` torque sampling (:meth:`ExudynBiped.simulate`).
        solver: Exudyn's solver (step h, method); ``method="rk44"`` applies to single support, double support
            always takes the implicit trapezoidal rule with the same step.
        flat_landing_tolerance: gait "flat": the largest |q_p2| (rad) at touchdown of a flat landing, after which
            the new stance foot is taken as flat; 1 mrad.
        check_contacts: check the ground-contact conditions (:mod:`multibody.exudyn_simulation`); on.
        stop_on_violation: end the walk at the first violation (default), else collect them all.
        tangential_touchdown: a height h (m): a swing foot that comes within h of the ground and turns up again
            touches down there, then levelled onto it (the zero-velocity landings of gaits 1 and 3); 0: off.
        impulse_tolerance: a normal impulse within ± this (N·s) is a touchdown without impact: its (4.21)–(4.22)
            are not checked, and (4.23) is checked to the speed it gives the robot; 0: every impulse checked.
        rear_toe_contact: hold a leaving foot's toe that comes back onto the ground, or that a flat impact turns
            down (:mod:`multibody.exudyn_simulation`, "Rear-toe contact"); off: that is a violation.
        rear_toe_sliding: with ``rear_toe_contact``: a held toe or heel whose reaction leaves the friction cone slides
            with Coulomb friction ("Sliding rear toe"); off: that is a violation (4.19).
        rear_heel_contact: the same for a leaving foot's heel ("Rear-heel contact"); off: that is a violation.
        knee_latch: with ``knee_lock`` (gait ``"flat"``): the latch angle β (rad) at which the landing knee locks
            ("Knee latch"); None: it locks at the touchdown, where the knee is.
        rocking_landing: gait ``"flat"``: a swing foot that lands on its toe or heel, off flat by more than
            ``flat_landing_tolerance``, is held there (that point's no-slip impact, sliding where it leaves the
            cone) and rocks onto its sole; the touchdown of its other end is the flat landing
            (:mod:`multibody.exudyn_simulation`, "Rocking landing"); off: such a landing is a violation. It holds
            the point with the rear-point models, so it needs ``rear_toe_contact`` and ``rear_heel_contact``.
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
    rocking_landing: bool = False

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
        if self.rocking_landing and not (self.gait == "flat" and self.rear_toe_contact and self.rear_heel_contact):
            raise ValueError(
                "WalkSettings.rocking_landing needs gait 'flat' and both rear_toe_contact and rear_heel_contact "
                "(the landing foot's toe or heel is held with the rear-point models)"
            )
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
