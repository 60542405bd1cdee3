"""Argument checks shared by the public entry points: clear errors that name the argument."""

from __future__ import annotations

import numpy as np


def as_samples(name: str, value: object, width: int) -> tuple[np.ndarray, bool]:
    """``value`` as an ``(n, width)`` float (or complex) array, and whether it was one sample ``(width,)``.

    Raises:
        ValueError: naming ``name`` when the shape is wrong or a value is not finite.
    """
    try:
        arr = np.asarray(value)
    except Exception as exc:  # ragged lists and the like
        raise ValueError(f"{name}: expected an array of shape (n, {width}) or ({width},), got {value!r}") from exc
    if arr.dtype.kind not in "biufc":
        raise ValueError(f"{name}: expected numbers, got an array of dtype {arr.dtype}")
    single = arr.ndim == 1
    if single:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != width:
        shape = arr.shape[1:] if single else arr.shape
        raise ValueError(f"{name}: expected shape (n, {width}) or ({width},), got {shape}")
    if not np.all(np.isfinite(arr)):
        bad = int(np.argwhere(~np.isfinite(arr))[0][0])
        raise ValueError(f"{name}: non-finite value in sample {bad}")
    if arr.dtype.kind != "c":
        arr = arr.astype(float, copy=False)
    return arr, single


def same_length(**arrays: np.ndarray) -> int:
    """The common sample count, or a ValueError naming the mismatch."""
    lengths = {k: v.shape[0] for k, v in arrays.items()}
    if len(set(lengths.values())) > 1:
        described = ", ".join(f"{k} has {n}" for k, n in lengths.items())
        raise ValueError(f"sample counts differ: {described}")
    return next(iter(lengths.values()))


def choice(name: str, value: object, allowed: tuple[str, ...]) -> str:
    """``value`` if it is one of ``allowed``, else a ValueError listing them."""
    if value not in allowed:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, allowed))}; got {value!r}")
    return value  # type: ignore[return-value]
