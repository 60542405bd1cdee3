"""Study reports: the tidy table (CSV + Parquet), the figures (PNG) and a one-page ``report.md``.

The table has one row per case × speed: the best start (least objective among the optimal ones).
A (case, speed) with no optimal start keeps its row, with the status and reason of its best
attempt and NaN numbers. Every optimum is re-checked from its stored numbers first
(:mod:`studies.study.verify`); one that fails is a ``recheck_failed`` row, its numbers left out. Likewise a
completed walk whose energy balances do not close (:func:`cosim.energy.balance_failure`: per joint × mode to
1e-6, the robot to 1 %) gets the walk status ``recheck_failed`` and is not set beside the criterion.
Columns: :data:`TABLE_COLUMNS` (documented there).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pandas as pd

from cosim.actuators import JOINT_KIND
from cosim.diagnosis import IDEAL_WALK, STOP_WINDOW, TorqueShortfall
from cosim.energy import balance_failure
from studies.gait.criteria import criterion_names
from studies.gait.result import GaitResult

from .nesting import beaten_by_nested, cheaper_elsewhere
from .spec import StudySpec, load_study
from .store import COSIM_START, GAIT_STATUSES, RESEED_START, ResultStore, UnitRecord, best_record
from .verify import recheck_result

CRITERIA = criterion_names()
MANIFEST = "manifest.json"
#: Status of a row whose optimum failed the physics re-check (studies.study.verify): its numbers are left out.
RECHECK_FAILED = "recheck_failed"
TABLE_CSV = "table.csv"
TABLE_PARQUET = "table.parquet"
UNITS_CSV = "units.csv"
K_SWEEP_CSV = "k_sweep.csv"
REPORT_MD = "report.md"
FIGURES = "figures"

#: The tidy table's columns, in order.
#: study, gait, case (label), thesis_case, objective, speed (m/s), status, reason (failed rows),
#: best_start (−2, −3: the warm starts from the previous and the next speed, −4: the start from the best optimum of
#: the case's ``start_from`` case at the same speed), starts, optimal_starts; every criterion
#: (studies.gait.criteria.Criteria: torque C_Γ,
#: energy C_E, hydraulic C_hex, storage C_s, their physical versions, cost_of_transport);
#: objective_value (the case's own criterion); d (m), T (s), T_ds (s, double support: gait 3 only,
#: else NaN), K (N·m/rad, the spring stiffness; NaN without springs), beta (rad), beta_deg; the
#: end-of-step impulses foot_impulse_x, foot_impulse_y (N·s), foot_impulse_moment (N·m·s),
#: knee_impulse (N·m·s, knee locked); converged, iterations, max_violation, worst_constraint;
#: saving_criterion, reference_value and saving_pct = 100 (C_ref − C) / C_ref against the reference
#: case at the same speed; beaten_by_nested: the cases this case contains whose optimum at the same speed is
#: cheaper, so that this optimum is a local one (:mod:`studies.study.nesting`; "" for none); cheaper_elsewhere: the
#: cases whose optimum, projected onto this case, is a feasible point here at a lower cost ("" for none); the search
#: behind the row (:mod:`studies.gait.search`): best_from (the unit that found the best: the search, a warm start,
#: a case start, a re-seed), reseeded_from (the cases the nesting closure re-seeded this row from), local_solves (over
#: all its units), local_optima (the distinct optima they found) and best_reached (how many of the solves reached the
#: best within 0.1 %). With ``[cosim]``: the walk of the best optimum (:data:`COSIM_COLUMNS`).
TABLE_COLUMNS: tuple[str, ...] = (
    "study",
    "gait",
    "case",
    "thesis_case",
    "objective",
    "speed",
    "status",
    "reason",
    "best_start",
    "starts",
    "optimal_starts",
    *CRITERIA,
    "objective_value",
    "d",
    "T",
    "T_ds",
    "K",
    "beta",
    "beta_deg",
    "foot_impulse_x",
    "foot_impulse_y",
    "foot_impulse_moment",
    "knee_impulse",
    "converged",
    "iterations",
    "max_violation",
    "worst_constraint",
    "saving_criterion",
    "reference_value",
    "saving_pct",
    "beaten_by_nested",
    "cheaper_elsewhere",
    "best_from",
    "reseeded_from",
    "local_solves",
    "local_optima",
    "best_reached",
)
#: Co-simulation columns (present when the study has ``[cosim]``): cosim_status (completed, a fall …,
#: not_walked, error), cosim_reason, cosim_steps, cosim_distance_m, cosim_E_el_J (electrical energy of
#: the six actuators), cosim_E_mech_J, cosim_E_loss_J, cosim_E_stored_delta_J, cosim_E_unmet_J (motoring
#: work demanded but not delivered), cosim_energy_per_metre (J/m), cosim_last_step_energy_per_metre (J/m: the
#: last complete step alone, the walk's steady state once the start has settled, e.g. once an IEHA accumulator
#: has filled, :func:`cosim.energy.step_table`), cosim_cost_of_transport,
#: cosim_tracking_error_max_rad, cosim_balance_residual (whole robot, relative), cosim_E_impact_J
#: (kinetic energy lost in the impacts), cosim_E_spring_switch_J (spring energy gained at the leg exchanges,
#: :func:`cosim.energy.robot_balance`), cosim_E_friction_J (lost by a rear toe that slid on the ground,
#: ``CoSimSettings.rear_toe_sliding``; 0 without a slide), cosim_criterion (the criterion the walk is compared with,
#: :data:`COSIM_COMPARISON`), cosim_criterion_value (its value, J/m) and cosim_vs_criterion_pct =
#: 100 (E/m co-simulated − criterion) / criterion. A walk that stopped also has (:mod:`cosim.diagnosis`) the largest
#: torque error of an FMU joint in the 20 ms before the stop: cosim_shortfall_joint, cosim_shortfall_demand_Nm,
#: cosim_shortfall_delivered_Nm, cosim_shortfall_t_s and cosim_shortfall_unmet_J (motoring work asked for and not
#: delivered in that window); and cosim_ideal_status, cosim_ideal_reason: the same walk with the ideal actuator at
#: every joint (completed: the stop is the actuators').
COSIM_COLUMNS: tuple[str, ...] = (
    "cosim_status",
    "cosim_reason",
    "cosim_steps",
    "cosim_distance_m",
    "cosim_E_el_J",
    "cosim_E_mech_J",
    "cosim_E_loss_J",
    "cosim_E_stored_delta_J",
    "cosim_E_unmet_J",
    "cosim_energy_per_metre",
    "cosim_last_step_energy_per_metre",
    "cosim_cost_of_transport",
    "cosim_tracking_error_max_rad",
    "cosim_balance_residual",
    "cosim_E_impact_J",
    "cosim_E_spring_switch_J",
    "cosim_E_friction_J",
    "cosim_criterion",
    "cosim_criterion_value",
    "cosim_vs_criterion_pct",
    "cosim_shortfall_joint",
    "cosim_shortfall_demand_Nm",
    "cosim_shortfall_delivered_Nm",
    "cosim_shortfall_t_s",
    "cosim_shortfall_unmet_J",
    "cosim_ideal_status",
    "cosim_ideal_reason",
)
#: The criterion (J/m) a walk's measured electrical energy per metre is set beside, by the case's
#: objective: one actuator per physical joint measures the physical versions (model.md §6).
COSIM_COMPARISON = {
    "torque": "energy",
    "energy": "energy",
    "hydraulic": "hydraulic_physical",
    "storage": "storage_physical",
}
#: A walk whose energy per metre differs from its criterion by more than this (%) is explained in the report.
COSIM_DISAGREEMENT_PCT = 10.0
#: Figure files (PNG) every report has; per-case stick, joint and reaction figures are added.
FIGURE_FILES: tuple[str, ...] = ("criterion_vs_speed.png", "saving_vs_speed.png", "step_vs_speed.png")
CRITERION_LABELS = {
    "torque": "C_Γ (N²·m·s)",
    "energy": "C_E (J/m)",
    "hydraulic": "C_hex (J/m)",
    "storage": "C_s (J/m)",
    "hydraulic_physical": "C_hex physical (J/m)",
    "storage_physical": "C_s physical (J/m)",
    "cost_of_transport": "cost of transport (–)",
    "objective": "each case's own objective criterion",
}


def saving_column(criterion: str) -> str:
    """The table column savings are computed on: a criterion, or each case's own objective value."""
    return "objective_value" if criterion == "objective" else criterion


