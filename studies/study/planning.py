"""Unit planning: the work units of a study (:class:`Unit`), their starts and what each waits for.

Each (case, speed) has one search unit (start :data:`SEARCH`); the other starts are one local solve from a given
point: the previous or the next speed's best optimum (:data:`WARM_START`, :data:`WARM_START_DOWN`), another case's
best optimum at the same speed (:data:`CASE_START`, ``start_from``), or, in the nesting closure, any other case's
(:data:`~studies.study.store.RESEED_START`). With ``[cosim]`` each (case, speed) also has a walk
(:data:`~studies.study.store.COSIM_START`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .spec import StudySpec
from .store import COSIM_START, UnitRecord, best_record

#: The ``start`` of a (case, speed)'s search unit: the default guess, the space-filling design and basin hopping
#: (:func:`studies.gait.optimize.optimize_gait` with the study's ``starts`` and ``[optimizer]``).
SEARCH = 0
#: The ``start`` of a warm-start unit's key (the previous speed's best optimum as its initial point).
WARM_START = -2
#: The ``start`` of a downward warm-start unit (``warm_start_down``: from the next speed's best optimum).
WARM_START_DOWN = -3
#: The ``start`` of a unit that starts from another case's best optimum at the same speed (``start_from``).
CASE_START = -4


@dataclass
class Unit:
    """One optimisation (a case at a speed from one start) or one walk.

    Attributes:
        case, speed, start: what it computes (``start``: :data:`SEARCH` or one of the negative unit kinds).
        depends_on: the ``(case, speed, start)`` of the units it waits for (its start point is the best of them).
        needs_case: the case whose every unit it waits for (``knee_angle_from``: that case's β fixes this one's).
        source: a re-seed unit's source case's optimum at this speed (start
            :data:`~studies.study.store.RESEED_START`), None for the other units.
    """

    case: str
    speed: float
    start: int
    depends_on: list[tuple[str, float, int]] = field(default_factory=list)
    needs_case: str | None = None
    source: UnitRecord | None = None

    @property
    def ident(self) -> tuple:
        """The unit's identity in a run: (case, speed, start), and a re-seed's source (one per source optimum)."""
        if self.source is not None:
            return (self.case, self.speed, self.start, self.source.key.case, self.source.key.digest)
        return (self.case, self.speed, self.start)

    @property
    def is_cosim(self) -> bool:
        return self.start == COSIM_START

    def label(self) -> str:
        """``A v=0.4 search``: the unit for the progress line."""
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
    for label in spec.order():
        for i in range(len(spec.speeds)):
            units += _units_at(spec, label, i)
    return units


def _units_at(spec: StudySpec, label: str, i: int) -> list[Unit]:
    """The units of case ``label`` at the i-th speed (:func:`plan_units`)."""
    case = spec.cases[label]
    speed = spec.speeds[i]
    knee_from = case.knee_angle_from
    units = [Unit(label, speed, SEARCH, needs_case=knee_from)]
    if case.start_from is not None:  # every start of the source case at this speed (it never waits for this one)
        sources = [(case.start_from, speed, k) for k in planned_starts(spec, case.start_from, i)]
        units.append(Unit(label, speed, CASE_START, sources, knee_from))
    if spec.warm_start and i > 0:
        below = spec.speeds[i - 1]
        previous = [(label, below, k) for k in planned_starts(spec, label, i - 1) if k != WARM_START_DOWN]
        units.append(Unit(label, speed, WARM_START, previous, knee_from))
    if spec.warm_start_down and i < len(spec.speeds) - 1:
        # From every start at the next speed: its cold ones, its upward warm start, and its own downward one (the
        # chain runs from the top speed down). The upward warm starts never wait for these, so the two chains
        # cannot wait on each other.
        nxt = [(label, spec.speeds[i + 1], k) for k in planned_starts(spec, label, i + 1)]
        units.append(Unit(label, speed, WARM_START_DOWN, nxt, knee_from))
    if spec.cosim is not None:
        units.append(Unit(label, speed, COSIM_START, [(label, speed, k) for k in planned_starts(spec, label, i)]))
    return units


def interleaved(units: list[Unit]) -> list[Unit]:
    """``units`` round-robin over their cases (first unit of each case, then the second, ...).

    Units of one case share a problem structure, compiled once per process (studies.gait.optimize)
    and, through the shared persistent compilation cache, once per machine: submitted this way the
    workers start on different structures instead of compiling the same one side by side (on Dask;
    the local lanes keep each structure to one worker anyway, :class:`~studies.study.executors.AffinityLanes`).
    """
    by_case: dict[str, list[Unit]] = {}
    for u in units:
        by_case.setdefault(u.case, []).append(u)
    out: list[Unit] = []
    for rank in range(max((len(v) for v in by_case.values()), default=0)):
        out.extend(v[rank] for v in by_case.values() if rank < len(v))
    return out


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
