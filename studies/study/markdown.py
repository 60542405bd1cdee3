"""report.md's text: the number formats, the overview (the study, its search, the table of best optima, the points
that are not optimal) and the sections on how sure the optima are and on nested cases."""

from __future__ import annotations

import math

import pandas as pd

from cosim import WalkStatus
from studies.gait.result import GaitStatus

from .columns import saving_column, saving_label
from .outputs import TABLE_CSV, TABLE_PARQUET, UNITS_CSV
from .spec_types import StudySpec
from .store import COSIM_START, GAIT_STATUSES, UnitRecord


def fmt(value: object, digits: int = 3) -> str:
    """A table cell: ``–`` for a missing value, ``digits`` decimals (significant digits when very large or small)."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)) or value is pd.NA:
        return "–"
    if isinstance(value, float):
        return f"{value:.{digits}g}" if abs(value) >= 1e4 or abs(value) < 1e-3 else f"{value:.{digits}f}"
    return str(value)


def fmt_count(value: object) -> str:
    """A count that pandas may hold as a float (a column with missing values): ``2``, not ``2.000``."""
    if isinstance(value, float) and math.isfinite(value) and value.is_integer():
        return str(int(value))
    return fmt(value)


def overview(spec: StudySpec, table: pd.DataFrame, records: list[UnitRecord], closure: dict | None) -> list[str]:
    """The report's head: the study, how it searched (``closure``: its last run's nesting closure), what the units
    found, one table line per (case, speed), and the points that are not optimal with their reasons."""
    crit = spec.saving_criterion
    crit_column = saving_column(crit)
    opt = [r for r in records if r.key.start != COSIM_START]
    walks = [r for r in records if r.key.start == COSIM_START]
    gaits = ", ".join(str(g) for g in sorted({c.gait for c in spec.cases.values()}))
    lines = [
        f"# Study {spec.name}" + (f": {spec.title}" if spec.title else ""),
        "",
        f"Gait {gaits}; speeds {', '.join(f'{v:g}' for v in spec.speeds)} m/s; reference case {spec.reference}; "
        f"savings in {saving_label(crit)}. Study file: `{spec.path.name}`"
        + (" (its reduced variant)." if spec.variant == "reduced" else "."),
        "",
        search_line(spec, closure),
        "",
        f"{len(opt)} optimisation units, {sum(r.status in GAIT_STATUSES for r in opt)} found a gait"
        + (f"; {len(walks)} walks, {sum(r.status == WalkStatus.COMPLETED for r in walks)} completed" if walks else "")
        + ". "
        f"Full table: `{TABLE_CSV}` / `{TABLE_PARQUET}`; every unit: `{UNITS_CSV}`.",
        "",
        f"| case | v (m/s) | status | objective | {'its value' if crit == 'objective' else crit} | saving (%) "
        "| d (m) | T (s) | β (°) | K (N·m/rad) |",
        "|---|---:|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for row in table.itertuples(index=False):
        lines.append(
            f"| {row.case} | {row.speed:g} | {row.status} | {row.objective} | {fmt(getattr(row, crit_column))} | "
            f"{fmt(row.saving_pct, 1)} | {fmt(row.d)} | {fmt(row.T)} | {fmt(row.beta_deg, 2)} | {fmt(row.K, 1)} |"
        )
    failed = table[table["status"] != GaitStatus.OPTIMAL]
    if len(failed):
        lines += ["", "Not optimal:", ""]
        lines += [f"- {r.case} at {r.speed:g} m/s: {r.status}: {r.reason}" for r in failed.itertuples(index=False)]
    return lines


def search_line(spec: StudySpec, closure: dict | None) -> str:
    """What searched each (case, speed): the search's budget, the warm starts and the nesting closure."""
    from studies.gait.search import DEFAULT_HOPS

    hops = spec.optimizer.get("hops", DEFAULT_HOPS)
    extra = [
        name
        for name, on in (
            ("a warm start from the previous speed's optimum", spec.warm_start),
            ("one from the next speed's", spec.warm_start_down),
        )
        if on
    ]
    text = (
        f"Search at each case and speed (`studies/gait/search.py`): {spec.starts} start(s) (the default guess and a "
        f"space-filling design, seed {spec.seed}), then basin hopping until {hops} hops in a row bring nothing"
        + (f"; {' and '.join(extra)}" if extra else "")
        + "."
    )
    if not spec.nesting_closure:
        return text + " Nesting closure: off."
    if closure is None:
        return text + " Nesting closure: on (its rounds are recorded by `hydroid study run`)."
    state = "closed" if closure["closed"] else "stopped before closing"
    return (
        text + f" Nesting closure (`studies/study/nesting.py`): {state} after {closure['rounds']} round(s) of "
        f"re-seeds ({closure['units']} units)."
    )


def certainty_section(table: pd.DataFrame) -> list[str]:
    """How sure each optimum is: how many local solves reached it, and the rows found by one solve only."""
    ok = table[(table["status"] == GaitStatus.OPTIMAL) & table["best_reached"].notna()]
    if not len(ok):
        return []
    once = ok[ok["best_reached"] <= 1]
    lines = [
        "",
        "How sure the optima are: the best of "
        f"{len(ok)} rows was reached by a median of {int(ok['best_reached'].median())} local solves "
        f"(of {int(ok['local_solves'].median())}) within 0.1 %; the columns `best_reached`, `local_optima`, "
        "`best_from` give each row's.",
    ]
    if len(once):
        lines += ["", "Reached by one local solve only (the least sure):", ""]
        lines += [
            f"- {r.case} at {r.speed:g} m/s: {fmt(r.objective_value)}, found by: {r.best_from}; "
            f"{fmt_count(r.local_optima)} distinct optima in {fmt_count(r.local_solves)} solves"
            for r in once.itertuples(index=False)
        ]
    open_rows = table[table["cheaper_elsewhere"].fillna("") != ""]
    if len(open_rows):
        lines += [
            "",
            "Still open after the nesting closure (another case's optimum is a cheaper feasible point here):",
            "",
        ]
        lines += [
            f"- {r.case} at {r.speed:g} m/s: from {r.cheaper_elsewhere}" for r in open_rows.itertuples(index=False)
        ]
    return lines


def nesting_section(table: pd.DataFrame) -> list[str]:
    """The optima that a nested case shows to be local ones (:mod:`studies.study.nesting`)."""
    beaten = table[table["beaten_by_nested"].fillna("") != ""]
    if not len(beaten):
        return []
    value = {(r.case, r.speed): r.objective_value for r in table.itertuples(index=False)}
    lines = [
        "",
        "Local optima (a case it contains is cheaper at the same speed, and that optimum is a feasible point of "
        "this case, `studies/study/nesting.py`): the optimum below is not this case's best, and its saving "
        "understates the case's.",
        "",
    ]
    for r in beaten.itertuples(index=False):
        others = ", ".join(f"{c} {fmt(value[(c, r.speed)])}" for c in r.beaten_by_nested.split(", "))
        own = fmt(r.objective_value) if r.status == GaitStatus.OPTIMAL else f"{r.status}, no optimum"
        lines.append(f"- {r.case} at {r.speed:g} m/s: {own} ({r.objective}), above {others}")
    return lines
