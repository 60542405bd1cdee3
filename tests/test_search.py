"""The global gait search (issue #26): the start design, basin hopping, the record of distinct optima, the budget's
checks, and the default search reaching the best optimum known at cheap points with several seeds.

The best known values are those of ``benchmarks/global_search.md`` (the best any run of that benchmark found, every
one re-checked by the fine-grid acceptance of the optimiser); :data:`REACHED` is the issue's acceptance.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from multibody import Biped
from studies.gait.cases import CaseOptions
from studies.gait.design import covered_fraction, nominal_values, space_filling_starts, unit_design
from studies.gait.optimize import OptimizerSettings, default_guess, make_problem, optimize_gait
from studies.gait.search import SAME_VALUE_RTOL, LocalOutcome, SearchLog, distinct_optima, run_search

#: A search reaches the best known optimum when it ends at most this factor above it (issue #26).
REACHED = 1.005
#: Best known C_Γ (N²·m·s) at cheap points, benchmarks/global_search.md.
BEST_KNOWN = {
    (2, "A", 0.5): 28.0242,
    (2, "B1-knee", 0.9): 23.632,
    (1, "A", 0.8): 1497.864,
}


def _case(label: str) -> CaseOptions:
    return CaseOptions(label) if "-" not in label else CaseOptions(label[:2], joint=label[3:])


PROBLEMS = [
    (2, CaseOptions("A"), "torque", 0.5),
    (1, CaseOptions("D"), "torque", 0.6),
    (2, CaseOptions("C1"), "storage", 0.6),
    (2, CaseOptions("B2", joint="knee"), "hydraulic", 1.2),
    (3, CaseOptions("A"), "torque", 0.4),
    (3, CaseOptions("C1"), "storage", 1.0),
    (3, CaseOptions("B1", joint="ankle"), "torque", 2.0),
]


@pytest.mark.parametrize("gait,case,objective,speed", PROBLEMS)
def test_every_start_lies_inside_the_bounds_and_the_design_covers_its_box(
    biped: Biped, gait: int, case: CaseOptions, objective: str, speed: float
) -> None:
    problem = make_problem(gait, speed, case, objective, biped)
    starts = space_filling_starts(problem, 32, seed=5)
    assert len(starts) == 32
    lower, upper = problem.layout.lower, problem.layout.upper
    for x in starts:
        assert x.shape == (problem.layout.size,) and np.all(np.isfinite(x))
        assert np.all(x >= lower) and np.all(x <= upper)
    # start 0 is the documented default guess, the design point at the nominal values
    np.testing.assert_array_equal(starts[0], default_guess(problem))
    np.testing.assert_array_equal(starts[0], problem.design_point(nominal_values(problem.design_axes())))
    # the design covers its box: each axis has one point in each of its 31 strata (a Latin hypercube)
    axes = problem.design_axes()
    cube = unit_design(len(axes), 31, seed=5)
    for k, axis in enumerate(axes):
        assert axis.lower <= axis.nominal <= axis.upper, axis.name
        assert sorted(np.floor(cube[:, k] * 31).astype(int)) == list(range(31)), axis.name
    # and in every pair of axes, every quarter of the square holds a point
    for i in range(len(axes)):
        for j in range(i + 1, len(axes)):
            assert covered_fraction(cube[:, [i, j]], bins=2) == 1.0, (axes[i].name, axes[j].name)
    # different seeds, different designs; the same seed, the same one
    again = space_filling_starts(problem, 32, seed=5)
    other = space_filling_starts(problem, 32, seed=6)
    assert all(np.array_equal(a, b) for a, b in zip(starts, again, strict=True))
    assert not np.array_equal(starts[1], other[1])


def _outcome(value: float, d: float = 0.3, feasible: bool = True, origin: str = "x") -> LocalOutcome:
    return LocalOutcome(origin, np.zeros(1), feasible, value, 0.0 if feasible else 1.0, d, d / 0.5)


def test_distinct_optima_are_counted_with_how_many_solves_reached_each() -> None:
    outcomes = [
        _outcome(28.024, 0.238, origin="design 3"),
        _outcome(28.024 * (1 + 0.5 * SAME_VALUE_RTOL), 0.2382),  # the same optimum, within 0.1 % and 1 mm
        _outcome(28.03, 0.2385),
        _outcome(28.024, 0.300),  # the same value at another step length: another optimum
        _outcome(44.94, 0.264),
        _outcome(44.94, 0.264),
        _outcome(1.0, 0.1, feasible=False),  # infeasible: no optimum
    ]
    optima = distinct_optima(outcomes)
    assert [(round(o["value"], 3), o["count"]) for o in optima] == [(28.024, 3), (28.024, 1), (44.94, 2)]
    assert optima[0]["found_by"] == "design 3"
    summary = SearchLog(outcomes, starts=7, hops=0, cut_short=False, stop_reason="", wall_time_s=1.0).summary()
    assert summary["distinct_optima"] == 3 and summary["feasible_solves"] == 6 and summary["local_solves"] == 7
    assert summary["best_reached"] == 4  # both optima at 28.024 are within 0.1 % of the best value
    assert summary["best_found_by"] == "design 3"


def _toy_solve(x: np.ndarray, origin: str) -> LocalOutcome:
    """A 1-D landscape with minima at every integer, f(n) = |n − 7|: a local solve rounds to the nearest one."""
    n = float(np.round(x[0]))
    return LocalOutcome(origin, np.array([n]), True, abs(n - 7.0), 0.0, 0.1 * n, 1.0)


def test_basin_hopping_moves_to_better_optima_and_stops_when_the_hops_stop_improving() -> None:
    log = run_search([("start", np.array([0.0]))], _toy_solve, lambda x, rng: x + rng.normal(0.0, 1.5, 1), 8, 0)
    assert log.best.value == 0.0, "it hopped down to n = 7"
    assert not log.cut_short and log.hops >= 8
    values = [o.value for o in log.outcomes]
    improving = [v for k, v in enumerate(values) if v < min(values[:k], default=math.inf)]
    assert improving[0] == 7.0 and improving[-1] == 0.0
    # after the last improvement exactly `hops` hops brought nothing
    last = max(k for k, v in enumerate(values) if v == 0.0 and v < min(values[:k], default=math.inf))
    assert len(values) - 1 - last == 8
    no_hops = run_search([("start", np.array([0.0]))], _toy_solve, lambda x, rng: x + 1.0, 0, 0)
    assert len(no_hops.outcomes) == 1 and no_hops.hops == 0


def test_a_time_limit_or_an_interrupt_keeps_what_was_found() -> None:
    import time

    def slow(x: np.ndarray, origin: str) -> LocalOutcome:
        time.sleep(0.05)
        return _toy_solve(x, origin)

    starts = [(f"s{k}", np.array([float(k)])) for k in range(100)]
    log = run_search(starts, slow, lambda x, rng: x, 4, 0, time_limit=0.2)
    assert log.cut_short and "time limit" in log.stop_reason and 1 <= len(log.outcomes) < 100
    assert log.best.value == min(o.value for o in log.outcomes)

    def interrupted(x: np.ndarray, origin: str) -> LocalOutcome:
        if x[0] >= 3:
            raise KeyboardInterrupt
        return _toy_solve(x, origin)

    log = run_search(starts, interrupted, lambda x, rng: x, 4, 0)
    assert log.cut_short and "interrupted" in log.stop_reason and len(log.outcomes) == 3


@pytest.mark.parametrize(
    "settings,needle",
    [
        ({"starts": 0}, "starts must be an integer ≥ 1"),
        ({"starts": 2.5}, "starts must be an integer ≥ 1"),
        ({"hops": -1}, "hops must be an integer ≥ 0"),
        ({"time_limit": 0.0}, "time_limit must be a positive number of seconds"),
        ({"time_limit": -3.0}, "time_limit must be a positive number of seconds"),
        ({"time_limit": math.nan}, "time_limit must be a positive number of seconds"),
        ({"design": "random"}, "design must be one of space-filling, perturbed"),
        ({"hop_scale": 0.0}, "hop_scale must be a positive number"),
        ({"continuation": (0.5, -1.0)}, "continuation must be positive speeds"),
        ({"seed": -1}, "seed must be an integer ≥ 0"),
    ],
)
def test_bad_search_budgets_are_named(settings: dict, needle: str) -> None:
    with pytest.raises(ValueError, match=needle):
        OptimizerSettings(**settings)


def test_a_search_cut_short_by_its_time_limit_reports_the_best_gait_so_far() -> None:
    result = optimize_gait(2, 0.5, CaseOptions(), "torque", OptimizerSettings(starts=32, time_limit=1e-3))
    assert result.status == "cut_short" and result.is_gait and not result.ok
    assert result.search["cut_short"] and result.search["local_solves"] == 1  # the limit is checked between solves
    assert "time limit (0.001 s) stopped the search" in result.message
    assert result.max_violation <= OptimizerSettings().feasibility_tolerance


@pytest.mark.parametrize(
    "gait,case,speed,seed",
    [(2, "A", 0.5, 0), (2, "A", 0.5, 1), (2, "B1-knee", 0.9, 2), (1, "A", 0.8, 1)],
)
def test_the_default_search_reaches_the_best_known_optimum(gait: int, case: str, speed: float, seed: int) -> None:
    result = optimize_gait(gait, speed, _case(case), "torque", OptimizerSettings(seed=seed))
    best = BEST_KNOWN[(gait, case, speed)]
    assert result.ok, result.message
    assert result.criteria["torque"] <= REACHED * best, (result.criteria["torque"], best)
    assert result.criteria["torque"] >= best * (1 - 1e-4), "below the best known: update benchmarks/global_search.md"
    s = result.search
    assert 1 <= s["best_reached"] <= s["feasible_solves"] <= s["local_solves"]
    assert s["optima"][0]["value"] == pytest.approx(result.criteria["torque"], rel=SAME_VALUE_RTOL)


def test_optima_of_other_cases_and_speeds_seed_the_search() -> None:
    """A's optimum is a point of B1 (K = 0), so a B1 search seeded with it ends no dearer; a continuation from
    another speed is one more start, and both are named in the search record."""
    quick = OptimizerSettings(starts=1, hops=0, n_grid=21)
    basic = optimize_gait(2, 0.6, CaseOptions(), "torque", quick)
    spring = optimize_gait(2, 0.6, CaseOptions("B1", joint="hip"), "torque", quick, seed_results=[basic])
    assert spring.ok and spring.criteria["torque"] <= basic.criteria["torque"] * (1 + 1e-6)
    assert spring.search["local_solves"] == 2
    continued = optimize_gait(
        2, 0.6, CaseOptions(), "torque", OptimizerSettings(starts=1, hops=0, n_grid=21, continuation=(0.8,))
    )
    assert continued.search["local_solves"] == 2 and continued.ok
    with pytest.raises(ValueError, match="gait-2 optimum cannot start a gait-1"):
        optimize_gait(1, 0.6, CaseOptions(), "torque", quick, seed_results=[basic])


def test_a_local_solve_never_ends_dearer_than_an_accepted_start(monkeypatch: pytest.MonkeyPatch) -> None:
    """studies.gait.optimize._LocalSolver.no_dearer_than_start: where SLSQP leaves a start that is itself a gait
    (feasible on the fine grid) for a point dearer as reported, the start is the outcome; an infeasible start is never
    kept."""
    from scipy.optimize import OptimizeResult

    import studies.gait.optimize as gopt
    from tests.cosim_helpers import gait2_optimum

    optimum = gait2_optimum()
    settings = OptimizerSettings(starts=1, hops=0)
    problem = make_problem(2, 0.5, CaseOptions("A"), "torque", Biped())
    x_opt = np.array([optimum.parameters[n] for n in problem.layout.names])
    solver = gopt._LocalSolver(problem, settings)
    honest = solver.solve(x_opt, "the optimum")
    assert honest.feasible and honest.value <= optimum.criteria["torque"] * (1 + 1e-12)

    uphill = np.clip(x_opt * 1.02, problem.layout.lower, problem.layout.upper)  # a dearer or infeasible end
    monkeypatch.setattr(
        gopt, "solve_start", lambda *_a, **_k: OptimizeResult(x=uphill, success=True, status=0, nit=7, message="ok")
    )
    kept = solver.solve(x_opt, "the optimum")
    assert kept.feasible and np.array_equal(kept.x, x_opt) and kept.detail[0].kept_start
    assert kept.value == pytest.approx(honest.value, rel=1e-12) and int(kept.detail[0].nit) == 7
    moved = solver.solve(uphill * 1.05, "far away")  # a start that is no gait is not kept
    assert not getattr(moved.detail[0], "kept_start", False)


def test_a_start_where_the_model_is_singular_is_an_infeasible_outcome_not_an_error() -> None:
    """A hop clipped to β = 0 (gait 1, knee locked) closes the swing leg straight: the Jacobian of the still swing
    ankle (4.9) is singular there. The local solve reports a non-finite, infeasible outcome; it does not raise
    numpy's LinAlgError (which ended every C1 and D unit of a gait-1 study)."""
    import studies.gait.optimize as gopt

    problem = make_problem(1, 0.4, CaseOptions("C1"), "torque", Biped())
    # the hop of ch5-gait1's C1 search at 0.4 m/s (seed 0) that raised: end_beta (4th) clipped to its bound 0
    x = np.array(
        [
            -0.34841831,
            0.16734787,
            0.06976757,
            0.0,
            -0.50167963,
            -0.17021103,
            0.2366925,
            0.05200506,
            -0.25105665,
            0.29390807,
            -0.0765722,
        ]
    )
    solver = gopt._LocalSolver(problem, OptimizerSettings(starts=1, hops=0, max_iterations=5))
    assert gopt._evaluate(problem, x, solver.checker.fine_basis)[2] == {}
    outcome = solver.solve(x, "a straight swing knee")
    assert not outcome.feasible


def test_a_hop_onto_a_singular_point_of_a_peak_power_problem_is_no_error() -> None:
    """A hop sets the C_hex epigraph variables from the hopped motion's peaks (``with_motion_peaks``); at the same
    singular hop (β = 0, gait 1) that motion does not exist, and the point goes on as it is (the local solve then
    finds it non-finite) instead of raising numpy's LinAlgError out of the search."""
    problem = make_problem(1, 0.4, CaseOptions("C1"), "hydraulic", Biped())
    x = np.array(problem.default_guess(), dtype=float)
    hop = [-0.34841831, 0.16734787, 0.06976757, 0.0, -0.50167963, -0.17021103, 0.2366925, 0.05200506, -0.25105665]
    x[:11] = [*hop, 0.29390807, -0.0765722]  # the motion of the hop that raised (its end_beta, 4th, at 0)
    assert problem.layout.names[3] == "end_beta" and x[3] == 0.0
    assert np.array_equal(problem.with_motion_peaks(x), x)
