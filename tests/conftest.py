"""Shared fixtures: the default biped and seeded random states (every generator is seeded).

Every test process computes on one thread (studies.study.threads): the test workers (pytest-xdist, `./dev test`)
are the parallelism, and the default thread pools oversubscribe the two cores.
"""

from __future__ import annotations

from studies.study.threads import use_single_thread_defaults

use_single_thread_defaults()  # before numpy and JAX are imported: one compute thread per test process

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from multibody import Biped  # noqa: E402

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


def heel_toe_states(biped: Biped, rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
    """n double-support states: heel-toe configurations (annex B.2), rates and accelerations keeping toe 2 held."""
    found = []
    while sum(len(f) for f in found) < n:
        q = biped.heel_toe_configuration(
            q_p1=rng.uniform(0.0, 0.3, 4 * n),
            q_p2=rng.uniform(-0.5, 0.0, 4 * n),
            q1=rng.uniform(0.0, 0.35, 4 * n),
            q2=rng.uniform(0.05, 0.4, 4 * n),
            q5=rng.uniform(-0.1, 0.1, 4 * n),
            d=rng.uniform(0.05, 0.3, 4 * n),
            unreachable="nan",
        )
        found.append(q[np.all(np.isfinite(q), axis=1)])
    q = np.concatenate(found)[:n]
    ch = biped.double
    toe = [ch.point_index("toe2")]
    jac = ch.jacobians(q, toe)[:, 0]
    pinv = np.linalg.pinv(jac)
    proj = np.eye(7) - pinv @ jac
    dq = np.einsum("nij,nj->ni", proj, rng.uniform(-1.0, 1.0, (n, 7)))
    bias = ch.accelerations(q, dq, np.zeros_like(dq), toe)[:, 0]  # J̇ q̇
    ddq = np.einsum("nij,nj->ni", proj, rng.uniform(-5.0, 5.0, (n, 7))) - np.einsum("nij,nj->ni", pinv, bias)
    return q, dq, ddq


#: The test files that take longest, longest first. With one process per core (``./dev test``: pytest-xdist, one file
#: per process, ``--no-loadscope-reorder``) they are handed out first, so that none is left running alone at the end.
LONGEST_FIRST = ("test_thesis_studies.py", "test_gait3.py", "test_study.py", "test_cosim.py", "test_gait12.py")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: each file keeps its order
