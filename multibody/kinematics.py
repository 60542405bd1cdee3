"""Kinematics of the HYDROID biped: nomenclature, points and the three contact chains.

Nomenclature (model.md §1; used unchanged everywhere in the project)
--------------------------------------------------------------------
Links (body k rotates with absolute angle k):

    index  angle  link
    0      q_p1   foot 1 (stance foot in single support)
    1      q_p2   foot 2 (swing foot)
    2      q1     shin 1
    3      q2     thigh 1
    4      q3     thigh 2
    5      q4     shin 2
    6      q5     torso (arms merged)

Angle convention: absolute, counter-clockwise positive, from the downward
vertical for leg links, from the upward vertical for the torso; a foot angle
of 0 is a horizontal sole. The zero pose is the robot standing upright with
both legs straight and vertical and both soles flat, feet pointing towards +x
(the walking direction).

Coordinates:

* general (9):        ``q  = [q_p1, q_p2, q1, q2, q3, q4, q5, x_h, y_h]``, hip position free;
* single support (6): ``q_ss = [q_p2, q1, q2, q3, q4, q5]``, foot 1 flat (q_p1 = 0), (3.9);
* double support (7): ``q_ds = [q_p1, q_p2, q1, q2, q3, q4, q5]``, heel of foot 1 a pivot, (3.15).

``dq`` and ``ddq`` are the first and second time derivatives of the same vectors.

World frames: y is up, the ground is y = 0. In single support the origin is
the ground point below the stance ankle (ankle at (0, h_p)); in double
support it is the heel of foot 1 (the front foot, on the ground). The
general model places the hip at (x_h, y_h) in whatever frame the caller uses.

Positions (annex C, annex E, (E.1)) relative to the hip h:
knee 1 = h + l2 (sin q2, −cos q2), ankle 1 = knee 1 + l1 (sin q1, −cos q1),
knee 2 = h + l3 (sin q3, −cos q3), ankle 2 = knee 2 + l4 (sin q4, −cos q4),
torso CoM = h + s5 (−sin q5, cos q5), foot points = ankle + R(q_p) r with
r = (−l_p, −h_p) heel, (L_p − l_p, −h_p) toe, (0, −h_p) sole point below the
ankle, (S_px, −S_py) foot CoM.
"""

from __future__ import annotations

import numpy as np

from .chain import N_ANGLES, PlanarChain
from .parameters import BipedParameters

# Angle indices in the full angle vector.
QP1, QP2, Q1, Q2, Q3, Q4, Q5 = range(N_ANGLES)
ANGLE_NAMES: tuple[str, ...] = ("q_p1", "q_p2", "q1", "q2", "q3", "q4", "q5")
GENERAL_COORDINATES: tuple[str, ...] = (*ANGLE_NAMES, "x_h", "y_h")
SINGLE_SUPPORT_COORDINATES: tuple[str, ...] = ("q_p2", "q1", "q2", "q3", "q4", "q5")
DOUBLE_SUPPORT_COORDINATES: tuple[str, ...] = ANGLE_NAMES

#: Bodies in angle order; their CoM point names.
BODY_NAMES: tuple[str, ...] = ("foot1", "foot2", "shin1", "thigh1", "thigh2", "shin2", "torso")
COM_POINTS: tuple[str, ...] = ("G_p1", "G_p2", "G1", "G2", "G3", "G4", "G5")

#: Actuation matrix of double support B_ds (3.29): B[j, i] = ∂θ_i/∂a_j for the
#: relative joint angles θ of (3.28). θ = B_dsᵀ a on the full angle vector.
B_DS = np.array(
    [
        [-1, 0, 0, 0, 0, 0],  # q_p1
        [0, 0, 0, 0, 0, 1],  # q_p2
        [1, -1, 0, 0, 0, 0],  # q1
        [0, 1, -1, 0, 0, 0],  # q2
        [0, 0, 0, 1, -1, 0],  # q3
        [0, 0, 0, 0, 1, -1],  # q4
        [0, 0, 1, -1, 0, 0],  # q5
    ],
    dtype=float,
)
B_DS.setflags(write=False)
#: Single support actuation matrix: the last six rows of B_ds (3.29).
B_SS = B_DS[1:].copy()
B_SS.setflags(write=False)
#: General model: B_ds with zero rows for x_h, y_h.
B_GENERAL = np.vstack([B_DS, np.zeros((2, 6))])
B_GENERAL.setflags(write=False)


