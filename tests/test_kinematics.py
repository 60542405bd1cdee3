"""Kinematics against the thesis' own formulas (annex C, (E.1)), the inverse geometric model, the leg exchange."""

from __future__ import annotations

import numpy as np
import pytest

from multibody import HYDROID, Biped, leg_exchange_matrix

from .conftest import random_states

#: Forward kinematics of the inverse geometric model reproduce their inputs (issue #2).
IGM = 1e-12
#: Complex-step Jacobians and closed forms agree to rounding (m/rad).
JAC = 1e-12
P = HYDROID


def thesis_points(q: np.ndarray) -> dict[str, np.ndarray]:
    """Points of the general model as the thesis writes them: (C.2), (C.8), (C.9), (C.12), (E.1)."""
    qp1, qp2, q1, q2, q3, q4, q5, xh, yh = q.T
    s, c = np.sin, np.cos
    lt = P.toe_length
    xy = lambda x, y: np.stack([x, y], axis=-1)  # noqa: E731
    return {
        "sole2": xy(
            xh + P.l3 * s(q3) + P.l4 * s(q4) + P.h_p * s(qp2), yh - P.l3 * c(q3) - P.l4 * c(q4) - P.h_p * c(qp2)
        ),
        "heel1": xy(
            xh + P.l1 * s(q1) + P.l2 * s(q2) - P.l_p * c(qp1) + P.h_p * s(qp1),
            yh - P.l1 * c(q1) - P.l2 * c(q2) - P.l_p * s(qp1) - P.h_p * c(qp1),
        ),
        "toe2": xy(
            xh + P.l3 * s(q3) + P.l4 * s(q4) + lt * c(qp2) + P.h_p * s(qp2),
            yh - P.l3 * c(q3) - P.l4 * c(q4) + lt * s(qp2) - P.h_p * c(qp2),
        ),
        "sole1": xy(
            xh + P.l1 * s(q1) + P.l2 * s(q2) + P.h_p * s(qp1), yh - P.l1 * c(q1) - P.l2 * c(q2) - P.h_p * c(qp1)
        ),
        "G1": xy(xh + P.l2 * s(q2) + P.s1 * s(q1), yh - P.l2 * c(q2) - P.s1 * c(q1)),
        "G2": xy(xh + P.s2 * s(q2), yh - P.s2 * c(q2)),
        "G3": xy(xh + P.s2 * s(q3), yh - P.s2 * c(q3)),
        "G4": xy(xh + P.l3 * s(q3) + P.s1 * s(q4), yh - P.l3 * c(q3) - P.s1 * c(q4)),
        "G5": xy(xh - P.s5 * s(q5), yh + P.s5 * c(q5)),
        "G_p1": xy(
            xh + P.l2 * s(q2) + P.l1 * s(q1) + P.S_px * c(qp1) + P.S_py * s(qp1),
            yh - P.l2 * c(q2) - P.l1 * c(q1) + P.S_px * s(qp1) - P.S_py * c(qp1),
        ),
        "G_p2": xy(
            xh + P.l3 * s(q3) + P.l4 * s(q4) + P.S_px * c(qp2) + P.S_py * s(qp2),
            yh - P.l3 * c(q3) - P.l4 * c(q4) + P.S_px * s(qp2) - P.S_py * c(qp2),
        ),
    }


def test_points_match_thesis_formulas(biped: Biped, rng: np.random.Generator) -> None:
    q, _, _ = random_states(rng, 200, 9, spread=1.0)
    ours = biped.positions(q, "general", tuple(thesis_points(q[:1]).keys()))
    for name, expected in thesis_points(q).items():
        assert np.max(np.abs(ours[name] - expected)) < 1e-14, name


@pytest.mark.parametrize("point", ["sole1", "sole2", "heel1", "toe2", "G5", "G_p2"])
def test_jacobians_are_derivatives_of_the_thesis_positions(biped: Biped, rng: np.random.Generator, point: str) -> None:
    """(C.3), (C.10), (C.11), (C.13): our Jacobians against complex-step derivatives of the thesis' positions."""
    q, _, _ = random_states(rng, 50, 9, spread=1.0)
    h = 1e-30
    expected = np.stack([thesis_points(q + 1j * h * np.eye(9)[j])[point].imag / h for j in range(9)], axis=-1)
    assert np.max(np.abs(biped.jacobian(point, q) - expected)) < JAC


def test_foot_jacobian_rows(biped: Biped, rng: np.random.Generator) -> None:
    """(C.3)/(C.13): the sole point below the ankle plus the foot rotation row."""
    q, _, _ = random_states(rng, 10, 9)
    for foot in (1, 2):
        jac = biped.foot_jacobian(q, foot)
        assert jac.shape == (10, 3, 9)
        assert np.array_equal(jac[:, :2], biped.jacobian(f"sole{foot}", q))
        assert np.array_equal(jac[:, 2], np.broadcast_to(np.eye(9)[foot - 1], (10, 9)))
    assert np.array_equal(biped.knee_jacobian(2), [0, 0, 0, 0, -1, 1, 0, 0, 0])  # (C.5) up to the knee's sign


