"""One contact phase of the Exudyn model, integrated by Exudyn's solver: its options, its record and the run itself.

:meth:`multibody.exudyn_model.ExudynBiped.simulate` checks a phase's arguments (:func:`check_phase`) and hands
them to a :class:`_PhaseRun`, which drives Exudyn's solver through two hooks:

* the torque: with ``sampling="continuous"`` the law is the tree's ``forceUserFunction``, called at every
  evaluation of the equations; with ``"step"`` a ``PreStepUserFunction`` calls it once at the start of each step
  and holds it over the step (:meth:`_PhaseRun.pre_step`), as a co-simulation master does with an FMU;
* the samples: the same pre-step hook records the state at the start of every step and asks
  :class:`multibody.exudyn_events.PhaseEnds` whether the phase ends there. If it does, the run locates the
  crossing inside the last step (:func:`multibody.exudyn_events.locate_zero`) and turns the samples into a
  :class:`PhaseRecord`.

Exudyn pitfalls handled here (Exudyn 1.13.6):

* ``PreStepUserFunction`` receives the time at the *end* of the step: the per-step hook is called with
  t − h, the start of the step whose torque it sets.
* A new initial state takes effect only through the node's ``initialCoordinates`` plus ``Assemble()``;
  otherwise the solver silently restarts from the old state. Every (re)start does both (:meth:`_PhaseRun.solve`).
* The implicit solver computes consistent initial accelerations before the first ``PreStepUserFunction``:
  the first step's torque is put in place before the solver starts.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, NamedTuple

import exudyn as exu
import numpy as np

from ._checks import choice
from .exudyn_events import (
    EVENT_HEIGHT_TOLERANCE,
    LATCH_LOCATION_TOLERANCE,
    MAX_TANGENTIAL_TOUCHDOWN,
    STICK_VELOCITY_TOLERANCE,
    EventLocationError,
    PhaseEnds,
    Stop,
    locate_zero,
)
from .exudyn_solver import simulation_settings
from .exudyn_tree import POINTS
from .parameters import N_JOINTS

if TYPE_CHECKING:
    from .exudyn_model import ExudynBiped

#: A torque law: Γ (6,) from time (s) and the state in the multibody coordinates of the model.
TorqueLaw = Callable[[float, np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class PhaseOptions:
    """When a phase of :meth:`~multibody.exudyn_model.ExudynBiped.simulate` starts and what, besides its duration,
    ends it (:mod:`multibody.exudyn_events`). Every default leaves its feature off: a phase on its own from t = 0,
    which only its duration ends, with the ground checked."""

    t0: float = 0.0
    """Absolute time of the phase start (s), the torque law's time at the first sample; 0 for a phase on its own."""

    events: tuple[str, ...] = ()
    """Points whose arrival at the ground from above (y > 0 to ≤ 0) ends the phase, located inside the step to
    ``EVENT_HEIGHT_TOLERANCE``; none by default."""

    watch: tuple[str, ...] = ()
    """Points that must not reach the ground (4.20): arriving there ends the phase with a violation; none by default."""

    knee_lock: bool = False
    """Hold the stance knee θ2 at its initial angle (θ̇2 = 0 there) by a constraint, which then carries Γ2 (model.md
    §3); off by default, the knee actuated like every joint."""

    ground_check: bool = True
    """Report event points that sink before they have left the ground, and watched points that reach it, as
    violations; on by default, as the rigid model cannot pass through the ground."""

    tangential_touchdown: float = 0.0
    """h > 0 (m): an event point that comes within h of the ground and turns up again lands at its lowest sample (the
    zero-velocity landings of gait 1 and gait 3's heel, model.md §4–§5); 0 by default: only a crossing counts."""

    armed: tuple[str, ...] = ()
    """Event points that count as having left the ground from the phase's start (a landing foot's other end, held
    up by the foot's angle, however little: :attr:`multibody.exudyn_walk_types.WalkSettings.rocking_landing`); none
    by default, each must first rise above ``EVENT_ARM_HEIGHT``."""

    contacts: tuple[str, ...] = ()
    """Event points (``"toe2"``, ``"heel2"``) whose sinking before they have left the ground starts a rear contact
    (``contact_event="rear_toe"``, ``"rear_heel"``) instead of a violation; none by default."""

    toe_cone: float | None = None
    """The held rear-point models only: μ, ending the phase where the held point's reaction leaves the friction cone
    (``contact_event="slide"``); None by default: the caller checks the cone."""

    toe_friction: tuple[float, float] | None = None
    """Required by the sliding rear-point models, and only there: (c, N0), the friction force c·R2y on the point over
    each step (c = ±μ against the slip, N0 the first step's R2y); None by default, the other models have none."""

    latch: tuple[float, float, float] | None = None
    """Single support with the knee free only: (β, side, deadline), the phase ending where the stance knee, coming
    from ``side`` of β (+1: θ2 < β), gets within ``LATCH_TOLERANCE`` of it, or at the deadline (s); None: no latch."""