def write_manifest(
    spec: StudySpec, out: Path, records: list[UnitRecord], run: dict | None = None, closure: dict | None = None
) -> Path:
    """Record which stored units make up the study as last run (``report DIR`` reads it), how the
    last run went (``run``: workers, wall time, units computed and reused) and its nesting closure
    (``closure``: :attr:`studies.study.runner.RunSummary.closure`)."""
    previous = json.loads((out / MANIFEST).read_text()).get("run", {}) if (out / MANIFEST).is_file() else {}
    if run is not None and not run.get("computed") and previous.get("computed"):
        run = {**previous, "later_runs_reused_everything": True}  # keep the run that did the work
    data = {
        "study": spec.name,
        "study_file": str(spec.path.resolve()),
        "study_text": spec.path.read_text(encoding="utf-8"),
        "variant": spec.variant,
        "units": [str(r.path.relative_to(out)) for r in records],
        "run": run or {},
        "nesting_closure": closure,
    }
    path = out / MANIFEST
    tmp = out / (MANIFEST + ".tmp")
    tmp.write_text(json.dumps(data, indent=2))
    os.replace(tmp, path)
    return path


def read_manifest(out: Path) -> tuple[StudySpec, list[UnitRecord]]:
    """The study and its unit records from ``out/manifest.json``."""
    path = out / MANIFEST
    if not path.is_file():
        raise ValueError(f"{out}: no {MANIFEST}; run `hydroid study run FILE --out {out}` first")
    data = json.loads(path.read_text())
    copy = out / "study.toml"
    tmp = out / "study.toml.tmp"
    tmp.write_text(data["study_text"], encoding="utf-8")
    os.replace(tmp, copy)
    spec = load_study(copy)
    if data.get("variant", "full") == "reduced":
        spec = spec.reduced()
    store = ResultStore(out)
    records = []
    for rel in data["units"]:
        rec = store._read(out / rel)
        if rec is None:
            raise ValueError(f"{out / rel}: unit listed in {MANIFEST} is missing from the store")
        records.append(rec)
    return spec, records


def _impulses(impact: dict[str, float]) -> dict[str, float]:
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
    """How a row's best unit started (the unit kinds of :mod:`studies.study.runner`)."""
    start = record.key.start
    if start == RESEED_START:
        return f"re-seeded from {record.inputs.get('reseeded_from', {}).get('case', '?')}"
    if start == -4:
        return f"case start from {spec.cases[record.key.case].start_from}"
    if start == -2:
        return "warm start from the previous speed"
    if start == -3:
        return "warm start from the next speed"
    return "search" if start == 0 else f"start {start}"


def _search_columns(records: list[UnitRecord], best_value: float) -> dict:
    """local_solves, local_optima and best_reached over every unit of a row (:mod:`studies.gait.search`)."""
    from studies.gait.search import SAME_STEP_LENGTH, SAME_VALUE_RTOL

    solves, merged = 0, []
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


