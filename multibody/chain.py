"""A planar tree of rigid links described by absolute angles: the Lagrange machinery.

Every point p of the biped (joints, heel, toe, link centres of mass) is

    p = b + Σ_j R(a_j) r_pj,        R(a) = [[cos a, −sin a], [sin a, cos a]],

with b the base point (the hip for the general model, the stance ankle in
single support, the stance heel in double support), a_j the seven absolute
angles and r_pj constant lever vectors in the frame of link j. This linear
structure makes every quantity of the Lagrange model closed form and
vectorisable over samples:

* Jacobian column j of point p: ``R(a_j) S r_pj`` (S the 90° rotation), base columns identity.
* Kinetic energy (3.3)–(3.4) and the inertia matrix (3.25):
  ``A_ij = Σ_k m_k r_kiᵀ R(a_j − a_i) r_kj + δ_ij I_i``,
  i.e. ``P_ij cos(a_j − a_i) + Q_ij sin(a_j − a_i)`` with constant P, Q.
* Christoffel symbols (3.30): because ``A_ij`` depends on ``a_j − a_i`` only,
  ``C_ij = ∂A_ij/∂a_j · ȧ_j`` (the other symbols vanish); ``Ȧ − 2C`` is skew.
* Gravity (3.31): ``G = ∂U/∂q`` with ``U = Σ m_k g y_k`` (3.5).
* Inverse dynamics ``A q̈ + C q̇ + G`` computed without forming A, as the
  projection of the link forces ``F_k = m_k (p̈_k + g ŷ)`` on the Jacobians,
  in one compiled pass over the samples (the hot path, :mod:`multibody._kernels`).

Arrays: ``a, da, dda`` are ``(n, 7)`` absolute angles in the order
``[q_p1, q_p2, q1, q2, q3, q4, q5]``; reduced coordinates select columns.
The numpy methods accept real or complex arrays (complex-step derivatives in
tests); the compiled inverse dynamics takes real arrays.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import _kernels
from ._arrays import Array, array_namespace, cos_sin

N_ANGLES = 7


@dataclass(frozen=True)
class PlanarChain:
    """One contact situation of the biped as a planar absolute-angle tree.

    Attributes:
        point_names: names of the described points, rows of ``lever_x``/``lever_y``.
        lever_x, lever_y: ``(P, 7)`` lever components r_pj (m) in link frames.
        base_position: ``(2,)`` world position of the base point when it is fixed.
        floating_base: True when the base position (x_b, y_b) is a coordinate
            (general model), appended after the free angles.
        free_angles: indices of the angles that are coordinates, in coordinate order.
        fixed_angles: ``(7,)`` values used for the angles that are not coordinates.
        body_points: index (into ``point_names``) of each body's centre of mass;
            body k rotates with angle k.
        masses, inertias: ``(7,)`` body masses (kg) and inertias about the CoM (kg·m²).
        g: gravitational acceleration (m/s²), along −y.
    """

    point_names: tuple[str, ...]
    lever_x: np.ndarray
    lever_y: np.ndarray
    base_position: np.ndarray
    floating_base: bool
    free_angles: tuple[int, ...]
    fixed_angles: np.ndarray
    body_points: tuple[int, ...]
    masses: np.ndarray
    inertias: np.ndarray
    g: float
    # Derived in __post_init__ (constants of the closed-form model and of the hot path).
    _body_x: np.ndarray = field(init=False, repr=False, compare=False)
    _body_y: np.ndarray = field(init=False, repr=False, compare=False)
    _P: np.ndarray = field(init=False, repr=False, compare=False)
    _Q: np.ndarray = field(init=False, repr=False, compare=False)
    _mX: np.ndarray = field(init=False, repr=False, compare=False)
    _mY: np.ndarray = field(init=False, repr=False, compare=False)
    _index: dict[str, int] = field(init=False, repr=False, compare=False)
    _free: np.ndarray = field(init=False, repr=False, compare=False)
    _select: np.ndarray = field(init=False, repr=False, compare=False)
    _sparse_levers: tuple = field(init=False, repr=False, compare=False)
    _identity: np.ndarray = field(init=False, repr=False, compare=False)
    _inertias_free: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        bx = self.lever_x[list(self.body_points)]
        by = self.lever_y[list(self.body_points)]
        m = self.masses
        object.__setattr__(self, "_body_x", bx)
        object.__setattr__(self, "_body_y", by)
        # Constant parts of the inertia matrix (see module docstring).
        p = np.einsum("k,ki,kj->ij", m, bx, bx) + np.einsum("k,ki,kj->ij", m, by, by)
        q = np.einsum("k,ki,kj->ij", m, by, bx) - np.einsum("k,ki,kj->ij", m, bx, by)
        object.__setattr__(self, "_P", p)
        object.__setattr__(self, "_Q", q)
        object.__setattr__(self, "_mX", m @ bx)  # Σ_k m_k X_kj
        object.__setattr__(self, "_mY", m @ by)
        object.__setattr__(self, "_index", {name: i for i, name in enumerate(self.point_names)})
        free = np.asarray(self.free_angles, dtype=int)
        object.__setattr__(self, "_free", free)
        select = np.zeros((len(free), N_ANGLES))
        select[np.arange(len(free)), free] = 1.0
        object.__setattr__(self, "_select", select)  # coordinates → full angles
        # Hot-path copies restricted to the free angles (see link_forces).
        object.__setattr__(self, "_sparse_levers", _kernels.sparse_levers(bx[:, free], by[:, free]))
        object.__setattr__(self, "_identity", np.eye(self.n_coordinates))
        object.__setattr__(self, "_inertias_free", np.ascontiguousarray(self.inertias[free], dtype=float))

    # ------------------------------------------------------------------ sizes
    @property
    def n_coordinates(self) -> int:
        """Number of generalised coordinates of this chain."""
        return len(self.free_angles) + (2 if self.floating_base else 0)

    @property
    def total_mass(self) -> float:
        return float(np.sum(self.masses))

    def point_index(self, name: str) -> int:
        try:
            return self._index[name]
        except KeyError:
            raise ValueError(f"unknown point {name!r}; known points: {', '.join(self.point_names)}") from None

    # ------------------------------------------------------- coordinate maps
    def split(self, q: Array) -> tuple[Array, Array]:
        """Full angles ``(n, 7)`` and base position ``(n, 2)`` from coordinates ``(n, ndof)``."""
        xp = array_namespace(q)
        k = len(self.free_angles)
        a = self.fixed_angles + q[:, :k] @ self._select
        n = q.shape[0]
        base = q[:, k : k + 2] if self.floating_base else xp.broadcast_to(xp.asarray(self.base_position), (n, 2))
        return a, base

    def split_rate(self, dq: Array) -> tuple[Array, Array]:
        """Angle rates ``(n, 7)`` (zero for fixed angles) and base rate ``(n, 2)``."""
        xp = array_namespace(dq)
        k = len(self.free_angles)
        da = dq[:, :k] @ self._select
        base = dq[:, k : k + 2] if self.floating_base else xp.zeros((dq.shape[0], 2), dtype=dq.dtype)
        return da, base

    def reduce(self, full_angle_vector: Array, base_vector: Array) -> Array:
        """Coordinates from a generalised force on the full angles ``(n, 7)`` and base ``(n, 2)``."""
        xp = array_namespace(full_angle_vector)
        parts = [full_angle_vector[:, self._free]]
        if self.floating_base:
            parts.append(base_vector)
        return xp.concatenate(parts, axis=1)

    # ------------------------------------------------------------ kinematics
    def _levers(self, points: list[int] | None) -> tuple[np.ndarray, np.ndarray]:
        if points is None:
            return self.lever_x, self.lever_y
        return self.lever_x[points], self.lever_y[points]

    def positions(self, q: Array, points: list[int] | None = None) -> Array:
        """World positions ``(n, P, 2)`` of the points (all, or the given indices)."""
        xp = array_namespace(q)
        a, base = self.split(q)
        lx, ly = self._levers(points)
        c, s = cos_sin(a, xp)
        px = c @ lx.T - s @ ly.T + base[:, :1]
        py = s @ lx.T + c @ ly.T + base[:, 1:2]
        return xp.stack([px, py], axis=-1)

    def jacobians(self, q: Array, points: list[int] | None = None) -> Array:
        """Point Jacobians ``(n, P, 2, ndof)`` in this chain's coordinates."""
        xp = array_namespace(q)
        a, _ = self.split(q)
        lx, ly = self._levers(points)
        c, s = cos_sin(a, xp)
        c, s = c[:, None, :], s[:, None, :]
        jx = -s * lx - c * ly  # ∂p_x/∂a_j, (n, P, 7)
        jy = c * lx - s * ly
        jac = xp.stack([jx, jy], axis=2)[..., self._free]
        if self.floating_base:
            n, npts = jac.shape[:2]
            eye = xp.broadcast_to(xp.eye(2, dtype=jac.dtype), (n, npts, 2, 2))
            jac = xp.concatenate([jac, eye], axis=-1)
        return jac

    def accelerations(self, q: Array, dq: Array, ddq: Array, points: list[int] | None = None) -> Array:
        """Point accelerations ``(n, P, 2)``: J q̈ + J̇ q̇."""
        xp = array_namespace(q, dq, ddq)
        a, _ = self.split(q)
        da, _ = self.split_rate(dq)
        dda, base_dd = self.split_rate(ddq)
        lx, ly = self._levers(points)
        c, s = cos_sin(a, xp)
        cdd = -s * dda - c * da * da  # d²(cos a)/dt²
        sdd = c * dda - s * da * da  # d²(sin a)/dt²
        ax = cdd @ lx.T - sdd @ ly.T + base_dd[:, :1]
        ay = sdd @ lx.T + cdd @ ly.T + base_dd[:, 1:2]
        return xp.stack([ax, ay], axis=-1)

    def velocities(self, q: Array, dq: Array, points: list[int] | None = None) -> Array:
        """Point velocities ``(n, P, 2)``: J q̇."""
        xp = array_namespace(q, dq)
        return xp.einsum("npij,nj->npi", self.jacobians(q, points), dq)

    # --------------------------------------------------------------- dynamics
    def _with_base_block(self, m_aa: Array, row_x: Array, row_y: Array, corner: float, symmetric: bool) -> Array:
        """[[m_aa, Rᵀ or 0], [R, corner I₂]] with base rows R = [row_x; row_y]: A is symmetric, C is not."""
        xp = array_namespace(m_aa)
        n = m_aa.shape[0]
        corner_block = xp.broadcast_to(xp.eye(2, dtype=m_aa.dtype) * corner, (n, 2, 2))
        columns = xp.stack([row_x, row_y], axis=2)
        top = xp.concatenate([m_aa, columns if symmetric else 0.0 * columns], axis=2)
        bottom = xp.concatenate([xp.stack([row_x, row_y], axis=1), corner_block], axis=2)
        return xp.concatenate([top, bottom], axis=1)

    def mass_matrix(self, q: Array) -> Array:
        """Inertia matrix A(q) ``(n, ndof, ndof)``, (3.25)."""
        xp = array_namespace(q)
        a, _ = self.split(q)
        c, s = cos_sin(a, xp)
        cos_d = c[:, :, None] * c[:, None, :] + s[:, :, None] * s[:, None, :]  # cos(a_j − a_i)
        sin_d = c[:, :, None] * s[:, None, :] - s[:, :, None] * c[:, None, :]  # sin(a_j − a_i)
        m_aa = self._P * cos_d + self._Q * sin_d + np.diag(self.inertias)
        free = self._free
        m_aa = m_aa[:, free][:, :, free]
        if not self.floating_base:
            return m_aa
        # Base–angle block: Σ_k m_k ∂p_k/∂a_j.
        mbx = (-s * self._mX - c * self._mY)[:, free]
        mby = (c * self._mX - s * self._mY)[:, free]
        return self._with_base_block(m_aa, mbx, mby, self.total_mass, symmetric=True)

    def coriolis_matrix(self, q: Array, dq: Array) -> Array:
        """C(q, q̇) ``(n, ndof, ndof)`` from the Christoffel symbols (3.30): C_ij = ∂A_ij/∂q_j q̇_j."""
        xp = array_namespace(q, dq)
        a, _ = self.split(q)
        da, _ = self.split_rate(dq)
        c, s = cos_sin(a, xp)
        cos_d = c[:, :, None] * c[:, None, :] + s[:, :, None] * s[:, None, :]
        sin_d = c[:, :, None] * s[:, None, :] - s[:, :, None] * c[:, None, :]
        c_aa = (-self._P * sin_d + self._Q * cos_d) * da[:, None, :]
        free = self._free
        c_aa = c_aa[:, free][:, :, free]
        if not self.floating_base:
            return c_aa
        # Base rows ∂A_bj/∂a_j q̇_j; base columns are zero (A_ib does not depend on the base).
        cbx = ((-c * self._mX + s * self._mY) * da)[:, free]
        cby = ((-s * self._mX - c * self._mY) * da)[:, free]
        return self._with_base_block(c_aa, cbx, cby, 0.0, symmetric=False)

    def gravity_vector(self, q: Array) -> Array:
        """G(q) = ∂U/∂q ``(n, ndof)``, (3.31)."""
        xp = array_namespace(q)
        a, _ = self.split(q)
        c, s = cos_sin(a, xp)
        g_angles = self.g * (c * self._mX - s * self._mY)
        ones = xp.ones((q.shape[0], 1), dtype=g_angles.dtype)
        g_base = xp.concatenate([0.0 * ones, self.total_mass * self.g * ones], axis=1)
        return self.reduce(g_angles, g_base)

    def _link_forces_generic(
        self, q: Array, dq: Array, ddq: Array, gravity: bool, transform: np.ndarray | None
    ) -> tuple[Array, Array]:
        """τ = Σ_k J_kᵀ F_k + I ä with F_k = m_k (p̈_k + g ŷ): the kernel's formula for any array namespace.

        With ∂p_k/∂a_j = R(a_j) S r_kj the projection is, per angle j,
        τ_j = cos a_j Σ_k (X_kj F_ky − Y_kj F_kx) − sin a_j Σ_k (X_kj F_kx + Y_kj F_ky) + I_j ä_j,
        four ``(n, bodies) @ (bodies, 7)`` products.
        """
        xp = array_namespace(q, dq, ddq)
        a, _ = self.split(q)
        acc = self.accelerations(q, dq, ddq, list(self.body_points))
        g = self.g if gravity else 0.0
        fx = acc[..., 0] * self.masses
        fy = (acc[..., 1] + g) * self.masses
        bx, by = self._body_x, self._body_y
        c, s = cos_sin(a, xp)
        dda, _ = self.split_rate(ddq)
        tau_angles = c * (fy @ bx - fx @ by) - s * (fx @ bx + fy @ by) + dda * self.inertias
        total = xp.stack([xp.sum(fx, axis=1), xp.sum(fy, axis=1)], axis=1)
        tau = self.reduce(tau_angles, total)
        if transform is not None:
            tau = tau @ transform.T
        return tau, total

    def coriolis_vector(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """C(q, q̇) q̇ ``(n, ndof)``."""
        zero = np.zeros_like(dq)
        return self.generalized_forces(q, dq, zero, gravity=False)

    def generalized_forces(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray, gravity: bool = True) -> np.ndarray:
        """A q̈ + C q̇ + G ``(n, ndof)`` without forming A (the hot path), (3.9)'s left-hand side."""
        return self.link_forces(q, dq, ddq, gravity=gravity)[0]

    def link_forces(
        self,
        q: np.ndarray,
        dq: np.ndarray,
        ddq: np.ndarray,
        gravity: bool = True,
        transform: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Generalised forces and the summed link forces.

        Returns:
            ``transform @ (A q̈ + C q̇ + G)`` per sample, ``(n, m)`` (the forces
            themselves when ``transform`` is None), and Σ_k F_k = Σ_k m_k (p̈_k + g ŷ)
            ``(n, 2)``, the ground reaction of the whole robot (3.11).

        Only the free angles enter: a fixed angle has ȧ = ä = 0, so it adds
        nothing to any acceleration, and its generalised force is not a
        coordinate. Real numpy inputs take the compiled kernel
        (:mod:`multibody._kernels`); complex (complex-step) and JAX (automatic
        differentiation) inputs take :meth:`_link_forces_generic`, the same
        projection written with this class's Jacobians and accelerations.
        """
        xp = array_namespace(q, dq, ddq)
        if xp is not np or np.iscomplexobj(q) or np.iscomplexobj(dq) or np.iscomplexobj(ddq):
            return self._link_forces_generic(q, dq, ddq, gravity, transform)
        return _kernels.link_forces(
            q,
            dq,
            ddq,
            self._sparse_levers,
            self.masses,
            self._inertias_free,
            self.g if gravity else 0.0,
            self.floating_base,
            self._identity if transform is None else transform,
        )

    # ---------------------------------------------------------------- energy
    def kinetic_energy(self, q: Array, dq: Array) -> Array:
        """½ q̇ᵀ A q̇ ``(n,)``, (3.3)."""
        xp = array_namespace(q, dq)
        return 0.5 * xp.einsum("ni,nij,nj->n", dq, self.mass_matrix(q), dq)

    def potential_energy(self, q: np.ndarray) -> np.ndarray:
        """U = Σ m_k g y_k ``(n,)`` with y measured in the chain's world frame, (3.5)."""
        com = self.positions(q, list(self.body_points))
        return self.g * (com[..., 1] @ self.masses)

    def centre_of_mass(self, q: Array) -> Array:
        """Centre of gravity ``(n, 2)``, (E.2)."""
        xp = array_namespace(q)
        com = self.positions(q, list(self.body_points))
        return xp.einsum("npi,p->ni", com, self.masses) / self.total_mass

    def angular_momentum(self, q: np.ndarray, dq: np.ndarray, about: np.ndarray) -> np.ndarray:
        """Angular momentum ``(n,)`` about the world points ``about`` ``(n, 2)``."""
        pts = list(self.body_points)
        p = self.positions(q, pts)
        v = self.velocities(q, dq, pts)
        da, _ = self.split_rate(dq)
        r = p - about[:, None, :]
        orbital = (r[..., 0] * v[..., 1] - r[..., 1] * v[..., 0]) @ self.masses
        return orbital + da @ self.inertias
