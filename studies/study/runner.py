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
  as few processes as possible; a lane out of units of its own steals ready ones (:class:`AffinityLanes`).
* Every finished unit is written to the store atomically, failed ones with their reason
  (infeasible, not converged, or the exception); the sweep goes on.
* With ``[cosim]``, each (case, speed) gets one more unit once the closure is done: its best
  optimum walked in co-simulation (:func:`cosim.run_cosim`) with the study's actuator, stored with
  its energy tables (start :data:`COSIM_START` in the key). A (case, speed) without an optimum gets a
  ``not_walked`` record saying so.
* A progress line with an ETA goes to stderr.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import socket
import sys
import time
import traceback
from collections import deque
from collections.abc import Callable, Hashable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor
from concurrent.futures import wait as futures_wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any, Generic, TypeVar

import numpy as np

from .spec import StudySpec
from .store import (
    COSIM_START,
    GAIT_STATUSES,
    RESEED_START,
    ResultStore,
    UnitKey,
    UnitRecord,
    best_record,
    settings_hash,
)
from .threads import SINGLE_THREAD_ENV

#: The ``start`` of a (case, speed)'s search unit: the default guess, the space-filling design and basin hopping
#: (:func:`studies.gait.optimize.optimize_gait` with the study's ``starts`` and ``[optimizer]``).
SEARCH = 0
#: The ``start`` of a warm-start unit's key (the previous speed's best optimum as its initial point).
WARM_START = -2
#: The ``start`` of a downward warm-start unit (``warm_start_down``: from the next speed's best optimum).
WARM_START_DOWN = -3
#: The ``start`` of a unit that starts from another case's best optimum at the same speed (``start_from``).
CASE_START = -4
#: Status of a warm-start unit without an optimum at the previous speed to start from.
SKIPPED = "skipped"

#: Bump when the meaning of a unit's inputs changes: every stored unit is then recomputed.
#: 2: a (case, speed)'s cold starts are one search unit (start 0: the space-filling design and basin hopping).
UNIT_FORMAT = 2
#: Bump when the co-simulation's meaning changes (master, FMUs): every stored walk is then re-run.
#: 2: the robot balance books the spring energy gained at the leg exchanges (E_spring_switch).
#: 3: gait 1's zero-velocity landing is found as a tangential touchdown (CoSimSettings.tangential_touchdown).
#: 4: so is gait 3's zero-velocity heel strike.
#: 5: the controller limits the stance ankle's demand to keep the ZMP in the foot (CoSimSettings.zmp_guard).
#: 6: (4.23) is checked to within the impulse tolerance's speed after every impact (WalkSettings.impulse_tolerance).
#: 7: the ZMP guard's bound follows the reference's own ZMP where the optimum goes nearer an edge than its margin.
#: 8: the summary has the walk's energy per step (cosim.energy.step_table) and its last complete step's E/m.
#: 9: a leaving toe that comes back onto the ground is held there (CoSimSettings.rear_toe_contact).
#: 10: a flat touchdown that leaves the old stance toe moving down takes the rear-toe contact at once.
#: 11: a held rear toe whose reaction leaves the friction cone slides (CoSimSettings.rear_toe_sliding).
#: 12: the impacts at a walk's last instant are all left out of its balance when it has no post-impact row.
#: 13: the energy that levelling a tangential touchdown changes is booked (events E_level, robot E_levelling).
#: 14: the ZMP guard also acts on the torques the actuators deliver over the step (CoSimSettings.zmp_guard_delivered).
#: 15: a locked stance knee's actuator takes up its next role CoSimSettings.unlock_lead before the release.
#: 16: a sliding toe's stop is located; a rear-toe impact outside the cone slides (multibody.impacts).
#: 17: with a tangential touchdown, a point has left the ground only once higher than its height (no µm touchdowns).
#: 18: a point of a walk's events has left the ground only once 0.1 mm high (EVENT_ARM_HEIGHT, 1 µm before).
#: 19: a stop on (4.17)–(4.19) names the value that broke the condition and when in its step it broke.
#: 20: a ZMP stop says how far past which edge (mm) the ZMP was.
#: 21: a ZMP within 1 nm of an edge is on it (multibody.exudyn_simulation.ZMP_EDGE_TOLERANCE; rounding).
#: 22: a start with its leaving foot within 1 µm below the ground is levelled onto it (START_LEVEL_TOLERANCE).
#: 23: rear-heel contact (a leaving foot that tips back onto its heel is held; it slides, rocks onto its toe).
#: 24: a located rear contact above the ground (the event search's restarted step) is not taken up.
#: 25: the controller's computed torque (cosim.master.Controller, CoSimSettings.computed_torque).
#: 26: with mixed actuators the ideal joints take up the FMU joints' torque errors (decouple_ideal_joints).
#: 27: a located event's restarted step too short for the solver takes the bracket's end (EVENT_MIN_STEP).
#: 28: computed torque in double support too (gait 3; (3.15)–(3.20) with annex D's R2x at the measured state).
#: 29: the knee latch: a knee-locked landing knee short of β is locked when it gets there (CoSimSettings.knee_latch).
#: 30: a landing knee within 1 mrad of β is locked at the touchdown (LATCH_AT_TOUCHDOWN), as before the latch.
#: 31: the step-mean torque coupling (CoSimSettings.step_mean_torque: the FMUs' torque_mean, the rate predicted with
#:     the reference's acceleration); a latch reached in the step of a held rear point's release is located.
#: 32: the step-mean joints' rate prediction starts at a phase's second step (the first acts at once).
#: 33: a walk's summary.json has its torque_shortfall and, when it stopped with an FMU at some joint, the status of
#:     the same walk with the ideal actuator at every joint (cosim.diagnosis); the walk itself is unchanged.
#: 34: in single support the walk accepts the ZMP to the optimiser's tolerance on its scaled (4.18) row
#:     (multibody.exudyn_simulation.ZMP_ROW_TOLERANCE; about 2 µm past an edge under the robot's weight).
COSIM_FORMAT = 34