def _hip_levers(p: BipedParameters) -> dict[str, dict[int, tuple[float, float]]]:
    """Lever vectors r_pj of every named point, relative to the hip (annex C, (E.1))."""
    thigh1 = {Q2: (0.0, -p.l2)}
    leg1 = {**thigh1, Q1: (0.0, -p.l1)}
    thigh2 = {Q3: (0.0, -p.l3)}
    leg2 = {**thigh2, Q4: (0.0, -p.l4)}

    def foot(leg: dict[int, tuple[float, float]], angle: int, r: tuple[float, float]) -> dict:
        return {**leg, angle: r}

    heel = (-p.l_p, -p.h_p)
    toe = (p.toe_length, -p.h_p)
    sole = (0.0, -p.h_p)
    com_p = (p.S_px, -p.S_py)
    return {
        "hip": {},
        "knee1": thigh1,
        "ankle1": leg1,
        "sole1": foot(leg1, QP1, sole),
        "heel1": foot(leg1, QP1, heel),
        "toe1": foot(leg1, QP1, toe),
        "knee2": thigh2,
        "ankle2": leg2,
        "sole2": foot(leg2, QP2, sole),
        "heel2": foot(leg2, QP2, heel),
        "toe2": foot(leg2, QP2, toe),
        "G_p1": foot(leg1, QP1, com_p),
        "G_p2": foot(leg2, QP2, com_p),
        "G1": {Q2: (0.0, -p.l2), Q1: (0.0, -p.s1)},
        "G2": {Q2: (0.0, -p.s2)},
        "G3": {Q3: (0.0, -p.s2)},
        "G4": {Q3: (0.0, -p.l3), Q4: (0.0, -p.s1)},
        "G5": {Q5: (0.0, p.s5)},
    }


POINT_NAMES: tuple[str, ...] = tuple(_hip_levers(BipedParameters()).keys())


def _lever_arrays(levers: dict[str, dict[int, tuple[float, float]]]) -> tuple[np.ndarray, np.ndarray]:
    lx = np.zeros((len(levers), N_ANGLES))
    ly = np.zeros((len(levers), N_ANGLES))
    for i, per_angle in enumerate(levers.values()):
        for j, (x, y) in per_angle.items():
            lx[i, j], ly[i, j] = x, y
    return lx, ly


def build_chain(params: BipedParameters, support: str) -> PlanarChain:
    """The planar chain of one contact situation.

    Args:
        params: the robot.
        support: ``"general"`` (hip base, 9 coordinates), ``"single"`` (base at
            the stance ankle, foot 1 flat, 6 coordinates) or ``"double"``
            (base at the heel of foot 1 on the ground, 7 coordinates).
    """
    levers = _hip_levers(params)
    lx, ly = _lever_arrays(levers)
    names = tuple(levers.keys())
    fixed = np.zeros(N_ANGLES)
    if support == "general":
        base_point, base_position, floating, free = None, np.zeros(2), True, tuple(range(N_ANGLES))
    elif support == "single":
        base_point, base_position, floating = "ankle1", np.array([0.0, params.h_p]), False
        free = (QP2, Q1, Q2, Q3, Q4, Q5)
    elif support == "double":
        base_point, base_position, floating, free = "heel1", np.zeros(2), False, tuple(range(N_ANGLES))
    else:
        raise ValueError(f"support must be 'general', 'single' or 'double', got {support!r}")
    if base_point is not None:
        # Re-root the tree: every lever relative to the base point.
        b = names.index(base_point)
        lx, ly = lx - lx[b], ly - ly[b]
    body_points = tuple(names.index(c) for c in COM_POINTS)
    masses = np.array([params.m_p, params.m_p, params.m1, params.m2, params.m2, params.m1, params.m5])
    inertias = np.array([params.I_p, params.I_p, params.I1, params.I2, params.I2, params.I1, params.I5])
    for arr in (lx, ly, masses, inertias, base_position, fixed):
        arr.setflags(write=False)
    return PlanarChain(
        point_names=names,
        lever_x=lx,
        lever_y=ly,
        base_position=base_position,
        floating_base=floating,
        free_angles=free,
        fixed_angles=fixed,
        body_points=body_points,
        masses=masses,
        inertias=inertias,
        g=params.g,
    )


def joint_angles(angles: np.ndarray) -> np.ndarray:
    """Relative joint angles θ ``(n, 6)`` from the full absolute angles ``(n, 7)``, (3.28)."""
    return angles @ B_DS


def leg_exchange_matrix(coordinates: str) -> np.ndarray:
    """The leg-exchange permutation E (3.47)–(3.48), (4.5), (4.13).

    Relabelling the legs swaps foot 1 ↔ foot 2, shin 1 ↔ shin 2 and thigh 1 ↔
    thigh 2; the torso angle and the hip position are unchanged (absolute
    angles are symmetric under the relabelling). E is a permutation and an
    involution (E∘E = I).

    Args:
        coordinates: ``"general"`` (9), ``"double"`` (7, gait 3's (4.13),
            derived from this symmetry) or ``"single"`` (6, gaits 1/2 (4.5)).
            ``q_ss`` has no q_p1; at a flat-foot transition both feet are flat
            and still (q_p1 = q_p2 = 0, q̇_p1 = q̇_p2 = 0 in gait 1), so E
            leaves q_p2 in place and swaps the leg links. For gait 2 apply
            the general E to the post-impact general velocity instead.
    """
    if coordinates == "general":
        perm = [QP2, QP1, Q4, Q3, Q2, Q1, Q5, 7, 8]
    elif coordinates == "double":
        perm = [QP2, QP1, Q4, Q3, Q2, Q1, Q5]
    elif coordinates == "single":
        # In q_ss order [q_p2, q1, q2, q3, q4, q5]: q1 ↔ q4, q2 ↔ q3.
        perm = [0, 4, 3, 2, 1, 5]
    else:
        raise ValueError(f"coordinates must be 'general', 'single' or 'double', got {coordinates!r}")
    e = np.zeros((len(perm), len(perm)))
    e[np.arange(len(perm)), perm] = 1.0
    return e
