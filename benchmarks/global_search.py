"""Benchmark: how often a search reaches the best known optimum, against its wall time; plain multi-start and the
global search side by side, on the same points and seeds, in one run.

For every point (gait, case, criterion, speed) and seed it runs

* the *plain multi-start* (``design="perturbed"``, no hops): the default guess and Gaussian variations of it, the
  optimiser's search before the global one, at several budgets (``--plain-starts``);
* the *global search* with its defaults (:class:`studies.gait.optimize.OptimizerSettings`: a space-filling design of
  32 starts, then basin hopping until 16 hops in a row bring nothing).

A run *reaches* the best known value when its result is at most 1.005 × the best feasible value any run of this
benchmark found at that point (the acceptance of the global search). The table gives, per point and method, the
fraction of seeds that reached it and their median wall time; the best known value is printed with the seed and
method that found it. Each process computes on one thread, one run at a time; the machine should be idle.

Run: ``.venv/bin/python benchmarks/global_search.py [--seeds 3] [--points g2-A-0.5,...] [--out FILE.md]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from dataclasses import dataclass

from studies.study.threads import use_single_thread_defaults

use_single_thread_defaults()  # before numpy and JAX

from studies.gait.cases import CaseOptions  # noqa: E402
from studies.gait.optimize import OptimizerSettings, optimize_gait  # noqa: E402

#: A result within this factor of the best known value has reached it (the issue's acceptance).
REACHED = 1.005


@dataclass(frozen=True)
class Point:
    name: str
    gait: int
    case: CaseOptions
    objective: str
    speed: float


POINTS: dict[str, Point] = {
    p.name: p
    for p in (
        Point("g2-A-0.5", 2, CaseOptions("A"), "torque", 0.5),
        Point("g2-A-0.8", 2, CaseOptions("A"), "torque", 0.8),
        Point("g2-A-1.1", 2, CaseOptions("A"), "torque", 1.1),
        Point("g2-B1knee-0.9", 2, CaseOptions("B1", joint="knee"), "torque", 0.9),
        Point("g2-D-0.6", 2, CaseOptions("D"), "torque", 0.6),
        Point("g2-C1-storage-0.6", 2, CaseOptions("C1"), "storage", 0.6),
        Point("g1-A-0.8", 1, CaseOptions("A"), "torque", 0.8),
        Point("g3-A-0.4", 3, CaseOptions("A"), "torque", 0.4),
        Point("g3-A-1.0", 3, CaseOptions("A"), "torque", 1.0),
        Point("g3-B1ankle-0.4", 3, CaseOptions("B1", joint="ankle"), "torque", 0.4),
        Point("g3-C1-1.0", 3, CaseOptions("C1"), "torque", 1.0),
    )
}


def _run(point: Point, settings: OptimizerSettings) -> tuple[float, float, str]:
    """(criterion value, or inf without a gait; wall time in s; status)."""
    t0 = time.perf_counter()
    result = optimize_gait(point.gait, point.speed, point.case, point.objective, settings)
    wall = time.perf_counter() - t0
    value = result.criteria.get(point.objective, float("inf")) if result.is_gait else float("inf")
    return value, wall, result.status


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3, help="seeds per point and method (0, 1, ...)")
    parser.add_argument("--points", default=",".join(POINTS), help=f"comma-separated, of: {', '.join(POINTS)}")
    parser.add_argument("--plain-starts", default="4,32", help="budgets of the plain multi-start (starts)")
    parser.add_argument("--out", help="also write the markdown table to this file")
    args = parser.parse_args()
    names = [n.strip() for n in args.points.split(",") if n.strip()]
    unknown = [n for n in names if n not in POINTS]
    if unknown or args.seeds < 1:
        parser.error(f"unknown points {unknown}" if unknown else "--seeds must be ≥ 1")
    budgets = [int(b) for b in args.plain_starts.split(",")]
    methods = {f"plain, {b} starts": {"design": "perturbed", "starts": b, "hops": 0} for b in budgets}
    methods["global search (defaults)"] = {}

    rows = []
    for name in names:
        point = POINTS[name]
        runs: dict[str, list[tuple[float, float, str, int]]] = {m: [] for m in methods}
        for method, options in methods.items():
            for seed in range(args.seeds):
                value, wall, status = _run(point, OptimizerSettings(seed=seed, **options))
                runs[method].append((value, wall, status, seed))
                print(f"{name:18s} {method:26s} seed {seed}: {value:12.6g} in {wall:6.1f} s ({status})", flush=True)
        best = min((r[0], m, r[3]) for m, rs in runs.items() for r in rs)
        for method, rs in runs.items():
            reached = sum(r[0] <= best[0] * REACHED for r in rs)
            rows.append(
                (
                    name,
                    f"{best[0]:.6g}" if method == next(iter(methods)) else "",
                    method,
                    f"{reached}/{len(rs)}",
                    statistics.median(r[1] for r in rs),
                    min(r[0] for r in rs),
                    max(r[0] for r in rs),
                )
            )
        print(f"{name}: best known {best[0]:.8g} ({best[1]}, seed {best[2]})", flush=True)

    lines = [
        f"Python {platform.python_version()}, {os.cpu_count()} cores, one thread per process; "
        f"seeds 0–{args.seeds - 1}.",
        "",
        "| point | best known | method | reached (≤ 1.005 × best) | median wall (s) | best of the seeds | worst |",
        "|---|---:|---|---:|---:|---:|---:|",
    ]
    for name, best, method, reached, wall, low, high in rows:
        lines.append(f"| {name} | {best} | {method} | {reached} | {wall:.1f} | {low:.6g} | {high:.6g} |")
    text = "\n".join(lines)
    print("\n" + text)
    if args.out:
        with open(args.out, "w", encoding="utf-8") as fh:
            fh.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
