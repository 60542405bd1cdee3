"""The biped as an Exudyn multibody system: an independent second formulation of :class:`multibody.Biped`.

The analytic model (:mod:`multibody.chain`) writes the Lagrange equations in
absolute angles. This module builds the same robot a second time, in Exudyn,
as an ``ObjectKinematicTree`` in *relative* joint coordinates, and asks
Exudyn's solver for its mass matrix and its force terms. Nothing here calls
the analytic dynamics (only annex D's clamp of R2x, :func:`multibody.support_dynamics.optimal_r2x`,
a pure function, is shared); the two meet in the tests (``tests/test_exudyn_model.py``,
``tests/test_exudyn_simulation.py``) and in the hybrid simulation, which evaluates both impact maps
(:mod:`multibody.exudyn_simulation`).

Every number comes from one :class:`~multibody.BipedParameters` (default
:data:`multibody.HYDROID`); springs are the same :class:`multibody.Springs` as
in the analytic model.

Exudyn conventions used
-----------------------
* Planar motion in the x–y plane of Exudyn, gravity ``[0, −g, 0]``, every joint
  ``RevoluteZ`` (counter-clockwise positive, as the thesis' angles) or
  ``PrismaticX`` / ``PrismaticY``.
* Every link frame is parallel to the world frame in the zero pose of
  :mod:`multibody.kinematics` (all angles 0: legs straight down, torso up,
  soles flat), so a link's frame is rotated by its absolute angle and the lever
  vectors of annex C / (E.1) are the link-frame vectors below.
* Exudyn's equations of motion are ``M(z) z̈ = f(z, ż) + f_joint − C_zᵀ λ``:
  ``solver.ComputeMassMatrix`` / ``GetSystemMassMatrix`` give ``M`` and
  ``solver.ComputeODE2RHS`` / ``GetSystemResidual`` give ``f`` (gravity,
  Coriolis and centrifugal terms, spring torques, applied joint torques); λ are
  the Lagrange multipliers of the constraints (AE coordinates).

The three trees (link: joint type, joint coordinate, joint position in the parent frame)
-----------------------------------------------------------------------------------------
``"single"`` — single support, stance foot 1 flat (3.9). World origin on the
ground below the stance ankle; the tree's base is the stance ankle (0, h_p).
The stance foot is the first body of the tree, placed by two prismatic root
joints and a revolute one that three coordinate constraints hold at zero, so
the system has the 6 DOF of ``q_ss`` and the multipliers of the three
constraints are the ground reaction on the foot (R1x, R1y) and its moment M1
about the ankle::

    z0 x_a   PrismaticX  base                  (held at 0)
    z1 y_a   PrismaticY  z0                    (held at 0)
    z2 φ1    foot 1      z1, at the ankle      = q_p1 (held at 0)
    z3 θ1    shin 1      foot 1, (0, 0)        = q1 − q_p1
    z4 θ2    thigh 1     shin 1, (0, l1)       = q2 − q1
    z5 θ3    torso       thigh 1, (0, l2)      = q5 − q2
    z6 θ4    thigh 2     torso, (0, 0)         = q3 − q5
    z7 θ5    shin 2      thigh 2, (0, −l3)     = q4 − q3
    z8 θ6    foot 2      shin 2, (0, −l4)      = q_p2 − q4

``"double"`` — double support of gait 3 (3.15)–(3.16). World origin at heel 1
(front foot); the base is heel 1. Two coordinate constraints make the heel a
pivot (their multipliers are R1), the foot-1 rotation φ1 = q_p1 is free, and a
``SphericalJoint`` restricted to x and y holds toe 2 on its ground point (its
multipliers are R2): 9 tree coordinates, 4 constraints, the 7 ``q_ds`` with
the rear toe held. Same chain as above, except foot 1 is jointed at the heel
and shin 1 at (l_p, h_p) in the foot-1 frame.

``"floating"`` — no contact (the general model, 9 coordinates). The base is
the hip, moved by two prismatic joints; the torso is the first revolute link
and the two legs branch from it::

    z0 x_h  PrismaticX;  z1 y_h  PrismaticY;  z2 q5  torso
    z3 q2 − q5  thigh 1 (hip);  z4 q1 − q2  shin 1 (0, −l2);  z5 q_p1 − q1  foot 1 (0, −l1)
    z6 q3 − q5  thigh 2 (hip);  z7 q4 − q3  shin 2 (0, −l3);  z8 q_p2 − q4  foot 2 (0, −l4)

Coordinate maps
---------------
All maps are linear and constant, written out from the definitions above (not
taken from the analytic model's actuation matrix): ``z = S q`` with ``q`` the
coordinates of :mod:`multibody` (``q_ss``, ``q_ds`` or the general 9), and the
relative joint angles (3.28) ``θ = P z`` (a signed selection). Hence

    A(q) = Sᵀ M(z) S,    C q̇ + G = −Sᵀ f(z, ż) (no torques),    joint torques f_joint = Pᵀ Γ,

and, because the joint coordinates of the single- and double-support trees
are θ themselves, the generalised forces of Exudyn on those coordinates are
directly the joint torques Γ1..Γ6 (3.9).

Parallel springs (3.21)–(3.24) are Exudyn's own joint P-control of the tree,
``P·(θ0 − θ)`` per joint with P = K: they are part of ``f`` and of the
implicit solver's Jacobian.

Simulation
----------
:meth:`ExudynBiped.simulate` integrates one contact phase (used phase by phase by
:func:`multibody.exudyn_simulation.simulate_walk`), with one of two methods (:class:`SolverSettings`):

* ``"trapezoidal"`` (default): Exudyn's implicit generalized-α (index 3) with spectral radius 1, the
  trapezoidal Newmark rule, on the held tree with its constraints; reactions are the constraint
  multipliers. Every support, the knee lock, the closed loop of double support.
* ``"rk44"``: single support without knee lock only. Exudyn's explicit RK44 on a second system, the
  6-coordinate chain rooted at the fixed stance ankle (links z3..z8 above, base (0, h_p)); fourth order.
  The stance reaction of each sample is then the held tree's M S q̈ − f on the root rows (Exudyn's
  own quantities, the multipliers those constraints would carry), not a solver multiplier.

Exudyn pitfalls, measured on this version (1.13.6) and handled here:

* ``PreStepUserFunction`` receives the time at the *end* of the step: the per-step hook is called with
  t − h, the start of the step whose torque it sets.
* A new initial state takes effect only through the node's ``initialCoordinates`` plus ``Assemble()``;
  otherwise the solver silently restarts from the old state. Every (re)start does both.
* The implicit solver computes consistent initial accelerations before the first ``PreStepUserFunction``:
  the first step's torque is put in place before the solver starts.
* Exudyn's explicit solvers ignore constraints, and their elimination of coordinate constraints
  (``timeIntegration.explicit.eliminateConstraints``, on by default) gave wrong dynamics for the held
  tree (5 % energy drift in 0.3 s): hence the separate rooted chain for RK44.
* Exudyn has no impact map for kinematic trees (its contact elements are penalty or restitution models):
  :meth:`ExudynBiped.impact` solves the thesis' impact equations with Exudyn's mass matrix and contact
  Jacobians.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import exudyn as exu
import numpy as np
from exudyn.itemInterface import (
    CoordinateConstraint,
    LoadForceVector,
    MarkerBodyPosition,
    MarkerKinematicTreeRigid,
    MarkerNodeCoordinate,
    NodePointGround,
    ObjectGround,
    SphericalJoint,
)
from exudyn.rigidBodyUtilities import RigidBodyInertia, TreeLink

from ._checks import as_samples, choice, same_length
from .impacts import IMPACT_KINDS, REAR_KINDS, SLIDING_KINDS, solve_sliding_impact
from .kinematics import DOUBLE_SUPPORT_COORDINATES, GENERAL_COORDINATES, SINGLE_SUPPORT_COORDINATES
from .parameters import HYDROID, N_JOINTS, BipedParameters
from .springs import Springs
from .support_dynamics import optimal_r2x

SUPPORTS: tuple[str, ...] = ("single", "double", "floating")

#: The multibody coordinates of each contact situation.
COORDINATES: dict[str, tuple[str, ...]] = {
    "single": SINGLE_SUPPORT_COORDINATES,
    "double": DOUBLE_SUPPORT_COORDINATES,
    "floating": GENERAL_COORDINATES,
}

#: Relative joint angles (3.28) as combinations of absolute angles (model.md §1).
THETA: tuple[dict[str, float], ...] = (
    {"q1": 1.0, "q_p1": -1.0},  # θ1 stance ankle
    {"q2": 1.0, "q1": -1.0},  # θ2 stance knee
    {"q5": 1.0, "q2": -1.0},  # θ3 stance hip
    {"q3": 1.0, "q5": -1.0},  # θ4 swing hip
    {"q4": 1.0, "q3": -1.0},  # θ5 swing knee
    {"q_p2": 1.0, "q4": -1.0},  # θ6 swing ankle
)

#: Named points of the robot: (body, position relative to that body's ankle or joint, in the body frame).
#: Foot points are given relative to the ankle (annex C): heel (−l_p, −h_p), toe (L_p − l_p, −h_p),
#: sole point (0, −h_p); "hip" is the torso's joint.
POINTS: tuple[str, ...] = (
    "hip",
    "knee1",
    "knee2",
    "ankle1",
    "ankle2",
    "heel1",
    "toe1",
    "sole1",
    "heel2",
    "toe2",
    "sole2",
)


@dataclass(frozen=True)
class _LinkSpec:
    """One link of the tree: its joint, its parent, where the joint sits, and the body's inertia."""

    name: str
    joint: str  # "x", "y" or "rz"
    parent: int  # −1 for the base
    offset: tuple[float, float]  # joint position in the parent's frame (m)
    mass: float  # kg
    inertia: float  # kg·m² about the CoM, z axis
    com: tuple[float, float]  # CoM in this link's frame (m)
    coordinate: dict[str, float]  # the tree coordinate as a combination of multibody coordinates


@dataclass(frozen=True)
class _Layout:
    """A tree, its coordinate maps and which root coordinates the contact holds."""

    links: tuple[_LinkSpec, ...]
    base: tuple[float, float]
    held: tuple[int, ...]  # tree coordinates held at 0 by coordinate constraints
    points: dict[str, tuple[int, tuple[float, float]]]  # name -> (link, local position)
    coms: tuple[tuple[int, tuple[float, float]], ...]  # (link, local CoM) of every body with mass


def _foot_points(
    p: BipedParameters, link: int, ankle: tuple[float, float], leg: int
) -> dict[str, tuple[int, tuple[float, float]]]:
    ax, ay = ankle
    return {
        f"ankle{leg}": (link, (ax, ay)),
        f"heel{leg}": (link, (ax - p.l_p, ay - p.h_p)),
        f"toe{leg}": (link, (ax + p.toe_length, ay - p.h_p)),
        f"sole{leg}": (link, (ax, ay - p.h_p)),
    }


