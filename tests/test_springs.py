"""Parallel springs (3.21)–(3.24): the actuator is spared exactly K_j (θ_j − θ_0j)."""

from __future__ import annotations

import numpy as np
import pytest

from multibody import Biped, Springs

from .conftest import random_states


def test_zero_stiffness_changes_nothing(biped: Biped, rng: np.random.Generator) -> None:
    q, dq, ddq = random_states(rng, 100, 6)
    plain = biped.single_support(q, dq, ddq)
    zero = biped.single_support(q, dq, ddq, springs=Springs())
    assert np.array_equal(plain.torque, zero.torque)
    assert np.array_equal(plain.zmp, zero.zmp) and np.array_equal(plain.grf, zero.grf)


def test_spring_share_is_k_times_deflection(biped: Biped, rng: np.random.Generator) -> None:
    q, dq, ddq = random_states(rng, 100, 6)
    springs = Springs(stiffness=(10.0, 200.0, 35.0, 0.0, 80.0, 3.0), offset=(0.05, 0.2, -0.1, 0.0, 0.0, 0.3))
    plain = biped.single_support(q, dq, ddq)
    sprung = biped.single_support(q, dq, ddq, springs=springs)
    theta = biped.joint_angles(q, "single")
    assert np.max(np.abs(sprung.torque - plain.torque - springs.K * (theta - springs.theta0))) < 1e-12
    assert np.array_equal(sprung.joint_torque, plain.torque)
    # The ZMP and the reactions see the whole joint torque: springs are internal.
    assert np.array_equal(sprung.zmp, plain.zmp) and np.array_equal(sprung.grf, plain.grf)


def test_spring_torque_is_gradient_of_its_energy() -> None:
    springs = Springs(stiffness=(1.0, 2.0, 3.0, 4.0, 5.0, 6.0), offset=(0.1,) * 6)
    theta = np.linspace(-0.5, 0.5, 6)[None]
    h = 1e-30
    grad = np.array([springs.energy(theta + 1j * h * np.eye(6)[j]).imag[0] / h for j in range(6)])
    assert np.max(np.abs(grad - springs.torque(theta)[0])) < 1e-15


def test_thesis_cases() -> None:
    b1 = Springs.on("knee", 120.0)  # B1: support-leg knee only
    assert b1.stiffness == (0.0, 120.0, 0.0, 0.0, 0.0, 0.0)
    b2 = Springs.on("hip", 50.0, legs="both")  # B2: identical pair
    assert b2.stiffness == (0.0, 0.0, 50.0, 50.0, 0.0, 0.0)
    assert Springs.on("ankle", 7.0, legs="swing").stiffness[5] == 7.0
    assert "stance_knee K=120" in b1.describe() and Springs().describe() == "no springs"


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"stiffness": (1.0,) * 5}, "Springs.stiffness: expected 6"),
        ({"stiffness": (-1.0,) + (0.0,) * 5}, "must be ≥ 0"),
        ({"offset": (float("nan"),) * 6}, "Springs.offset: values must be finite"),
    ],
)
def test_bad_springs(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        Springs(**kwargs)


def test_bad_spring_case() -> None:
    with pytest.raises(ValueError, match="joint must be"):
        Springs.on("elbow", 1.0)
    with pytest.raises(ValueError, match="legs must be"):
        Springs.on("knee", 1.0, legs="left")
