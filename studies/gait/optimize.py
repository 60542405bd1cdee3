"""Multi-start constrained optimisation of a gait with exact derivatives (JAX) and SciPy's SLSQP.

The objective and every constraint are one JAX function of the parameter
vector; its Jacobian comes from forward-mode automatic differentiation
(``jax.jacfwd``), compiled once per problem structure. No finite differences.

A start's outcome is accepted as a gait only if SLSQP reports success *and*
every constraint holds, re-checked on a grid ``check_refinement`` times finer
than the optimisation grid, within ``feasibility_tolerance`` (scaled units:
fractions of a limit, of the weight, decimetres, m/s). Otherwise the result is
``infeasible`` or ``not_converged``, naming the violated constraints.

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
from dataclasses import asdict, dataclass, replace

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
from scipy.optimize import minimize, nnls

from multibody import HYDROID, Biped

from .cases import CaseOptions
from .criteria import compute_criteria
from .double_support_gait import DoubleSupportGait
from .result import COORDINATES, GaitResult
from .search import DEFAULT_HOPS, DEFAULT_STARTS
from .single_support_gait import SingleSupportGait
from .spline import SplineBasis, uniform_grid

#: A gait problem: :class:`SingleSupportGait` (gaits 1, 2) or :class:`DoubleSupportGait` (gait 3). Both
#: expose ``layout``, ``step(x, grids, xp)``, ``constraint_groups``, ``objective_value``,
#: ``margin_profile`` and ``stiffness``; gait 3 also ``grids``, ``default_guess``, ``criteria``,
#: ``trajectory`` and ``impact_summary``, which this module supplies for gaits 1/2.
GaitProblem = SingleSupportGait | DoubleSupportGait

jax.config.update("jax_enable_x64", True)

#: Constraint groups that are part of the objective's formulation, not of the gait (see violations()).
AUXILIARY_GROUPS: frozenset[str] = frozenset({"peak power epigraph"})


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
        stall_iterations: a local solve stops when this many iterations in a row bring no better iterate (less
            violating, or cheaper once feasible; :class:`_StallWatch`); 0: never. Such solves cycle and would spend
            the rest of ``max_iterations`` for nothing.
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


#: Compiled (values, values + Jacobian) functions per problem structure, most recent last.
_COMPILED: dict[tuple, tuple] = {}
#: How many problem structures keep their compiled functions (a few MB of XLA code each).
COMPILED_CACHE_SIZE = 16


def _fingerprint(value: object) -> object:
    """A hashable description of one attribute of a problem (arrays by content, the robot by its parameters)."""
    if isinstance(value, np.ndarray):
        return ("array", value.shape, str(value.dtype), value.tobytes())
    if isinstance(value, Biped):
        return ("biped", repr(value.params))
    if isinstance(value, (list, tuple)):
        return tuple(_fingerprint(v) for v in value)
    if isinstance(value, dict):
        return tuple(sorted((k, _fingerprint(v)) for k, v in value.items()))
    return repr(value)


def _structure_key(problem: GaitProblem, settings: OptimizerSettings) -> tuple:
    """Everything a problem's trace depends on except its speed: its class and every attribute.

    An attribute without a value-based ``repr`` shows its address, so such a problem simply gets
    its own entry: the key can miss a reuse, never confuse two structures.
    """
    attributes = tuple((name, _fingerprint(value)) for name, value in sorted(vars(problem).items()) if name != "speed")
    return (type(problem).__qualname__, attributes, settings.n_grid, settings.check_refinement)


def _compiled_functions(problem: GaitProblem, settings: OptimizerSettings, basis: object) -> tuple:
    """The jitted ``values(x, speed)`` and ``both(x, speed)`` of ``problem``'s structure.

    The speed is a traced argument: the first problem of a structure is traced with its ``speed``
    attribute set to the tracer (it enters the step only through T = d / v), so every other speed
    of the same case reuses the compiled code instead of compiling again (≈ 2.6 s per problem,
    ``benchmarks/study_speedup.md``). ``tests/test_gait12.py`` checks that a reused function gives
    the values of a fresh compilation.
    """
    key = _structure_key(problem, settings)
    if key in _COMPILED:
        _COMPILED[key] = _COMPILED.pop(key)  # most recently used last
        return _COMPILED[key]
    template = problem

    def stacked(x: jax.Array, speed: jax.Array) -> jax.Array:
        saved = template.speed
        template.speed = speed
        try:
            step = template.step(x, basis, jnp)
            e, i = template.constraint_groups(x, step, jnp)
            obj = template.objective_value(x, step, jnp)
        finally:
            template.speed = saved
        return jnp.concatenate([jnp.reshape(obj, (1,)), *[a for _, a in e], *[a for _, a in i]])

    values = jax.jit(stacked)
    both = jax.jit(lambda x, speed: (stacked(x, speed), jax.jacfwd(stacked)(x, speed)))
    _COMPILED[key] = (values, both)
    while len(_COMPILED) > COMPILED_CACHE_SIZE:
        _COMPILED.pop(next(iter(_COMPILED)))
    return values, both


class CompiledProblem:
    """Objective, constraints and their exact Jacobians of one problem, compiled with JAX (once per
    problem structure: see :func:`_compiled_functions`)."""

    def __init__(self, problem: GaitProblem, settings: OptimizerSettings) -> None:
        self.problem = problem
        self.settings = settings
        if isinstance(problem, SingleSupportGait):
            self.basis = SplineBasis.with_via_point(uniform_grid(settings.n_grid))
            fine_n = settings.check_refinement * (settings.n_grid - 1) + 1
            self.fine_basis = SplineBasis.with_via_point(uniform_grid(fine_n))
            profile_grid = self.basis.tau
        else:
            # One grid per phase (double, single support); the re-check refines both.
            self.basis = problem.grids(settings.n_grid)
            self.fine_basis = problem.grids(settings.n_grid, settings.check_refinement)
            profile_grid = self.basis
        x0 = default_guess(problem)
        eq, ineq = self.groups(x0, self.basis, np)
        self.n_eq = sum(a.size for _, a in eq)
        self.n_ineq = sum(a.size for _, a in ineq)
        self.margins = settings.margin * np.concatenate(
            [problem.margin_profile(name, a.size, profile_grid) for name, a in ineq]
        )

        values, both = _compiled_functions(problem, settings, self.basis)
        speed = jnp.asarray(problem.speed)
        self._values = lambda x: values(x, speed)
        self._both = lambda x: both(x, speed)
        self._cache_x: np.ndarray | None = None
        self._cache: tuple[np.ndarray, np.ndarray] | None = None
        self.evaluations = 0

    def groups(self, x: np.ndarray, basis: SplineBasis, xp: object) -> tuple[list, list]:
        step = self.problem.step(x, basis, xp)
        return self.problem.constraint_groups(x, step, xp)

    def _eval(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self._cache_x is None or not np.array_equal(x, self._cache_x):
            values, jac = self._both(jnp.asarray(x))
            self._cache = (np.asarray(values), np.asarray(jac))
            self._cache_x = np.array(x, copy=True)
            self.evaluations += 1
        return self._cache

    def values(self, x: np.ndarray) -> np.ndarray:
        """[objective, equalities…, inequalities…] without derivatives."""
        return np.asarray(self._values(jnp.asarray(x)))

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        return self._eval(x)[1]

    def scipy_functions(self) -> tuple:
        n_eq, margin = self.n_eq, self.margins

        def fun(x: np.ndarray) -> tuple[float, np.ndarray]:
            v, j = self._eval(x)
            return float(v[0]), j[0]

        cons = [
            {
                "type": "eq",
                "fun": lambda x: self._eval(x)[0][1 : 1 + n_eq],
                "jac": lambda x: self._eval(x)[1][1 : 1 + n_eq],
            },
            {
                "type": "ineq",
                "fun": lambda x: self._eval(x)[0][1 + n_eq :] - margin,
                "jac": lambda x: self._eval(x)[1][1 + n_eq :],
            },
        ]
        return fun, cons

    def restore_feasibility(
        self, x0: np.ndarray, lower: np.ndarray, upper: np.ndarray, iterations: int = 300, elastic: int = 200
    ) -> np.ndarray:
        """A point near ``x0`` that (nearly) satisfies the constraints.

        First min Σ h² + Σ min(0, g − margin)² by bounded quasi-Newton (L-BFGS-B) with the exact
        Jacobian; then, if that point still violates a row, the elastic ℓ∞ problem
        min s subject to g − margin + s ≥ 0, |h| ≤ s, s ≥ 0 by SLSQP (at most ``elastic`` iterations;
        0 skips it), kept only if it lowers the largest violation. Gait 3 uses it before SLSQP, whose
        linearised subproblem is often incompatible at a start far from feasible. The squared penalty
        stalls with many rows slightly violated (its gradient vanishes with the violations); the ℓ∞
        phase moves them all at once and typically reaches s = 0 in a few iterations (measured at
        1.2 m/s: gait-3 cases B1, B2 and the knee-locked C1, which the penalty alone left infeasible).
        """
        from scipy.optimize import minimize as _minimize

        n_eq, margin = self.n_eq, self.margins

        def penalty(x: np.ndarray) -> tuple[float, np.ndarray]:
            v, j = self._eval(x)
            h = v[1 : 1 + n_eq]
            g = np.minimum(v[1 + n_eq :] - margin, 0.0)
            grad = 2.0 * (h @ j[1 : 1 + n_eq] + g @ j[1 + n_eq :])
            return float(h @ h + g @ g), grad

        def worst(x: np.ndarray) -> float:
            v = self._eval(x)[0]
            if not np.all(np.isfinite(v)):
                return math.inf
            return max(
                0.0,
                float(np.max(margin - v[1 + n_eq :], initial=0.0)),
                float(np.max(np.abs(v[1 : 1 + n_eq]), initial=0.0)),
            )

        with np.errstate(all="ignore"):
            res = _minimize(
                penalty,
                x0,
                jac=True,
                method="L-BFGS-B",
                bounds=list(zip(lower, upper, strict=True)),
                options={"maxiter": iterations},
            )
        x = np.asarray(res.x, dtype=float)
        x = x if np.all(np.isfinite(x)) else np.asarray(x0, dtype=float)
        s0 = worst(x)
        if elastic <= 0 or s0 == 0.0 or not math.isfinite(s0):
            return x

        def level(z: np.ndarray) -> tuple[float, np.ndarray]:
            grad = np.zeros_like(z)
            grad[-1] = 1.0
            return float(z[-1]), grad

        def rows(z: np.ndarray) -> np.ndarray:
            v = self._eval(z[:-1])[0]
            h = v[1 : 1 + n_eq]
            return np.concatenate([v[1 + n_eq :] - margin + z[-1], z[-1] - h, z[-1] + h])

        def rows_jac(z: np.ndarray) -> np.ndarray:
            j = self._eval(z[:-1])[1]
            jh = j[1 : 1 + n_eq]
            jac = np.concatenate([j[1 + n_eq :], -jh, jh])
            return np.concatenate([jac, np.ones((jac.shape[0], 1))], axis=1)

        with np.errstate(all="ignore"):
            res = _minimize(
                level,
                np.append(x, s0),
                jac=True,
                method="SLSQP",
                bounds=[*zip(lower, upper, strict=True), (0.0, None)],
                constraints=[{"type": "ineq", "fun": rows, "jac": rows_jac}],
                options={"maxiter": elastic, "ftol": 1e-12},
            )
        candidate = np.clip(np.asarray(res.x[:-1], dtype=float), lower, upper)
        return candidate if np.all(np.isfinite(candidate)) and worst(candidate) < s0 else x

    def kkt_residual(self, x: np.ndarray, lower: np.ndarray, upper: np.ndarray, active: float = 1e-6) -> float:
        """Relative first-order optimality residual at x (see ``OptimizerSettings.kkt_tolerance``).

        Active: the equalities (either sign), inequalities within ``active`` of the margin, and
        bounds within ``active`` of x. Multipliers by non-negative least squares.
        """
        values, jac = self._eval(np.asarray(x, dtype=float))
        grad = jac[0]
        eq = jac[1 : 1 + self.n_eq]
        g = values[1 + self.n_eq :] - self.margins
        ineq = jac[1 + self.n_eq :][g <= active]
        eye = np.eye(x.size)
        bounds = np.vstack([eye[x - lower <= active], -eye[upper - x <= active]])
        normals = np.vstack([eq, -eq, ineq, bounds])
        if normals.size == 0:
            return float(np.linalg.norm(grad) / max(np.linalg.norm(grad), 1e-300))
        _, residual = nnls(normals.T, grad, maxiter=50 * normals.shape[0])
        return float(residual / max(np.linalg.norm(grad), 1e-300))

    def violations(self, x: np.ndarray, basis: SplineBasis) -> tuple[float, str, list[str]]:
        """Largest violation on ``basis``'s grid, the worst constraint's name and every violated group.

        Only the physical constraints count. The epigraph rows (:data:`AUXILIARY_GROUPS`) tie the
        peak-power variables to the *sampled* power; between samples the true peak can exceed them,
        which changes no constraint of the gait, and the reported criteria use the exact peaks.
        """
        eq, ineq = self.groups(np.asarray(x, dtype=float), basis, np)
        ineq = [(name, arr) for name, arr in ineq if name not in AUXILIARY_GROUPS]
        worst, worst_name, violated = 0.0, "none", []
        tol = self.settings.feasibility_tolerance
        for name, arr in eq:
            v = float(np.max(np.abs(arr))) if arr.size else 0.0
            if v > worst:
                worst, worst_name = v, name
            if v > tol:
                violated.append(f"{name} ({v:.2e})")
        for name, arr in ineq:
            v = float(np.max(-arr, initial=0.0))
            if not math.isfinite(v):
                v = math.inf
            if v > worst:
                worst, worst_name = v, name
            if v > tol:
                violated.append(f"{name} ({v:.2e})")
        return worst, worst_name, violated


def default_guess(problem: GaitProblem, step_length: float | None = None, crouch: float | None = None) -> np.ndarray:
    """The documented initial guess of ``problem`` (:meth:`SingleSupportGait.default_guess`,
    :meth:`DoubleSupportGait.default_guess`): its design point at the nominal values, start 0 of every search."""
    return problem.default_guess(step_length, crouch)


def starting_points(problem: GaitProblem, settings: OptimizerSettings) -> list[np.ndarray]:
    """The default guess, then seeded variations: other step lengths and a Gaussian spread per block."""
    rng = np.random.default_rng(settings.seed)
    layout = problem.layout
    x0 = default_guess(problem)
    points = [x0]
    if isinstance(problem, SingleSupportGait):
        d0 = float(np.clip(0.25 + 0.25 * problem.speed, 0.2, 0.55))
    else:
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


def _trajectory(problem: GaitProblem, step: dict) -> pd.DataFrame:
    if not isinstance(problem, SingleSupportGait):
        return problem.trajectory(step)
    biped = problem.biped
    cols: dict[str, np.ndarray] = {"t": step["t"]}
    for prefix, key in (("", "q"), ("dq_", "dq"), ("ddq_", "ddq")):
        for j, c in enumerate(COORDINATES):
            cols[f"{prefix}{c}"] = step[key][:, j]
    for i in range(6):
        cols[f"theta_{i + 1}"] = step["theta"][:, i]
    for i in range(6):
        cols[f"dtheta_{i + 1}"] = step["theta_rate"][:, i]
    for i in range(6):
        cols[f"torque_{i + 1}"] = step["torque"][:, i]
    for i in range(6):
        cols[f"spring_torque_{i + 1}"] = step["spring_torque"][:, i]
    cols["knee_lock_torque"] = step["knee_lock_torque"]
    r = step["reaction"]
    cols["R1x"], cols["R1y"] = r[:, 0], r[:, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        cols["zmp"] = step["zmp_moment"] / r[:, 1]
    cog = biped.single.centre_of_mass(step["q"])
    cols["cog_x"], cols["cog_y"] = cog[:, 0], cog[:, 1]
    cols["heel2_y"], cols["toe2_y"] = step["heel2_y"], step["toe2_y"]
    return pd.DataFrame(cols)


def optimize_gait(
    gait: int,
    speed: float,
    case: CaseOptions | None = None,
    objective: str = "torque",
    settings: OptimizerSettings | None = None,
    biped: Biped | None = None,
    progress: object | None = None,
    initial_points: list[np.ndarray] | None = None,
    seed_results: list[GaitResult] | None = None,
) -> GaitResult:
    """Find the optimal cyclic step of gait 1, 2 or 3 at ``speed`` for ``case`` and ``objective``.

    The search (:mod:`studies.gait.search`): a local solve (SLSQP, exact Jacobians) from every start, then
    basin hopping from the best. The starts: the default guess and the space-filling design
    (``settings.starts``, ``settings.design``), or ``initial_points`` instead; then the optima of
    ``seed_results`` projected onto this case (:func:`studies.gait.projection.project`), and the optima carried
    here from the speeds of ``settings.continuation``.

    Args:
        gait: 1, 2 (:class:`SingleSupportGait`) or 3 (:class:`DoubleSupportGait`).
        speed: walking speed (m/s), > 0.
        case: the study case, :class:`CaseOptions` (case A by default).
        objective: ``"torque"``, ``"energy"``, ``"hydraulic"`` or ``"storage"``.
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
    from .design import hop, space_filling_starts
    from .projection import project
    from .search import LocalOutcome, run_search

    case = case or CaseOptions()
    settings = settings or OptimizerSettings()
    biped = biped or Biped(HYDROID)
    problem = make_problem(gait, speed, case, objective, biped)
    t0 = time.perf_counter()
    compiled = CompiledProblem(problem, settings)
    # Gait 3 with the torque objective: SLSQP searches with the smooth cubic R2x(t) (its line search
    # fails through the kinks of annex D's clamps, measured at 1.2 m/s), and the result is evaluated
    # and re-checked with R2x from annex D's closed form, which can only lower C_Γ on the same motion.
    report, checker = problem, compiled
    if isinstance(problem, DoubleSupportGait) and objective == "torque":
        report = DoubleSupportGait(speed, case, objective, biped, r2x_closed_form=True)
        checker = CompiledProblem(report, settings)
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
            if arr.shape != (problem.layout.size,) or not np.all(np.isfinite(arr)):
                raise ValueError(
                    f"initial_points[{i}]: expected {problem.layout.size} finite values "
                    f"({', '.join(problem.layout.names)}), got shape {arr.shape}"
                )
            starts.append((f"initial point {i}", np.clip(arr, problem.layout.lower, problem.layout.upper)))
        if not starts:
            raise ValueError("initial_points: give at least one start, or None for the default starts")
    for other in seed_results or []:
        if other.gait != gait:
            raise ValueError(f"seed_results: a gait-{other.gait} optimum cannot start a gait-{gait} search")
        starts.append((f"seed: case {other.case} at {other.speed:g} m/s", project(other, problem)))
    for source_speed in settings.continuation:
        starts.append(
            (
                f"continuation from {source_speed:g} m/s",
                _continued(gait, speed, source_speed, case, objective, settings, biped),
            )
        )
    # Gait 3 with a peak criterion (C_hex, C_s): a start that SLSQP does not take to an accepted gait
    # is run a second time through the C_Γ search problem of the same case, with the peaks then set
    # just above that motion's own (:func:`_torque_prelude`); the better of the two outcomes counts.
    # Measured at 1.0 m/s with the knee locked: from the default guess SLSQP on the epigraph
    # formulation leaves the feasible region for good, from the C_Γ point it converges; for cases A,
    # B1-B3 at 1.2 m/s the direct route converges (and from the C_Γ point B1 did not).
    prelude = None
    if isinstance(problem, DoubleSupportGait) and problem.layout.has("peak_power"):
        prelude = CompiledProblem(DoubleSupportGait(speed, case, "torque", biped, r2x_closed_form=False), settings)

    def outcome(res: object, solved: CompiledProblem = compiled) -> tuple:
        x = np.clip(res.x, problem.layout.lower, problem.layout.upper)
        finite = bool(np.all(np.isfinite(solved.values(x))))
        if finite and not res.success and res.status == 8:
            # The line search stalled: accept the point only if it satisfies the first-order
            # optimality (KKT) conditions, checked independently of SLSQP.
            residual = solved.kkt_residual(x, problem.layout.lower, problem.layout.upper)
            if residual <= settings.kkt_tolerance:
                res.success = True
                res.message = f"{res.message}; KKT conditions hold (relative residual {residual:.1e})"
        x_check = _project(problem, report, x)
        worst, worst_name, violated = (
            checker.violations(x_check, checker.fine_basis)
            if finite
            else (math.inf, "non-finite model", ["non-finite"])
        )
        # The value of the criterion as reported (gait 3's C_Γ with annex D's R2x), to rank the outcomes.
        objective_value = float(checker.values(x_check)[0]) if finite else math.inf
        return (res, x, worst, worst_name, violated, objective_value)

    refined: list[CompiledProblem] = []  # the denser grids, compiled when first needed

    def refine(found: tuple) -> tuple:
        """Grid refinement (module docstring): the start solved again on denser grids while it converges but
        fails the fine re-check; the first accepted outcome, or the last one."""
        for level in range(settings.grid_refinements):
            if not (found[0].success and found[4]):
                break
            if len(refined) <= level:
                n_grid = 2 ** (level + 1) * (settings.n_grid - 1) + 1
                refined.append(CompiledProblem(problem, replace(settings, n_grid=n_grid)))
            res = _solve_start(refined[level], found[1], settings)
            nit = int(found[0].nit) + int(res.nit)
            again = outcome(res, refined[level])
            again[0].nit = nit
            again[0].refined_grid = refined[level].settings.n_grid
            again[0].message = f"{again[0].message} (grid refined to {again[0].refined_grid} points)"
            found = again
        return found

    scale = report.scales.objective_scale(objective)

    def solve(x0: np.ndarray, origin: str) -> LocalOutcome:
        found = outcome(_solve_start(compiled, x0, settings))
        if prelude is not None and not (found[0].success and not found[4]):
            start, spent = _torque_prelude(problem, prelude, x0, settings)
            res = _solve_start(compiled, start, settings)
            total = spent + int(res.nit) + int(found[0].nit)
            second = outcome(res)
            if (second[0].success and not second[4]) or second[2] < found[2]:
                res.message = f"{res.message} (second route, through the C_Γ search)"
                found = second
            found[0].nit = total
        found = refine(found)
        res, x, worst, _name, violated, value = found
        feasible = bool(res.success and not violated)
        x_report = _project(problem, report, x)
        d, duration, criteria = _evaluate(report, x_report, checker.fine_basis if feasible else checker.basis)
        if feasible:  # ranked and listed by the criterion as reported (exact, on the fine grid)
            value = criteria.get(objective, math.inf)
        return LocalOutcome(origin, x, feasible, value * (1.0 if feasible else scale), worst, d, duration, found)

    def report_progress(o: LocalOutcome, done: int, planned: int) -> None:
        if progress is None:
            return
        res = o.detail[0]
        what = f"{_CRITERION_SYMBOL[objective]} = {o.value:.6g}" if o.feasible else f"violation {o.violation:.1e}"
        progress(done, planned, f"{o.origin}: {res.message}, {int(res.nit)} iterations ({what})")

    log = run_search(
        starts,
        solve,
        lambda x, rng: hop(problem, x, rng, settings.hop_scale),
        settings.hops,
        settings.seed,
        settings.time_limit,
        report_progress,
    )
    wall = time.perf_counter() - t0
    if not log.outcomes:
        raise ValueError(f"the time limit ({settings.time_limit:g} s) ended the search before its first start")
    best = log.best
    assert best is not None
    res, x, worst, worst_name, violated, _ = best.detail
    if best.feasible:
        status, message = "optimal", "converged; every constraint holds on the fine grid"
        if getattr(res, "refined_grid", None) is not None:
            message += f"; grid refined to {res.refined_grid} points"
        if log.cut_short:
            status = "cut_short"
            message = f"{log.stop_reason} after {len(log.outcomes)} local solves; best so far: {message}"
    else:
        # No feasible start: the least violating one, say why.
        if violated:
            status = "infeasible"
            message = "no start reached a feasible point; violated: " + "; ".join(violated)
        else:
            status = "not_converged"
            message = f"the optimiser stopped without converging: {res.message}"
        if log.cut_short:
            message += f" ({log.stop_reason} after {len(log.outcomes)} local solves)"
    result = _package(
        report, checker, settings, _project(problem, report, x), res, status, message, worst, worst_name, wall
    )
    result.search = {"design": settings.design if initial_points is None else "initial points", **log.summary()}
    if report is not problem:
        result.parameters = {**problem.layout.named(x), **result.parameters}
        result.message += "; R2x by annex D's closed form (searched as a cubic)"
    return result


