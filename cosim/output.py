"""Files and summary of a co-simulated walk: CSV and Parquet tables, PNG figures, the JSON summary."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from multibody import HYDROID

from .diagnosis import torque_shortfall
from .energy import STEP_COLUMNS, joint_mode_table, robot_balance, step_table, totals
from .master import CoSimResult

TIMESERIES = "timeseries"
JOINTS = "energy_joints"
ROBOT = "energy_robot"
STEPS = "energy_steps"
SUMMARY = "summary.json"
#: The walk's FMU log messages (:func:`fmu_log`), written when there are any.
FMU_LOG = "fmu_log.csv"
PLOT_BALANCE = "energy_balance.png"
PLOT_TRACKING = "torque_tracking.png"


def off_flat_touchdowns(events: pd.DataFrame) -> int:
    """How many times the swing foot touched down on its toe or heel, off flat, and was held there to rock
    (CoSimSettings.rocking_landing): a landing that was not flat, or a scuff mid-swing."""
    if not len(events) or "kind" not in events:
        return 0
    return int(events["kind"].astype(str).str.startswith("landing_").sum())


def summarise(result: CoSimResult, extra: dict | None = None) -> tuple[dict, pd.DataFrame, dict]:
    """The JSON summary (issue #7's keys; a stopped walk's ``torque_shortfall``, :mod:`cosim.diagnosis`; then
    ``extra``), the per-joint × mode table and the whole-robot balance."""
    table = joint_mode_table(result.actuator_log, result.output_names) if len(result.actuator_log) else pd.DataFrame()
    robot = (
        robot_balance(result.timeseries, result.events)
        if len(result.timeseries)
        else robot_balance(pd.DataFrame(), pd.DataFrame())
    )
    weight = HYDROID.weight
    per_step = step_table(result.timeseries, result.completed)
    tot = totals(table, robot, result.steps_completed, result.distance_m, weight, per_step) if len(table) else {}
    frame = result.timeseries
    err = float("nan")
    if len(frame) and "theta_ref_1" in frame:
        theta = frame[[f"theta_{i}" for i in range(1, 7)]].to_numpy()
        ref = frame[[f"theta_ref_{i}" for i in range(1, 7)]].to_numpy()
        err = float(np.nanmax(np.abs(theta - ref)))
    shortfall = torque_shortfall(result)
    summary = {
        "status": result.status,
        "reason": result.reason,
        "t_status_s": result.t_status,
        "steps_completed": result.steps_completed,
        "distance_m": result.distance_m,
        "actuator": result.actuator,
        "sizing": result.settings.sizing,
        "actuator_parameters": result.settings.actuator.parameters,
        "h_s": result.settings.h,
        "start_level_m": result.start_level_m,
        "tracking_error_max_rad": err,
        "zmp_guard_steps": int((frame["zmp_guard"].fillna(0.0) != 0.0).sum()) if "zmp_guard" in frame else 0,
        "off_flat_touchdowns": off_flat_touchdowns(result.events),
        **tot,
        "robot": robot,
        "wall_time_s": result.wall_time_s,
        "real_time_factor": (result.t_status / result.wall_time_s) if result.wall_time_s > 0 else None,
        "joints": table.to_dict(orient="records"),
        "steps": per_step.to_dict(orient="records"),
        "torque_shortfall": None if shortfall is None else shortfall.as_dict(),
        "coupling": result.coupling,
        "coupling_notes": list(result.notes),
        "fmu_messages": sum(len(m) for m in result.messages.values()),
        "fmu_warnings": result.fmu_warnings,
        "fmu_log": FMU_LOG if any(result.messages.values()) else None,
        **(extra or {}),
    }
    return _finite(summary), table, robot


def fmu_log(result: CoSimResult) -> pd.DataFrame:
    """The FMUs' log messages of the walk, one row each: ``t`` (s, the step they came from; negative in the
    warm-up), ``joint``, ``status`` (OK, Warning, Error, ...) and ``message``, in time order."""
    rows = [(t, joint, status, text) for joint, kept in result.messages.items() for t, status, text in kept]
    frame = pd.DataFrame(rows, columns=["t", "joint", "status", "message"])
    return frame.sort_values("t", kind="stable").reset_index(drop=True)


def _finite(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    if isinstance(value, np.generic):
        return _finite(value.item())
    return value


def save(result: CoSimResult, directory: str | Path, plots: bool = True, extra: dict | None = None) -> dict:
    """Write the time series, the tables (CSV + Parquet), ``summary.json`` (with ``extra``'s keys) and the figures;
    returns the summary."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    summary, table, robot = summarise(result, extra)
    frame = result.timeseries.copy()
    for col in frame.columns:  # Parquet needs one type per column
        if frame[col].dtype == object:
            frame[col] = frame[col].astype(str)
    frame.to_csv(out / f"{TIMESERIES}.csv", index=False)
    frame.to_parquet(out / f"{TIMESERIES}.parquet", index=False)
    table.to_csv(out / f"{JOINTS}.csv", index=False)
    table.to_parquet(out / f"{JOINTS}.parquet", index=False)
    steps = pd.DataFrame(summary["steps"]) if summary["steps"] else pd.DataFrame(columns=list(STEP_COLUMNS))
    steps.to_csv(out / f"{STEPS}.csv", index=False)
    steps.to_parquet(out / f"{STEPS}.parquet", index=False)
    robot_table = pd.DataFrame([robot])
    robot_table.to_csv(out / f"{ROBOT}.csv", index=False)
    robot_table.to_parquet(out / f"{ROBOT}.parquet", index=False)
    (out / SUMMARY).write_text(json.dumps(summary, indent=2, allow_nan=False))
    if summary["fmu_log"]:
        fmu_log(result).to_csv(out / FMU_LOG, index=False)
    if plots and len(result.timeseries):
        plot(result, table, robot, out)
    return summary


def plot(result: CoSimResult, table: pd.DataFrame, robot: dict, out: Path) -> None:
    """Two PNGs: the energy balance per joint × mode with the robot balance, and torque tracking."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 4.5), gridspec_kw={"width_ratios": [3, 1]})
    if len(table):
        labels = [f"{j}\n{m}" for j, m in zip(table.joint, table.working_mode, strict=True)]
        x = np.arange(len(table))
        width = 0.2
        for i, (col, name) in enumerate(
            (("E_el", "electrical"), ("W_pos", "work +"), ("W_neg", "work −"), ("E_loss", "losses"))
        ):
            ax.bar(x + (i - 1.5) * width, table[col], width, label=name)
        ax.set_xticks(x, labels, fontsize=7)
        ax.set_ylabel("J")
        ax.legend(fontsize=8)
        ax.set_title(f"{result.actuator}: energy per physical joint × working mode")
    parts = {
        "ΔE robot": robot["dE_robot"],
        "actuator work": robot["W_actuators"],
        "impact loss": -robot["E_impact_loss"],
        "spring engagement": robot.get("E_spring_switch", 0.0),
        "toe friction": robot.get("W_friction", 0.0),
        "touchdown levelling": robot.get("E_levelling", 0.0),
        "residual": robot["residual"],
    }
    bx.bar(list(parts), list(parts.values()), color=["C0", "C1", "C3", "C2", "C4", "C5", "C7"])
    bx.tick_params(axis="x", labelrotation=60, labelsize=7)
    bx.set_title(f"robot: residual {robot['residual_rel']:.1e}")
    fig.tight_layout()
    fig.savefig(out / PLOT_BALANCE, dpi=110)
    plt.close(fig)

    frame = result.timeseries
    fig, axes = plt.subplots(3, 2, figsize=(12, 8), sharex=True)
    names = ("stance ankle", "stance knee", "stance hip", "swing hip", "swing knee", "swing ankle")
    for i, axis in enumerate(axes.T.flat):
        axis.plot(frame["t"], frame[f"Gamma_ref_{i + 1}"], lw=1, label="Γ_ref (controller)")
        axis.plot(frame["t"], frame[f"Gamma_{i + 1}"], lw=1, ls="--", label="Γ (actuator)")
        axis.set_title(f"Γ{i + 1} {names[i]}", fontsize=9)
        axis.set_ylabel("N·m")
    axes[0, 0].legend(fontsize=8)
    for axis in axes[-1]:
        axis.set_xlabel("t (s)")
    fig.suptitle(f"{result.actuator}: torque tracking, {result.status}")
    fig.tight_layout()
    fig.savefig(out / PLOT_TRACKING, dpi=110)
    plt.close(fig)
