"""The worker side of the runner: what one worker process does with a unit's payload, and its environment.

:func:`run_unit` optimises, :func:`run_cosim_unit` walks; both return an :class:`Outcome` and never raise. Local
workers are spawned processes with one compute thread each (:data:`~studies.study.threads.SINGLE_THREAD_ENV`) and
JAX's persistent compilation cache; a Dask cluster's workers run the same functions.
"""

from __future__ import annotations

import ctypes
import os
import signal
import socket
import sys
import threading
import time
import traceback
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np

from .store import RESEED_START, UnitStatus
from .threads import SINGLE_THREAD_ENV


@dataclass
class Outcome:
    """What a worker returns for one unit, and what the run stores (pickled between processes: a plain dataclass).

    Attributes:
        status: the optimiser's or the walk's status, or :attr:`UnitStatus.ERROR` for a unit that raised.
        reason: the optimiser's message, why the walk stopped, or the exception and its traceback.
        result: the :class:`~studies.gait.result.GaitResult` or :class:`cosim.CoSimResult`; None when it raised.
        wall_time_s: the unit's time in the worker.
        worker: ``host:pid`` of the worker process ("" when it did not run).
        trajectory_csv: an optimum's trajectory file, rendered by the worker (in parallel, not by the run loop).
        start_point: a re-seed's check of its projected start point (``{"feasible", "objective_value", ...}``).
        summary_extra: more keys of a walk's ``summary.json`` (the ideal-actuator walk of a stopped one, the second walk
            of ``[cosim] also_every_joint``).
        git_commit: the commit of the walking code (stored with a walk, not in its key).
    """

    status: str
    reason: str
    result: Any = None
    wall_time_s: float = 0.0
    worker: str = ""
    trajectory_csv: str | None = None
    start_point: dict | None = None
    summary_extra: dict | None = None
    git_commit: str = "unknown"

    def __getitem__(self, name: str) -> Any:
        """``outcome["status"]``: the field ``name`` (read access as a mapping)."""
        return getattr(self, name)


def worker_environment(cache_dir: str | None = None) -> dict[str, str]:
    """The environment of a local worker process: one compute thread and, with ``cache_dir``, JAX's
    persistent compilation cache there."""
    env = dict(SINGLE_THREAD_ENV)
    if cache_dir is not None:
        env["JAX_COMPILATION_CACHE_DIR"] = cache_dir
        env["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"
        env["JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES"] = "0"
    return env


@contextmanager
def spawning_with(env: dict[str, str]) -> Iterator[None]:
    """Set ``env`` in this process while a worker is spawned (it inherits the environment at its start), and
    restore the previous values after.

    Not only in the worker's initializer: the spawned interpreter imports the initializer's module, and with it
    numpy, before the initializer runs, and OpenBLAS and XLA read their thread settings at import. Workers that
    start with the defaults oversubscribe the cores when they run side by side."""
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def init_worker(cache_dir: str | None = None, parent: int | None = None) -> None:
    """Local worker process start-up: the worker environment (:func:`worker_environment`; already
    inherited when spawned through :func:`spawning_with`, set again for other process starters), and, with
    ``parent`` (the run's PID), an exit when that process dies (:func:`exit_with_parent`)."""
    os.environ.update(worker_environment(cache_dir))
    if parent is not None:
        exit_with_parent(parent)


#: Linux's prctl(2) option that sends this process a signal when its parent dies.
PR_SET_PDEATHSIG = 1
#: How often the fallback watchdog looks at the parent PID (s).
PARENT_POLL_S = 0.5


def exit_with_parent(parent: int) -> None:
    """End this worker when the process ``parent`` dies, however it dies (``kill -9`` included): otherwise a killed
    run leaves its workers (each holding its JAX and model state, some 500 MB) and the resource tracker running.

    Linux's parent-death signal (prctl PR_SET_PDEATHSIG, SIGKILL) does it at once; a daemon thread that polls
    :func:`os.getppid` every :data:`PARENT_POLL_S` s does it where prctl is missing, and covers a parent that died
    before the signal was set."""
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):  # no libc prctl: the watchdog alone
            pass
    if os.getppid() != parent:
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent,), name="hydroid-parent-watch", daemon=True).start()


def _watch_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(PARENT_POLL_S)
    os._exit(1)  # the run is gone: nobody will read this worker's results


def error_outcome(exc: BaseException, wall_time_s: float = 0.0, worker: str = "", trace: bool = False) -> Outcome:
    """The outcome of a unit that raised ``exc``: status ``error``, the exception (and, with ``trace``, its
    traceback)."""
    reason = f"{type(exc).__name__}: {exc}"
    if trace:
        reason += f"\n{traceback.format_exc(limit=4)}"
    return Outcome(UnitStatus.ERROR, reason, None, wall_time_s, worker)