@dataclass
class PhaseRecord:
    """The samples of one integrated phase: the start, the end of every step, and the located event.

    Attributes:
        t: ``(m,)`` time (s).
        q, dq: ``(m, k)`` state in the model's multibody coordinates.
        ddq: ``(m, k)`` accelerations of Exudyn's solver at the samples (for ``sampling="step"``, with the
            torque of the step that ends there).
        torque: ``(m, 6)`` actuator torques Γ (N·m): ``"continuous"``: the law at the sample;
            ``"step"``: the value held from the sample on (the last sample repeats the last held value).
        lam: ``(m, n_ae)`` Exudyn's Lagrange multipliers (layout:
            :meth:`~multibody.exudyn_model.ExudynBiped.multiplier_layout`, physical reactions:
            :meth:`~multibody.exudyn_model.ExudynBiped.reactions`); for RK44 the equivalent multipliers.
        event: name of the event point that ended the phase, or None (duration reached, or not ok).
        status: ``"ok"``, ``"violation"`` (a point went through the ground) or ``"solver_failure"``.
        reason: text for a non-ok status.
        z, dz: ``(m, 9)`` the same samples in tree coordinates.
        contact_event: what ``event`` is when it is not a touchdown: ``"rear_toe"`` or ``"rear_heel"`` (the point
            came back onto the ground before it had left it, ``contacts``) or ``"release"`` (the rear-toe or
            rear-heel contact let go), ``"slide"`` (the held toe's reaction left the friction cone, ``toe_cone``),
            ``"stick"`` (the sliding toe stopped, ``toe_friction``), ``"latch"`` (the knee reached its latch);
            None otherwise.
        toe_force: ``(m,)`` the sliding rear-toe model's friction force on toe 2 (N, x), held from each sample on
            (the last sample repeats the last value); None in the other models.
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    torque: np.ndarray
    lam: np.ndarray
    event: str | None
    status: str = "ok"
    reason: str = ""
    z: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    dz: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    contact_event: str | None = None
    toe_force: np.ndarray | None = None


# ------------------------------------------------------------------------------------------- argument checks
def check_phase(
    model: ExudynBiped, duration: float, torque: TorqueLaw | None, sampling: str, options: PhaseOptions
) -> PhaseOptions:
    """The options of a phase of ``model`` checked against it, with tuples and floats where sequences and numbers
    were given; a ValueError naming the argument otherwise."""
    if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a positive number of seconds, got {duration!r}")
    _check_torque_and_points(torque, sampling, options)
    _check_contact_options(model, options)
    tangential = options.tangential_touchdown
    if not (isinstance(tangential, (int, float)) and 0.0 <= tangential < MAX_TANGENTIAL_TOUCHDOWN):
        raise ValueError(
            f"tangential_touchdown must be a height in [0, {MAX_TANGENTIAL_TOUCHDOWN:g}) m, got {tangential!r}"
        )
    return dataclasses.replace(
        options,
        t0=float(options.t0),
        events=tuple(options.events),
        watch=tuple(options.watch),
        ground_check=bool(options.ground_check),
        tangential_touchdown=float(tangential),
        contacts=tuple(options.contacts),
        armed=tuple(options.armed),
    )


def _check_torque_and_points(torque: TorqueLaw | None, sampling: str, options: PhaseOptions) -> None:
    if not (isinstance(options.t0, (int, float)) and math.isfinite(options.t0)):
        raise ValueError(f"t0 must be a finite time in s, got {options.t0!r}")
    choice("sampling", sampling, ("continuous", "step"))
    if torque is not None and not callable(torque):
        raise ValueError(f"torque must be a callable torque(t, q, dq) -> (6,) or None, got {type(torque).__name__}")
    for name in (*options.events, *options.watch):
        choice("events/watch point", name, POINTS)


def _check_contact_options(model: ExudynBiped, options: PhaseOptions) -> None:
    """The options that depend on the model: the latch, the knee lock, rear contacts, the toe's friction, RK44."""
    latch, knee_lock, contacts = options.latch, options.knee_lock, options.contacts
    if latch is not None:
        if model.support != "single" or knee_lock:
            raise ValueError("latch: single support with the stance knee free (knee_lock=False) only")
        if not (len(latch) == 3 and all(math.isfinite(float(v)) for v in latch) and abs(latch[1]) == 1.0):
            raise ValueError(f"latch: (β (rad), side ±1, deadline (s)), finite; got {latch!r}")
    if knee_lock and model.support == "floating":
        raise ValueError("knee_lock: the floating model has no stance knee to lock")
    if not set(contacts) <= {"toe2", "heel2"} or not set(contacts) <= set(options.events):
        raise ValueError(f"contacts: only 'toe2' and 'heel2', as events, can start a contact; got {contacts}")
    if not set(options.armed) <= set(options.events):
        raise ValueError(f"armed: only event points can count as off the ground; got {options.armed}")
    _check_toe_options(model, options.toe_cone, options.toe_friction)
    if model.settings.method == "rk44" and (model.support != "single" or knee_lock or model.rear_contact):
        raise ValueError(
            "settings: method 'rk44' integrates the unconstrained single-support chain; "
            "double support, the knee lock and the rear-toe contact need method 'trapezoidal'"
        )


