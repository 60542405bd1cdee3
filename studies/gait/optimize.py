"""The optimiser of one gait step: a global search (:mod:`studies.gait.search`) of local SLSQP solves with exact
Jacobians (:mod:`studies.gait.compiled`, :mod:`studies.gait.local_solve`).

A local solve's outcome is accepted as a gait only if SLSQP reports success *and* every constraint holds,
re-checked on a grid ``check_refinement`` times finer than the optimisation grid, within
``feasibility_tolerance`` (scaled units: fractions of a limit, of the weight, decimetres, m/s). Otherwise the
result is ``infeasible`` or ``not_converged``, naming the violated constraints.

Grid refinement (``grid_refinements``, off by default): a start that SLSQP takes to convergence but that fails
the fine re-check (a constraint sampled along the step dips between the grid points by more than ``margin``
covers) is solved again from where it ended on a grid twice as dense, ``2 (n − 1) + 1`` points, up to that many
times. The acceptance check stays the one of the original settings (the same fine grid), so a refined start
is accepted on exactly the terms of the others.
"""

from __future__ import annotations

import math
import platform
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from typing import Any

import jax
import numpy as np
import pandas as pd
from scipy.optimize import OptimizeResult

from multibody import HYDROID, Biped

from .cases import CaseOptions
from .compiled import AUXILIARY_GROUPS, CompiledProblem
from .criteria import criterion
from .design import hop, space_filling_starts
from .gaits import GaitProblem, make_problem
from .k_sweep import stiffness_sweep
from .local_solve import STALL_VIOLATION, STALLED, solve_start, torque_prelude
from .projection import project
from .result import GaitResult, GaitStatus
from .search import DEFAULT_HOPS, DEFAULT_STARTS, LocalOutcome, SearchLog, run_search

__all__ = [
    "AUXILIARY_GROUPS",
    "DESIGNS",
    "STALLED",
    "STALL_VIOLATION",
    "CompiledProblem",
    "GaitProblem",
    "OptimizerSettings",
    "assess_point",
    "default_guess",
    "make_problem",
    "optimize_gait",
    "starting_points",
    "stiffness_sweep",
]


#: Start designs of :func:`optimize_gait`: the space-filling design over the gait's physical quantities
#: (:mod:`studies.gait.design`), or the plain multi-start of Gaussian variations of the default guess.
DESIGNS: tuple[str, ...] = ("space-filling", "perturbed")


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


