"""One local solve: SLSQP from one start, restarted where its line search stalls, stopped where it cycles."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.optimize import minimize

from .compiled import CompiledProblem
from .gaits import GaitProblem

if TYPE_CHECKING:
    from .optimize import OptimizerSettings


#: SciPy status of a local solve stopped by :class:`StallWatch` (SciPy's own for a callback's StopIteration).
STALLED = 99


#: :class:`StallWatch` stops only solves whose best iterate is still this far from feasible (scaled units).
STALL_VIOLATION = 1e-2


class StallWatch:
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


def solve_start(compiled: CompiledProblem, x0: np.ndarray, settings: OptimizerSettings) -> Any:
    """One start: (gait 3) the restoration, then SLSQP with its restarts; SciPy's result, ``nit`` summed."""
    problem = compiled.problem
    lower, upper = problem.layout.lower, problem.layout.upper
    fun, cons = compiled.scipy_functions()
    bounds = list(zip(lower, upper, strict=True))
    start = compiled.restore_feasibility(x0, lower, upper) if problem.RESTORE_BEFORE_SOLVE else x0
    res: Any = None
    iterations = 0
    for _attempt in range(1 + settings.restarts):
        watch = StallWatch(compiled, settings.stall_iterations)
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
        # its linearised subproblem reports near feasible points (GaitProblem.RESTART_ON).
        if res.success or res.status not in problem.RESTART_ON or not np.all(np.isfinite(res.x)):
            break
        start = res.x
    res.nit = iterations
    return res


def torque_prelude(
    problem: GaitProblem, prelude: CompiledProblem, x0: np.ndarray, settings: OptimizerSettings
) -> tuple[np.ndarray, int]:
    """``x0`` moved to where the C_Γ search (same case, R2x as a cubic) takes it, peaks set from that motion.

    The C_Γ point need not be optimal, only a better start than ``x0``: one start of
    :func:`solve_start` on it. Returns the start for ``problem`` and the iterations spent.
    """
    torque = prelude.problem
    named = problem.layout.named(x0)
    lower, upper = torque.layout.lower, torque.layout.upper
    res = solve_start(prelude, np.array([named[n] for n in torque.layout.names]), settings)
    if np.all(np.isfinite(res.x)):
        named.update(torque.layout.named(np.clip(res.x, lower, upper)))
    return problem.with_motion_peaks(np.array([named[n] for n in problem.layout.names])), int(res.nit)