def test_flat_feet_igm_reproduces_its_inputs(biped: Biped, rng: np.random.Generator) -> None:
    n = 2000
    d = rng.uniform(0.05, 0.7, n)
    x_h = d * rng.uniform(0.0, 1.0, n)
    y_h = rng.uniform(0.45, 0.76, n)
    q5 = rng.uniform(-0.3, 0.3, n)
    for elbows in [(1, 1), (-1, -1), (1, -1)]:
        q = biped.flat_feet_configuration(x_h, y_h, q5, d, *elbows, unreachable="nan")
        ok = np.all(np.isfinite(q), axis=1)
        assert ok.sum() > n // 2
        pos = biped.positions(q[ok], "single", ("hip", "ankle1", "ankle2", "heel2", "toe2"))
        ankle1 = pos["ankle1"]
        assert np.max(np.abs(pos["hip"] - ankle1 - np.stack([x_h[ok], y_h[ok]], 1))) < IGM
        assert np.max(np.abs(pos["ankle2"] - ankle1 - np.stack([d[ok], 0 * d[ok]], 1))) < IGM
        assert np.max(np.abs(pos["heel2"][:, 1])) < IGM and np.max(np.abs(pos["toe2"][:, 1])) < IGM
        assert np.all(q[ok, 5] == q5[ok])
        theta = biped.joint_angles(q[ok], "single")
        assert np.all(elbows[0] * theta[:, 1] >= -IGM)  # knee 1 bends forward (θ2 ≥ 0) for elbow +1
        assert np.all(elbows[1] * theta[:, 4] <= IGM)  # knee 2 bends forward (θ5 ≤ 0) for elbow +1


def test_heel_toe_igm_reproduces_its_inputs(biped: Biped, rng: np.random.Generator) -> None:
    n = 2000
    args = {
        "q_p1": rng.uniform(-0.1, 0.4, n),
        "q_p2": rng.uniform(-0.6, 0.0, n),
        "q1": rng.uniform(-0.2, 0.4, n),
        "q2": rng.uniform(-0.1, 0.5, n),
        "q5": rng.uniform(-0.3, 0.3, n),
        "d": rng.uniform(0.0, 0.4, n),
    }
    for elbow in (1, -1):
        q = biped.heel_toe_configuration(**args, elbow=elbow, unreachable="nan")
        ok = np.all(np.isfinite(q), axis=1)
        assert ok.sum() > n // 4
        pos = biped.positions(q[ok], "double", ("heel1", "toe2"))
        assert np.max(np.abs(pos["heel1"])) < IGM
        assert np.max(np.abs(pos["toe2"] - np.stack([-args["d"][ok], 0 * args["d"][ok]], 1))) < IGM
        for j, name in enumerate(("q_p1", "q_p2", "q1", "q2")):
            assert np.array_equal(q[ok, j], args[name][ok])


def test_unreachable_configuration_is_a_clear_error(biped: Biped) -> None:
    with pytest.raises(ValueError, match=r"stance leg .* out of the leg's reach"):
        biped.flat_feet_configuration(x_h=0.0, y_h=0.9, q5=0.0, d=0.3)
    with pytest.raises(ValueError, match="swing leg"):
        biped.flat_feet_configuration(x_h=0.0, y_h=0.7, q5=0.0, d=0.9)
    with pytest.raises(ValueError, match="elbow"):
        biped.flat_feet_configuration(0.1, 0.7, 0.0, 0.3, elbow_stance=0)
    with pytest.raises(ValueError, match="unreachable"):
        biped.flat_feet_configuration(0.1, 0.7, 0.0, 0.3, unreachable="ignore")


@pytest.mark.parametrize("coordinates,width", [("general", 9), ("single", 6), ("double", 7)])
def test_leg_exchange_is_an_involution(coordinates: str, width: int) -> None:
    e = leg_exchange_matrix(coordinates)
    assert e.shape == (width, width)
    assert np.array_equal(e @ e, np.eye(width))
    assert np.array_equal(np.sort(e.sum(axis=0)), np.ones(width))  # a permutation


def test_leg_exchange_swaps_the_feet(biped: Biped, rng: np.random.Generator) -> None:
    """E relabels the legs: after E, foot 1's points are where foot 2's were, and vice versa; the torso stays."""
    q, _, _ = random_states(rng, 100, 9, spread=1.0)
    swapped = q @ leg_exchange_matrix("general").T
    before = biped.positions(q)
    after = biped.positions(swapped)
    for a, b in [("heel1", "heel2"), ("toe1", "toe2"), ("knee1", "knee2"), ("G1", "G4"), ("G2", "G3")]:
        assert np.max(np.abs(after[a] - before[b])) < 1e-15
        assert np.max(np.abs(after[b] - before[a])) < 1e-15
    assert np.max(np.abs(after["G5"] - before["G5"])) < 1e-15
    # The joint roles swap too: stance ankle ↔ swing ankle, etc.
    theta, theta_swapped = biped.joint_angles(q), biped.joint_angles(swapped)
    assert np.max(np.abs(theta_swapped + theta[:, ::-1])) < 1e-15  # θ_i' = −θ_{7−i} with relative angles reversed


def test_single_support_exchange_matches_the_general_one(biped: Biped) -> None:
    """At a flat-foot transition (both feet flat) E on q_ss is the general E."""
    q_ss = biped.flat_feet_configuration(x_h=0.2, y_h=0.7, q5=0.1, d=0.4)
    q_gen = biped.to_general(q_ss, support="single")[0]
    new_gen = q_gen @ leg_exchange_matrix("general").T
    new_ss = q_ss @ leg_exchange_matrix("single").T
    assert np.max(np.abs(new_gen[:, 1:7] - new_ss)) < 1e-15
