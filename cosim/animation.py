"""A co-simulated walk as a moving stick figure (``hydroid cosim --animate walk.gif``): the links from the walk's
general coordinates, the stance foot drawn heavy, and at each physical joint a marker coloured by its working mode
(normal, storage, held), so that the locked knee and every mode switch can be seen rather than read.

Frames are taken from the time series at ``fps`` frames per simulated second and played at ``fps``: real time. A GIF
is written with matplotlib's PillowWriter (pillow ships with matplotlib), an ``.mp4`` with its FFMpegWriter where
ffmpeg is installed.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from multibody import Biped
from multibody.errors import InputError
from multibody.kinematics import GENERAL_COORDINATES

from .actuators import PHYSICAL_JOINTS

#: Marker colour of each working mode.
MODE_COLOURS = {"normal": "0.55", "storage": "tab:green", "held": "tab:red", "": "0.8"}
#: Line colour of each physical leg.
LEG_COLOURS = {"left": "tab:blue", "right": "tab:orange"}
#: Frames per second of simulated (and played) time.
FPS = 25
#: Resolution of the frames (dots per inch of an 8 × 4.5 in figure): 576 × 324 pixels.
DPI = 72

_LEG_POINTS = {1: ("hip", "knee1", "ankle1"), 2: ("hip", "knee2", "ankle2")}
_FOOT_POINTS = {1: ("toe1", "heel1", "ankle1", "toe1"), 2: ("toe2", "heel2", "ankle2", "toe2")}
_POINTS = ("hip", "knee1", "ankle1", "toe1", "heel1", "knee2", "ankle2", "toe2", "heel2", "G5")


def frames(timeseries: pd.DataFrame, fps: int = FPS) -> pd.DataFrame:
    """The rows of ``timeseries`` nearest each frame time k/fps (one per frame, in time order)."""
    t = timeseries["t"].to_numpy(dtype=float)
    if not len(t):
        raise InputError("animation: the walk recorded no samples")
    wanted = np.arange(t[0], t[-1] + 0.5 / fps, 1.0 / fps)
    rows = np.clip(np.searchsorted(t, wanted), 0, len(t) - 1)
    return timeseries.iloc[np.unique(rows)].reset_index(drop=True)


def figure_points(rows: pd.DataFrame, biped: Biped | None = None) -> dict[str, np.ndarray]:
    """World positions ``(n, 2)`` of the stick's points: the general coordinates (annex C) shifted by the phase's
    ``x_origin``. Model leg 1 is the phase's stance leg."""
    biped = Biped() if biped is None else biped
    coordinates = rows[[f"q_{c}" for c in GENERAL_COORDINATES]].to_numpy(dtype=float)
    points = biped.positions(coordinates, "general", _POINTS)
    shift = np.column_stack([rows["x_origin"].to_numpy(dtype=float), np.zeros(len(rows))])
    return {name: xy + shift for name, xy in points.items()}


def _physical_legs(row: pd.Series) -> dict[int, str]:
    """Which physical leg (left/right) is model leg 1 (stance) and 2 (swing) in this row."""
    stance = row.get("stance_leg_phys")
    if not isinstance(stance, str) or stance not in LEG_COLOURS:
        stance = "left"
    return {1: stance, 2: "right" if stance == "left" else "left"}


def _modes(row: pd.Series) -> dict[str, str]:
    return {j: str(row.get(f"{j}.working_mode", "") or "") for j in PHYSICAL_JOINTS}


