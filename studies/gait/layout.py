"""Named optimisation vectors: one composable block per piece of a gait (configuration, velocities, via-point, ...)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from multibody._arrays import Array


@dataclass(frozen=True)
class Block:
    """A named group of parameters with bounds and a typical scale (for seeding the multi-start)."""

    name: str
    names: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    spread: float

    def __post_init__(self) -> None:
        if not (len(self.names) == len(self.lower) == len(self.upper)):
            raise ValueError(f"block {self.name}: names and bounds differ in length")
        for n, lo, hi in zip(self.names, self.lower, self.upper, strict=True):
            if not lo <= hi:
                raise ValueError(f"parameter {n}: lower bound {lo} above upper bound {hi}")


@dataclass(frozen=True)
class ParameterLayout:
    """The concatenation of blocks: names, bounds and slices of an optimisation vector."""

    blocks: tuple[Block, ...]
    _slices: dict[str, slice] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        slices, start = {}, 0
        for b in self.blocks:
            if b.name in slices:
                raise ValueError(f"duplicate block {b.name!r}")
            slices[b.name] = slice(start, start + len(b.names))
            start += len(b.names)
        object.__setattr__(self, "_slices", slices)

    @property
    def size(self) -> int:
        return sum(len(b.names) for b in self.blocks)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(n for b in self.blocks for n in b.names)

    @property
    def lower(self) -> np.ndarray:
        return np.array([v for b in self.blocks for v in b.lower])

    @property
    def upper(self) -> np.ndarray:
        return np.array([v for b in self.blocks for v in b.upper])

    @property
    def spread(self) -> np.ndarray:
        return np.array([b.spread for b in self.blocks for _ in b.names])

    def has(self, block: str) -> bool:
        return block in self._slices

    def index(self, block: str) -> slice:
        """The slice of ``block`` in the vector."""
        return self._slices[block]

    def get(self, x: Array, block: str) -> Array:
        """The entries of ``x`` that belong to ``block`` (numpy or JAX)."""
        return x[self._slices[block]]

    def named(self, x: np.ndarray) -> dict[str, float]:
        """``{parameter name: value}``."""
        return {n: float(v) for n, v in zip(self.names, np.asarray(x), strict=True)}

    def pack(self, values: dict[str, np.ndarray]) -> np.ndarray:
        """A vector from ``{block: values}`` covering every block."""
        missing = [b.name for b in self.blocks if b.name not in values]
        if missing:
            raise ValueError(f"missing blocks: {', '.join(missing)}")
        return np.concatenate([np.atleast_1d(np.asarray(values[b.name], dtype=float)) for b in self.blocks])
