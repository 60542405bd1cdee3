"""Gait 3: a double support with heel and toe rotation, then a single support (§4.6, Figure 3.7).

One step, of duration T = D / v, is

1. **double support** (0 ≤ t ≤ T_ds = f·T): the front foot 1 pivots on its heel (the frame's origin),
   the rear foot 2 on its toe at (−d, 0); one cubic without via-point (§4.6.2);
2. **toe impact** (3.42) of the front foot (``"toe_knee_locked"`` (3.46) when the stance knee locks there);
3. **single support** (T_ds ≤ t ≤ T): foot 1 flat, a cubic with the via-point fixed at the thesis' q_int
   except the torso angle (§4.6.2.1);
4. **heel contact** of the swing foot with zero heel velocity (the thesis' NOTE, §4.6.2): no impulse;
   then the leg exchange E (4.12)–(4.13) gives the next double support's start.

D = d + L_p is the distance walked per step (the front heel advances from 0 to d + L_p); the criteria
are per metre walked, ``step_length`` is D. ``d`` is the heel-to-toe gap of the thesis (B.18).

Parametrisation (model.md §9, a regular one):

* ``ds_end``: (q1, q2, q3, q5) at the end of the double support, q_p1 = 0 (the front foot is flat at
  the toe impact); the thesis' 4. The rear-leg closure gives (q4, q_p2): toe 2 on (−d, 0).
* ``ds_velocity``: (q̇_p1, q̇1, q̇2, q̇3, q̇5) there; (q̇4, q̇_p2) from a still rear toe: the thesis' 5.
* ``ss_end``: the configuration before the heel contact (q_p2, q1, q2, q3, q4, q5), with one equality
  (the swing heel on the ground); d follows from it: the thesis' 4 + d.
* ``ss_velocity``: (q̇1, q̇2, q̇3, q̇5) there; (q̇_p2, q̇4) from a still swing heel (the NOTE), a 2×2 solve
  like (4.9). The thesis counts 6 velocities and imposes these 2 conditions afterwards.
* ``via``: the torso angle at mid-single-support; ``timing``: f = T_ds / T.
* optional: ``stiffness`` (K), ``r2x`` (the cubic R2x(t) for the energy criteria, as its values at
  τ = 0, ⅓, ⅔, 1 of the double support, in units of the weight: the 4 coefficients of §4.6.1 in a
  better-conditioned basis), ``peak_power`` (epigraph variables, as gaits 1/2).

Units of the vector: every entry O(1), as SLSQP needs (model.md §9): K in units of ``Scales.stiffness``
(100 N·m/rad) and the peak powers in units of ``Scales.power`` (100 W), unlike gaits 1/2, which hold
them in N·m/rad and W. With them in SI, SLSQP's first steps (unit quasi-Newton matrix) moved the motion
and hardly the peaks or K, and C_hex / C_s did not converge at 1.2 m/s. ``GaitResult.springs`` and the
criteria are in SI; :meth:`DoubleSupportGait.peak_powers` gives the peaks in W.

The free dimension is the thesis' 22 − 2 = 20 (the two heel-velocity conditions of the NOTE are solved,
not counted); with the knee locked 17 (β optimised) or 16, the thesis' 19 / 18 − 2.

Double support in between is a closed chain: the spline runs on the independent coordinates
(q_p1, q1, q2, q3, q5) and the rear leg's (q4, q_p2) follow from toe 2 held at (−d, 0) at every sample,
a two-link solve of shin and heel-to-toe lever. Unlike annex B.2's (q3, q4) (singular at a straight rear
knee, which the rear leg has at the start of the double support) it is singular only if the shin lines
up with the ankle-to-toe lever. Its rates and accelerations follow from differentiating the closure.

R2x: annex D's closed form (``r2x_closed_form=True``, the torque objective) or the cubic. SLSQP's line
search fails through the kinks of the closed form's clamps (measured at 1.2 m/s), so
:func:`~studies.gait.optimize.optimize_gait` searches with the cubic for every objective and, for C_Γ,
evaluates and re-checks the result with the closed form, which on the same motion can only lower C_Γ.

Springs: the activation mode (§5.5) says, per phase, which leg's joint has its spring engaged
(:data:`SPRING_MODES`); case B1 = ankle mode 6, B2 = knee mode 3, B3 = hip mode 4.

x positions reported (``cog_x``, ``zmp``) are in the single-support frame of the step: ankle 1 above
x = 0 when foot 1 is flat, so the double-support frame (heel 1 at 0) is shifted by −l_p.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
import pandas as pd

from multibody import Biped, leg_exchange_matrix
from multibody._arrays import Array, ArrayModule
from multibody.impacts import contact_jacobian, solve_impact
from multibody.kinematics import B_DS, B_SS
from multibody.support_dynamics import double_support_terms, optimal_r2x, zmp_moment

from .cases import KNEE_ANGLE_BOUNDS, CaseOptions
from .criteria import Criteria, compute_criteria, criterion, integrand_for_search, objective_names, peak_power_cost
from .double_support_design import DoubleSupportDesign
from .layout import Block, ParameterLayout
from .result import COORDINATES
from .single_support_gait import (
    SAMPLED_WITH_MARGIN,
    flat_foot_conditions,
    flat_impulse_conditions,
    joint_limit_conditions,
    trapezoid_weights,
)
from .spline import SplineBasis, uniform_grid
from .tuning import GAIT3_SCALES, SPRING_ROLES, GaitTuning

_B_SS_INV = np.linalg.inv(B_SS)
_E_DS = leg_exchange_matrix("double")

#: The thesis' fixed single-support via-point q_int = [q_p2, q1, q2, q3, q4] (rad), §4.6.2.1.
Q_INT = (-0.2749, 0.0060, 0.0302, 0.3103, -0.4163)

#: Spring activation modes of §5.5 (thesis-studies.txt) as data: per phase, the legs whose spring is
#: engaged. Leg 1 is the front leg in double support and the stance leg in single support; leg 2 the
#: rear leg, then the swing leg.
SPRING_MODES: dict[int, dict[str, tuple[str, ...]]] = {
    1: {"double": ("front", "rear"), "single": ("stance", "swing")},  # identical pair, always active
    2: {"double": (), "single": ("stance",)},  # stance leg, single support only
    3: {"double": ("front",), "single": ("stance",)},  # stance leg in SS and front leg in DS
    4: {"double": ("front", "rear"), "single": ("stance",)},  # both legs in DS, stance leg in SS
    5: {"double": ("rear",), "single": ("stance",)},  # stance leg in SS, rear leg in DS
    6: {"double": ("rear",), "single": ()},  # rear leg in DS only
}
#: Which joint role (3.28) a leg's joint is: index 0 of the pair (leg 1) or 1 (leg 2).
_LEG_SIDE = {"front": 0, "stance": 0, "rear": 1, "swing": 1}

#: Independent and dependent coordinates of double support, as indices of q_ds = [q_p1, q_p2, q1..q5].
_DS_INDEPENDENT = (0, 2, 3, 4, 6)  # q_p1, q1, q2, q3, q5
_DS_DEPENDENT = (5, 1)  # q4, q_p2: the rear leg below the knee, from toe 2 held
#: The rear-leg closure is a two-link chain (shin, ankle-to-toe lever); keep its knee-like angle away
#: from 0 and π, where the solve is singular: |cos κ| ≤ cos(this) (rad).
CLOSURE_MIN_ANGLE = 0.15

SAMPLED_WITH_MARGIN_3: frozenset[str] = SAMPLED_WITH_MARGIN | frozenset(
    {
        "double support: no take-off on both feet (4.17)",
        "double support: no slip on both feet (4.19)",
        "double support: rear leg within reach",
        "toe impact: front toe moves down before impact",
    }
)


def spring_mask(mode: int, joint: str) -> dict[str, np.ndarray]:
    """Per-phase 0/1 masks ``(6,)`` over the joint roles (3.28) of ``joint``'s springs in ``mode``."""
    if mode not in SPRING_MODES:
        raise ValueError(f"mode must be one of 1..6, got {mode!r}")
    if joint not in SPRING_ROLES:
        raise ValueError(f"joint must be 'ankle', 'knee' or 'hip', got {joint!r}")
    out = {}
    for phase, legs in SPRING_MODES[mode].items():
        mask = np.zeros(6)
        for leg in legs:
            mask[SPRING_ROLES[joint][_LEG_SIDE[leg]]] = 1.0
        out[phase] = mask
    return out


