"""Inverse geometric model of the biped with both feet placed, annex B.

Both legs are two-link chains, so each solution is the law of cosines; the
sign ``elbow`` selects one of the two solutions (the ε = ±1 of (B.4)):

* ``elbow = +1``: the knee bends forward like a human knee, thigh angle ≥ shin
  angle (θ2 = q2 − q1 ≥ 0 on leg 1, θ5 = q4 − q3 ≤ 0 on leg 2);
* ``elbow = −1``: the mirrored, backward-bending solution.

Inputs broadcast against each other; outputs are ``(n, k)`` arrays. A
configuration out of the legs' reach raises a ``ValueError``, or, with
``unreachable="nan"``, gives NaN rows (for vectorised searches that filter them).
"""

from __future__ import annotations

import numpy as np

from .parameters import BipedParameters

#: Slack on |cos κ| ≤ 1 absorbed as rounding (a straight knee computed from its own forward kinematics).
_REACH_ROUNDING = 1e-12


def _unreachable(value: str) -> str:
    if value not in ("raise", "nan"):
        raise ValueError(f"unreachable must be 'raise' or 'nan', got {value!r}")
    return value


def _inputs(**values: object) -> list[np.ndarray]:
    """The named inputs as broadcast 1-D float arrays, or a ValueError naming a bad one."""
    arrays = []
    for name, value in values.items():
        try:
            arr = np.atleast_1d(np.asarray(value, dtype=float))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{name}: expected a number or an array of numbers, got {value!r}") from exc
        if arr.ndim != 1:
            raise ValueError(f"{name}: expected a scalar or a 1-D array, got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name}: non-finite value")
        arrays.append(arr)
    try:
        return list(np.broadcast_arrays(*arrays))
    except ValueError:
        shapes = ", ".join(f"{k} {a.shape}" for k, a in zip(values, arrays, strict=True))
        raise ValueError(f"inputs of different lengths: {shapes}") from None


def _elbow(name: str, value: int) -> int:
    if value not in (1, -1):
        raise ValueError(f"{name} must be +1 (knee forward) or -1 (knee backward), got {value!r}")
    return int(value)


def two_link(
    dx: np.ndarray,
    dy: np.ndarray,
    l_thigh: float,
    l_shin: float,
    elbow: int,
    what: str,
    unreachable: str = "raise",
) -> tuple[np.ndarray, np.ndarray]:
    """Absolute thigh and shin angles putting the ankle at (dx, dy) from the hip.

    Solves l_thigh (sin φ_t, −cos φ_t) + l_shin (sin φ_s, −cos φ_s) = (dx, dy),
    the systems of type 7 / type 3 of (B.2)–(B.8).

    Raises:
        ValueError: naming ``what`` when the ankle is out of the leg's reach and ``unreachable="raise"``.
    """
    dist2 = dx * dx + dy * dy
    cos_k = (dist2 - l_thigh**2 - l_shin**2) / (2.0 * l_thigh * l_shin)
    out_of_reach = np.abs(cos_k) > 1.0 + _REACH_ROUNDING
    if unreachable == "nan":
        cos_k = np.where(out_of_reach, np.nan, cos_k)
    elif np.any(out_of_reach):
        i = int(np.argmax(np.abs(cos_k)))
        dist = float(np.sqrt(np.ravel(dist2)[i]))
        raise ValueError(
            f"{what}: hip-to-ankle distance {dist:.6g} m is out of the leg's reach "
            f"[{abs(l_thigh - l_shin):.6g}, {l_thigh + l_shin:.6g}] m"
        )
    kappa = elbow * np.arccos(np.clip(cos_k, -1.0, 1.0))  # knee angle φ_t − φ_s
    psi = np.arctan2(dx, -dy)  # direction of the hip→ankle line
    alpha = np.arctan2(l_shin * np.sin(kappa), l_thigh + l_shin * np.cos(kappa))
    thigh = psi + alpha
    return thigh, thigh - kappa


def flat_feet(
    params: BipedParameters,
    x_h: np.ndarray | float,
    y_h: np.ndarray | float,
    q5: np.ndarray | float,
    d: np.ndarray | float,
    elbow_stance: int = 1,
    elbow_swing: int = 1,
    unreachable: str = "raise",
) -> np.ndarray:
    """Both feet flat on the ground, swing ankle a step d ahead, annex B.1.

    Args:
        x_h, y_h: hip position relative to the stance ankle (m), (B.1).
        q5: torso angle (rad), carried through.
        d: step length between the ankle axes (m), (B.9).
        elbow_stance, elbow_swing: solution of each leg.

    Returns:
        ``q_ss`` ``(n, 6)`` = [q_p2 = 0, q1, q2, q3, q4, q5].
    """
    e1, e2 = _elbow("elbow_stance", elbow_stance), _elbow("elbow_swing", elbow_swing)
    mode = _unreachable(unreachable)
    x_h, y_h, q5, d = _inputs(x_h=x_h, y_h=y_h, q5=q5, d=d)
    q2, q1 = two_link(-x_h, -y_h, params.l2, params.l1, e1, "stance leg (flat feet)", mode)
    q3, q4 = two_link(d - x_h, -y_h, params.l3, params.l4, e2, "swing leg (flat feet)", mode)
    return np.stack([np.zeros_like(q1), q1, q2, q3, q4, q5], axis=1)


def heel_toe(
    params: BipedParameters,
    q_p1: np.ndarray | float,
    q_p2: np.ndarray | float,
    q1: np.ndarray | float,
    q2: np.ndarray | float,
    q5: np.ndarray | float,
    d: np.ndarray | float,
    elbow: int = 1,
    unreachable: str = "raise",
) -> np.ndarray:
    """Gait 3 double support: heel of front foot 1 and toe of rear foot 2 on the ground, annex B.2.

    The swing-leg angles q3, q4 follow from the others, (B.17)–(B.28).

    Args:
        q_p1, q_p2, q1, q2, q5: the given absolute angles (rad).
        d: horizontal distance from heel 1 back to toe 2 (m), (B.18).
        elbow: solution of leg 2.

    Returns:
        ``q_ds`` ``(n, 7)`` = [q_p1, q_p2, q1, q2, q3, q4, q5], in the frame with heel 1 at the origin.
    """
    e = _elbow("elbow", elbow)
    mode = _unreachable(unreachable)
    q_p1, q_p2, q1, q2, q5, d = _inputs(q_p1=q_p1, q_p2=q_p2, q1=q1, q2=q2, q5=q5, d=d)
    p = params
    # Hip relative to heel 1: minus the heel's lever from the hip, (B.19) A.
    heel_x = p.l2 * np.sin(q2) + p.l1 * np.sin(q1) - p.l_p * np.cos(q_p1) + p.h_p * np.sin(q_p1)
    heel_y = -p.l2 * np.cos(q2) - p.l1 * np.cos(q1) - p.l_p * np.sin(q_p1) - p.h_p * np.cos(q_p1)
    hip_x, hip_y = -heel_x, -heel_y
    # Ankle 2 from toe 2 at (−d, 0): minus the toe's lever from the ankle, (B.20) C.
    toe = p.toe_length
    ankle2_x = -d - (toe * np.cos(q_p2) + p.h_p * np.sin(q_p2))
    ankle2_y = -(toe * np.sin(q_p2) - p.h_p * np.cos(q_p2))
    q3, q4 = two_link(ankle2_x - hip_x, ankle2_y - hip_y, p.l3, p.l4, e, "rear leg (heel-toe double support)", mode)
    return np.stack([q_p1, q_p2, q1, q2, q3, q4, q5], axis=1)
