"""Single-support forward simulation: Exudyn with a Python torque hook against solve_ivp on the analytic model.

What is measured (method and results: ``benchmarks/exudyn_simulation.md``):

* **Exudyn**: :meth:`multibody.exudyn_model.ExudynBiped.simulate` in single support, Exudyn's implicit
  trapezoidal rule (generalized-α, ρ∞ = 1) at a fixed step h, the torque law called from Exudyn's
  ``PreStepUserFunction`` once per step and held over the step (``sampling="step"``, what a
  co-simulation master does). Recording of every step (state, multipliers) is included.
  Also reported: the same with ``sampling="continuous"`` (the law as Exudyn's ``forceUserFunction``,
  called at every Newton iteration).
* **Analytic**: ``scipy.integrate.solve_ivp`` (RK45) on ``Biped.forward_dynamics`` with the same law
  evaluated at every right-hand side, with ``first_step = max_step = h`` and loose tolerances so that
  it takes the same fixed step h (6 evaluations per step).

Both run in the same process, one after the other, on the same motion: 1 s of a PD posture controller
(gains shaped by the joint-space mass matrix at the reference, K_p = ω² M₀, K_d = 2ζω M₀, plus the
gravity torque at the reference) from a perturbed start. Reported: steps per second (best of
``--repeats`` runs), their ratio, and each run's largest deviation from a tight reference
(DOP853, rtol 1e-12, continuous law), the largest over all samples of the run.

Run::

    PYTHONPATH=. .venv/bin/python benchmarks/exudyn_simulation.py [--repeats 3] [--duration 1.0]
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from collections.abc import Callable

import exudyn as exu
import numpy as np
from scipy.integrate import solve_ivp

from multibody import Biped
from multibody.exudyn_model import ExudynBiped, SolverSettings

STEPS: tuple[float, ...] = (1e-3, 1e-4)  # s
#: Reference posture: both feet flat, hip above the stance ankle (annex B.1).
POSTURE = {"x_h": 0.0, "y_h": 0.72, "q5": 0.05, "d": 0.2}
#: PD bandwidth (rad/s) and damping ratio of the posture controller.
OMEGA, ZETA = 2 * np.pi * 3.0, 1.0
#: Start: the posture plus this perturbation of q_ss (rad), at rest.
PERTURBATION = np.array([0.0, 0.03, -0.02, 0.04, -0.03, 0.05])


def posture_law(biped: Biped) -> tuple[Callable[[float, np.ndarray, np.ndarray], np.ndarray], np.ndarray]:
    """The torque law Γ(t, q, q̇) and the reference q_ss."""
    q_ref = biped.flat_feet_configuration(**POSTURE)[0]
    zero = np.zeros(6)
    gravity = biped.single_support(q_ref, zero, zero).torque  # Γ holding the reference at rest (3.9)
    b = biped.actuation_matrix("single")  # θ = Bᵀ q_ss (3.28)
    b_inv = np.linalg.inv(b)
    m_theta = b_inv @ biped.mass_matrix(q_ref, "single") @ b_inv.T  # mass matrix in joint angles
    kp, kd = OMEGA**2 * m_theta, 2 * ZETA * OMEGA * m_theta
    theta_ref = b.T @ q_ref

    def law(t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        return gravity + kp @ (theta_ref - b.T @ q) - kd @ (b.T @ dq)

    return law, q_ref


def run_exudyn(
    h: float, duration: float, q0: np.ndarray, law, sampling: str, method: str
) -> tuple[float, int, np.ndarray, np.ndarray]:
    eb = ExudynBiped("single", settings=SolverSettings(step=h, method=method))
    start = time.perf_counter()
    rec = eb.simulate(q0, np.zeros(6), duration, torque=law, sampling=sampling)
    elapsed = time.perf_counter() - start
    if rec.status != "ok":
        raise RuntimeError(f"Exudyn run failed: {rec.status} {rec.reason}")
    return elapsed, rec.t.size - 1, rec.t, rec.q


def run_solve_ivp(
    biped: Biped, h: float, duration: float, q0: np.ndarray, law
) -> tuple[float, int, np.ndarray, np.ndarray]:
    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        q, dq = y[:6], y[6:]
        return np.concatenate([dq, biped.forward_dynamics(q, dq, law(t, q, dq), "single").ddq])

    start = time.perf_counter()
    sol = solve_ivp(
        rhs,
        (0.0, duration),
        np.concatenate([q0, np.zeros(6)]),
        method="RK45",
        first_step=h,
        max_step=h,
        rtol=1.0,
        atol=1.0,
    )
    elapsed = time.perf_counter() - start
    if not sol.success:
        raise RuntimeError(f"solve_ivp failed: {sol.message}")
    return elapsed, sol.t.size - 1, sol.t, sol.y[:6].T


def reference(biped: Biped, duration: float, q0: np.ndarray, law) -> Callable[[np.ndarray], np.ndarray]:
    """q_ss(t) of the tight reference solution (dense output), ``(m,) → (m, 6)``."""

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        q, dq = y[:6], y[6:]
        return np.concatenate([dq, biped.forward_dynamics(q, dq, law(t, q, dq), "single").ddq])

    y0 = np.concatenate([q0, np.zeros(6)])
    sol = solve_ivp(rhs, (0.0, duration), y0, method="DOP853", rtol=1e-12, atol=1e-12, dense_output=True)
    return lambda t: sol.sol(t)[:6].T


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=3, help="runs per configuration; the best is reported")
    parser.add_argument("--duration", type=float, default=1.0, help="simulated time per run (s)")
    args = parser.parse_args(argv)
    biped = Biped()
    law, q_ref = posture_law(biped)
    q0 = q_ref + PERTURBATION
    q_true = reference(biped, args.duration, q0, law)
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            cpu = next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), cpu)
    except OSError:
        pass
    print(f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {cpu}, {os.cpu_count()} logical cores")
    versions = f"Python {platform.python_version()}, numpy {np.__version__}, exudyn {exu.config.Version()}"
    print(f"{versions}; {args.duration} s simulated per run, best of {args.repeats} runs")
    print()
    configurations = {
        "trapezoidal, hook per step": ("exudyn", "step", "trapezoidal"),
        "RK44, hook per step": ("exudyn", "step", "rk44"),
        "solve_ivp RK45": ("ivp", "", ""),
        "trapezoidal, law per iteration": ("exudyn", "continuous", "trapezoidal"),
        "RK44, law per evaluation": ("exudyn", "continuous", "rk44"),
    }
    rates: dict[tuple[str, float], float] = {}
    errors: dict[tuple[str, float], float] = {}
    for h in STEPS:
        for name, (kind, sampling, method) in configurations.items():
            best = 0.0
            for _ in range(args.repeats):
                if kind == "ivp":
                    elapsed, steps, t, q = run_solve_ivp(biped, h, args.duration, q0, law)
                else:
                    elapsed, steps, t, q = run_exudyn(h, args.duration, q0, law, sampling, method)
                best = max(best, steps / elapsed)
            rates[name, h] = best
            errors[name, h] = float(np.max(np.abs(q - q_true(t))))
    header = " | ".join(configurations)
    print(f"| h | {header} |")
    print("|---:|" + "---:|" * len(configurations))
    for h in STEPS:
        cells = " | ".join(f"{rates[name, h]:,.0f}" for name in configurations)
        print(f"| {h * 1e3:g} ms | {cells} |")
    print()
    print("Steps per second, Exudyn with the hook per step / solve_ivp RK45 at the same h:")
    for h in STEPS:
        ivp = rates["solve_ivp RK45", h]
        print(
            f"  h = {h * 1e3:g} ms: trapezoidal {rates['trapezoidal, hook per step', h] / ivp:.1f}×, "
            f"RK44 {rates['RK44, hook per step', h] / ivp:.1f}×"
        )
    print()
    print("Largest deviation from the DOP853 reference (law evaluated continuously) over the run, q_ss [rad]:")
    print(f"| h | {header} |")
    print("|---:|" + "---:|" * len(configurations))
    for h in STEPS:
        cells = " | ".join(f"{errors[name, h]:.1e}" for name in configurations)
        print(f"| {h * 1e3:g} ms | {cells} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
