"""Gait 3's start design: the physical quantities a start is drawn over, and the step they describe (annex B).

A mixin of :class:`studies.gait.double_support_gait.DoubleSupportGait`: it uses the problem's speed, case, robot,
layout and ``step``; the default guess is its design point at the nominal values.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from multibody import Biped

from .cases import KNEE_ANGLE_BOUNDS, CaseOptions
from .design import DesignAxis, nominal_values
from .layout import ParameterLayout
from .tuning import Scales


class DoubleSupportDesign:
    """:meth:`design_axes`, :meth:`design_point` and the default guess of a gait-3 problem."""

    # Provided by the gait-3 problem this class is mixed into (DoubleSupportGait).
    speed: float
    case: CaseOptions
    biped: Biped
    layout: ParameterLayout
    scales: Scales
    FRACTION_BOUNDS: tuple[float, float]
    step: Callable[..., dict]
    grids: Callable[..., Any]

    #: Default guess' swing-foot angle at the heel contact and rear-foot angle at the toe impact (rad),
    #: assumptions of the order of human walking.
    GUESS_CONTACT_ANGLE = 0.2
    GUESS_TOE_OFF_ANGLE = -0.3
    #: Default guess' share of the step in double support, f₀ (human walking: about 0.2).
    GUESS_FRACTION = 0.2
    #: Default guess' knee bend: the hip at 1 − (1 − crouch) × this of the height straight legs reach.
    GUESS_CROUCH_SCALE = 1.0

    def nominal_step_length(self) -> float:
        """D₀ (m) walked per step for the default guess: clip(0.3 + 0.25 v, 0.35, 0.75) (an assumption)."""
        return float(np.clip(0.3 + 0.25 * self.speed, 0.35, 0.75))

    def design_axes(self) -> tuple[DesignAxis, ...]:
        """The physical quantities a start is drawn over (:mod:`studies.gait.design`), nominal = the default guess.

        Ranges: step lengths and postures of a walk; the double-support share over its bounds; K over
        [0, k_max]; β over its bounds (nominal: the free-knee guess' mean stance knee, see :meth:`design_point`).
        """
        case = self.case
        axes = [
            DesignAxis("step_length", 0.3, 0.95, self.nominal_step_length(), "m", "D, walked per step"),
            DesignAxis("crouch", 0.88, 1.0, 0.97, "1", "hip height / the legs' reach (knees bent)"),
            DesignAxis("ds_fraction", *self.FRACTION_BOUNDS, self.GUESS_FRACTION, "1", "f = T_ds / T"),
            DesignAxis("contact_angle", 0.0, 0.5, self.GUESS_CONTACT_ANGLE, "rad", "swing foot toe-up at heel contact"),
            DesignAxis("toe_off_angle", -0.6, 0.0, self.GUESS_TOE_OFF_ANGLE, "rad", "rear foot heel-up at toe impact"),
            DesignAxis("torso_lean", -0.2, 0.2, 0.0, "rad", "q5 at the toe impact and the heel contact"),
            DesignAxis("via_torso", -0.3, 0.3, 0.0, "rad", "q5 at mid-single-support"),
        ]
        if case.optimise_stiffness:
            axes.append(DesignAxis("K", 0.0, case.k_max, 0.0, "N·m/rad", "spring stiffness"))
        if case.optimise_knee_angle:
            axes.append(DesignAxis("beta", *KNEE_ANGLE_BOUNDS, self._free_knee_beta(None), "rad", "knee lock angle β"))
        return tuple(axes)

    def _free_knee_beta(self, values: dict[str, float] | None) -> float:
        """β₀: the mean stance-knee angle of the free-knee design point of ``values`` (nominal: None) at the two
        instants the knee locks at."""
        problem_class: Any = type(self)  # the gait-3 problem class this design is mixed into
        free = problem_class(self.speed, CaseOptions(), "torque", self.biped, r2x_closed_form=True)
        axes = free.design_axes()
        point = nominal_values(axes) if values is None else {a.name: values[a.name] for a in axes}
        named = free.layout.named(free.design_point(point))
        return 0.5 * (named["ds_q2"] - named["ds_q1"] + named["ss_q2"] - named["ss_q1"])

    def default_guess(self, step_length: float | None = None, crouch: float | None = None) -> np.ndarray:
        """The documented start: the design point at the nominal values (:meth:`design_axes`, :meth:`design_point`),
        optionally with another step length D₀ or crouch."""
        values = nominal_values(self.design_axes())
        if step_length is not None:
            values["step_length"] = step_length
        if crouch is not None:
            values["crouch"] = crouch
        if self.case.optimise_knee_angle and (step_length is not None or crouch is not None):
            values["beta"] = self._free_knee_beta(values)
        return self.design_point(values)

    # One geometric construction of a step (its nested steps share the step's dimensions and instants): longer
    # than 80 lines on purpose.
    def design_point(self, values: dict[str, float]) -> np.ndarray:
        """A kinematically consistent step from the inverse geometric model (annex B) for one design point.

        The hip at ``crouch`` × the height the legs reach
        (gait 3 bends the knees :attr:`GUESS_CROUCH_SCALE` as much as gaits 1/2; with the knee locked
        the stance leg sets the height with its knee at β); D walked per step, f = ``ds_fraction``:

        * heel contact: stance foot flat, swing heel D − l_p ahead of ankle 1, swing foot toe-up
          ``contact_angle``, hip v·T_ss / 2 ahead of ankle 1 (so that the stance leg is
          upright at mid-single-support, where the via-point q_int has it);
        * toe impact: the hip v·T_ds further, front foot flat, rear foot heel-up
          ``toe_off_angle`` on its toe at (−d, 0), d = D − L_p;
        * rates at both instants: the configuration differentiated (central differences of the
          inverse geometric model) along that motion, the hip moving like an inverted pendulum on the
          flat foot (horizontal speed v) and the feet turning at constant rate through the double
          support (front foot from the contact angle to flat, rear foot from flat to toe-off);
        * torso at ``torso_lean`` at both instants, still; via torso angle ``via_torso``; R2x 0; K; peak powers
          just above the motion's own.

        The default guess (:meth:`default_guess`) is this at the nominal values: D₀ = :meth:`nominal_step_length`,
        f₀ = :attr:`GUESS_FRACTION`, the angles :attr:`GUESS_CONTACT_ANGLE` and :attr:`GUESS_TOE_OFF_ANGLE`,
        torso upright, K₀ = 0 (the first start of a spring case is the basic one).
        """
        from multibody.inverse_geometry import two_link

        p, case = self.biped.params, self.case
        crouch = 1.0 - (1.0 - values["crouch"]) * self.GUESS_CROUCH_SCALE
        big_d = values["step_length"]
        gap = big_d - p.L_p
        v = self.speed
        duration = big_d / v
        t_ds = values["ds_fraction"] * duration
        a_c, a_t = values["contact_angle"], values["toe_off_angle"]
        beta = 0.0
        if case.knee_angle is not None:
            beta = case.knee_angle
        elif case.knee_locked:
            beta = values["beta"]
        reach = 0.999 * (p.l1 + p.l2)
        # Capped at ``reach``: with β = 0 (C2 at a straight knee) the exact length puts the hip at the
        # straight leg's reach, where the guess' differentiated inverse geometry has no solution.
        locked_length = min(math.sqrt(p.l1**2 + p.l2**2 + 2 * p.l1 * p.l2 * math.cos(beta)), reach)

        def ankle_from_heel(heel: np.ndarray, angle: float) -> np.ndarray:
            c, s = math.cos(angle), math.sin(angle)
            return heel + np.array([p.l_p * c - p.h_p * s, p.l_p * s + p.h_p * c])

        def ankle_from_toe(toe: np.ndarray, angle: float) -> np.ndarray:
            c, s = math.cos(angle), math.sin(angle)
            return toe - np.array([p.toe_length * c + p.h_p * s, p.toe_length * s - p.h_p * c])

        def angles(hip: np.ndarray, ankle1: np.ndarray, ankle2: np.ndarray) -> np.ndarray:
            q2, q1 = two_link(ankle1[0] - hip[0], ankle1[1] - hip[1], p.l2, p.l1, 1, "leg 1 (guess)")
            q3, q4 = two_link(ankle2[0] - hip[0], ankle2[1] - hip[1], p.l3, p.l4, 1, "leg 2 (guess)")
            return np.array([float(q1), float(q2), float(q3), float(q4)])

        def height(hx: float, ankle1: np.ndarray, ankle2: np.ndarray) -> float:
            return crouch * min(a[1] + math.sqrt(max(reach**2 - (hx - a[0]) ** 2, 0.01)) for a in (ankle1, ankle2))

        # Heel contact, single-support frame (ankle 1 at (0, h_p)); the swing foot turns down at a_c / T_ds.
        heel2 = np.array([big_d - p.l_p, 0.0])
        stance = np.array([0.0, p.h_p])

        def pendulum(hip: np.ndarray, ankle: np.ndarray) -> np.ndarray:
            """Hip velocity tangent to the circle about ``ankle`` (an inverted pendulum), horizontal part v."""
            rel = hip - ankle
            return v * np.array([1.0, -rel[0] / rel[1]])

        def lock(hip: np.ndarray, ankle1: np.ndarray, ankle2: np.ndarray) -> np.ndarray:
            """Knee locked: the hip where leg 1 (knee at β) reaches, moved towards ankle 2 until leg 2 reaches."""
            if not case.knee_locked:
                return hip
            hx = float(hip[0])
            toward = math.copysign(0.005, ankle2[0] - ankle1[0])
            for _ in range(200):
                hy = ankle1[1] + math.sqrt(max(locked_length**2 - (hx - ankle1[0]) ** 2, 0.01))
                if math.hypot(ankle2[0] - hx, ankle2[1] - hy) <= 0.995 * reach:
                    break
                hx += toward
            return np.array([hx, hy])

        hx_c = 0.5 * v * (duration - t_ds)  # the stance leg upright at mid-single-support, as q_int has it
        hx_c, hy_c = lock(
            np.array([hx_c, height(hx_c, stance, ankle_from_heel(heel2, a_c))]), stance, ankle_from_heel(heel2, a_c)
        )
        hip_v_c = pendulum(np.array([hx_c, hy_c]), stance)

        def contact(eps: float, hy: float) -> np.ndarray:
            ankle2 = ankle_from_heel(heel2, a_c - a_c / t_ds * eps)
            hip = np.array([hx_c, hy]) + hip_v_c * eps
            return np.concatenate([[a_c - a_c / t_ds * eps], angles(hip, stance, ankle2)])

        eps = 1e-6
        q_c = contact(0.0, hy_c)
        dq_c = (contact(eps, hy_c) - contact(-eps, hy_c)) / (2 * eps)  # [q_p2, q1, q2, q3, q4]
        # Toe impact, double-support frame (heel 1 at 0): the hip v·T_ds further than at the contact.
        hx_t = hx_c - heel2[0] + v * t_ds
        front = np.array([p.l_p, p.h_p])
        toe2 = np.array([-gap, 0.0])
        hx_t, hy_t = lock(
            np.array([hx_t, height(hx_t, front, ankle_from_toe(toe2, a_t))]), front, ankle_from_toe(toe2, a_t)
        )
        hip_v_t = pendulum(np.array([hx_t, hy_t]), front)

        def toe_off(eps: float) -> np.ndarray:
            c, s = math.cos(-a_c / t_ds * eps), math.sin(-a_c / t_ds * eps)
            ankle1 = np.array([p.l_p * c - p.h_p * s, p.l_p * s + p.h_p * c])  # foot 1 about its heel
            ankle2 = ankle_from_toe(toe2, a_t + a_t / t_ds * eps)
            return angles(np.array([hx_t, hy_t]) + hip_v_t * eps, ankle1, ankle2)

        q_t = toe_off(0.0)
        dq_t = (toe_off(eps) - toe_off(-eps)) / (2 * eps)  # [q1, q2, q3, q4]
        contact_state = {"q": q_c, "dq": dq_c}
        toe_off_state = {"q": q_t, "dq": dq_t, "dq_p1": -a_c / t_ds}
        return self._design_vector(values, contact_state, toe_off_state, beta)

    def _design_vector(self, values: dict[str, float], contact: dict, toe_off: dict, beta: float) -> np.ndarray:
        """The parameter vector of a design point from its two instants: the heel contact (``q``: [q_p2, q1, q2, q3,
        q4] and their rates) and the toe impact (``q``: [q1, q2, q3, q4], their rates, and the front foot's)."""
        case, layout = self.case, self.layout
        a_c, torso = values["contact_angle"], values["torso_lean"]
        q_c, dq_c, q_t, dq_t = contact["q"], contact["dq"], toe_off["q"], toe_off["dq"]
        if case.knee_locked:
            ss_end = [a_c, q_c[1], q_c[3], q_c[4], torso] + ([beta] if case.optimise_knee_angle else [])
            ss_vel = [dq_c[1], dq_c[3], 0.0]
            ds_end = [q_t[0], q_t[2], torso]
            ds_vel = [toe_off["dq_p1"], dq_t[0], dq_t[2], 0.0]
        else:
            ss_end = [a_c, q_c[1], q_c[2], q_c[3], q_c[4], torso]
            ss_vel = [dq_c[1], dq_c[2], dq_c[3], 0.0]
            ds_end = [q_t[0], q_t[1], q_t[2], torso]
            ds_vel = [toe_off["dq_p1"], dq_t[0], dq_t[1], dq_t[2], 0.0]
        blocks: dict[str, np.ndarray] = {
            "ds_end": np.array(ds_end),
            "ds_velocity": np.array(ds_vel),
            "ss_end": np.array(ss_end),
            "ss_velocity": np.array(ss_vel),
            "via": np.array([values["via_torso"]]),
            "timing": np.array([values["ds_fraction"]]),
        }
        if layout.has("stiffness"):
            blocks["stiffness"] = np.array([values["K"] / self.scales.stiffness])
        if layout.has("r2x"):
            blocks["r2x"] = np.zeros(4)
        if layout.has("peak_power"):
            n_peak = len(layout.get(np.zeros(layout.size), "peak_power"))
            blocks["peak_power"] = np.zeros(n_peak)
            return self.with_motion_peaks(np.clip(layout.pack(blocks), layout.lower, layout.upper))
        return np.clip(layout.pack(blocks), layout.lower, layout.upper)

    def with_motion_peaks(self, x: np.ndarray, n_grid: int = 21) -> np.ndarray:
        """``x`` with its peak-power variables just above its motion's own: 1.1 × the sampled peak + 1 W
        per role (the knee of C_s with the knee locked: the larger of its two roles' peaks)."""
        x = np.array(x, dtype=float)
        try:
            st = self.step(x, self.grids(n_grid), np)
        except np.linalg.LinAlgError:  # a singular closing Jacobian: no motion to take peaks of; x as it is
            return x
        peaks = np.abs(np.concatenate([st["ds"]["power"], st["ss"]["power"]])).max(axis=0)
        index = self.layout.index("peak_power")
        if index.stop - index.start == 5:
            peaks = np.array([peaks[0], peaks[2], peaks[3], peaks[5], max(peaks[1], peaks[4])])
        x[index] = (1.1 * peaks + 1.0) / self.scales.power
        return np.clip(x, self.layout.lower, self.layout.upper)