def _check_toe_options(model: ExudynBiped, toe_cone: float | None, toe_friction: tuple[float, float] | None) -> None:
    if toe_cone is not None and not (
        model.rear_contact and not model.toe_slide and isinstance(toe_cone, (int, float)) and toe_cone > 0
    ):
        raise ValueError(f"toe_cone: a friction coefficient > 0 for the held rear-toe model, got {toe_cone!r}")
    if model.toe_slide != (toe_friction is not None):
        raise ValueError("toe_friction: (c, N0) is required by the sliding rear-toe model and only there")
    if toe_friction is not None:
        c, n0 = (float(v) for v in toe_friction)
        if not (math.isfinite(c) and c != 0.0 and math.isfinite(n0) and n0 >= 0.0):
            raise ValueError(f"toe_friction: (c ≠ 0, N0 ≥ 0) finite, got {toe_friction!r}")


# ------------------------------------------------------------------------------------------------- the run
@dataclass
class Sample:
    """One sample of a running phase, in the coordinates x of the integrated system."""

    t: float
    x: np.ndarray
    dx: np.ndarray
    ddx: np.ndarray
    lam: np.ndarray  # Exudyn's multipliers
    torque: np.ndarray  # Γ held from this sample on (step sampling)
    heights: np.ndarray  # of the event points, then the watched ones (m)
    toe_force: float  # the sliding toe's friction force from this sample on (N)


class _Ending(NamedTuple):
    """How a phase ended: the record's status, reason, event point and contact event."""

    status: str
    reason: str
    event: str | None
    contact: str | None


