"""Study reports: the tidy table (CSV + Parquet), the figures (PNG) and a one-page ``report.md``.

The table has one row per case × speed: the best start (least objective among the optimal ones).
A (case, speed) with no optimal start keeps its row, with the status and reason of its best
attempt and NaN numbers. Columns: :data:`TABLE_COLUMNS` (documented there).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pandas as pd

from studies.gait.result import GaitResult

from .spec import CRITERIA, StudySpec, load_study
from .store import ResultStore, UnitRecord

MANIFEST = "manifest.json"
TABLE_CSV = "table.csv"
TABLE_PARQUET = "table.parquet"
UNITS_CSV = "units.csv"
REPORT_MD = "report.md"
FIGURES = "figures"

#: The tidy table's columns, in order.
#: study, gait, case (label), thesis_case, objective, speed (m/s), status, reason (failed rows),
#: best_start, starts, optimal_starts; every criterion (studies.gait.criteria.Criteria: torque C_Γ,
#: energy C_E, hydraulic C_hex, storage C_s, their physical versions, cost_of_transport);
#: objective_value (the case's own criterion); d (m), T (s), T_ds (s, double support: gait 3 only,
#: else NaN), K (N·m/rad, the spring stiffness; NaN without springs), beta (rad), beta_deg; the
#: end-of-step impulses foot_impulse_x, foot_impulse_y (N·s), foot_impulse_moment (N·m·s),
#: knee_impulse (N·m·s, knee locked); converged, iterations, max_violation, worst_constraint;
#: saving_criterion, reference_value and saving_pct = 100 (C_ref − C) / C_ref against the reference
#: case at the same speed. Co-simulated energy per metre is added with the co-simulation (issue #7).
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
)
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
}


def write_manifest(spec: StudySpec, out: Path, records: list[UnitRecord]) -> Path:
    """Record which stored units make up the study as last run (``report DIR`` reads it)."""
    data = {
        "study": spec.name,
        "study_file": str(spec.path.resolve()),
        "study_text": spec.path.read_text(encoding="utf-8"),
        "units": [str(r.path.relative_to(out)) for r in records],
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


def _objective(rec: UnitRecord) -> float:
    v = rec.inputs.get("objective_value")
    return math.inf if v is None else float(v)


def study_table(spec: StudySpec, records: list[UnitRecord]) -> tuple[pd.DataFrame, dict[tuple[str, float], GaitResult]]:
    """The tidy table, and the best :class:`GaitResult` per (case, speed) for the figures."""
    groups: dict[tuple[str, float], list[UnitRecord]] = {}
    for r in records:
        groups.setdefault((r.key.case, r.key.speed), []).append(r)
    rows, best_results = [], {}
    for label in spec.cases:
        case = spec.cases[label]
        for speed in spec.speeds:
            recs = sorted(groups.get((label, speed), []), key=lambda r: r.key.start)
            ok = [r for r in recs if r.status == "optimal"]
            row: dict = {c: math.nan for c in TABLE_COLUMNS}
            row.update(
                study=spec.name,
                gait=spec.gait,
                case=label,
                thesis_case=case.case,
                objective=case.objective,
                speed=speed,
                starts=len(recs),
                optimal_starts=len(ok),
                saving_criterion=spec.saving_criterion,
                reason="",
                worst_constraint="",
            )
            if ok:
                best = min(ok, key=lambda r: (_objective(r), r.key.start))
            elif recs:
                best = recs[0]
            else:
                best = None
            if best is not None:
                row["status"] = best.status
                row["best_start"] = best.key.start
                result = best.result()
                if best.status != "optimal":
                    row["reason"] = best.reason.splitlines()[0] if best.reason else ""
                if result is not None:
                    row.update(
                        converged=result.converged,
                        iterations=result.iterations,
                        max_violation=result.max_violation,
                        worst_constraint=result.worst_constraint,
                    )
                if result is not None and best.status == "optimal":
                    best_results[(label, speed)] = result
                    row.update({c: result.criteria.get(c, math.nan) for c in CRITERIA})
                    row["objective_value"] = result.criteria.get(case.objective, math.nan)
                    row["d"], row["T"] = result.step_length, result.step_time
                    options = case.options(knee_angle=result.knee_lock_angle if case.knee_angle_from else None)
                    row["K"] = max(result.springs) if options.has_springs else math.nan
                    if result.knee_lock_angle is not None:
                        row["beta"] = result.knee_lock_angle
                        row["beta_deg"] = math.degrees(result.knee_lock_angle)
                    row.update(_impulses(result.impact))
            else:
                row["status"] = "missing"
            rows.append(row)
    table = pd.DataFrame(rows, columns=list(TABLE_COLUMNS))
    ref = table[table["case"] == spec.reference].set_index("speed")[spec.saving_criterion]
    table["reference_value"] = table["speed"].map(ref).astype(float)
    value = table[spec.saving_criterion].astype(float)
    table["saving_pct"] = 100.0 * (table["reference_value"] - value) / table["reference_value"]
    for col in ("best_start", "starts", "optimal_starts", "iterations", "gait"):
        table[col] = table[col].astype("Int64")
    table["converged"] = table["converged"].astype("boolean")
    return table, best_results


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
    fig.savefig(tmp, dpi=110, bbox_inches="tight")
    os.replace(tmp, path)
    _plt().close(fig)
    return path.name


def _per_case(ax, table: pd.DataFrame, column: str, ylabel: str) -> None:
    for label, df in table.groupby("case", sort=False):
        ax.plot(df["speed"], df[column], "o-", label=str(label))
    ax.set_xlabel("speed v (m/s)")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)


def figures(spec: StudySpec, table: pd.DataFrame, best: dict, out: Path) -> list[str]:
    """Write every figure into ``out/figures``; returns their file names (relative to ``figures/``)."""
    plt = _plt()
    fig_dir = out / FIGURES
    fig_dir.mkdir(parents=True, exist_ok=True)
    names = []

    crits = ["torque", "energy", "hydraulic", "storage"]
    fig, axes = plt.subplots(2, 2, figsize=(10, 7))
    for ax, c in zip(axes.ravel(), crits, strict=True):
        _per_case(ax, table, c, CRITERION_LABELS[c])
    fig.suptitle(f"{spec.name}: criteria vs speed (gait {spec.gait})")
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


def _stick_speed(spec: StudySpec, best: dict) -> float | None:
    if spec.stick_speed is not None:
        return min(spec.speeds, key=lambda v: abs(v - spec.stick_speed))
    have = sorted({v for (_, v) in best})
    if not have:
        return None
    return have[len(have) // 2]


def _stick(biped, result: GaitResult, path: Path, title: str) -> str:
    plt = _plt()
    traj = result.trajectory
    q = traj[["q_p2", "q1", "q2", "q3", "q4", "q5"]].to_numpy()
    idx = np.linspace(0, len(q) - 1, 9).round().astype(int)
    pos = biped.positions(q[idx], "single")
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


def write_report(spec: StudySpec, records: list[UnitRecord], out: str | Path) -> Path:
    """Write table.csv, table.parquet, units.csv, the figures and report.md under ``out``; returns report.md."""
    out = Path(out)
    table, best = study_table(spec, records)
    _atomic_df(table, out / TABLE_CSV, "csv")
    _atomic_df(table, out / TABLE_PARQUET, "parquet")
    _atomic_df(units_table(records), out / UNITS_CSV, "csv")
    names = figures(spec, table, best, out)
    crit = spec.saving_criterion
    lines = [
        f"# Study {spec.name}" + (f": {spec.title}" if spec.title else ""),
        "",
        f"Gait {spec.gait}; speeds {', '.join(f'{v:g}' for v in spec.speeds)} m/s; "
        f"{spec.starts} start(s) per case and speed (seed {spec.seed}); reference case {spec.reference}; "
        f"savings in {CRITERION_LABELS[crit]}. Study file: `{spec.path.name}`.",
        "",
        f"{len(records)} units, {sum(r.status == 'optimal' for r in records)} optimal. "
        f"Full table: `{TABLE_CSV}` / `{TABLE_PARQUET}`; every unit: `{UNITS_CSV}`.",
        "",
        f"| case | v (m/s) | status | objective | {crit} | saving (%) | d (m) | T (s) | β (°) | K (N·m/rad) |",
        "|---|---:|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for row in table.itertuples(index=False):
        lines.append(
            f"| {row.case} | {row.speed:g} | {row.status} | {row.objective} | {_fmt(getattr(row, crit))} | "
            f"{_fmt(row.saving_pct, 1)} | {_fmt(row.d)} | {_fmt(row.T)} | {_fmt(row.beta_deg, 2)} | {_fmt(row.K, 1)} |"
        )
    failed = table[table["status"] != "optimal"]
    if len(failed):
        lines += ["", "Not optimal:", ""]
        lines += [f"- {r.case} at {r.speed:g} m/s: {r.status}: {r.reason}" for r in failed.itertuples(index=False)]
    lines += ["", "## Figures", ""]
    lines += [f"![{n}]({FIGURES}/{n})" for n in names]
    lines += [
        "",
        "Co-simulation (energy per metre, energy balance per working mode): not available yet (issue #7).",
        "",
    ]
    path = out / REPORT_MD
    tmp = out / (REPORT_MD + ".tmp")
    tmp.write_text("\n".join(lines), encoding="utf-8")
    os.replace(tmp, path)
    return path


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