@dataclass
class Unit:
    """One optimisation: a case at a speed from one start."""

    case: str
    speed: float
    start: int
    depends_on: list[tuple[str, float, int]] = field(default_factory=list)
    needs_case: str | None = None
    #: A re-seed unit (start :data:`RESEED_START`): the source case and its optimum at this speed.
    source: UnitRecord | None = None

    @property
    def ident(self) -> tuple:
        if self.source is not None:  # one re-seed unit per source optimum
            return (self.case, self.speed, self.start, self.source.key.case, self.source.key.digest)
        return (self.case, self.speed, self.start)

    @property
    def is_cosim(self) -> bool:
        return self.start == COSIM_START

    def label(self) -> str:
        tags = {
            COSIM_START: "cosim",
            SEARCH: "search",
            WARM_START: "warm",
            WARM_START_DOWN: "warm-down",
            CASE_START: "from-case",
        }
        tag = tags.get(self.start, f"s{self.start}")
        if self.source is not None:
            tag = f"re-seeded from {self.source.key.case}"
        return f"{self.case} v={self.speed:g} {tag}"


@dataclass
class RunSummary:
    """What a run did: units planned, reused from the store, computed now, and failed."""

    planned: int
    reused: int
    computed: int
    failed: int
    wall_time_s: float
    out: Path
    records: list[UnitRecord]
    #: The nesting closure: {"closed", "rounds", "units"}; None when the study turns it off.
    closure: dict | None = None


#: Status of a co-simulation unit whose (case, speed) has no optimum to walk.
NOT_WALKED = "not_walked"


class _NotWalkedError(ValueError):
    """A co-simulation unit has no optimum to walk."""


class _SkippedError(ValueError):
    """A warm-start unit has no optimum at the neighbouring speed to start from."""


def _succeeded(record: UnitRecord) -> bool:
    """An optimisation that found a gait, or a walk that completed."""
    if record.key.start == COSIM_START:
        return record.status == "completed"
    return record.status in GAIT_STATUSES


def _interleaved(units: list[Unit]) -> list[Unit]:
    """``units`` round-robin over their cases (first unit of each case, then the second, ...).

    Units of one case share a problem structure, compiled once per process (studies.gait.optimize)
    and, through the shared persistent compilation cache, once per machine: submitted this way the
    workers start on different structures instead of compiling the same one side by side (on Dask;
    the local lanes keep each structure to one worker anyway, :class:`AffinityLanes`).
    """
    by_case: dict[str, list[Unit]] = {}
    for u in units:
        by_case.setdefault(u.case, []).append(u)
    out: list[Unit] = []
    for rank in range(max((len(v) for v in by_case.values()), default=0)):
        out.extend(v[rank] for v in by_case.values() if rank < len(v))
    return out


def planned_starts(spec: StudySpec, label: str, i: int) -> list[int]:
    """The starts :func:`plan_units` gives case ``label`` at the i-th speed: the search, the case start
    (``start_from``), the upward and the downward warm start."""
    starts = [SEARCH]
    if spec.cases[label].start_from is not None:
        starts.append(CASE_START)
    if spec.warm_start and i > 0:
        starts.append(WARM_START)
    if spec.warm_start_down and i < len(spec.speeds) - 1:
        starts.append(WARM_START_DOWN)
    return starts


