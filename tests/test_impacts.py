"""Impact maps: contact velocity zeroed, kinetic energy never created, momentum balanced."""

from __future__ import annotations

import numpy as np
import pytest

from multibody import IMPACT_KINDS, Biped
from multibody.impacts import contact_jacobian, point_jacobian, solve_impact

#: Post-impact velocity of the held points (m/s, rad/s): the issue's bound.
CONTACT_VELOCITY = 1e-10
#: Kinetic energy may not grow; rounding on O(10–100) J allows 1e-12 relative.
ENERGY_ROUNDING = 1e-12
#: Momentum balances computed from link velocities agree with the impulses to rounding (N·s on O(10)).
MOMENTUM = 1e-10
N_STATES = 1000


def _null_space_projection(jac: np.ndarray, v: np.ndarray) -> np.ndarray:
    """v minus its component that moves the constrained points: v − J⁺ J v."""
    return v - np.einsum("nij,nj->ni", np.linalg.pinv(jac), np.einsum("nij,nj->ni", jac, v))


def _approaching(biped: Biped, q: np.ndarray, dq: np.ndarray, point: str) -> np.ndarray:
    """dq with its sign flipped where ``point`` moves up, so that it strikes the ground (constraints are linear)."""
    vy = biped.general.velocities(q, dq, [biped.general.point_index(point)])[:, 0, 1]
    return dq * np.where(vy > 0, -1.0, 1.0)[:, None]


def _reachable_heel_toe(biped: Biped, rng: np.random.Generator, n: int, **ranges: tuple[float, float]) -> np.ndarray:
    """n heel-toe double-support configurations (annex B.2) drawn uniformly in ``ranges``, unreachable ones redrawn."""
    found: list[np.ndarray] = []
    while sum(len(f) for f in found) < n:
        draw = {k: rng.uniform(lo, hi, 4 * n) for k, (lo, hi) in ranges.items()}
        q_ds = biped.heel_toe_configuration(q5=rng.uniform(-0.2, 0.2, 4 * n), unreachable="nan", **draw)
        found.append(q_ds[np.all(np.isfinite(q_ds), axis=1)])
    return np.concatenate(found)[:n]


