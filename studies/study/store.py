"""The results store: one directory per finished work unit, written atomically.

Layout under the study's output directory::

    units/<study>/<case>/v<speed>/s<start>-<hash>/unit.json       # key, status, reason, timing
                                                 result.json      # GaitResult (when it ran)
                                                 trajectory.csv
    units/<study>/<case>/v<speed>/cosim-<hash>/unit.json          # the walk of the best optimum
                                              summary.json, energy_joints.csv, timeseries.parquet, ...

A unit is keyed by (study, case, speed, start, settings hash). The hash covers everything the
optimisation depends on (gait, case options with derived values resolved, objective, optimiser
settings, the start's seed and its initial point when warm-started), so a changed setting
invalidates exactly the units it changes. A unit is written into a temporary directory and then
renamed into place (``os.replace``): a killed run leaves finished units whole and nothing else
(stray ``.tmp-*`` directories are ignored and removed on the next run, which holds the store's lock:
:mod:`studies.study.lock`). A unit's status is a :class:`UnitStatus`.

A unit whose files cannot be read (a ``unit.json``, ``result.json``, ``trajectory.csv`` or ``summary.json`` that is
missing, cut short or edited: :func:`studies.gait.result_file.load_result` checks an optimum's two) is read as a
record of status :attr:`UnitStatus.DAMAGED` whose reason names the file and the problem. It counts as not done: a
run computes it again (the damaged folder is moved aside to ``.damaged-*``, never deleted) and a report shows it as
damaged; it never stops the study. No finished unit is ever deleted.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import uuid
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any

from multibody.errors import StoreError
from studies.gait.result import GAIT_STATUSES, STATUSES, GaitResult

UNIT_FILE = "unit.json"
#: Folders of the store that are not units: in-flight writes, and units moved aside (:meth:`ResultStore._replace`).
ASIDE_PREFIXES = (".tmp-", ".damaged-", ".replaced-")
#: The ``start`` of a co-simulation unit (studies.study.runner).
COSIM_START = -1
#: The ``start`` of a unit that re-seeds a case from another case's optimum (the nesting closure, :mod:`nesting`).
RESEED_START = -5


class UnitStatus(StrEnum):
    """The statuses the runner gives a unit itself. A ``str``, so ``unit.json`` keeps the plain names and a status
    read back from it compares equal to its member.

    A unit's status is otherwise its outcome's: an optimisation's is the optimiser's
    (:class:`studies.gait.result.GaitStatus`), a walk's the co-simulation's (:class:`cosim.WalkStatus`).
    """

    #: The unit raised (in the worker, or while its inputs were resolved); retried on the next run.
    ERROR = "error"
    #: A unit from a given point without that point (no optimum at the neighbouring speed or in the source case).
    SKIPPED = "skipped"
    #: A walk whose (case, speed) has no optimum to walk.
    NOT_WALKED = "not_walked"
    #: A unit whose stored files cannot be read (module docstring); computed again by the next run.
    DAMAGED = "damaged"


#: The optimiser's statuses, the ones a finished optimisation unit has (studies.gait.result.STATUSES).
FINISHED = STATUSES
#: Two optima within this relative objective difference are the same one: the unit planned first stays the best
#: (SLSQP's stopping precision; the same optimum reached from two starts agrees to 1e-8 relative).
SAME_OPTIMUM_RTOL = 1e-6


def settings_hash(payload: dict[str, Any]) -> str:
    """A short stable hash of a JSON-able description of a unit's inputs."""
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def speed_tag(speed: float) -> str:
    """A file-name tag of a speed that round-trips ``repr`` precision (``v0.5``)."""
    return "v" + repr(float(speed))


@dataclass(frozen=True)
class UnitKey:
    """(study, case, speed, start, settings hash)."""

    study: str
    case: str
    speed: float
    start: int
    digest: str

    def relative(self) -> Path:
        leaf = f"cosim-{self.digest}" if self.start == COSIM_START else f"s{self.start}-{self.digest}"
        return Path("units") / self.study / self.case / speed_tag(self.speed) / leaf


@dataclass
class UnitRecord:
    """What the store holds for one unit; ``result`` is loaded lazily."""

    key: UnitKey
    status: str
    reason: str
    wall_time_s: float
    worker: str
    path: Path
    inputs: dict

    def result(self) -> GaitResult | None:
        """The stored :class:`GaitResult`, or None for a unit that raised or is damaged; a :class:`StoreError` when it
        cannot be read."""
        if self.status == UnitStatus.DAMAGED or not (self.path / "result.json").is_file():
            return None
        try:
            return GaitResult.load(self.path)
        except (OSError, ValueError) as exc:
            raise StoreError(f"{self.path}: the stored result cannot be read: {exc}") from exc

    def cosim_summary(self) -> dict | None:
        """A co-simulation unit's ``summary.json``, or None when it did not run; a :class:`StoreError` when it
        cannot be read."""
        path = self.path / "summary.json"
        if self.status == UnitStatus.DAMAGED or not path.is_file():
            return None
        return read_json(path)


