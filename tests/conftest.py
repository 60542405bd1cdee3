"""Shared fixtures: the default biped and seeded random states (every generator is seeded)."""

from __future__ import annotations

import numpy as np
import pytest

from multibody import Biped

SEED = 20261213


@pytest.fixture(scope="session")
def biped() -> Biped:
    return Biped()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(SEED)


def random_states(rng: np.random.Generator, n: int, width: int, spread: float = 0.6) -> tuple[np.ndarray, ...]:
    """Random (q, dq, ddq) of shape (n, width): angles within ±spread rad, rates ±2 rad/s, accelerations ±10 rad/s²."""
    q = rng.uniform(-spread, spread, (n, width))
    dq = rng.uniform(-2.0, 2.0, (n, width))
    ddq = rng.uniform(-10.0, 10.0, (n, width))
    return q, dq, ddq
