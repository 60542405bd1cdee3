"""The study runner: work units (case, speed, start) in local processes or on a Dask cluster.

* Units are planned from a :class:`~studies.study.spec.StudySpec`. Each (case, speed) has one search unit (start
  :data:`SEARCH`): the global search of :func:`studies.gait.optimize.optimize_gait` with the study's ``starts``,
  ``seed`` and ``[optimizer]``. The other units are one local solve from a given point. A unit is *ready* when
  what it depends on is finished: a derived case (``knee_angle_from``) waits for every unit of its source case
  (its β is then fixed for all its units); with ``warm_start`` each speed after the first gets one more unit
  (start :data:`WARM_START`) that waits for every unit at the previous speed of the same case and starts from the
  best of their optima, a continuation along the speed grid; without an optimum there it is ``skipped``. With
  ``warm_start_down`` each speed but the last gets one more (start :data:`WARM_START_DOWN`) from the best optimum at
  the next speed, the downward warm starts included. A case with ``start_from`` gets one more unit at each speed
  (start :data:`CASE_START`) from the best optimum of that case at the same speed, projected onto this one
  (:func:`studies.gait.projection.project_parameters`).
* After the planned units, the nesting closure (``nesting_closure``, :meth:`_StudyRun.close_nesting`) re-seeds
  every case from every other case's best optimum that maps onto it (start :data:`RESEED_START`), in rounds, until
  a round changes no best optimum (:mod:`studies.study.nesting`).
* Ready units already in the store (same key and settings hash) are not recomputed; the others
  are submitted to local worker processes (``spawn``, one JAX thread per process, processes reused
  across units) or, with ``scheduler``, to a ``distributed.Client``. Locally each worker is an
  *affinity lane*: the units of one problem structure go to one lane, so a structure is traced in
  as few processes as possible; a lane out of units of its own steals ready ones
  (:class:`~studies.study.executors.AffinityLanes`).
* Every finished unit is written to the store atomically, failed ones with their reason
  (infeasible, not converged, or the exception); the sweep goes on.
* With ``[cosim]``, each (case, speed) gets one more unit once the closure is done: its best
  optimum walked in co-simulation (:func:`cosim.run_cosim`) with the study's actuator, stored with
  its energy tables (start :data:`COSIM_START` in the key). A (case, speed) without an optimum gets a
  ``not_walked`` record saying so.
* A progress line with an ETA goes to stderr.

Modules: :mod:`~studies.study.planning` (the units), :mod:`~studies.study.payloads` (their inputs and keys),
:mod:`~studies.study.workers` (what a worker does), :mod:`~studies.study.executors` (where units run); this one
holds the run itself and re-exports the others' public names.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cosim import WalkStatus
from studies.interrupts import raise_if_interrupted

from .executors import AffinityLanes, DaskExecutor, LocalExecutor, Progress
from .lock import store_lock
from .payloads import (
    COSIM_FORMAT,
    UNIT_FORMAT,
    cosim_payload,
    settings_for,
    settings_payload,
    structure_of,
    unit_payload,
)
from .planning import (
    CASE_START,
    SEARCH,
    WARM_START,
    WARM_START_DOWN,
    Unit,
    derived_knee_angle,
    interleaved,
    plan_units,
    planned_starts,
)
from .spec_types import StudySpec
from .store import COSIM_START, GAIT_STATUSES, RESEED_START, ResultStore, UnitKey, UnitRecord, UnitStatus, best_record
from .threads import SINGLE_THREAD_ENV
from .workers import (
    Outcome,
    dispatch,
    error_outcome,
    init_worker,
    run_cosim_unit,
    run_unit,
    worker_environment,
)
from .workers import spawning_with as _spawning_with

__all__ = [
    "ADDED_SETTINGS",
    "CASE_START",
    "COMPILATION_CACHE",
    "COSIM_FORMAT",
    "COSIM_START",
    "NOT_WALKED",
    "RESEED_START",
    "SEARCH",
    "SINGLE_THREAD_ENV",
    "SKIPPED",
    "UNIT_FORMAT",
    "WARM_START",
    "WARM_START_DOWN",
    "AffinityLanes",
    "DaskExecutor",
    "LocalExecutor",
    "Outcome",
    "Progress",
    "RunSummary",
    "Unit",
    "UnitStatus",
    "_LocalExecutor",
    "_spawning_with",
    "cosim_payload",
    "derived_knee_angle",
    "dispatch",
    "init_worker",
    "plan_units",
    "planned_starts",
    "run_cosim_unit",
    "run_study",
    "run_unit",
    "settings_for",
    "settings_payload",
    "structure_of",
    "unit_payload",
    "worker_environment",
]

#: OptimizerSettings fields added after stores of the current :data:`UNIT_FORMAT` were first written, with the value
#: that keeps the old behaviour: at that value a unit's key leaves them out (:func:`settings_payload`, which reads this
#: at each call), so that adding an option does not invalidate every stored unit.
ADDED_SETTINGS: dict[str, object] = {}
#: JAX's persistent compilation cache, shared by the local workers: the second worker of a run loads the XLA code
#: the first one compiled for a problem structure instead of compiling it again (read when a run's executor starts).
COMPILATION_CACHE = Path.home() / ".cache" / "hydroid" / "jax"
#: Status of a warm-start or case-start unit without an optimum to start from.
SKIPPED = UnitStatus.SKIPPED
#: Status of a co-simulation unit whose (case, speed) has no optimum to walk.
NOT_WALKED = UnitStatus.NOT_WALKED


class _LocalExecutor(LocalExecutor):
    """The run's local executor: :class:`~studies.study.executors.LocalExecutor` on :data:`COMPILATION_CACHE`."""

    def __init__(self, workers: int) -> None:
        super().__init__(workers, COMPILATION_CACHE)