class ResultStore:
    """Atomic, resumable store of finished units under ``root``."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)

    def path(self, key: UnitKey) -> Path:
        return self.root / key.relative()

    def has(self, key: UnitKey, retry_errors: bool = True) -> bool:
        """True when ``key`` is finished (with ``retry_errors``, a unit that raised counts as not done; a damaged one
        never counts)."""
        record = self.get(key)
        if record is None or record.status == UnitStatus.DAMAGED:
            return False
        return not (retry_errors and record.status == UnitStatus.ERROR)

    def get(self, key: UnitKey) -> UnitRecord | None:
        """The stored unit of ``key`` (a :attr:`UnitStatus.DAMAGED` record when its files cannot be read), or None."""
        return self.read_unit(self.path(key), key)

    def put(
        self,
        key: UnitKey,
        inputs: dict,
        result: GaitResult | None,
        status: str,
        reason: str,
        wall_time_s: float,
        worker: str = "",
        trajectory_csv: str | None = None,
    ) -> UnitRecord:
        """Write one unit atomically: a temporary directory, then ``os.replace`` into place. ``trajectory_csv``: the
        result's trajectory file already rendered (:meth:`GaitResult.trajectory_csv`, by the worker)."""
        return self._write(
            key,
            inputs,
            (lambda tmp: result.save(tmp, trajectory_csv)) if result is not None else None,
            status,
            reason,
            wall_time_s,
            worker,
        )

    def put_cosim(
        self,
        key: UnitKey,
        inputs: dict,
        walk: Any,
        status: str,
        reason: str,
        wall_time_s: float,
        worker: str = "",
        summary_extra: dict | None = None,
    ) -> UnitRecord:
        """Write one co-simulation unit atomically: :func:`cosim.output.save`'s files of ``walk`` (a
        :class:`cosim.CoSimResult`, None when it did not run; ``summary_extra``: more keys of its ``summary.json``)
        and ``unit.json``."""

        def write(tmp: Path) -> None:
            from cosim.output import save

            save(walk, tmp, extra=summary_extra)

        return self._write(key, inputs, write if walk is not None else None, status, reason, wall_time_s, worker)

    def _write(
        self,
        key: UnitKey,
        inputs: dict,
        write: Any,
        status: str,
        reason: str,
        wall_time_s: float,
        worker: str,
    ) -> UnitRecord:
        final = self.path(key)
        final.parent.mkdir(parents=True, exist_ok=True)
        tmp = final.parent / f".tmp-{final.name}-{uuid.uuid4().hex[:8]}"
        tmp.mkdir()
        try:
            if write is not None:
                write(tmp)
            meta = {
                "key": {
                    "study": key.study,
                    "case": key.case,
                    "speed": key.speed,
                    "start": key.start,
                    "digest": key.digest,
                },
                "status": status,
                "reason": reason,
                "wall_time_s": wall_time_s,
                "worker": worker,
                "inputs": inputs,
            }
            (tmp / UNIT_FILE).write_text(json.dumps(meta, indent=2, allow_nan=False))
            if final.exists():
                self._replace(final, tmp)
            else:
                os.replace(tmp, final)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)
        record = self.read_unit(final, key)
        assert record is not None
        return record

    def _replace(self, final: Path, tmp: Path) -> None:
        """Put the new unit ``tmp`` in the place of the stored ``final``. A record the runner made itself (a unit that
        raised, one skipped or not walked) is removed; any other is moved aside, never deleted: a damaged one to
        ``.damaged-*``, a finished one (which a run does not compute again) to ``.replaced-*``."""
        old = self.read_unit(final)
        status = old.status if old is not None else UnitStatus.DAMAGED
        if status in (UnitStatus.ERROR, UnitStatus.SKIPPED, UnitStatus.NOT_WALKED):
            kind, keep = ".tmp-old", False
        else:
            kind, keep = (".damaged" if status == UnitStatus.DAMAGED else ".replaced"), True
        aside = final.parent / f"{kind}-{final.name}-{uuid.uuid4().hex[:8]}"
        os.replace(final, aside)
        os.replace(tmp, final)
        if not keep:
            shutil.rmtree(aside, ignore_errors=True)

    def records(self, study: str | None = None) -> list[UnitRecord]:
        """Every finished unit (of ``study`` when given), in a stable order."""
        base = self.root / "units"
        if study is not None:
            base = base / study
        if not base.is_dir():
            return []
        out = []
        for meta in sorted(base.rglob(UNIT_FILE)):
            if any(part.startswith(ASIDE_PREFIXES) for part in meta.parts):
                continue
            record = self.read_unit(meta.parent)
            if record is not None:
                out.append(record)
        return out

    def clean_temporaries(self) -> int:
        """Remove ``.tmp-*`` directories a killed run left behind; returns how many."""
        base = self.root / "units"
        if not base.is_dir():
            return 0
        stray = [p for p in base.rglob(".tmp-*") if p.is_dir()]
        for p in stray:
            shutil.rmtree(p, ignore_errors=True)
        return len(stray)

    @staticmethod
    def read_unit(path: Path, key: UnitKey | None = None) -> UnitRecord | None:
        """The unit stored in the directory ``path``: None when there is nothing there; a record of status
        :attr:`UnitStatus.DAMAGED` naming the file and the problem when its files cannot be read (``key``: the key it
        is read for, else the one its path names)."""
        if not path.exists():
            return None
        try:
            record = _read_record(path)
            _check_files(record)
            return record
        except StoreError as exc:
            return damaged_record(path, str(exc), key)


