"""The preliminary study of §5.5 (``[k_sweep]``, gaits with spring modes): the best basic optimum re-evaluated with
springs, K swept and not re-optimised; its table, figures and report section."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from studies.gait.criteria import criterion
from studies.gait.result import GaitResult

from .figures import plt_agg, save_figure
from .markdown import fmt
from .outputs import FIGURES, K_SWEEP_CSV, write_frame
from .spec_types import StudySpec


def sweep_rows(
    basic: GaitResult | None, joint: str, stiffnesses: Sequence[float], modes: Sequence[int], speed: float
) -> pd.DataFrame:
    """The rows of ``k_sweep.csv`` for one joint at one speed: ``basic`` (the best basic optimum there) re-evaluated
    at each mode and K (:func:`studies.gait.optimize.stiffness_sweep`), or, without one, rows ``no_basic_optimum``."""
    from studies.gait.optimize import stiffness_sweep

    if basic is None:
        rows = [{"mode": m, "joint": joint, "K": k} for m in modes for k in stiffnesses]
        df = pd.DataFrame(rows).assign(status="no_basic_optimum")
    else:
        df = stiffness_sweep(basic, joint, list(stiffnesses), modes=tuple(modes)).assign(status="evaluated")
    return df.assign(speed=speed)


def k_sweep(spec: StudySpec, best: dict, out: Path) -> tuple[pd.DataFrame, list[str]]:
    """The preliminary study (§5.5) on the stored basic optima: ``k_sweep.csv`` and one figure per joint.

    Every (speed, joint, mode, K) re-evaluates the best case-A optimum at that speed with the spring
    engaged as the mode's table says (:func:`studies.gait.optimize.stiffness_sweep`), without
    re-optimising. A speed without a basic optimum has rows with status ``no_basic_optimum``.
    """
    ks = spec.k_sweep
    assert ks is not None
    frames = []
    for speed in ks.speeds:
        at = min(spec.speeds, key=lambda v: abs(v - speed))
        basic = best.get((ks.case, at))
        frames += [sweep_rows(basic, joint, ks.stiffnesses, ks.modes, at) for joint in ks.joints]
    sweep = pd.concat(frames, ignore_index=True)
    write_frame(sweep, out / K_SWEEP_CSV, "csv")
    plt = plt_agg()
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
        axes[0][0].set_ylabel(criterion(crit).label)
        axes[0][0].legend(fontsize=7)
        names.append(save_figure(fig, out / FIGURES / f"k_sweep_{joint}.png"))
    return sweep, names


def k_sweep_section(spec: StudySpec, sweep: pd.DataFrame) -> list[str]:
    """report.md: the best mode and K per joint and speed of the preliminary study."""
    ks = spec.k_sweep
    assert ks is not None
    crit = spec.cases[ks.case].objective
    lines = [
        "",
        "## Preliminary study: springs on the basic optimum (§5.5)",
        "",
        f"The best case-{ks.case} optimum re-evaluated with K in {list(ks.stiffnesses)} N·m/rad for modes "
        f"{list(ks.modes)}, not re-optimised (`{K_SWEEP_CSV}`). Criterion {criterion(crit).label}; "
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
            lines.append(f"| {joint} | {speed:g} | {fmt(base_v)} | – | – | – | every K violates a constraint |")
            continue
        b = ok.loc[ok[crit].idxmin()]
        saving = 100.0 * (base_v - b[crit]) / base_v if math.isfinite(base_v) and base_v else math.nan
        lines.append(
            f"| {joint} | {speed:g} | {fmt(base_v)} | {int(b['mode'])} | {fmt(float(b['K']), 1)} | "
            f"{fmt(float(b[crit]))} | {fmt(saving, 1)} |"
        )
    return lines