@dataclass(frozen=True)
class OptimizerSettings:
    """Options of :func:`optimize_gait`: the search budget, then the local solver's.

    The defaults were chosen from measurements (``benchmarks/global_search.md``): they reach the best optimum
    known at every benchmarked point with every seed tried.

    Attributes:
        starts: the starts of the design, the documented default guess first.
        design: one of :data:`DESIGNS`; ``"space-filling"`` draws starts 1.. from a scrambled Sobol design over
            the gait's physical quantities (:mod:`studies.gait.design`), ``"perturbed"`` the plain multi-start of
            Gaussian variations of the default guess (:func:`starting_points`).
        seed: seed of the design's scramble and of the hops.
        hops: basin hopping (:mod:`studies.gait.search`) stops after this many hops in a row that do not improve
            on the best optimum; 0: no hopping.
        hop_scale: a hop moves each parameter by a Gaussian of this × its block's spread.
        time_limit: seconds after which the search stops with the best point so far (status ``cut_short``);
            None: no limit. Checked between local solves.
        continuation: speeds (m/s) to continue from: the search runs there first, and its optimum is carried to
            this speed in steps of ``continuation_step`` (one local solve per step); the result is one more start.
        continuation_step: the speed step of a continuation (m/s).
        n_grid: samples of the optimisation grid over one step (constraints are imposed there).
        check_refinement: the fine re-check grid has ``check_refinement × (n_grid − 1) + 1`` samples.
        max_iterations: SLSQP iteration cap per start.
        ftol: SLSQP's objective tolerance.
        feasibility_tolerance: largest accepted violation on the fine grid, in scaled units.
        margin: the constraints sampled along the step that can dip between samples (limits,
            reactions, ZMP, swing-foot clearance) are imposed as g ≥ margin on the optimisation grid,
            so that they still hold on the fine grid; single-instant conditions and epigraph rows get
            none (:meth:`~studies.gait.single_support_gait.SingleSupportGait.margin_profile`).
        restarts: how many times SLSQP is restarted from where its line search stalled (exit mode 8).
        kkt_tolerance: a stalled start (exit mode 8) still counts as converged when the first-order
            optimality residual ‖∇f − Σ λ_i ∇g_i‖ / ‖∇f‖, with λ ≥ 0 on the active inequalities and
            bounds (non-negative least squares), is below this. SLSQP's own successful exits reach
            1e-5 to 2e-4 here (gait 1 with the knee locked, 0.5 m/s), hence 1e-3.
        stall_iterations: a local solve far from feasible stops when this many iterations in a row bring no better
            iterate (:class:`~studies.gait.local_solve.StallWatch`); 0: never. Such solves cycle to the iteration cap.
        grid_refinements: how many times a converged start that fails the fine re-check is solved again on a
            grid twice as dense (module docstring); 0, the default, never. Measured on chapter 5's gait-2
            B1-hip (case B1, hip spring) at 0.9 and 1.0 m/s: converged on the 41-point grid, the swing foot dips
            3e-4 (scaled) between its points; on 81 points 1.0 m/s is optimal.
    """

    starts: int = DEFAULT_STARTS
    design: str = "space-filling"
    seed: int = 0
    hops: int = DEFAULT_HOPS
    hop_scale: float = 3.0
    time_limit: float | None = None
    continuation: tuple[float, ...] = ()
    continuation_step: float = 0.1
    n_grid: int = 41
    check_refinement: int = 4
    max_iterations: int = 400
    ftol: float = 1e-9
    feasibility_tolerance: float = 1e-5
    margin: float = 5e-3
    restarts: int = 2
    kkt_tolerance: float = 1e-3
    grid_refinements: int = 0
    stall_iterations: int = 50

    def __post_init__(self) -> None:
        for name, least in (
            ("starts", 1),
            ("hops", 0),
            ("n_grid", 5),
            ("check_refinement", 1),
            ("restarts", 0),
            ("stall_iterations", 0),
        ):
            value = getattr(self, name)
            if not _is_int(value) or value < least:
                raise ValueError(f"{name} must be an integer ≥ {least}, got {value!r}")
        if not _is_int(self.max_iterations) or self.max_iterations < 1:
            raise ValueError(f"max_iterations must be an integer ≥ 1, got {self.max_iterations!r}")
        if not _is_int(self.seed) or self.seed < 0:
            raise ValueError(f"seed must be an integer ≥ 0, got {self.seed!r}")
        if self.design not in DESIGNS:
            raise ValueError(f"design must be one of {', '.join(DESIGNS)}; got {self.design!r}")
        if not (isinstance(self.hop_scale, (int, float)) and math.isfinite(self.hop_scale) and self.hop_scale > 0):
            raise ValueError(f"hop_scale must be a positive number, got {self.hop_scale!r}")
        if self.time_limit is not None and not (
            isinstance(self.time_limit, (int, float)) and math.isfinite(self.time_limit) and self.time_limit > 0
        ):
            raise ValueError(f"time_limit must be a positive number of seconds (or None), got {self.time_limit!r}")
        speeds = tuple(self.continuation)
        if not all(isinstance(v, (int, float)) and math.isfinite(v) and v > 0 for v in speeds):
            raise ValueError(f"continuation must be positive speeds (m/s), got {self.continuation!r}")
        object.__setattr__(self, "continuation", tuple(float(v) for v in speeds))
        if not (math.isfinite(self.continuation_step) and self.continuation_step > 0):
            raise ValueError(f"continuation_step must be a positive speed (m/s), got {self.continuation_step!r}")
        if not (self.feasibility_tolerance > 0 and self.margin >= 0):
            raise ValueError("feasibility_tolerance must be > 0 and margin ≥ 0")
        if not (_is_int(self.grid_refinements) and 0 <= self.grid_refinements <= 3):
            raise ValueError(f"grid_refinements must be an integer in [0, 3], got {self.grid_refinements!r}")