def plan_units(spec: StudySpec) -> list[Unit]:
    """Every unit of the study, in resolution order of the cases, speeds ascending, starts ascending;
    with ``[cosim]`` a walk after the starts of each (case, speed)."""
    units: list[Unit] = []
    last = len(spec.speeds) - 1
    for label in spec.order():
        case = spec.cases[label]
        source = case.start_from
        for i, speed in enumerate(spec.speeds):
            unit = Unit(label, speed, SEARCH)
            if case.knee_angle_from is not None:
                unit.needs_case = case.knee_angle_from
            units.append(unit)
            if source is not None:  # every start of the source case at this speed (it never waits for this one)
                sources = [(source, speed, k) for k in planned_starts(spec, source, i)]
                units.append(Unit(label, speed, CASE_START, sources, case.knee_angle_from))
            if spec.warm_start and i > 0:
                previous = [
                    (label, spec.speeds[i - 1], k) for k in planned_starts(spec, label, i - 1) if k != WARM_START_DOWN
                ]
                unit = Unit(label, speed, WARM_START, previous, case.knee_angle_from)
                units.append(unit)
            if spec.warm_start_down and i < last:
                # From every start at the next speed: its cold ones, its upward warm start, and its own downward
                # one (the chain runs from the top speed down). The upward warm starts never wait for these,
                # so the two chains cannot wait on each other.
                nxt = [(label, spec.speeds[i + 1], k) for k in planned_starts(spec, label, i + 1)]
                units.append(Unit(label, speed, WARM_START_DOWN, nxt, case.knee_angle_from))
            if spec.cosim is not None:
                starts = planned_starts(spec, label, i)
                units.append(Unit(label, speed, COSIM_START, [(label, speed, k) for k in starts]))
    return units


#: OptimizerSettings fields added after stores of the current :data:`UNIT_FORMAT` were first written, with the value
#: that keeps the old behaviour: at that value a unit's key leaves them out (:func:`settings_payload`), so that adding
#: an option does not invalidate every stored unit ("a changed setting invalidates only what it changes").
ADDED_SETTINGS: dict[str, object] = {}


def settings_payload(settings: Any) -> dict:
    """A unit's optimiser settings as stored in its key: ``asdict``, without the fields of :data:`ADDED_SETTINGS` at
    their old-behaviour value (the worker rebuilds them from the defaults)."""
    out = asdict(settings)
    for name, value in ADDED_SETTINGS.items():
        if out.get(name) == value:
            del out[name]
    return out


def settings_for(spec: StudySpec, single_point: bool = False, reseed: bool = False) -> Any:
    """The :class:`OptimizerSettings` of one unit: the study's optimiser table, its starts and seed; a unit from one
    given point (a warm start, a case start, a re-seed) is one local solve, without hops. A re-seed refines its grid
    once at least (``grid_refinements``): it starts from another case's optimum, often feasible here, and a solve
    that converges on the optimisation grid but dips between its points must not lose it (measured: chapter 5's
    C1 at 0.6 m/s from C2's optimum, which is feasible at 53.7, converged at 50.8 with the swing heel 0.05 mm in
    the ground between grid points)."""
    from studies.gait.optimize import OptimizerSettings

    settings = OptimizerSettings(**{"starts": spec.starts, "seed": spec.seed, **spec.optimizer})
    if single_point:
        settings = dataclasses.replace(settings, starts=1, hops=0)
    if reseed:
        settings = dataclasses.replace(settings, grid_refinements=max(1, settings.grid_refinements))
    return settings


def derived_knee_angle(records: list[UnitRecord]) -> float | None:
    """The mean β over speeds of a case's best optima; None when it has none."""
    by_speed: dict[float, list[UnitRecord]] = {}
    for r in records:
        by_speed.setdefault(r.key.speed, []).append(r)
    betas = []
    for speed in sorted(by_speed):
        best = best_record(by_speed[speed])
        if best is not None and best.inputs.get("knee_lock_angle") is not None:
            betas.append(float(best.inputs["knee_lock_angle"]))
    return float(np.mean(betas)) if betas else None


def unit_payload(
    spec: StudySpec, unit: Unit, knee_angle: float | None, x0: list[float] | None, x0_named: dict | None = None
) -> tuple[dict, UnitKey]:
    """The worker's input for ``unit`` (JSON-able) and its store key; ``x0_named``: a case start's source optimum
    (``{"case", "parameters"}``, :func:`case_start_point`), in the payload only when given."""
    case = spec.cases[unit.case]
    options = case.options(knee_angle=knee_angle)
    settings = settings_for(spec, single_point=unit.start != SEARCH, reseed=unit.start == RESEED_START)
    payload = {
        "format": UNIT_FORMAT,
        "gait": case.gait,
        "speed": unit.speed,
        "case_options": asdict(options),
        "objective": case.objective,
        "settings": settings_payload(settings),
        "start": unit.start,
        "x0": x0,
    }
    if x0_named is not None:
        payload["x0_named"] = x0_named
    key = UnitKey(spec.name, unit.case, unit.speed, unit.start, settings_hash(payload))
    return payload, key