#: The criterion's symbol in progress lines.
_CRITERION_SYMBOL = {"torque": "C_Γ", "energy": "C_E", "hydraulic": "C_hex", "storage": "C_s"}


def _evaluate(problem: GaitProblem, x: np.ndarray, basis: object) -> tuple[float, float, dict]:
    """d (gaits 1/2) or D walked per step (gait 3), T, and every criterion of the step of ``x`` on ``basis``
    (empty where the model is not finite)."""
    with np.errstate(all="ignore"):
        step = problem.step(x, basis, np)
        return float(step["d"]), float(step["T"]), _criteria(problem, step)


def _criteria(problem: GaitProblem, step: dict) -> dict:
    """Every criterion of ``step`` (:func:`compute_criteria`, exact definitions); {} where the model is not finite."""
    if isinstance(problem, SingleSupportGait):
        if not (bool(np.all(np.isfinite(step["torque"]))) and float(step["d"]) > 0):
            return {}
        return compute_criteria(
            step["t"],
            step["torque"],
            step["theta_rate"],
            float(step["d"]),
            problem.biped.params.weight,
            problem.case.knee_locked,
        ).as_dict()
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
    report = problem
    if isinstance(problem, DoubleSupportGait) and objective == "torque":
        report = DoubleSupportGait(speed, case, objective, biped, r2x_closed_form=True)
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


