"""The biped's three Exudyn kinematic trees: their links, coordinate maps and the Exudyn systems built from them.

:class:`multibody.exudyn_model.ExudynBiped` builds one of these trees per contact situation. Every number comes
from one :class:`~multibody.BipedParameters`.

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
"""

from __future__ import annotations

from dataclasses import dataclass

import exudyn as exu
import numpy as np
from exudyn.itemInterface import MarkerKinematicTreeRigid
from exudyn.rigidBodyUtilities import RigidBodyInertia, TreeLink

from .kinematics import DOUBLE_SUPPORT_COORDINATES, GENERAL_COORDINATES, SINGLE_SUPPORT_COORDINATES
from .parameters import N_JOINTS, BipedParameters
from .springs import Springs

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
class LinkSpec:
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
class TreeLayout:
    """A tree, its coordinate maps and which root coordinates the contact holds."""

    links: tuple[LinkSpec, ...]
    base: tuple[float, float]
    held: tuple[int, ...]  # tree coordinates held at 0 by coordinate constraints
    points: dict[str, tuple[int, tuple[float, float]]]  # name -> (link, local position)
    coms: tuple[tuple[int, tuple[float, float]], ...]  # (link, local CoM) of every body with mass


@dataclass(frozen=True)
class ExudynSystem:
    """One Exudyn system of a model: the held tree (all supports) or the rooted chain (single support, RK44).

    ``embed`` ``(9, n)`` maps this system's coordinates into the tree coordinates z of the module docstring.
    """

    sc: exu.SystemContainer
    mbs: exu.MainSystem
    tree: int
    node: int
    markers: dict[str, int]
    embed: np.ndarray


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


def _supported_layout(p: BipedParameters, support: str) -> TreeLayout:
    """The single- or double-support tree: rooted at the stance ankle or at heel 1 (module docstring)."""
    foot_com = (p.S_px, -p.S_py)
    if support == "single":
        base, ankle1, heel_root = (0.0, p.h_p), (0.0, 0.0), False
    else:
        base, ankle1, heel_root = (0.0, 0.0), (p.l_p, p.h_p), True
    com1 = (ankle1[0] + foot_com[0], ankle1[1] + foot_com[1])
    theta = [{k: v for k, v in t.items() if support == "double" or k != "q_p1"} for t in THETA]
    links = (
        LinkSpec("root_x", "x", -1, (0.0, 0.0), 0.0, 0.0, (0.0, 0.0), {}),
        LinkSpec("root_y", "y", 0, (0.0, 0.0), 0.0, 0.0, (0.0, 0.0), {}),
        LinkSpec("foot1", "rz", 1, (0.0, 0.0), p.m_p, p.I_p, com1, {"q_p1": 1.0} if heel_root else {}),
        LinkSpec("shin1", "rz", 2, ankle1, p.m1, p.I1, (0.0, p.l1 - p.s1), theta[0]),
        LinkSpec("thigh1", "rz", 3, (0.0, p.l1), p.m2, p.I2, (0.0, p.l2 - p.s2), theta[1]),
        LinkSpec("torso", "rz", 4, (0.0, p.l2), p.m5, p.I5, (0.0, p.s5), theta[2]),
        LinkSpec("thigh2", "rz", 5, (0.0, 0.0), p.m2, p.I2, (0.0, -p.s2), theta[3]),
        LinkSpec("shin2", "rz", 6, (0.0, -p.l3), p.m1, p.I1, (0.0, -p.s1), theta[4]),
        LinkSpec("foot2", "rz", 7, (0.0, -p.l4), p.m_p, p.I_p, foot_com, theta[5]),
    )
    held = (0, 1) if heel_root else (0, 1, 2)
    points = {
        "hip": (5, (0.0, 0.0)),
        "knee1": (4, (0.0, 0.0)),
        "knee2": (7, (0.0, 0.0)),
        **_foot_points(p, 2, ankle1, 1),
        **_foot_points(p, 8, (0.0, 0.0), 2),
    }
    return _with_coms(links, base, held, points)