def study_table(spec: StudySpec, records: list[UnitRecord]) -> tuple[pd.DataFrame, dict[tuple[str, float], GaitResult]]:
    """The tidy table, and the best :class:`GaitResult` per (case, speed) for the figures."""
    groups: dict[tuple[str, float], list[UnitRecord]] = {}
    walks: dict[tuple[str, float], UnitRecord] = {}
    for r in records:
        if r.key.start == COSIM_START:
            walks[(r.key.case, r.key.speed)] = r
        else:
            groups.setdefault((r.key.case, r.key.speed), []).append(r)
    columns = list(TABLE_COLUMNS) + (list(COSIM_COLUMNS) if spec.cosim is not None else [])
    rows, best_results = [], {}
    projected: dict[tuple[str, float], list[tuple[str, float]]] = {}
    for label in spec.cases:
        case = spec.cases[label]
        for speed in spec.speeds:
            recs = groups.get((label, speed), [])
            ok = [r for r in recs if r.status in GAIT_STATUSES]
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
                reseeded_from=", ".join(
                    sorted({r.inputs["reseeded_from"]["case"] for r in recs if "reseeded_from" in r.inputs})
                ),
            )
            for r in recs:
                point = r.inputs.get("start_point")
                if point and point.get("feasible") and "reseeded_from" in r.inputs:
                    projected.setdefault((label, speed), []).append(
                        (r.inputs["reseeded_from"]["case"], float(point["objective_value"]))
                    )
            # A failed row reports its search unit (start 0) before the warm and case starts.
            best = best_record(recs) if ok else min(recs, key=lambda r: (r.key.start < 0, -r.key.start), default=None)
            if best is not None:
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
                is_gait = best.status in GAIT_STATUSES
                check = recheck_result(result) if result is not None and is_gait else None
                if check is not None and not check.ok:
                    row["status"], row["reason"] = RECHECK_FAILED, check.reason
                    row["max_violation"], row["worst_constraint"] = check.max_violation, check.worst_constraint
                elif result is not None and is_gait:
                    best_results[(label, speed)] = result
                    row.update({c: result.criteria.get(c, math.nan) for c in CRITERIA})
                    row["objective_value"] = result.criteria.get(case.objective, math.nan)
                    row["d"], row["T"] = result.step_length, result.step_time
                    if result.double_support_time is not None:
                        row["T_ds"] = result.double_support_time
                    options = case.options(knee_angle=result.knee_lock_angle if case.knee_angle_from else None)
                    row["K"] = _stiffness(result) if options.has_springs else math.nan
                    if result.knee_lock_angle is not None:
                        row["beta"] = result.knee_lock_angle
                        row["beta_deg"] = math.degrees(result.knee_lock_angle)
                    row.update(_impulses(result.impact))
                    row.update(_search_columns(recs, float(row["objective_value"])))
            else:
                row["status"] = "missing"
            if spec.cosim is not None:
                row.update(_walk_columns(walks.get((label, speed)), case.objective, row))
            rows.append(row)
    table = pd.DataFrame(rows, columns=columns)
    column = saving_column(spec.saving_criterion)
    ref = table[table["case"] == spec.reference].set_index("speed")[column]
    table["reference_value"] = table["speed"].map(ref).astype(float)
    value = table[column].astype(float)
    table["saving_pct"] = 100.0 * (table["reference_value"] - value) / table["reference_value"]
    table["beaten_by_nested"] = beaten_by_nested(spec, table)
    table["cheaper_elsewhere"] = cheaper_elsewhere(table, projected)
    for col in (
        "best_start",
        "starts",
        "optimal_starts",
        "iterations",
        "gait",
        "local_solves",
        "local_optima",
        "best_reached",
    ):
        table[col] = table[col].astype("Int64")
    table["converged"] = table["converged"].astype("boolean")
    return table, best_results


def _stiffness(result: GaitResult) -> float:
    """The optimised K of a spring case: the largest engaged stiffness in any phase (gait 3's mode 6 engages its
    spring in double support only)."""
    return max([*result.springs, *(result.springs_double_support or [])])


def _walk_columns(walk: UnitRecord | None, objective: str, row: dict) -> dict:
    """The :data:`COSIM_COLUMNS` of one (case, speed) from its co-simulation unit."""
    out: dict = {c: math.nan for c in COSIM_COLUMNS}
    criterion = COSIM_COMPARISON[objective]
    out.update(
        cosim_criterion=criterion,
        cosim_criterion_value=row.get(criterion, math.nan),
        cosim_reason="",
        cosim_shortfall_joint="",
        cosim_ideal_status="",
        cosim_ideal_reason="",
    )
    if walk is None:
        out["cosim_status"] = "missing"
        return out
    out["cosim_status"] = walk.status
    if walk.status != "completed":
        out["cosim_reason"] = (walk.reason or "").splitlines()[0] if walk.reason else ""
    summary = walk.cosim_summary()
    if summary is None:
        return out

    def num(key: str) -> float:
        v = summary.get(key)
        return float(v) if isinstance(v, (int, float)) else math.nan

    robot = summary.get("robot") or {}
    out.update(
        cosim_steps=summary.get("steps_completed", math.nan),
        cosim_distance_m=num("distance_m"),
        cosim_E_el_J=num("E_el_J"),
        cosim_E_mech_J=num("E_mech_J"),
        cosim_E_loss_J=num("E_loss_J"),
        cosim_E_stored_delta_J=num("E_stored_delta_J"),
        cosim_E_unmet_J=sum(float(j.get("E_unmet") or 0.0) for j in summary.get("joints", [])),
        cosim_energy_per_metre=num("energy_per_metre_J_per_m"),
        cosim_last_step_energy_per_metre=num("last_step_energy_per_metre_J_per_m"),
        cosim_cost_of_transport=num("cost_of_transport"),
        cosim_tracking_error_max_rad=num("tracking_error_max_rad"),
        cosim_balance_residual=float(robot.get("residual_rel", math.nan) or math.nan),
        cosim_E_impact_J=float(robot.get("E_impact_loss", math.nan) or math.nan),
        cosim_E_spring_switch_J=float(robot.get("E_spring_switch", 0.0) or 0.0),
        cosim_E_friction_J=-float(robot.get("W_friction", 0.0) or 0.0),
    )
    if shortfall := summary.get("torque_shortfall"):
        out.update(
            cosim_shortfall_joint=shortfall["joint"],
            cosim_shortfall_demand_Nm=float(shortfall["demand"]),
            cosim_shortfall_delivered_Nm=float(shortfall["delivered"]),
            cosim_shortfall_t_s=float(shortfall["t"]),
            cosim_shortfall_unmet_J=float(shortfall["unmet_J"]),
        )
    if ideal := summary.get(IDEAL_WALK):
        said = "" if ideal["status"] == "completed" else (ideal.get("reason") or "")
        out.update(cosim_ideal_status=ideal["status"], cosim_ideal_reason=said)
    if walk.status == "completed" and (problem := balance_failure(summary)):
        # the co-simulation's physics check (issue #9): a walk whose balances do not close is not reported
        out.update(cosim_status=RECHECK_FAILED, cosim_reason=problem)
        return out
    ref = out["cosim_criterion_value"]
    if walk.status == "completed" and isinstance(ref, float) and math.isfinite(ref) and ref != 0:
        out["cosim_vs_criterion_pct"] = 100.0 * (out["cosim_energy_per_metre"] - ref) / ref
    return out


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


