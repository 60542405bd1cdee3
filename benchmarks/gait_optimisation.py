"""Benchmark: one gait-2 optimisation at 0.5 m/s, exact JAX Jacobians vs SLSQP on finite differences.

Both runs solve the same problem (:class:`studies.gait.single_support_gait.SingleSupportGait`, case A,
objective C_Γ, 41-sample grid) from the same default initial guess with SciPy's SLSQP and the same
tolerances. They differ only in the derivatives:

* ours: objective, constraints and their Jacobian from one compiled JAX function
  (``jax.jacfwd``), evaluated once per iterate;
* baseline (the thesis' approach): the numpy model, with SciPy's finite differences for the
  objective and for each constraint group, as SLSQP does when no Jacobian is given.

Reported: the compile time (once per problem structure), the median solve time over repeats,
the cost of one evaluation of objective + all constraints, and the ratio.

Run: ``.venv/bin/python benchmarks/gait_optimisation.py [--repeats 5]``.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np
from scipy.optimize import minimize

from multibody import Biped
from studies.gait.cases import CaseOptions
from studies.gait.optimize import CompiledProblem, OptimizerSettings, default_guess
from studies.gait.single_support_gait import SingleSupportGait


def _time(fn, repeats: int) -> list[float]:
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="solves per method (median reported)")
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error("--repeats must be ≥ 1")

    settings = OptimizerSettings(starts=1, hops=0)
    problem = SingleSupportGait(2, 0.5, CaseOptions(), "torque", Biped())
    x0 = default_guess(problem)
    bounds = list(zip(problem.layout.lower, problem.layout.upper, strict=True))
    options = {"maxiter": settings.max_iterations, "ftol": settings.ftol}

    t0 = time.perf_counter()
    compiled = CompiledProblem(problem, settings)
    compiled.jacobian(x0)
    compile_s = time.perf_counter() - t0
    fun, cons = compiled.scipy_functions()

    results = {}

    def ours() -> None:
        compiled._cache_x = None
        results["ours"] = minimize(fun, x0, jac=True, method="SLSQP", bounds=bounds, constraints=cons, options=options)

    n_eq, margin, basis = compiled.n_eq, compiled.margins, compiled.basis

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
    eval_jax = statistics.median(_time(lambda: compiled.values(x0 + 1e-12), 200))
    eval_np = statistics.median(_time(lambda: numpy_values(x0), 50))
    jac_jax = statistics.median(_time(lambda: compiled._both(jnp.asarray(x0))[1].block_until_ready(), 50))
    del n_eq

    r_ours, r_fd = results["ours"], results["fd"]
    med_ours, med_fd = statistics.median(ours_times), statistics.median(fd_times)
    print(
        f"Python {platform.python_version()}, jax {jax.__version__}, {problem.layout.size} parameters, "
        f"{compiled.n_eq} equality + {compiled.n_ineq} inequality constraints, grid {settings.n_grid}"
    )
    print(f"compile (once per problem structure): {compile_s:.2f} s")
    print(f"{'method':<34} {'median solve':>12} {'iterations':>10} {'success':>8} {'objective':>12}")
    print(
        f"{'exact Jacobians (JAX jacfwd)':<34} {med_ours:>10.3f} s {r_ours.nit:>10d} {r_ours.success!s:>8} "
        f"{r_ours.fun:>12.6g}"
    )
    print(f"{'finite differences (SciPy)':<34} {med_fd:>10.3f} s {r_fd.nit:>10d} {r_fd.success!s:>8} {r_fd.fun:>12.6g}")
    print(f"speed-up: {med_fd / med_ours:.1f}×   (goal ≥ 10×: {'met' if med_fd / med_ours >= 10 else 'NOT met'})")
    print(
        f"median solve, one start: {med_ours:.3f} s   (goal ≤ 1 s: {'met' if med_ours <= 1 else 'NOT met'}); "
        f"with compilation {compile_s + med_ours:.2f} s"
    )
    print(
        f"one evaluation of objective + all constraints: {eval_jax * 1e3:.3f} ms compiled, {eval_np * 1e3:.3f} ms "
        f"numpy (goal ≤ 1 ms: {'met' if eval_jax <= 1e-3 else 'NOT met'}); with the Jacobian {jac_jax * 1e3:.3f} ms"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