def _two_link(dx: Array, dy: Array, l_a: float, l_b: float, elbow: float, xp: ArrayModule) -> tuple:
    """Angles (φ_a, φ_b) with l_a (sin φ_a, −cos φ_a) + l_b (sin φ_b, −cos φ_b) = (dx, dy); and cos κ.

    The law of cosines of annex B, array-namespace version; cos κ is clipped just inside [−1, 1] so
    that the optimiser never sees NaN (a constraint keeps it away from there).
    """
    cos_k = (dx * dx + dy * dy - l_a**2 - l_b**2) / (2.0 * l_a * l_b)
    kappa = elbow * xp.arccos(xp.clip(cos_k, -1.0 + 1e-12, 1.0 - 1e-12))
    psi = xp.arctan2(dx, -dy)
    alpha = xp.arctan2(l_b * xp.sin(kappa), l_a + l_b * xp.cos(kappa))
    phi_a = psi + alpha
    return phi_a, phi_a - kappa, cos_k


class DoubleSupportGait(DoubleSupportDesign):
    """The optimisation problem of one gait-3 step at a given speed (see the module docstring).

    Args:
        speed: walking speed v (m/s), > 0.
        case: A, B1/B2/B3 (a spring, activation ``mode``; thesis defaults B1 6, B2 3, B3 4) or C1/C2
            (stance knee locked from the toe impact to the heel contact).
        objective: one of :func:`~studies.gait.criteria.objective_names`.
        biped: the robot.
        tuning: numerical choices.
    """

    gait = 3
    #: Default thesis modes of the gait-3 spring cases (§5.5).
    DEFAULT_MODES: ClassVar[dict[str, int]] = {"B1": 6, "B2": 3, "B3": 4}
    #: Clearance margins ramp from 0 at the contact instants over this share of a phase.
    CLEARANCE_RAMP = 0.1
    #: Double-support share of the step, f = T_ds / T: bounds (assumption: a walking, not running, gait).
    FRACTION_BOUNDS = (0.1, 0.5)

    def __init__(
        self,
        speed: float,
        case: CaseOptions,
        objective: str,
        biped: Biped,
        tuning: GaitTuning | None = None,
        r2x_closed_form: bool | None = None,
    ) -> None:
        if not (isinstance(speed, (int, float)) and np.isfinite(speed) and speed > 0):
            raise ValueError(f"speed must be a positive number of m/s, got {speed!r}")
        if objective not in objective_names():
            raise ValueError(f"objective must be one of {', '.join(objective_names())}; got {objective!r}")
        if case.case == "D":
            raise ValueError("case D (knee lock plus hip springs) is a gait-1/2 case; gait 3 has A, B1-B3, C1, C2")
        self.speed = float(speed)
        self.case = case
        self.objective = objective
        self.biped = biped
        self.tuning = tuning or GaitTuning()
        self.scales = GAIT3_SCALES
        self.mode = None
        if case.has_springs:
            self.mode = case.mode if case.mode is not None else self.DEFAULT_MODES[case.case]
            self.masks = spring_mask(self.mode, case.spring_joint or "")
        else:
            self.masks = {"double": np.zeros(6), "single": np.zeros(6)}
        self.impact_kind = "toe_knee_locked" if case.knee_locked else "toe"
        #: R2x by annex D's closed form (torque objective) or as an optimised cubic (§4.6.1).
        self.r2x_closed_form = objective == "torque" if r2x_closed_form is None else r2x_closed_form
        self.layout = self._build_layout()
        p = biped.params
        self._toe_lever = math.hypot(p.toe_length, p.h_p)
        self._toe_offset = math.atan2(p.toe_length, p.h_p)  # ψ = q_p2 + this, the ankle→toe direction
        ds, ss, gen = biped.double, biped.single, biped.general
        self._ds_knee2 = [ds.point_index("knee2")]
        self._ds_toe2 = [ds.point_index("toe2")]
        self._ds_feet = [ds.point_index("toe1"), ds.point_index("heel2")]
        self._ds_hip = [ds.point_index("hip")]
        self._ss_heel2 = [ss.point_index("heel2")]
        self._ss_swing = [ss.point_index("heel2"), ss.point_index("toe2")]
        self._gen_toe2 = [gen.point_index("toe2")]
        s_ind = np.zeros((5, 7))
        s_ind[np.arange(5), _DS_INDEPENDENT] = 1.0
        s_dep = np.zeros((2, 7))
        s_dep[np.arange(2), _DS_DEPENDENT] = 1.0
        self._s_ind, self._s_dep = s_ind, s_dep
        self._r2x_nodes = np.array([0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0])

    # ------------------------------------------------------------------ layout
    def _build_layout(self) -> ParameterLayout:
        locked = self.case.knee_locked
        ang, vel = 1.5, 8.0  # rad, rad/s: generous; the joint limits are constraints
        blocks = []

        def block(name: str, names: list[str], lo: float, hi: float, spread: float) -> Block:
            return Block(name, tuple(names), (lo,) * len(names), (hi,) * len(names), spread)

        blocks.append(block("ds_end", ["ds_q1", "ds_q3", "ds_q5"] if locked else ["ds_q1", "ds_q2", "ds_q3", "ds_q5"],
                            -ang, ang, 0.05))  # fmt: skip
        v = (
            ["ds_dq_p1", "ds_dq1", "ds_dq3", "ds_dq5"]
            if locked
            else ["ds_dq_p1", "ds_dq1", "ds_dq2", "ds_dq3", "ds_dq5"]
        )
        blocks.append(block("ds_velocity", v, -vel, vel, 0.2))
        names = ["ss_q_p2", "ss_q1", "ss_q3", "ss_q4", "ss_q5"] if locked else [f"ss_{c}" for c in COORDINATES]
        lower, upper = [-ang] * len(names), [ang] * len(names)
        if self.case.optimise_knee_angle:
            names.append("beta")
            lower.append(KNEE_ANGLE_BOUNDS[0])
            upper.append(KNEE_ANGLE_BOUNDS[1])
        blocks.append(Block("ss_end", tuple(names), tuple(lower), tuple(upper), 0.05))
        v = ["ss_dq1", "ss_dq3", "ss_dq5"] if locked else ["ss_dq1", "ss_dq2", "ss_dq3", "ss_dq5"]
        blocks.append(block("ss_velocity", v, -vel, vel, 0.2))
        blocks.append(block("via", ["via_q5"], -ang, ang, 0.05))
        blocks.append(Block("timing", ("ds_fraction",), (self.FRACTION_BOUNDS[0],), (self.FRACTION_BOUNDS[1],), 0.03))
        if self.case.optimise_stiffness:
            # In units of Scales.stiffness (100 N·m/rad), O(1) like the other parameters (model.md §9).
            unit = self.scales.stiffness
            blocks.append(Block("stiffness", ("K",), (0.0,), (self.case.k_max / unit,), 20.0 / unit))
        if not self.r2x_closed_form:
            blocks.append(block("r2x", [f"R2x_{i}" for i in range(4)], -1.0, 1.0, 0.02))
        if criterion(self.objective).kind == "peak":
            n_peak = 5 if (self.objective == "storage" and locked) else 6
            # In units of Scales.power (100 W), O(1) like the angles and rates (model.md §9): in W, SLSQP's
            # first steps (unit quasi-Newton matrix) moved the motion, not the peaks, and never recovered.
            unit = self.scales.power
            blocks.append(block("peak_power", [f"P{i}" for i in range(n_peak)], 0.0, 5.0e3 / unit, 10.0 / unit))
        return ParameterLayout(tuple(blocks))

    # ------------------------------------------------------------ unpacking
    def beta(self, x: Array) -> Array:
        """The knee lock angle β (rad): optimised (last entry of ``ss_end``) or fixed."""
        if self.case.optimise_knee_angle:
            return self.layout.get(x, "ss_end")[-1]
        return self.case.knee_angle

    def stiffness(self, x: Array, xp: ArrayModule, phase: str = "single") -> Array:
        """Per-role stiffness ``(6,)`` (N·m/rad) engaged in ``phase`` (``"double"`` or ``"single"``)."""
        if not self.case.has_springs:
            return xp.asarray(np.zeros(6))
        if self.case.optimise_stiffness:
            value = self.layout.get(x, "stiffness")[0] * self.scales.stiffness
        else:
            value = self.case.stiffness
        return xp.asarray(self.masks[phase]) * value

    def ss_end_configuration(self, x: Array, xp: ArrayModule) -> Array:
        e = self.layout.get(x, "ss_end")
        if self.case.knee_locked:
            b = self.beta(x)
            return xp.stack([e[0], e[1], e[1] + b, e[2], e[3], e[4]])
        return e

    def ds_end_independent(self, x: Array, xp: ArrayModule) -> tuple[Array, Array]:
        """(q_p1, q1, q2, q3, q5) and their rates at the end of the double support."""
        e, v = self.layout.get(x, "ds_end"), self.layout.get(x, "ds_velocity")
        zero = 0.0 * e[0]
        if self.case.knee_locked:
            b = self.beta(x)
            q = xp.stack([zero, e[0], e[0] + b, e[1], e[2]])
            dq = xp.stack([v[0], v[1], v[1], v[2], v[3]])  # the knee arrives locked: θ̇2 = 0
            return q, dq
        return xp.concatenate([xp.stack([zero]), e]), v

    def via_configuration(self, x: Array, xp: ArrayModule) -> Array:
        q5 = self.layout.get(x, "via")[0]
        qp2, q1, q2, q3, q4 = Q_INT
        if self.case.knee_locked:
            q2 = q1 + self.beta(x)  # the stance knee stays locked at β through the via-point
        return xp.stack([qp2 + 0.0 * q5, q1 + 0.0 * q5, q2 + 0.0 * q5, q3 + 0.0 * q5, q4 + 0.0 * q5, q5])

    def ss_end_velocity(self, x: Array, q_end: Array, xp: ArrayModule) -> Array:
        """q̇_ss before the heel contact: (q̇_p2, q̇4) from a still swing heel (the NOTE of §4.6.2)."""
        v = self.layout.get(x, "ss_velocity")
        dq1, dq2, dq3, dq5 = (v[0], v[0], v[1], v[2]) if self.case.knee_locked else (v[0], v[1], v[2], v[3])
        jac = self.biped.single.jacobians(q_end[None], self._ss_heel2)[0, 0]  # (2, 6)
        rhs = -(jac[:, 1] * dq1 + jac[:, 2] * dq2 + jac[:, 3] * dq3 + jac[:, 5] * dq5)
        dep = xp.linalg.solve(xp.stack([jac[:, 0], jac[:, 4]], axis=1), rhs)
        return xp.stack([dep[0], dq1, dq2, dq3, dep[1], dq5])

    # -------------------------------------------------------- closed chain
    def close_rear_leg(self, qi: Array, dqi: Array, ddqi: Array, d: Array, xp: ArrayModule) -> tuple:
        """Full q_ds, q̇_ds, q̈_ds ``(n, 7)`` from the independent ``(n, 5)``, toe 2 held at (−d, 0)."""
        ch = self.biped.double
        p = self.biped.params
        partial = qi @ self._s_ind
        knee2 = ch.positions(partial, self._ds_knee2)[:, 0]  # depends on q_p1, q1, q2, q3 only
        q4, psi, cos_k = _two_link(-d - knee2[:, 0], -knee2[:, 1], p.l4, self._toe_lever, -1.0, xp)
        q = partial + xp.stack([q4, psi - self._toe_offset], axis=1) @ self._s_dep
        jac = ch.jacobians(q, self._ds_toe2)[:, 0]  # (n, 2, 7)
        j_ind = jac[:, :, np.array(_DS_INDEPENDENT)]
        j_dep = jac[:, :, np.array(_DS_DEPENDENT)]
        dq_dep = xp.linalg.solve(j_dep, -xp.einsum("nij,nj->ni", j_ind, dqi)[..., None])[..., 0]
        dq = dqi @ self._s_ind + dq_dep @ self._s_dep
        bias = ch.accelerations(q, dq, 0.0 * dq, self._ds_toe2)[:, 0]  # J̇ q̇
        ddq_dep = xp.linalg.solve(j_dep, (-xp.einsum("nij,nj->ni", j_ind, ddqi) - bias)[..., None])[..., 0]
        ddq = ddqi @ self._s_ind + ddq_dep @ self._s_dep
        return q, dq, ddq, cos_k

    # -------------------------------------------------------------- grids
    def grids(self, n_grid: int, refinement: int = 1) -> tuple[SplineBasis, SplineBasis]:
        """(double-support, single-support) bases: ``n_grid`` samples in single support, about half in double."""
        n_ss = refinement * (n_grid - 1) + 1
        n_ds = refinement * ((n_grid - 1) // 2) + 1
        return SplineBasis.without_via_point(uniform_grid(n_ds)), SplineBasis.with_via_point(uniform_grid(n_ss))

    # -------------------------------------------------------------- one step
    def step(self, x: Array, grids: tuple[SplineBasis, SplineBasis], xp: ArrayModule) -> dict:
        """Everything about the step of parameters ``x`` on ``grids`` (numpy or JAX): the motion through the double
        support, the toe impact and the single support, then each phase's dynamics."""
        ds_basis, ss_basis = grids
        motion = self._motion(x, ds_basis, ss_basis, xp)
        ds = self._double_support_dynamics(x, ds_basis, motion, xp)
        ss = self._single_support_dynamics(x, ss_basis, motion, xp)
        out = {k: motion[k] for k in ("d", "gap", "T", "T_ds", "T_ss", "heel_height")}
        out.update(ds=ds, ss=ss)
        out.update(
            {
                k: motion[k]
                for k in (
                    "q_ds_start",
                    "dq_ds_start",
                    "q_ss_end",
                    "dq_ss_end",
                    "impulse",
                    "impulse_labels",
                    "rear_toe_velocity",
                    "rear_heel_lift",
                    "dq_minus_general",
                    "dq_plus_general",
                )
            }
        )
        return out

    def _motion(self, x: Array, ds_basis: SplineBasis, ss_basis: SplineBasis, xp: ArrayModule) -> dict:
        """The step's motion: the heel contact that ends it, the double support (closed chain), the toe impact
        (3.42) / (3.46) and the single support through the via-point."""
        biped, p = self.biped, self.biped.params
        ss, ds, gen = biped.single, biped.double, biped.general
        # Single-support end, the heel contact.
        q_se = self.ss_end_configuration(x, xp)
        dq_se = self.ss_end_velocity(x, q_se, xp)
        heel2 = ss.positions(q_se[None], self._ss_heel2)[0, 0]
        d = heel2[0] - p.toe_length  # heel-to-toe gap (B.18): swing heel ahead of the stance toe
        distance = heel2[0] + p.l_p  # walked per step: heel 1 (at −l_p) to heel 2
        duration = distance / self.speed
        frac = self.layout.get(x, "timing")[0]
        t_ds, t_ss = frac * duration, (1.0 - frac) * duration
        zero = 0.0 * q_se[:1]
        # Double-support start: leg exchange of [0, q_ss] (4.12); no impulse (zero heel velocity).
        q_d0 = _E_DS @ xp.concatenate([zero, q_se])
        dq_d0 = _E_DS @ xp.concatenate([zero, dq_se])
        ind = np.array(_DS_INDEPENDENT)
        qi_end, dqi_end = self.ds_end_independent(x, xp)
        boundary = xp.stack([q_d0[ind], t_ds * dq_d0[ind], qi_end, t_ds * dqi_end])
        qi, dqi, ddqi = ds_basis.evaluate(boundary, t_ds)
        q_ds, dq_ds, ddq_ds, cos_k = self.close_rear_leg(qi, dqi, ddqi, d, xp)
        # Boundary of the double support at its end, from its own closure (exact, one sample).
        q_de, dq_de, _, _ = self.close_rear_leg(qi_end[None], dqi_end[None], 0.0 * dqi_end[None], d, xp)
        # Toe impact (3.42) / (3.46) in general coordinates.
        hip = ds.positions(q_de, self._ds_hip)[:, 0]
        hip_v = ds.velocities(q_de, dq_de, self._ds_hip)[:, 0]
        q_gen = xp.concatenate([q_de, hip], axis=1)
        dq_gen = xp.concatenate([dq_de, hip_v], axis=1)
        jac, labels = contact_jacobian(gen, q_gen, self.impact_kind)
        dq_plus, impulse = solve_impact(gen.mass_matrix(q_gen), jac, dq_gen)
        # Single support.
        boundary = xp.stack([q_de[0, 1:], t_ss * dq_plus[0, 1:7], self.via_configuration(x, xp), q_se, t_ss * dq_se])
        q_ss, dq_ss, ddq_ss = ss_basis.evaluate(boundary, t_ss)
        return {
            "d": distance,
            "gap": d,
            "T": duration,
            "T_ds": t_ds,
            "T_ss": t_ss,
            "heel_height": heel2[1],
            "q_ds": q_ds,
            "dq_ds": dq_ds,
            "ddq_ds": ddq_ds,
            "closure_cos": cos_k,
            "q_ss": q_ss,
            "dq_ss": dq_ss,
            "ddq_ss": ddq_ss,
            "q_ds_start": q_d0,
            "dq_ds_start": dq_d0,
            "q_ss_end": q_se,
            "dq_ss_end": dq_se,
            "impulse": impulse[0],
            "impulse_labels": labels,
            "rear_toe_velocity": gen.velocities(q_gen, dq_plus, self._gen_toe2)[0, 0],
            # The rear heel starts flat and still: its upward acceleration at τ = 0 must not be negative.
            "rear_heel_lift": ds.accelerations(q_ds[:1], dq_ds[:1], ddq_ds[:1], self._ds_feet[1:])[0, 0, 1],
            "dq_minus_general": dq_gen[0],
            "dq_plus_general": dq_plus[0],
        }

    def _double_support_dynamics(self, x: Array, ds_basis: SplineBasis, motion: dict, xp: ArrayModule) -> dict:
        """Torques and reactions through the double support, (3.15)–(3.19), annex D (R2x closed form or cubic)."""
        p, ds = self.biped.params, self.biped.double
        q_ds, dq_ds, ddq_ds = motion["q_ds"], motion["dq_ds"], motion["ddq_ds"]
        e_g, f_g, m2y, n_y, sum_f, _toe_x = double_support_terms(ds, q_ds, dq_ds, ddq_ds)
        angles_ds, _ = ds.split(q_ds)
        rates_ds, _ = ds.split_rate(dq_ds)
        theta_ds, rate_ds = angles_ds @ B_DS, rates_ds @ B_DS
        spring_ds = theta_ds * self.stiffness(x, xp, "double")
        if self.r2x_closed_form:
            r2x, _ok = optimal_r2x(e_g + spring_ds, f_g, m2y, n_y, sum_f[:, 0], sum_f[:, 1], p.mu)
        else:
            r2x = (self._r2x_matrix(ds_basis.tau) @ self.layout.get(x, "r2x")) * p.weight
        joint_ds = e_g + f_g * r2x[:, None]
        torque_ds = joint_ds + spring_ds
        r2y = m2y + n_y * r2x
        feet_ds = ds.positions(q_ds, self._ds_feet)[..., 1]
        return {
            "tau": ds_basis.tau,
            "weights": trapezoid_weights(ds_basis.tau),
            "q": q_ds,
            "dq": dq_ds,
            "ddq": ddq_ds,
            "theta": theta_ds,
            "theta_rate": rate_ds,
            "joint_torque": joint_ds,
            "spring_torque": spring_ds,
            "torque": torque_ds,
            "power": torque_ds * rate_ds,
            "R1": xp.stack([sum_f[:, 0] - r2x, sum_f[:, 1] - r2y], axis=1),
            "R2": xp.stack([r2x, r2y], axis=1),
            "toe1_y": feet_ds[:, 0],
            "heel2_y": feet_ds[:, 1],
            "closure_cos": motion["closure_cos"],
        }

    def _single_support_dynamics(self, x: Array, ss_basis: SplineBasis, motion: dict, xp: ArrayModule) -> dict:
        """Torques, the stance-foot reaction and the ZMP through the single support, (3.9)–(3.14)."""
        p, ss = self.biped.params, self.biped.single
        q_ss, dq_ss, ddq_ss = motion["q_ss"], motion["dq_ss"], motion["ddq_ss"]
        joint_ss, reaction = ss.link_forces(q_ss, dq_ss, ddq_ss, transform=_B_SS_INV)
        angles_ss, _ = ss.split(q_ss)
        rates_ss, _ = ss.split_rate(dq_ss)
        theta_ss, rate_ss = angles_ss @ B_DS, rates_ss @ B_DS
        spring_ss = theta_ss * self.stiffness(x, xp, "single")
        torque_ss = joint_ss + spring_ss
        if self.case.knee_locked:
            torque_ss = torque_ss * xp.asarray([1.0, 0.0, 1.0, 1.0, 1.0, 1.0])  # the lock carries the knee
        swing = ss.positions(q_ss, self._ss_swing)[..., 1]
        return {
            "tau": ss_basis.tau,
            "weights": trapezoid_weights(ss_basis.tau),
            "q": q_ss,
            "dq": dq_ss,
            "ddq": ddq_ss,
            "theta": theta_ss,
            "theta_rate": rate_ss,
            "joint_torque": joint_ss,
            "spring_torque": spring_ss,
            "torque": torque_ss,
            "power": torque_ss * rate_ss,
            "R1": reaction,
            "zmp_moment": zmp_moment(p, joint_ss[:, 0], reaction[:, 0]),
            "knee_lock_torque": (joint_ss + spring_ss)[:, 1] if self.case.knee_locked else 0.0 * reaction[:, 0],
            "heel2_y": swing[:, 0],
            "toe2_y": swing[:, 1],
        }

    def _r2x_matrix(self, tau: np.ndarray) -> np.ndarray:
        """Lagrange basis ``(n, 4)`` of the cubic R2x(τ) through its values at the nodes τ = 0, ⅓, ⅔, 1."""
        nodes = self._r2x_nodes
        out = np.ones((tau.size, 4))
        for i in range(4):
            for j in range(4):
                if i != j:
                    out[:, i] *= (tau - nodes[j]) / (nodes[i] - nodes[j])
        return out

    # -------------------------------------------------- constraints, objective
    def _ramp(self, tau: np.ndarray, start: bool, end: bool) -> np.ndarray:
        r = np.ones_like(tau)
        if start:
            r = np.minimum(r, tau / self.CLEARANCE_RAMP)
        if end:
            r = np.minimum(r, (1.0 - tau) / self.CLEARANCE_RAMP)
        return np.clip(r, 0.0, 1.0)

    def margin_profile(self, name: str, size: int, grids: Any) -> np.ndarray:
        """Weight (0..1) of the optimiser's margin on each row of group ``name`` (as gaits 1/2)."""
        tau_ds, tau_ss = grids[0].tau, grids[1].tau
        if name in SAMPLED_WITH_MARGIN_3:
            return np.ones(size)
        if name == "swing heel and toe above the ground (4.20)":
            ramp = self._ramp(tau_ss[1:-1], True, True)
            return np.concatenate([ramp, ramp])
        if name == "double support: front toe and rear heel above the ground (4.20)":
            return np.concatenate([self._ramp(tau_ds[:-1], False, True), self._ramp(tau_ds[1:], True, False)])
        return np.zeros(size)

    def constraint_groups(self, x: Array, step: dict, xp: ArrayModule) -> tuple[list, list]:
        """Named equality (= 0) and inequality (≥ 0) constraints, scaled, of both phases (§4.9)."""
        p, sc = self.biped.params, self.scales
        w = p.weight
        ds, ss = step["ds"], step["ss"]
        torque = xp.concatenate([ds["torque"], ss["torque"]])
        rate = xp.concatenate([ds["theta_rate"], ss["theta_rate"]])
        theta = xp.concatenate([ds["theta"], ss["theta"]])
        r1, r2 = ds["R1"], ds["R2"]
        eq = [("swing heel on the ground at heel contact", xp.reshape(step["heel_height"] / sc.length, (1,)))]
        c_lim = math.cos(CLOSURE_MIN_ANGLE)
        ineq = [
            *joint_limit_conditions(p.limits, torque, rate, theta),
            ("double support: no take-off on both feet (4.17)", xp.concatenate([r1[:, 1], r2[:, 1]]) / w),
            (
                "double support: no slip on both feet (4.19)",
                xp.concatenate([(p.mu * r1[:, 1]) ** 2 - r1[:, 0] ** 2, (p.mu * r2[:, 1]) ** 2 - r2[:, 0] ** 2]) / w**2,
            ),
            (
                "double support: front toe and rear heel above the ground (4.20)",
                # Not the instants where they are 0 by construction (toe 1 at the toe impact, heel 2 at the
                # start): a row that is identically 0 has no gradient, and its rounding (±1e-17) makes
                # SLSQP's linearised subproblem incompatible.
                xp.concatenate([ds["toe1_y"][:-1], ds["heel2_y"][1:]]) / sc.length,
            ),
            (
                "double support: rear leg within reach",
                xp.concatenate([c_lim - ds["closure_cos"], c_lim + ds["closure_cos"]]),
            ),
            *flat_foot_conditions(p, ss["R1"], ss["zmp_moment"]),
            (
                "swing heel and toe above the ground (4.20)",
                xp.concatenate([ss["heel2_y"][1:-1], ss["toe2_y"][1:-1]]) / sc.length,
            ),
            ("step length", xp.reshape((step["d"] - self.tuning.min_step_length) / sc.length, (1,))),
            ("feet apart in double support (B.18)", xp.reshape(step["gap"] / sc.length, (1,))),
        ]
        ineq += flat_impulse_conditions(p, sc, step["impulse"], "toe impact", xp)
        ineq += [
            (
                "toe impact: rear toe leaves the ground (4.25)",
                xp.reshape(step["rear_toe_velocity"][1] / sc.speed, (1,)),
            ),
            ("toe impact: front toe moves down before impact", xp.reshape(-step["dq_minus_general"][0], (1,))),
            (
                "double support: rear heel rises from the flat foot",
                xp.reshape(step["rear_heel_lift"] / sc.length, (1,)),
            ),
        ]
        if self.layout.has("peak_power"):
            ineq.append(("peak power epigraph", self._peak_constraints(x, step, xp)))
        return eq, ineq

    def _integral(self, step: dict, ds_values: Array, ss_values: Array) -> Array:
        """∫ over the step of per-sample values given on both grids (trapezoid per phase)."""
        return step["T_ds"] * (step["ds"]["weights"] @ ds_values) + step["T_ss"] * (step["ss"]["weights"] @ ss_values)

    def peak_powers(self, x: Array) -> Array:
        """The peak-power epigraph variables in W (the vector holds them in units of ``Scales.power``)."""
        return self.layout.get(x, "peak_power") * self.scales.power

    def _peak_constraints(self, x: Array, step: dict, xp: ArrayModule) -> Array:
        sc = self.scales
        peak = self.peak_powers(x)
        power = xp.concatenate([step["ds"]["power"], step["ss"]["power"]])
        if self.objective == "storage" and self.case.knee_locked:
            roles = [0, 2, 3, 5]
            p_roles = xp.stack([peak[0], peak[1], peak[2], peak[3]])
            rows = [((p_roles - power[:, roles]) / sc.power).ravel(), ((p_roles + power[:, roles]) / sc.power).ravel()]
            knee = peak[4]
            width = self.tuning.storage_smoothing

            def excess(pw: Array) -> Array:
                demand = xp.sqrt(pw**2 + width**2)
                return width * xp.logaddexp(0.0, (demand - knee) / width)  # softplus ≈ max(0, |p| − P)

            # (6.20) over the physical knee's two-step cycle: stores while locked (T_is = T_ss), spends
            # as the front knee in double support and as the swing knee (role 5) through the next step.
            ds_p, ss_p = step["ds"]["power"], step["ss"]["power"]
            spent = self._integral(step, excess(ds_p[:, 1]) + excess(ds_p[:, 4]), excess(ss_p[:, 4]))
            stored = knee * step["T_ss"] - spent
            rows.append(xp.reshape(stored / (sc.power * step["T"]), (1,)))
            return xp.concatenate(rows)
        return xp.concatenate([((peak - power) / sc.power).ravel(), ((peak + power) / sc.power).ravel()])

    def objective_value(self, x: Array, step: dict, xp: ArrayModule) -> Array:
        """The optimised criterion (smooth surrogate where needed), divided by its scale."""
        d, duration = step["d"], step["T"]
        ds, ss = step["ds"], step["ss"]
        c = criterion(self.objective)
        if c.kind == "integral":

            def integrand(phase: dict) -> Array:
                return integrand_for_search(c, phase["torque"], phase["power"], xp, self.tuning)

            value = self._integral(step, integrand(ds), integrand(ss)) / d
        else:
            knee_stores = self.objective == "storage" and self.case.knee_locked
            value = peak_power_cost(self.peak_powers(x), duration, d, knee_stores, xp)
        return value / self.scales.objective_scale(self.objective)

    # ------------------------------------------------------------ results
    def criteria(self, step: dict) -> Criteria:
        """Every criterion from the step's time series (both phases), exact definitions."""
        t, torque, rate = self.series(step)
        return compute_criteria(
            t,
            torque,
            rate,
            float(step["d"]),
            self.biped.params.weight,
            self.case.knee_locked,
            knee_storing_time=float(step["T_ss"]) if self.case.knee_locked else None,
        )

    def series(self, step: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """t, Γ and θ̇ of the whole step (the phase boundary appears twice: before and after the toe impact)."""
        ds, ss = step["ds"], step["ss"]
        t = np.concatenate([ds["tau"] * step["T_ds"], step["T_ds"] + ss["tau"] * step["T_ss"]])
        return (
            t,
            np.concatenate([ds["torque"], ss["torque"]]),
            np.concatenate([ds["theta_rate"], ss["theta_rate"]]),
        )

    def trajectory(self, step: dict) -> pd.DataFrame:
        """One row per sample of both phases (see the module docstring for frames)."""
        p = self.biped.params
        ds, ss = step["ds"], step["ss"]
        n_ds, n_ss = ds["q"].shape[0], ss["q"].shape[0]
        t, torque, rate = self.series(step)
        zeros_ss = np.zeros((n_ss, 1))

        def full(ds_arr: np.ndarray, ss_arr: np.ndarray) -> np.ndarray:
            return np.concatenate([ds_arr, np.concatenate([zeros_ss, ss_arr], axis=1)])

        cols: dict[str, object] = {"t": t, "phase": ["double"] * n_ds + ["single"] * n_ss}
        names = ("q_p1", *COORDINATES)
        for prefix, key in (("", "q"), ("dq_", "dq"), ("ddq_", "ddq")):
            arr = full(ds[key], ss[key])
            for j, c in enumerate(names):
                cols[f"{prefix}{c}"] = arr[:, j]
        for label, key in (
            ("theta", "theta"),
            ("dtheta", "theta_rate"),
            ("torque", "torque"),
            ("spring_torque", "spring_torque"),
        ):
            arr = np.concatenate([ds[key], ss[key]])
            for i in range(6):
                cols[f"{label}_{i + 1}"] = arr[:, i]
        cols["knee_lock_torque"] = np.concatenate([np.zeros(n_ds), ss["knee_lock_torque"] * np.ones(n_ss)])
        cols["R1x"] = np.concatenate([ds["R1"][:, 0], ss["R1"][:, 0]])
        cols["R1y"] = np.concatenate([ds["R1"][:, 1], ss["R1"][:, 1]])
        cols["R2x"] = np.concatenate([ds["R2"][:, 0], np.zeros(n_ss)])
        cols["R2y"] = np.concatenate([ds["R2"][:, 1], np.zeros(n_ss)])
        toe2_x_ds = -float(step["gap"])
        with np.errstate(divide="ignore", invalid="ignore"):
            zmp_ds = (toe2_x_ds * ds["R2"][:, 1]) / (ds["R1"][:, 1] + ds["R2"][:, 1]) - p.l_p  # (3.20)
            zmp_ss = ss["zmp_moment"] / ss["R1"][:, 1]
        cols["zmp"] = np.concatenate([zmp_ds, zmp_ss])
        cog_ds = self.biped.double.centre_of_mass(ds["q"]) - np.array([p.l_p, 0.0])
        cog_ss = self.biped.single.centre_of_mass(ss["q"])
        cog = np.concatenate([cog_ds, cog_ss])
        cols["cog_x"], cols["cog_y"] = cog[:, 0], cog[:, 1]
        ds_heel2 = ds["heel2_y"]
        cols["heel2_y"] = np.concatenate([ds_heel2, ss["heel2_y"]])
        cols["toe2_y"] = np.concatenate([np.zeros(n_ds), ss["toe2_y"]])
        cols["toe1_y"] = np.concatenate([ds["toe1_y"], np.zeros(n_ss)])
        del torque, rate
        return pd.DataFrame(cols)

    def impact_summary(self, step: dict) -> dict[str, float]:
        return {lab: float(v) for lab, v in zip(step["impulse_labels"], step["impulse"], strict=True)}

    # ------------------------------------------------------------ the optimiser's hooks (studies.gait.problem)
    #: A start far from feasible is restored first (its linearised subproblem is often incompatible there), and
    #: SLSQP is restarted after exit modes 4 (incompatible constraints, near feasible points) and 8.
    RESTORE_BEFORE_SOLVE = True
    RESTART_ON: tuple[int, ...] = (4, 8)

    def report_problem(self) -> DoubleSupportGait:
        """The problem a result is evaluated and re-checked with: for C_Γ the same problem with annex D's
        closed-form R2x (it can only lower C_Γ on the same motion); else this one."""
        if self.objective == "torque" and not self.r2x_closed_form:
            return DoubleSupportGait(self.speed, self.case, self.objective, self.biped, r2x_closed_form=True)
        return self

    def prelude_problem(self) -> DoubleSupportGait | None:
        """With a peak criterion, the C_Γ search problem of the same case: a start that fails directly is tried
        again from where that problem takes it (:func:`studies.gait.optimize.optimize_gait`)."""
        if not self.layout.has("peak_power"):
            return None
        return DoubleSupportGait(self.speed, self.case, "torque", self.biped, r2x_closed_form=False)

    def result_fields(self, x: np.ndarray, step: dict, finite: bool) -> dict:
        """The :class:`~studies.gait.result.GaitResult` fields of gait 3: toe impact, β, springs per phase,
        double-support time and the heel-to-toe gap."""
        return {
            "impact": self.impact_summary(step) if finite else {},
            "knee_lock_angle": float(self.beta(x)) if self.case.knee_locked else None,
            "springs": [float(k) for k in np.asarray(self.stiffness(x, np, "single"))],
            "double_support_time": float(step["T_ds"]),
            "foot_gap": float(step["gap"]),
            "spring_mode": self.mode,
            "springs_double_support": [float(k) for k in np.asarray(self.stiffness(x, np, "double"))],
        }