# ------------------------------------------------------------------------------------------ figures
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> str:
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=90, bbox_inches="tight")
    os.replace(tmp, path)
    _plt().close(fig)
    return path.name


def _per_case(ax, table: pd.DataFrame, column: str, ylabel: str) -> None:
    for label, df in table.groupby("case", sort=False):
        ax.plot(df["speed"], df[column], "o-", label=str(label))
    ax.set_xlabel("speed v (m/s)")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    values = table[column].to_numpy(dtype=float)
    values = values[np.isfinite(values)]
    if values.size and values.min() > 0 and values.max() / values.min() > 100:
        ax.set_yscale("log")  # criteria spanning decades (e.g. gaits compared)
    if ax.get_lines():
        ax.legend(fontsize=8)


def figures(spec: StudySpec, table: pd.DataFrame, best: dict, out: Path, records: list[UnitRecord] = ()) -> list[str]:
    """Write every figure into ``out/figures``; returns their file names (relative to ``figures/``)."""
    plt = _plt()
    fig_dir = out / FIGURES
    fig_dir.mkdir(parents=True, exist_ok=True)
    names = []

    crits = ["torque", "energy", "hydraulic", "storage"]
    fig, axes = plt.subplots(2, 2, figsize=(10, 7))
    for ax, c in zip(axes.ravel(), crits, strict=True):
        _per_case(ax, table, c, CRITERION_LABELS[c])
    gaits = sorted({c.gait for c in spec.cases.values()})
    fig.suptitle(f"{spec.name}: criteria vs speed (gait {', '.join(map(str, gaits))})")
    names.append(_save(fig, fig_dir / "criterion_vs_speed.png"))

    fig, ax = plt.subplots(figsize=(6, 4))
    _per_case(ax, table[table["case"] != spec.reference], "saving_pct", f"saving vs {spec.reference} (%)")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_title(f"saving in {CRITERION_LABELS[spec.saving_criterion]}")
    names.append(_save(fig, fig_dir / "saving_vs_speed.png"))

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    _per_case(axes[0], table, "d", "step length d (m)")
    _per_case(axes[1], table, "T", "step time T (s)")
    names.append(_save(fig, fig_dir / "step_vs_speed.png"))

    varying = [(c, lab) for c, lab in (("K", "K (N·m/rad)"), ("beta_deg", "β (°)")) if table[c].notna().any()]
    if varying:
        fig, axes = plt.subplots(1, len(varying), figsize=(5 * len(varying), 4), squeeze=False)
        for ax, (c, lab) in zip(axes[0], varying, strict=True):
            _per_case(ax, table[table[c].notna()], c, lab)
        names.append(_save(fig, fig_dir / "k_beta_vs_speed.png"))
    if table["T_ds"].notna().any():
        fig, ax = plt.subplots(figsize=(6, 4))
        _per_case(ax, table, "T_ds", "double support T_ds (s)")
        names.append(_save(fig, fig_dir / "t_ds_vs_speed.png"))
    if spec.cosim is not None and table["cosim_energy_per_metre"].notna().any():
        names.append(_cosim_figure(spec, table, fig_dir / "cosim_energy.png"))
        walked = _walk_tables(spec, records, _stick_speed(spec, best))
        if walked:
            names.append(_working_mode_figure(walked, fig_dir / "cosim_working_modes.png"))

    speed = _stick_speed(spec, best)
    if speed is None:
        return names
    from multibody import Biped

    biped = Biped()
    for label in spec.cases:
        result = best.get((label, speed))
        if result is None or result.trajectory.empty:
            continue
        tag = f"{label}_v{speed:g}"
        names.append(_stick(biped, result, fig_dir / f"stick_{tag}.png", f"{label}, v = {speed:g} m/s"))
        names.append(_joints(result, fig_dir / f"joints_{tag}.png", f"{label}, v = {speed:g} m/s"))
        names.append(_reactions(result, fig_dir / f"reactions_{tag}.png", f"{label}, v = {speed:g} m/s"))
    return names


