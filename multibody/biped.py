"""The public face of the analytic model: :class:`Biped`.

Every method checks its arguments (shape, finiteness, choices) and raises a
``ValueError`` naming the argument; the kernels behind it are in
:mod:`multibody.chain`, :mod:`multibody.support_dynamics`,
:mod:`multibody.impacts`, :mod:`multibody.forward_dynamics` and
:mod:`multibody.inverse_geometry`. Arrays are ``(n, k)`` over samples; a
single sample ``(k,)`` gives results without the sample axis.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from . import impacts as _impacts
from . import inverse_geometry as _igm
from ._arrays import Array
from ._checks import as_samples, choice, same_length
from .chain import PlanarChain
from .forward_dynamics import ForwardDynamics, forward_dynamics
from .kinematics import B_DS, B_GENERAL, B_SS, POINT_NAMES, build_chain, joint_angles
from .parameters import HYDROID, BipedParameters
from .springs import Springs
from .support_dynamics import DoubleSupportDynamics, SingleSupportDynamics, double_support, single_support

SUPPORTS: tuple[str, ...] = ("general", "single", "double")
_WIDTH = {"general": 9, "single": 6, "double": 7}
_ACTUATION = {"general": B_GENERAL, "single": B_SS, "double": B_DS}


def _squeeze(obj: Any, single: bool) -> Any:
    """Drop the sample axis of every array field when the input was one sample."""
    if not single:
        return obj
    if isinstance(obj, np.ndarray):
        return obj[0]
    changes = {
        f.name: getattr(obj, f.name)[0] for f in dataclasses.fields(obj) if isinstance(getattr(obj, f.name), np.ndarray)
    }
    return dataclasses.replace(obj, **changes)


class Biped:
    """The 7-link planar biped: kinematics, Lagrange dynamics, reactions, ZMP, impacts, inverse geometry.

    Args:
        params: the robot, :data:`multibody.HYDROID` by default.

    Attributes:
        params: the parameters.
        general, single, double: the planar chains of the general model (9
            coordinates), single support (6) and double support (7).
    """

    def __init__(self, params: BipedParameters = HYDROID) -> None:
        if not isinstance(params, BipedParameters):
            raise ValueError(f"params must be a BipedParameters, got {type(params).__name__}")
        self.params = params
        self.general = build_chain(params, "general")
        self.single = build_chain(params, "single")
        self.double = build_chain(params, "double")

    # ---------------------------------------------------------------- helpers
    def chain(self, support: str) -> PlanarChain:
        """The chain of ``support`` (``"general"``, ``"single"`` or ``"double"``)."""
        return getattr(self, choice("support", support, SUPPORTS))

    def _q(self, name: str, value: object, support: str) -> tuple[np.ndarray, bool]:
        return as_samples(name, value, _WIDTH[choice("support", support, SUPPORTS)])

    def _state(self, support: str, **arrays: object) -> tuple[list[np.ndarray], bool]:
        checked = {k: self._q(k, v, support) for k, v in arrays.items()}
        same_length(**{k: v[0] for k, v in checked.items()})
        singles = {v[1] for v in checked.values()}
        return [v[0] for v in checked.values()], singles == {True}

    @staticmethod
    def _springs(springs: object) -> Springs | None:
        if springs is not None and not isinstance(springs, Springs):
            raise ValueError(f"springs must be a multibody.Springs or None, got {type(springs).__name__}")
        return springs

    # ------------------------------------------------------------- kinematics
    def positions(self, q: object, support: str = "general", points: tuple[str, ...] = POINT_NAMES) -> dict:
        """World positions of named points, ``{name: (n, 2)}`` (annex C, (E.1))."""
        ch = self.chain(support)
        (qa,), single = self._state(support, q=q)
        idx = [ch.point_index(p) for p in points]
        pos = ch.positions(qa, idx)
        return {name: _squeeze(pos[:, i], single) for i, name in enumerate(points)}

    def jacobian(self, point: str, q: object, support: str = "general") -> np.ndarray:
        """Jacobian ``(n, 2, k)`` of a named point in the coordinates of ``support`` (annex C)."""
        ch = self.chain(support)
        (qa,), single = self._state(support, q=q)
        return _squeeze(ch.jacobians(qa, [ch.point_index(point)])[:, 0], single)

    def foot_jacobian(self, q: object, foot: int) -> np.ndarray:
        """Flat-foot Jacobian ``(n, 3, 9)`` of foot 1 or 2 in general coordinates, (C.3), (C.13)."""
        if foot not in (1, 2):
            raise ValueError(f"foot must be 1 or 2, got {foot!r}")
        (qa,), single = self._state("general", q=q)
        return _squeeze(_impacts.flat_foot_jacobian(self.general, qa, foot), single)

    @staticmethod
    def knee_jacobian(leg: int) -> np.ndarray:
        """Knee Jacobian ``(9,)``: the row of the relative knee angle of leg 1 (θ2) or 2 (θ5), (C.5)."""
        if leg not in (1, 2):
            raise ValueError(f"leg must be 1 or 2, got {leg!r}")
        return _impacts.KNEE_JACOBIAN[leg].copy()

    def centre_of_mass(self, q: object, support: str = "general") -> np.ndarray:
        """Centre of gravity ``(n, 2)``, (E.2)."""
        (qa,), single = self._state(support, q=q)
        return _squeeze(self.chain(support).centre_of_mass(qa), single)

    def joint_angles(self, q: object, support: str = "general") -> np.ndarray:
        """Relative joint angles θ_1..θ_6 ``(n, 6)``, (3.28)."""
        (qa,), single = self._state(support, q=q)
        angles, _ = self.chain(support).split(qa)
        return _squeeze(joint_angles(angles), single)

    def joint_rates(self, dq: object, support: str = "general") -> np.ndarray:
        """Relative joint velocities θ̇ ``(n, 6)``."""
        (dqa,), single = self._state(support, dq=dq)
        rates, _ = self.chain(support).split_rate(dqa)
        return _squeeze(joint_angles(rates), single)

    def to_general(
        self, q: object, dq: object | None = None, ddq: object | None = None, support: str = "single"
    ) -> tuple[np.ndarray, ...]:
        """General coordinates (and rates) of a single- or double-support state, hip in that support's frame."""
        support = choice("support", support, ("single", "double"))
        ch = self.chain(support)
        given = {k: v for k, v in {"q": q, "dq": dq, "ddq": ddq}.items() if v is not None}
        arrays, single = self._state(support, **given)
        qa = arrays[0]
        hip = [ch.point_index("hip")]
        angles, _ = ch.split(qa)
        out = [np.concatenate([angles, ch.positions(qa, hip)[:, 0]], axis=1)]
        if len(arrays) > 1:
            rates, _ = ch.split_rate(arrays[1])
            out.append(np.concatenate([rates, ch.velocities(qa, arrays[1], hip)[:, 0]], axis=1))
        if len(arrays) > 2:
            acc, _ = ch.split_rate(arrays[2])
            out.append(np.concatenate([acc, ch.accelerations(qa, arrays[1], arrays[2], hip)[:, 0]], axis=1))
        return tuple(_squeeze(o, single) for o in out)

    # --------------------------------------------------------------- dynamics
    def mass_matrix(self, q: object, support: str = "general") -> np.ndarray:
        """Inertia matrix A(q): ``(n, 9) → (n, 9, 9)`` for the general model, (3.6), (3.25)."""
        (qa,), single = self._state(support, q=q)
        return _squeeze(self.chain(support).mass_matrix(qa), single)

    def coriolis_matrix(self, q: object, dq: object, support: str = "general") -> np.ndarray:
        """C(q, q̇) ``(n, k, k)`` by Christoffel symbols, (3.30)."""
        (qa, dqa), single = self._state(support, q=q, dq=dq)
        return _squeeze(self.chain(support).coriolis_matrix(qa, dqa), single)

    def gravity_vector(self, q: object, support: str = "general") -> np.ndarray:
        """G(q) ``(n, k)``, (3.31)."""
        (qa,), single = self._state(support, q=q)
        return _squeeze(self.chain(support).gravity_vector(qa), single)

    @staticmethod
    def actuation_matrix(support: str = "general") -> np.ndarray:
        """B ``(k, 6)``: (3.29) for double support, its last six rows for single support."""
        return _ACTUATION[choice("support", support, SUPPORTS)].copy()

    def single_support(
        self, q: object, dq: object, ddq: object, springs: Springs | None = None
    ) -> SingleSupportDynamics:
        """Inverse dynamics in single support: Γ (3.9), R1 (3.11), ZMP (3.14).

        Args:
            q, dq, ddq: ``(n, 6)`` in the order ``[q_p2, q1, q2, q3, q4, q5]``.
            springs: parallel springs (3.21); ``.torque`` is then what the actuators still provide.
        """
        (qa, dqa, ddqa), single = self._state("single", q=q, dq=dq, ddq=ddq)
        out = single_support(self.single, self.params, qa, dqa, ddqa, self._springs(springs))
        return _squeeze(out, single)

    def double_support(
        self,
        q: object,
        dq: object,
        ddq: object,
        R2x: object | None = None,
        springs: Springs | None = None,
    ) -> DoubleSupportDynamics:
        """Inverse dynamics in double support (3.15)–(3.20).

        Args:
            q, dq, ddq: ``(n, 7)`` in the order ``[q_p1, q_p2, q1, q2, q3, q4, q5]``.
            R2x: horizontal reaction on the rear toe ``(n,)`` or a scalar (N); ``None``
                chooses it by annex D (min ΓᵀΓ with no-take-off and no-slip clamps).
            springs: parallel springs (3.21).
        """
        (qa, dqa, ddqa), single = self._state("double", q=q, dq=dq, ddq=ddq)
        r2x = None
        if R2x is not None:
            r2x = np.asarray(R2x, dtype=float).reshape(-1)
            if r2x.size not in (1, qa.shape[0]):
                raise ValueError(f"R2x: expected a scalar or {qa.shape[0]} values (one per sample), got {r2x.size}")
            if not np.all(np.isfinite(r2x)):
                raise ValueError("R2x: non-finite value")
            r2x = np.broadcast_to(r2x, (qa.shape[0],))
        out = double_support(self.double, self.params, qa, dqa, ddqa, r2x, self._springs(springs))
        return _squeeze(out, single)

    def forward_dynamics(
        self, q: object, dq: object, torque: object, support: str = "single", springs: Springs | None = None
    ) -> ForwardDynamics:
        """q̈ from the actuator torques ``(n, 6)``; passive with ``torque = 0``."""
        (qa, dqa), single = self._state(choice("support", support, SUPPORTS), q=q, dq=dq)
        tq, _ = as_samples("torque", torque, 6)
        if tq.shape[0] == 1 and qa.shape[0] > 1:
            tq = np.broadcast_to(tq, (qa.shape[0], 6))
        same_length(q=qa, torque=tq)
        out = forward_dynamics(self.chain(support), support, qa, dqa, tq, self._springs(springs))
        return _squeeze(out, single)

    def energy(self, q: object, dq: object, support: str = "single", springs: Springs | None = None) -> np.ndarray:
        """Total mechanical energy ``(n,)``: kinetic (3.3) + gravity (3.5) + springs (3.23), in J."""
        (qa, dqa), single = self._state(choice("support", support, SUPPORTS), q=q, dq=dq)
        ch = self.chain(support)
        total = ch.kinetic_energy(qa, dqa) + ch.potential_energy(qa)
        springs = self._springs(springs)
        if springs is not None:
            angles, _ = ch.split(qa)
            total = total + springs.energy(joint_angles(angles))
        return _squeeze(total, single)

    # ---------------------------------------------------------------- impacts
    def impact(self, kind: str, q: Array, dq: Array, friction: Array = None) -> _impacts.ImpactResult:
        """Impact map in general coordinates (3.35), (3.39), (3.42), (3.45), (3.46).

        Args:
            kind: one of ``"flat"``, ``"heel"``, ``"toe"``, ``"flat_knee_locked"``, ``"toe_knee_locked"``,
                ``"rear_toe"``, ``"rear_toe_knee_locked"``, ``"rear_heel"``, ``"rear_heel_knee_locked"``
                (see :mod:`multibody.impacts` for what each holds).
            q, dq: general coordinates and pre-impact velocity, ``(9,)`` or ``(n, 9)``.
            friction: c = ±μ (scalar, or one per state): the rear toe slides through the impact
                (:mod:`multibody.impacts`, "Sliding rear toe").
        """
        kind = choice("kind", kind, _impacts.IMPACT_KINDS)
        (qa, dqa), single = self._state("general", q=q, dq=dq)
        return _squeeze(_impacts.impact(self.general, kind, qa, dqa, friction), single)

    # ------------------------------------------------------ inverse geometry
    def flat_feet_configuration(
        self,
        x_h: Array,
        y_h: Array,
        q5: Array,
        d: Array,
        elbow_stance: int = 1,
        elbow_swing: int = 1,
        unreachable: str = "raise",
    ) -> np.ndarray:
        """``q_ss (n, 6)`` with both feet flat, hip at (x_h, y_h) from the stance ankle, step d (annex B.1).

        See :func:`multibody.inverse_geometry.flat_feet`.
        """
        return _igm.flat_feet(self.params, x_h, y_h, q5, d, elbow_stance, elbow_swing, unreachable)

    def heel_toe_configuration(
        self,
        q_p1: Array,
        q_p2: Array,
        q1: Array,
        q2: Array,
        q5: Array,
        d: Array,
        elbow: int = 1,
        unreachable: str = "raise",
    ) -> np.ndarray:
        """``q_ds (n, 7)`` with heel 1 and toe 2 on the ground, d apart (annex B.2).

        See :func:`multibody.inverse_geometry.heel_toe`.
        """
        return _igm.heel_toe(self.params, q_p1, q_p2, q1, q2, q5, d, elbow, unreachable)

    def summary(self) -> str:
        """A short text description of the robot."""
        p = self.params
        return (
            f"7-link planar biped: total mass {p.total_mass:.3f} kg, leg {p.l1 + p.l2:.3f} m, "
            f"foot {p.L_p:.3f} m (heel {p.l_p:.4f} m behind the ankle), μ = {p.mu}, g = {p.g}"
        )