#: SciPy status of a local solve stopped by :class:`_StallWatch` (SciPy's own for a callback's StopIteration).
STALLED = 99


#: :class:`_StallWatch` stops only solves whose best iterate is still this far from feasible (scaled units).
STALL_VIOLATION = 1e-2


class _StallWatch:
    """An SLSQP callback that stops a solve far from feasible whose iterates stopped improving
    (``OptimizerSettings.stall_iterations``).

    An iterate improves when it is the least violating so far (by 1 %), or, once the violation is within the
    feasibility tolerance, the cheapest so far. The solve stops after the window without improvement if its best
    iterate still violates a constraint by more than :data:`STALL_VIOLATION`; a solve near the feasible set goes on
    (the peak criteria's epigraph solves creep along it for hundreds of iterations and converge). Measured on
    gait 2, case A at 0.5 m/s: the starts that end at the iteration limit cycle between the same two iterates,
    violating by 58 and 180, from their 40th iteration on, and took 26 s of the search's 28 s.
    """

    def __init__(self, compiled: CompiledProblem, window: int) -> None:
        self.compiled, self.window = compiled, window
        self.tolerance = compiled.settings.feasibility_tolerance
        self.best: tuple[float, float] = (math.inf, math.inf)  # (violation, objective)
        self.best_x: np.ndarray | None = None
        self.since = 0
        self.stalled = False

    def __call__(self, xk: np.ndarray) -> None:
        values = self.compiled._eval(np.asarray(xk, dtype=float))[0]
        c = self.compiled
        h = values[1 : 1 + c.n_eq]
        g = values[1 + c.n_eq :] - c.margins
        violation = max(float(np.max(np.abs(h), initial=0.0)), float(np.max(-g, initial=0.0)), 0.0)
        objective = float(values[0])
        if not (math.isfinite(violation) and math.isfinite(objective)):
            violation, objective = math.inf, math.inf
        best_v, best_f = self.best
        feasible = violation <= self.tolerance
        if (feasible and (best_v > self.tolerance or objective < best_f)) or (
            not feasible and violation < 0.99 * best_v
        ):
            self.best, self.best_x, self.since = (violation, objective), np.array(xk, dtype=float), 0
            return
        self.since += 1
        if self.since >= self.window and self.best_x is not None and self.best[0] > STALL_VIOLATION:
            self.stalled = True
            raise StopIteration