def _floating_layout(p: BipedParameters) -> TreeLayout:
    """The floating tree: based at the hip, the two legs branching from the torso (module docstring)."""
    foot_com = (p.S_px, -p.S_py)
    links = (
        LinkSpec("hip_x", "x", -1, (0.0, 0.0), 0.0, 0.0, (0.0, 0.0), {"x_h": 1.0}),
        LinkSpec("hip_y", "y", 0, (0.0, 0.0), 0.0, 0.0, (0.0, 0.0), {"y_h": 1.0}),
        LinkSpec("torso", "rz", 1, (0.0, 0.0), p.m5, p.I5, (0.0, p.s5), {"q5": 1.0}),
        LinkSpec("thigh1", "rz", 2, (0.0, 0.0), p.m2, p.I2, (0.0, -p.s2), {"q2": 1.0, "q5": -1.0}),
        LinkSpec("shin1", "rz", 3, (0.0, -p.l2), p.m1, p.I1, (0.0, -p.s1), {"q1": 1.0, "q2": -1.0}),
        LinkSpec("foot1", "rz", 4, (0.0, -p.l1), p.m_p, p.I_p, foot_com, {"q_p1": 1.0, "q1": -1.0}),
        LinkSpec("thigh2", "rz", 2, (0.0, 0.0), p.m2, p.I2, (0.0, -p.s2), {"q3": 1.0, "q5": -1.0}),
        LinkSpec("shin2", "rz", 6, (0.0, -p.l3), p.m1, p.I1, (0.0, -p.s1), {"q4": 1.0, "q3": -1.0}),
        LinkSpec("foot2", "rz", 7, (0.0, -p.l4), p.m_p, p.I_p, foot_com, {"q_p2": 1.0, "q4": -1.0}),
    )
    points = {
        "hip": (2, (0.0, 0.0)),
        "knee1": (4, (0.0, 0.0)),
        "knee2": (7, (0.0, 0.0)),
        **_foot_points(p, 5, (0.0, 0.0), 1),
        **_foot_points(p, 8, (0.0, 0.0), 2),
    }
    return _with_coms(links, (0.0, 0.0), (), points)


def _with_coms(
    links: tuple[LinkSpec, ...],
    base: tuple[float, float],
    held: tuple[int, ...],
    points: dict[str, tuple[int, tuple[float, float]]],
) -> TreeLayout:
    coms = tuple((i, link.com) for i, link in enumerate(links) if link.mass > 0)
    return TreeLayout(links=links, base=base, held=held, points=points, coms=coms)


def tree_layout(p: BipedParameters, support: str) -> TreeLayout:
    """The tree of one contact situation (see the module docstring), every number from ``p``."""
    return _floating_layout(p) if support == "floating" else _supported_layout(p, support)


def linear_map(rows: list[dict[str, float]], columns: tuple[str, ...]) -> np.ndarray:
    """The matrix of linear combinations ``rows`` over the named ``columns``."""
    out = np.zeros((len(rows), len(columns)))
    for i, row in enumerate(rows):
        for name, factor in row.items():
            out[i, columns.index(name)] = factor
    return out


def spring_control(P: np.ndarray, springs: Springs | None, n_z: int) -> tuple[np.ndarray, np.ndarray]:
    """The parallel springs (3.21) as the tree's joint P-control: stiffness and position offset per tree coordinate.

    Joint i has coordinate z_j = s θ_i (s = ±1): U = ½ K (θ − θ0)² gives P-control K (s θ0 − z_j). No springs: zeros.
    """
    stiffness = np.zeros(n_z)
    offset = np.zeros(n_z)
    if springs is not None:
        for i in range(N_JOINTS):
            j = int(np.flatnonzero(P[i])[0])
            stiffness[j] = springs.K[i]
            offset[j] = P[i, j] * springs.theta0[i]
    return stiffness, offset


_JOINT_TYPES = {"x": exu.JointType.PrismaticX, "y": exu.JointType.PrismaticY, "rz": exu.JointType.RevoluteZ}


def _tree_link(link: LinkSpec, parent: int, stiffness: float) -> TreeLink:
    ht = np.eye(4)
    ht[0, 3], ht[1, 3] = link.offset
    inertia = RigidBodyInertia(
        mass=link.mass,
        inertiaTensor=np.eye(3) * link.inertia,
        com=[link.com[0], link.com[1], 0.0],
        inertiaTensorAtCOM=True,
    )
    return TreeLink(
        inertia,
        jointType=_JOINT_TYPES[link.joint],
        jointHT=ht,
        parent=parent,
        # Always a PD term (P = the spring or 0, D = 0): its D part is the co-simulation's interface damper
        # (multibody.exudyn_phase, ``joint_damping``), set per step; with P = D = 0 it adds nothing.
        PDcontrol=(float(stiffness), 0.0),
        graphicsDataList=[],
    )


def create_tree(
    mbs: exu.MainSystem,
    layout: TreeLayout,
    gravity: float,
    springs: tuple[np.ndarray, np.ndarray],
    first: int,
) -> tuple[int, int, dict[str, int]]:
    """Add the tree of links ``first..8`` to ``mbs`` (based at the layout's base): tree, node, point markers.

    ``first = 0`` is the whole tree; ``first = 3`` (single support) drops the held root joints, leaving the
    6-coordinate chain rooted at the fixed stance ankle, for Exudyn's explicit solvers. ``springs``: the
    (stiffness, offset) of :func:`spring_control`; ``gravity``: g (m/s²).
    """
    stiffness, offset = springs
    tree_links = [
        _tree_link(link, max(link.parent - first, -1), stiffness[j])
        for j, link in enumerate(layout.links[first:], start=first)
    ]
    n = len(tree_links)
    tree = mbs.CreateKinematicTree(
        listOfTreeLinks=tree_links,
        gravity=[0.0, -gravity, 0.0],
        baseOffset=[layout.base[0], layout.base[1], 0.0],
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
        for name, (link, (x, y)) in layout.points.items()
        if link >= first
    }
    return tree, node, markers
