"""The options of a co-simulated walk: :class:`CoSimSettings` for :func:`cosim.master.run_cosim`, and :class:`Gains`,
the tracking feedback of :class:`cosim.controller.Controller`."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from multibody import HYDROID

from .actuators import ActuatorSpec
from .zmp_guard import ZMP_GUARD_MARGIN

#: Largest 2 ζ ω_n h accepted: the explicit, held feedback of one step is stable for 2ζω_n h < 2 in the
#: error dynamics; with the half-step lag of the trapezoidal mean (Controller) a factor 4 margin is kept.
MAX_DAMPING_STEP = 0.5

#: CoSimSettings.unlock_lead's default (s): the IEHA distributor's full travel T_31 = 5 ms (fmus/ieha), the time
#: its chambers need to be connected once the pump pilots it.
UNLOCK_LEAD = 5e-3

#: The couplings of the FMUs to the plant (CoSimSettings.coupling, cosim.coupling).
COUPLINGS: tuple[str, ...] = ("lookahead", "delayed")


@dataclass(frozen=True)
class Gains:
    """Tracking feedback, shaped by the joint-space mass matrix (TOOLCHAIN.md "Feedback gains").

    Γ_fb = M_θ(θ_ref) (ω_n² e + 2 ζ ω_n ė), e = θ_ref − θ, with M_θ the single-support mass matrix in the
    joint angles θ (3.28): M_θ = T⁻ᵀ A(q) T⁻¹ for θ = T q_ss, A of (3.9). Every joint then has the error
    dynamics ë + 2ζω_n ė + ω_n² e ≈ 0 whatever its inertia; diagonal gains diverge at h = 1 ms on the
    light feet (large eigenvalues of M⁻¹K_d). Discrete stability of the sample-and-hold loop needs
    ω_n h ≪ 1 and 2ζω_n h < 2: at the defaults ω_n h = 0.03, 2ζω_n h = 0.06 for h = 1 ms.

    Attributes:
        omega_n: natural frequency of the error dynamics (rad/s). 30 rad/s (4.8 Hz) is a third of the
            IEHA's torque-loop crossover (100 rad/s, fmus/README.md) so the outer loop does not excite it.
        zeta: damping ratio (critically damped).
    """

    omega_n: float = 30.0
    zeta: float = 1.0

    def __post_init__(self) -> None:
        for name in ("omega_n", "zeta"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"Gains.{name} must be a finite number ≥ 0, got {v!r}")


@dataclass(frozen=True)
class CoSimSettings:
    """Options of :func:`cosim.master.run_cosim`.

    Attributes:
        h: communication step = Exudyn step (s); 1 ms keeps ω_n h = 0.03 at the default :class:`Gains`.
        n_steps: walking steps (touchdowns) to run.
        actuator: the actuator at each joint (:class:`cosim.actuators.ActuatorSpec`); the ideal one by default.
        gains: tracking feedback (:class:`Gains`); ``Gains(0, 0)`` is pure feed-forward.
        feedback: False removes the feedback (and with it the computed torque) altogether.
        max_phase_duration: a phase without touchdown after this long (s) is a fall; 2 s is several steps of any gait.
        min_hip_height: the hip below this height (m) is a fall (standing hip ≈ 0.84 m, l1 + l2 + h_p).
        check_contacts: check the contact conditions (4.17)–(4.23) (:mod:`multibody.exudyn_simulation`).
        flat_landing_tolerance: largest |q_p2| (rad) of a touchdown that counts as flat.
        tangential_touchdown: a swing foot that comes within this height (m) of the ground and turns up lands there,
            for references that land at rest (gait 1 (4.9), gait 3's heel; :func:`cosim.plant.lands_at_rest`);
            0.1 mm is a fifth of the optimiser's clearance margin and far below a walk's tracking errors.
        impulse_tolerance: a normal impact impulse within ± this (N·s) is a touchdown without impact, and the old
            stance foot's lift-off velocity (4.23) is checked to within it over the total mass; 0.05 N·s is 1–2.5 %
            of gait 2's landing impulses, above the sampling noise of gait 1's zero-velocity landing.
        warmup: the FMUs run this long (s) before t = 0 on the first demand and joint rates, so that they start in
            the steady state of the gait's initial torque and motion (the IEHA needs about 0.1 s to build its
            pressures); the energies count from t = 0.
        coupling: ``"lookahead"`` (the FMUs are stepped over the coming step and their torque acts over it) or
            ``"delayed"`` (they follow the step just taken, their torque acts one step late; used automatically for
            an FMU that cannot save its state); :mod:`cosim.coupling`.
        interface_damping: apply each FMU's sensitivity c = −∂τ/∂ω as an implicit joint damper over the step
            (look-ahead; :mod:`cosim.interface_damping`), which keeps a stiff actuator's held coupling stable.
        feed_forward_lead: extra lead (s) of the feed-forward over the actuator; None: 0 for the ideal actuator and
            the look-ahead coupling, h for the delayed one (its torque acts one step late).
        zmp_guard: margin (m) inside the foot's edges within which the stance ankle's demand keeps the predicted ZMP
            (4.18) in single support (:mod:`cosim.zmp_guard`); None: off. 5 mm (:data:`ZMP_GUARD_MARGIN`).
        rear_toe_contact: a leaving foot whose toe comes back onto the ground is held there until its normal reaction
            falls to 0 (``WalkSettings.rear_toe_contact``): gait 1's old stance foot leaves at zero velocity (4.9),
            so an actuator's lag brings its toe back. False: such a toe is a fall or a (4.23) violation.
        rear_toe_sliding: a held toe whose reaction leaves the friction cone (4.19) slides with Coulomb friction μ R2y
            until it stops or lets go; its work is booked in the robot balance. False: leaving the cone is a slip.
        rear_heel_contact: the mirror of ``rear_toe_contact`` for a leaving foot that tips back onto its heel.
        rocking_landing: flat-foot gaits: a swing foot that touches down on its toe or heel, more than
            ``flat_landing_tolerance`` off flat, is held on that end and rocks onto its sole, whose other end's
            touchdown is the landing (``WalkSettings.rocking_landing``); it holds that end with the rear-point
            models, so it is off unless both rear contacts are on. Off by default (the thesis study files turn it
            on): with Table 3.2's IEHAs a heel that scuffs mid-swing and slides leaves a coupling residual that
            does not shrink with h (0.21 J of 5 J at h = 0.5 and 0.25 ms). False: such a touchdown is a fall.
        zmp_guard_delivered: with the ZMP guard and the look-ahead coupling, the guard also checks the torques the
            actuators deliver over the step (:mod:`cosim.guard_hook`): a lagging drive delivers only part of a
            demand's jump at a leg exchange. False: the guard acts on the demands only.
        unlock_lead: how long (s) before the reference releases the locked stance knee its actuator already takes up
            its next role in normal mode (:meth:`cosim.roles.StepRoles.unlock_demand`); 0: at the release itself.
        computed_torque: the controller adds the change of the inverse dynamics (3.9) (double support (3.15)–(3.20))
            from the reference's state to the measured one, so that gravity's stiffness about the reference leaves
            the designed error dynamics as they are (:class:`cosim.controller.Controller`). Only with the feedback.
        decouple_ideal_joints: with mixed actuators and the look-ahead coupling, the ideal joints but the stance ankle
            take up the FMU joints' torque errors over each step (:mod:`cosim.decoupling`).
        knee_latch: knee-locked flat-foot gaits lock the stance knee when the landing knee reaches β, not at the
            touchdown (3.43)–(3.45) (``multibody.exudyn_simulation``, "Knee latch"), so that an early touchdown
            does not lock it off β.
        step_mean_torque: with the look-ahead coupling the plant gets each FMU's mean torque over the step and the
            FMU the joint rate predicted for when it acts (:mod:`cosim.fmu_stepping`): second order in h, where the
            end-of-step torque with the measured rate is first order.
        sizing: ``"table"``: the IEHAs keep Table 3.2's presets (``fmus/presets.toml``); ``"gait"``: every IEHA joint
            is sized from the walked gait for C_hex physical, or C_s physical when its locked knee stores
            (:mod:`cosim.sizing_from_gait`); the actuator's own parameters win over both.
        progress: optional callback ``progress(t, steps_done)`` called about every 0.05 s of simulated time.
    """

    h: float = 1e-3
    n_steps: int = 4
    actuator: ActuatorSpec = field(default_factory=ActuatorSpec)
    gains: Gains = field(default_factory=Gains)
    feedback: bool = True
    max_phase_duration: float = 2.0
    min_hip_height: float = 0.5
    check_contacts: bool = True
    flat_landing_tolerance: float = 2e-3
    tangential_touchdown: float = 1e-4
    impulse_tolerance: float = 5e-2
    warmup: float = 0.3
    coupling: str = "lookahead"
    interface_damping: bool = True
    feed_forward_lead: float | None = None
    zmp_guard: float | None = ZMP_GUARD_MARGIN
    rear_toe_contact: bool = True
    rear_toe_sliding: bool = True
    rear_heel_contact: bool = True
    rocking_landing: bool = False
    zmp_guard_delivered: bool = True
    unlock_lead: float = UNLOCK_LEAD
    computed_torque: bool = True
    decouple_ideal_joints: bool = True
    knee_latch: bool = True
    step_mean_torque: bool = True
    sizing: str = "table"
    progress: Callable[[float, int], None] | None = None

    def __post_init__(self) -> None:
        self._check_step_and_parts()
        self._check_times_and_margins()

    def _check_step_and_parts(self) -> None:
        if not (isinstance(self.h, (int, float)) and math.isfinite(self.h) and 1e-5 <= self.h <= 1e-2):
            raise ValueError(f"CoSimSettings.h must be a step in [1e-5, 1e-2] s, got {self.h!r}")
        if not (isinstance(self.n_steps, int) and not isinstance(self.n_steps, bool) and self.n_steps >= 1):
            raise ValueError(f"CoSimSettings.n_steps must be an integer ≥ 1, got {self.n_steps!r}")
        if not isinstance(self.actuator, ActuatorSpec):
            raise ValueError(f"CoSimSettings.actuator must be an ActuatorSpec, got {type(self.actuator).__name__}")
        if not isinstance(self.gains, Gains):
            raise ValueError(f"CoSimSettings.gains must be a Gains, got {type(self.gains).__name__}")
        if self.feedback and 2.0 * self.gains.zeta * self.gains.omega_n * self.h > MAX_DAMPING_STEP:
            h_max = MAX_DAMPING_STEP / (2.0 * self.gains.zeta * self.gains.omega_n)
            raise ValueError(
                f"CoSimSettings.gains: 2 ζ ω_n h = {2 * self.gains.zeta * self.gains.omega_n * self.h:.3f} exceeds "
                f"{MAX_DAMPING_STEP} (the sample-and-hold loop is not stable): at ω_n = {self.gains.omega_n:g} rad/s "
                f"h must be ≤ {h_max:.4g} s (or gains.omega_n lower)"
            )
        if self.coupling not in COUPLINGS:
            raise ValueError(f"CoSimSettings.coupling must be 'lookahead' or 'delayed', got {self.coupling!r}")
        if self.sizing not in SIZINGS:
            raise ValueError(f"CoSimSettings.sizing must be 'gait' or 'table', got {self.sizing!r}")
        if self.sizing == "gait" and not self.actuator.kinds_driven_by("ieha"):
            raise ValueError(
                "CoSimSettings.sizing = 'gait' sizes IEHA joints only, and this actuator drives none with one "
                f"({self.actuator.name!r}); use sizing = 'table' or an IEHA joint"
            )

    def _check_times_and_margins(self) -> None:
        if not (math.isfinite(self.warmup) and self.warmup >= 0):
            raise ValueError(f"CoSimSettings.warmup must be ≥ 0 s, got {self.warmup!r}")
        if self.feed_forward_lead is not None and not (
            math.isfinite(self.feed_forward_lead) and 0 <= self.feed_forward_lead <= 0.05
        ):
            raise ValueError(f"CoSimSettings.feed_forward_lead must be in [0, 0.05] s, got {self.feed_forward_lead!r}")
        if not (isinstance(self.unlock_lead, (int, float)) and math.isfinite(self.unlock_lead)) or not (
            0.0 <= self.unlock_lead <= 0.05
        ):
            raise ValueError(f"CoSimSettings.unlock_lead must be in [0, 0.05] s, got {self.unlock_lead!r}")
        if not (math.isfinite(self.max_phase_duration) and self.max_phase_duration > 0):
            raise ValueError(f"CoSimSettings.max_phase_duration must be positive, got {self.max_phase_duration!r}")
        if self.zmp_guard is not None and not (
            isinstance(self.zmp_guard, (int, float)) and 0.0 <= self.zmp_guard < 0.5 * HYDROID.L_p
        ):
            raise ValueError(
                f"CoSimSettings.zmp_guard must be None or a margin in [0, {0.5 * HYDROID.L_p:.4f}) m, "
                f"got {self.zmp_guard!r}"
            )


#: How the IEHAs are sized (:attr:`CoSimSettings.sizing`).
SIZINGS: tuple[str, ...] = ("gait", "table")

__all__ = ["COUPLINGS", "MAX_DAMPING_STEP", "SIZINGS", "UNLOCK_LEAD", "CoSimSettings", "Gains"]