def _solve_start(compiled: CompiledProblem, x0: np.ndarray, settings: OptimizerSettings) -> object:
    """One start: (gait 3) the restoration, then SLSQP with its restarts; SciPy's result, ``nit`` summed."""
    problem = compiled.problem
    lower, upper = problem.layout.lower, problem.layout.upper
    gait3 = not isinstance(problem, SingleSupportGait)
    restart_on = (4, 8) if gait3 else (8,)
    fun, cons = compiled.scipy_functions()
    bounds = list(zip(lower, upper, strict=True))
    start = compiled.restore_feasibility(x0, lower, upper) if gait3 else x0
    res, iterations = None, 0
    for _attempt in range(1 + settings.restarts):
        watch = _StallWatch(compiled, settings.stall_iterations)
        with np.errstate(all="ignore"):
            res = minimize(
                fun,
                start,
                jac=True,
                method="SLSQP",
                bounds=bounds,
                constraints=cons,
                options={"maxiter": settings.max_iterations, "ftol": settings.ftol},
                callback=watch if settings.stall_iterations else None,
            )
        if watch.stalled:
            res.x, res.status = watch.best_x, STALLED
            res.message = f"stalled: no better iterate in {settings.stall_iterations} iterations"
        iterations += int(res.nit)
        # SLSQP's line search can stall near an optimum ("positive directional derivative",
        # exit mode 8); a restart from where it stopped rebuilds its quasi-Newton matrix.
        # Gait 3 also restarts after "inequality constraints incompatible" (exit mode 4), which
        # its linearised subproblem reports near feasible points.
        if res.success or res.status not in restart_on or not np.all(np.isfinite(res.x)):
            break
        start = res.x
    res.nit = iterations
    return res


