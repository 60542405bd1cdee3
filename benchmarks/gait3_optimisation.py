"""Benchmark: one gait-3 optimisation at 1.2 m/s, exact JAX Jacobians vs SLSQP on finite differences.

Both runs solve the same problem (:class:`studies.gait.double_support_gait.DoubleSupportGait`, case A,
objective C_Γ, the search formulation with R2x as a cubic, 41 + 21 samples) with SciPy's SLSQP and the
same tolerances, from the same start: the documented default guess moved near feasibility by the
optimiser's restoration step (:meth:`CompiledProblem.restore_feasibility`, timed separately). They
differ only in the derivatives:

* ours: objective, constraints and their Jacobian from one compiled JAX function (``jax.jacfwd``);
* baseline: the numpy model, with SciPy's finite differences for the objective and each constraint
  group, as SLSQP does when no Jacobian is given.

Reported: compile time, restoration time, the median solve time over repeats, iterations, the
objective, the fine-grid violation, and the ratio.

Run: ``.venv/bin/python benchmarks/gait3_optimisation.py [--repeats 3]``.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import jax
import numpy as np
from scipy.optimize import minimize

from multibody import Biped
from studies.gait.cases import CaseOptions
from studies.gait.optimize import CompiledProblem, OptimizerSettings, default_guess, make_problem

SPEED = 1.2


def _time(fn, repeats: int) -> list[float]:
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="solves per method (median reported)")
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error("--repeats must be ≥ 1")

    settings = OptimizerSettings(starts=1, hops=0)
    problem = make_problem(3, SPEED, CaseOptions(), "torque", Biped())
    bounds = list(zip(problem.layout.lower, problem.layout.upper, strict=True))
    options = {"maxiter": settings.max_iterations, "ftol": settings.ftol}

    t0 = time.perf_counter()
    compiled = CompiledProblem(problem, settings)
    guess = default_guess(problem)
    compiled.jacobian(guess)
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    x0 = compiled.restore_feasibility(guess, problem.layout.lower, problem.layout.upper)
    restore_s = time.perf_counter() - t0
    fun, cons = compiled.scipy_functions()
    results = {}

    def ours() -> None:
        compiled._cache_x = None
        results["ours"] = minimize(fun, x0, jac=True, method="SLSQP", bounds=bounds, constraints=cons, options=options)

    margin, basis = compiled.margins, compiled.basis

    def numpy_values(x: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        step = problem.step(x, basis, np)
        eq, ineq = problem.constraint_groups(x, step, np)
        obj = float(problem.objective_value(x, step, np))
        return obj, np.concatenate([a for _, a in eq]), np.concatenate([a for _, a in ineq])

    fd_cons = [
        {"type": "eq", "fun": lambda x: numpy_values(x)[1]},
        {"type": "ineq", "fun": lambda x: numpy_values(x)[2] - margin},
    ]

    def baseline() -> None:
        results["fd"] = minimize(
            lambda x: numpy_values(x)[0], x0, method="SLSQP", bounds=bounds, constraints=fd_cons, options=options
        )

    ours_times = _time(ours, args.repeats)
    fd_times = _time(baseline, args.repeats)
    r_ours, r_fd = results["ours"], results["fd"]
    v_ours = compiled.violations(r_ours.x, compiled.fine_basis)[0]
    v_fd = compiled.violations(r_fd.x, compiled.fine_basis)[0]
    med_ours, med_fd = statistics.median(ours_times), statistics.median(fd_times)
    print(
        f"Python {platform.python_version()}, jax {jax.__version__}, gait 3 at {SPEED} m/s, "
        f"{problem.layout.size} parameters, {compiled.n_eq} equality + {compiled.n_ineq} inequality constraints"
    )
    print(f"compile (once per problem structure): {compile_s:.2f} s; restoration of the start: {restore_s:.2f} s")
    print(f"{'method':<30} {'median solve':>12} {'iterations':>10} {'success':>8} {'objective':>11} {'violation':>10}")
    for name, r, med, v in (
        ("exact Jacobians (JAX jacfwd)", r_ours, med_ours, v_ours),
        ("finite differences (SciPy)", r_fd, med_fd, v_fd),
    ):
        print(f"{name:<30} {med:>10.3f} s {r.nit:>10d} {r.success!s:>8} {r.fun:>11.6g} {v:>10.1e}")
    ratio = med_fd / med_ours
    print(f"speed-up: {ratio:.1f}×   (goal ≥ 10×: {'met' if ratio >= 10 else 'NOT met'})")
    print(
        f"median solve, one start: {med_ours:.3f} s (goal ≤ 3 s: {'met' if med_ours <= 3 else 'NOT met'}); "
        f"with restoration {med_ours + restore_s:.2f} s, with compilation too {compile_s + restore_s + med_ours:.2f} s"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