def _layout(p: BipedParameters, support: str) -> _Layout:
    """The tree of one contact situation (see the module docstring), every number from ``p``."""
    foot_com = (p.S_px, -p.S_py)
    if support in ("single", "double"):
        if support == "single":
            base, ankle1, heel_root = (0.0, p.h_p), (0.0, 0.0), False
        else:
            base, ankle1, heel_root = (0.0, 0.0), (p.l_p, p.h_p), True
        com1 = (ankle1[0] + foot_com[0], ankle1[1] + foot_com[1])
        theta = [{k: v for k, v in t.items() if support == "double" or k != "q_p1"} for t in THETA]
        links = (
            _LinkSpec("root_x", "x", -1, (0.0, 0.0), 0.0, 0.0, (0.0, 0.0), {}),
            _LinkSpec("root_y", "y", 0, (0.0, 0.0), 0.0, 0.0, (0.0, 0.0), {}),
            _LinkSpec("foot1", "rz", 1, (0.0, 0.0), p.m_p, p.I_p, com1, {"q_p1": 1.0} if heel_root else {}),
            _LinkSpec("shin1", "rz", 2, ankle1, p.m1, p.I1, (0.0, p.l1 - p.s1), theta[0]),
            _LinkSpec("thigh1", "rz", 3, (0.0, p.l1), p.m2, p.I2, (0.0, p.l2 - p.s2), theta[1]),
            _LinkSpec("torso", "rz", 4, (0.0, p.l2), p.m5, p.I5, (0.0, p.s5), theta[2]),
            _LinkSpec("thigh2", "rz", 5, (0.0, 0.0), p.m2, p.I2, (0.0, -p.s2), theta[3]),
            _LinkSpec("shin2", "rz", 6, (0.0, -p.l3), p.m1, p.I1, (0.0, -p.s1), theta[4]),
            _LinkSpec("foot2", "rz", 7, (0.0, -p.l4), p.m_p, p.I_p, foot_com, theta[5]),
        )
        held = (0, 1) if heel_root else (0, 1, 2)
        points = {
            "hip": (5, (0.0, 0.0)),
            "knee1": (4, (0.0, 0.0)),
            "knee2": (7, (0.0, 0.0)),
            **_foot_points(p, 2, ankle1, 1),
            **_foot_points(p, 8, (0.0, 0.0), 2),
        }
    else:
        links = (
            _LinkSpec("hip_x", "x", -1, (0.0, 0.0), 0.0, 0.0, (0.0, 0.0), {"x_h": 1.0}),
            _LinkSpec("hip_y", "y", 0, (0.0, 0.0), 0.0, 0.0, (0.0, 0.0), {"y_h": 1.0}),
            _LinkSpec("torso", "rz", 1, (0.0, 0.0), p.m5, p.I5, (0.0, p.s5), {"q5": 1.0}),
            _LinkSpec("thigh1", "rz", 2, (0.0, 0.0), p.m2, p.I2, (0.0, -p.s2), {"q2": 1.0, "q5": -1.0}),
            _LinkSpec("shin1", "rz", 3, (0.0, -p.l2), p.m1, p.I1, (0.0, -p.s1), {"q1": 1.0, "q2": -1.0}),
            _LinkSpec("foot1", "rz", 4, (0.0, -p.l1), p.m_p, p.I_p, foot_com, {"q_p1": 1.0, "q1": -1.0}),
            _LinkSpec("thigh2", "rz", 2, (0.0, 0.0), p.m2, p.I2, (0.0, -p.s2), {"q3": 1.0, "q5": -1.0}),
            _LinkSpec("shin2", "rz", 6, (0.0, -p.l3), p.m1, p.I1, (0.0, -p.s1), {"q4": 1.0, "q3": -1.0}),
            _LinkSpec("foot2", "rz", 7, (0.0, -p.l4), p.m_p, p.I_p, foot_com, {"q_p2": 1.0, "q4": -1.0}),
        )
        base, held = (0.0, 0.0), ()
        points = {
            "hip": (2, (0.0, 0.0)),
            "knee1": (4, (0.0, 0.0)),
            "knee2": (7, (0.0, 0.0)),
            **_foot_points(p, 5, (0.0, 0.0), 1),
            **_foot_points(p, 8, (0.0, 0.0), 2),
        }
    coms = tuple((i, link.com) for i, link in enumerate(links) if link.mass > 0)
    return _Layout(links=links, base=base, held=held, points=points, coms=coms)


def _linear_map(rows: list[dict[str, float]], columns: tuple[str, ...]) -> np.ndarray:
    """The matrix of linear combinations ``rows`` over the named ``columns``."""
    out = np.zeros((len(rows), len(columns)))
    for i, row in enumerate(rows):
        for name, factor in row.items():
            out[i, columns.index(name)] = factor
    return out


@dataclass(frozen=True)
class ContactForces:
    """Joint torques and contact reactions from Exudyn's equations for a given motion.

    Attributes:
        torque: ``(n, 6)`` actuator torques Γ1..Γ6 (N·m); with springs, what the actuators still provide.
        R1: ``(n, 2)`` reaction on foot 1 (N): the flat stance foot in single support (3.11), the heel pivot
            in double support (3.19); zeros when floating.
        M1: ``(n,)`` moment of the ground on foot 1 about the stance ankle (N·m), single support; else zeros.
        R2: ``(n, 2)`` reaction on toe 2 (N) in double support (3.18); zeros otherwise.
        zmp: ``(n,)`` x of the ZMP (m): from the stance ankle in single support (3.14), in the double-support
            frame (origin heel 1) in double support (3.20); NaN when floating or where the normal force is 0.
        base: ``(n, 3)`` floating only: the generalised force the motion asks of the unactuated base
            coordinates (x_h, y_h, q5 rows of the tree), zero for a motion the free robot can perform.
    """

    torque: np.ndarray
    R1: np.ndarray
    M1: np.ndarray
    R2: np.ndarray
    zmp: np.ndarray
    base: np.ndarray


@dataclass(frozen=True)
class SolverSettings:
    """Settings of Exudyn's solver for :meth:`ExudynBiped.simulate`.

    Attributes:
        step: time step h (s).
        method: ``"trapezoidal"``: Exudyn's implicit generalized-α (index 3) on the tree with its contact
            constraints, so reactions are the constraint multipliers; second order. ``"rk44"``: Exudyn's
            explicit RK44 on the 6-coordinate chain rooted at the fixed stance ankle (single support without
            knee lock only); fourth order and faster, the stance reaction then comes from Exudyn's M and f
            of the held tree at each sample (:meth:`ExudynBiped.contact_forces`), not from a multiplier.
        spectral_radius: generalized-α ρ∞; 1 (default) is the trapezoidal Newmark rule (no numerical
            damping, energy-conserving to O(h²)).
        index2: use Exudyn's ``TrapezoidalIndex2`` (velocity-level constraints) instead of index-3 generalized-α.
        newton_relative_tolerance, newton_absolute_tolerance: Newton tolerances of the implicit solver.
    """

    step: float = 1e-3
    method: str = "trapezoidal"
    spectral_radius: float = 1.0
    index2: bool = False
    newton_relative_tolerance: float = 1e-10
    newton_absolute_tolerance: float = 1e-12

    def __post_init__(self) -> None:
        if not (isinstance(self.step, (int, float)) and math.isfinite(self.step) and self.step > 0):
            raise ValueError(f"SolverSettings.step must be a positive number of seconds, got {self.step!r}")
        choice("SolverSettings.method", self.method, ("trapezoidal", "rk44"))
        if not 0.0 <= self.spectral_radius <= 1.0:
            raise ValueError(f"SolverSettings.spectral_radius must be in [0, 1], got {self.spectral_radius!r}")
        for name in ("newton_relative_tolerance", "newton_absolute_tolerance"):
            if not getattr(self, name) > 0:
                raise ValueError(f"SolverSettings.{name} must be positive, got {getattr(self, name)!r}")


