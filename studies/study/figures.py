"""The figures of a study's report (PNG, in ``figures/``): the criteria, savings, step, K and β against speed, the
co-simulation's energy, and each case's best gait at one speed (stick figure, joints, reactions)."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from cosim import WalkStatus
from studies.gait.criteria import criterion, objective_names
from studies.gait.result import GaitResult

from .columns import saving_label
from .outputs import FIGURES
from .spec_types import StudySpec
from .store import COSIM_START, UnitRecord
from .walk_animations import walk_animations

#: Figure files (PNG) every report has; per-case stick, joint and reaction figures are added.
FIGURE_FILES: tuple[str, ...] = ("criterion_vs_speed.png", "saving_vs_speed.png", "step_vs_speed.png")


def plt_agg():
    """matplotlib.pyplot on the Agg backend (no display; imported when the first figure is drawn)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: Path) -> str:
    """Write ``fig`` to ``path`` atomically and close it; returns the file name."""
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=90, bbox_inches="tight")
    os.replace(tmp, path)
    plt_agg().close(fig)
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


def figures(
    spec: StudySpec, table: pd.DataFrame, best: dict, out: Path, records: Sequence[UnitRecord] = ()
) -> list[str]:
    """Write every figure into ``out/figures``; returns their file names (relative to ``figures/``)."""
    fig_dir = out / FIGURES
    fig_dir.mkdir(parents=True, exist_ok=True)
    names = [
        _criteria_figure(spec, table, fig_dir / "criterion_vs_speed.png"),
        _saving_figure(spec, table, fig_dir / "saving_vs_speed.png"),
        _step_figure(table, fig_dir / "step_vs_speed.png"),
    ]
    varying = [(c, lab) for c, lab in (("K", "K (N·m/rad)"), ("beta_deg", "β (°)")) if table[c].notna().any()]
    if varying:
        names.append(_k_beta_figure(table, varying, fig_dir / "k_beta_vs_speed.png"))
    if table["T_ds"].notna().any():
        plt = plt_agg()
        fig, ax = plt.subplots(figsize=(6, 4))
        _per_case(ax, table, "T_ds", "double support T_ds (s)")
        names.append(save_figure(fig, fig_dir / "t_ds_vs_speed.png"))
    speed = _stick_speed(spec, best)
    if spec.cosim is not None and table["cosim_energy_per_metre"].notna().any():
        names.append(_cosim_figure(spec, table, fig_dir / "cosim_energy.png"))
        walked = _walk_tables(spec, records, speed)
        if walked:
            names.append(_working_mode_figure(walked, fig_dir / "cosim_working_modes.png"))
    names += walk_animations(spec, records, speed, fig_dir)  # every walk at the figures' speed, as a stick figure
    if speed is not None:
        names += _gait_figures(spec, best, speed, fig_dir)
    return names


def _criteria_figure(spec: StudySpec, table: pd.DataFrame, path: Path) -> str:
    """Every criterion that can be an objective against speed, one panel each, two panels a row."""
    plt = plt_agg()
    crits = objective_names()
    rows = math.ceil(len(crits) / 2)
    fig, axes = plt.subplots(rows, 2, figsize=(10, 3.5 * rows), squeeze=False)
    for ax, c in zip(axes.ravel(), crits, strict=False):
        _per_case(ax, table, c, criterion(c).label)
    for ax in axes.ravel()[len(crits) :]:
        ax.set_visible(False)
    gaits = sorted({c.gait for c in spec.cases.values()})
    fig.suptitle(f"{spec.name}: criteria vs speed (gait {', '.join(map(str, gaits))})")
    return save_figure(fig, path)


def _saving_figure(spec: StudySpec, table: pd.DataFrame, path: Path) -> str:
    plt = plt_agg()
    fig, ax = plt.subplots(figsize=(6, 4))
    _per_case(ax, table[table["case"] != spec.reference], "saving_pct", f"saving vs {spec.reference} (%)")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_title(f"saving in {saving_label(spec.saving_criterion)}")
    return save_figure(fig, path)


def _step_figure(table: pd.DataFrame, path: Path) -> str:
    plt = plt_agg()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    _per_case(axes[0], table, "d", "step length d (m)")
    _per_case(axes[1], table, "T", "step time T (s)")
    return save_figure(fig, path)


def _k_beta_figure(table: pd.DataFrame, varying: list[tuple[str, str]], path: Path) -> str:
    """K and β against speed, for the rows that have them."""
    plt = plt_agg()
    fig, axes = plt.subplots(1, len(varying), figsize=(5 * len(varying), 4), squeeze=False)
    for ax, (c, lab) in zip(axes[0], varying, strict=True):
        _per_case(ax, table[table[c].notna()], c, lab)
    return save_figure(fig, path)


def _gait_figures(spec: StudySpec, best: dict, speed: float, fig_dir: Path) -> list[str]:
    """The stick figure, joint and reaction plots of each case's best optimum at ``speed``."""
    from multibody import Biped

    biped = Biped()
    names = []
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
    plt = plt_agg()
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
    assert spec.cosim is not None
    ax.set_title(f"{spec.name}: co-simulation ({spec.cosim.label}) against the criterion")
    return save_figure(fig, path)


def _walk_tables(spec: StudySpec, records, speed: float | None) -> dict[str, pd.DataFrame]:
    """The per-joint × working-mode tables of the completed walks at ``speed``, by case."""
    out = {}
    for r in records:
        if r.key.start != COSIM_START or r.status != WalkStatus.COMPLETED or speed is None:
            continue
        if not math.isclose(r.key.speed, speed):
            continue
        path = r.path / "energy_joints.csv"
        if path.is_file():
            out[r.key.case] = pd.read_csv(path)
    return {label: out[label] for label in spec.cases if label in out}


def _working_mode_figure(tables: dict[str, pd.DataFrame], path: Path) -> str:
    """Electrical energy, stored and re-used energy and losses per working mode and case (one speed)."""
    plt = plt_agg()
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
    return save_figure(fig, path)


def _stick_speed(spec: StudySpec, best: dict) -> float | None:
    """The speed of the gait figures: the study's ``stick_speed``, else the middle speed with an optimum."""
    if (wanted := spec.stick_speed) is not None:
        return min(spec.speeds, key=lambda v: abs(v - wanted))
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
    plt = plt_agg()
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
    return save_figure(fig, path)


def _joints(result: GaitResult, path: Path, title: str) -> str:
    plt = plt_agg()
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
    return save_figure(fig, path)


def _reactions(result: GaitResult, path: Path, title: str) -> str:
    plt = plt_agg()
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
    return save_figure(fig, path)