def _cosim_figure(spec: StudySpec, table: pd.DataFrame, path: Path) -> str:
    """Measured energy per metre beside the criterion it estimates, per case over speed."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for k, (label, df) in enumerate(table.groupby("case", sort=False)):
        color = f"C{k % 10}"
        ax.plot(df["speed"], df["cosim_energy_per_metre"], "o-", color=color, label=f"{label}: co-simulated")
        crit = df["cosim_criterion"].iloc[0]
        ax.plot(df["speed"], df["cosim_criterion_value"], "s--", color=color, alpha=0.6, label=f"{label}: {crit}")
    ax.set_xlabel("speed v (m/s)")
    ax.set_ylabel("energy per metre (J/m)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(f"{spec.name}: co-simulation ({spec.cosim.label}) against the criterion")
    return _save(fig, path)


def _walk_tables(spec: StudySpec, records, speed: float | None) -> dict[str, pd.DataFrame]:
    """The per-joint × working-mode tables of the completed walks at ``speed``, by case."""
    out = {}
    for r in records:
        if r.key.start != COSIM_START or r.status != "completed" or speed is None:
            continue
        if not math.isclose(r.key.speed, speed):
            continue
        path = r.path / "energy_joints.csv"
        if path.is_file():
            out[r.key.case] = pd.read_csv(path)
    return {label: out[label] for label in spec.cases if label in out}


def _working_mode_figure(tables: dict[str, pd.DataFrame], path: Path) -> str:
    """Electrical energy, stored and re-used energy and losses per working mode and case (one speed)."""
    plt = _plt()
    fig, axes = plt.subplots(1, len(tables), figsize=(5 * len(tables), 4.5), squeeze=False, sharey=True)
    for ax, (label, t) in zip(axes[0], tables.items(), strict=True):
        per_mode = t.groupby("working_mode")[["E_el", "W_pos", "E_stored_in", "E_reused", "E_loss"]].sum()
        x = np.arange(len(per_mode))
        for i, col in enumerate(per_mode.columns):
            ax.bar(x + (i - 2) * 0.16, per_mode[col], 0.16, label=col)
        ax.set_xticks(x, per_mode.index)
        ax.set_title(label)
        ax.grid(alpha=0.3, axis="y")
    axes[0][0].set_ylabel("J over the walk")
    axes[0][0].legend(fontsize=7)
    fig.suptitle("co-simulated energy per working mode (all joints)")
    return _save(fig, path)


def _stick_speed(spec: StudySpec, best: dict) -> float | None:
    if spec.stick_speed is not None:
        return min(spec.speeds, key=lambda v: abs(v - spec.stick_speed))
    have = sorted({v for (_, v) in best})
    if not have:
        return None
    return have[len(have) // 2]


def _stick_positions(biped, rows: pd.DataFrame) -> dict[str, np.ndarray]:
    """Points of the sampled rows in the single-support frame (origin on the ground below the stance ankle).

    Gait 3's double-support rows rotate the front foot on its heel (q_p1): they use the double-support
    chain, rooted at heel 1, which lies at x = −l_p in that frame.
    """
    single = biped.positions(rows[["q_p2", "q1", "q2", "q3", "q4", "q5"]].to_numpy(float), "single")
    if "phase" not in rows or "q_p1" not in rows:
        return single
    double = rows["phase"].to_numpy() == "double"
    if not double.any():
        return single
    angles = rows.loc[double, ["q_p1", "q_p2", "q1", "q2", "q3", "q4", "q5"]].to_numpy(float)
    offset = np.array([-biped.params.l_p, 0.0])
    for name, xy in biped.positions(angles, "double").items():
        single[name] = single[name].copy()
        single[name][double] = xy + offset
    return single


def _stick(biped, result: GaitResult, path: Path, title: str) -> str:
    plt = _plt()
    traj = result.trajectory
    idx = np.linspace(0, len(traj) - 1, 9).round().astype(int)
    pos = _stick_positions(biped, traj.iloc[idx])
    fig, ax = plt.subplots(figsize=(8, 4.5))
    cmap = plt.get_cmap("viridis")
    chains = [
        ("toe1", "heel1", "ankle1", "toe1"),
        ("ankle1", "knee1", "hip"),
        ("hip", "knee2", "ankle2"),
        ("toe2", "heel2", "ankle2", "toe2"),
    ]
    for k in range(len(idx)):
        color = cmap(k / max(len(idx) - 1, 1))
        for chain in chains:
            xy = np.array([pos[p][k] for p in chain])
            ax.plot(xy[:, 0], xy[:, 1], "-", color=color, lw=1.5)
        hip, g5 = pos["hip"][k], pos["G5"][k]
        top = hip + 2.0 * (g5 - hip)
        ax.plot([hip[0], top[0]], [hip[1], top[1]], "-", color=color, lw=2.5)
    cog = traj[["cog_x", "cog_y"]].to_numpy()
    ax.plot(cog[:, 0], cog[:, 1], "r--", lw=1, label="CoG")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"one step, {title} (d = {result.step_length:.3f} m, T = {result.step_time:.3f} s)")
    ax.legend(fontsize=8)
    return _save(fig, path)


def _joints(result: GaitResult, path: Path, title: str) -> str:
    plt = _plt()
    traj = result.trajectory
    t = traj["t"].to_numpy()
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for prefix, ax, ylabel in (
        ("theta_", axes[0], "θ (rad)"),
        ("dtheta_", axes[1], "θ̇ (rad/s)"),
        ("torque_", axes[2], "Γ (N·m)"),
    ):
        for i in range(1, 7):
            ax.plot(t, traj[f"{prefix}{i}"], label=f"joint {i}")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    if "knee_lock_torque" in traj and np.any(traj["knee_lock_torque"].to_numpy() != 0):
        axes[2].plot(t, traj["knee_lock_torque"], "k--", label="knee lock")
    axes[0].legend(fontsize=7, ncol=4)
    axes[2].legend(fontsize=7, ncol=4)
    axes[2].set_xlabel("t (s)")
    axes[0].set_title(f"joint angles, velocities and torques, {title}")
    return _save(fig, path)


def _reactions(result: GaitResult, path: Path, title: str) -> str:
    plt = _plt()
    traj = result.trajectory
    t = traj["t"].to_numpy()
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    axes[0].plot(t, traj["R1x"], label="R1x")
    axes[0].plot(t, traj["R1y"], label="R1y")
    axes[0].set_ylabel("reaction (N)")
    axes[1].plot(t, traj["zmp"], label="ZMP")
    axes[1].set_ylabel("ZMP (m)")
    axes[2].plot(t, traj["cog_x"], label="CoG x")
    axes[2].plot(t, traj["cog_y"], label="CoG y")
    axes[2].set_ylabel("CoG (m)")
    axes[2].set_xlabel("t (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_title(f"ground reaction, ZMP and CoG, {title}")
    return _save(fig, path)


# ------------------------------------------------------------------------------------------ report.md
def _fmt(value: object, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)) or value is pd.NA:
        return "–"
    if isinstance(value, float):
        return f"{value:.{digits}g}" if abs(value) >= 1e4 or abs(value) < 1e-3 else f"{value:.{digits}f}"
    return str(value)


def _fmt_count(value: object) -> str:
    """A count that pandas may hold as a float (a column with missing values): ``2``, not ``2.000``."""
    if isinstance(value, float) and math.isfinite(value) and value.is_integer():
        return str(int(value))
    return _fmt(value)


def write_report(spec: StudySpec, records: list[UnitRecord], out: str | Path) -> Path:
    """Write table.csv, table.parquet, units.csv, the figures and report.md under ``out``; returns report.md."""
    out = Path(out)
    table, best = study_table(spec, records)
    _atomic_df(table, out / TABLE_CSV, "csv")
    _atomic_df(table, out / TABLE_PARQUET, "parquet")
    _atomic_df(units_table(records), out / UNITS_CSV, "csv")
    names = figures(spec, table, best, out, records)
    crit = spec.saving_criterion
    crit_column = saving_column(crit)
    opt = [r for r in records if r.key.start != COSIM_START]
    walks = [r for r in records if r.key.start == COSIM_START]
    gaits = ", ".join(str(g) for g in sorted({c.gait for c in spec.cases.values()}))
    lines = [
        f"# Study {spec.name}" + (f": {spec.title}" if spec.title else ""),
        "",
        f"Gait {gaits}; speeds {', '.join(f'{v:g}' for v in spec.speeds)} m/s; reference case {spec.reference}; "
        f"savings in {CRITERION_LABELS[crit]}. Study file: `{spec.path.name}`"
        + (" (its reduced variant)." if spec.variant == "reduced" else "."),
        "",
        _search_line(spec, _closure(out)),
        "",
        f"{len(opt)} optimisation units, {sum(r.status in GAIT_STATUSES for r in opt)} found a gait"
        + (f"; {len(walks)} walks, {sum(r.status == 'completed' for r in walks)} completed" if walks else "")
        + ". "
        f"Full table: `{TABLE_CSV}` / `{TABLE_PARQUET}`; every unit: `{UNITS_CSV}`.",
        "",
        f"| case | v (m/s) | status | objective | {'its value' if crit == 'objective' else crit} | saving (%) "
        "| d (m) | T (s) | β (°) | K (N·m/rad) |",
        "|---|---:|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for row in table.itertuples(index=False):
        lines.append(
            f"| {row.case} | {row.speed:g} | {row.status} | {row.objective} | {_fmt(getattr(row, crit_column))} | "
            f"{_fmt(row.saving_pct, 1)} | {_fmt(row.d)} | {_fmt(row.T)} | {_fmt(row.beta_deg, 2)} | {_fmt(row.K, 1)} |"
        )
    failed = table[table["status"] != "optimal"]
    if len(failed):
        lines += ["", "Not optimal:", ""]
        lines += [f"- {r.case} at {r.speed:g} m/s: {r.status}: {r.reason}" for r in failed.itertuples(index=False)]
    lines += _certainty_section(table)
    lines += _nesting_section(table)
    if spec.cosim is not None:
        lines += _cosim_section(spec, table, walks)
    if spec.k_sweep is not None:
        sweep, sweep_figs = k_sweep(spec, best, out)
        names += sweep_figs
        lines += _k_sweep_section(spec, sweep)
    lines += ["", "## Figures", ""]
    lines += [f"![{n}]({FIGURES}/{n})" for n in names]
    lines.append("")
    path = out / REPORT_MD
    tmp = out / (REPORT_MD + ".tmp")
    tmp.write_text("\n".join(lines), encoding="utf-8")
    os.replace(tmp, path)
    return path


def _closure(out: Path) -> dict | None:
    """The nesting closure of the study's last run, from its manifest (None: not recorded, or turned off)."""
    path = out / MANIFEST
    if not path.is_file():
        return None
    return json.loads(path.read_text()).get("nesting_closure")


