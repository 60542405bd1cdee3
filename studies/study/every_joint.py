"""The second walk of ``[cosim] also_every_joint``: each best optimum walked again with the study's actuator at all
six joints, where the study's own walks keep some joints on another actuator (chapter 7's IEHA knees with ideal
ankles and hips). Its status, energy and, where it stops, why and the largest torque error before the stop, go into
the walk's summary (:data:`EVERY_JOINT_WALK`), the table (:data:`EVERY_JOINT_COLUMNS`), the report and the Findings.
"""

from __future__ import annotations

import math
from typing import Any

import pandas as pd

from cosim import WalkStatus

from .columns import EVERY_JOINT_COLUMNS, RECHECK_FAILED
from .markdown import fmt, fmt_count

#: The key of the second walk in the walk's ``summary.json``.
EVERY_JOINT_WALK = "every_joint_walk"


def every_joint_actuator(actuator: str, joints: dict | None, parameters: dict | None, modes: dict | None):
    """The second walk's :class:`cosim.ActuatorSpec`: ``actuator`` at every joint, with the FMU parameters and mode
    inputs of the joint kinds that already had it (those of the kinds in ``joints`` were for another actuator)."""
    from cosim import ActuatorSpec

    own = set(joints or {})
    return ActuatorSpec(
        actuator,
        parameters={k: dict(v) for k, v in (parameters or {}).items() if k not in own} or None,
        joint_modes={k: dict(v) for k, v in (modes or {}).items() if k not in own} or None,
    )


def every_joint_sizing(actuator: str, sizing: str) -> str:
    """The second walk's sizing: the study's where its actuator is the IEHA (only IEHAs are sized), else the table."""
    return sizing if actuator == "ieha" else "table"


def every_joint_walk(payload: dict, reference: Any) -> dict:
    """Walk ``reference`` with the walk payload's actuator at every joint; its summary for the table and report.
    Never raises: an exception is the summary of an ``error`` walk (the study's own walk is kept)."""
    try:
        from cosim import CoSimSettings, run_cosim
        from cosim.diagnosis import torque_shortfall
        from cosim.energy import balance_failure
        from cosim.output import summarise

        actuator = payload["actuator"]
        settings = CoSimSettings(
            h=payload["h"],
            n_steps=payload["steps"],
            actuator=every_joint_actuator(
                actuator, payload.get("joints"), payload.get("parameters"), payload.get("modes")
            ),
            sizing=every_joint_sizing(actuator, payload.get("sizing", "table")),
            rocking_landing=payload.get("rocking_landing", False),
        )
        walk = run_cosim(reference, settings)
        summary, _, _ = summarise(walk)
        shortfall = torque_shortfall(walk)
        status, reason = str(walk.status), walk.reason or ""
        if walk.completed and (problem := balance_failure(summary)):
            status, reason = RECHECK_FAILED, problem
        return {
            "status": status,
            "reason": reason,
            "steps_completed": walk.steps_completed,
            "energy_per_metre_J_per_m": summary.get("energy_per_metre_J_per_m"),
            "periodic_energy_per_metre_J_per_m": (
                summary.get("periodic_energy_per_metre_J_per_m") if summary.get("periodic") else None
            ),
            "shortfall": "" if shortfall is None else shortfall.describe(),
            "sizing": settings.sizing,
        }
    except Exception as exc:  # the second walk's failure is reported in its columns, not the unit's
        return {"status": "error", "reason": f"{type(exc).__name__}: {exc}", "steps_completed": 0, "shortfall": ""}


