"""Gaits 1 and 2: one single-support phase per step, closed by a leg exchange (chapter 4, §4.4–§4.5).

The optimisation vector (:class:`~studies.gait.layout.ParameterLayout`) is made of blocks:

* ``end``: the configuration at the end of the step, both feet flat. Following
  model.md §9 these are the joint angles (q1, q2, q3, q4, q5), not the thesis'
  (x_h, y_h, q5, d) of the inverse geometric model, whose elbow solution is
  singular at the straight knees optima favour. One equality constraint keeps
  the swing foot on the ground; the step length d follows from the forward
  kinematics. The free dimension is the thesis' 4. With the knee locked the
  block is (q1, q4, q5[, β]), q2 = q1 + β, q3 = q4 + β (both knees at β at the
  transition), the thesis' 3.
* ``velocity``: the end velocities: all six (gait 2) or torso and stance leg
  (gait 1, the swing leg from a still swing foot (4.6)–(4.9)); with the knee
  locked q̇2 = q̇1.
* ``via``: the configuration at mid-step (six, five with the knee locked).
* ``stiffness``: the spring K when optimised.
* ``peak_power``: auxiliary epigraph variables for the peak-power criteria
  (6.18)–(6.20), so that their max becomes smooth constraints.

The initial state of the step follows from the end state: positions by the
leg exchange E (4.3), velocities by E alone (gait 1, (4.4)) or by the impact
(3.35)/(3.45) then E (gait 2, (4.10)). Cyclicity therefore holds by
construction. Every array expression runs with numpy (results) and JAX
(exact derivatives for the optimiser).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from multibody import Biped, leg_exchange_matrix
from multibody._arrays import Array, ArrayModule
from multibody.impacts import contact_jacobian, solve_impact
from multibody.kinematics import B_DS, B_SS
from multibody.support_dynamics import zmp_moment

from .cases import KNEE_ANGLE_BOUNDS, CaseOptions
from .criteria import Criteria, compute_criteria, criterion, integrand_for_search, objective_names, peak_power_cost
from .design import DesignAxis, nominal_values
from .layout import Block, ParameterLayout
from .result import COORDINATES
from .spline import SplineBasis, uniform_grid
from .tuning import SPRING_ROLES, GaitTuning, Scales

_B_SS_INV = np.linalg.inv(B_SS)
_E_SS = leg_exchange_matrix("single")
_E_GENERAL = leg_exchange_matrix("general")

#: Constraint groups sampled along the step that can dip between samples: the optimiser imposes them
#: with a margin (``OptimizerSettings.margin``) so that they hold on the fine re-check grid; see
#: :meth:`SingleSupportGait.margin_profile`.
SAMPLED_WITH_MARGIN: frozenset[str] = frozenset(
    {
        "torque limit (4.26)",
        "velocity limit (4.26)",
        "position limit (4.27)",
        "no take-off (4.17)",
        "no slip (4.19)",
        "ZMP in the foot (4.18)",
    }
)


def joint_limit_conditions(limits: Array, torque: Array, theta_rate: Array, theta: Array) -> list[tuple[str, object]]:
    """(4.26)–(4.27) on sampled ``(n, 6)`` torques, rates and angles, one smooth row per two-sided bound.

    |u| ≤ 1 ⇔ 1 − u² ≥ 0 and lo ≤ θ ≤ hi ⇔ (θ − lo)(hi − θ) ≥ 0: half the rows SLSQP has to carry.
    """
    torque_max, rate_max = np.asarray(limits.torque_max), np.asarray(limits.dtheta_max)
    lo, hi = np.asarray(limits.theta_min), np.asarray(limits.theta_max)
    span = hi - lo
    return [
        ("torque limit (4.26)", (1.0 - (torque / torque_max) ** 2).ravel()),
        ("velocity limit (4.26)", (1.0 - (theta_rate / rate_max) ** 2).ravel()),
        ("position limit (4.27)", (4.0 * (theta - lo) * (hi - theta) / span**2).ravel()),
    ]


def flat_foot_conditions(params: Array, reaction: Array, zmp_numerator: Array) -> list[tuple[str, object]]:
    """(4.17)–(4.19) for a flat stance foot: no take-off, no slip, ZMP in the foot; scaled rows ≥ 0.

    |R_x| ≤ μ R_y ⇔ μ²R_y² − R_x² ≥ 0 given R_y ≥ 0; likewise for the ZMP, whose two factors cannot
    both be negative while R_y ≥ 0.
    """
    p = params
    w = p.weight
    r_x, r_y = reaction[:, 0], reaction[:, 1]
    zm = zmp_numerator  # ZMP · R1y, see multibody.support_dynamics.zmp_moment
    return [
        ("no take-off (4.17)", r_y / w),
        ("no slip (4.19)", ((p.mu * r_y) ** 2 - r_x**2) / w**2),
        ("ZMP in the foot (4.18)", (zm + p.l_p * r_y) * (p.toe_length * r_y - zm) / (w * p.L_p) ** 2),
    ]


def flat_impulse_conditions(
    params: Array, scales: Scales, impulse: Array, label: str, xp: ArrayModule
) -> list[tuple[str, object]]:
    """(4.21)–(4.22) for the impulse (I_x, I_y, M) of a foot landing flat: it pushes up, stays in the
    friction cone and its ZMP lies under the foot; scaled rows ≥ 0 (one smooth row per two-sided bound)."""
    p = params
    scale = p.total_mass * scales.speed
    i_x, i_y, moment = impulse[0], impulse[1], impulse[2]
    return [
        (f"{label}: impulse pushes up (4.21)", xp.reshape(i_y / scale, (1,))),
        (f"{label}: impulse in the friction cone (4.21)", xp.reshape(((p.mu * i_y) ** 2 - i_x**2) / scale**2, (1,))),
        (
            f"{label}: impulse ZMP under the foot (4.22)",
            xp.reshape((moment + p.l_p * i_y) * (p.toe_length * i_y - moment) / (scale * p.L_p) ** 2, (1,)),
        ),
    ]


def trapezoid_weights(tau: np.ndarray) -> np.ndarray:
    """Weights w with ∫₀¹ f dτ ≈ w·f on the grid (the trapezoidal rule); ∫ f dt = T w·f."""
    w = np.zeros_like(tau)
    dt = np.diff(tau)
    w[:-1] += 0.5 * dt
    w[1:] += 0.5 * dt
    return w


class SingleSupportGait:
    """The optimisation problem of one gait-1 or gait-2 step at a given speed.

    Args:
        gait: 1 (impactless) or 2 (flat-foot impact).
        speed: walking speed v (m/s), > 0.
        case: the study case (springs, knee lock).
        objective: the criterion minimised, one of :func:`~studies.gait.criteria.objective_names`.
        biped: the robot model.
        tuning: numerical choices.
    """

    def __init__(
        self,
        gait: int,
        speed: float,
        case: CaseOptions,
        objective: str,
        biped: Biped,
        tuning: GaitTuning | None = None,
    ) -> None:
        if gait not in (1, 2):
            raise ValueError(f"gait must be 1 or 2 for a single-support gait, got {gait!r}")
        if not (isinstance(speed, (int, float)) and np.isfinite(speed) and speed > 0):
            raise ValueError(f"speed must be a positive number of m/s, got {speed!r}")
        if objective not in objective_names():
            raise ValueError(f"objective must be one of {', '.join(objective_names())}; got {objective!r}")
        if case.case == "B3":
            raise ValueError("case B3 (hip springs, activation mode 4) is a gait-3 case")
        if case.mode is not None:
            raise ValueError("a spring activation mode is a gait-3 option (§5.5); gaits 1/2 take none")
        self.gait = gait
        self.speed = float(speed)
        self.case = case
        self.objective = objective
        self.biped = biped
        self.tuning = tuning or GaitTuning()
        self.scales = Scales()
        self.layout = self._build_layout()
        ch = biped.single
        self._ankle2 = [ch.point_index("ankle2")]
        self._sole2 = [ch.point_index("sole2")]
        self._swing_foot = [ch.point_index("heel2"), ch.point_index("toe2")]
        self._hip = [ch.point_index("hip")]
        self._liftoff = [biped.general.point_index("heel1"), biped.general.point_index("toe1")]
        self.impact_kind = None
        if gait == 2 or case.knee_locked:
            self.impact_kind = "flat_knee_locked" if case.knee_locked else "flat"

    # ------------------------------------------------------------------ layout
    def _build_layout(self) -> ParameterLayout:
        locked = self.case.knee_locked
        ang, vel = 1.5, 8.0  # rad and rad/s: generous bounds, the joint limits are constraints
        blocks = []
        if locked:
            names = ["q1", "q4", "q5"] + (["beta"] if self.case.optimise_knee_angle else [])
        else:
            names = ["q1", "q2", "q3", "q4", "q5"]
        lower = [-ang] * len(names)
        upper = [ang] * len(names)
        if "beta" in names:
            lower[-1], upper[-1] = KNEE_ANGLE_BOUNDS
        blocks.append(Block("end", tuple(f"end_{n}" for n in names), tuple(lower), tuple(upper), 0.05))
        if self.gait == 2:
            v_names = ["q_p2", "q1", "q3", "q4", "q5"] if locked else ["q_p2", "q1", "q2", "q3", "q4", "q5"]
        else:
            v_names = ["q1", "q5"] if locked else ["q1", "q2", "q5"]
        blocks.append(
            Block("velocity", tuple(f"end_d{n}" for n in v_names), (-vel,) * len(v_names), (vel,) * len(v_names), 0.2)
        )
        m_names = ["q_p2", "q1", "q3", "q4", "q5"] if locked else ["q_p2", "q1", "q2", "q3", "q4", "q5"]
        blocks.append(
            Block("via", tuple(f"via_{n}" for n in m_names), (-ang,) * len(m_names), (ang,) * len(m_names), 0.05)
        )
        if self.case.optimise_stiffness:
            blocks.append(Block("stiffness", ("K",), (0.0,), (self.case.k_max,), 20.0))
        if criterion(self.objective).kind == "peak":
            n_peak = 5 if (self.objective == "storage" and locked) else 6
            blocks.append(
                Block("peak_power", tuple(f"P{i}" for i in range(n_peak)), (0.0,) * n_peak, (5.0e3,) * n_peak, 10.0)
            )
        return ParameterLayout(tuple(blocks))

    # ------------------------------------------------------------ design
    def nominal_step_length(self) -> float:
        """d₀ = clip(0.25 + 0.25 v, 0.2, 0.55) m, the default guess' step length (an assumption)."""
        return float(np.clip(0.25 + 0.25 * self.speed, 0.2, 0.55))

    def design_axes(self) -> tuple[DesignAxis, ...]:
        """The physical quantities a start is drawn over (:mod:`studies.gait.design`), nominal = the default guess.

        Ranges: the step lengths and postures of a walk (Table 3.2's joint ranges are wider); knee directions both
        ways (Table 3.2 allows ±90°, and optima bend either way); end rates within Table 3.2's rate limits; K over
        [0, k_max]; β over its bounds. Rates of the stance leg scale the inverted pendulum's −v / (l1 + l2)
        (model.md §9).
        """
        case, locked = self.case, self.case.knee_locked
        beta0 = case.knee_angle if case.knee_angle is not None else self.GUESS_KNEE_ANGLE
        axes = [
            DesignAxis("step_length", 0.1, 0.8, self.nominal_step_length(), "m", "d, stance ankle to swing ankle"),
            DesignAxis("hip_share", 0.25, 0.75, 0.5, "1", "hip's horizontal place between the ankles at landing"),
            DesignAxis("torso_lean", -0.3, 0.3, 0.0, "rad", "q5 at landing"),
        ]
        if not locked:
            axes += [
                DesignAxis("crouch", 0.88, 1.0, self.GUESS_CROUCH, "1", "hip height / the straight legs' reach"),
                DesignAxis("stance_knee_direction", -1.0, 1.0, 1.0, "1", "> 0: stance knee bent forward at landing"),
                DesignAxis("swing_knee_direction", -1.0, 1.0, 1.0, "1", "> 0: swing knee bent forward at landing"),
            ]
        axes += [
            DesignAxis("stance_rate", 0.0, 3.5, 1.0, "1", "q̇1 at landing / the pendulum's −v / (l1 + l2)"),
            DesignAxis("torso_rate", -1.5, 1.5, 0.0, "rad/s", "q̇5 at landing"),
        ]
        if not locked:
            axes.append(DesignAxis("stance_knee_rate", -5.0, 5.0, 0.0, "rad/s", "θ̇2 at landing"))
        if self.gait == 2:
            pendulum = -self.speed / self._leg_reach()
            axes += [
                DesignAxis("swing_thigh_rate", min(-3.0, pendulum), 3.0, pendulum, "rad/s", "q̇3 at landing"),
                DesignAxis("swing_knee_rate", -5.0, 5.0, 0.0, "rad/s", "θ̇5 at landing"),
                DesignAxis("swing_foot_rate", -3.0, 3.0, 0.0, "rad/s", "q̇p2 at landing"),
            ]
        axes += [
            DesignAxis("via_stance_shin", -0.3, 0.3, -beta0 / 2 if locked else 0.0, "rad", "q1 at mid-step"),
            DesignAxis("via_swing_thigh", -0.6, 0.8, 0.1, "rad", "q3 at mid-step"),
            DesignAxis("via_swing_knee", -1.2, 1.2, -0.5, "rad", "θ5 at mid-step (< 0: bent forward)"),
            DesignAxis("via_swing_foot", -0.6, 0.6, 0.0, "rad", "q_p2 at mid-step"),
            DesignAxis("via_torso", -0.3, 0.3, 0.0, "rad", "q5 at mid-step"),
        ]
        if not locked:
            axes.append(DesignAxis("via_stance_knee", -0.8, 0.8, 0.0, "rad", "θ2 at mid-step (> 0: bent forward)"))
        if case.optimise_stiffness:
            axes.append(DesignAxis("K", 0.0, case.k_max, 0.0, "N·m/rad", "spring stiffness"))
        if case.optimise_knee_angle:
            axes.append(DesignAxis("beta", *KNEE_ANGLE_BOUNDS, self.GUESS_KNEE_ANGLE, "rad", "knee lock angle β"))
        return tuple(axes)

    #: Default guess: the hip at this share of the straight legs' reach (knees slightly bent).
    GUESS_CROUCH = 0.97
    #: Default guess' knee lock angle β₀ (rad) when β is optimised.
    GUESS_KNEE_ANGLE = 0.15

    def _leg_reach(self) -> float:
        p = self.biped.params
        return p.l1 + p.l2

    def _leg_length(self, knee: float) -> float:
        p = self.biped.params
        return math.sqrt(p.l1**2 + p.l2**2 + 2 * p.l1 * p.l2 * math.cos(knee))

    def design_point(self, values: dict[str, float]) -> np.ndarray:
        """The parameter vector of one design point (``values`` by :meth:`design_axes` name), inside the bounds.

        End configuration: both feet flat d apart (annex B.1), the hip at ``hip_share`` · d from the stance
        ankle and at ``crouch`` × the height both legs reach, each knee bent forward (direction > 0) or backward;
        with the knee locked both knees at β and the hip where the locked legs reach. Raises a ValueError when
        the legs cannot reach the feet.
        """
        biped, case, layout = self.biped, self.case, self.layout
        locked = case.knee_locked
        d = values["step_length"]
        x_h = values["hip_share"] * d
        if locked:
            beta = case.knee_angle if case.knee_angle is not None else values["beta"]
            length, crouch = self._leg_length(beta), 1.0
            elbows = (1, 1)
        else:
            beta, length, crouch = 0.0, self._leg_length(0.0), values["crouch"]
            elbows = (
                1 if values["stance_knee_direction"] >= 0 else -1,
                1 if values["swing_knee_direction"] >= 0 else -1,
            )
        height = crouch * math.sqrt(max(min(length**2 - x_h**2, length**2 - (d - x_h) ** 2), 0.01))
        q = biped.flat_feet_configuration(x_h, height, values["torso_lean"], d, elbows[0], elbows[1])[0]
        out: dict[str, np.ndarray] = {}
        out["end"] = np.array([q[1], q[4], q[5]] + ([beta] if case.optimise_knee_angle else []) if locked else q[1:])
        stance = values["stance_rate"] * (-self.speed / self._leg_reach())
        thigh_rate = stance + (0.0 if locked else values["stance_knee_rate"])
        rates = {"q1": stance, "q2": thigh_rate, "q5": values["torso_rate"]}
        if self.gait == 2:
            swing = values["swing_thigh_rate"]
            rates.update(q_p2=values["swing_foot_rate"], q3=swing, q4=swing + values["swing_knee_rate"])
        names = [n.removeprefix("end_d") for n in layout.names[layout.index("velocity")]]
        out["velocity"] = np.array([rates[n] for n in names])
        shin = values["via_stance_shin"]
        thigh = values["via_swing_thigh"]
        via = {
            "q_p2": values["via_swing_foot"],
            "q1": shin,
            "q2": shin + (beta if locked else values["via_stance_knee"]),
            "q3": thigh,
            "q4": thigh + values["via_swing_knee"],
            "q5": values["via_torso"],
        }
        out["via"] = np.array([via[n.removeprefix("via_")] for n in layout.names[layout.index("via")]])
        if layout.has("stiffness"):
            out["stiffness"] = np.array([values["K"]])
        if layout.has("peak_power"):
            out["peak_power"] = np.zeros(layout.index("peak_power").stop - layout.index("peak_power").start)
            return self.with_motion_peaks(np.clip(layout.pack(out), layout.lower, layout.upper))
        return np.clip(layout.pack(out), layout.lower, layout.upper)

    def default_guess(self, step_length: float | None = None, crouch: float | None = None) -> np.ndarray:
        """The documented initial guess: the design point at the nominal values (:meth:`design_axes`).

        A symmetric step: both feet flat d₀ apart (:meth:`nominal_step_length`), the hip midway at
        :attr:`GUESS_CROUCH` × the straight legs' height (knees slightly bent forward), torso upright; knee locked:
        both knees at β (β₀ = :attr:`GUESS_KNEE_ANGLE` when optimised); end velocities: the legs rotating at
        −v / (l1 + l2) (model.md §9), torso and foot still; via-point: stance leg upright, swing thigh forward
        0.1 rad, swing knee bent 0.5 rad; K₀ = 0, so that the first start of a spring case is the basic case's;
        peak-power variables just above the guess' own peaks.
        """
        values = nominal_values(self.design_axes())
        if step_length is not None:
            values["step_length"] = step_length
        if crouch is not None and "crouch" in values:
            values["crouch"] = crouch
        return self.design_point(values)

    def with_motion_peaks(self, x: np.ndarray, n_grid: int = 21) -> np.ndarray:
        """``x`` with its peak-power variables (if any) at 1.1 × its motion's sampled peaks + 1 W (the knee of C_s
        with the knee locked: the swing knee's, the stance knee being locked)."""
        x = np.array(x, dtype=float)
        if not self.layout.has("peak_power"):
            return x
        index = self.layout.index("peak_power")
        basis = SplineBasis.with_via_point(uniform_grid(n_grid))
        try:
            peaks = np.abs(self.step(x, basis, np)["power"]).max(axis=0)
        except np.linalg.LinAlgError:  # a singular closing Jacobian (4.9): no motion to take peaks of; x as it is
            return x
        if index.stop - index.start == 5:
            peaks = np.array([peaks[0], peaks[2], peaks[3], peaks[5], peaks[4]])
        x[index] = 1.1 * peaks + 1.0
        return np.clip(x, self.layout.lower, self.layout.upper)

    # ------------------------------------------------------------ unpacking
    def _beta(self, x: Array) -> Array:
        if self.case.optimise_knee_angle:
            return self.layout.get(x, "end")[-1]
        return self.case.knee_angle

    def end_configuration(self, x: Array, xp: ArrayModule) -> Array:
        """q_ss at the end of the step ``(6,)``: swing foot flat, q_p2 = 0."""
        e = self.layout.get(x, "end")
        zero = 0.0 * e[0]
        if self.case.knee_locked:
            beta = self._beta(x)
            q1, q4, q5 = e[0], e[1], e[2]
            return xp.stack([zero, q1, q1 + beta, q4 + beta, q4, q5])
        return xp.concatenate([xp.stack([zero]), e])

    def via_configuration(self, x: Array, xp: ArrayModule) -> Array:
        m = self.layout.get(x, "via")
        if self.case.knee_locked:
            return xp.stack([m[0], m[1], m[1] + self._beta(x), m[2], m[3], m[4]])
        return m

    def end_velocity(self, x: Array, q_end: Array, xp: ArrayModule) -> Array:
        """q̇_ss at the end of the step ``(6,)``; gait 1 closes the swing leg on a still foot (4.6)–(4.9)."""
        v = self.layout.get(x, "velocity")
        locked = self.case.knee_locked
        if self.gait == 2:
            if locked:
                return xp.stack([v[0], v[1], v[1], v[2], v[3], v[4]])
            return v
        dq1, dq2, dq5 = (v[0], v[0], v[1]) if locked else (v[0], v[1], v[2])
        jac = self.biped.single.jacobians(q_end[None], self._ankle2)[0, 0]  # (2, 6) of the swing ankle
        rhs = -(jac[:, 1] * dq1 + jac[:, 2] * dq2 + jac[:, 5] * dq5)
        dq34 = xp.linalg.solve(jac[:, 3:5], rhs)  # (4.9): the swing ankle, and so the flat foot, at rest
        zero = 0.0 * dq1
        return xp.stack([zero, dq1, dq2, dq34[0], dq34[1], dq5])

    def stiffness(self, x: Array, xp: ArrayModule) -> Array:
        """Per-role spring stiffness ``(6,)`` (N·m/rad)."""
        k = np.zeros(6)
        if not self.case.has_springs:
            return xp.asarray(k)
        joint = self.case.spring_joint
        assert joint is not None  # a case with springs names its joint (CaseOptions)
        roles = SPRING_ROLES[joint]
        chosen = roles[:1] if self.case.spring_legs == "stance" else roles
        mask = np.zeros(6)
        mask[list(chosen)] = 1.0
        value = self.layout.get(x, "stiffness")[0] if self.case.optimise_stiffness else self.case.stiffness
        return xp.asarray(mask) * value

    # -------------------------------------------------------------- one step
    def step(self, x: Array, basis: SplineBasis, xp: ArrayModule) -> dict:
        """Everything about the step of parameters ``x`` on the grid of ``basis``."""
        biped, p = self.biped, self.biped.params
        ch = biped.single
        q_end = self.end_configuration(x, xp)
        dq_end = self.end_velocity(x, q_end, xp)
        q_via = self.via_configuration(x, xp)
        ankle2 = ch.positions(q_end[None], self._ankle2)[0, 0]
        d = ankle2[0]  # the stance ankle is at x = 0
        duration = d / self.speed
        q0 = _E_SS @ q_end
        out: dict = {
            "d": d,
            "T": duration,
            "landing_height": ankle2[1] - p.h_p,
            "weights": trapezoid_weights(basis.tau),
        }

        if self.impact_kind is None:
            dq0 = _E_SS @ dq_end
        else:
            hip = ch.positions(q_end[None], self._hip)[0, 0]
            hip_v = ch.velocities(q_end[None], dq_end[None], self._hip)[0, 0]
            zero = 0.0 * q_end[:1]
            q_gen = xp.concatenate([zero, q_end, hip])[None]
            dq_gen = xp.concatenate([zero, dq_end, hip_v])[None]
            jac, labels = contact_jacobian(biped.general, q_gen, self.impact_kind)
            dq_plus, impulse = solve_impact(biped.general.mass_matrix(q_gen), jac, dq_gen)
            liftoff = biped.general.velocities(q_gen, dq_plus, self._liftoff)[0, :, 1]
            dq0 = (dq_plus @ _E_GENERAL.T)[0, 1:7]
            out.update(
                impulse=impulse[0],
                impulse_labels=labels,
                liftoff_velocity=liftoff,
                pre_impact_sole_velocity=ch.velocities(q_end[None], dq_end[None], self._sole2)[0, 0, 1],
                dq_plus_general=dq_plus[0],
                dq_minus_general=dq_gen[0],
            )

        boundary = xp.stack([q0, duration * dq0, q_via, q_end, duration * dq_end])
        q, dq, ddq = basis.evaluate(boundary, duration)
        joint_torque, reaction = ch.link_forces(q, dq, ddq, transform=_B_SS_INV)
        angles, _ = ch.split(q)
        rates, _ = ch.split_rate(dq)
        theta, theta_rate = angles @ B_DS, rates @ B_DS
        spring = theta * self.stiffness(x, xp)
        torque = joint_torque + spring
        if self.case.knee_locked:
            # The lock, not the actuator, carries the stance knee (model.md §3).
            torque = torque * xp.asarray([1.0, 0.0, 1.0, 1.0, 1.0, 1.0])
        feet = ch.positions(q, self._swing_foot)[..., 1]
        out.update(
            t=basis.tau * duration,
            q=q,
            dq=dq,
            ddq=ddq,
            q0=q0,
            dq0=dq0,
            q_end=q_end,
            dq_end=dq_end,
            theta=theta,
            theta_rate=theta_rate,
            joint_torque=joint_torque,
            spring_torque=spring,
            torque=torque,
            knee_lock_torque=(joint_torque + spring)[:, 1] if self.case.knee_locked else 0.0 * reaction[:, 0],
            power=torque * theta_rate,
            reaction=reaction,
            zmp_moment=zmp_moment(p, joint_torque[:, 0], reaction[:, 0]),
            heel2_y=feet[:, 0],
            toe2_y=feet[:, 1],
        )
        return out

    # -------------------------------------------------- constraints, objective
    #: The swing foot's clearance margin ramps up from 0 at lift-off and landing over this share of the step.
    CLEARANCE_RAMP = 0.1

    def margin_profile(self, name: str, size: int, tau: Any) -> np.ndarray:
        """Weight (0..1) of the optimiser's margin on each row of constraint group ``name``.

        1 for :data:`SAMPLED_WITH_MARGIN`; for the swing heel and toe a ramp from 0 at the contact
        instants to 1 after :attr:`CLEARANCE_RAMP` of the step (the foot leaves and reaches the
        ground at zero height); 0 for single-instant conditions and epigraph rows. ``tau`` is the
        grid (or a :class:`SplineBasis`, whose grid is used).
        """
        tau = getattr(tau, "tau", tau)
        if name in SAMPLED_WITH_MARGIN:
            return np.ones(size)
        if name == "swing heel and toe above the ground (4.20)":
            inner = tau[1:-1]
            ramp = np.clip(np.minimum(inner, 1.0 - inner) / self.CLEARANCE_RAMP, 0.0, 1.0)
            return np.concatenate([ramp, ramp])
        return np.zeros(size)

    def constraint_groups(self, x: Array, step: dict, xp: ArrayModule) -> tuple[list, list]:
        """Named equality (= 0) and inequality (≥ 0) constraints, each a scaled 1-D array (§4.9)."""
        p, sc = self.biped.params, self.scales
        eq = [("swing foot on the ground at landing", xp.reshape(step["landing_height"] / sc.length, (1,)))]
        ineq = [
            *joint_limit_conditions(p.limits, step["torque"], step["theta_rate"], step["theta"]),
            *flat_foot_conditions(p, step["reaction"], step["zmp_moment"]),
            (
                "swing heel and toe above the ground (4.20)",
                xp.concatenate([step["heel2_y"][1:-1], step["toe2_y"][1:-1]]) / sc.length,
            ),
            ("step length", xp.reshape((step["d"] - self.tuning.min_step_length) / sc.length, (1,))),
        ]
        if self.gait == 1:
            q_end = step["q_end"]
            ineq.append(("q3 ≠ q4 at landing (4.9)", xp.reshape(q_end[3] - q_end[4] - self.tuning.knee_gap, (1,))))
        if self.impact_kind is not None:
            ineq += flat_impulse_conditions(p, sc, step["impulse"], "impact", xp)
            ineq += [
                ("impact: old stance heel and toe lift off (4.23)", step["liftoff_velocity"] / sc.speed),
            ]
            if self.gait == 2:
                # In gait 1 the swing foot lands still by construction (4.9): nothing to constrain.
                ineq.append(
                    ("impact: swing foot moves down before impact", xp.reshape(-step["pre_impact_sole_velocity"], (1,)))
                )
        if self.layout.has("peak_power"):
            ineq.append(("peak power epigraph", self._peak_constraints(x, step, xp)))
        return eq, ineq

    def _peak_variables(self, x: Array) -> Array:
        return self.layout.get(x, "peak_power")

    def _peak_constraints(self, x: Array, step: dict, xp: ArrayModule) -> Array:
        """P_i ≥ |p_i(t)| on the grid; for storage with the knee locked, (6.20) on the physical knee."""
        sc = self.scales
        peak = self._peak_variables(x)
        power = step["power"]
        if self.objective == "storage" and self.case.knee_locked:
            roles = [0, 2, 3, 5]
            p_roles = xp.stack([peak[0], peak[1], peak[2], peak[3]])
            rows = [((p_roles - power[:, roles]) / sc.power).ravel(), ((p_roles + power[:, roles]) / sc.power).ravel()]
            knee = peak[4]
            width = self.tuning.storage_smoothing
            demand = xp.sqrt(power[:, 4] ** 2 + width**2)
            excess = width * xp.logaddexp(0.0, (demand - knee) / width)  # softplus ≈ max(0, |p| − P)
            stored = knee * step["T"] - step["T"] * (step["weights"] @ excess)
            rows.append(xp.reshape(stored / (sc.power * step["T"]), (1,)))
            return xp.concatenate(rows)
        return xp.concatenate([((peak - power) / sc.power).ravel(), ((peak + power) / sc.power).ravel()])

    def objective_value(self, x: Array, step: dict, xp: ArrayModule) -> Array:
        """The optimised criterion (smooth surrogate where needed), divided by its scale."""
        d, duration = step["d"], step["T"]
        w = step["weights"]
        c = criterion(self.objective)
        if c.kind == "integral":
            value = duration * (w @ integrand_for_search(c, step["torque"], step["power"], xp, self.tuning)) / d
        else:
            knee_stores = self.objective == "storage" and self.case.knee_locked
            value = peak_power_cost(self._peak_variables(x), duration, d, knee_stores, xp)
        return value / self.scales.objective_scale(self.objective)

    # ------------------------------------------------------------ the optimiser's hooks (studies.gait.problem)
    #: A start is solved as given (gait 3 restores feasibility first); SLSQP is restarted after exit mode 8.
    RESTORE_BEFORE_SOLVE = False
    RESTART_ON: tuple[int, ...] = (8,)

    def grids(self, n_grid: int, refinement: int = 1) -> SplineBasis:
        """The step's grid: ``refinement × (n_grid − 1) + 1`` samples with the mid-step via-point."""
        return SplineBasis.with_via_point(uniform_grid(refinement * (n_grid - 1) + 1))

    def report_problem(self) -> SingleSupportGait:
        """The problem a result is evaluated and re-checked with: this one."""
        return self

    def prelude_problem(self) -> None:
        """A second route to try a failed start through (gait 3 only): none."""
        return None

    def series(self, step: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t, torque, joint rate) of the step's samples."""
        return step["t"], step["torque"], step["theta_rate"]

    def criteria(self, step: dict) -> Criteria:
        """Every criterion of the step (:func:`~studies.gait.criteria.compute_criteria`, exact definitions)."""
        return compute_criteria(
            step["t"],
            step["torque"],
            step["theta_rate"],
            float(step["d"]),
            self.biped.params.weight,
            self.case.knee_locked,
        )

    def result_fields(self, x: np.ndarray, step: dict, finite: bool) -> dict:
        """The :class:`~studies.gait.result.GaitResult` fields of this gait: impulses, β, springs."""
        impact = {}
        if self.impact_kind is not None and finite:
            impact = {lab: float(v) for lab, v in zip(step["impulse_labels"], step["impulse"], strict=True)}
        return {
            "impact": impact,
            "knee_lock_angle": float(self._beta(x)) if self.case.knee_locked else None,
            "springs": [float(k) for k in np.asarray(self.stiffness(x, np))],
        }

    def trajectory(self, step: dict) -> pd.DataFrame:
        """One row per sample (:data:`~studies.gait.result.TRAJECTORY_COLUMNS`)."""
        cols: dict[str, np.ndarray] = {"t": step["t"]}
        for prefix, key in (("", "q"), ("dq_", "dq"), ("ddq_", "ddq")):
            for j, c in enumerate(COORDINATES):
                cols[f"{prefix}{c}"] = step[key][:, j]
        for name, key in (("theta", "theta"), ("dtheta", "theta_rate"), ("torque", "torque")):
            for i in range(6):
                cols[f"{name}_{i + 1}"] = step[key][:, i]
        for i in range(6):
            cols[f"spring_torque_{i + 1}"] = step["spring_torque"][:, i]
        cols["knee_lock_torque"] = step["knee_lock_torque"]
        r = step["reaction"]
        cols["R1x"], cols["R1y"] = r[:, 0], r[:, 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            cols["zmp"] = step["zmp_moment"] / r[:, 1]
        cog = self.biped.single.centre_of_mass(step["q"])
        cols["cog_x"], cols["cog_y"] = cog[:, 0], cog[:, 1]
        cols["heel2_y"], cols["toe2_y"] = step["heel2_y"], step["toe2_y"]
        return pd.DataFrame(cols)