def default_guess(problem: GaitProblem, step_length: float | None = None, crouch: float | None = None) -> np.ndarray:
    """The documented initial guess of ``problem``: its design point at the nominal values, start 0 of every search."""
    return problem.default_guess(step_length, crouch)


def starting_points(problem: GaitProblem, settings: OptimizerSettings) -> list[np.ndarray]:
    """The plain multi-start (``design="perturbed"``): the default guess, then seeded variations of it (other step
    lengths and a Gaussian spread per block)."""
    rng = np.random.default_rng(settings.seed)
    layout = problem.layout
    points = [default_guess(problem)]
    d0 = problem.nominal_step_length()
    for _ in range(1, settings.starts):
        d = d0 * (1.0 + 0.25 * rng.uniform(-1.0, 1.0))
        base = default_guess(problem, step_length=d, crouch=rng.uniform(0.94, 0.99))
        x = base + 0.5 * layout.spread * rng.standard_normal(layout.size)
        if layout.has("stiffness"):
            # A fifth of the bound: K up to 0.2 k_max (gait 3 holds K in units of Scales.stiffness).
            x[layout.index("stiffness")] = rng.uniform(0.0, 0.2 * layout.upper[layout.index("stiffness")])
        points.append(np.clip(x, layout.lower, layout.upper))
    return points