@dataclass
class RunSummary:
    """What a run did: units planned, reused from the store, computed now, and failed.

    Attributes:
        closure: the nesting closure, ``{"closed", "rounds", "units"}``; None when the study turns it off.
    """

    planned: int
    reused: int
    computed: int
    failed: int
    wall_time_s: float
    out: Path
    records: list[UnitRecord]
    closure: dict | None = None


class _NotWalkedError(ValueError):
    """A co-simulation unit has no optimum to walk."""


class _SkippedError(ValueError):
    """A unit from a given point has no point to start from."""


def _succeeded(record: UnitRecord) -> bool:
    """An optimisation that found a gait, or a walk that completed."""
    if record.key.start == COSIM_START:
        return record.status == WalkStatus.COMPLETED
    return record.status in GAIT_STATUSES


def run_study(
    spec: StudySpec,
    out: str | Path,
    workers: int = 2,
    scheduler: Any = None,
    progress: bool = True,
    on_unit: Callable[[UnitRecord], None] | None = None,
) -> RunSummary:
    """Run every unit of ``spec`` not yet in the store under ``out``, then (``spec.nesting_closure``) close the
    nesting of its cases (:mod:`studies.study.nesting`), then walk each (case, speed)'s best optimum; returns what
    was done.

    Args:
        spec: the validated study.
        out: the output directory (the store lives in ``out/units``).
        workers: local worker processes (ignored with ``scheduler``).
        scheduler: a Dask scheduler address (``tcp://host:8786``) or a ``distributed.Client``.
        progress: print the progress line on stderr.
        on_unit: called with each unit's record as it is written.
    """
    if workers < 1:
        raise ValueError(f"--workers must be ≥ 1, got {workers}")
    with store_lock(out):  # one run per store (studies.study.lock); the CLI holds it already
        run = _StudyRun(spec, Path(out), workers, scheduler, progress, on_unit)
        try:
            planned = plan_units(spec)
            run.execute([u for u in planned if not u.is_cosim])
            closure = run.close_nesting() if spec.nesting_closure else None
            run.execute([u for u in planned if u.is_cosim])  # each walks its (case, speed)'s best after the closure
        except BaseException:  # Ctrl-C or a failure: the finished units are stored; the workers are stopped now
            run.close(abort=True)
            raise
        run.close()
    return RunSummary(
        planned=len(run.order),
        reused=run.reused,
        computed=run.computed,
        failed=run.failed,
        wall_time_s=time.perf_counter() - run.t0,
        out=run.out,
        records=[run.finished[i] for i in run.order],
        closure=closure,
    )


