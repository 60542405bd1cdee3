"""Compiled hot-path kernel: inverse dynamics of a planar absolute-angle chain, fused per sample.

This is :meth:`multibody.chain.PlanarChain.link_forces` for real float64
inputs, compiled with numba so that one gait evaluation costs one pass over
its samples with no temporaries (see benchmarks/README.md for the measured
gain). The formulas are those of the chain's docstring: link accelerations
p̈_k = b̈ + Σ_j (d²/dt² R(a_j)) r_kj, link forces F_k = m_k (p̈_k + g ŷ), and
their projection on the Jacobian columns R(a_j) S r_kj, plus I_j ä_j.

The tests check it against the matrix form A q̈ + C q̇ + G built from the
independently coded A (3.25), C (3.30) and G (3.31).
"""

from __future__ import annotations

import numba
import numpy as np

#: Below this many samples the serial kernel is used (thread start-up costs more than it saves).
PARALLEL_MIN_SAMPLES = 2000


def sparse_levers(bx: np.ndarray, by: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Row-compressed non-zero levers of ``(bodies, k)`` tables: ``(ptr, idx, vx, vy)``."""
    nonzero = (bx != 0.0) | (by != 0.0)
    ptr = np.concatenate([[0], np.cumsum(nonzero.sum(axis=1))]).astype(np.int64)
    rows, cols = np.nonzero(nonzero)
    return ptr, cols.astype(np.int64), bx[rows, cols].astype(float), by[rows, cols].astype(float)


#: Samples per work item of the compiled loop (scratch is allocated once per item).
_CHUNK = 256


def _link_forces_chunk(
    half_tan: np.ndarray,
    dq: np.ndarray,
    ddq: np.ndarray,
    ptr: np.ndarray,
    idx: np.ndarray,
    vx: np.ndarray,
    vy: np.ndarray,
    masses: np.ndarray,
    inertias: np.ndarray,
    g: float,
    floating: bool,
    transform: np.ndarray,
    out: np.ndarray,
    reaction: np.ndarray,
    start: int,
    stop: int,
) -> None:
    """Samples start..stop-1: out[i] = transform @ τ_i (free angles, then base forces if floating), reaction[i] = Σ F_k.

    The levers are sparse (a body moves with the angles between it and the base only):
    body b has levers (vx[e], vy[e]) on angles idx[e] for e in ptr[b]..ptr[b+1]-1.
    cos and sin come from ``half_tan = tan(q/2)`` as in :func:`cos_sin`; numpy computes it
    beforehand with SIMD, several times faster than scalar libm calls in the loop.
    """
    k = inertias.shape[0]
    n_bodies = masses.shape[0]
    ndof = transform.shape[1]
    gen = np.empty(ndof)
    c = np.empty(k)
    s = np.empty(k)
    cdd = np.empty(k)
    sdd = np.empty(k)
    for i in range(start, stop):
        for j in range(k):
            t = half_tan[i, j]
            inv = 1.0 / (1.0 + t * t)
            cj = (1.0 - t * t) * inv
            sj = 2.0 * t * inv
            w2 = dq[i, j] * dq[i, j]
            c[j] = cj
            s[j] = sj
            cdd[j] = -sj * ddq[i, j] - cj * w2  # d²(cos a)/dt²
            sdd[j] = cj * ddq[i, j] - sj * w2  # d²(sin a)/dt²
            gen[j] = inertias[j] * ddq[i, j]
        base_x = ddq[i, k] if floating else 0.0
        base_y = ddq[i, k + 1] if floating else 0.0
        total_x = 0.0
        total_y = 0.0
        for b in range(n_bodies):
            ax = base_x
            ay = base_y + g
            for e in range(ptr[b], ptr[b + 1]):
                j = idx[e]
                ax += vx[e] * cdd[j] - vy[e] * sdd[j]
                ay += vx[e] * sdd[j] + vy[e] * cdd[j]
            fx = masses[b] * ax
            fy = masses[b] * ay
            total_x += fx
            total_y += fy
            for e in range(ptr[b], ptr[b + 1]):
                j = idx[e]
                gen[j] += c[j] * (vx[e] * fy - vy[e] * fx) - s[j] * (vx[e] * fx + vy[e] * fy)
        if floating:
            gen[k] = total_x
            gen[k + 1] = total_y
        for r in range(transform.shape[0]):
            acc = 0.0
            for col in range(ndof):
                acc += transform[r, col] * gen[col]
            out[i, r] = acc
        reaction[i, 0] = total_x
        reaction[i, 1] = total_y


_chunk = numba.njit(cache=True, nogil=True, fastmath=True)(_link_forces_chunk)


@numba.njit(cache=True, nogil=True)
def _serial(half_tan, dq, ddq, ptr, idx, vx, vy, masses, inertias, g, floating, transform, out, reaction):
    _chunk(half_tan, dq, ddq, ptr, idx, vx, vy, masses, inertias, g, floating, transform, out, reaction, 0, dq.shape[0])


@numba.njit(cache=True, nogil=True, parallel=True)
def _parallel(half_tan, dq, ddq, ptr, idx, vx, vy, masses, inertias, g, floating, transform, out, reaction):
    n = dq.shape[0]
    n_chunks = (n + _CHUNK - 1) // _CHUNK
    for c in numba.prange(n_chunks):
        start = c * _CHUNK
        stop = min(n, start + _CHUNK)
        _chunk(
            half_tan, dq, ddq, ptr, idx, vx, vy, masses, inertias, g, floating, transform, out, reaction, start, stop
        )


def link_forces(
    q: np.ndarray,
    dq: np.ndarray,
    ddq: np.ndarray,
    levers: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    masses: np.ndarray,
    inertias: np.ndarray,
    g: float,
    floating: bool,
    transform: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """``transform @ τ`` ``(n, m)`` with τ the generalised forces, and Σ_k F_k ``(n, 2)``; float64 ``(n, ndof)`` inputs.

    ``levers`` is the sparse lever table ``(ptr, idx, vx, vy)`` of :func:`sparse_levers`;
    ``transform`` ``(m, ndof)`` is applied in the loop (e.g. B⁻¹ for joint torques),
    which spares the caller a pass and a fresh array (fresh pages are costly here).
    """
    n = q.shape[0]
    out = np.empty((n, transform.shape[0]))
    reaction = np.empty((n, 2))
    kernel = _parallel if n >= PARALLEL_MIN_SAMPLES else _serial
    half_tan = np.multiply(q[:, : inertias.shape[0]], 0.5)
    np.tan(half_tan, out=half_tan)
    kernel(
        half_tan,
        np.ascontiguousarray(dq),
        np.ascontiguousarray(ddq),
        *levers,
        masses,
        inertias,
        float(g),
        bool(floating),
        np.ascontiguousarray(transform, dtype=float),
        out,
        reaction,
    )
    return out, reaction