def cosim_payload(spec: StudySpec, unit: Unit, best: UnitRecord) -> tuple[dict, UnitKey]:
    """The co-simulation worker's input (the walked optimum itself travels along as ``optimum``) and its key.

    The hash covers the optimum (its unit's digest and start), the walk's settings and the actuators' build
    (:func:`cosim.actuators.build_digest`: the FMUs' content and presets), so a new optimum, another actuator,
    step count or h, or an FMU rebuilt from changed sources re-runs exactly that walk.
    """
    from cosim.actuators import build_digest

    assert spec.cosim is not None
    case = spec.cases[unit.case]
    payload = {
        "format": COSIM_FORMAT,
        "kind": "cosim",
        "optimum": {"start": best.key.start, "digest": best.key.digest},
        "actuator": spec.cosim.actuator,
        "steps": spec.cosim.steps,
        "h": spec.cosim.h,
        "storage": case.stores_energy,
    }
    if spec.cosim.joints:  # only when set: the keys of walks without per-joint actuators stay as they were
        payload["joints"] = dict(spec.cosim.joints)
    if spec.cosim.parameters:  # likewise: FMU parameters over the presets, per joint kind
        payload["parameters"] = {kind: dict(values) for kind, values in spec.cosim.parameters}
    payload["build"] = build_digest([spec.cosim.actuator, *dict(spec.cosim.joints or ()).values()])
    key = UnitKey(spec.name, unit.case, unit.speed, COSIM_START, settings_hash(payload))
    return payload, key


# ------------------------------------------------------------------------------------------ worker side
#: JAX's persistent compilation cache, shared by the local workers: the second worker of a run loads
#: the XLA code the first one compiled for a problem structure instead of compiling it again.
COMPILATION_CACHE = Path.home() / ".cache" / "hydroid" / "jax"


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
def _spawning_with(env: dict[str, str]) -> Iterator[None]:
    """Set ``env`` in this process while a worker is spawned (it inherits the environment at its start), and
    restore the previous values after.

    Why not only in the worker's initializer: the spawned interpreter imports the initializer's module, and
    with it numpy, before the initializer runs; OpenBLAS then starts its threads with the default count, and
    XLA likewise reads its flags at import. Measured on this 2-core machine (2026-12-14): two such workers
    ran each unit of the 16-unit C_hex sweep 3–4× slower than one alone, half of their CPU time in the
    kernel (futex), and the 2-worker sweep took longer than the 1-worker one (0.6–0.8×); with the
    environment set at spawn they run as fast side by side as alone."""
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


def init_worker(cache_dir: str | None = None) -> None:
    """Local worker process start-up: the worker environment (:func:`worker_environment`; already
    inherited when spawned through :func:`_spawning_with`, set again for other process starters)."""
    os.environ.update(worker_environment(cache_dir))


def _error_outcome(exc: Exception, t0: float, worker: str) -> dict:
    """A worker's outcome for a unit that raised: status ``error``, the exception and its traceback."""
    return {
        "status": "error",
        "reason": f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=4)}",
        "result": None,
        "wall_time_s": time.perf_counter() - t0,
        "worker": worker,
    }


def run_unit(payload: dict) -> dict:
    """Run one unit in a worker; never raises: an exception becomes ``status = "error"`` with its reason.

    Start 0 (:data:`SEARCH`) is the whole search of ``optimize_gait`` with the payload's settings; a warm start
    passes ``x0``; a case start or a re-seed passes ``x0_named`` (another case's optimum, projected onto this
    case by :func:`studies.gait.projection.project_parameters`), and a re-seed also records whether that projected
    point is itself feasible here, and its criterion (``start_point``: the nesting closure's check).
    """
    t0 = time.perf_counter()
    worker = f"{socket.gethostname()}:{os.getpid()}"
    try:
        import studies.gait.optimize as gopt
        from studies.gait.cases import CaseOptions
        from studies.gait.projection import project_parameters

        case = CaseOptions(**payload["case_options"])
        settings = gopt.OptimizerSettings(**payload["settings"])
        x0 = payload["x0"]
        start_point = None
        if "x0_named" not in payload and x0 is None:
            result = gopt.optimize_gait(payload["gait"], payload["speed"], case, payload["objective"], settings)
        else:
            problem = gopt.make_problem(payload["gait"], payload["speed"], case, payload["objective"], gopt.Biped())
            if "x0_named" in payload:
                named = payload["x0_named"]
                point = project_parameters(
                    named["parameters"], problem, named.get("knee_angle"), f"the optimum of case {named['case']!r}"
                )
            else:
                point = np.asarray(x0, dtype=float)
            result = gopt.optimize_gait(
                payload["gait"], payload["speed"], case, payload["objective"], settings, initial_points=[point]
            )
            if payload["start"] == RESEED_START:
                start_point = gopt.assess_point(
                    payload["gait"], payload["speed"], case, payload["objective"], point, settings
                )
        return {
            "status": result.status,
            "reason": result.message,
            "result": result,
            # rendered here, in parallel, not by the process that writes the store (benchmarks/study_speedup.md)
            "trajectory_csv": result.trajectory_csv(),
            "start_point": start_point,
            "wall_time_s": time.perf_counter() - t0,
            "worker": worker,
        }
    except Exception as exc:  # a failed unit is recorded, the sweep goes on
        return _error_outcome(exc, t0, worker)


