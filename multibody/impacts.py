"""Passive, inelastic, instantaneous impacts without slip, §3.6, in general coordinates.

Every impact map solves the same system (3.35), (3.39), (3.42), (3.45), (3.46):

    [ A   −Jᵀ ] [ q̇⁺ ]   [ A q̇⁻ ]
    [ J    0  ] [ I  ] = [  0   ]

A the general inertia matrix (9×9), J the stacked Jacobians of what is held
after the impact, I the impulses. q̇⁺ is the kinetic-metric projection of q̇⁻
on {J q̇ = 0}, so the held points end at rest and kinetic energy never grows.

Kinds (foot 1 / foot 2 as labelled at the instant of the impact):

========================  ======================================================  ===========
kind                      held after the impact                                   equation
========================  ======================================================  ===========
``"flat"``                foot 2 flat (sole point below ankle 2 and q_p2)          (3.35)
``"heel"``                heel of foot 1 (front) and toe of foot 2 (rear)          (3.39)
``"toe"``                 foot 1 flat (the front foot's toe lands)                 (3.42)
``"flat_knee_locked"``    foot 2 flat and knee 2 locked (new stance knee)          (3.45)
``"toe_knee_locked"``     foot 1 flat and knee 1 locked                            (3.46)
``"rear_toe"``            foot 1 flat and toe 2 (the rear foot's toe comes back)   see below
``"rear_toe_knee_locked"`` as ``"rear_toe"``, knee 1 locked                        see below
``"rear_heel"``           foot 1 flat and heel 2 (the rear foot's heel comes back) see below
``"rear_heel_knee_locked"`` as ``"rear_heel"``, knee 1 locked                      see below
========================  ======================================================  ===========

``"rear_toe"`` is not one of the thesis' impacts: it is the same rigid, inelastic, no-slip contact applied to a
foot that is leaving the ground and comes back onto its toe before it has left (a co-simulated walk whose
actuators lag the optimum's zero-velocity lift-off, (4.9), (4.23)). Foot 1 (the stance foot) stays flat, toe 2
is held where it touches; foot 2 may turn about its toe. :mod:`multibody.exudyn_simulation` then holds toe 2
until its normal reaction vanishes. ``"rear_heel"`` is its mirror: the leaving foot comes back onto its heel (it
tips toe up, heel down, as the electric drive's lag made it within 1–2 ms of chapter-5 gait-1 exchanges), heel 2 is
held where it touches and foot 2 may turn about it.

Sliding rear toe (``friction=c`` with ``"rear_toe"``/``"rear_toe_knee_locked"``; the same for the heel with
``"rear_heel"``/``"rear_heel_knee_locked"``). Where the no-slip impulse
would leave the friction cone, |I2x| > μ I2y, the toe slides through the impact (Coulomb's law for impacts, the
impulse on the cone's edge): its normal velocity ends at zero, its tangential one stays free, and the tangential
impulse is c times the normal one, c = ±μ against the slip. The system becomes

    [ A   −Wᵀ ] [ q̇⁺ ]   [ A q̇⁻ ]
    [ C    0  ] [ I' ] = [  0   ]

with C the held rows without the toe's x row, W = C but for the toe's y row, J_y + c J_x, and I2x = c I2y. The
kinetic energy cannot grow while the toe keeps sliding against the friction, which the caller checks.

For gait 3 the state at the end of single support is relabelled with the leg
exchange E *before* the heel impact, as (4.12) does, so that foot 1 is the
front foot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._arrays import Array, array_namespace
from .chain import PlanarChain

IMPACT_KINDS: tuple[str, ...] = (
    "flat",
    "heel",
    "toe",
    "flat_knee_locked",
    "toe_knee_locked",
    "rear_toe",
    "rear_toe_knee_locked",
    "rear_heel",
    "rear_heel_knee_locked",
)

#: The rear-foot contacts (foot 1 flat and one point of foot 2 held) and the point of foot 2 each holds.
REAR_KINDS: dict[str, str] = {
    "rear_toe": "toe",
    "rear_toe_knee_locked": "toe",
    "rear_heel": "heel",
    "rear_heel_knee_locked": "heel",
}

#: Knee Jacobians (C.4)–(C.5): rows of d(θ)/dq for the relative knee angles.
#: Knee 1: θ2 = q2 − q1; knee 2: θ5 = q4 − q3.
KNEE_JACOBIAN = {
    1: np.array([0, 0, -1, 1, 0, 0, 0, 0, 0], dtype=float),
    2: np.array([0, 0, 0, 0, -1, 1, 0, 0, 0], dtype=float),
}


@dataclass(frozen=True)
class ImpactResult:
    """Outcome of an impact map.

    Attributes:
        dq_plus: post-impact general velocity ``(9,)`` or ``(n, 9)``.
        impulse: impulses ``(m,)`` or ``(n, m)`` in the order of ``labels`` (N·s, N·m·s).
        labels: component names, e.g. ``("I2x", "I2y", "M2")`` for a flat foot 2.
        kinetic_energy_before, kinetic_energy_after: ``()`` or ``(n,)`` (J).
    """

    dq_plus: np.ndarray
    impulse: np.ndarray
    labels: tuple[str, ...]
    kinetic_energy_before: np.ndarray
    kinetic_energy_after: np.ndarray

    def component(self, label: str) -> np.ndarray:
        """One impulse component by name."""
        if label not in self.labels:
            raise ValueError(f"unknown impulse component {label!r}; this impact has {', '.join(self.labels)}")
        return self.impulse[..., self.labels.index(label)]


def flat_foot_jacobian(chain: PlanarChain, q: Array, foot: int) -> Array:
    """Jacobian ``(n, 3, 9)`` of the flat foot: the sole point below the ankle and the foot angle, (C.3), (C.13)."""
    xp = array_namespace(q)
    sole = chain.point_index(f"sole{foot}")
    jac = chain.jacobians(q, [sole])[:, 0]
    row = np.zeros((1, 1, chain.n_coordinates))
    row[0, 0, foot - 1] = 1.0  # q_p1 or q_p2 column
    rot = xp.broadcast_to(xp.asarray(row, dtype=jac.dtype), (q.shape[0], 1, chain.n_coordinates))
    return xp.concatenate([jac, rot], axis=1)


def point_jacobian(chain: PlanarChain, q: np.ndarray, point: str) -> np.ndarray:
    """Jacobian ``(n, 2, ndof)`` of a named point, e.g. heel (C.10) or toe (C.11)."""
    return chain.jacobians(q, [chain.point_index(point)])[:, 0]


def contact_jacobian(chain: PlanarChain, q: Array, kind: str) -> tuple[Array, tuple[str, ...]]:
    """Stacked Jacobian of what an impact of ``kind`` holds, and the impulse labels."""
    xp = array_namespace(q)
    n = q.shape[0]

    def knee(leg: int) -> Array:
        return xp.broadcast_to(xp.asarray(KNEE_JACOBIAN[leg], dtype=q.dtype), (n, 1, 9))

    if kind == "flat":
        return flat_foot_jacobian(chain, q, 2), ("I2x", "I2y", "M2")
    if kind == "heel":
        jac = xp.concatenate([point_jacobian(chain, q, "heel1"), point_jacobian(chain, q, "toe2")], axis=1)
        return jac, ("I1x_heel", "I1y_heel", "I2x_toe", "I2y_toe")
    if kind == "toe":
        return flat_foot_jacobian(chain, q, 1), ("I1x", "I1y", "M1")
    if kind == "flat_knee_locked":
        jac = xp.concatenate([flat_foot_jacobian(chain, q, 2), knee(2)], axis=1)
        return jac, ("I2x", "I2y", "M2", "Ik2")
    if kind == "toe_knee_locked":
        jac = xp.concatenate([flat_foot_jacobian(chain, q, 1), knee(1)], axis=1)
        return jac, ("I1x", "I1y", "M1", "Ik1")
    if kind in REAR_KINDS:
        point = REAR_KINDS[kind]
        parts = [flat_foot_jacobian(chain, q, 1), point_jacobian(chain, q, f"{point}2")]
        labels = ("I1x", "I1y", "M1", f"I2x_{point}", f"I2y_{point}")
        if kind.endswith("_knee_locked"):
            return xp.concatenate([*parts, knee(1)], axis=1), (*labels, "Ik1")
        return xp.concatenate(parts, axis=1), labels
    raise ValueError(f"kind must be one of {', '.join(map(repr, IMPACT_KINDS))}; got {kind!r}")


def solve_impact(mass: Array, jac: Array, dq_minus: Array) -> tuple[Array, Array]:
    """Solve the impact system above for ``(q̇⁺, I)``; ``mass (n, k, k)``, ``jac (n, m, k)``, ``dq_minus (n, k)``."""
    xp = array_namespace(mass, jac, dq_minus)
    n, k, _ = mass.shape
    m = jac.shape[1]
    top = xp.concatenate([mass, -xp.swapaxes(jac, 1, 2)], axis=2)
    bottom = xp.concatenate([jac, xp.zeros((n, m, m), dtype=jac.dtype)], axis=2)
    system = xp.concatenate([top, bottom], axis=1)
    rhs = xp.concatenate([xp.einsum("nij,nj->ni", mass, dq_minus), xp.zeros((n, m), dtype=mass.dtype)], axis=1)
    sol = xp.linalg.solve(system, rhs[..., None])[..., 0]
    return sol[:, :k], sol[:, k:]


def solve_sliding_impact(
    mass: np.ndarray, jac: np.ndarray, dq_minus: np.ndarray, tangential: int, normal: int, c: float | np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The impact system with the contact of rows ``tangential`` and ``normal`` of ``jac`` sliding (module
    docstring): its tangential velocity free, its tangential impulse ``c`` (scalar or ``(n,)``) times the normal
    one. Returns ``(q̇⁺ (n, k), I (n, m))`` with every impulse of ``jac``'s rows, the tangential one c I_normal."""
    n, k, _ = mass.shape
    m = jac.shape[1]
    c = np.broadcast_to(np.asarray(c, dtype=float), (n,))
    keep = [i for i in range(m) if i != tangential]
    held = jac[:, keep]
    acting = held.copy()
    acting[:, keep.index(normal)] += c[:, None] * jac[:, tangential]
    system = np.zeros((n, k + m - 1, k + m - 1))
    system[:, :k, :k] = mass
    system[:, :k, k:] = -np.swapaxes(acting, 1, 2)
    system[:, k:, :k] = held
    rhs = np.concatenate([np.einsum("nij,nj->ni", mass, dq_minus), np.zeros((n, m - 1))], axis=1)
    sol = np.linalg.solve(system, rhs[..., None])[..., 0]
    impulses = np.empty((n, m))
    impulses[:, keep] = sol[:, k:]
    impulses[:, tangential] = c * impulses[:, normal]
    return sol[:, :k], impulses