def _torque_prelude(
    problem: DoubleSupportGait, prelude: CompiledProblem, x0: np.ndarray, settings: OptimizerSettings
) -> tuple[np.ndarray, int]:
    """``x0`` moved to where the C_Γ search (same case, R2x as a cubic) takes it, peaks set from that motion.

    The C_Γ point need not be optimal, only a better start than ``x0``: one start of
    :func:`_solve_start` on it. Returns the start for ``problem`` and the iterations spent.
    """
    torque = prelude.problem
    named = problem.layout.named(x0)
    lower, upper = torque.layout.lower, torque.layout.upper
    res = _solve_start(prelude, np.array([named[n] for n in torque.layout.names]), settings)
    if np.all(np.isfinite(res.x)):
        named.update(torque.layout.named(np.clip(res.x, lower, upper)))
    return problem.with_motion_peaks(np.array([named[n] for n in problem.layout.names])), int(res.nit)


def _project(search: GaitProblem, report: GaitProblem, x: np.ndarray) -> np.ndarray:
    """``x`` of ``search`` restricted to the parameters of ``report`` (the same problem less its R2x cubic)."""
    if search is report:
        return x
    named = search.layout.named(x)
    return np.array([named[n] for n in report.layout.names])


def make_problem(gait: int, speed: float, case: CaseOptions, objective: str, biped: Biped) -> GaitProblem:
    """The optimisation problem of ``gait`` (1, 2 or 3)."""
    if gait == 3:
        # The search problem: R2x as a cubic for every objective (see optimize_gait for C_Γ).
        return DoubleSupportGait(speed, case, objective, biped, r2x_closed_form=False)
    return SingleSupportGait(gait, speed, case, objective, biped)


