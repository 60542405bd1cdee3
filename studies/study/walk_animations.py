"""The report's walk animations: one GIF per case, its walk at the speed of the gait figures (``[report]
stick_speed``), drawn by :func:`cosim.animation.animate` from the walk's stored time series."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from .spec_types import StudySpec
from .store import COSIM_START, UnitRecord

#: The stored time series of a walk unit (cosim.output.save).
TIMESERIES = "timeseries.parquet"


def walk_animations(spec: StudySpec, records: Sequence[UnitRecord], speed: float | None, fig_dir: Path) -> list[str]:
    """Write ``walk_<case>_v<speed>.gif`` into ``fig_dir`` for each case walked at ``speed``; returns the file names.
    A walk without samples (it never started) has none."""
    from cosim.animation import animate

    if spec.cosim is None or speed is None:
        return []
    walks = {
        r.key.case: r
        for r in records
        if r.key.start == COSIM_START and math.isclose(r.key.speed, speed) and (r.path / TIMESERIES).is_file()
    }
    names = []
    for label in spec.cases:
        walk = walks.get(label)
        if walk is None:
            continue
        frame = pd.read_parquet(walk.path / TIMESERIES)
        if not len(frame):
            continue
        name = f"walk_{label}_v{speed:g}.gif"
        animate(frame, fig_dir / name, f"{label} at {speed:g} m/s, {spec.cosim.label}: {walk.status}")
        names.append(name)
    return names


__all__ = ["walk_animations"]