def run_cosim_unit(payload: dict) -> dict:
    """Walk ``payload["optimum"]`` (a GaitResult) in co-simulation; never raises (an exception is ``"error"``)."""
    t0 = time.perf_counter()
    worker = f"{socket.gethostname()}:{os.getpid()}"
    try:
        from cosim import ActuatorSpec, CoSimSettings, run_cosim
        from studies.cosim_command import reference_gait

        reference = reference_gait(payload["result"], storage=payload["storage"])
        settings = CoSimSettings(
            h=payload["h"],
            n_steps=payload["steps"],
            actuator=ActuatorSpec(
                payload["actuator"], joints=payload.get("joints"), parameters=payload.get("parameters")
            ),
        )
        walk = run_cosim(reference, settings)
        from cosim.diagnosis import IDEAL_WALK, ideal_walk_summary
        from studies._git import git_commit

        try:  # a stopped walk: is the stop the actuators'? (cosim.diagnosis)
            ideal = ideal_walk_summary(walk)
        except Exception as exc:  # the walk itself is kept; its diagnosis says what went wrong
            ideal = {
                "status": "error",
                "reason": f"{type(exc).__name__}: {exc}",
                "t_status_s": None,
                "steps_completed": 0,
            }
        return {
            "status": walk.status,
            "reason": walk.reason,
            "result": walk,
            "summary_extra": None if ideal is None else {IDEAL_WALK: ideal},
            "git_commit": git_commit(),
            "wall_time_s": time.perf_counter() - t0,
            "worker": worker,
        }
    except Exception as exc:  # a failed unit is recorded, the sweep goes on
        return _error_outcome(exc, t0, worker)


def _dispatch(payload: dict) -> dict:
    return run_cosim_unit(payload) if payload.get("kind") == "cosim" else run_unit(payload)


# ------------------------------------------------------------------------------------------ executors
#: What varies between the units of one problem structure: not part of :func:`structure_of`.
_PER_UNIT = frozenset({"speed", "start", "x0", "x0_named", "optimum", "result"})

T = TypeVar("T")


def structure_of(payload: dict) -> str:
    """A cheap proxy of the problem structure of a unit's payload (the optimiser's ``_structure_key``).

    An optimisation's structure is everything in its payload but the speed (traced), start and initial
    point: its gait, case options, objective and settings. All of a study's units share its settings,
    so within a study this is 1:1 with ``_structure_key``. A walk's is its actuator and walk settings.
    """
    return json.dumps({k: v for k, v in payload.items() if k not in _PER_UNIT}, sort_keys=True, default=repr)


class AffinityLanes(Generic[T]):
    """Which worker ("lane") runs which ready unit: pure bookkeeping, no processes.

    Each structure gets a home lane when its first unit is added: the lane with the least work
    (queued plus running), lowest index on ties. A lane takes the oldest unit of its own queue; one
    whose queue is empty steals from the lane with the most queued, the newest unit of a structure
    it has already run if there is one (no new trace), else the newest unit. So a structure is traced
    in one process unless another would idle, and no lane idles while units are queued.
    """

    def __init__(self, lanes: int) -> None:
        self.queues: list[deque[tuple[Hashable, T]]] = [deque() for _ in range(lanes)]
        self.home: dict[Hashable, int] = {}
        self.busy: set[int] = set()
        self.ran: list[set[Hashable]] = [set() for _ in range(lanes)]

    def add(self, structure: Hashable, item: T) -> int:
        """Queue ``item`` on the home lane of ``structure`` (chosen now if it has none); returns that lane."""
        if structure not in self.home:
            load = [len(q) + (i in self.busy) for i, q in enumerate(self.queues)]
            self.home[structure] = load.index(min(load))
        self.queues[self.home[structure]].append((structure, item))
        return self.home[structure]

    def take(self, lane: int) -> T | None:
        """The next item for the idle ``lane`` (now busy), stolen if its own queue is empty; None if none is queued."""
        queue = self.queues[lane]
        if queue:
            structure, item = queue.popleft()
        else:
            victim = max(self.queues, key=len)
            if not victim:
                return None
            known = [k for k, (s, _) in enumerate(victim) if s in self.ran[lane]]
            index = known[-1] if known else -1
            structure, item = victim[index]
            del victim[index]
        self.busy.add(lane)
        self.ran[lane].add(structure)
        return item

    def free(self, lane: int) -> None:
        """``lane`` finished its item."""
        self.busy.discard(lane)

    def idle(self) -> list[int]:
        """The lanes not running anything."""
        return [i for i in range(len(self.queues)) if i not in self.busy]