def animate(timeseries: pd.DataFrame, path: str | Path, title: str = "", fps: int = FPS) -> Path:
    """Write the walk of ``timeseries`` (:func:`cosim.master.run_cosim`'s) as an animation at ``path`` (module
    docstring); returns the path. An unknown suffix or a missing writer is an :class:`InputError`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import animation

    path = Path(path)
    writer = _writer(animation, path.suffix.lower(), fps)
    rows = frames(timeseries, fps)
    pos = figure_points(rows)
    fig, ax = plt.subplots(figsize=(8, 4.5), dpi=DPI)
    xs = np.concatenate([p[:, 0] for p in pos.values()])
    ax.set_xlim(float(xs.min()) - 0.2, float(xs.max()) + 0.2)
    ax.set_ylim(-0.05, 1.6)
    ax.set_aspect("equal")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("x (m)")
    legend = [plt.Line2D([], [], color=c, lw=2, label=f"{leg} leg") for leg, c in LEG_COLOURS.items()]
    legend += [plt.Line2D([], [], color=c, marker="o", ls="", label=m) for m, c in MODE_COLOURS.items() if m]
    ax.legend(handles=legend, fontsize=7, loc="upper right", ncol=2)
    drawn: list = []

    def draw(k: int) -> list:
        for artist in drawn:
            artist.remove()
        drawn.clear()
        row = rows.iloc[k]
        drawn.extend(_draw_frame(ax, {n: p[k] for n, p in pos.items()}, _physical_legs(row), _modes(row)))
        ax.set_title(f"{title}  t = {float(row['t']):.2f} s, step {row.get('step', '')}", fontsize=9)
        return drawn

    movie = animation.FuncAnimation(fig, draw, frames=len(rows), blit=False)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")  # renamed into place: a killed run leaves no half movie
    try:
        movie.save(str(tmp), writer=writer)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
        plt.close(fig)
    return path


def check_target(path: str | Path) -> None:
    """An :class:`InputError` unless ``path`` is a file the animation can be written to (.gif, or .mp4 with ffmpeg):
    checked before a walk, so that a bad name costs no walk."""
    from matplotlib import animation

    _writer(animation, Path(path).suffix.lower(), FPS)


def _writer(animation: Any, suffix: str, fps: int) -> Any:
    if suffix == ".gif":
        return animation.PillowWriter(fps=fps)
    if suffix == ".mp4":
        if not animation.FFMpegWriter.isAvailable():
            raise InputError("--animate: an .mp4 needs ffmpeg, which is not installed; write a .gif instead")
        return animation.FFMpegWriter(fps=fps)
    raise InputError(f"--animate: the file must end in .gif or .mp4, got {suffix or 'no suffix'!r}")


def _draw_frame(ax: object, p: dict[str, np.ndarray], legs: dict[int, str], modes: dict[str, str]) -> list:
    """One frame's artists: the torso, both legs (the stance foot heavy), and each physical joint's mode marker."""
    out = []
    hip, top = p["hip"], p["hip"] + 2.0 * (p["G5"] - p["hip"])
    out += ax.plot([hip[0], top[0]], [hip[1], top[1]], "-", color="0.3", lw=3)  # type: ignore[attr-defined]
    for leg in (1, 2):
        colour = LEG_COLOURS[legs[leg]]
        xy = np.array([p[n] for n in _LEG_POINTS[leg]])
        out += ax.plot(xy[:, 0], xy[:, 1], "-", color=colour, lw=2)  # type: ignore[attr-defined]
        foot = np.array([p[n] for n in _FOOT_POINTS[leg]])
        out += ax.plot(foot[:, 0], foot[:, 1], "-", color=colour, lw=4 if leg == 1 else 1.5)  # type: ignore[attr-defined]
        for kind, point, dx in (("ankle", f"ankle{leg}", 0.0), ("knee", f"knee{leg}", 0.0), ("hip", "hip", 0.012)):
            mode = modes[f"{legs[leg]}_{kind}"]
            shift = -dx if leg == 1 else dx
            square = kind == "knee" and mode in ("storage", "held")  # the locked knee
            out += ax.plot(  # type: ignore[attr-defined]
                p[point][0] + shift,
                p[point][1],
                "s" if square else "o",
                ms=9 if square else 6,
                color=MODE_COLOURS.get(mode, "0.8"),
                markeredgecolor="k",
                markeredgewidth=0.5,
            )
    return out


__all__ = ["FPS", "LEG_COLOURS", "MODE_COLOURS", "animate", "check_target", "figure_points", "frames"]