def _provenance(settings: OptimizerSettings) -> dict:
    import scipy

    from studies._git import git_commit

    return {
        "git_commit": git_commit(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "jax": jax.__version__,
        "settings": asdict(settings),
    }


def optimize_gait(
    gait: int,
    speed: float,
    case: CaseOptions | None = None,
    objective: str = "torque",
    settings: OptimizerSettings | None = None,
    biped: Biped | None = None,
    progress: Callable[[int, int, str], None] | None = None,
    initial_points: list[np.ndarray] | None = None,
    seed_results: list[GaitResult] | None = None,
) -> GaitResult:
    """Find the optimal cyclic step of ``gait`` at ``speed`` for ``case`` and ``objective``.

    The search (:mod:`studies.gait.search`): a local solve (SLSQP, exact Jacobians) from every start, then
    basin hopping from the best. The starts: the default guess and the space-filling design
    (``settings.starts``, ``settings.design``), or ``initial_points`` instead; then the optima of
    ``seed_results`` projected onto this case (:func:`studies.gait.projection.project`), and the optima carried
    here from the speeds of ``settings.continuation``.

    Args:
        gait: a gait of :data:`studies.gait.gaits.GAITS` (1, 2 or 3).
        speed: walking speed (m/s), > 0.
        case: the study case, :class:`CaseOptions` (case A by default).
        objective: a criterion of :data:`studies.gait.criteria.CRITERIA` that can be minimised.
        settings: :class:`OptimizerSettings`.
        biped: the robot (HYDROID by default).
        progress: optional callable ``progress(done, planned, message)`` after each local solve.
        initial_points: the starts to run instead of the design (e.g. one warm start, or one chosen start of a
            study's work unit); each a vector of the problem's layout.
        seed_results: optima of other cases or speeds (same gait), each one more start, projected.

    Returns:
        A :class:`GaitResult`; check ``.status`` (``"optimal"`` is a gait; ``"cut_short"`` is the best gait found
        before the time limit or an interrupt) and ``.search`` (the distinct optima found, how many solves
        reached the best).
    """
    case = case or CaseOptions()
    settings = settings or OptimizerSettings()
    biped = biped or Biped(HYDROID)
    t0 = time.perf_counter()
    problem = make_problem(gait, speed, case, objective, biped)
    solver = _LocalSolver(problem, settings)
    starts = _starts(problem, settings, initial_points, seed_results, biped)
    log = run_search(
        starts,
        solver.solve,
        lambda x, rng: hop(problem, x, rng, settings.hop_scale),
        settings.hops,
        settings.seed,
        settings.time_limit,
        _progress_reporter(progress, objective),
    )
    result = _result_of(solver, log, time.perf_counter() - t0)
    result.search = {"design": settings.design if initial_points is None else "initial points", **log.summary()}
    return result


def _starts(
    problem: GaitProblem,
    settings: OptimizerSettings,
    initial_points: list[np.ndarray] | None,
    seed_results: list[GaitResult] | None,
    biped: Biped,
) -> list[tuple[str, np.ndarray]]:
    """The labelled starts of a search: the design (or the given points), the seeds, the continuations."""
    layout = problem.layout
    if initial_points is None:
        if settings.design == "space-filling":
            points = space_filling_starts(problem, settings.starts, settings.seed)
        else:
            points = starting_points(problem, settings)
        starts = [("default guess" if k == 0 else f"design {k}", x) for k, x in enumerate(points)]
    else:
        starts = []
        for i, point in enumerate(initial_points):
            arr = np.asarray(point, dtype=float)
            if arr.shape != (layout.size,) or not np.all(np.isfinite(arr)):
                raise ValueError(
                    f"initial_points[{i}]: expected {layout.size} finite values "
                    f"({', '.join(layout.names)}), got shape {arr.shape}"
                )
            starts.append((f"initial point {i}", np.clip(arr, layout.lower, layout.upper)))
        if not starts:
            raise ValueError("initial_points: give at least one start, or None for the default starts")
    for other in seed_results or []:
        starts.append((f"seed: case {other.case} at {other.speed:g} m/s", project(other, problem)))
    for source_speed in settings.continuation:
        x = _continued(problem.gait, problem.speed, source_speed, problem.case, problem.objective, settings, biped)
        starts.append((f"continuation from {source_speed:g} m/s", x))
    return starts


class _LocalSolver:
    """One problem's local solve, from a start to a :class:`~studies.gait.search.LocalOutcome`: SLSQP, gait 3's
    second route through the C_Γ search, grid refinement, and the fine-grid acceptance on the problem the result
    is reported with (:meth:`GaitProblem.report_problem`)."""

    def __init__(self, problem: GaitProblem, settings: OptimizerSettings) -> None:
        self.problem, self.settings = problem, settings
        self.compiled = CompiledProblem(problem, settings)
        self.report = problem.report_problem()
        self.checker = self.compiled if self.report is problem else CompiledProblem(self.report, settings)
        prelude = problem.prelude_problem()
        # Gait 3 with a peak criterion (C_hex, C_s): a start that SLSQP does not take to an accepted gait is run a
        # second time through the C_Γ search problem of the same case, with the peaks then set just above that
        # motion's own (torque_prelude); the better of the two outcomes counts. Measured at 1.0 m/s with the knee
        # locked: from the default guess SLSQP on the epigraph formulation leaves the feasible region for good, from
        # the C_Γ point it converges.
        self.prelude = CompiledProblem(prelude, settings) if prelude is not None else None
        self.refined: list[CompiledProblem] = []  # the denser grids, compiled when first needed
        self.scale = self.report.scales.objective_scale(problem.objective)

    def outcome(self, res: Any, solved: CompiledProblem | None = None) -> tuple:
        """(SciPy result, x, worst violation, its constraint, violated groups, objective as reported)."""
        solved = solved or self.compiled
        layout = self.problem.layout
        x = np.clip(res.x, layout.lower, layout.upper)
        finite = bool(np.all(np.isfinite(solved.values(x))))
        if finite and not res.success and res.status == 8:
            # The line search stalled: accept the point only if it satisfies the first-order
            # optimality (KKT) conditions, checked independently of SLSQP.
            residual = solved.kkt_residual(x, layout.lower, layout.upper)
            if residual <= self.settings.kkt_tolerance:
                res.success = True
                res.message = f"{res.message}; KKT conditions hold (relative residual {residual:.1e})"
        x_check = _project(self.problem, self.report, x)
        worst, worst_name, violated = (
            self.checker.violations(x_check, self.checker.fine_basis)
            if finite
            else (math.inf, "non-finite model", ["non-finite"])
        )
        # The value of the criterion as reported (gait 3's C_Γ with annex D's R2x), to rank the outcomes.
        objective_value = float(self.checker.values(x_check)[0]) if finite else math.inf
        return (res, x, worst, worst_name, violated, objective_value)

    def refine(self, found: tuple) -> tuple:
        """Grid refinement (module docstring): the start solved again on denser grids while it converges but fails
        the fine re-check; the first accepted outcome, or the last one."""
        for level in range(self.settings.grid_refinements):
            if not (found[0].success and found[4]):
                break
            if len(self.refined) <= level:
                n_grid = 2 ** (level + 1) * (self.settings.n_grid - 1) + 1
                self.refined.append(CompiledProblem(self.problem, replace(self.settings, n_grid=n_grid)))
            res = solve_start(self.refined[level], found[1], self.settings)
            nit = int(found[0].nit) + int(res.nit)
            again = self.outcome(res, self.refined[level])
            again[0].nit = nit
            again[0].refined_grid = self.refined[level].settings.n_grid
            again[0].message = f"{again[0].message} (grid refined to {again[0].refined_grid} points)"
            found = again
        return found

    def no_dearer_than_start(self, x0: np.ndarray, found: tuple) -> tuple:
        """A local solve never ends dearer than its start: where the start is itself a gait (feasible on the fine
        grid, as a result is accepted) and its criterion as reported (on the fine grid) is below that of where SLSQP
        ended, or SLSQP ended at no gait, the start is the outcome. SLSQP minimises the criterion on its own grid,
        which differs from the reported one: from case A's optimum (K = 0) a knee-spring case B2 ended 2.6e-5 dearer
        than A as reported, a point lower than A's on SLSQP's grid."""
        layout = self.problem.layout
        x = np.clip(np.asarray(x0, dtype=float), layout.lower, layout.upper)
        ended_ok = bool(found[0].success and not found[4])
        if ended_ok and np.array_equal(x, found[1]):
            return found
        start = self.outcome(OptimizeResult(x=x, success=True, status=0, nit=0, message="the start"))
        if start[4] or not math.isfinite(start[5]):
            return found
        if ended_ok and self.reported_value(x) >= self.reported_value(found[1]):
            return found
        start[0].nit = int(found[0].nit)
        start[0].kept_start = True
        start[0].message = f"kept its start, a gait cheaper as reported than where SLSQP ended ({found[0].message})"
        return start

    def reported_value(self, x: np.ndarray) -> float:
        """The criterion of ``x`` as a result reports it: on the fine grid, of the problem it is reported with."""
        _d, _t, criteria = _evaluate(self.report, _project(self.problem, self.report, x), self.checker.fine_basis)
        return criteria.get(self.problem.objective, math.inf)

    def solve(self, x0: np.ndarray, origin: str) -> LocalOutcome:
        found = self.outcome(solve_start(self.compiled, x0, self.settings))
        if self.prelude is not None and not (found[0].success and not found[4]):
            start, spent = torque_prelude(self.problem, self.prelude, x0, self.settings)
            res = solve_start(self.compiled, start, self.settings)
            total = spent + int(res.nit) + int(found[0].nit)
            second = self.outcome(res)
            if (second[0].success and not second[4]) or second[2] < found[2]:
                res.message = f"{res.message} (second route, through the C_Γ search)"
                found = second
            found[0].nit = total
        found = self.refine(found)
        found = self.no_dearer_than_start(x0, found)
        res, x, worst, _name, violated, value = found
        feasible = bool(res.success and not violated)
        x_report = _project(self.problem, self.report, x)
        basis = self.checker.fine_basis if feasible else self.checker.basis
        d, duration, criteria = _evaluate(self.report, x_report, basis)
        if feasible:  # ranked and listed by the criterion as reported (exact, on the fine grid)
            value = criteria.get(self.problem.objective, math.inf)
        return LocalOutcome(origin, x, feasible, value * (1.0 if feasible else self.scale), worst, d, duration, found)


def _progress_reporter(
    progress: Callable[[int, int, str], None] | None, objective: str
) -> Callable[[LocalOutcome, int, int], None] | None:
    """The search's per-solve callback, in ``progress(done, planned, message)`` form; None without ``progress``."""
    if progress is None:
        return None
    symbol = criterion(objective).symbol

    def report(o: LocalOutcome, done: int, planned: int) -> None:
        res = o.detail[0]
        what = f"{symbol} = {o.value:.6g}" if o.feasible else f"violation {o.violation:.1e}"
        progress(done, planned, f"{o.origin}: {res.message}, {int(res.nit)} iterations ({what})")

    return report


def _result_of(solver: _LocalSolver, log: SearchLog, wall: float) -> GaitResult:
    """The :class:`GaitResult` of a search: its best outcome, with a status and a message that say what it is."""
    if not log.outcomes:
        raise ValueError(f"the time limit ({solver.settings.time_limit:g} s) ended the search before its first start")
    best = log.best
    assert best is not None
    res, x, _worst, _worst_name, violated, _ = best.detail
    status: GaitStatus
    if best.feasible:
        status, message = GaitStatus.OPTIMAL, "converged; every constraint holds on the fine grid"
        if getattr(res, "refined_grid", None) is not None:
            message += f"; grid refined to {res.refined_grid} points"
        if getattr(res, "kept_start", False):
            message += "; at its start, which SLSQP left for a dearer point"
        if log.cut_short:
            status = GaitStatus.CUT_SHORT
            message = f"{log.stop_reason} after {len(log.outcomes)} local solves; best so far: {message}"
    else:  # no feasible start: the least violating one, and why
        if violated:
            status = GaitStatus.INFEASIBLE
            message = "no start reached a feasible point; violated: " + "; ".join(violated)
        else:
            status = GaitStatus.NOT_CONVERGED
            message = f"the optimiser stopped without converging: {res.message}"
        if log.cut_short:
            message += f" ({log.stop_reason} after {len(log.outcomes)} local solves)"
    problem, report = solver.problem, solver.report
    result = _package(
        report, solver.checker, solver.settings, _project(problem, report, x), best.detail, status, message
    )
    result.wall_time_s = wall
    if report is not problem:
        result.parameters = {**problem.layout.named(x), **result.parameters}
        result.message += "; R2x by annex D's closed form (searched as a cubic)"
    return result


def _evaluate(problem: GaitProblem, x: np.ndarray, basis: object) -> tuple[float, float, dict]:
    """d (gaits 1/2) or D walked per step (gait 3), T, and every criterion of the step of ``x`` on ``basis``
    (empty where the model is not finite, as where a closing Jacobian such as (4.9)'s is singular)."""
    with np.errstate(all="ignore"):
        try:
            step = problem.step(x, basis, np)
        except np.linalg.LinAlgError:  # JAX returns non-finite values there; numpy raises
            return math.nan, math.nan, {}
        return float(step["d"]), float(step["T"]), _criteria(problem, step)


def _criteria(problem: GaitProblem, step: dict) -> dict:
    """Every criterion of ``step`` (exact definitions); {} where the model is not finite."""
    _t, torque, _rate = problem.series(step)
    if not (bool(np.all(np.isfinite(torque))) and float(step["d"]) > 0):
        return {}
    return problem.criteria(step).as_dict()


def _continued(
    gait: int,
    speed: float,
    source_speed: float,
    case: CaseOptions,
    objective: str,
    settings: OptimizerSettings,
    biped: Biped,
) -> np.ndarray:
    """The optimum of the search at ``source_speed``, carried to ``speed`` by one local solve per
    ``settings.continuation_step`` (each from the previous step's optimum, or its best point); the start it gives
    at ``speed``."""
    inner = replace(settings, continuation=(), time_limit=None)
    found = optimize_gait(gait, source_speed, case, objective, inner, biped)
    n = max(1, math.ceil(abs(speed - source_speed) / settings.continuation_step - 1e-9))
    names = make_problem(gait, speed, case, objective, biped).layout.names
    x = np.array([found.parameters[name] for name in names])
    local = replace(inner, hops=0)
    for u in np.linspace(source_speed, speed, n + 1)[1:-1]:
        found = optimize_gait(gait, float(u), case, objective, local, biped, initial_points=[x])
        x = np.array([found.parameters[name] for name in names])
    return x


def assess_point(
    gait: int,
    speed: float,
    case: CaseOptions,
    objective: str,
    x: np.ndarray,
    settings: OptimizerSettings | None = None,
    biped: Biped | None = None,
) -> dict:
    """Whether the point ``x`` of the problem's layout is itself feasible (every constraint on the fine grid
    within ``feasibility_tolerance``, as an optimum is accepted) and its criterion there: ``{"feasible",
    "objective_value", "max_violation", "worst_constraint"}`` (the nesting closure's check of a projected optimum).
    """
    settings = settings or OptimizerSettings()
    biped = biped or Biped(HYDROID)
    problem = make_problem(gait, speed, case, objective, biped)
    report = problem.report_problem()
    checker = CompiledProblem(report, settings)
    x_check = _project(problem, report, np.clip(np.asarray(x, dtype=float), problem.layout.lower, problem.layout.upper))
    worst, worst_name, violated = checker.violations(x_check, checker.fine_basis)
    _d, _t, criteria = _evaluate(report, x_check, checker.fine_basis)
    value = criteria.get(objective, math.inf)
    return {
        "feasible": bool(not violated and math.isfinite(value)),
        "objective_value": value if math.isfinite(value) else None,
        "max_violation": worst if math.isfinite(worst) else None,
        "worst_constraint": worst_name,
    }


def _project(search: GaitProblem, report: GaitProblem, x: np.ndarray) -> np.ndarray:
    """``x`` of ``search`` restricted to the parameters of ``report`` (the same problem less its R2x cubic)."""
    if search is report:
        return x
    named = search.layout.named(x)
    return np.array([named[n] for n in report.layout.names])


def _package(
    problem: GaitProblem,
    compiled: CompiledProblem,
    settings: OptimizerSettings,
    x: np.ndarray,
    detail: tuple,
    status: str,
    message: str,
) -> GaitResult:
    """The :class:`GaitResult` of the point ``x`` of ``problem``, evaluated on the fine grid; ``detail`` is its local
    solve's record (:meth:`_LocalSolver.outcome`: SciPy's result, the worst violation and its constraint)."""
    res, _x, worst, worst_name = detail[:4]
    step = problem.step(x, compiled.fine_basis, np)
    criteria = _criteria(problem, step)
    finite = bool(criteria)
    return GaitResult(
        status=status,
        message=message,
        gait=problem.gait,
        case=problem.case.case,
        speed=problem.speed,
        objective=problem.objective,
        case_options=asdict(problem.case),
        parameters=problem.layout.named(x),
        criteria=criteria,
        step_length=float(step["d"]),
        step_time=float(step["T"]),
        converged=bool(res.success),
        iterations=int(res.nit),
        starts=settings.starts,
        seed=settings.seed,
        max_violation=float(worst),
        worst_constraint=worst_name,
        wall_time_s=0.0,
        provenance=_provenance(settings),
        trajectory=problem.trajectory(step) if finite else pd.DataFrame(),
        **problem.result_fields(x, step, finite),
    )