class _LocalExecutor:
    """Local spawned worker processes, one single-process pool per :class:`AffinityLanes` lane.

    :meth:`submit` only queues (it returns a future of our own); :meth:`wait` hands queued units to
    idle lanes, once the run loop has submitted every ready unit, so that all of them are assigned.
    A lane whose process died gets a new one (its unit is recorded as an error, the sweep goes on).
    """

    def __init__(self, workers: int) -> None:
        COMPILATION_CACHE.mkdir(parents=True, exist_ok=True)
        self.pools = [self._pool() for _ in range(workers)]
        self.lanes: AffinityLanes[tuple[dict, Future]] = AffinityLanes(workers)
        self.running: dict[Future, tuple[int, Future]] = {}  # a lane's future → (lane, the run loop's future)

    @staticmethod
    def _pool() -> ProcessPoolExecutor:
        return ProcessPoolExecutor(
            max_workers=1,
            mp_context=get_context("spawn"),
            initializer=init_worker,
            initargs=(str(COMPILATION_CACHE),),
        )

    def submit(self, payload: dict) -> Future:
        future: Future = Future()
        self.lanes.add(structure_of(payload), (payload, future))
        return future

    def _start(self, lane: int, payload: Any, task: Callable[[Any], Any] = _dispatch) -> Future:
        # A pool spawns its process at its first submit: the worker environment must be in place then.
        with _spawning_with(worker_environment(str(COMPILATION_CACHE))):
            try:
                return self.pools[lane].submit(task, payload)
            except BrokenProcessPool:  # its process died while idle
                self.pools[lane] = self._pool()
                return self.pools[lane].submit(task, payload)

    def _fill(self) -> None:
        for lane in self.lanes.idle():
            item = self.lanes.take(lane)
            if item is None:
                return
            payload, future = item
            self.running[self._start(lane, payload)] = (lane, future)

    def wait(self, pending: set) -> set:
        self._fill()
        while not (done := {f for f in pending if f.done()}):
            assert self.running, "units pending but none queued or running"
            for fut in futures_wait(set(self.running), return_when=FIRST_COMPLETED).done:
                lane, future = self.running.pop(fut)
                self.lanes.free(lane)
                if (exc := fut.exception()) is None:
                    future.set_result(fut.result())
                else:
                    future.set_exception(exc)
                    if isinstance(exc, BrokenProcessPool):
                        self.pools[lane].shutdown(wait=False)
                        self.pools[lane] = self._pool()
            self._fill()
        return done

    def close(self) -> None:
        # Every worker is told to stop first, then waited for: their interpreters (JAX loaded) exit side by side,
        # not one after the other.
        for pool in self.pools:
            pool.shutdown(wait=False, cancel_futures=True)
        for pool in self.pools:
            pool.shutdown(wait=True)


class _DaskExecutor:
    def __init__(self, scheduler: Any) -> None:
        from distributed import Client

        self.own = not hasattr(scheduler, "submit")
        if self.own:
            try:
                self.client = Client(scheduler, timeout="20s")
            except (OSError, TimeoutError) as exc:
                raise ValueError(f"--scheduler {scheduler}: cannot reach the Dask scheduler: {exc}") from None
        else:
            self.client = scheduler

    def submit(self, payload: dict) -> Any:
        return self.client.submit(_dispatch, payload, pure=False)

    def wait(self, pending: set) -> set:
        from distributed import wait

        done, _ = wait(list(pending), return_when="FIRST_COMPLETED")
        return set(done)

    def close(self) -> None:
        if self.own:
            self.client.close()


class Progress:
    """One progress line on stderr: done/total, percent, elapsed, and an ETA from the time per unit computed so far.

    With N workers the rate already includes the parallelism (wall time per finished unit).
    """

    def __init__(self, total: int, stream: Any = None, enabled: bool = True) -> None:
        self.total = total
        self.done = 0
        self.reused = 0
        self.t0 = time.perf_counter()
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())

    @staticmethod
    def _clock(seconds: float) -> str:
        if not math.isfinite(seconds):
            return "--:--"
        s = round(seconds)
        return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"

    def line(self, last: str = "") -> str:
        elapsed = time.perf_counter() - self.t0
        computed = self.done - self.reused  # units taken from the store cost nothing: not in the rate
        eta = elapsed / computed * (self.total - self.done) if computed else math.inf
        if self.done == self.total:
            eta = 0.0
        pct = 100.0 * self.done / self.total if self.total else 100.0
        width = 24
        bar = "#" * int(width * pct / 100) + "." * (width - int(width * pct / 100))
        text = f"[{bar}] {self.done}/{self.total} units {pct:3.0f}%  elapsed {self._clock(elapsed)}"
        text += f"  ETA {self._clock(eta)}"
        return text + (f"  last: {last}" if last else "")

    def step(self, last: str = "", reused: bool = False) -> None:
        """One more unit finished (``reused``: taken from the store); prints the line."""
        self.done += 1
        self.reused += reused
        if not self.enabled:
            return
        end = "\r" if self.tty and self.done < self.total else "\n"
        print(self.line(last), end=end, file=self.stream, flush=True)


