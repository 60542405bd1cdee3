"""Cubic-spline joint trajectories of a phase, (4.1)–(4.2), as fixed linear maps of their boundary values.

A phase of duration T is described in normalised time τ = t / T ∈ [0, 1]. With
one via-point at τ = ½ (single support) the trajectory is two cubic pieces,
continuous in position, velocity and acceleration at the via-point; without
(double support of gait 3) it is one cubic. Either way q(τ) is linear in the
boundary data, so for a fixed grid of τ the value and its first and second
τ-derivatives are ``W @ boundary`` with constant matrices W. Physical rates are
q̇ = q'/T, q̈ = q''/T²; boundary velocities enter as slopes T·q̇.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from multibody._arrays import Array


def _hermite(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cubic Hermite basis (h00, h10, h01, h11) on s ∈ [0, 1] and its first and second derivatives, each ``(n, 4)``."""
    h = np.stack([2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2], axis=1)
    dh = np.stack([6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1, -6 * s**2 + 6 * s, 3 * s**2 - 2 * s], axis=1)
    ddh = np.stack([12 * s - 6, 6 * s - 4, -12 * s + 6, 6 * s - 2], axis=1)
    return h, dh, ddh


@dataclass(frozen=True)
class SplineBasis:
    """Value, slope and curvature weights on a grid: ``q = W0 @ b``, ``q' = W1 @ b``, ``q'' = W2 @ b``.

    Attributes:
        tau: ``(n,)`` grid in normalised time.
        W0, W1, W2: ``(n, m)`` weights; the boundary vector b is
            ``[q0, v0, qm, q1, v1]`` (m = 5) with a via-point, ``[q0, v0, q1, v1]`` (m = 4) without,
            slopes v = dq/dτ.
    """

    tau: np.ndarray
    W0: np.ndarray
    W1: np.ndarray
    W2: np.ndarray

    @classmethod
    def with_via_point(cls, tau: np.ndarray) -> SplineBasis:
        """Two C²-joined cubics through q0 (τ = 0), qm (τ = ½) and q1 (τ = 1), (4.1)–(4.2)."""
        tau = np.asarray(tau, dtype=float)
        if np.any(tau < 0) or np.any(tau > 1):
            raise ValueError("tau must lie in [0, 1]")
        h = 0.5
        # C² at the via-point fixes its slope: vm = 1.5 (q1 − q0) − (v0 + v1) / 4 (for h = ½).
        vm = np.array([-1.5, -0.25, 0.0, 1.5, -0.25])
        e = np.eye(5)
        first = tau <= h
        s = np.where(first, tau / h, (tau - h) / h)
        basis, dbasis, ddbasis = _hermite(s)
        # Piece 1: (q0, h·v0, qm, h·vm); piece 2: (qm, h·vm, q1, h·v1), in the boundary vector's coordinates.
        piece1 = np.stack([e[0], h * e[1], e[2], h * vm])
        piece2 = np.stack([e[2], h * vm, e[3], h * e[4]])
        coeff = np.where(first[:, None, None], piece1[None], piece2[None])  # (n, 4, 5)
        w0 = np.einsum("nk,nkm->nm", basis, coeff)
        w1 = np.einsum("nk,nkm->nm", dbasis, coeff) / h
        w2 = np.einsum("nk,nkm->nm", ddbasis, coeff) / h**2
        return cls(tau=tau, W0=w0, W1=w1, W2=w2)

    @classmethod
    def without_via_point(cls, tau: np.ndarray) -> SplineBasis:
        """One cubic from (q0, v0) to (q1, v1) (the double support of gait 3)."""
        tau = np.asarray(tau, dtype=float)
        if np.any(tau < 0) or np.any(tau > 1):
            raise ValueError("tau must lie in [0, 1]")
        basis, dbasis, ddbasis = _hermite(tau)
        return cls(tau=tau, W0=basis, W1=dbasis, W2=ddbasis)

    def evaluate(self, boundary: Array, duration: Array) -> tuple[Array, Array, Array]:
        """q, q̇, q̈ on the grid, ``(n, joints)``, from boundary rows ``(m, joints)`` (slopes are T·q̇).

        Works with numpy or JAX arrays (the optimiser differentiates through it).
        """
        q = self.W0 @ boundary
        return q, (self.W1 @ boundary) / duration, (self.W2 @ boundary) / (duration * duration)


def uniform_grid(n: int) -> np.ndarray:
    """``n`` equally spaced samples of τ ∈ [0, 1], both ends included (n ≥ 3)."""
    if n < 3:
        raise ValueError(f"a grid needs at least 3 samples, got {n}")
    return np.linspace(0.0, 1.0, n)
