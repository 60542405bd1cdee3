"""Parallel speed-up of the study runner: a 16-unit gait-2 sweep with 2 local workers against 1.

Run: ``cd /work/main && PYTHONPATH=. .venv/bin/python benchmarks/study_speedup.py [--repeats 1]``.

The sweep: cases A and C1 (criterion C_Γ, or ``--objective``) × 8 speeds 0.3–1.0 m/s × 1 start, the optimiser's
default settings (41-sample grid). Each repetition runs 1 worker, then 2 workers, each into a
fresh results store (nothing reused), and checks that both give the same table. It also measures
what a worker process reuses between units: the JAX trace-and-compile time of three successive
problems of the same structure in one process. The 1-minute load average after each run is
printed, and each run first waits (``--patience`` s at most) for a 1-minute load below
``--idle-load``: on a shared machine other jobs distort the speed-up. ``efficiency`` is the
sum of the unit times over (workers × wall time): how busy the runner keeps its workers;
``traces`` the number of (worker process, case) pairs: how many times a structure was traced.

``--kept-cluster``: the same sweep on a Dask ``LocalCluster`` of 1, then 2 worker processes (one thread each, the
local workers' environment) that is started once and warmed by one unmeasured sweep, then measured on fresh
stores (``run_study(..., scheduler=client)``): the steady state of a user who keeps a cluster up between runs
(``hydroid study run --scheduler``), where no run pays the workers' start-up, imports and first compilations.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import studies.study.runner as runner
from studies.study.report import study_table
from studies.study.runner import RunSummary, run_study
from studies.study.spec import load_study

STUDY = """\
[study]
name = "speedup"
gait = 2
objective = "{objective}"
reference = "A"
starts = 1
seed = 0

[speeds]
values = [0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0]

[cases.A]
case = "A"