# ------------------------------------------------------------------------------------------ the run
def run_study(
    spec: StudySpec,
    out: str | Path,
    workers: int = 2,
    scheduler: Any = None,
    progress: bool = True,
    on_unit: Callable[[UnitRecord], None] | None = None,
) -> RunSummary:
    """Run every unit of ``spec`` not yet in the store under ``out``, then (``spec.nesting_closure``) close the
    nesting of its cases (:mod:`studies.study.nesting`); returns what was done.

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
    run = _StudyRun(spec, Path(out), workers, scheduler, progress, on_unit)
    try:
        planned = plan_units(spec)
        run.execute([u for u in planned if not u.is_cosim])
        closure = run.close_nesting() if spec.nesting_closure else None
        run.execute([u for u in planned if u.is_cosim])  # each walks its (case, speed)'s best after the closure
    finally:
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

    def close(self) -> None:
        if self.executor is not None:
            self.executor.close()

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
        spec = self.spec
        if unit.is_cosim:
            best = best_record(self.records_of(unit.case, unit.speed))
            if best is None:
                raise _NotWalkedError(f"no optimal start at {unit.speed:g} m/s: nothing to walk")
            payload, key = cosim_payload(spec, unit, best)
            return {**payload, "result": best}, key
        knee = self.knee_angle(unit)
        if unit.start in (WARM_START, WARM_START_DOWN):
            prev = best_record([self.finished[d] for d in unit.depends_on])
            if prev is None:
                raise _SkippedError(f"no optimum at {unit.depends_on[0][1]:g} m/s to warm-start from")
            return unit_payload(spec, unit, knee, [float(v) for v in prev.inputs["x"]])
        if unit.start in (CASE_START, RESEED_START):
            source = (
                unit.source if unit.source is not None else best_record([self.finished[d] for d in unit.depends_on])
            )
            source_case = spec.cases[unit.case].start_from if unit.source is None else unit.source.key.case
            if source is None:
                raise _SkippedError(f"case {source_case} has no optimum at {unit.speed:g} m/s")
            optimum = source.result()
            if optimum is None:
                raise _SkippedError(f"the optimum of case {source.key.case} at {unit.speed:g} m/s is not in the store")
            named = {
                "case": source.key.case,
                "digest": source.key.digest,
                "parameters": dict(optimum.parameters),
                "knee_angle": optimum.knee_lock_angle,
            }
            return unit_payload(spec, unit, knee, None, named)
        return unit_payload(spec, unit, knee, None)

    # ------------------------------------------------------------------ recording
    def record(self, unit: Unit, key: UnitKey, payload: dict, outcome: dict) -> UnitRecord:
        result = outcome["result"]
        if unit.is_cosim:
            inputs = {k: v for k, v in payload.items() if k != "result"}
            inputs["git_commit"] = outcome.get("git_commit", "unknown")  # the walking code; not in the key
            return self.store.put_cosim(
                key,
                inputs,
                result,
                outcome["status"],
                outcome["reason"],
                outcome["wall_time_s"],
                outcome["worker"],
                outcome.get("summary_extra"),
            )
        inputs = dict(payload)
        if result is not None:
            inputs["x"] = list(result.parameters.values())
            inputs["knee_lock_angle"] = result.knee_lock_angle
            obj = result.criteria.get(payload["objective"], math.inf) if result.criteria else math.inf
            inputs["objective_value"] = obj if math.isfinite(obj) else None
            inputs["search"] = result.search
        if outcome.get("start_point") is not None:
            inputs["start_point"] = outcome["start_point"]
        if unit.source is not None:
            inputs["reseeded_from"] = {"case": unit.source.key.case, "digest": unit.source.key.digest}
        rec = self.store.put(
            key,
            inputs,
            result,
            outcome["status"],
            outcome["reason"],
            outcome["wall_time_s"],
            outcome["worker"],
            outcome.get("trajectory_csv"),
        )
        if rec.inputs.get("objective_value") is None:
            rec.inputs["objective_value"] = math.inf
        return rec

    def finish(self, unit: Unit, rec: UnitRecord, note: str, reused: bool = False) -> None:
        self.finished[unit.ident] = rec
        self.bar.step(f"{unit.label()} {note}", reused=reused)

    def _record_without_running(self, unit: Unit, status: str, reason: str, tag: str, payload: dict) -> None:
        key = UnitKey(self.spec.name, unit.case, unit.speed, unit.start, tag)
        outcome = {"status": status, "reason": reason, "result": None, "wall_time_s": 0.0, "worker": ""}
        self.finish(unit, self.record(unit, key, payload, outcome), status)

    # ------------------------------------------------------------------ execution
    def execute(self, units: list[Unit]) -> None:
        """Run ``units`` (added to the run's order) as their dependencies finish; every outcome is stored."""
        self.order.extend(u.ident for u in units)
        self.planned_ids.update(u.ident for u in units if u.source is None)
        self.bar.total += len(units)
        waiting = list(units)
        pending: dict[Any, tuple[Unit, UnitKey, dict]] = {}
        objective = {label: c.objective for label, c in self.spec.cases.items()}
        while waiting or pending:
            progressed = False
            for unit in _interleaved([u for u in waiting if self.ready(u)]):
                waiting.remove(unit)
                progressed = True
                try:
                    payload, key = self.resolve(unit)
                except _SkippedError as exc:
                    self._record_without_running(
                        unit, SKIPPED, str(exc), "skipped", {"objective": objective[unit.case]}
                    )
                    continue
                except _NotWalkedError as exc:
                    self._record_without_running(unit, NOT_WALKED, str(exc), "not-walked", {"kind": "cosim"})
                    continue
                except ValueError as exc:
                    self._record_without_running(
                        unit, "error", str(exc), "unresolved", {"objective": objective[unit.case]}
                    )
                    self.failed += 1
                    continue
                stored = self.store.get(key)
                if stored is not None and stored.status != "error":
                    if stored.inputs.get("objective_value") is None:
                        stored.inputs["objective_value"] = math.inf
                    self.reused += 1
                    self.failed += not _succeeded(stored)
                    self.finish(unit, stored, f"{stored.status} (stored)", reused=True)
                    continue
                if self.executor is None:
                    self.executor = (
                        _DaskExecutor(self.scheduler) if self.scheduler is not None else _LocalExecutor(self.workers)
                    )
                if unit.is_cosim:  # the optimum itself travels to the worker (a cluster need not share files)
                    payload = {**payload, "result": payload["result"].result()}
                pending[self.executor.submit(payload)] = (unit, key, payload)
            if pending:
                for fut in self.executor.wait(set(pending)):
                    unit, key, payload = pending.pop(fut)
                    try:
                        outcome = fut.result()
                    except Exception as exc:  # a lost worker, a broken pool: recorded, the sweep goes on
                        outcome = {
                            "status": "error",
                            "reason": f"{type(exc).__name__}: {exc}",
                            "result": None,
                            "wall_time_s": 0.0,
                            "worker": "",
                        }
                    rec = self.record(unit, key, payload, outcome)
                    self.computed += 1
                    self.failed += not _succeeded(rec)
                    self.finish(unit, rec, rec.status)
                    if self.on_unit is not None:
                        self.on_unit(rec)
            elif waiting and not progressed:
                raise RuntimeError("study units wait on each other; this is a bug in the planner")

    def _seeded(self, target: str, speed: float, source: UnitRecord) -> bool:
        """Whether a unit of (target, speed) already started from ``source`` (a case start, ``start_from``)."""
        for r in self.records_of(target, speed):
            named = r.inputs.get("x0_named") or {}
            if named.get("case") == source.key.case and named.get("digest") == source.key.digest:
                return True
        return False

    def close_nesting(self) -> dict:
        """The nesting closure (:mod:`studies.study.nesting`): re-seed every case from every other case's best
        optimum that maps onto it, in rounds, until a round adds no unit (no best changed); at most
        :data:`~studies.study.nesting.MAX_CLOSURE_ROUNDS` rounds. Returns what it did."""
        from .nesting import MAX_CLOSURE_ROUNDS, reseed_sources

        spec = self.spec
        sources = reseed_sources(spec)
        rounds = units = 0
        for _ in range(MAX_CLOSURE_ROUNDS):
            new = []
            for target in spec.order():
                for speed in spec.speeds:
                    for label in sources[target]:
                        best = best_record(self.records_of(label, speed))
                        if best is None:
                            continue
                        unit = Unit(
                            target, speed, RESEED_START, needs_case=spec.cases[target].knee_angle_from, source=best
                        )
                        if unit.ident not in self.finished and not self._seeded(target, speed, best):
                            new.append(unit)
            if not new:
                return {"closed": True, "rounds": rounds, "units": units}
            rounds += 1
            units += len(new)
            self.execute(new)
        return {"closed": False, "rounds": rounds, "units": units}
