"""Shared fixtures: the default biped and seeded random states (every generator is seeded).

Every test process computes on one thread (studies.study.threads): the test workers (pytest-xdist, `./dev test`)
are the parallelism, and the default thread pools oversubscribe the two cores.
"""

from __future__ import annotations

from studies.study.threads import use_single_thread_defaults

use_single_thread_defaults()  # before numpy and JAX are imported: one compute thread per test process

import os  # noqa: E402
import tempfile  # noqa: E402
from collections.abc import Iterator  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from multibody import Biped  # noqa: E402

SEED = 20261213


@pytest.fixture(scope="session", autouse=True)
def _temporary_files_in_pytest_tmp(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    """Every temporary file of the tests and of the processes they start (TMPDIR is inherited) goes under pytest's
    own temporary directory, which pytest prunes: a killed worker's extracted FMUs (cosim.actuators) are not left
    in the system's temporary directory."""
    tmp = str(tmp_path_factory.mktemp("tmpdir"))
    before_env, before = os.environ.get("TMPDIR"), tempfile.tempdir
    os.environ["TMPDIR"], tempfile.tempdir = tmp, tmp
    yield
    tempfile.tempdir = before
    if before_env is None:
        os.environ.pop("TMPDIR", None)
    else:
        os.environ["TMPDIR"] = before_env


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


#: The test files that take longest, longest first (measured with ``pytest --durations=0``). With one process per core
#: (``./dev test``: pytest-xdist, one file per process, ``--no-loadscope-reorder``) they are handed out first, so that
#: none is left running alone at the end.
LONGEST_FIRST = (
    "test_thesis_studies.py",
    "test_gait3.py",
    "test_search.py",
    "test_gait12.py",
    "test_study_runner.py",
    "test_study_report.py",
    "test_cosim_tracking.py",
    "test_study_cosim.py",
    "test_cosim_knee_lock.py",
    "test_cosim_contacts.py",
)

#: Files whose every test is slow (whole studies, gait-3 optimisations: tens of seconds each).
SLOW_FILES = frozenset({"test_thesis_studies.py", "test_gait3.py"})

#: Tests elsewhere that take more than about 4 s on this machine, or whose module fixture does (by function name;
#: a parametrised test is slow in every variant). ``./dev test --quick`` skips them and the files above; CI runs all.
SLOW_TESTS = frozenset(
    {
        "test_a_gait3_study_runs_with_its_k_sweep",
        "test_ideal_actuator_walks_a_gait3_step",
        "test_cosim_step_walks_each_best_optimum_and_resumes",
        "test_problems_of_one_structure_share_their_compiled_code",
        "test_knee_locked_gait_holds_the_stance_knee",
        "test_gait2_optimum_is_optimal_and_feasible",
        "test_a_start_that_dips_between_grid_points_is_refined_onto_a_denser_grid",
        "test_the_nesting_closure_reseeds_a_planted_dearer_case_and_ends_clean",
        "test_case_start_begins_from_the_source_cases_optimum",
        "test_infeasible_request_exits_non_zero_with_the_reason",
        "test_a_leaving_foot_that_comes_back_from_a_few_micrometres_is_no_touchdown",
        "test_ieha_knees_halving_h_keeps_the_energy_per_metre",
        "test_knee_locked_gait_has_a_still_knee_and_no_knee_power",
        "test_optima_of_other_cases_and_speeds_seed_the_search",
        "test_the_zmp_guard_also_holds_the_torques_the_drive_delivers",
        "test_support_leg_spring_engagement_is_booked_in_the_robot_balance",
        "test_the_default_search_reaches_the_best_known_optimum",
        "test_a_killed_run_resumes_without_recomputing",
        "test_dask_local_cluster_gives_the_same_table",
    }
)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: each file keeps its order
    for item in items:
        name = getattr(item, "originalname", item.name)
        if item.path.name in SLOW_FILES or name in SLOW_TESTS:
            item.add_marker(pytest.mark.slow)