def _read_record(path: Path) -> UnitRecord:
    """The record of ``path/unit.json``; a :class:`StoreError` naming it when it is missing or not a unit record."""
    meta_path = path / UNIT_FILE
    if not meta_path.is_file():
        raise StoreError(f"{meta_path}: missing")
    meta = read_json(meta_path)
    try:
        k = meta["key"]
        key = UnitKey(str(k["study"]), str(k["case"]), float(k["speed"]), int(k["start"]), str(k["digest"]))
        if not (isinstance(meta["status"], str) and isinstance(meta["reason"], str)):
            raise TypeError("status and reason must be strings")
        inputs = meta.get("inputs", {})
        if not isinstance(inputs, dict):
            raise TypeError("inputs must be an object")
        return UnitRecord(
            key=key,
            status=meta["status"],
            reason=meta["reason"],
            wall_time_s=float(meta["wall_time_s"]),
            worker=str(meta.get("worker", "")),
            path=path,
            inputs=inputs,
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise StoreError(f"{meta_path}: not a unit record ({type(exc).__name__}: {exc})") from None


def _check_files(record: UnitRecord) -> None:
    """A :class:`StoreError` naming the first file of ``record`` that cannot be read: an optimum's ``result.json`` and
    ``trajectory.csv`` (:func:`studies.gait.result_file.load_result`), a walk's ``summary.json``."""
    if record.key.start == COSIM_START:
        summary = record.path / "summary.json"
        if summary.is_file() and not isinstance(read_json(summary), dict):
            raise StoreError(f"{summary}: not a walk summary (a JSON object)")
        return
    if record.status in GAIT_STATUSES and not (record.path / "result.json").is_file():
        raise StoreError(f"{record.path / 'result.json'}: missing (the unit found a gait)")
    record.result()


def damaged_record(path: Path, reason: str, key: UnitKey | None = None) -> UnitRecord:
    """The :attr:`UnitStatus.DAMAGED` record of the unit directory ``path`` (its key from ``key`` or from the path
    itself: ``units/<study>/<case>/v<speed>/<leaf>``)."""
    if key is None:
        key = _key_of_path(path)
    return UnitRecord(key, UnitStatus.DAMAGED, reason, 0.0, "", path, {})


def _key_of_path(path: Path) -> UnitKey:
    """The key a unit directory's path names; a StoreError when it is not a unit's path."""
    parts = path.parts
    try:
        study, case, tag, leaf = parts[-4:]
        speed = float(tag.removeprefix("v"))
        if leaf.startswith("cosim-"):
            start, digest = COSIM_START, leaf.removeprefix("cosim-")
        else:
            start_text, _, digest = leaf.removeprefix("s").rpartition("-")
            start = int(start_text)
    except ValueError:
        raise StoreError(f"{path}: not a unit's directory (units/<study>/<case>/v<speed>/s<start>-<hash>)") from None
    return UnitKey(study, case, speed, start, digest)


def read_json(path: Path) -> Any:
    """The JSON file ``path`` of a results store; a :class:`StoreError` when it cannot be read or parsed."""
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise StoreError(f"{path}: cannot be read: {exc}") from exc


def record_objective(record: UnitRecord) -> float:
    """A unit's objective value (inf when it has none)."""
    value = record.inputs.get("objective_value")
    return math.inf if value is None else float(value)


def best_record(records: list[UnitRecord]) -> UnitRecord | None:
    """The unit with the least objective among those that found a gait, or None.

    Ties within :data:`SAME_OPTIMUM_RTOL` go to the unit planned first: the cold search, then the warm and case
    starts (start −2, −3, −4), then the re-seeds (−5) in their order; so a re-seed that finds the same optimum
    again does not replace the one found before it, and the nesting closure stops."""
    ok = [r for r in records if r.status in GAIT_STATUSES and math.isfinite(record_objective(r))]
    if not ok:
        return None
    least = min(record_objective(r) for r in ok)
    tied = [r for r in ok if record_objective(r) <= least + SAME_OPTIMUM_RTOL * abs(least)]
    return min(tied, key=lambda r: (_plan_rank(r.key.start), ok.index(r)))


def _plan_rank(start: int) -> tuple[int, int]:
    """Planning order of the unit kinds: the search and numbered starts (k ≥ 0), then −2, −3, −4, then −5."""
    return (0, start) if start >= 0 else (1, -start)
