"""Where a search starts: a space-filling design over a gait's physical quantities, and hops around an optimum.

A gait problem names its *design axes* (:class:`DesignAxis`): step length, hip height, torso lean, the
via-point posture, the end velocities, K, β, gait 3's double-support share. Each has a range and a nominal
value; the problem's ``design_point(values)`` maps one value per axis to a parameter vector. The default guess
is the design point at the nominal values, and it stays start 0 of every search.

:func:`space_filling_starts` draws the other starts from a space-filling design over the axes' box
(:func:`unit_design`, ``scipy.stats.qmc``), where independent draws leave clusters and holes. Measured on gait 2,
case A (``benchmarks/global_search.md``): the Gaussian spread around the default guess that the optimiser used
before never left the default's basin at 0.5 m/s (C_Γ = 44.94 from 64 starts), while a design of 32 starts reaches
the best known optimum (28.02).

:func:`hop` is the perturbation of monotonic basin hopping (:mod:`studies.gait.search`): a Gaussian step of
``scale`` × each block's spread from an optimum, the peak-power variables re-derived from the new motion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from scipy.stats import qmc

from .layout import ParameterLayout


@dataclass(frozen=True)
class DesignAxis:
    """One physical quantity of a start: its range, its value in the default guess, its unit and meaning."""

    name: str
    lower: float
    upper: float
    nominal: float
    unit: str
    meaning: str

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lower) and math.isfinite(self.upper) and self.lower < self.upper):
            raise ValueError(f"design axis {self.name}: need finite lower < upper, got [{self.lower}, {self.upper}]")
        if not self.lower <= self.nominal <= self.upper:
            raise ValueError(f"design axis {self.name}: nominal {self.nominal} outside [{self.lower}, {self.upper}]")


class DesignedProblem(Protocol):
    """What a gait problem offers the design (both :class:`SingleSupportGait` and :class:`DoubleSupportGait`)."""

    layout: ParameterLayout

    def design_axes(self) -> tuple[DesignAxis, ...]: ...

    def design_point(self, values: dict[str, float]) -> np.ndarray: ...

    def with_motion_peaks(self, x: np.ndarray) -> np.ndarray: ...


def nominal_values(axes: tuple[DesignAxis, ...]) -> dict[str, float]:
    """Every axis at its nominal value: the default guess."""
    return {a.name: a.nominal for a in axes}


def unit_to_values(axes: tuple[DesignAxis, ...], u: np.ndarray) -> dict[str, float]:
    """A point ``u`` of the unit cube mapped linearly onto the axes' ranges."""
    return {a.name: a.lower + float(ui) * (a.upper - a.lower) for a, ui in zip(axes, u, strict=True)}


def unit_design(dimension: int, n: int, seed: int) -> np.ndarray:
    """``n`` points in [0, 1)^dimension: a Latin hypercube (every axis cut into n equal strata, one point in each)
    improved towards the least centred discrepancy (``scipy.stats.qmc.LatinHypercube``, ``random-cd``).

    Why not Sobol: with a few dozen points, the scrambled Sobol sequences of SciPy leave whole quadrants of some pairs
    of axes empty (their leading bits are tied; measured for d = 20, 31 points: 140 of 3800 pairs, against 0 for
    this design, whose centred discrepancy is also lower, 1.64 against 1.98)."""
    if n <= 0:
        return np.zeros((0, dimension))
    return qmc.LatinHypercube(dimension, optimization="random-cd", seed=seed).random(n)


def space_filling_starts(problem: DesignedProblem, n: int, seed: int) -> list[np.ndarray]:
    """``n`` starts: the default guess, then ``n − 1`` points of a space-filling design (:func:`unit_design`) over
    the problem's design axes, mapped by the problem.

    Every start lies inside the layout's bounds (``design_point`` clips). A design point the problem cannot map
    (a leg that cannot reach its foot) is replaced by a point of a further design, so the count is always ``n``.
    """
    axes = problem.design_axes()
    points = [problem.design_point(nominal_values(axes))]
    for attempt in range(4):
        if len(points) >= n:
            break
        for u in unit_design(len(axes), n - len(points), seed + 7919 * attempt):
            try:
                x = problem.design_point(unit_to_values(axes, u))
            except ValueError:
                continue
            if np.all(np.isfinite(x)):
                points.append(x)
    if len(points) < n:
        raise ValueError(f"only {len(points)} of {n} design points map to a configuration the legs can reach")
    return points[:n]


def hop(problem: DesignedProblem, x: np.ndarray, rng: np.random.Generator, scale: float) -> np.ndarray:
    """``x`` moved by a Gaussian step of ``scale`` × each block's spread, within the bounds; the peak-power
    variables (epigraph, not a motion) set just above the new motion's own peaks."""
    layout = problem.layout
    y = np.asarray(x, dtype=float) + scale * layout.spread * rng.standard_normal(layout.size)
    y = np.clip(y, layout.lower, layout.upper)
    if layout.has("peak_power"):
        y = problem.with_motion_peaks(y)
    return y


def covered_fraction(unit_points: np.ndarray, bins: int = 2) -> float:
    """The share of the ``bins^d`` sub-boxes of the unit cube, d = the points' dimension, that hold a point
    (only for small ``bins^d``; a coverage check for tests)."""
    cells = np.floor(np.clip(unit_points, 0.0, 1.0 - 1e-12) * bins).astype(int)
    occupied = {tuple(c) for c in cells}
    return len(occupied) / bins ** unit_points.shape[1]
