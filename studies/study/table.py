"""The tidy table of a study: one row per case × speed, from its best unit (least objective among those that found a
gait).

A (case, speed) with no optimal start keeps its row, with the status and reason of its best attempt and NaN
numbers. Every optimum is re-checked from its stored numbers first (:mod:`studies.study.verify`); one that fails is
a :data:`~studies.study.columns.RECHECK_FAILED` row, its numbers left out. The columns are those of
:mod:`studies.study.columns`; with ``[cosim]`` the walk's follow (:mod:`studies.study.walk_columns`).
"""

from __future__ import annotations

import math

import pandas as pd

from studies.gait.criteria import criterion_names
from studies.gait.result import GaitResult

from .columns import COUNT_COLUMNS, MISSING, RECHECK_FAILED, saving_column, table_columns
from .every_joint import every_joint_columns
from .nesting import beaten_by_nested, cheaper_elsewhere
from .planning import CASE_START, SEARCH, WARM_START, WARM_START_DOWN
from .spec_types import CaseSpec, StudySpec
from .store import COSIM_START, GAIT_STATUSES, RESEED_START, UnitRecord, best_record
from .verify import recheck_result
from .walk_columns import walk_columns


def study_table(spec: StudySpec, records: list[UnitRecord]) -> tuple[pd.DataFrame, dict[tuple[str, float], GaitResult]]:
    """The tidy table, and the best :class:`GaitResult` per (case, speed) for the figures."""
    groups: dict[tuple[str, float], list[UnitRecord]] = {}
    walks: dict[tuple[str, float], UnitRecord] = {}
    for r in records:
        if r.key.start == COSIM_START:
            walks[(r.key.case, r.key.speed)] = r
        else:
            groups.setdefault((r.key.case, r.key.speed), []).append(r)
    every_joint = spec.cosim is not None and spec.cosim.also_every_joint
    columns = table_columns(cosim=spec.cosim is not None, every_joint=every_joint)
    rows, best_results = [], {}
    projected: dict[tuple[str, float], list[tuple[str, float]]] = {}
    for label, case in spec.cases.items():
        for speed in spec.speeds:
            recs = groups.get((label, speed), [])
            row, result = _row(spec, label, speed, recs, columns)
            if result is not None:
                best_results[(label, speed)] = result
            if points := _feasible_reseed_points(recs):
                projected[(label, speed)] = points
            if spec.cosim is not None:
                walk = walks.get((label, speed))
                summary = None if walk is None else walk.cosim_summary()  # read once for both column groups
                row.update(walk_columns(walk, summary, case.objective, row))
                if every_joint:
                    row.update(every_joint_columns(summary))
            rows.append(row)
    table = pd.DataFrame(rows, columns=columns)
    column = saving_column(spec.saving_criterion)
    ref = table[table["case"] == spec.reference].set_index("speed")[column]
    table["reference_value"] = table["speed"].map(ref).astype(float)
    value = table[column].astype(float)
    table["saving_pct"] = 100.0 * (table["reference_value"] - value) / table["reference_value"]
    table["beaten_by_nested"] = beaten_by_nested(spec, table)
    table["cheaper_elsewhere"] = cheaper_elsewhere(table, projected)
    for col in COUNT_COLUMNS:
        table[col] = table[col].astype("Int64")
    table["converged"] = table["converged"].astype("boolean")
    return table, best_results


def _row(
    spec: StudySpec, label: str, speed: float, recs: list[UnitRecord], columns: list[str]
) -> tuple[dict, GaitResult | None]:
    """The row of (case ``label``, speed) from its units, and its optimum when it has one that passes the re-check."""
    case = spec.cases[label]
    ok = [r for r in recs if r.status in GAIT_STATUSES]
    reseeded_from = sorted({r.inputs["reseeded_from"]["case"] for r in recs if "reseeded_from" in r.inputs})
    row: dict = {c: math.nan for c in columns}
    row.update(
        study=spec.name,
        gait=case.gait,
        case=label,
        thesis_case=case.case,
        objective=case.objective,
        speed=speed,
        starts=len(recs),
        optimal_starts=len(ok),
        saving_criterion=spec.saving_criterion,
        reason="",
        worst_constraint="",
        cheaper_elsewhere="",
        best_from="",
        reseeded_from=", ".join(reseeded_from),
    )
    # A failed row reports its search unit (start 0) before the warm and case starts.
    best = best_record(recs) if ok else min(recs, key=lambda r: (r.key.start < 0, -r.key.start), default=None)
    if best is None:
        row["status"] = MISSING
        return row, None
    row["status"] = best.status
    row["best_start"] = best.key.start
    row["best_from"] = _best_from(best, spec)
    result = best.result()
    if best.status not in GAIT_STATUSES:
        row["reason"] = best.reason.splitlines()[0] if best.reason else ""
    if result is not None:
        row.update(
            converged=result.converged,
            iterations=result.iterations,
            max_violation=result.max_violation,
            worst_constraint=result.worst_constraint,
        )
    if result is None or best.status not in GAIT_STATUSES:
        return row, None
    check = recheck_result(result)
    if not check.ok:
        row["status"], row["reason"] = RECHECK_FAILED, check.reason
        row["max_violation"], row["worst_constraint"] = check.max_violation, check.worst_constraint
        return row, None
    row.update(_optimum_columns(case, result))
    row.update(_search_columns(recs, float(row["objective_value"])))
    return row, result