#: A torque law: Γ (6,) from time (s) and the state in the multibody coordinates of the model.
TorqueLaw = Callable[[float, np.ndarray, np.ndarray], np.ndarray]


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
        lam: ``(m, n_ae)`` Exudyn's Lagrange multipliers (layout: :meth:`ExudynBiped.multiplier_layout`,
            physical reactions: :meth:`ExudynBiped.reactions`); for RK44 the equivalent multipliers.
        event: name of the event point that ended the phase, or None (duration reached, or not ok).
        status: ``"ok"``, ``"violation"`` (a point went through the ground) or ``"solver_failure"``.
        reason: text for a non-ok status.
        z, dz: ``(m, 9)`` the same samples in tree coordinates.
        contact_event: what ``event`` is when it is not a touchdown: ``"rear_toe"`` or ``"rear_heel"`` (the point
            came back onto the ground before it had left it, ``contacts``) or ``"release"`` (the rear-toe or
            rear-heel contact let go), ``"slide"`` (the held toe's reaction left the friction cone, ``toe_cone``),
            ``"stick"`` (the sliding toe stopped, ``toe_friction``); None otherwise.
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


#: Event refinement: stop when the event point is this close to the ground (m).
EVENT_HEIGHT_TOLERANCE = 1e-12
#: A point of ``events`` counts as having left the ground once this high (m), or once higher than the tangential
#: touchdown's height where that is larger (_PhaseRun.arm_height); before that it may not go down. 0.1 mm, a fifth
#: of the optimiser's clearance margin: a leaving foot that rises less and comes back is a contact of that foot, not
#: a landing (gait 1, and the knee-locked gait-2 optima, leave the ground at 0 m/s and rise µm in the first ms;
#: armed at 1 µm, such a return counted as the next touchdown, a step 1–2 ms long).
EVENT_ARM_HEIGHT = 1e-4
#: Largest tangential-touchdown height (m, exclusive): beyond a centimetre a "touchdown" is no contact.
MAX_TANGENTIAL_TOUCHDOWN = 0.01
#: The sliding toe's stop (``contact_event="stick"``): located inside the step to this slip speed (m/s).
STICK_VELOCITY_TOLERANCE = 1e-9
#: A contact that a phase starts from must hold to this (m, m/s, rad/s), and no point may sink deeper (m).
CONTACT_TOLERANCE = 1e-8
#: The knee latch engages once the stance knee is within this of its latch angle β (rad): an assumption, a tenth of a
#: milliradian, 1/20 of the flat-landing tolerance on the swing foot's angle (cosim.CoSimSettings.knee_latch).
LATCH_TOLERANCE = 1e-4
#: The latch instant is located to this (rad) on the knee angle.
LATCH_LOCATION_TOLERANCE = 1e-9
#: At most this many secant iterations to locate an event inside a step.
EVENT_MAX_ITERATIONS = 60
#: A located event's restarted step shorter than this share of the step h that the solver cannot take (measured: it
#: fails at 9e-16 s, the regula falsi's step when the slip at the last sample is already about 0) is replaced by the
#: bracket's converged end (``_PhaseRun._locate``).
EVENT_MIN_STEP = 1e-6


@dataclass(frozen=True)
class _System:
    """One Exudyn system of a model: the held tree (all supports) or the rooted chain (single support, RK44).

    ``embed`` ``(9, n)`` maps this system's coordinates into the tree coordinates z of the module docstring.
    """

    sc: exu.SystemContainer
    mbs: exu.MainSystem
    tree: int
    node: int
    markers: dict[str, int]
    embed: np.ndarray


class ExudynBiped:
    """The HYDROID biped built in Exudyn for one contact situation.

    Args:
        support: ``"single"`` (stance foot 1 flat, coordinates ``q_ss`` (6)), ``"double"`` (heel 1 pivot,
            toe 2 held, ``q_ds`` (7)) or ``"floating"`` (no contact, general coordinates (9)).
        params: the robot (default :data:`multibody.HYDROID`).
        springs: parallel springs (3.21), realised as Exudyn joint P-control; None for none.
        settings: solver settings for :meth:`simulate`.
        rear_toe: single support only: the rear-toe model, with toe 2 held on the ground as well (the rear-toe
            contact of :mod:`multibody.exudyn_simulation`; a phase ends where the toe's reaction lets go,
            :meth:`simulate`). A separate model, so that the plain single support carries no toe joint.
        toe_slide: with ``rear_toe`` (``rear_heel``): the sliding rear-toe (rear-heel) model. The point is held on
            the ground in y only, and a horizontal Coulomb friction force acts on it (:meth:`simulate`,
            ``toe_friction``).
        rear_heel: single support only: the rear-heel model, its mirror, with heel 2 held on the ground (a leaving
            foot that tipped back onto its heel); not with ``rear_toe``.

    Attributes:
        support, params, springs, settings, rear_toe, toe_slide, rear_heel: as given.
        held_point: the point of foot 2 a ground joint holds: ``"toe2"`` (double support, the rear-toe
            models), ``"heel2"`` (the rear-heel model), None (plain single support, floating).
        rear_contact: one of the single-support models that hold a point of foot 2.
        coordinates: names of the multibody coordinates ``q``.
        S: ``(9, k)`` tree coordinates from multibody coordinates, z = S q.
        P: ``(6, 9)`` relative joint angles (3.28) from tree coordinates, θ = P z.
        mbs: the Exudyn ``MainSystem`` of the held tree; tree, node: its ``ObjectKinematicTree`` and node.

    Dynamics from Exudyn (all vectorised over samples, ``(n, k)`` or ``(k,)``): :meth:`mass_matrix`,
    :meth:`bias_forces` (C q̇ + G), :meth:`generalized_forces`, :meth:`inverse_dynamics` (Γ),
    :meth:`contact_forces` (Γ, reactions, ZMP), :meth:`energy`, :meth:`impact` (floating model);
    kinematics: :meth:`point_positions`, :meth:`point_velocities`, :meth:`point_jacobian`,
    :meth:`general_state`; simulation of one phase: :meth:`simulate`, with :meth:`reactions` to turn its
    multipliers into forces.
    """

    def __init__(
        self,
        support: str = "single",
        params: BipedParameters = HYDROID,
        springs: Springs | None = None,
        settings: SolverSettings | None = None,
        rear_toe: bool = False,
        toe_slide: bool = False,
        rear_heel: bool = False,
    ) -> None:
        self.support = choice("support", support, SUPPORTS)
        if rear_toe and self.support != "single":
            raise ValueError("rear_toe: the rear-toe contact belongs to the single-support model")
        if rear_heel and (self.support != "single" or rear_toe):
            raise ValueError("rear_heel: the rear-heel contact belongs to the single-support model, without rear_toe")
        if toe_slide and not (rear_toe or rear_heel):
            raise ValueError("toe_slide: only the rear-toe and rear-heel models have a point that slides")
        self.rear_toe = bool(rear_toe)
        self.rear_heel = bool(rear_heel)
        self.rear_contact = self.rear_toe or self.rear_heel
        self.held_point: str | None = (
            "toe2" if (self.support == "double" or self.rear_toe) else "heel2" if self.rear_heel else None
        )
        self.toe_slide = bool(toe_slide)
        if not isinstance(params, BipedParameters):
            raise ValueError(f"params must be a BipedParameters, got {type(params).__name__}")
        if springs is not None and not isinstance(springs, Springs):
            raise ValueError(f"springs must be a multibody.Springs or None, got {type(springs).__name__}")
        if settings is None:
            settings = SolverSettings()
        if not isinstance(settings, SolverSettings):
            raise ValueError(f"settings must be a SolverSettings or None, got {type(settings).__name__}")
        self.params, self.springs, self.settings = params, springs, settings
        self.coordinates = COORDINATES[self.support]
        self._layout = _layout(params, self.support)
        links = self._layout.links
        self.S = _linear_map([link.coordinate for link in links], self.coordinates)
        # θ = Θ q; P solves P S = Θ on the joint rows (exact: P is a signed selection).
        theta_q = _linear_map([{k: v for k, v in t.items() if k in self.coordinates} for t in THETA], self.coordinates)
        self.P = np.rint(theta_q @ np.linalg.pinv(self.S))
        if not np.allclose(self.P @ self.S, theta_q, atol=1e-12):
            raise RuntimeError("internal: the joint angles are not a selection of the tree coordinates")
        self._q_from_z = np.linalg.pinv(self.S)  # left inverse on z = S q (S has full column rank)
        self.n_q, self.n_z = len(self.coordinates), len(links)
        self._build()

    # ------------------------------------------------------------------ build
    def _create_tree(self, mbs: exu.MainSystem, first: int) -> tuple[int, int, dict[str, int]]:
        """Add the tree of links ``first..8`` to ``mbs`` (based at the layout's base): tree, node, point markers.

        ``first = 0`` is the whole tree; ``first = 3`` (single support) drops the held root joints, leaving the
        6-coordinate chain rooted at the fixed stance ankle, for Exudyn's explicit solvers.
        """
        p, lay = self.params, self._layout
        joint_types = {"x": exu.JointType.PrismaticX, "y": exu.JointType.PrismaticY, "rz": exu.JointType.RevoluteZ}
        stiffness = np.zeros(self.n_z)
        offset = np.zeros(self.n_z)
        if self.springs is not None:
            # Joint i has coordinate z_j = s θ_i (s = ±1): U = ½ K (θ − θ0)² gives P-control K (s θ0 − z_j).
            for i in range(N_JOINTS):
                j = int(np.flatnonzero(self.P[i])[0])
                stiffness[j] = self.springs.K[i]
                offset[j] = self.P[i, j] * self.springs.theta0[i]
        tree_links = []
        for j, link in enumerate(lay.links[first:], start=first):
            ht = np.eye(4)
            ht[0, 3], ht[1, 3] = link.offset
            inertia = RigidBodyInertia(
                mass=link.mass,
                inertiaTensor=np.eye(3) * link.inertia,
                com=[link.com[0], link.com[1], 0.0],
                inertiaTensorAtCOM=True,
            )
            tree_links.append(
                TreeLink(
                    inertia,
                    jointType=joint_types[link.joint],
                    jointHT=ht,
                    parent=max(link.parent - first, -1),
                    # Always a PD term (P = the spring or 0, D = 0): its D part is the co-simulation's interface
                    # damper (_PhaseRun, ``joint_damping``), set per step; with P = D = 0 it adds nothing.
                    PDcontrol=(float(stiffness[j]), 0.0),
                    graphicsDataList=[],
                )
            )
        n = len(tree_links)
        tree = mbs.CreateKinematicTree(
            listOfTreeLinks=tree_links,
            gravity=[0.0, -p.g, 0.0],
            baseOffset=[lay.base[0], lay.base[1], 0.0],
            jointForceVector=np.zeros(n),
            jointPositionOffsetVector=offset[first:],
            jointVelocityOffsetVector=np.zeros(n),
            show=False,
        )
        node = mbs.GetObject(tree)["nodeNumber"]
        markers = {
            name: mbs.AddMarker(
                MarkerKinematicTreeRigid(objectNumber=tree, linkNumber=link - first, localPosition=[x, y, 0.0])
            )
            for name, (link, (x, y)) in lay.points.items()
            if link >= first
        }
        return tree, node, markers

    def _build(self) -> None:
        lay = self._layout
        self.sc = exu.SystemContainer()
        self.mbs = mbs = self.sc.AddSystem()
        self.tree, self.node, self._markers = self._create_tree(mbs, 0)
        self._com_markers = [
            mbs.AddMarker(MarkerKinematicTreeRigid(objectNumber=self.tree, linkNumber=i, localPosition=[x, y, 0.0]))
            for i, (x, y) in lay.coms
        ]
        self._com_masses = np.array([lay.links[i].mass for i, _ in lay.coms])
        ground_node = mbs.AddNode(NodePointGround())
        ground_coordinate = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=ground_node, coordinate=0))
        self._held = []
        for j in lay.held:
            marker = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=self.node, coordinate=j))
            self._held.append(mbs.AddObject(CoordinateConstraint(markerNumbers=[ground_coordinate, marker])))
        self._toe = None  # the ground joint of held_point (toe 2, or heel 2 in the rear-heel model)
        if self.held_point is not None:
            # Only the models that hold a point of foot 2 have the joint: an inactive one still costs the implicit
            # solver (measured: 239 against 111 µs per single-support step of the co-simulation benchmark's plant).
            ground = mbs.AddObject(ObjectGround())
            self._toe_ground = mbs.AddMarker(MarkerBodyPosition(bodyNumber=ground, localPosition=[0.0, 0.0, 0.0]))
            axes = [0, 1, 0] if self.toe_slide else [1, 1, 0]  # sliding: the ground holds the toe's height only
            self._toe = mbs.AddObject(
                SphericalJoint(markerNumbers=[self._toe_ground, self._markers[self.held_point]], constrainedAxes=axes)
            )
        #: the sliding toe's friction force, set per step (_PhaseRun); None in the other models
        self._toe_load = (
            mbs.AddLoad(LoadForceVector(markerNumber=self._markers[str(self.held_point)], loadVector=[0.0, 0.0, 0.0]))
            if self.toe_slide
            else None
        )
        # Knee lock (stance knee θ2), inactive unless a phase asks for it.
        self._knee = None
        if self.support != "floating":
            knee_coordinate = int(np.flatnonzero(self.P[1])[0])
            marker = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=self.node, coordinate=knee_coordinate))
            self._knee = mbs.AddObject(
                CoordinateConstraint(markerNumbers=[ground_coordinate, marker], activeConnector=False)
            )
        mbs.Assemble()
        self._rooted: _System | None = None
        if self.support == "single":
            rooted_sc = exu.SystemContainer()
            rooted_mbs = rooted_sc.AddSystem()
            tree, node, markers = self._create_tree(rooted_mbs, len(lay.held))
            rooted_mbs.Assemble()
            self._rooted = _System(rooted_sc, rooted_mbs, tree, node, markers, np.eye(self.n_z)[:, len(lay.held) :])
        self._main = _System(self.sc, mbs, self.tree, self.node, self._markers, np.eye(self.n_z))
        self._query = exu.MainSolverImplicitSecondOrder()
        self._query_settings = self._simulation_settings(end_time=0.0, steps=1, implicit=True)
        self._query.InitializeSolver(mbs, self._query_settings)
        self._query_ready = True

    def _simulation_settings(self, end_time: float, steps: int, implicit: bool = False) -> exu.SimulationSettings:
        """Exudyn settings for a run of ``steps`` fixed steps to ``end_time``, quiet and writing no files."""
        s = self.settings
        ss = exu.SimulationSettings()
        ti = ss.timeIntegration
        ti.endTime = end_time
        ti.numberOfSteps = max(int(steps), 1)
        ti.verboseMode = 0
        ti.generalizedAlpha.spectralRadius = s.spectral_radius
        ti.generalizedAlpha.computeInitialAccelerations = True
        ti.generalizedAlpha.useIndex2Constraints = s.index2
        ti.generalizedAlpha.useNewmark = s.index2
        ti.newton.relativeTolerance = s.newton_relative_tolerance
        ti.newton.absoluteTolerance = s.newton_absolute_tolerance
        ti.automaticStepSize = False
        ti.adaptiveStep = False
        ti.explicit.computeEndOfStepAccelerations = True
        rk44 = s.method == "rk44" and not implicit
        ti.solverType = exu.DynamicSolverType.RK44 if rk44 else exu.DynamicSolverType.GeneralizedAlpha
        ss.solution.file.write = False  # no solution/ folder in the working directory
        ss.solution.file.writeInitialValues = False
        ss.solution.sensors.active = False
        ss.show.statistics = False
        ss.show.computationTime = False
        ss.show.globalTimers = False
        return ss

    # ------------------------------------------------------------ coordinates
    def _q(self, name: str, value: object) -> tuple[np.ndarray, bool]:
        return as_samples(name, value, self.n_q)

    def _states(self, **arrays: object) -> tuple[list[np.ndarray], bool]:
        checked = {k: self._q(k, v) for k, v in arrays.items()}
        same_length(**{k: v[0] for k, v in checked.items()})
        return [v[0] for v in checked.values()], all(v[1] for v in checked.values())

    def tree_coordinates(self, q: object) -> np.ndarray:
        """Exudyn tree coordinates z = S q, ``(n, k) → (n, 9)`` (module docstring)."""
        (qa,), single = self._states(q=q)
        z = qa @ self.S.T
        return z[0] if single else z

    def from_tree_coordinates(self, z: object) -> np.ndarray:
        """Multibody coordinates from tree coordinates, ``(n, 9) → (n, k)``; the held root coordinates are dropped."""
        za, single = as_samples("z", z, self.n_z)
        q = za @ self._q_from_z.T
        return q[0] if single else q

    def joint_angles(self, q: object) -> np.ndarray:
        """Relative joint angles θ1..θ6 (3.28), ``(n, k) → (n, 6)``, through the tree: θ = P S q."""
        (qa,), single = self._states(q=q)
        th = qa @ (self.P @ self.S).T
        return th[0] if single else th

    # ------------------------------------------------------------ Exudyn queries
    def _set_state(self, z: np.ndarray, dz: np.ndarray) -> None:
        sd = self.mbs.systemData
        sd.SetODE2Coordinates(z, configuration=exu.ConfigurationType.Current)
        sd.SetODE2Coordinates_t(dz, configuration=exu.ConfigurationType.Current)

    def _ensure_query(self) -> None:
        if not self._query_ready:
            self.mbs.SetObjectParameter(self.tree, "jointForceVector", np.zeros(self.n_z))
            self.mbs.SetObjectParameter(self.tree, "forceUserFunction", 0)
            self.mbs.Assemble()
            self._query.InitializeSolver(self.mbs, self._query_settings)
            self._query_ready = True

    def _mass_and_force(self, z: np.ndarray, dz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Exudyn's M(z) ``(9, 9)`` and f(z, ż) ``(9,)`` (no applied torques)."""
        self._set_state(z, dz)
        self._query.ComputeMassMatrix(self.mbs)
        mass = np.array(self._query.GetSystemMassMatrix())
        self._query.ComputeODE2RHS(self.mbs)
        force = np.array(self._query.GetSystemResidual())[: self.n_z]
        return mass, force

    def _tree_terms(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self._ensure_query()
        z, dz = q @ self.S.T, dq @ self.S.T
        n = q.shape[0]
        mass = np.empty((n, self.n_z, self.n_z))
        force = np.empty((n, self.n_z))
        for i in range(n):
            mass[i], force[i] = self._mass_and_force(z[i], dz[i])
        return mass, force

    def tree_mass_matrix(self, q: object) -> np.ndarray:
        """Exudyn's mass matrix in tree coordinates ``(n, 9, 9)`` at z = S q."""
        (qa,), single = self._states(q=q)
        mass, _ = self._tree_terms(qa, np.zeros_like(qa))
        return mass[0] if single else mass

    def mass_matrix(self, q: object) -> np.ndarray:
        """A(q) = Sᵀ M(S q) S in the multibody coordinates, ``(n, k) → (n, k, k)`` (compare (3.25))."""
        (qa,), single = self._states(q=q)
        mass, _ = self._tree_terms(qa, np.zeros_like(qa))
        out = np.einsum("ai,nab,bj->nij", self.S, mass, self.S)
        return out[0] if single else out

    def bias_forces(self, q: object, dq: object) -> np.ndarray:
        """C(q, q̇) q̇ + G(q) (+ spring forces B K (θ − θ0)) = −Sᵀ f, ``(n, k)`` (compare (3.9)'s left-hand side)."""
        (qa, dqa), single = self._states(q=q, dq=dq)
        _, force = self._tree_terms(qa, dqa)
        out = -force @ self.S
        return out[0] if single else out

    def generalized_forces(self, q: object, dq: object, ddq: object) -> np.ndarray:
        """Sᵀ (M S q̈ − f) = A q̈ + C q̇ + G (+ springs), ``(n, k)``: what the joints and contacts must supply."""
        (qa, dqa, ddqa), single = self._states(q=q, dq=dq, ddq=ddq)
        mass, force = self._tree_terms(qa, dqa)
        residual = np.einsum("nab,nb->na", mass, ddqa @ self.S.T) - force
        out = residual @ self.S
        return out[0] if single else out

    def point_positions(self, q: object, points: tuple[str, ...] = POINTS) -> dict[str, np.ndarray]:
        """World positions of named points from Exudyn's tree kinematics, ``{name: (n, 2)}``."""
        for name in points:
            choice("points", name, POINTS)
        (qa,), single = self._states(q=q)
        z = qa @ self.S.T
        out = {name: np.empty((qa.shape[0], 2)) for name in points}
        for i in range(qa.shape[0]):
            self._set_state(z[i], np.zeros(self.n_z))
            for name in points:
                out[name][i] = self._marker(name, exu.OutputVariableType.Position)
        return {k: (v[0] if single else v) for k, v in out.items()}

    def general_state(self, q: object, dq: object) -> tuple[np.ndarray, np.ndarray]:
        """General coordinates and rates ``(n, 9)`` in this model's world frame.

        The absolute angles are the model's coordinates (q_p1 = 0 in single support); the hip position
        and velocity come from Exudyn's kinematics of the tree (the torso joint).
        """
        (qa, dqa), single = self._states(q=q, dq=dq)
        n = qa.shape[0]
        qg, dqg = np.zeros((n, 9)), np.zeros((n, 9))
        for j, name in enumerate(GENERAL_COORDINATES[:7]):
            if name in self.coordinates:
                qg[:, j] = qa[:, self.coordinates.index(name)]
                dqg[:, j] = dqa[:, self.coordinates.index(name)]
        z, dz = qa @ self.S.T, dqa @ self.S.T
        for i in range(n):
            self._set_state(z[i], dz[i])
            qg[i, 7:] = self._marker("hip", exu.OutputVariableType.Position)
            dqg[i, 7:] = self._marker("hip", exu.OutputVariableType.Velocity)
        return (qg[0], dqg[0]) if single else (qg, dqg)

    def point_velocities(self, q: object, dq: object, points: tuple[str, ...] = POINTS) -> dict[str, np.ndarray]:
        """World velocities of named points from Exudyn's tree kinematics, ``{name: (n, 2)}``."""
        for name in points:
            choice("points", name, POINTS)
        (qa, dqa), single = self._states(q=q, dq=dq)
        z, dz = qa @ self.S.T, dqa @ self.S.T
        out = {name: np.empty((qa.shape[0], 2)) for name in points}
        for i in range(qa.shape[0]):
            self._set_state(z[i], dz[i])
            for name in points:
                out[name][i] = self._marker(name, exu.OutputVariableType.Velocity)
        return {k: (v[0] if single else v) for k, v in out.items()}

    def kinetic_energy(self, q: object, dq: object) -> np.ndarray:
        """½ q̇ᵀ A q̇ ``(n,)`` (J) with Exudyn's mass matrix, (3.3)."""
        (qa, dqa), single = self._states(q=q, dq=dq)
        out = 0.5 * np.einsum("ni,nij,nj->n", dqa, self.mass_matrix(qa), dqa)
        return out[0] if single else out

    def _marker(self, name: str, kind: exu.OutputVariableType) -> np.ndarray:
        return np.asarray(self.mbs.GetMarkerOutput(self._markers[name], kind, exu.ConfigurationType.Current))[:2]

    def _tree_jacobian(self, rows: list[tuple[str, str]]) -> np.ndarray:
        """Jacobian ``(len(rows), 9)`` in tree coordinates at the current configuration.

        rows: ``(point, "x"|"y")`` for a point velocity component, or ``(link name, "angle")`` for a
        link's angular velocity; each column is Exudyn's output velocity for a unit ż.
        """
        sd = self.mbs.systemData
        jac = np.empty((len(rows), self.n_z))
        for j in range(self.n_z):
            unit = np.zeros(self.n_z)
            unit[j] = 1.0
            sd.SetODE2Coordinates_t(unit, configuration=exu.ConfigurationType.Current)
            for r, (what, comp) in enumerate(rows):
                if comp == "angle":
                    link = [lk.name for lk in self._layout.links].index(what)
                    marker = self._com_marker_of(link)
                    jac[r, j] = self.mbs.GetMarkerOutput(
                        marker, exu.OutputVariableType.AngularVelocity, exu.ConfigurationType.Current
                    )[2]
                else:
                    v = self._marker(what, exu.OutputVariableType.Velocity)
                    jac[r, j] = v[0] if comp == "x" else v[1]
        return jac

    def _com_marker_of(self, link: int) -> int:
        for marker, (i, _) in zip(self._com_markers, self._layout.coms, strict=True):
            if i == link:
                return marker
        raise ValueError(f"link {link} has no body")

    def point_jacobian(self, q: object, point: str) -> np.ndarray:
        """Jacobian ``(n, 2, k)`` of a named point in the multibody coordinates, from Exudyn's kinematics."""
        choice("point", point, POINTS)
        (qa,), single = self._states(q=q)
        z = qa @ self.S.T
        out = np.empty((qa.shape[0], 2, self.n_q))
        for i in range(qa.shape[0]):
            self._set_state(z[i], np.zeros(self.n_z))
            out[i] = self._tree_jacobian([(point, "x"), (point, "y")]) @ self.S
        return out[0] if single else out

    # --------------------------------------------------------- inverse dynamics
    def contact_forces(self, q: object, dq: object, ddq: object, R2x: object | None = None) -> ContactForces:
        """Joint torques and contact reactions for a given motion, from Exudyn's M and f.

        With r = M(z) z̈ − f(z, ż) in tree coordinates (z = S q, ż = S q̇, z̈ = S q̈):

        * single support (3.9), (3.11), (3.14): Γ = r on the θ rows; (R1x, R1y, M1) = r on the held
          root rows (the constraint forces on the foot); ZMP = (M1 − h_p R1x) / R1y from the ankle.
        * double support (3.15)–(3.20): the toe force R2 enters through Exudyn's toe Jacobian J
          (2 × 9): r = Pᵀ Γ + [R1; 0] + Jᵀ R2. The φ1 row (no actuator) gives R2y for the given
          R2x, the θ rows Γ = E + F R2x; R2x = None chooses it as the analytic model does
          (annex D, :func:`multibody.support_dynamics.optimal_r2x` on Exudyn's E, F).
        * floating: Γ from the joint rows, the base rows in ``base``.

        Args:
            q, dq, ddq: ``(n, k)`` or ``(k,)`` in the model's coordinates.
            R2x: double support only: rear-toe horizontal reaction (N), scalar or ``(n,)``.
        """
        (qa, dqa, ddqa), single = self._states(q=q, dq=dq, ddq=ddq)
        n = qa.shape[0]
        if R2x is not None and self.support != "double":
            raise ValueError("R2x: only the double-support model has a rear-toe reaction")
        r2x = None
        if R2x is not None:
            r2x = np.asarray(R2x, dtype=float).reshape(-1)
            if r2x.size not in (1, n):
                raise ValueError(f"R2x: expected a scalar or {n} values (one per sample), got {r2x.size}")
            if not np.all(np.isfinite(r2x)):
                raise ValueError("R2x: non-finite value")
            r2x = np.broadcast_to(r2x, (n,)).copy()
        mass, force = self._tree_terms(qa, dqa)
        r = np.einsum("nab,nb->na", mass, ddqa @ self.S.T) - force
        zeros2 = np.zeros((n, 2))
        p = self.params
        if self.support == "single":
            torque = r @ self.P.T
            R1, M1 = r[:, 0:2], r[:, 2]
            with np.errstate(divide="ignore", invalid="ignore"):
                zmp = (M1 - p.h_p * R1[:, 0]) / R1[:, 1]
            out = ContactForces(torque, R1, M1, zeros2, zmp, np.zeros((n, 3)))
        elif self.support == "double":
            out = self._double_support_forces(qa, r, r2x)
        else:
            torque = r @ self.P.T
            out = ContactForces(torque, zeros2, np.zeros(n), zeros2, np.full(n, np.nan), r[:, 0:3])
        if single:
            return ContactForces(*(getattr(out, f)[0] for f in ContactForces.__dataclass_fields__))
        return out

    def _double_support_forces(self, q: np.ndarray, r: np.ndarray, r2x: np.ndarray | None) -> ContactForces:
        n = q.shape[0]
        z = q @ self.S.T
        toe_x = np.empty(n)
        e_gamma, f_gamma = np.empty((n, 6)), np.empty((n, 6))
        m2y, n_y = np.empty(n), np.empty(n)
        phi = 2  # the foot-1 rotation about the heel
        for i in range(n):
            self._set_state(z[i], np.zeros(self.n_z))
            jac = self._tree_jacobian([("toe2", "x"), ("toe2", "y")])  # (2, 9)
            toe_x[i] = self._marker("toe2", exu.OutputVariableType.Position)[0]
            # φ row: r_φ = J_φx R2x + J_φy R2y  →  R2y = M2y + N_y R2x.
            m2y[i] = r[i, phi] / jac[1, phi]
            n_y[i] = -jac[0, phi] / jac[1, phi]
            # θ rows: Γ = r_θ − J_θᵀ R2 = E + F R2x.
            j_theta = jac @ self.P.T  # (2, 6)
            e_gamma[i] = r[i] @ self.P.T - j_theta[1] * m2y[i]
            f_gamma[i] = -j_theta[0] - j_theta[1] * n_y[i]
        total = r[:, 0:2]  # the x, y rows carry R1 + R2 (both points move with the base)
        if r2x is None:
            r2x, _ = optimal_r2x(e_gamma, f_gamma, m2y, n_y, total[:, 0], total[:, 1], self.params.mu)
        torque = e_gamma + f_gamma * r2x[:, None]
        R2 = np.stack([r2x, m2y + n_y * r2x], axis=1)
        R1 = total - R2
        with np.errstate(divide="ignore", invalid="ignore"):
            zmp = (0.0 * R1[:, 1] + toe_x * R2[:, 1]) / (R1[:, 1] + R2[:, 1])
        return ContactForces(torque, R1, np.zeros(n), R2, zmp, np.zeros((n, 3)))

    def inverse_dynamics(self, q: object, dq: object, ddq: object, R2x: object | None = None) -> np.ndarray:
        """Actuator torques Γ1..Γ6 ``(n, 6)`` for a motion, from Exudyn's M and f (see :meth:`contact_forces`)."""
        return self.contact_forces(q, dq, ddq, R2x).torque

    # ------------------------------------------------------------- simulation
    def multiplier_layout(self) -> dict[str, np.ndarray]:
        """Indices into Exudyn's AE coordinates (the Lagrange multipliers λ) of each constraint.

        Keys: ``"foot"`` (single: the x, y, φ1 root constraints), ``"heel"`` (double: x, y), ``"toe"``
        (the toe joint's x, y, z rows, z inactive: double support and the rear-toe model), ``"rear_heel"`` (the
        rear-heel model's heel joint, the same rows) and ``"knee"`` (the stance-knee lock).
        """
        sd = self.mbs.systemData
        out: dict[str, np.ndarray] = {}
        if self._held:
            key = "foot" if self.support == "single" else "heel"
            out[key] = np.array([sd.GetObjectLTGAE(c)[0] for c in self._held])
        if self._toe is not None:
            out["rear_heel" if self.rear_heel else "toe"] = np.array(sd.GetObjectLTGAE(self._toe))
        if self._knee is not None:
            out["knee"] = np.array(sd.GetObjectLTGAE(self._knee))
        return out

    def reactions(self, lam: np.ndarray) -> dict[str, np.ndarray]:
        """Contact reactions from Exudyn's multipliers λ ``(m, n_ae)`` (rows of :attr:`PhaseRecord.lam`).

        Exudyn's equations are M z̈ = f − C_zᵀ λ, so the force a constraint exerts on its coordinates is −C_zᵀ λ:

        * single: ``R1 (m, 2)`` ground reaction on foot 1, ``M1 (m,)`` its moment about the stance ankle, and for
          the rear-toe (rear-heel) model ``R2 (m, 2)`` on toe 2 (heel 2);
        * double: ``R1 (m, 2)`` on heel 1 and ``R2 (m, 2)`` on toe 2;
        * ``knee (m,)``: the torque the lock applies to the stance knee θ2 (0 when unlocked).
        """
        lam = np.atleast_2d(np.asarray(lam, dtype=float))
        idx = self.multiplier_layout()
        out: dict[str, np.ndarray] = {}
        if "foot" in idx:
            out["R1"] = -lam[:, idx["foot"][:2]]
            out["M1"] = -lam[:, idx["foot"][2]]
        if "heel" in idx:
            out["R1"] = -lam[:, idx["heel"]]
        for key in ("toe", "rear_heel"):
            if key in idx:
                out["R2"] = -lam[:, idx[key][:2]]
        if "knee" in idx:
            out["knee"] = -lam[:, idx["knee"][0]]
        return out

    def simulate(
        self,
        q0: object,
        dq0: object,
        duration: float,
        torque: TorqueLaw | None = None,
        sampling: str = "continuous",
        t0: float = 0.0,
        events: tuple[str, ...] = (),
        watch: tuple[str, ...] = (),
        knee_lock: bool = False,
        ground_check: bool = True,
        tangential_touchdown: float = 0.0,
        contacts: tuple[str, ...] = (),
        toe_cone: float | None = None,
        toe_friction: tuple[float, float] | None = None,
        latch: tuple[float, float, float] | None = None,
    ) -> PhaseRecord:
        """Integrate one contact phase with Exudyn's implicit solver from (q0, q̇0) for ``duration`` or until an event.

        Args:
            q0, dq0: ``(k,)`` initial state in the model's coordinates. Double support: toe 2 must be on the
                ground and at rest; its ground point is placed under it. Knee lock: θ̇2 must be 0.
            duration: longest phase duration (s); the phase runs whole steps of ``settings.step``.
            torque: the torque law ``torque(t, q, dq) -> (6,)`` (N·m, absolute time t = t0 + local time);
                None for a passive robot.
            sampling: ``"continuous"``: the law is Exudyn's ``forceUserFunction`` of the tree, called at every
                evaluation of the equations (the implicit solver sees Γ(t, q, q̇) itself);
                ``"step"``: a per-step hook, called once per step at the *start* of the step (time t − h: Exudyn's
                ``PreStepUserFunction`` receives the end-of-step time) and held over the step, as a
                co-simulation master does with an FMU. It is called exactly once per step actually taken
                and never during the event search; the step that ends at an event is shorter than h.
                The continuous law, in contrast, must be a pure function of (t, q, q̇): Exudyn calls it at
                every evaluation, including the trial steps of the event search.
            t0: absolute time of the phase start (s).
            events: points whose downward arrival at the ground (y from > 0 to ≤ 0) ends the phase; the
                instant is located inside the step by secant iteration to |y| ≤ 1e-12 m.
            watch: points that must not reach the ground: arriving there ends the phase with a violation.
            knee_lock: hold the stance knee θ2 at its initial angle by a coordinate constraint; Γ2 is then 0
                (the lock, not the actuator, carries the knee torque; model.md §3).
            ground_check: report points of ``events`` that sink without having left the ground and ``watch``
                points that reach it (below); False disables both (events still end the phase).
            tangential_touchdown: 0: an event point must cross y = 0. h > 0 (m): also a point of ``events`` that
                comes down to within h of the ground and turns up again there ends the phase, at the sample of
                its lowest height (no secant refinement). This is the zero-velocity landing of gait 1 and of
                gait 3's heel (model.md §4–§5): the foot meets the ground tangentially, and with any tracking
                error it can pass just above it and never cross y = 0. The caller puts it on the ground.
            contacts: points of ``events`` (``"toe2"``, ``"heel2"``) for which going below the ground before
                having left it is a contact, not a violation: the phase ends where the point reaches y = 0
                (``contact_event="rear_toe"`` or ``"rear_heel"``), located as an event, or at the last sample if
                that one is already within :data:`CONTACT_TOLERANCE` below the ground.
            toe_cone: the rear-toe or rear-heel model (point held in x and y): μ; the phase also ends at the first
                sample whose held point's reaction leaves the friction cone, |R2x| > μ R2y with R2y > 0
                (``contact_event="slide"``): from there the toe slides (a heel's slip is the caller's violation).
                None: no such end (the caller checks the cone).
            toe_friction: the sliding rear-toe model (``toe_slide``), required there: ``(c, N0)``. Over each step the
                horizontal force c·R2y acts on toe 2, with R2y the normal reaction at the step's start (N0 at the
                phase start; c = ±μ, signed against the slip, so the toe slides towards −sign(c)). The phase ends
                where the toe no longer moves that way, c·ẋ_toe ≥ 0 (``contact_event="stick"``), located inside the
                step by secant iteration to |ẋ_toe| ≤ :data:`STICK_VELOCITY_TOLERANCE` (at the sample if it did not
                slide at the sample before), or at the first sample where R2y ≤ 0 (``"release"``). The force is
                recorded per sample (:attr:`PhaseRecord.toe_force`). Why the stop is located: the slip passes
                through zero within a step, and a stop taken at the sample leaves the toe the speed it reached past
                zero, which the rear-toe impact that holds it again then removes with an impulse (measured: 0.15 N·s
                against a 0.06 N·s normal one, outside the friction cone, in a chapter-5 gait-1 walk).
            latch: single support with the stance knee free (``knee_lock`` False): ``(β, side, deadline)``. The phase
                also ends where the stance knee θ2, coming from the ``side`` (+1: θ2 < β) of its latch angle β, gets
                within :data:`LATCH_TOLERANCE` of it (``contact_event="latch"``, event ``"knee"``), located inside the
                step by secant iteration; or at the first sample at or after the absolute time ``deadline`` (at the
                sample), or at the first sample if it is already there. The caller then engages the knee lock with
                its impact (:mod:`multibody.exudyn_simulation`, "Knee latch").

        The rear-toe model (``ExudynBiped("single", rear_toe=True)``) holds toe 2 on the ground where it is (it must
        be there and at rest), foot 2 free to turn about it: the rear-toe contact of a leaving foot that came back
        onto its toe (:mod:`multibody.exudyn_simulation`). Its phase ends at the first sample where the toe's normal
        reaction R2y is ≤ 0 (``contact_event="release"``). That instant is not located inside the step: with the
        step sampling the reaction jumps where the held torque does, at the samples, and the index-3 multiplier of
        a restarted step of length τ is not a reaction as τ → 0 (it grows as 1/τ with the rounding error of the
        held velocity; measured −3.9e3 N at τ = 3e-10 s where the step's is −0.7 N). The contact holds the toe for
        at most that last step, with a pull of the size of the jump. The rear-heel model
        (``ExudynBiped("single", rear_heel=True)``) does the same with heel 2.

        Returns:
            A :class:`PhaseRecord`: every step plus the event state. A point of ``events`` that starts on the
            ground and goes down without having left it, or a ``watch`` point that reaches the ground, gives
            ``status="violation"``; a failing Newton iteration gives ``status="solver_failure"``.
        """
        (q0a, dq0a), _ = self._states(q0=q0, dq0=dq0)
        q0a, dq0a = q0a[0], dq0a[0]
        if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
            raise ValueError(f"duration must be a positive number of seconds, got {duration!r}")
        if not (isinstance(t0, (int, float)) and math.isfinite(t0)):
            raise ValueError(f"t0 must be a finite time in s, got {t0!r}")
        sampling = choice("sampling", sampling, ("continuous", "step"))
        if torque is not None and not callable(torque):
            raise ValueError(f"torque must be a callable torque(t, q, dq) -> (6,) or None, got {type(torque).__name__}")
        for name in (*events, *watch):
            choice("events/watch point", name, POINTS)
        if latch is not None:
            if self.support != "single" or knee_lock:
                raise ValueError("latch: single support with the stance knee free (knee_lock=False) only")
            if not (len(latch) == 3 and all(math.isfinite(float(v)) for v in latch) and abs(latch[1]) == 1.0):
                raise ValueError(f"latch: (β (rad), side ±1, deadline (s)), finite; got {latch!r}")
        if knee_lock and self.support == "floating":
            raise ValueError("knee_lock: the floating model has no stance knee to lock")
        if not set(contacts) <= {"toe2", "heel2"} or not set(contacts) <= set(events):
            raise ValueError(f"contacts: only 'toe2' and 'heel2', as events, can start a contact; got {contacts}")
        if toe_cone is not None and not (
            self.rear_contact and not self.toe_slide and isinstance(toe_cone, (int, float)) and toe_cone > 0
        ):
            raise ValueError(f"toe_cone: a friction coefficient > 0 for the held rear-toe model, got {toe_cone!r}")
        if self.toe_slide != (toe_friction is not None):
            raise ValueError("toe_friction: (c, N0) is required by the sliding rear-toe model and only there")
        if toe_friction is not None:
            c, n0 = (float(v) for v in toe_friction)
            if not (math.isfinite(c) and c != 0.0 and math.isfinite(n0) and n0 >= 0.0):
                raise ValueError(f"toe_friction: (c ≠ 0, N0 ≥ 0) finite, got {toe_friction!r}")
        if self.settings.method == "rk44" and (self.support != "single" or knee_lock or self.rear_contact):
            raise ValueError(
                "settings: method 'rk44' integrates the unconstrained single-support chain; "
                "double support, the knee lock and the rear-toe contact need method 'trapezoidal'"
            )
        z0, dz0 = self.S @ q0a, self.S @ dq0a
        self._check_contact(z0, dz0, knee_lock)
        watched = tuple(watch) if ground_check else ()
        if not (
            isinstance(tangential_touchdown, (int, float)) and 0.0 <= tangential_touchdown < MAX_TANGENTIAL_TOUCHDOWN
        ):
            raise ValueError(
                f"tangential_touchdown must be a height in [0, {MAX_TANGENTIAL_TOUCHDOWN:g}) m, "
                f"got {tangential_touchdown!r}"
            )
        run = _PhaseRun(
            self,
            torque,
            sampling,
            float(t0),
            tuple(events),
            watched,
            knee_lock,
            bool(ground_check),
            float(tangential_touchdown),
            tuple(contacts),
            toe_cone,
            toe_friction,
            latch,
        )
        embed = run.sys.embed.T  # tree coordinates → coordinates of the integrated system
        return run.execute(embed @ z0, embed @ dz0, float(duration))

    def _equivalent_multipliers(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        """Single support, RK44: the multipliers the held tree's constraints would carry for (q, q̇, q̈).

        λ_foot = −(M S q̈ − f)[root rows] from Exudyn's M and f of the held tree (:meth:`contact_forces`);
        the knee lock is inactive (0). Same layout as the implicit run's AE coordinates.
        """
        layout = self.multiplier_layout()
        lam = np.zeros((q.shape[0], 1 + max(int(np.max(v)) for v in layout.values())))
        forces = self.contact_forces(q, dq, ddq)
        lam[:, layout["foot"]] = -np.column_stack([forces.R1, forces.M1])
        return lam

    def toe_ground_x(self) -> float:
        """x of the ground point that holds toe 2 (heel 2) in the current/last phase (m): double support (origin heel
        1), or the rear-toe (rear-heel) contact's single support (origin below the stance ankle)."""
        if self._toe is None:
            raise ValueError("toe_ground_x: only the double-support, rear-toe and rear-heel models hold a point")
        return float(self.mbs.GetMarkerParameter(self._toe_ground, "localPosition")[0])

    def _check_contact(self, z0: np.ndarray, dz0: np.ndarray, knee_lock: bool) -> None:
        """Place the held point's ground point and the knee lock for a phase starting at (z0, ż0)."""
        self._set_state(z0, dz0)
        if self._toe is not None:
            where = (
                "in double support"
                if self.support == "double"
                else "for the rear-heel contact"
                if self.rear_heel
                else "for the rear-toe contact"
            )
            point = str(self.held_point)
            name = f"{point[:-1]} 2"
            pos = self._marker(point, exu.OutputVariableType.Position)
            vel = self._marker(point, exu.OutputVariableType.Velocity)
            if abs(pos[1]) > CONTACT_TOLERANCE:
                raise ValueError(f"q0: {name} must be on the ground {where}, it is at y = {pos[1]:.3e} m")
            held = vel[1:2] if self.toe_slide else vel  # the sliding toe is held in y only: it may start sliding
            if np.max(np.abs(held)) > CONTACT_TOLERANCE:
                raise ValueError(f"dq0: {name} must be at rest {where}, its velocity is {vel.tolist()} m/s")
            self.mbs.SetMarkerParameter(self._toe_ground, "localPosition", [float(pos[0]), 0.0, 0.0])
        if self._knee is not None:
            knee = int(np.flatnonzero(self.P[1])[0])
            if knee_lock and abs(dz0[knee]) > CONTACT_TOLERANCE:
                raise ValueError(f"dq0: the knee lock needs the stance knee at rest, its rate is {dz0[knee]:.3e} rad/s")
            self.mbs.SetObjectParameter(self._knee, "offset", float(z0[knee]))
            self.mbs.SetObjectParameter(self._knee, "activeConnector", bool(knee_lock))

    # ----------------------------------------------------------------- energy
    def energy(self, q: object, dq: object) -> np.ndarray:
        """Total mechanical energy ``(n,)`` (J) from Exudyn: ½ żᵀ M ż + Σ m g y_CoM + springs (3.3), (3.5), (3.23).

        Potential energy is measured from y = 0 of the model's world frame.
        """
        (qa, dqa), single = self._states(q=q, dq=dq)
        mass, _ = self._tree_terms(qa, dqa)
        dz = dqa @ self.S.T
        kinetic = 0.5 * np.einsum("na,nab,nb->n", dz, mass, dz)
        z = qa @ self.S.T
        potential = np.empty(qa.shape[0])
        for i in range(qa.shape[0]):
            self._set_state(z[i], dz[i])
            heights = [
                self.mbs.GetMarkerOutput(m, exu.OutputVariableType.Position, exu.ConfigurationType.Current)[1]
                for m in self._com_markers
            ]
            potential[i] = self.params.g * float(np.dot(self._com_masses, heights))
        total = kinetic + potential
        if self.springs is not None:
            total = total + self.springs.energy(z @ self.P.T)
        return total[0] if single else total

    # ----------------------------------------------------------------- impact
    def impact(
        self, kind: str, q: object, dq: object, friction: float | None = None
    ) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
        """Exudyn's own impact map (floating model only), (3.35), (3.39), (3.42), (3.45), (3.46).

        Solves ``[M, −Jᵀ; J, 0] [ż⁺; I] = [M ż⁻; 0]`` with Exudyn's mass matrix M of the free robot and
        the Jacobian J of what is held after the impact, built column by column from Exudyn's marker
        velocities (points) and link angular velocities (foot angles); knee rows are the tree's knee
        coordinates. Kinds as :mod:`multibody.impacts`.

        Args:
            kind: one of :data:`multibody.IMPACT_KINDS`.
            q, dq: general coordinates and pre-impact velocity ``(9,)`` or ``(n, 9)``.
            friction: c = ±μ: the rear toe slides through the impact (:mod:`multibody.impacts`, "Sliding rear
                toe"), the same system with Exudyn's mass matrix and Jacobian.

        Returns:
            ``dq_plus`` ``(n, 9)``, impulses ``(n, m)`` and their labels (the order of :mod:`multibody.impacts`).
        """
        if friction is not None and kind not in SLIDING_KINDS:
            raise ValueError(
                f"friction: only the rear toe or heel slides through an impact ({SLIDING_KINDS}); got {kind!r}"
            )
        if self.support != "floating":
            raise ValueError("impact: the impact map needs the floating model (ExudynBiped('floating'))")
        kind = choice("kind", kind, IMPACT_KINDS)
        (qa, dqa), single = self._states(q=q, dq=dq)
        rows, labels, knee = _impact_rows(kind)
        n = qa.shape[0]
        mass, _ = self._tree_terms(qa, dqa)
        z, dz = qa @ self.S.T, dqa @ self.S.T
        m = len(rows) + len(knee)
        dq_plus = np.empty((n, self.n_q))
        impulse = np.empty((n, m))
        for i in range(n):
            self._set_state(z[i], dz[i])
            jac = self._tree_jacobian(rows)
            if knee:
                jac = np.vstack([jac, self.P[[k - 1 for k in knee]]])
            if friction is not None:
                dz_plus, impulse_i = solve_sliding_impact(
                    mass[i][None],
                    jac[None],
                    dz[i][None],
                    labels.index(f"I2x_{REAR_KINDS[kind]}"),
                    labels.index(f"I2y_{REAR_KINDS[kind]}"),
                    friction,
                )
                dq_plus[i] = self._q_from_z @ dz_plus[0]
                impulse[i] = impulse_i[0]
                continue
            system = np.zeros((self.n_z + m, self.n_z + m))
            system[: self.n_z, : self.n_z] = mass[i]
            system[: self.n_z, self.n_z :] = -jac.T
            system[self.n_z :, : self.n_z] = jac
            rhs = np.concatenate([mass[i] @ dz[i], np.zeros(m)])
            sol = np.linalg.solve(system, rhs)
            dq_plus[i] = self._q_from_z @ sol[: self.n_z]
            impulse[i] = sol[self.n_z :]
        if single:
            return dq_plus[0], impulse[0], labels
        return dq_plus, impulse, labels


def _impact_rows(kind: str) -> tuple[list[tuple[str, str]], tuple[str, ...], tuple[int, ...]]:
    """Held quantities of an impact: Jacobian rows, impulse labels and knee rows (θ index 1..6)."""
    flat2 = [("sole2", "x"), ("sole2", "y"), ("foot2", "angle")]
    flat1 = [("sole1", "x"), ("sole1", "y"), ("foot1", "angle")]
    if kind == "flat":
        return flat2, ("I2x", "I2y", "M2"), ()
    if kind == "heel":
        rows = [("heel1", "x"), ("heel1", "y"), ("toe2", "x"), ("toe2", "y")]
        return rows, ("I1x_heel", "I1y_heel", "I2x_toe", "I2y_toe"), ()
    if kind == "toe":
        return flat1, ("I1x", "I1y", "M1"), ()
    if kind == "flat_knee_locked":
        return flat2, ("I2x", "I2y", "M2", "Ik2"), (5,)
    if kind in REAR_KINDS:
        point = REAR_KINDS[kind]
        rows = [*flat1, (f"{point}2", "x"), (f"{point}2", "y")]
        labels = ("I1x", "I1y", "M1", f"I2x_{point}", f"I2y_{point}")
        if kind.endswith("_knee_locked"):
            return rows, (*labels, "Ik1"), (2,)
        return rows, labels, ()
    return flat1, ("I1x", "I1y", "M1", "Ik1"), (2,)


class _PhaseRun:
    """One call of :meth:`ExudynBiped.simulate`: the Exudyn solver, its hooks and the samples.

    Internally ``x`` are the coordinates of the system being integrated (the held tree, or the rooted
    chain for RK44); samples are stored as tree coordinates z = embed x.
    """

    def __init__(
        self,
        model: ExudynBiped,
        torque: TorqueLaw | None,
        sampling: str,
        t0: float,
        events: tuple[str, ...],
        watch: tuple[str, ...],
        knee_lock: bool,
        ground_check: bool,
        tangential: float = 0.0,
        contacts: tuple[str, ...] = (),
        toe_cone: float | None = None,
        toe_friction: tuple[float, float] | None = None,
        latch: tuple[float, float, float] | None = None,
    ) -> None:
        self.model, self.torque, self.sampling, self.t0 = model, torque, sampling, t0
        self.events, self.watch, self.knee_lock, self.ground_check = events, watch, knee_lock, ground_check
        #: see ExudynBiped.simulate(tangential_touchdown=…); 0 disables the tangential event
        self.tangential = tangential
        #: a point of ``events`` has left the ground once this high: EVENT_ARM_HEIGHT, or the tangential touchdown's
        #: height where that is larger (a foot that has not risen above the height within which a touchdown is
        #: taken as tangential has not left: a leaving foot that comes back from a few µm is a contact, not a landing)
        self.arm_height = max(EVENT_ARM_HEIGHT, tangential)
        #: points of ``events`` whose sinking starts a rear-toe contact; the rear-toe model's toe reaction row
        self.contacts = contacts
        layout = model.multiplier_layout()
        key = "rear_heel" if model.rear_heel else "toe"
        self.toe_y = int(layout[key][1]) if model.rear_contact else -1
        self.toe_x = int(layout[key][0]) if model.rear_contact else -1
        #: the held toe's friction coefficient for the "slide" end (simulate's toe_cone), or None
        self.toe_cone = toe_cone
        #: the sliding toe: signed coefficient c and the force held over the running step (N); per-sample forces
        self.toe_c, self.toe_f = (
            (float(toe_friction[0]), float(toe_friction[0]) * float(toe_friction[1]))
            if (toe_friction is not None)
            else (0.0, 0.0)
        )
        self.toe_forces: list[float] = []
        #: the sliding toe's slip −c·ẋ_toe at the last sample checked (> 0 while it slides against the friction)
        self.slip_prev = 0.0
        self.explicit = model.settings.method == "rk44"
        self.sys = model._rooted if self.explicit else model._main
        self.h = model.settings.step
        self.L = model._q_from_z @ self.sys.embed  # multibody coordinates from system coordinates
        self.PT = self.sys.embed.T @ model.P.T  # joint torques Γ → generalised forces on the system coordinates
        #: the stance knee's latch (simulate's latch): (β, side, deadline) or None; the knee angle θ2 = w·x, the row of
        #: θ = T q (3.28), T = P S, on the multibody coordinates q = L x
        self.latch = latch
        self.latch_w = (model.P @ model.S)[1] @ self.L
        self.latch_prev = 0.0
        self.solver = exu.MainSolverExplicit() if self.explicit else exu.MainSolverImplicitSecondOrder()
        self.samples: list[tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        self.held = np.zeros(N_JOINTS)  # step mode: the torque held over the running step
        self.error: BaseException | None = None
        self.armed = dict.fromkeys(events, False)
        self.heights: list[np.ndarray] = []
        self.stop: tuple[str, str] | None = None  # ("event", point) or ("violation", reason)
        self.recording = True
        self.t_solve = 0.0  # absolute time at the start of the running Exudyn solve
        self.step = self.h
        self.failure = ""

    # ----------------------------------------------------------- torque law
    def law(self, t: float, x: np.ndarray, dx: np.ndarray) -> np.ndarray:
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
            c, w = np.zeros(N_JOINTS), np.zeros(N_JOINTS)
        else:
            c, w = (np.array(v, dtype=float).reshape(-1) for v in method())
            if (
                c.shape != (N_JOINTS,)
                or w.shape != (N_JOINTS,)
                or not (np.all(np.isfinite(c)) and np.all(np.isfinite(w)))
            ):
                raise ValueError(f"joint_damping must return two arrays of {N_JOINTS} finite values, got {c!r}, {w!r}")
            if np.any(c < 0):
                raise ValueError(f"joint_damping: the damping must be ≥ 0 (a negative damper is unstable), got {c!r}")
            if self.knee_lock:
                c[1] = 0.0
        # Joint i is the tree coordinate z_j = s θ_i (P is a signed selection): D_j = c_i, offset s omega_i.
        mbs, tree = self.sys.mbs, self.sys.tree
        mbs.SetObjectParameter(tree, "jointDControlVector", np.abs(self.PT) @ c)
        mbs.SetObjectParameter(tree, "jointVelocityOffsetVector", self.PT @ w)

    def force_function(self, mbs: exu.MainSystem, t: float, item: int, x: list, dx: list) -> np.ndarray:
        try:
            return self.PT @ self.law(self.t_solve + t, np.asarray(x), np.asarray(dx))
        except BaseException as exc:  # surfaced after the solver returns
            self.error = exc
            raise

    def pre_step(self, mbs: exu.MainSystem, t: float) -> bool:
        if not self.recording:
            return True
        try:
            sd = mbs.systemData
            x = np.array(sd.GetODE2Coordinates())
            dx = np.array(sd.GetODE2Coordinates_t())
            t_start = self.t_solve + t - self.step  # Pitfall: PreStepUserFunction gets the END of the step
            self.record(t_start, x, dx)
            k = len(self.samples) - 1
            if not self.check_points(k):
                return False  # the phase ends here: the hook is not asked for a step that will not be used
            if self.sampling == "step" and k > 0:  # step 0's torque was set before the solver started
                self.held = self.law(t_start, x, dx)
                mbs.SetObjectParameter(self.sys.tree, "jointForceVector", self.PT @ self.held)
                self.set_damping()
                self.samples[k] = (*self.samples[k][:5], self.held.copy())
            if self.model.toe_slide and k > 0:  # Coulomb friction from the normal reaction at the step's start
                self.set_toe_force(self.toe_c * max(self.toe_normal_reaction(self.samples[k][4]), 0.0))
                self.toe_forces[k] = self.toe_f
            return True
        except BaseException as exc:
            self.error = exc
            return False

    def record(self, t: float, x: np.ndarray, dx: np.ndarray) -> None:
        sd = self.sys.mbs.systemData
        ddx = np.array(sd.GetODE2Coordinates_tt())
        lam = np.array(sd.GetAECoordinates())
        self.samples.append((t, x, dx, ddx, lam, self.held.copy()))
        self.heights.append(self.point_heights())
        self.toe_forces.append(self.toe_f)

    def height(self, name: str) -> float:
        pos = self.sys.mbs.GetMarkerOutput(
            self.sys.markers[name], exu.OutputVariableType.Position, exu.ConfigurationType.Current
        )
        return float(pos[1])

    def point_heights(self) -> np.ndarray:
        return np.array([self.height(p) for p in (*self.events, *self.watch)])

    def set_toe_force(self, force: float) -> None:
        """The sliding toe's friction force (N, x) over the coming step."""
        self.toe_f = force
        self.sys.mbs.SetLoadParameter(self.model._toe_load, "loadVector", [force, 0.0, 0.0])

    def toe_tangential_reaction(self, lam: np.ndarray) -> float:
        """R2x (N) of the held rear-toe contact from Exudyn's multipliers (see :meth:`toe_normal_reaction`)."""
        return -float(lam[self.toe_x])

    def toe_normal_reaction(self, lam: np.ndarray) -> float:
        """R2y (N) of the rear-toe contact from Exudyn's multipliers (M z̈ = f − C_zᵀ λ: the reaction is −λ)."""
        return -float(lam[self.toe_y])

    def toe_slip(self) -> float:
        """The sliding toe's slip −c·ẋ_toe now (m/s): > 0 while it moves against the friction force c·R2y."""
        velocity = self.sys.mbs.GetMarkerOutput(
            self.sys.markers[str(self.model.held_point)], exu.OutputVariableType.Velocity, exu.ConfigurationType.Current
        )
        return -self.toe_c * float(velocity[0])

    def check_points(self, k: int) -> bool:
        """Continue (True) or stop (False) after sample k; sets ``self.stop``."""
        gap = None if self.latch is None else self.latch_gap(self.samples[k][1])
        if gap is not None and gap <= 0.0 and k > 0 and self.latch_prev > 0.0:
            # The knee reached its latch inside this step: located there, before a held rear point's release, slide
            # or stop noticed at this sample (those are taken at the sample, and the latch's impulse changes them).
            self.stop = ("latch", "knee")
            return False
        if self.model.rear_contact:
            point = str(self.model.held_point)
            lam = self.samples[k][4]
            normal = self.toe_normal_reaction(lam)
            if normal <= 0.0:
                self.stop = ("release", point)
                return False
            if self.toe_cone is not None and abs(self.toe_tangential_reaction(lam)) > self.toe_cone * normal:
                self.stop = ("slide", point)
                return False
            if self.model.toe_slide:
                slip = self.toe_slip()
                if k > 0 and slip <= 0.0:
                    self.stop = ("stick", point)
                    return False
                self.slip_prev = slip
        heights = self.heights[k]
        for i, name in enumerate(self.events):
            if (
                self.tangential > 0.0
                and self.armed[name]
                and k >= 2
                and self.heights[k - 1][i] <= self.tangential
                and self.heights[k - 1][i] < heights[i]
                and self.heights[k - 1][i] <= self.heights[k - 2][i]
            ):  # sample k − 1 was the lowest point of a descent that ends within the tangential height
                self.stop = ("tangential", name)
                return False
            if heights[i] > self.arm_height:
                self.armed[name] = True
            elif self.armed[name] and heights[i] <= 0.0:
                self.stop = ("event", name)
                return False
            elif self.ground_check and not self.armed[name] and heights[i] < -CONTACT_TOLERANCE:
                if name in self.contacts:
                    self.stop = ("contact", name)
                    return False
                self.stop = (
                    "violation",
                    f"{name} went below the ground (y = {heights[i]:.3e} m) without having left it (risen above "
                    f"{self.arm_height:.2g} m)",
                )
                return False
        for j, name in enumerate(self.watch):
            y = heights[len(self.events) + j]
            if y < -CONTACT_TOLERANCE:
                self.stop = ("violation", f"{name} reached the ground (y = {y:.3e} m)")
                return False
        if gap is not None:
            if gap <= 0.0:  # at the phase's first sample (reached at its start): a crossing inside a step is above
                self.stop = ("latch_late", "knee")
                return False
            if self.samples[k][0] >= self.latch[2] - 1e-12:
                self.stop = ("latch_late", "knee")
                return False
            self.latch_prev = gap
        return True

    def latch_gap(self, x: np.ndarray) -> float:
        """How far the stance knee still is from engaging its latch: side (β − θ2) − LATCH_TOLERANCE, > 0 before."""
        beta, side, _ = self.latch
        return side * (beta - float(self.latch_w @ x)) - LATCH_TOLERANCE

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
        settings = self.model._simulation_settings(end_time=n_steps * step, steps=n_steps)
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
        mbs, tree = self.sys.mbs, self.sys.tree
        self.model._query_ready = False
        n_steps = max(1, math.ceil(duration / self.h - 1e-9))
        status, reason, event, contact = "ok", "", None, None
        try:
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
            ok = self.solve(x0, dx0, self.t0, n_steps, self.h)
            if not ok and self.stop is None:
                status, reason = "solver_failure", self.failure
            elif self.stop is None:
                self.record(self.t0 + n_steps * self.h, *self.current())
            elif self.stop[0] == "violation":
                status, reason = "violation", self.stop[1]
            elif self.stop[0] == "tangential":  # the phase ends at its lowest sample, the one before the last
                event = self.stop[1]
                self.samples.pop()
                self.heights.pop()
            elif self.stop[0] == "stick" and len(self.samples) > 1 and self.slip_prev > 0.0:
                event, contact = self.stop[1], "stick"
                status, reason = self.locate_stick()
            elif self.stop[0] == "latch_late":  # at the sample (simulate's latch)
                event, contact = "knee", "latch"
            elif self.stop[0] == "latch":
                event, contact = "knee", "latch"
                status, reason = self._locate(
                    lambda: self.latch_gap(self.current()[0]), self.latch_prev, LATCH_LOCATION_TOLERANCE, "the latch"
                )
            elif self.stop[0] in ("release", "slide", "stick"):  # at the sample, not located (docstring)
                event, contact = self.stop[1], self.stop[0]
            elif self.stop[0] == "contact" and len(self.samples) > 1:
                event = self.stop[1]
                contact = "rear_toe" if event == "toe2" else "rear_heel"
                if self.heights[-2][self.events.index(event)] > 0.0:
                    status, reason = self.locate_event(event)
                else:  # the last but one sample is on the ground to CONTACT_TOLERANCE: the contact starts there
                    self.samples.pop()
                    self.heights.pop()
            elif self.stop[0] == "contact":  # below the ground at the phase's start: not a contact to take up
                status, reason = "violation", f"{self.stop[1]} starts the phase below the ground"
            else:
                event = self.stop[1]
                status, reason = self.locate_event(event)
        finally:
            mbs.SetPreStepUserFunction(0)
            mbs.SetObjectParameter(tree, "forceUserFunction", 0)
            mbs.SetObjectParameter(tree, "jointForceVector", np.zeros(self.PT.shape[0]))
            self.set_damping(reset=True)
            if self.model.toe_slide:
                mbs.SetLoadParameter(self.model._toe_load, "loadVector", [0.0, 0.0, 0.0])
        record = self.result(event, status, reason)
        record.contact_event = contact
        if self.model.toe_slide:
            record.toe_force = np.array(self.toe_forces[: len(record.t)])
        return record

    def locate_event(self, name: str) -> tuple[str, str]:
        """Refine the event between the last two samples: one restarted step of length τ, secant on τ."""
        g_a = self.heights[-2][self.events.index(name)]
        return self._locate(lambda: self.height(name), g_a, EVENT_HEIGHT_TOLERANCE, f"the event {name}")

    def locate_stick(self) -> tuple[str, str]:
        """Refine the sliding toe's stop between the last two samples: where its slip −c·ẋ_toe reaches 0."""
        return self._locate(self.toe_slip, self.slip_prev, STICK_VELOCITY_TOLERANCE, "the toe's stop")

    def _locate(self, value: Callable[[], float], g_a: float, tolerance: float, what: str) -> tuple[str, str]:
        """The instant between the last two samples where ``value()`` (read from the current state; ``g_a`` > 0 at
        sample k − 1, ≤ 0 at sample k) reaches 0: one restarted step of length τ from sample k − 1, regula falsi
        (Illinois) on τ to |value| ≤ ``tolerance``; the located state is recorded as the last sample."""
        self.recording = False
        k = len(self.samples) - 1
        t_a, x_a, dx_a, _, _, held_a = self.samples[k - 1]
        self.samples.pop()
        self.heights.pop()
        self.toe_forces.pop()
        self.held = held_a
        if self.sampling == "step":
            self.sys.mbs.SetObjectParameter(self.sys.tree, "jointForceVector", self.PT @ held_a)
            # The interface damper (set_damping) is still that of the step from sample k − 1: the law was not
            # called at sample k (check_points stopped first), so the located step keeps it; likewise the sliding
            # toe's force (set at sample k − 1).

        def value_after(tau: float) -> float:
            if not self.solve(x_a, dx_a, t_a, 1, tau):
                raise _EventLocationError(self.failure)
            return value()

        try:
            lo, g_lo, hi = 0.0, g_a, self.h
            g_hi = value_after(hi)
            side = 0
            tau, g = hi, g_hi
            for _ in range(EVENT_MAX_ITERATIONS):
                # g_hi > 0: the restarted step (its initial accelerations recomputed) does not reach the crossing the
                # continued one did; the end of the step is then taken, as without the refinement
                if abs(g) <= tolerance or hi - lo < 1e-15 or g_hi > 0.0:
                    break
                tau = hi - g_hi * (hi - lo) / (g_hi - g_lo)
                try:
                    g = value_after(tau)  # the system now holds the state at t_a + tau
                except _EventLocationError:
                    if tau >= EVENT_MIN_STEP * self.h:
                        raise
                    # A crossing within EVENT_MIN_STEP·h of sample k − 1 (its value there already about 0): the
                    # solver does not take a step that short, so the bracket's converged end is taken instead.
                    tau, g = hi, value_after(hi)
                    break
                if g > 0.0:  # Illinois variant of regula falsi: halve the stale end's value
                    lo, g_lo = tau, g
                    if side == -1:
                        g_hi *= 0.5
                    side = -1
                else:
                    hi, g_hi = tau, g
                    if side == 1:
                        g_lo *= 0.5
                    side = 1
        except _EventLocationError as exc:
            return "solver_failure", f"locating {what}: {exc}"
        self.record(t_a + tau, *self.current())
        return "ok", ""

    def result(self, event: str | None, status: str, reason: str) -> PhaseRecord:
        model = self.model
        if not self.samples:
            empty = np.zeros((0, model.n_q))
            return PhaseRecord(
                np.zeros(0), empty, empty, empty, np.zeros((0, 6)), np.zeros((0, 0)), event, status, reason
            )
        t = np.array([s[0] for s in self.samples])
        x = np.array([s[1] for s in self.samples])
        dx = np.array([s[2] for s in self.samples])
        ddx = np.array([s[3] for s in self.samples])
        if self.sampling == "step" or self.torque is None:
            torque = np.array([s[5] for s in self.samples])
        else:
            torque = np.array([self.law(ti, xi, dxi) for ti, xi, dxi in zip(t, x, dx, strict=True)])
        embed = self.sys.embed.T
        z, dz, ddz = x @ embed, dx @ embed, ddx @ embed
        L = model._q_from_z.T
        q, dq, ddq = z @ L, dz @ L, ddz @ L
        stored = np.array([s[4] for s in self.samples])
        lam = model._equivalent_multipliers(q, dq, ddq) if self.explicit else stored
        return PhaseRecord(t, q, dq, ddq, torque, lam, event, status, reason, z=z, dz=dz)


class _EventLocationError(Exception):
    """The solver failed while an event was being located."""