def _search_line(spec: StudySpec, closure: dict | None) -> str:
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


def _certainty_section(table: pd.DataFrame) -> list[str]:
    """How sure each optimum is: how many local solves reached it, and the rows found by one solve only."""
    ok = table[(table["status"] == "optimal") & table["best_reached"].notna()]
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
            f"- {r.case} at {r.speed:g} m/s: {_fmt(r.objective_value)}, found by: {r.best_from}; "
            f"{_fmt_count(r.local_optima)} distinct optima in {_fmt_count(r.local_solves)} solves"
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


def _nesting_section(table: pd.DataFrame) -> list[str]:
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
        others = ", ".join(f"{c} {_fmt(value[(c, r.speed)])}" for c in r.beaten_by_nested.split(", "))
        own = _fmt(r.objective_value) if r.status == "optimal" else f"{r.status}, no optimum"
        lines.append(f"- {r.case} at {r.speed:g} m/s: {own} ({r.objective}), above {others}")
    return lines


def k_sweep(spec: StudySpec, best: dict, out: Path) -> tuple[pd.DataFrame, list[str]]:
    """Gait 3's preliminary study (§5.5) on the stored basic optima: ``k_sweep.csv`` and one figure per joint.

    Every (speed, joint, mode, K) re-evaluates the best case-A optimum at that speed with the spring
    engaged as the mode's table says (:func:`studies.gait.optimize.stiffness_sweep`), without
    re-optimising. A speed without a basic optimum has rows with status ``no_basic_optimum``.
    """
    from studies.gait.optimize import stiffness_sweep

    ks = spec.k_sweep
    assert ks is not None
    frames = []
    for speed in ks.speeds:
        at = min(spec.speeds, key=lambda v: abs(v - speed))
        basic = best.get((ks.case, at))
        for joint in ks.joints:
            if basic is None:
                rows = [{"mode": m, "joint": joint, "K": k} for m in ks.modes for k in ks.stiffnesses]
                df = pd.DataFrame(rows).assign(status="no_basic_optimum")
            else:
                df = stiffness_sweep(basic, joint, list(ks.stiffnesses), modes=ks.modes).assign(status="evaluated")
            frames.append(df.assign(speed=at))
    sweep = pd.concat(frames, ignore_index=True)
    _atomic_df(sweep, out / K_SWEEP_CSV, "csv")
    plt = _plt()
    names = []
    crit = spec.cases[ks.case].objective
    for joint in ks.joints:
        part = sweep[(sweep["joint"] == joint) & (sweep["status"] == "evaluated")]
        if part.empty:
            continue
        speeds = sorted(part["speed"].unique())
        fig, axes = plt.subplots(1, len(speeds), figsize=(5 * len(speeds), 4), squeeze=False)
        for ax, v in zip(axes[0], speeds, strict=True):
            for mode, df in part[part["speed"] == v].groupby("mode"):
                ax.plot(df["K"], df[crit], "o-", ms=3, label=f"mode {mode}")
                bad = df[~df["feasible"].astype(bool)]
                ax.plot(bad["K"], bad[crit], "kx", ms=6)
            ax.set_title(f"{joint}, v = {v:g} m/s (x: a constraint fails)")
            ax.set_xlabel("K (N·m/rad)")
            ax.grid(alpha=0.3)
        axes[0][0].set_ylabel(CRITERION_LABELS[crit])
        axes[0][0].legend(fontsize=7)
        names.append(_save(fig, out / FIGURES / f"k_sweep_{joint}.png"))
    return sweep, names