class _StudyRun:
    """The state of one ``run_study``: the store, the finished units, the executor (started at the first unit that
    is not in the store) and the counts."""

    def __init__(
        self,
        spec: StudySpec,
        out: Path,
        workers: int,
        scheduler: Any,
        progress: bool,
        on_unit: Callable[[UnitRecord], None] | None,
    ) -> None:
        self.spec, self.out, self.workers, self.scheduler, self.on_unit = spec, out, workers, scheduler, on_unit
        self.t0 = time.perf_counter()
        self.store = ResultStore(out)
        self.store.clean_temporaries()
        self.finished: dict[tuple, UnitRecord] = {}
        self.order: list[tuple] = []  # every unit's ident, in planning order
        self.planned_ids: set[tuple] = set()
        self.derived_beta: dict[str, float | None] = {}  # a knee_angle_from case's β, fixed at its first unit
        self.reused = self.computed = self.failed = 0
        self.bar = Progress(0, enabled=progress)
        self.executor: Any = None

    def close(self, abort: bool = False) -> None:
        if self.executor is not None:
            self.executor.close(abort)

    # ------------------------------------------------------------------ resolution
    def case_done(self, label: str) -> bool:
        return all(i in self.finished for i in self.planned_ids if i[0] == label and i[2] != COSIM_START)

    def ready(self, unit: Unit) -> bool:
        if unit.needs_case is not None and not self.case_done(unit.needs_case):
            return False
        return all(d in self.finished for d in unit.depends_on)

    def records_of(self, case: str, speed: float) -> list[UnitRecord]:
        """Every finished optimisation unit of (case, speed), re-seeds included, in planning order."""
        return [
            self.finished[i]
            for i in self.order
            if i in self.finished and i[0] == case and i[1] == speed and i[2] != COSIM_START
        ]

    def knee_angle(self, unit: Unit) -> float | None:
        if unit.needs_case is None:
            return None
        if unit.case not in self.derived_beta:  # fixed once: every unit of the case walks the same β
            source = [r for i, r in self.finished.items() if i[0] == unit.needs_case and i[2] != COSIM_START]
            self.derived_beta[unit.case] = derived_knee_angle(source)
        knee = self.derived_beta[unit.case]
        if knee is None:
            raise ValueError(f"case {unit.case} takes β from case {unit.needs_case}, which has no optimal result")
        return knee

    def resolve(self, unit: Unit) -> tuple[dict, UnitKey]:
        """The payload and key of a ready unit; a :class:`_SkippedError` or :class:`_NotWalkedError` when it has
        nothing to start from or to walk, a ValueError when its inputs cannot be resolved."""
        if unit.is_cosim:
            best = best_record(self.records_of(unit.case, unit.speed))
            if best is None:
                raise _NotWalkedError(f"no optimal start at {unit.speed:g} m/s: nothing to walk")
            payload, key = cosim_payload(self.spec, unit, best)
            return {**payload, "result": best}, key
        knee = self.knee_angle(unit)
        if unit.start in (WARM_START, WARM_START_DOWN):
            prev = best_record([self.finished[d] for d in unit.depends_on])
            if prev is None:
                raise _SkippedError(f"no optimum at {unit.depends_on[0][1]:g} m/s to warm-start from")
            return unit_payload(self.spec, unit, knee, [float(v) for v in prev.inputs["x"]])
        if unit.start in (CASE_START, RESEED_START):
            return unit_payload(self.spec, unit, knee, None, self._source_optimum(unit))
        return unit_payload(self.spec, unit, knee, None)

    def _source_optimum(self, unit: Unit) -> dict:
        """A case start's or a re-seed's start point: the source case's best optimum at the unit's speed
        (``x0_named``)."""
        source: UnitRecord | None
        source_case: str | None
        if unit.source is not None:
            source, source_case = unit.source, unit.source.key.case
        else:
            source = best_record([self.finished[d] for d in unit.depends_on])
            source_case = self.spec.cases[unit.case].start_from
        if source is None:
            raise _SkippedError(f"case {source_case} has no optimum at {unit.speed:g} m/s")
        optimum = source.result()
        if optimum is None:
            raise _SkippedError(f"the optimum of case {source.key.case} at {unit.speed:g} m/s is not in the store")
        return {
            "case": source.key.case,
            "digest": source.key.digest,
            "parameters": dict(optimum.parameters),
            "knee_angle": optimum.knee_lock_angle,
        }

    # ------------------------------------------------------------------ recording
    def record(self, unit: Unit, key: UnitKey, payload: dict, outcome: Outcome) -> UnitRecord:
        """Store ``outcome`` under ``key``; returns the stored record (its objective value inf when it has none)."""
        if unit.is_cosim:
            inputs = {k: v for k, v in payload.items() if k != "result"}
            inputs["git_commit"] = outcome.git_commit  # the walking code; not in the key
            return self.store.put_cosim(
                key,
                inputs,
                outcome.result,
                outcome.status,
                outcome.reason,
                outcome.wall_time_s,
                outcome.worker,
                outcome.summary_extra,
            )
        rec = self.store.put(
            key,
            self._optimisation_inputs(unit, payload, outcome),
            outcome.result,
            outcome.status,
            outcome.reason,
            outcome.wall_time_s,
            outcome.worker,
            outcome.trajectory_csv,
        )
        if rec.inputs.get("objective_value") is None:
            rec.inputs["objective_value"] = math.inf
        return rec

    @staticmethod
    def _optimisation_inputs(unit: Unit, payload: dict, outcome: Outcome) -> dict:
        """An optimisation unit's stored inputs: its payload, and what the run reads back from it (the optimum's
        point, β, objective value and search, a re-seed's source and start-point check)."""
        inputs = dict(payload)
        result = outcome.result
        if result is not None:
            inputs["x"] = list(result.parameters.values())
            inputs["knee_lock_angle"] = result.knee_lock_angle
            obj = result.criteria.get(payload["objective"], math.inf) if result.criteria else math.inf
            inputs["objective_value"] = obj if math.isfinite(obj) else None
            inputs["search"] = result.search
        if outcome.start_point is not None:
            inputs["start_point"] = outcome.start_point
        if unit.source is not None:
            inputs["reseeded_from"] = {"case": unit.source.key.case, "digest": unit.source.key.digest}
        return inputs

    def finish(self, unit: Unit, rec: UnitRecord, note: str, reused: bool = False) -> None:
        self.finished[unit.ident] = rec
        self.bar.step(f"{unit.label()} {note}", reused=reused)

    def _record_without_running(self, unit: Unit, status: str, reason: str, tag: str, payload: dict) -> None:
        key = UnitKey(self.spec.name, unit.case, unit.speed, unit.start, tag)
        self.finish(unit, self.record(unit, key, payload, Outcome(status, reason)), status)

    # ------------------------------------------------------------------ execution
    def execute(self, units: list[Unit]) -> None:
        """Run ``units`` (added to the run's order) as their dependencies finish; every outcome is stored."""
        self.order.extend(u.ident for u in units)
        self.planned_ids.update(u.ident for u in units if u.source is None)
        self.bar.total += len(units)
        waiting = list(units)
        pending: dict[Any, tuple[Unit, UnitKey, dict]] = {}
        while waiting or pending:
            ready = interleaved([u for u in waiting if self.ready(u)])
            for unit in ready:
                waiting.remove(unit)
                submitted = self._submit(unit)
                if submitted is not None:
                    future, job = submitted
                    pending[future] = job
            if pending:
                self._collect(pending)
            elif waiting and not ready:
                raise RuntimeError("study units wait on each other; this is a bug in the planner")

    def _submit(self, unit: Unit) -> tuple[Any, tuple[Unit, UnitKey, dict]] | None:
        """Submit a ready unit to the executor: its future and (unit, key, payload). None when it needs no worker:
        it has nothing to start from or walk, its inputs cannot be resolved, or it is in the store already."""
        objective = {"objective": self.spec.cases[unit.case].objective}
        try:
            payload, key = self.resolve(unit)
        except _SkippedError as exc:
            self._record_without_running(unit, SKIPPED, str(exc), "skipped", objective)
            return None
        except _NotWalkedError as exc:
            self._record_without_running(unit, NOT_WALKED, str(exc), "not-walked", {"kind": "cosim"})
            return None
        except ValueError as exc:
            self._record_without_running(unit, UnitStatus.ERROR, str(exc), "unresolved", objective)
            self.failed += 1
            return None
        stored = self.store.get(key)
        if stored is not None and stored.status == UnitStatus.DAMAGED:
            print(f"hydroid: warning: damaged unit, computed again: {stored.reason}", file=sys.stderr, flush=True)
        elif stored is not None and stored.status != UnitStatus.ERROR:
            if stored.inputs.get("objective_value") is None:
                stored.inputs["objective_value"] = math.inf
            self.reused += 1
            self.failed += not _succeeded(stored)
            self.finish(unit, stored, f"{stored.status} (stored)", reused=True)
            return None
        if self.executor is None:
            self.executor = DaskExecutor(self.scheduler) if self.scheduler is not None else _LocalExecutor(self.workers)
        if unit.is_cosim:  # the optimum itself travels to the worker (a cluster need not share files)
            payload = {**payload, "result": payload["result"].result()}
        return self.executor.submit(payload), (unit, key, payload)

    def _collect(self, pending: dict[Any, tuple[Unit, UnitKey, dict]]) -> None:
        """Wait for at least one pending unit; store every finished one's outcome (then a Ctrl-C the wait dropped stops
        the run, :mod:`studies.interrupts`)."""
        for future in self.executor.wait(set(pending)):
            unit, key, payload = pending.pop(future)
            try:
                outcome = future.result()
            except Exception as exc:  # a lost worker, a broken pool: recorded, the sweep goes on
                outcome = error_outcome(exc)
            rec = self.record(unit, key, payload, outcome)
            self.computed += 1
            self.failed += not _succeeded(rec)
            self.finish(unit, rec, rec.status)
            if self.on_unit is not None:
                self.on_unit(rec)
        raise_if_interrupted()  # after the finished units are stored

    # ------------------------------------------------------------------ the nesting closure
    def _seeded(self, target: str, speed: float, source: UnitRecord) -> bool:
        """Whether a re-seed of (target, speed) already started from ``source``. A case start (``start_from``) from
        the same optimum does not count: only a re-seed checks the projected point itself (``start_point``, the
        closure's "cheaper elsewhere"), and a case start that SLSQP took uphill leaves the row dearer than it."""
        for r in self.records_of(target, speed):
            named = r.inputs.get("x0_named") or {}
            if (
                r.key.start == RESEED_START
                and named.get("case") == source.key.case
                and named.get("digest") == source.key.digest
            ):
                return True
        return False

    def close_nesting(self) -> dict:
        """The nesting closure (:mod:`studies.study.nesting`): re-seed every case from every other case's best
        optimum that maps onto it, in rounds, until a round adds no unit (no best changed); at most
        :data:`~studies.study.nesting.MAX_CLOSURE_ROUNDS` rounds. Returns what it did."""
        from .nesting import MAX_CLOSURE_ROUNDS, reseed_sources

        sources = reseed_sources(self.spec)
        rounds = units = 0
        for _ in range(MAX_CLOSURE_ROUNDS):
            new = self._reseeds(sources)
            if not new:
                return {"closed": True, "rounds": rounds, "units": units}
            rounds += 1
            units += len(new)
            self.execute(new)
        return {"closed": False, "rounds": rounds, "units": units}

    def _reseeds(self, sources: dict[str, list[str]]) -> list[Unit]:
        """One round of the closure: a re-seed unit for every (case, speed) and source case whose best optimum
        there no unit of the case has started from yet."""
        new = []
        for target in self.spec.order():
            for speed in self.spec.speeds:
                for label in sources[target]:
                    best = best_record(self.records_of(label, speed))
                    if best is None:
                        continue
                    needs = self.spec.cases[target].knee_angle_from
                    unit = Unit(target, speed, RESEED_START, needs_case=needs, source=best)
                    if unit.ident not in self.finished and not self._seeded(target, speed, best):
                        new.append(unit)
        return new