def _this_worker() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def run_unit(payload: dict) -> Outcome:
    """Run one unit in a worker; never raises: an exception becomes ``status = "error"`` with its reason.

    Start 0 (:data:`~studies.study.planning.SEARCH`) is the whole search of ``optimize_gait`` with the payload's
    settings; a warm start passes ``x0``; a case start or a re-seed passes ``x0_named`` (another case's optimum,
    projected onto this case by :func:`studies.gait.projection.project_parameters`), and a re-seed also records
    whether that projected point is itself feasible here, and its criterion (``start_point``: the nesting closure's
    check).
    """
    t0 = time.perf_counter()
    worker = _this_worker()
    try:
        result, start_point = _optimise(payload)
        return Outcome(
            status=result.status,
            reason=result.message,
            result=result,
            wall_time_s=time.perf_counter() - t0,
            worker=worker,
            trajectory_csv=result.trajectory_csv(),
            start_point=start_point,
        )
    except Exception as exc:  # a failed unit is recorded, the sweep goes on
        return error_outcome(exc, time.perf_counter() - t0, worker, trace=True)


def _optimise(payload: dict) -> tuple[Any, dict | None]:
    """The optimisation of :func:`run_unit`: its result, and a re-seed's start-point check (None otherwise)."""
    import studies.gait.optimize as gopt
    from studies.gait.cases import CaseOptions
    from studies.gait.projection import project_parameters

    gait, speed, objective = payload["gait"], payload["speed"], payload["objective"]
    case = CaseOptions(**payload["case_options"])
    settings = gopt.OptimizerSettings(**payload["settings"])
    if "x0_named" not in payload and payload["x0"] is None:
        return gopt.optimize_gait(gait, speed, case, objective, settings), None
    if "x0_named" in payload:
        named = payload["x0_named"]
        problem = gopt.make_problem(gait, speed, case, objective, gopt.Biped())
        point = project_parameters(
            named["parameters"], problem, named.get("knee_angle"), f"the optimum of case {named['case']!r}"
        )
    else:
        point = np.asarray(payload["x0"], dtype=float)
    result = gopt.optimize_gait(gait, speed, case, objective, settings, initial_points=[point])
    start_point = None
    if payload["start"] == RESEED_START:
        start_point = gopt.assess_point(gait, speed, case, objective, point, settings)
    return result, start_point


def run_cosim_unit(payload: dict) -> Outcome:
    """Walk ``payload["result"]`` (a GaitResult) in co-simulation; never raises (an exception is ``"error"``)."""
    t0 = time.perf_counter()
    worker = _this_worker()
    try:
        from cosim import ActuatorSpec, CoSimSettings, run_cosim
        from studies.cosim_command import reference_gait

        reference = reference_gait(payload["result"], storage=payload["storage"])
        settings = CoSimSettings(
            h=payload["h"],
            n_steps=payload["steps"],
            actuator=ActuatorSpec(
                payload["actuator"],
                joints=payload.get("joints"),
                parameters=payload.get("parameters"),
                joint_modes=payload.get("modes"),
            ),
            sizing=payload.get("sizing", "table"),
            rocking_landing=payload.get("rocking_landing", False),
        )
        walk = run_cosim(reference, settings)
        from cosim.diagnosis import IDEAL_WALK
        from studies._git import git_commit

        from .every_joint import EVERY_JOINT_WALK, every_joint_walk

        extra = {}
        if (ideal := _ideal_walk(walk)) is not None:
            extra[IDEAL_WALK] = ideal
        if payload.get("also_every_joint"):
            extra[EVERY_JOINT_WALK] = every_joint_walk(payload, reference)
        return Outcome(
            status=walk.status,
            reason=walk.reason,
            result=walk,
            wall_time_s=time.perf_counter() - t0,
            worker=worker,
            summary_extra=extra or None,
            git_commit=git_commit(),
        )
    except Exception as exc:  # a failed unit is recorded, the sweep goes on
        return error_outcome(exc, time.perf_counter() - t0, worker, trace=True)


def _ideal_walk(walk: Any) -> dict | None:
    """A stopped walk's diagnosis: the same walk with the ideal actuator at every joint (:mod:`cosim.diagnosis`);
    an exception there is reported in its place, the walk itself is kept."""
    from cosim.diagnosis import ideal_walk_summary

    try:
        return ideal_walk_summary(walk)
    except Exception as exc:
        return {"status": "error", "reason": f"{type(exc).__name__}: {exc}", "t_status_s": None, "steps_completed": 0}


def dispatch(payload: dict) -> Outcome:
    """The task a worker runs: a walk or an optimisation, by the payload's kind."""
    return run_cosim_unit(payload) if payload.get("kind") == "cosim" else run_unit(payload)