def _k_sweep_section(spec: StudySpec, sweep: pd.DataFrame) -> list[str]:
    """report.md: the best mode and K per joint and speed of the preliminary study."""
    ks = spec.k_sweep
    assert ks is not None
    crit = spec.cases[ks.case].objective
    lines = [
        "",
        "## Preliminary study: springs on the basic optimum (§5.5)",
        "",
        f"The best case-{ks.case} optimum re-evaluated with K in {list(ks.stiffnesses)} N·m/rad for modes "
        f"{list(ks.modes)}, not re-optimised (`{K_SWEEP_CSV}`). Criterion {CRITERION_LABELS[crit]}; "
        "the best K among those where every constraint still holds.",
        "",
        f"| joint | v (m/s) | K = 0 | best mode | best K | {crit} | saving (%) |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for (joint, speed), df in sweep.groupby(["joint", "speed"], sort=False):
        if (df["status"] != "evaluated").all():
            lines.append(f"| {joint} | {speed:g} | – | – | – | – | no basic optimum at this speed |")
            continue
        base = df[df["K"] == 0.0][crit]
        ok = df[df["feasible"].astype(bool)]
        base_v = float(base.iloc[0]) if len(base) else math.nan
        if ok.empty:
            lines.append(f"| {joint} | {speed:g} | {_fmt(base_v)} | – | – | – | every K violates a constraint |")
            continue
        b = ok.loc[ok[crit].idxmin()]
        saving = 100.0 * (base_v - b[crit]) / base_v if math.isfinite(base_v) and base_v else math.nan
        lines.append(
            f"| {joint} | {speed:g} | {_fmt(base_v)} | {int(b['mode'])} | {_fmt(float(b['K']), 1)} | "
            f"{_fmt(float(b[crit]))} | {_fmt(saving, 1)} |"
        )
    return lines


def _stop_diagnosis(spec: StudySpec, row) -> str:
    """``"; largest actuator torque error …; with the ideal actuator at every joint: …"`` for a stopped walk's report
    line (:mod:`cosim.diagnosis`), empty where the walk has neither."""
    assert spec.cosim is not None
    text = ""
    if isinstance(row.cosim_shortfall_joint, str) and row.cosim_shortfall_joint:
        shortfall = TorqueShortfall(
            row.cosim_shortfall_joint,
            spec.cosim.actuator_spec().name_for(JOINT_KIND[row.cosim_shortfall_joint]),
            row.cosim_shortfall_t_s,
            row.cosim_shortfall_demand_Nm,
            row.cosim_shortfall_delivered_Nm,
            row.cosim_shortfall_unmet_J,
            STOP_WINDOW,
        )
        text += f"; {shortfall.describe()}"
    if isinstance(row.cosim_ideal_status, str) and row.cosim_ideal_status:
        said = row.cosim_ideal_status
        if said != "completed":
            said += f" ({row.cosim_ideal_reason})"
        text += f"; with the ideal actuator at every joint: {said}"
    return text


def _cosim_section(spec: StudySpec, table: pd.DataFrame, walks: list[UnitRecord]) -> list[str]:
    """report.md: each best optimum walked with the study's actuator, beside the criterion it estimates."""
    assert spec.cosim is not None
    lines = [
        "",
        f"## Co-simulation ({spec.cosim.label}, {spec.cosim.steps} steps, h = {spec.cosim.h:g} s)",
        "",
        "Each (case, speed)'s best optimum walked by the Exudyn biped with one actuator per physical joint. "
        "E/m: measured electrical energy per metre; last step: the same over the walk's last step alone (its "
        "steady state once the start has settled, e.g. once an IEHA accumulator has filled); the criterion is "
        "the optimiser's estimate of the same quantity; Δ = 100 (E/m − criterion) / criterion. E/m is given for "
        "completed walks only (the table's cosim columns keep what a stopped walk measured).",
        "",
        "| case | v (m/s) | walk | steps | E/m (J/m) | last step (J/m) | criterion | value (J/m) | Δ (%) "
        "| tracking (rad) | balance |",
        "|---|---:|---|---:|---:|---:|---|---:|---:|---:|---:|",
    ]
    for row in table.itertuples(index=False):
        lines.append(
            f"| {row.case} | {row.speed:g} | {row.cosim_status} | {_fmt_count(row.cosim_steps)} | "
            f"{_fmt(row.cosim_energy_per_metre if row.cosim_status == 'completed' else math.nan)} | "
            f"{_fmt(row.cosim_last_step_energy_per_metre if row.cosim_status == 'completed' else math.nan)} | "
            f"{row.cosim_criterion} | {_fmt(row.cosim_criterion_value)} | "
            f"{_fmt(row.cosim_vs_criterion_pct, 1)} | {_fmt(row.cosim_tracking_error_max_rad)} | "
            f"{_fmt(row.cosim_balance_residual)} |"
        )
    slid = table[table["cosim_E_friction_J"].fillna(0.0) != 0.0]
    if len(slid):
        lines += [
            "",
            f"A rear toe or heel slid on the ground in {len(slid)} walks (`CoSimSettings.rear_toe_sliding`): a held "
            "toe or heel whose reaction left the friction cone (or that the ground could neither hold nor let go) "
            "slides with Coulomb friction until it stops or lets go. Its friction "
            f"loss (column `cosim_E_friction_J`) is at most {_fmt(slid['cosim_E_friction_J'].max())} J, against "
            f"{_fmt(slid['cosim_E_el_J'].min())} J and more of electrical energy in those walks.",
        ]
    stopped = table[table["cosim_status"] != "completed"]
    if len(stopped):
        lines += ["", "Walks that did not complete:", ""]
        lines += [
            f"- {r.case} at {r.speed:g} m/s: {r.cosim_status}: {r.cosim_reason}{_stop_diagnosis(spec, r)}"
            for r in stopped.itertuples(index=False)
        ]
        compared = stopped[stopped["cosim_ideal_status"].fillna("") != ""]
        if len(compared):
            ideal_ok = int((compared["cosim_ideal_status"] == "completed").sum())
            rest = len(compared) - ideal_ok
            text = (
                f"Of the {len(compared)} walks that stopped with an actuator FMU at some joint, {ideal_ok} "
                f"complete {spec.cosim.steps} steps with the ideal actuator (torque = demand) at every joint: those "
                "stops are the actuators', whose largest torque error before the stop is given above "
                "(`cosim.diagnosis`)."
            )
            if rest:
                text += (
                    f" The other {rest} stop{'s' if rest == 1 else ''} with ideal actuators too: there the gait or "
                    "the co-simulation is the cause."
                )
            lines += ["", text]
    by_key = {(w.key.case, w.key.speed): w for w in walks}
    far = table[table["cosim_vs_criterion_pct"].abs() > COSIM_DISAGREEMENT_PCT]
    if len(far):
        lines += ["", f"Where the walk and the criterion differ by more than {COSIM_DISAGREEMENT_PCT:g} %:", ""]
        for r in far.itertuples(index=False):
            lines.append(f"- {r.case} at {r.speed:g} m/s: {_disagreement(r, by_key.get((r.case, r.speed)))}")
    return lines


#: A walk that spends more than its criterion: the measured parts the criterion does not count, largest first,
#: are named as the reason when the largest, or the two largest together, make up this share of the excess ...
EXCESS_EXPLAINED = 0.8
#: ... or the largest alone makes up this share.
EXCESS_DOMINANT = 0.5


def _excess_parts(row, gap: float) -> list[str]:
    """The parts of a walk's excess over its criterion (``gap`` > 0, J) that the criterion does not count: the
    actuators' losses and the energy still in the IEHA accumulators at the end (charged from E_el, not yet
    re-used). The largest if it makes up :data:`EXCESS_EXPLAINED` of the gap, else the two largest if together
    they do, else the largest if it makes up :data:`EXCESS_DOMINANT`; else none."""
    parts = {
        "actuator losses the criterion does not count": row.cosim_E_loss_J,
        "energy charged into the IEHA accumulators and still there at the end (bought with E_el, not yet re-used)": (
            row.cosim_E_stored_delta_J
        ),
    }
    ranked = sorted(((v, k) for k, v in parts.items() if math.isfinite(v) and v > 0.0), reverse=True)
    if not ranked:
        return []
    (top, top_name), rest = ranked[0], ranked[1:]
    if top >= EXCESS_EXPLAINED * gap:
        return [top_name]
    if rest and top + rest[0][0] >= EXCESS_EXPLAINED * gap:
        return [top_name, rest[0][1]]
    return [top_name] if top >= EXCESS_DOMINANT * gap else []


def _disagreement(row, walk: UnitRecord | None) -> str:
    """The reason found for a walk's energy differing from its criterion: the measured parts, per metre."""
    dist = row.cosim_distance_m
    gap = (row.cosim_energy_per_metre - row.cosim_criterion_value) * dist
    parts = {"actuator losses": row.cosim_E_loss_J, "impacts": row.cosim_E_impact_J}
    if row.cosim_E_spring_switch_J:  # energy no actuator supplied: the support-leg spring engaged deflected
        parts["spring engagement at the leg exchanges"] = row.cosim_E_spring_switch_J
    stored = row.cosim_E_stored_delta_J
    if math.isfinite(stored) and abs(stored) > 1e-3 * max(abs(row.cosim_E_el_J), 1e-9):
        # E_el counts what charged the IEHA accumulators; what is still in them at the end was bought, not spent
        parts["left in the accumulators (ΔE_stored)"] = stored
    losses: dict[str, float] = {}
    if walk is not None and (walk.path / "energy_joints.csv").is_file():
        joints = pd.read_csv(walk.path / "energy_joints.csv")
        losses = {c.removeprefix("E_loss_"): float(joints[c].sum()) for c in joints.columns if c.startswith("E_loss_")}
        parts["positive work W+"] = float(joints["W_pos"].sum())
        parts["braking work |W−|"] = -float(joints["W_neg"].sum())
    text = f"{row.cosim_vs_criterion_pct:+.1f} %, Δ = {gap / dist:+.3g} J/m. Measured per metre: "
    text += ", ".join(f"{k} {v / dist:.3g}" for k, v in parts.items() if math.isfinite(v))
    if losses:
        top = sorted(losses.items(), key=lambda kv: -abs(kv[1]))[:3]
        text += " (losses: " + ", ".join(f"{k} {v / dist:.3g}" for k, v in top) + ")"
    if math.isfinite(row.cosim_tracking_error_max_rad) and row.cosim_tracking_error_max_rad > 1e-2:
        text += f"; tracking effort: the joints left the plan by up to {row.cosim_tracking_error_max_rad:.3g} rad"
    if math.isfinite(row.cosim_E_unmet_J) and row.cosim_E_unmet_J > 0:
        text += f"; {row.cosim_E_unmet_J / dist:.3g} J/m demanded but not delivered (power limit)"
    spring = row.cosim_E_spring_switch_J if math.isfinite(row.cosim_E_spring_switch_J) else 0.0
    if gap < 0 and spring >= 0.5 * -gap:
        text += (
            ". Reason: the spring engaged deflected at every leg exchange gives energy no actuator supplies "
            "(E_spring_switch), which the criterion does not see"
        )
    elif gap > 0 and (explained := _excess_parts(row, gap)):
        text += ". Reason: " + " and ".join(explained)
    elif gap > 0 and math.isfinite(row.cosim_tracking_error_max_rad) and row.cosim_tracking_error_max_rad > 1e-2:
        text += ". Reason: tracking effort"
    elif gap < 0 and parts.get("braking work |W−|", 0.0) >= 0.5 * -gap:
        text += (
            ". Reason: the criterion counts braking work as spent (C_E = ∫ Σ |Γ θ̇| dt / d, (4.15)); the drive draws"
            " little or no electrical energy while it brakes (its chopper burns, or regeneration returns, that work)"
        )
    else:
        text += ". Reason: impacts and the difference of the walked gait from the plan"
    return text + "."


def _atomic_df(df: pd.DataFrame, path: Path, kind: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    if kind == "csv":
        df.to_csv(tmp, index=False, float_format="%.17g")
    else:
        df.to_parquet(tmp, index=False)
    os.replace(tmp, path)


def report_dir(out: str | Path) -> Path:
    """``hydroid study report DIR``: rebuild the report of the study last run into ``DIR``."""
    out = Path(out)
    spec, records = read_manifest(out)
    return write_report(spec, records, out)