[cases.C1]
case = "C1"
"""


def compile_times(n: int = 3) -> list[tuple[float, float]]:
    """(wall, CPU) time of the trace + compile of the first evaluation of ``n`` same-structure problems in this
    process: CPU above wall means the compilation runs on more than one thread."""
    from multibody import Biped
    from studies.gait.cases import CaseOptions
    from studies.gait.optimize import CompiledProblem, OptimizerSettings, default_guess
    from studies.gait.single_support_gait import SingleSupportGait

    biped, out = Biped(), []
    for k in range(n):
        problem = SingleSupportGait(2, 0.4 + 0.1 * k, CaseOptions("A"), "torque", biped)
        compiled = CompiledProblem(problem, OptimizerSettings())
        t0, c0 = time.perf_counter(), time.process_time()
        compiled.jacobian(default_guess(problem))
        out.append((time.perf_counter() - t0, time.process_time() - c0))
    return out


def wait_idle(threshold: float, patience_s: float) -> float:
    """Wait until the 1-minute load average is below ``threshold`` (at most ``patience_s``); returns it."""
    deadline = time.monotonic() + patience_s
    while os.getloadavg()[0] >= threshold and time.monotonic() < deadline:
        time.sleep(5.0)
    return os.getloadavg()[0]


def _run_row(repeat: int, workers: int, summary: RunSummary, load_before: float, traces: bool = False) -> dict:
    """One measured run as a table row: wall time, Σ unit times, efficiency (Σ unit times / (workers × wall)),
    the load before and after, and with ``traces`` the (worker process, case) pairs: how often a structure was
    traced (2 at best; on a kept cluster every worker has traced every structure in the warm-up)."""
    unit_sum = sum(rec.wall_time_s for rec in summary.records)
    row = {
        "repeat": repeat,
        "workers": workers,
        "wall_s": summary.wall_time_s,
        "sum_unit_s": unit_sum,
        "optimal": sum(rec.status == "optimal" for rec in summary.records),
    }
    if traces:
        row["traces"] = len({(rec.worker, rec.key.case) for rec in summary.records})
    return row | {
        "efficiency": unit_sum / (workers * summary.wall_time_s),
        "load_before": load_before,
        "load_after": os.getloadavg()[0],
    }


def kept_cluster(args: argparse.Namespace) -> None:
    """The sweep on a kept, warm Dask LocalCluster of 1 and 2 workers (module docstring)."""
    from distributed import Client, LocalCluster

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "speedup.toml"
        path.write_text(STUDY.format(objective=args.objective))
        spec = load_study(path)
        rows, tables = [], {}
        for workers in (1, 2):
            env = runner.worker_environment(str(Path(tmp) / "jax-cache"))
            with runner._spawning_with(env):  # the worker processes start with one thread, as the local ones
                cluster = LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None, host="127.0.0.1"
                )
            with cluster, Client(cluster) as client:
                run_study(spec, Path(tmp) / f"warm-w{workers}", scheduler=client, progress=False)  # unmeasured
                for r in range(args.repeats):
                    load_before = wait_idle(args.idle_load, args.patience)
                    summary = run_study(spec, Path(tmp) / f"r{r}-w{workers}", scheduler=client, progress=False)
                    assert summary.computed == 16, summary
                    tables[(r, workers)], _ = study_table(spec, summary.records)
                    rows.append(_run_row(r, workers, summary, load_before))
                    print(rows[-1], flush=True)
        for r in range(args.repeats):
            pd.testing.assert_frame_equal(tables[(r, 1)], tables[(r, 2)])
        df = pd.DataFrame(rows)
        wall = df.pivot(index="repeat", columns="workers", values="wall_s")
        speedup = wall[1] / wall[2]
        print(df.to_string(index=False))
        print(
            f"kept cluster, speed-up 2 workers vs 1: {', '.join(f'{s:.2f}×' for s in speedup)} "
            f"(mean {speedup.mean():.2f}×)"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--idle-load", type=float, default=0.8, help="wait for a 1-min load below this before a run")
    parser.add_argument("--patience", type=float, default=600.0, help="longest wait for an idle machine (s)")
    parser.add_argument(
        "--objective",
        default="torque",
        choices=("torque", "energy", "hydraulic", "storage"),
        help="the sweep's criterion: torque (C_Γ, chapter 5; default) or e.g. hydraulic (C_hex, chapter 7)",
    )
    parser.add_argument(
        "--warm-cache",
        action="store_true",
        help="measure with JAX's compilation cache already holding the sweep's structures (filled by one unmeasured "
        "1-worker run first): the steady state of a machine that has compiled them once; default: a cold cache per run",
    )
    parser.add_argument(
        "--kept-cluster",
        action="store_true",
        help="measure on a Dask LocalCluster started and warmed once per worker count (module docstring)",
    )
    args = parser.parse_args()
    if args.kept_cluster:
        kept_cluster(args)
        return
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "speedup.toml"
        path.write_text(STUDY.format(objective=args.objective))
        spec = load_study(path)
        rows = []
        warm_cache = Path(tmp) / "jax-cache-warm"
        if args.warm_cache:  # one unmeasured run fills the cache that every measured run then shares
            runner.COMPILATION_CACHE = warm_cache
            run_study(spec, Path(tmp) / "warm-up", workers=1, progress=False)
        for r in range(args.repeats):
            tables = {}
            for workers in (1, 2):
                out = Path(tmp) / f"r{r}-w{workers}"
                load_before = wait_idle(args.idle_load, args.patience)
                # A cold compilation cache for every run (no run profits from the one before), or the warm one.
                runner.COMPILATION_CACHE = warm_cache if args.warm_cache else Path(tmp) / f"jax-cache-r{r}-w{workers}"
                summary = run_study(spec, out, workers=workers, progress=False)
                assert summary.computed == 16, summary
                tables[workers], _ = study_table(spec, summary.records)
                rows.append(_run_row(r, workers, summary, load_before, traces=True))
                print(rows[-1], flush=True)
            pd.testing.assert_frame_equal(tables[1], tables[2])
        df = pd.DataFrame(rows)
        wall = df.pivot(index="repeat", columns="workers", values="wall_s")
        speedup = wall[1] / wall[2]
        print(df.to_string(index=False))
        print(f"speed-up 2 workers vs 1: {', '.join(f'{s:.2f}×' for s in speedup)} (mean {speedup.mean():.2f}×)")
    times = ", ".join(f"{w:.2f} s (CPU {c:.2f} s)" for w, c in compile_times())
    print("trace + compile per problem in one process:", times)
    print(f"python {platform.python_version()}, {platform.machine()}")


if __name__ == "__main__":
    main()