def _package(
    problem: GaitProblem,
    compiled: CompiledProblem,
    settings: OptimizerSettings,
    x: np.ndarray,
    res: object,
    status: str,
    message: str,
    worst: float,
    worst_name: str,
    wall: float,
) -> GaitResult:
    step = problem.step(x, compiled.fine_basis, np)
    gait3 = not isinstance(problem, SingleSupportGait)
    extra: dict = {}
    criteria = _criteria(problem, step)
    finite = bool(criteria)
    if gait3:
        impact = problem.impact_summary(step) if finite else {}
        beta = float(problem.beta(x)) if problem.case.knee_locked else None
        springs = [float(k) for k in np.asarray(problem.stiffness(x, np, "single"))]
        extra = {
            "double_support_time": float(step["T_ds"]),
            "foot_gap": float(step["gap"]),
            "spring_mode": problem.mode,
            "springs_double_support": [float(k) for k in np.asarray(problem.stiffness(x, np, "double"))],
        }
    else:
        impact = {}
        if problem.impact_kind is not None and finite:
            impact = {lab: float(v) for lab, v in zip(step["impulse_labels"], step["impulse"], strict=True)}
        beta = None
        if problem.case.knee_locked:
            beta = float(problem._beta(x))
        springs = [float(k) for k in np.asarray(problem.stiffness(x, np))]
    trajectory = _trajectory(problem, step) if finite else pd.DataFrame()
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
        knee_lock_angle=beta,
        springs=springs,
        converged=bool(res.success),
        iterations=int(res.nit),
        starts=settings.starts,
        seed=settings.seed,
        max_violation=float(worst),
        worst_constraint=worst_name,
        wall_time_s=wall,
        impact=impact,
        provenance=_provenance(settings),
        trajectory=trajectory,
        **extra,
    )


