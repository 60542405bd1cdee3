"""Two runs of one study with different seeds: how far their optima agree, and the lower of the two published.

``hydroid study report DIR --replicate DIR2`` links DIR2 (the same study file run with another ``seed``) into DIR's
report (``replicate.json``); every later ``study report DIR`` keeps the link. At each (case, speed) the table takes
the run whose best optimum is lower (its units and its walk), and says by how much the two runs differ.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from multibody.errors import StoreError

from .outputs import write_text
from .spec_types import StudySpec
from .store import COSIM_START, UnitRecord, best_record, read_json, record_objective

#: The link from a study's output directory to its replicate run.
REPLICATE_JSON = "replicate.json"
#: Two runs agree at a point when their best optima differ by at most this (%).
AGREE_PCT = 0.5
#: The table's replicate columns: the seeds of the two runs, each run's best objective, their gap
#: 100 |a − b| / min(a, b) (inf where only one run has an optimum), whether they agree within :data:`AGREE_PCT`,
#: and the seed of the run the row's numbers come from.
REPLICATE_COLUMNS = (
    "seed_a",
    "seed_b",
    "objective_seed_a",
    "objective_seed_b",
    "seed_gap_pct",
    "seeds_agree",
    "published_seed",
)


@dataclass(frozen=True)
class Replicate:
    """The second run of a study: its output directory, its study, its unit records."""

    out: Path
    spec: StudySpec
    records: list[UnitRecord]


def link_replicate(out: Path, replicate_out: Path, spec: StudySpec) -> Path:
    """Record ``replicate_out`` as the replicate of the study in ``out``; it must be the same study file (but for the
    seed) run with another seed."""
    other = load_replicate_at(replicate_out)
    _check_same_study(spec, other.spec, replicate_out)
    return write_text(out / REPLICATE_JSON, json.dumps({"store": str(replicate_out.resolve())}, indent=2))


def linked_store(out: Path) -> Path | None:
    """The output directory of the replicate linked to ``out`` (``replicate.json``), or None; a named
    :class:`StoreError` when the link is not one."""
    path = out / REPLICATE_JSON
    if not path.is_file():
        return None
    data = read_json(path)
    if not isinstance(data, dict) or not isinstance(data.get("store"), str):
        raise StoreError(f"{path}: not a replicate link (expected {{'store': '<directory>'}})")
    return Path(data["store"])


def read_replicate(out: Path, spec: StudySpec) -> Replicate | None:
    """The replicate linked to ``out``, or None; a named :class:`StoreError` when the link points nowhere."""
    store = linked_store(out)
    if store is None:
        return None
    other = load_replicate_at(store)
    _check_same_study(spec, other.spec, store)
    return other


def load_replicate_at(out: Path) -> Replicate:
    from .manifest import read_manifest

    spec, records = read_manifest(out)
    return Replicate(out, spec, records)


def _check_same_study(spec: StudySpec, other: StudySpec, where: Path) -> None:
    if other.name != spec.name or other.variant != spec.variant:
        raise StoreError(f"{where}: holds study {other.name!r} ({other.variant}), not {spec.name!r} ({spec.variant})")
    if other.seed == spec.seed:
        raise StoreError(f"{where}: ran with the same seed ({spec.seed}); a replicate needs another seed")
    if set(other.cases) != set(spec.cases) or list(other.speeds) != list(spec.speeds):
        raise StoreError(f"{where}: its cases or speeds differ from {spec.name!r}'s; it is not a replicate")


def _groups(records: list[UnitRecord]) -> dict[tuple[str, float], list[UnitRecord]]:
    groups: dict[tuple[str, float], list[UnitRecord]] = {}
    for r in records:
        groups.setdefault((r.key.case, r.key.speed), []).append(r)
    return groups


def _best_value(group: list[UnitRecord]) -> float:
    best = best_record([r for r in group if r.key.start != COSIM_START])
    return math.inf if best is None else record_objective(best)


def merge_lower(
    spec: StudySpec, records: list[UnitRecord], replicate: Replicate
) -> tuple[list[UnitRecord], pd.DataFrame]:
    """The records to publish (at each point the units and walk of the run with the lower best optimum; this run's
    on a tie) and a frame of :data:`REPLICATE_COLUMNS` by (case, speed)."""
    mine, theirs = _groups(records), _groups(replicate.records)
    merged: list[UnitRecord] = []
    rows = []
    for label in spec.cases:
        for speed in spec.speeds:
            a, b = mine.get((label, speed), []), theirs.get((label, speed), [])
            va, vb = _best_value(a), _best_value(b)
            take_b = vb < va
            merged += b if take_b else a
            rows.append(
                {
                    "case": label,
                    "speed": speed,
                    "seed_a": spec.seed,
                    "seed_b": replicate.spec.seed,
                    "objective_seed_a": va if math.isfinite(va) else math.nan,
                    "objective_seed_b": vb if math.isfinite(vb) else math.nan,
                    "seed_gap_pct": _gap_pct(va, vb),
                    "published_seed": replicate.spec.seed if take_b else spec.seed,
                }
            )
    frame = pd.DataFrame(rows)
    frame["seeds_agree"] = (frame["seed_gap_pct"] <= AGREE_PCT).astype("boolean")
    both_missing = frame["objective_seed_a"].isna() & frame["objective_seed_b"].isna()
    frame.loc[both_missing, "seeds_agree"] = pd.NA
    return merged, frame[["case", "speed", *REPLICATE_COLUMNS]]


def _gap_pct(a: float, b: float) -> float:
    """100 |a − b| / min(a, b); inf when one run has an optimum and the other none, NaN when neither has."""
    if not (math.isfinite(a) or math.isfinite(b)):
        return math.nan
    if not (math.isfinite(a) and math.isfinite(b)):
        return math.inf
    return 100.0 * abs(a - b) / min(abs(a), abs(b)) if min(abs(a), abs(b)) > 0 else 0.0


def agreement_lines(frame: pd.DataFrame) -> list[str]:
    """The report's summary of the two runs: how many points agree within :data:`AGREE_PCT`, the largest gap, and
    each point where they disagree with the run that is lower."""
    judged = frame[frame["seeds_agree"].notna()]
    if not len(judged):
        return []
    seed_a, seed_b = int(frame["seed_a"].iloc[0]), int(frame["seed_b"].iloc[0])
    agree = int(judged["seeds_agree"].sum())
    worst = judged.loc[judged["seed_gap_pct"].idxmax()]
    lines = [
        "",
        f"Reproducibility: two runs with seeds {seed_a} and {seed_b} agree within {AGREE_PCT:g} % at {agree} of "
        f"{len(judged)} points ({100.0 * agree / len(judged):.0f} %); the largest disagreement is "
        f"{_shown_gap(worst['seed_gap_pct'])} ({worst['case']} at {worst['speed']:g} m/s). At every point the "
        "table publishes the lower of the two (column `published_seed`; `seed_gap_pct` gives each point's gap).",
    ]
    disagree = judged[~judged["seeds_agree"].astype(bool)]
    if len(disagree):
        lines += ["", f"Points where the two seeds disagree by more than {AGREE_PCT:g} %:", ""]
        lines += [
            f"- {r.case} at {r.speed:g} m/s: seed {seed_a} {_shown(r.objective_seed_a)}, seed {seed_b} "
            f"{_shown(r.objective_seed_b)}; seed {r.published_seed} is lower ({_shown_gap(r.seed_gap_pct)})"
            for r in disagree.itertuples(index=False)
        ]
    return lines


def _shown(value: float) -> str:
    return "no optimum" if not math.isfinite(value) else f"{value:.6g}"


def _shown_gap(value: float) -> str:
    return "one run has no optimum" if math.isinf(value) else f"{value:.2g} %"