class _PhaseRun:
    """One call of :meth:`ExudynBiped.simulate`: the Exudyn solver, its hooks and the samples.

    Internally ``x`` are the coordinates of the system being integrated (the held tree, or the rooted
    chain for RK44); samples are stored as tree coordinates z = embed x.
    """

    def __init__(self, model: ExudynBiped, torque: TorqueLaw | None, sampling: str, options: PhaseOptions) -> None:
        self.model, self.torque, self.sampling, self.options = model, torque, sampling, options
        self.t0, self.knee_lock = options.t0, options.knee_lock
        self.explicit = model.settings.method == "rk44"
        system = model._rooted if self.explicit else model._main
        assert system is not None  # rk44 runs single support only (check_phase), which has the rooted system
        self.sys = system
        self.h = model.settings.step
        self.L = model._q_from_z @ self.sys.embed  # multibody coordinates from system coordinates
        self.PT = self.sys.embed.T @ model.P.T  # joint torques Γ → generalised forces on the system coordinates
        #: what ends the phase; the knee angle θ2 = w·x is the row of θ = T q (3.28), T = P S, on q = L x
        self.ends = PhaseEnds(model, options, (model.P @ model.S)[1] @ self.L)
        #: the sliding toe: signed coefficient c and the force held over the running step (N)
        friction = options.toe_friction
        self.toe_c, self.toe_f = (
            (float(friction[0]), float(friction[0]) * float(friction[1])) if friction is not None else (0.0, 0.0)
        )
        self.solver = exu.MainSolverExplicit() if self.explicit else exu.MainSolverImplicitSecondOrder()
        self.samples: list[Sample] = []
        self.held = np.zeros(N_JOINTS)  # step mode: the torque held over the running step
        self.error: BaseException | None = None
        self.stop: Stop | None = None
        self.recording = True
        self.t_solve = 0.0  # absolute time at the start of the running Exudyn solve
        self.step = self.h
        self.failure = ""
        self._undamped = False  # the tree's damper is known to be zero (set_damping skips rewriting it)

    # ----------------------------------------------------------- torque law
    def law(self, t: float, x: np.ndarray, dx: np.ndarray) -> np.ndarray:
        """The torque law's Γ at (t, x, ẋ), checked; Γ2 = 0 under the knee lock."""
        if self.torque is None:
            return np.zeros(N_JOINTS)
        gamma = np.array(self.torque(t, self.L @ x, self.L @ dx), dtype=float).reshape(-1)
        if gamma.shape != (N_JOINTS,) or not np.all(np.isfinite(gamma)):
            raise ValueError(
                f"torque: the torque law must return {N_JOINTS} finite values (N·m), got {gamma!r} at t = {t}"
            )
        if self.knee_lock:
            gamma[1] = 0.0
        return gamma

    def set_damping(self, reset: bool = False) -> None:
        """Step sampling: the interface damper of the step just commanded (co-simulation, issue #7).

        A step law may have a method ``joint_damping() -> (c (6,), omega (6,))``, read right after the law's
        call: over the step, joint i gets the extra torque c_i (omega_i − θ̇_i), c_i ≥ 0 (N·m·s/rad), omega_i
        the rate the actuator was told (rad/s). It is the tree's own joint D-control, so the implicit solver
        sees it in its Jacobian (the damping acts implicitly, stable for any c h / J); at the start of the
        step (θ̇ = omega) it is 0. ``reset``: remove it (the end of a phase). Without the method nothing is
        set. The stance knee under the knee lock gets none (the lock carries it; Γ2 = 0)."""
        method = getattr(self.torque, "joint_damping", None)
        if method is None or self.sampling != "step":
            return
        if reset:
            if self._undamped:
                return
            c, w = np.zeros(N_JOINTS), np.zeros(N_JOINTS)
        else:
            damping = method()
            c = damping[0]
            # D = 0 already and still: the offset ω acts through D only, so nothing changes (ω is then not read)
            if self._undamped and isinstance(c, np.ndarray) and c.shape == (N_JOINTS,) and not c.any():
                return
            c, w = self._checked_damping(damping)
        self._undamped = not c.any()
        # Joint i is the tree coordinate z_j = s θ_i (P is a signed selection): D_j = c_i, offset s omega_i.
        mbs, tree = self.sys.mbs, self.sys.tree
        mbs.SetObjectParameter(tree, "jointDControlVector", np.abs(self.PT) @ c)
        mbs.SetObjectParameter(tree, "jointVelocityOffsetVector", self.PT @ w)

    def _checked_damping(self, damping: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """``joint_damping()``'s (c, omega) as arrays, checked; no damping on the locked stance knee."""
        c, w = (np.array(v, dtype=float).reshape(-1) for v in damping)
        if c.shape != (N_JOINTS,) or w.shape != (N_JOINTS,) or not (np.all(np.isfinite(c)) and np.all(np.isfinite(w))):
            raise ValueError(f"joint_damping must return two arrays of {N_JOINTS} finite values, got {c!r}, {w!r}")
        if np.any(c < 0):
            raise ValueError(f"joint_damping: the damping must be ≥ 0 (a negative damper is unstable), got {c!r}")
        if self.knee_lock:
            c[1] = 0.0
        return c, w

    def force_function(self, mbs: exu.MainSystem, t: float, item: int, x: list, dx: list) -> np.ndarray:
        """Continuous sampling: Exudyn's ``forceUserFunction`` of the tree, the law at every evaluation."""
        try:
            return self.PT @ self.law(self.t_solve + t, np.asarray(x), np.asarray(dx))
        except BaseException as exc:  # surfaced after the solver returns
            self.error = exc
            raise

    # ----------------------------------------------------------- per-step hook
    def pre_step(self, mbs: exu.MainSystem, t: float) -> bool:
        """Exudyn's ``PreStepUserFunction``: record the sample at the step's start, end the phase there or set the
        coming step's torque and toe friction. Returns False to stop the solver."""
        if not self.recording:
            return True
        try:
            sd = mbs.systemData
            x = np.array(sd.GetODE2Coordinates())
            dx = np.array(sd.GetODE2Coordinates_t())
            t_start = self.t_solve + t - self.step  # Pitfall: PreStepUserFunction gets the END of the step
            self.record(t_start, x, dx)
            stop = self.ends.after_sample(self.samples, self.toe_slip)
            if stop is not None:
                self.stop = stop
                return False  # the phase ends here: the hook is not asked for a step that will not be used
            if len(self.samples) > 1:  # step 0's torque and friction were set before the solver started
                self._start_step(self.samples[-1], t_start, x, dx)
            return True
        except BaseException as exc:
            self.error = exc
            return False

    def _start_step(self, sample: Sample, t_start: float, x: np.ndarray, dx: np.ndarray) -> None:
        """Step sampling: the law's torque (and damper) held over the coming step; the sliding toe: the Coulomb
        friction from the normal reaction at the step's start."""
        if self.sampling == "step":
            self.held = self.law(t_start, x, dx)
            self.sys.mbs.SetObjectParameter(self.sys.tree, "jointForceVector", self.PT @ self.held)
            self.set_damping()
            sample.torque = self.held.copy()
        if self.model.toe_slide:
            self.set_toe_force(self.toe_c * max(self.ends.normal_reaction(sample.lam), 0.0))
            sample.toe_force = self.toe_f

    def record(self, t: float, x: np.ndarray, dx: np.ndarray) -> None:
        """Append the solver's current state as a sample at time t."""
        sd = self.sys.mbs.systemData
        ddx = np.array(sd.GetODE2Coordinates_tt())
        lam = np.array(sd.GetAECoordinates())
        self.samples.append(Sample(t, x, dx, ddx, lam, self.held.copy(), self.point_heights(), self.toe_f))

    def height(self, name: str) -> float:
        pos = self.sys.mbs.GetMarkerOutput(
            self.sys.markers[name], exu.OutputVariableType.Position, exu.ConfigurationType.Current
        )
        return float(pos[1])

    def point_heights(self) -> np.ndarray:
        return np.array([self.height(p) for p in (*self.ends.events, *self.ends.watch)])

    def set_toe_force(self, force: float) -> None:
        """The sliding toe's friction force (N, x) over the coming step."""
        self.toe_f = force
        self.sys.mbs.SetLoadParameter(self.model._toe_load, "loadVector", [force, 0.0, 0.0])

    def toe_slip(self) -> float:
        """The sliding toe's slip −c·ẋ_toe now (m/s): > 0 while it moves against the friction force c·R2y."""
        velocity = self.sys.mbs.GetMarkerOutput(
            self.sys.markers[str(self.model.held_point)], exu.OutputVariableType.Velocity, exu.ConfigurationType.Current
        )
        return -self.toe_c * float(velocity[0])

    # --------------------------------------------------------------- solve
    def solve(self, x: np.ndarray, dx: np.ndarray, t_start: float, n_steps: int, step: float) -> bool:
        """Restart Exudyn from (x, ẋ) at absolute time t_start and run n_steps of size step."""
        mbs = self.sys.mbs
        # Pitfall: a new initial state only takes effect through the node's initial values plus Assemble();
        # without Assemble() the solver silently restarts from the old state.
        mbs.SetNodeParameter(self.sys.node, "initialCoordinates", x)
        mbs.SetNodeParameter(self.sys.node, "initialCoordinates_t", dx)
        mbs.Assemble()
        self.t_solve, self.step = t_start, step
        settings = simulation_settings(self.model.settings, end_time=n_steps * step, steps=n_steps)
        try:
            ok = self.solver.InitializeSolver(mbs, settings) and self.solver.SolveSteps(mbs, settings)
            self.solver.FinalizeSolver(mbs, settings)
        except Exception as exc:  # Newton failure or an Exudyn error
            if self.error is not None:
                raise self.error from exc
            self.failure = f"Exudyn solver: {exc}"
            return False
        if self.error is not None:
            raise self.error
        if not ok:
            self.failure = "Exudyn solver did not converge"
        return bool(ok)

    def current(self) -> tuple[np.ndarray, np.ndarray]:
        sd = self.sys.mbs.systemData
        return np.array(sd.GetODE2Coordinates()), np.array(sd.GetODE2Coordinates_t())

    def execute(self, x0: np.ndarray, dx0: np.ndarray, duration: float) -> PhaseRecord:
        """Integrate the phase from (x0, ẋ0) for ``duration`` (whole steps) or to its end; the record."""
        self.model._query_ready = False
        n_steps = max(1, math.ceil(duration / self.h - 1e-9))
        try:
            self._install_hooks(x0, dx0)
            ok = self.solve(x0, dx0, self.t0, n_steps, self.h)
            ending = self._ending(ok, n_steps)
        finally:
            self._remove_hooks()
        record = self.result(ending.event, ending.status, ending.reason)
        record.contact_event = ending.contact
        if self.model.toe_slide:
            record.toe_force = np.array([s.toe_force for s in self.samples])
        return record

    def _install_hooks(self, x0: np.ndarray, dx0: np.ndarray) -> None:
        """The solver's hooks, and the first step's torque, damper and toe friction in place."""
        mbs, tree = self.sys.mbs, self.sys.tree
        mbs.SetPreStepUserFunction(self.pre_step)
        continuous = self.sampling == "continuous" and self.torque is not None
        mbs.SetObjectParameter(tree, "forceUserFunction", self.force_function if continuous else 0)
        if self.sampling == "step":
            # Pitfall: the implicit solver computes the initial accelerations before the first
            # PreStepUserFunction, so the first step's torque must already be in place.
            self.held = self.law(self.t0, x0, dx0)
            self.set_damping()
        mbs.SetObjectParameter(tree, "jointForceVector", self.PT @ self.held)
        if self.model.toe_slide:
            self.set_toe_force(self.toe_f)  # c N0: the step from the phase start

    def _remove_hooks(self) -> None:
        mbs, tree = self.sys.mbs, self.sys.tree
        mbs.SetPreStepUserFunction(0)
        mbs.SetObjectParameter(tree, "forceUserFunction", 0)
        mbs.SetObjectParameter(tree, "jointForceVector", np.zeros(self.PT.shape[0]))
        self.set_damping(reset=True)
        if self.model.toe_slide:
            mbs.SetLoadParameter(self.model._toe_load, "loadVector", [0.0, 0.0, 0.0])

    # --------------------------------------------------------------- the end
    def _ending(self, ok: bool, n_steps: int) -> _Ending:
        """What the solve's end means for the record: the duration reached, a solver failure, or a stop, located
        inside its step where it is a crossing."""
        stop = self.stop
        if stop is None:
            if not ok:
                return _Ending("solver_failure", self.failure, None, None)
            self.record(self.t0 + n_steps * self.h, *self.current())
            return _Ending("ok", "", None, None)
        kind, name = stop
        if kind == "violation":
            return _Ending("violation", name, None, None)
        if kind == "tangential":  # the phase ends at its lowest sample, the one before the last
            self.samples.pop()
            return _Ending("ok", "", name, None)
        if kind in ("latch", "latch_late"):
            return self._latch_ending(kind)
        if kind in ("release", "slide", "stick"):
            return self._rear_point_ending(kind, name)
        if kind == "contact":
            return self._contact_ending(name)
        return _Ending(*self.locate_event(name), name, None)

    def _latch_ending(self, kind: str) -> _Ending:
        """The knee at its latch: located inside the step, or at the sample (``"latch_late"``)."""
        if kind == "latch_late":
            return _Ending("ok", "", "knee", "latch")
        status, reason = self._locate(
            lambda: self.ends.latch_gap(self.current()[0]), self.ends.latch_prev, LATCH_LOCATION_TOLERANCE, "the latch"
        )
        return _Ending(status, reason, "knee", "latch")

    def _rear_point_ending(self, kind: str, name: str) -> _Ending:
        """A held rear point's release or slide, taken at the sample, not located: with the step sampling its reaction
        jumps where the held torque does, at the samples, and the index-3 multiplier of a restarted step of length τ
        is not a reaction as τ → 0 (it grows as 1/τ with the rounding of the held velocity). The sliding point's stop
        is located where its slip passes through zero inside the step: a stop taken at the sample would leave it the
        speed it reached past zero, which the impact holding it again would remove outside the friction cone."""
        if kind == "stick" and len(self.samples) > 1 and self.ends.slip_prev > 0.0:
            return _Ending(*self.locate_stick(), name, "stick")
        return _Ending("ok", "", name, kind)

    def _contact_ending(self, name: str) -> _Ending:
        """A point of ``contacts`` below the ground before it had left it: the contact starts where it reached the
        ground (located), or at the last but one sample if that is already on the ground to CONTACT_TOLERANCE."""
        if len(self.samples) <= 1:  # below the ground at the phase's start: not a contact to take up
            return _Ending("violation", f"{name} starts the phase below the ground", None, None)
        contact = "rear_toe" if name == "toe2" else "rear_heel"
        if self.samples[-2].heights[self.ends.events.index(name)] > 0.0:
            return _Ending(*self.locate_event(name), name, contact)
        self.samples.pop()
        return _Ending("ok", "", name, contact)

    def locate_event(self, name: str) -> tuple[str, str]:
        """Refine the event between the last two samples: one restarted step of length τ, secant on τ."""
        g_a = self.samples[-2].heights[self.ends.events.index(name)]
        return self._locate(lambda: self.height(name), g_a, EVENT_HEIGHT_TOLERANCE, f"the event {name}")

    def locate_stick(self) -> tuple[str, str]:
        """Refine the sliding toe's stop between the last two samples: where its slip −c·ẋ_toe reaches 0."""
        return self._locate(self.toe_slip, self.ends.slip_prev, STICK_VELOCITY_TOLERANCE, "the toe's stop")

    def _locate(self, value: Callable[[], float], g_a: float, tolerance: float, what: str) -> tuple[str, str]:
        """The instant between the last two samples where ``value()`` (read from the current state; ``g_a`` > 0 at
        sample k − 1, ≤ 0 at sample k) reaches 0 (:func:`~multibody.exudyn_events.locate_zero`); the located state
        replaces sample k. Returns the status and reason."""
        self.recording = False
        start = self.samples[-2]
        self.samples.pop()
        self.held = start.torque
        if self.sampling == "step":
            self.sys.mbs.SetObjectParameter(self.sys.tree, "jointForceVector", self.PT @ start.torque)
            # The interface damper (set_damping) is still that of the step from sample k − 1: the law was not
            # called at sample k (the end was found first), so the located step keeps it; likewise the sliding
            # toe's force (set at sample k − 1).

        def value_after(tau: float) -> float:
            if not self.solve(start.x, start.dx, start.t, 1, tau):
                raise EventLocationError(self.failure)
            return value()

        try:
            tau = locate_zero(value_after, g_a, self.h, tolerance)
        except EventLocationError as exc:
            return "solver_failure", f"locating {what}: {exc}"
        self.record(start.t + tau, *self.current())
        return "ok", ""

    def result(self, event: str | None, status: str, reason: str) -> PhaseRecord:
        """The samples as a :class:`PhaseRecord` in the model's coordinates."""
        model = self.model
        if not self.samples:
            empty = np.zeros((0, model.n_q))
            return PhaseRecord(
                np.zeros(0), empty, empty, empty, np.zeros((0, 6)), np.zeros((0, 0)), event, status, reason
            )
        t = np.array([s.t for s in self.samples])
        x = np.array([s.x for s in self.samples])
        dx = np.array([s.dx for s in self.samples])
        ddx = np.array([s.ddx for s in self.samples])
        if self.sampling == "step" or self.torque is None:
            torque = np.array([s.torque for s in self.samples])
        else:
            torque = np.array([self.law(ti, xi, dxi) for ti, xi, dxi in zip(t, x, dx, strict=True)])
        embed = self.sys.embed.T
        z, dz, ddz = x @ embed, dx @ embed, ddx @ embed
        L = model._q_from_z.T
        q, dq, ddq = z @ L, dz @ L, ddz @ L
        stored = np.array([s.lam for s in self.samples])
        lam = model._equivalent_multipliers(q, dq, ddq) if self.explicit else stored
        return PhaseRecord(t, q, dq, ddq, torque, lam, event, status, reason, z=z, dz=dz)