def stiffness_sweep(
    basic: GaitResult,
    joint: str,
    stiffnesses: list[float] | np.ndarray,
    modes: tuple[int, ...] = (1, 2, 3, 4, 5, 6),
    settings: OptimizerSettings | None = None,
    biped: Biped | None = None,
) -> pd.DataFrame:
    """The preliminary study of §5.5: the basic gait-3 optimum re-evaluated with springs, not re-optimised.

    For every activation mode and stiffness K, the trajectory of ``basic`` (a case-A gait-3 result) is
    kept; only the spring torques change what the actuators provide (R2x is re-chosen by annex D for
    the torque objective, kept as optimised otherwise). Returns one row per (mode, K) with every
    criterion, the largest constraint violation on the fine grid and whether all constraints hold.
    """
    if basic.gait != 3 or basic.case != "A":
        raise ValueError(
            f"the K-sweep re-evaluates a basic (case A) gait-3 result; got gait {basic.gait}, case {basic.case}"
        )
    settings = settings or OptimizerSettings(**basic.provenance.get("settings", {}))
    biped = biped or Biped(HYDROID)
    rows = []
    for mode in modes:
        for k in stiffnesses:
            case = CaseOptions("B1", joint=joint, stiffness=float(k), mode=int(mode))
            problem = DoubleSupportGait(basic.speed, case, basic.objective, biped)
            x = np.array([basic.parameters[n] for n in problem.layout.names])
            compiled = CompiledProblem(problem, settings)
            worst, worst_name, violated = compiled.violations(x, compiled.fine_basis)
            crit = problem.criteria(problem.step(x, compiled.fine_basis, np)).as_dict()
            rows.append(
                {
                    "mode": int(mode),
                    "joint": joint,
                    "K": float(k),
                    **crit,
                    "max_violation": worst,
                    "worst_constraint": worst_name,
                    "feasible": not violated,
                }
            )
    return pd.DataFrame(rows)
