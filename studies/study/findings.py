"""report.md's "Findings": short sentences generated from the study table, so that a re-run rewrites them.

For each case against the reference: the speeds where it saves, its largest saving, and the speed where the two cost
the same (a sign change of the saving between two speeds, interpolated linearly); the ranges of the optimised K and
β and whether they sit on a bound; and, where walks exist, the co-simulated saving beside the criterion's.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from itertools import pairwise

import numpy as np
import pandas as pd

from cosim import WalkStatus
from studies.gait.cases import DEFAULT_K_MAX, KNEE_ANGLE_BOUNDS
from studies.gait.result import GaitStatus

from .every_joint import every_joint_finding
from .spec_types import CaseSpec, StudySpec, shown_actuator

#: Savings within ±this (%) are no difference: the reproducibility tolerance of a study's optima (two seeds agree to
#: it, studies/README.md).
SAME_COST_PCT = 0.5
#: The walk's energy per metre a co-simulated saving is read from: the periodic gait's where the table has it.
ENERGY_COLUMNS = ("cosim_periodic_energy_per_metre", "cosim_energy_per_metre")
#: A value within this share of its bound's span sits on the bound.
ON_BOUND_FRACTION = 1e-3


def findings_section(spec: StudySpec, table: pd.DataFrame) -> list[str]:
    """The "Findings" lines of report.md: one bullet per statement, every number read from ``table``."""
    ok = table[table["status"] == GaitStatus.OPTIMAL]
    lines: list[str] = []
    for label, case in spec.cases.items():
        rows = ok[ok["case"] == label].sort_values("speed")
        if label != spec.reference and len(rows):
            lines += _saving_lines(label, spec.reference, rows)
        lines += _parameter_lines(label, case, rows)
    lines += _cosim_lines(spec, ok)
    if spec.cosim is not None and spec.cosim.also_every_joint:
        lines += every_joint_finding(shown_actuator(spec.cosim.actuator), spec.cosim.steps, ok)
    if not lines:
        lines = ["- No optimal point yet: nothing to state."]
    return ["", "## Findings", "", *lines]


def speed_ranges(speeds: Sequence[float], all_speeds: Sequence[float]) -> str:
    """``0.2–0.6, 1.0 m/s``: ``speeds`` as runs of consecutive study speeds (``all_speeds``, sorted)."""
    order = {v: i for i, v in enumerate(sorted(all_speeds))}
    runs: list[list[float]] = []
    for v in sorted(speeds):
        if runs and order[v] == order[runs[-1][-1]] + 1:
            runs[-1].append(v)
        else:
            runs.append([v])
    return ", ".join(f"{r[0]:g}" if len(r) == 1 else f"{r[0]:g}–{r[-1]:g}" for r in runs) + " m/s"


def equal_cost_speeds(speeds: np.ndarray, saving: np.ndarray) -> list[float]:
    """Where a case and the reference cost the same: between two consecutive speeds where the saving changes from
    one side of ±:data:`SAME_COST_PCT` to the other, linearly interpolated."""
    found = []
    for (v0, s0), (v1, s1) in pairwise(zip(speeds, saving, strict=True)):
        if (s0 > SAME_COST_PCT and s1 < -SAME_COST_PCT) or (s0 < -SAME_COST_PCT and s1 > SAME_COST_PCT):
            found.append(float(v0 + (v1 - v0) * s0 / (s0 - s1)))
    return found


def _saving_lines(label: str, reference: str, rows: pd.DataFrame) -> list[str]:
    rows = rows[np.isfinite(rows["saving_pct"].to_numpy(float))]
    if not len(rows):
        return [f"- {label}: no speed where both it and {reference} have an optimum."]
    speeds, saving = rows["speed"].to_numpy(float), rows["saving_pct"].to_numpy(float)
    best = int(np.argmax(saving))
    saves, same = saving > SAME_COST_PCT, np.abs(saving) <= SAME_COST_PCT
    if saves.any():
        text = (
            f"- {label} saves more than {SAME_COST_PCT:g} % against {reference} at "
            f"{speed_ranges(speeds[saves], speeds)}; its largest saving is {saving[best]:.1f} % at {speeds[best]:g} m/s"
        )
    else:
        text = f"- {label} saves nothing beyond {SAME_COST_PCT:g} % against {reference} at its {len(rows)} speeds"
        if not same.all():
            text += f"; it costs least extra ({-saving[best]:.1f} %) at {speeds[best]:g} m/s"
    if same.any() and not same.all():
        text += f"; it costs the same within {SAME_COST_PCT:g} % at {speed_ranges(speeds[same], speeds)}"
    crossings = equal_cost_speeds(speeds, saving)
    if crossings:
        text += f"; it costs the same as {reference} near {', '.join(f'{v:.2f}' for v in crossings)} m/s"
    return [text + "."]


def _parameter_lines(label: str, case: CaseSpec, rows: pd.DataFrame) -> list[str]:
    """The ranges of the optimised K and β of a case, and the bound each touches."""
    lines = []
    k = rows["K"].to_numpy(float) if "K" in rows else np.array([])
    k = k[np.isfinite(k)]
    if len(k) and case.stiffness is None:
        k_max = case.k_max if case.k_max is not None else DEFAULT_K_MAX
        lines.append(
            f"- {label}'s optimised K lies in {k.min():.1f}–{k.max():.1f} N·m/rad"
            + _bound_note(k, rows["speed"].to_numpy(float)[np.isfinite(rows["K"].to_numpy(float))], (0.0, k_max))
            + "."
        )
    beta = rows["beta"].to_numpy(float) if "beta" in rows else np.array([])
    speeds = rows["speed"].to_numpy(float)[np.isfinite(beta)] if len(beta) else beta
    beta = beta[np.isfinite(beta)]
    if len(beta) and case.knee_angle is None and case.knee_angle_from is None:
        lines.append(
            f"- {label}'s optimised β lies in {math.degrees(beta.min()):.1f}–{math.degrees(beta.max()):.1f}°"
            + _bound_note(beta, speeds, KNEE_ANGLE_BOUNDS, degrees=True)
            + "."
        )
    return lines


def _bound_note(values: np.ndarray, speeds: np.ndarray, bounds: tuple[float, float], degrees: bool = False) -> str:
    """``, on its upper bound (1200) at 0.8 m/s``, or nothing when no value touches a bound."""
    tol = ON_BOUND_FRACTION * (bounds[1] - bounds[0])
    notes = []
    for name, bound in (("lower", bounds[0]), ("upper", bounds[1])):
        at = speeds[np.abs(values - bound) <= tol]
        if len(at):
            shown = f"{math.degrees(bound):.1f}°" if degrees else f"{bound:g}"
            notes.append(f"on its {name} bound ({shown}) at {', '.join(f'{v:g}' for v in at)} m/s")
    return (", " + " and ".join(notes)) if notes else ", off its bounds"


def _cosim_lines(spec: StudySpec, ok: pd.DataFrame) -> list[str]:
    """Per case, the co-simulated saving (E/m of the walks) beside the criterion's at the speeds where both the case
    and the reference walked to the end."""
    energy = next((c for c in ENERGY_COLUMNS if c in ok), None)
    if "cosim_status" not in ok or energy is None:
        return []
    walked = ok[ok["cosim_status"] == WalkStatus.COMPLETED]
    reference = walked[walked["case"] == spec.reference].set_index("speed")
    lines = []
    for label in spec.cases:
        if label == spec.reference:
            continue
        rows = walked[(walked["case"] == label) & walked["speed"].isin(reference.index)].sort_values("speed")
        parts = []
        for r in rows.itertuples(index=False):
            e_ref, e_case = float(reference.loc[r.speed, energy]), float(getattr(r, energy))
            if not (math.isfinite(e_case) and e_ref > 0):  # a walk without a periodic cycle to compare
                continue
            walk_saving = 100.0 * (e_ref - e_case) / e_ref
            parts.append(f"{walk_saving:.1f} % at {r.speed:g} m/s (criterion {float(r.saving_pct):.1f} %)")
        if not parts:
            continue
        what = "periodic E/m of the walks" if energy == ENERGY_COLUMNS[0] else "E/m of the walks"
        head = f"- {label}'s co-simulated saving against {spec.reference} ({what}): "
        lines.append(head + "; ".join(parts) + ".")
    return lines