#: The impact kinds whose contact can slide (``friction``): the rear toe's and the rear heel's.
SLIDING_KINDS = ("rear_toe", "rear_toe_knee_locked", "rear_heel", "rear_heel_knee_locked")


def impact(
    chain: PlanarChain, kind: str, q: np.ndarray, dq: np.ndarray, friction: float | np.ndarray | None = None
) -> ImpactResult:
    """Impact map of ``kind`` on general coordinates ``q, dq (n, 9)``; ``friction`` = c (scalar or ``(n,)``): the
    rear toe slides through it (module docstring)."""
    jac, labels = contact_jacobian(chain, q, kind)
    mass = chain.mass_matrix(q)
    if friction is None:
        dq_plus, impulses = solve_impact(mass, jac, dq)
    else:
        if kind not in SLIDING_KINDS:
            raise ValueError(
                f"friction: only the rear toe or heel slides through an impact ({SLIDING_KINDS}); got {kind!r}"
            )
        dq_plus, impulses = solve_sliding_impact(
            np.asarray(mass),
            np.asarray(jac),
            np.asarray(dq),
            labels.index(f"I2x_{REAR_KINDS[kind]}"),
            labels.index(f"I2y_{REAR_KINDS[kind]}"),
            np.asarray(friction, dtype=float),
        )
    ke = 0.5 * np.einsum("ni,nij,nj->n", dq, mass, dq)
    ke_plus = 0.5 * np.einsum("ni,nij,nj->n", dq_plus, mass, dq_plus)
    return ImpactResult(
        dq_plus=dq_plus,
        impulse=impulses,
        labels=labels,
        kinetic_energy_before=ke,
        kinetic_energy_after=ke_plus,
    )
