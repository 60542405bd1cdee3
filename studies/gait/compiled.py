"""One gait problem's objective, constraints and exact Jacobians, compiled with JAX once per problem structure.

The objective and every constraint are one JAX function of the parameter vector; its Jacobian comes from
forward-mode automatic differentiation (``jax.jacfwd``). No finite differences. :class:`CompiledProblem` also
restores feasibility, measures first-order optimality and re-checks the constraints on a finer grid.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np
from scipy.optimize import minimize, nnls

from multibody import Biped

from .gaits import GaitProblem

if TYPE_CHECKING:
    from .optimize import OptimizerSettings

jax.config.update("jax_enable_x64", True)

#: Constraint groups that are part of the objective's formulation, not of the gait (see violations()).
AUXILIARY_GROUPS: frozenset[str] = frozenset({"peak power epigraph"})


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
        template.speed = speed  # type: ignore[assignment]  # the traced speed, a JAX tracer, while tracing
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
        self.basis = problem.grids(settings.n_grid)
        self.fine_basis = problem.grids(settings.n_grid, settings.check_refinement)
        profile_grid = self.basis
        x0 = problem.default_guess()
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

    def groups(self, x: np.ndarray, basis: object, xp: object) -> tuple[list, list]:
        step = self.problem.step(x, basis, xp)
        return self.problem.constraint_groups(x, step, xp)

    def _eval(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self._cache_x is None or not np.array_equal(x, self._cache_x):
            values, jac = self._both(jnp.asarray(x))
            self._cache = (np.asarray(values), np.asarray(jac))
            self._cache_x = np.array(x, copy=True)
            self.evaluations += 1
        assert self._cache is not None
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
            res = minimize(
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
            res = minimize(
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
        scale = max(float(np.linalg.norm(grad)), 1e-300)
        if normals.size == 0:
            return float(np.linalg.norm(grad)) / scale
        residual = float(nnls(normals.T, grad, maxiter=50 * normals.shape[0])[1])
        return residual / scale

    def violations(self, x: np.ndarray, basis: object) -> tuple[float, str, list[str]]:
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
