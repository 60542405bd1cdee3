"""Cost of the controller's computed torque (``CoSimSettings.computed_torque``) in a gait-3 walk, side by side:
``python benchmarks/cosim_computed_torque.py [--repeat N] [--speed V]``.

The gait: the gait-3 optimum of case A (criterion C_Γ) at ``--speed`` (default 0.4 m/s, where double support is
about a quarter of the step), walked 4 steps at h = 1 ms with the ideal actuator at every joint, with and without
the computed torque, alternately, ``--repeat`` times. Reported per run: the status, the wall time of ``run_cosim``,
the samples in double and in single support, and the extra wall time per double-support sample against the run
without (in single support the computed torque shares the ZMP guard's inverse dynamics, so its cost is there
anyway; in double support it is one more inverse dynamics (3.15)–(3.20) with annex D's R2x per step).
Results: ``benchmarks/cosim_realtime.md``, "Computed torque in double support".
"""

from __future__ import annotations

import argparse
import platform
import time


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--speed", type=float, default=0.4)
    parser.add_argument("--starts", type=int, default=2, help="optimiser starts")
    args = parser.parse_args()

    from cosim import CoSimSettings, ReferenceGait, run_cosim
    from studies.gait.cases import CaseOptions
    from studies.gait.optimize import OptimizerSettings, optimize_gait

    result = optimize_gait(3, args.speed, CaseOptions("A"), "torque", OptimizerSettings(starts=args.starts, hops=0))
    assert result.ok, result.message
    ref = ReferenceGait.from_trajectory(result.trajectory, result.step_length, label="gait 3 A")
    print(f"machine: {platform.processor() or platform.machine()}, Python {platform.python_version()}")
    print(f"gait 3, case A, v = {args.speed} m/s, T = {ref.step_time:.4f} s, T_ds = {ref.double_time:.4f} s, 4 steps")
    print(f"{'computed torque':<16} {'status':<10} {'wall s':>7} {'double':>7} {'single':>7}")
    walls: dict[bool, list[float]] = {True: [], False: []}
    double = 0
    for _ in range(args.repeat):
        for computed in (True, False):
            t0 = time.perf_counter()
            walk = run_cosim(ref, CoSimSettings(n_steps=4, computed_torque=computed))
            wall = time.perf_counter() - t0
            walls[computed].append(wall)
            support = walk.timeseries["support"]
            double = int((support == "double").sum())
            print(f"{computed!s:<16} {walk.status:<10} {wall:7.3f} {double:7d} {int((support == 'single').sum()):7d}")
    extra = min(walls[True]) - min(walls[False])
    print(
        f"best of {args.repeat}: {min(walls[True]):.3f} s with, {min(walls[False]):.3f} s without; "
        f"{1e6 * extra / max(double, 1):.0f} µs more per double-support sample"
    )


if __name__ == "__main__":
    main()