def every_joint_columns(summary: dict | None) -> dict:
    """The :data:`EVERY_JOINT_COLUMNS` of one row from its walk's summary (empty and NaN without a second walk)."""
    out: dict = {c: math.nan for c in EVERY_JOINT_COLUMNS}
    out.update(cosim_every_joint_status="", cosim_every_joint_reason="", cosim_every_joint_shortfall="")
    walk = (summary or {}).get(EVERY_JOINT_WALK)
    if not walk:
        return out

    def num(key: str) -> float:
        v = walk.get(key)
        return float(v) if isinstance(v, (int, float)) else math.nan

    done = walk["status"] == WalkStatus.COMPLETED
    out.update(
        cosim_every_joint_status=walk["status"],
        cosim_every_joint_reason="" if done or not walk.get("reason") else walk["reason"].splitlines()[0],
        cosim_every_joint_steps=walk.get("steps_completed", math.nan),
        cosim_every_joint_energy_per_metre=num("energy_per_metre_J_per_m") if done else math.nan,
        cosim_every_joint_periodic_energy_per_metre=num("periodic_energy_per_metre_J_per_m") if done else math.nan,
        cosim_every_joint_shortfall=walk.get("shortfall") or "",
    )
    return out


def _walked(table: pd.DataFrame) -> pd.DataFrame:
    """The rows whose optimum had its second walk."""
    return table[table["cosim_every_joint_status"].fillna("") != ""]


def every_joint_lines(actuator: str, steps: int, sized: bool, table: pd.DataFrame) -> list[str]:
    """report.md: the second walks, how many complete, and each stop with its reason and largest torque error;
    ``sized``: their IEHAs are sized from each gait (else Table 3.2's presets)."""
    walked = _walked(table)
    if not len(walked):
        return []
    done = walked[walked["cosim_every_joint_status"] == WalkStatus.COMPLETED]
    lines = [
        "",
        f"### With {actuator} at every joint",
        "",
        f"Each walked optimum walked a second time with {actuator} at all six joints (`[cosim] also_every_joint`"
        f"{', each IEHA sized from the gait' if sized else ''}): {len(done)} of {len(walked)} complete {steps} steps.",
        "",
        "| case | v (m/s) | walk | steps | E/m (J/m) | periodic (J/m) |",
        "|---|---:|---|---:|---:|---:|",
    ]
    for r in walked.itertuples(index=False):
        lines.append(
            f"| {r.case} | {r.speed:g} | {r.cosim_every_joint_status} | {fmt_count(r.cosim_every_joint_steps)} | "
            f"{fmt(r.cosim_every_joint_energy_per_metre)} | {fmt(r.cosim_every_joint_periodic_energy_per_metre)} |"
        )
    stopped = walked[walked["cosim_every_joint_status"] != WalkStatus.COMPLETED]
    if len(stopped):
        lines += ["", f"Walks with {actuator} at every joint that did not complete:", ""]
        for r in stopped.itertuples(index=False):
            why = f": {r.cosim_every_joint_reason}" if r.cosim_every_joint_reason else ""
            error = f"; {r.cosim_every_joint_shortfall}" if r.cosim_every_joint_shortfall else ""
            lines.append(f"- {r.case} at {r.speed:g} m/s: {r.cosim_every_joint_status}{why}{error}")
    return lines


def every_joint_finding(actuator: str, steps: int, table: pd.DataFrame) -> list[str]:
    """The Findings' line: how many optima walk with ``actuator`` at every joint, and how the others stop."""
    walked = _walked(table)
    if not len(walked):
        return []
    done = int((walked["cosim_every_joint_status"] == WalkStatus.COMPLETED).sum())
    counts = walked.loc[walked["cosim_every_joint_status"] != WalkStatus.COMPLETED, "cosim_every_joint_status"]
    how = ", ".join(f"{n} {status}" for status, n in counts.value_counts().sort_index().items())
    text = f"- With {actuator} at every joint, {done} of {len(walked)} optima complete {steps} steps"
    return [text + (f" (the others stop: {how})." if how else ".")]


__all__ = [
    "EVERY_JOINT_COLUMNS",
    "EVERY_JOINT_WALK",
    "every_joint_actuator",
    "every_joint_columns",
    "every_joint_finding",
    "every_joint_lines",
    "every_joint_sizing",
    "every_joint_walk",
]
