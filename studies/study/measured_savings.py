"""report.md's measured savings: at each speed, the co-simulated saving of each case against the reference (periodic
E/m of the walks, :func:`cosim.energy.periodic_cycle`) beside the criterion's, and the co-simulated saving in parts.

A part is what the case spends less than the reference on one term of its periodic E/m (the joints' net mechanical
work, each loss kind of the actuators, the change of their stored energy), in percentage points of the reference's
periodic E/m; per joint E_el = E_mech + E_loss + ΔE_stored, so the parts add up to the co-simulated saving. Where the
criterion's saving and the walks' differ, the parts say which term makes the difference.
"""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd

from cosim import WalkStatus
from cosim.energy import periodic_cycle, step_table

from .markdown import fmt
from .spec_types import StudySpec
from .store import UnitRecord

#: The parts in the order shown; the loss kinds come from the walks (``E_loss_<kind>``), these first where present.
PART_ORDER = ("E_mech", "E_loss_motor", "E_loss_pump", "E_loss_leak", "E_loss_valve", "E_loss_relief")
#: How each part is named in the report's header.
PART_LABELS = {"E_mech": "joint work", "E_stored_delta": "stored", "E_loss_other": "other losses"}


def periodic_parts(walk: UnitRecord) -> tuple[float, dict[str, float]]:
    """A completed, periodic walk's E/m over its measured cycle and that E/m in parts (J/m), from its summary; a walk
    stored before summaries carried the parts has them recomputed from its time series by the same function. NaN and
    no parts for a walk that stopped or did not reach its periodic steady state."""
    summary = walk.cosim_summary() or {}
    if summary.get("status") != WalkStatus.COMPLETED or not summary.get("periodic"):
        return math.nan, {}
    parts = summary.get("periodic_parts_J_per_m")
    if parts is None:
        parts = _recomputed(walk.path)
    return float(summary["periodic_energy_per_metre_J_per_m"]), dict(parts)


def _recomputed(directory: Path) -> dict[str, float]:
    path = directory / "timeseries.csv"
    if not path.is_file():
        return {}
    return periodic_cycle(step_table(pd.read_csv(path), completed=True))["periodic_parts_J_per_m"]


def measured_savings_section(spec: StudySpec, table: pd.DataFrame, walks: list[UnitRecord]) -> list[str]:
    """The measured-savings table of report.md (module docstring); nothing where no case and the reference both
    walked a periodic cycle at the same speed."""
    measured = {(w.key.case, w.key.speed): periodic_parts(w) for w in walks}
    saving = {(r.case, r.speed): r.saving_pct for r in table.itertuples(index=False)}
    rows = []
    for (case, speed), (energy, parts) in sorted(measured.items()):
        e_ref, ref_parts = measured.get((spec.reference, speed), (math.nan, {}))
        if case == spec.reference or not parts or not ref_parts or not math.isfinite(energy) or not e_ref > 0:
            continue
        rows.append((case, speed, saving.get((case, speed), math.nan), energy, e_ref, parts, ref_parts))
    if not rows:
        return []
    names = _part_names([p for row in rows for p in (row[5], row[6])])
    header = " | ".join(PART_LABELS.get(n, n.removeprefix("E_loss_")) for n in names)
    lines = [
        "",
        f"## Measured savings (co-simulated against {spec.reference})",
        "",
        f"At each speed where both walked a periodic cycle: the saving of the case's periodic E/m against "
        f"{spec.reference}'s, beside the criterion's saving, and the walks' saving in parts: what the case spends "
        f"less than {spec.reference} on each term of its periodic E/m (the joints' net mechanical work, each loss of "
        "the actuators, the change of their stored energy), in percentage points of "
        f"{spec.reference}'s periodic E/m. The parts add up to the co-simulated saving "
        "(`studies/study/measured_savings.py`).",
        "",
        f"| case | v (m/s) | criterion saving (%) | co-simulated saving (%) | E/m (J/m) | {spec.reference} E/m (J/m) | "
        f"{header} |",
        "|---|---:|---:|---:|---:|---:|" + "---:|" * len(names),
    ]
    for case, speed, crit, energy, e_ref, parts, ref_parts in rows:
        cells = " | ".join(_points(100.0 * (ref_parts.get(n, 0.0) - parts.get(n, 0.0)) / e_ref) for n in names)
        walked = 100.0 * (e_ref - energy) / e_ref
        lines.append(
            f"| {case} | {speed:g} | {fmt(crit, 1)} | {fmt(walked, 1)} | {fmt(energy)} | {fmt(e_ref)} | {cells} |"
        )
    return lines


def _points(value: float) -> str:
    """Percentage points to one decimal; rounding residues (the balances close to 1e-12) as 0.0, never -0.0."""
    return f"{value:.1f}" if abs(value) >= 0.05 else "0.0"


def _part_names(all_parts: list[dict[str, float]]) -> list[str]:
    """The parts any walk has: :data:`PART_ORDER` first, then the other loss kinds, other losses, stored."""
    present = {n for parts in all_parts for n in parts}
    names = [n for n in PART_ORDER if n in present]
    names += sorted(n for n in present if n not in names and n not in ("E_loss_other", "E_stored_delta"))
    return names + [n for n in ("E_loss_other", "E_stored_delta") if n in present]