def admissible_pre_impact(biped: Biped, kind: str, rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
    """Random configurations at the instant of ``kind`` and velocities that respect the contacts already held.

    flat*: both feet flat (annex B.1), foot 1 at rest, the swing sole moving down.
    heel:  front heel 1 and rear toe 2 on the ground with the rear foot flat and at rest (end of single support,
           legs already exchanged), heel 1 moving down.
    toe*:  front foot flat, rear heel lifted (annex B.2), heel 1 and toe 2 at rest, toe 1 landing.
    rear_toe*: both feet flat (annex B.1), the stance foot 1 at rest, toe 2 of the leaving foot coming back down.
    rear_heel*: the same with heel 2 coming back down.
    """
    if kind.startswith("rear_"):
        d = rng.uniform(0.2, 0.5, n)
        q_ss = biped.flat_feet_configuration(
            x_h=d * rng.uniform(0.35, 0.65, n), y_h=rng.uniform(0.6, 0.68, n), q5=rng.uniform(-0.2, 0.2, n), d=d
        )
        q = biped.to_general(q_ss, support="single")[0]
        dq = _null_space_projection(biped.foot_jacobian(q, 1), rng.uniform(-2.0, 2.0, (n, 9)))
        point = "toe2" if kind.startswith("rear_toe") else "heel2"
        return q, _approaching(biped, q, dq, point)
    if kind.startswith("flat"):
        d = rng.uniform(0.2, 0.5, n)
        q_ss = biped.flat_feet_configuration(
            x_h=d * rng.uniform(0.35, 0.65, n), y_h=rng.uniform(0.6, 0.68, n), q5=rng.uniform(-0.2, 0.2, n), d=d
        )
        dq_ss = rng.uniform(-2.0, 2.0, (n, 6))
        q, dq = biped.to_general(q_ss, dq_ss, support="single")
        return q, _approaching(biped, q, dq, "sole2")
    if kind == "heel":
        q_ds = _reachable_heel_toe(
            biped, rng, n, q_p1=(0.05, 0.3), q_p2=(0.0, 0.0), q1=(0.1, 0.4), q2=(0.1, 0.45), d=(0.05, 0.3)
        )
        q = biped.to_general(q_ds, support="double")[0]
        held = biped.foot_jacobian(q, 2)  # the rear foot is flat and still
        dq = _null_space_projection(held, rng.uniform(-2.0, 2.0, (n, 9)))
        return q, _approaching(biped, q, dq, "heel1")
    q_ds = _reachable_heel_toe(
        biped, rng, n, q_p1=(0.0, 0.0), q_p2=(-0.5, -0.05), q1=(-0.1, 0.3), q2=(0.0, 0.4), d=(0.05, 0.35)
    )
    q = biped.to_general(q_ds, support="double")[0]
    held = np.concatenate([point_jacobian(biped.general, q, "heel1"), point_jacobian(biped.general, q, "toe2")], 1)
    dq = _null_space_projection(held, rng.uniform(-2.0, 2.0, (n, 9)))
    return q, _approaching(biped, q, dq, "toe1")


@pytest.mark.parametrize("kind", IMPACT_KINDS)
def test_impact_zeroes_contact_velocity_and_never_creates_energy(
    biped: Biped, rng: np.random.Generator, kind: str
) -> None:
    q, dq = admissible_pre_impact(biped, kind, rng, N_STATES)
    assert q.shape[0] == N_STATES
    res = biped.impact(kind, q, dq)
    jac, _ = contact_jacobian(biped.general, q, kind)
    assert np.max(np.abs(np.einsum("nij,nj->ni", jac, res.dq_plus))) < CONTACT_VELOCITY
    ke_minus = biped.general.kinetic_energy(q, dq)
    ke_plus = biped.general.kinetic_energy(q, res.dq_plus)
    assert np.all(ke_plus <= ke_minus * (1.0 + ENERGY_ROUNDING))
    assert np.allclose(res.kinetic_energy_before, ke_minus) and np.allclose(res.kinetic_energy_after, ke_plus)


def _momenta(biped: Biped, q: np.ndarray, dq: np.ndarray, about: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ch = biped.general
    v = ch.velocities(q, dq, list(ch.body_points))
    linear = np.einsum("npi,p->ni", v, ch.masses)
    return linear, ch.angular_momentum(q, dq, about)


@pytest.mark.parametrize("kind", ["flat", "toe"])
def test_flat_foot_impulse_balances_momentum(biped: Biped, rng: np.random.Generator, kind: str) -> None:
    """Linear momentum jumps by the impulse force; angular momentum about the sole point by its moment."""
    q, dq = admissible_pre_impact(biped, kind, rng, 300)
    res = biped.impact(kind, q, dq)
    foot = 2 if kind == "flat" else 1
    sole = biped.general.positions(q, [biped.general.point_index(f"sole{foot}")])[:, 0]
    l0, h0 = _momenta(biped, q, dq, sole)
    l1, h1 = _momenta(biped, q, res.dq_plus, sole)
    force = np.stack([res.component(f"I{foot}x"), res.component(f"I{foot}y")], axis=1)
    assert np.max(np.abs(l1 - l0 - force)) < MOMENTUM
    assert np.max(np.abs(h1 - h0 - res.component(f"M{foot}"))) < MOMENTUM
    # About the centre of the impulse on the ground (where its moment vanishes, cf. (4.22)) nothing changes.
    centre = sole.copy()
    centre[:, 0] += res.component(f"M{foot}") / force[:, 1]
    _, hc0 = _momenta(biped, q, dq, centre)
    _, hc1 = _momenta(biped, q, res.dq_plus, centre)
    assert np.max(np.abs(hc1 - hc0)) < MOMENTUM * 10


def test_point_impact_conserves_angular_momentum_about_the_impact_point(biped: Biped, rng: np.random.Generator) -> None:
    """A passive impact on one point (the heel of a free-flying robot) conserves H about that point."""
    q, dq = admissible_pre_impact(biped, "heel", rng, 300)
    ch = biped.general
    jac = point_jacobian(ch, q, "heel1")
    dq_plus, impulse = solve_impact(ch.mass_matrix(q), jac, dq)
    heel = ch.positions(q, [ch.point_index("heel1")])[:, 0]
    l0, h0 = _momenta(biped, q, dq, heel)
    l1, h1 = _momenta(biped, q, dq_plus, heel)
    assert np.max(np.abs(h1 - h0)) < MOMENTUM
    assert np.max(np.abs(l1 - l0 - impulse)) < MOMENTUM
    assert np.max(np.abs(np.einsum("nij,nj->ni", jac, dq_plus))) < CONTACT_VELOCITY


def test_heel_impact_balances_momentum_about_the_rear_toe(biped: Biped, rng: np.random.Generator) -> None:
    q, dq = admissible_pre_impact(biped, "heel", rng, 300)
    res = biped.impact("heel", q, dq)
    ch = biped.general
    toe = ch.positions(q, [ch.point_index("toe2")])[:, 0]
    heel = ch.positions(q, [ch.point_index("heel1")])[:, 0]
    _, h0 = _momenta(biped, q, dq, toe)
    _, h1 = _momenta(biped, q, res.dq_plus, toe)
    arm = heel - toe
    moment = arm[:, 0] * res.component("I1y_heel") - arm[:, 1] * res.component("I1x_heel")
    assert np.max(np.abs(h1 - h0 - moment)) < MOMENTUM


def test_knee_locked_impacts_lock_the_named_knee(biped: Biped, rng: np.random.Generator) -> None:
    q, dq = admissible_pre_impact(biped, "flat", rng, 200)
    res = biped.impact("flat_knee_locked", q, dq)
    theta_rate = biped.joint_rates(res.dq_plus, "general")
    assert np.max(np.abs(theta_rate[:, 4])) < CONTACT_VELOCITY  # knee 2 (θ5), the new stance knee
    q, dq = admissible_pre_impact(biped, "toe", rng, 200)
    res = biped.impact("toe_knee_locked", q, dq)
    assert np.max(np.abs(biped.joint_rates(res.dq_plus, "general")[:, 1])) < CONTACT_VELOCITY  # knee 1 (θ2)
    assert res.labels[-1] == "Ik1"


def test_single_sample_and_zero_heel_velocity(biped: Biped, rng: np.random.Generator) -> None:
    """Gait 3's NOTE: a heel contact at zero heel velocity is no impact at all."""
    q, dq = admissible_pre_impact(biped, "heel", rng, 50)
    q0, dq0 = q[0], dq[0]
    jac = np.concatenate([point_jacobian(biped.general, q0[None], "heel1")[0], biped.foot_jacobian(q0, 2)])
    still = dq0 - np.linalg.pinv(jac) @ (jac @ dq0)  # heel 1 and foot 2 at rest
    res = biped.impact("heel", q0, still)
    assert res.dq_plus.shape == (9,) and res.impulse.shape == (4,)
    assert np.max(np.abs(res.dq_plus - still)) < 1e-12
    assert np.max(np.abs(res.impulse)) < 1e-10


# ------------------------------------------------------------------------------------------- sliding rear toe
#: The sliding impact's friction coefficient (multibody.parameters: μ of the HYDROID feet).
MU = 0.9


def _sliding(biped: Biped, q: np.ndarray, dq: np.ndarray, point: str = "toe") -> tuple[object, np.ndarray, np.ndarray]:
    """The no-slip rear-toe (rear-heel) impact, and where its impulse leaves the cone the sliding one (c = ±μ with its
    sign)."""
    stick = biped.impact(f"rear_{point}", q, dq)
    ix, iy = stick.component(f"I2x_{point}"), stick.component(f"I2y_{point}")
    out = (iy > 0) & (np.abs(ix) > MU * iy)
    c = np.copysign(MU, ix[out])
    return stick, out, c


@pytest.mark.parametrize("point", ["toe", "heel"])
def test_sliding_rear_toe_impact_stops_the_toe_normally_and_never_creates_energy(
    biped: Biped, rng: np.random.Generator, point: str
) -> None:
    """Where the no-slip impulse leaves the friction cone the toe slides through the impact (multibody.impacts,
    "Sliding rear toe"): foot 1 and toe 2's normal velocity end at zero, the impulse lies on the cone's edge
    (I2x = c I2y), the toe slides on against the friction (c ẋ⁺ < 0, not reversed), and the kinetic energy does not
    grow, less is lost than by sticking, wherever the slide is consistent. The same for the rear heel."""
    kind, name = f"rear_{point}", f"{point}2"
    q, dq = admissible_pre_impact(biped, kind, rng, N_STATES)
    dq = dq + 3.0 * rng.uniform(-1.0, 1.0, (N_STATES, 1)) * point_jacobian(biped.general, q, name)[:, 0]
    stick, out, c = _sliding(biped, q, dq, point)
    assert out.sum() > 100, "the draw has impacts outside the cone"
    q, dq = q[out], dq[out]
    res = biped.impact(kind, q, dq, friction=c)
    flat1 = contact_jacobian(biped.general, q, "toe")[0]
    toe = point_jacobian(biped.general, q, name)
    assert np.max(np.abs(np.einsum("nij,nj->ni", flat1, res.dq_plus))) < CONTACT_VELOCITY
    v_toe = np.einsum("nij,nj->ni", toe, res.dq_plus)
    assert np.max(np.abs(v_toe[:, 1])) < CONTACT_VELOCITY
    np.testing.assert_array_equal(res.component(f"I2x_{point}"), c * res.component(f"I2y_{point}"))
    # Consistent where the ground pushes (I2y > 0) and the toe slides on against the friction (c ẋ⁺ < 0); elsewhere
    # the sliding impulse pulls (I2y < 0): rigid Coulomb contact has no solution of either kind, and the walk reports
    # (4.21) there. Measured: 91 % consistent, every one sliding on.
    consistent = (res.component(f"I2y_{point}") > 0) & (c * v_toe[:, 0] < 0)
    assert consistent.mean() > 0.8, consistent.mean()
    ke_before, ke_after = res.kinetic_energy_before[consistent], res.kinetic_energy_after[consistent]
    assert np.all(ke_after <= ke_before * (1.0 + ENERGY_ROUNDING))
    assert np.all(ke_after >= stick.kinetic_energy_after[out][consistent] * (1.0 - ENERGY_ROUNDING)), (
        "sticking loses more"
    )
    # Momentum: the robot's linear momentum jumps by the impulses on foot 1 and toe 2.
    l0, _ = _momenta(biped, q, dq, np.zeros((len(q), 2)))
    l1, _ = _momenta(biped, q, res.dq_plus, np.zeros((len(q), 2)))
    force = np.stack(
        [res.component("I1x") + res.component(f"I2x_{point}"), res.component("I1y") + res.component(f"I2y_{point}")],
        axis=1,
    )
    assert np.max(np.abs(l1 - l0 - force)) < MOMENTUM


@pytest.mark.parametrize("point", ["toe", "heel"])
def test_sliding_rear_toe_impact_agrees_with_exudyn_and_rejects_other_kinds(
    biped: Biped, rng: np.random.Generator, point: str
) -> None:
    """Exudyn's own impact map (its mass matrix and marker Jacobians) with the same friction: the same q̇⁺ and
    impulses to rounding; the knee-locked variant also holds knee 1. Only the rear toe and heel slide."""
    from multibody.exudyn_model import ExudynBiped

    q, dq = admissible_pre_impact(biped, f"rear_{point}", rng, 40)
    dq = dq + 3.0 * rng.uniform(-1.0, 1.0, (40, 1)) * point_jacobian(biped.general, q, f"{point}2")[:, 0]
    _, out, c = _sliding(biped, q, dq, point)
    floating = ExudynBiped("floating")
    for kind in (f"rear_{point}", f"rear_{point}_knee_locked"):
        for qi, dqi, ci in zip(q[out][:8], dq[out][:8], c[:8], strict=False):
            analytic = biped.impact(kind, qi, dqi, friction=ci)
            dq_plus, impulse, labels = floating.impact(kind, qi, dqi, friction=ci)
            assert labels == analytic.labels
            assert np.max(np.abs(dq_plus - analytic.dq_plus)) < 1e-10
            assert np.max(np.abs(impulse - analytic.impulse)) < 1e-10
    with pytest.raises(ValueError, match="only the rear toe or heel slides"):
        biped.impact("flat", q[0], dq[0], friction=MU)
    with pytest.raises(ValueError, match="only the rear toe or heel slides"):
        floating.impact("heel", q[0], dq[0], friction=MU)