def _optimum_columns(case: CaseSpec, result: GaitResult) -> dict:
    """The criteria, step, spring, lock angle and impulse columns of a row's optimum."""
    out = {c: result.criteria.get(c, math.nan) for c in criterion_names()}
    out["objective_value"] = result.criteria.get(case.objective, math.nan)
    out["d"], out["T"] = result.step_length, result.step_time
    if result.double_support_time is not None:
        out["T_ds"] = result.double_support_time
    options = case.options(knee_angle=result.knee_lock_angle if case.knee_angle_from else None)
    out["K"] = _stiffness(result) if options.has_springs else math.nan
    if result.knee_lock_angle is not None:
        out["beta"] = result.knee_lock_angle
        out["beta_deg"] = math.degrees(result.knee_lock_angle)
    out.update(_impulses(result.impact))
    return out


def _feasible_reseed_points(recs: list[UnitRecord]) -> list[tuple[str, float]]:
    """The re-seeds of a row whose projected start point was feasible: (source case, its cost here)."""
    out = []
    for r in recs:
        point = r.inputs.get("start_point")
        if point and point.get("feasible") and "reseeded_from" in r.inputs:
            out.append((r.inputs["reseeded_from"]["case"], float(point["objective_value"])))
    return out


def _impulses(impact: dict[str, float]) -> dict[str, float]:
    """The end-of-step impulse columns from a result's impact labels (``Ik…`` the knee, ``M…`` the moment, ``I…x``,
    ``I…y`` the foot)."""
    out = {k: math.nan for k in ("foot_impulse_x", "foot_impulse_y", "foot_impulse_moment", "knee_impulse")}
    for label, value in impact.items():
        if label.startswith("Ik"):
            out["knee_impulse"] = value
        elif label.startswith("M"):
            out["foot_impulse_moment"] = value
        elif label.startswith("I") and "x" in label:
            out["foot_impulse_x"] = value
        elif label.startswith("I") and "y" in label:
            out["foot_impulse_y"] = value
    return out


def _best_from(record: UnitRecord, spec: StudySpec) -> str:
    """How a row's best unit started (the unit kinds of :mod:`studies.study.planning`)."""
    start = record.key.start
    if start == RESEED_START:
        return f"re-seeded from {record.inputs.get('reseeded_from', {}).get('case', '?')}"
    if start == CASE_START:
        return f"case start from {spec.cases[record.key.case].start_from}"
    if start == WARM_START:
        return "warm start from the previous speed"
    if start == WARM_START_DOWN:
        return "warm start from the next speed"
    return "search" if start == SEARCH else f"start {start}"


def _search_columns(records: list[UnitRecord], best_value: float) -> dict:
    """local_solves, local_optima and best_reached over every unit of a row (:mod:`studies.gait.search`)."""
    from studies.gait.search import SAME_STEP_LENGTH, SAME_VALUE_RTOL

    solves = 0
    merged: list[dict] = []
    for r in records:
        search = r.inputs.get("search") or {}
        solves += int(search.get("local_solves", 0))
        for o in search.get("optima", []):
            for m in merged:
                if abs(o["value"] - m["value"]) <= SAME_VALUE_RTOL * abs(m["value"]) and (
                    abs(o["step_length"] - m["step_length"]) <= SAME_STEP_LENGTH
                ):
                    m["count"] += int(o["count"])
                    break
            else:
                merged.append(
                    {"value": float(o["value"]), "step_length": float(o["step_length"]), "count": int(o["count"])}
                )
    reached = sum(m["count"] for m in merged if m["value"] <= best_value * (1 + SAME_VALUE_RTOL))
    return {"local_solves": solves, "local_optima": len(merged), "best_reached": reached if merged else 0}


def _stiffness(result: GaitResult) -> float:
    """The optimised K of a spring case: the largest engaged stiffness in any phase (gait 3's mode 6 engages its
    spring in double support only)."""
    return max([*result.springs, *(result.springs_double_support or [])])


def units_table(records: list[UnitRecord]) -> pd.DataFrame:
    """One row per unit: key, status, reason, wall time, worker."""
    return pd.DataFrame(
        [
            {
                "case": r.key.case,
                "speed": r.key.speed,
                "start": r.key.start,
                "digest": r.key.digest,
                "status": r.status,
                "objective_value": r.inputs.get("objective_value"),
                "wall_time_s": r.wall_time_s,
                "worker": r.worker,
                "reason": (r.reason or "").splitlines()[0] if r.reason else "",
            }
            for r in records
        ]
    )
