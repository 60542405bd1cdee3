"""The co-simulation master: the Exudyn biped walking through impacts, one actuator per physical joint.

Coupling (fixed communication step h = Exudyn's step)
-----------------------------------------------------
:func:`multibody.exudyn_simulation.simulate_walk` with ``sampling="step"`` calls the torque law once
at the start of every Exudyn step, t_k (TOOLCHAIN.md: the PreStep hook gets the end-of-step time;
the walk passes t − h), and holds its torque over [t_k, t_k+1]. At each call the master maps the
stance/swing roles onto left/right for the current step (:mod:`cosim.actuators`: each actuator
belongs to one physical joint for the whole walk, so the knee that stored energy in stance keeps its
accumulator when it swings), computes torque_ref with :class:`Controller`, sets it with the joint's
working mode, ω and θ, and returns the actuators' torque to Exudyn. Two schemes
(:attr:`CoSimSettings.coupling`):

* ``"lookahead"`` (default): every FMU is stepped at once over [t_k, t_k + h] (``doStep(t_k, h)``)
  and its mean torque over the step acts over it (where the FMU has the output, else its end-of-step torque;
  "Step-mean torque" below). The step that ends at a touchdown is shorter than h
  (the walk locates the impact inside it): at the next call the FMU state kept before the step
  (``fmi2GetFMUstate``) is restored and the step redone with the actual length τ
  (``canHandleVariableCommunicationStepSize``; both FMUs of ``fmus/`` have both capabilities).
* ``"delayed"``: the FMUs follow the multibody step just taken, [t_k−1, t_k], with the mean rate
  ω = Δθ/Δt (their ∫ torque·ω dt is then the multibody work of that torque), and their torque acts one
  step later. Used automatically for an FMU without FMU-state support.

Step-mean torque (look-ahead, :attr:`CoSimSettings.step_mean_torque`, on by default)
-------------------------------------------------------------------------------------
The plant is given each FMU's mean torque over the step, ``torque_mean`` (its angular impulse over the step / h,
an optional output of the common interface that both FMUs of ``fmus/`` have), and the FMU is given the joint rate
predicted for the time that torque acts. Why both: Exudyn's trapezoidal rule applies a torque held over step k as
½ (Γ_k−1 + Γ_k) (:mod:`cosim.energy`), so the step means reach the plant as the FMU's torque history delayed by
h/2, and the FMU's step k acts on the plant over [t_k + h/2, t_k+1 + h/2], centred on t_k+1. The controller's
feed-forward is sampled at τ_k + h for the same reason (:class:`Controller`), so the demand is on time for it. The
FMU's rate for the step is then the plant's rate at t_k+1, predicted with the reference's acceleration,
ω_k + h θ̈_ref (:meth:`_Law.fmu_rates`; ω_k on a phase's first step, which Exudyn starts afresh), and its
∫ τ ω dt is the plant's work of its torque to second order; the
interface damper's offset is that rate. The scheme before, the end-of-step torque τ(t_k+1) with the rate ω_k held,
is first order where the actuator's response within a step is not resolved by h (the electric drive's 0.5 ms
current loop at h = 1 ms: the trapezoid of its end values overstates the step's lag).
Measured with the electric drive, 4 steps at h = 1, 0.5 and 0.25 ms (2026-12-15), E_el per metre, first touchdown
and coupling residual (:func:`cosim.energy.coupling_table`, of the gross work):

- chapter-5 gait-1 optimum of case A at 0.5 m/s:
  - step mean, predicted rate: 64.296, 64.322, 64.283 J/m (+0.04 %, −0.06 %); 0.40897, 0.40902, 0.40904 s;
    −0.06, +0.007, +0.03 %;
  - step mean, rate ω_k held: 63.589, 63.968, 64.107 J/m (+0.60 %, +0.22 %); 0.40891, 0.40900, 0.40904 s;
    2.0, 1.0, 0.54 %;
  - end-of-step torque, ω_k held: 59.911, 62.589, 63.596 J/m (+4.5 %, +1.6 %); 0.41302, 0.41124, 0.41019 s;
    1.1, 0.47, 0.25 %;
  - the rate extrapolated from the measured ones, 2 ω_k − ω_k−1, converged as well on this walk, but fed the rates'
    step-to-step noise into the stiff IEHA: the all-IEHA gait-2 walk then scuffed its swing heel at 0.068 s instead
    of 0.276 s (``tests/test_cosim.py``).
- chapter-5 gait-2 optima: A at 0.5 m/s 16.766 J/m at every h (before: +0.24 %, +0.11 %), C1 at 0.8 m/s 42.091,
  42.107, 42.115 J/m (before: +0.16 %, +0.07 %).

Gait 1 lands tangentially, so its touchdown time is ill-conditioned and shows the coupling's order plainly. What it
costs: the FMUs' torques reach the plant h/2 later than with the end-of-step torque, a delay in the tracking and
ZMP-guard loops at h = 1 ms. Walks that sit on a ZMP edge can stop at 1 ms where they complete at 0.25 ms (measured
on chapter-5 gait-2 walks that stopped after the change: 3 of 6 complete at 0.25 ms with either coupling, 1 with the
old one only). Most walks the change stopped completed with the old coupling at 1 ms only (chapter-5 gait 1: 7 of 8
sampled fail at 0.25 ms with it). Tried and left out: applying 1.5 τ̄_k − 0.5 τ̄_k−1, which cancels the h/2 delay (8
of 12 such gait-2 walks complete again), but overshoots with the IEHA's stiff torque (three IEHA-knee tests of
``tests/test_cosim.py`` failed). False: the end-of-step torque and the held measured rate (the coupling before
2026-12-15).

Interface damping (look-ahead, :attr:`CoSimSettings.interface_damping`, on by default)
---------------------------------------------------------------------------------------
With ω held over the step the coupling is explicit in the joint rate: an FMU whose torque answers a change of ω
within the step like a damper c acts on the plant a step late, which diverges when h c / J > 2 (J the joint's
inertia). The IEHA swing ankle is the case (issue #7): near rest its vane-seal friction T_c tanh(ω/ω_s) has
the slope T_c/ω_s = 157 N·m·s/rad, and its hydraulic spring 2β D_a²/V_c = 2.9e4 N·m/rad gives k h/2 = 14 N·m·s/rad
over a step, on the 2.6e-3 kg·m² swing foot: h c / J ≈ 60 at h = 1 ms, the walk fell within 10 ms. So at each
step the master measures every FMU's sensitivity over the coming step, c_j = −∂τ(t_k + h)/∂ω
(:meth:`_Law.sensitivity`: central difference on copies of the FMU state, fmi2Get/SetFMUstate, with the rate
perturbed over the second half of the step only, so that a response that integrates ω (the chambers' spring)
is weighted as for the linear rate change the plant makes over the step (½ δ h) and a direct one (the friction)
fully; the perturbation is the last step's change of ω, at least :data:`SENSITIVITY_DELTA`, a secant across
the friction's kink rather than its tangent). Exudyn then applies over the step

    τ_applied(ω) = τ_fmu(t_k + h) + c_j (ω_k − ω),

the tree's own joint D-control with velocity offset ω_k (multibody.exudyn_model ``_PhaseRun.set_damping``):
zero at the step's start, in the implicit solver's Jacobian, so the plant sees the actuator's damping
implicitly and the loop is stable for any c h / J. It is applied only where it is needed: a joint whose held
coupling is stable, h c_j ≤ MAX_DAMPING_STEP · J_j (J_j = diag M_θ, the same margin as the PD gains), keeps
c_j = 0 (measured on the all-IEHA gait-2 walk: the stance joints and hips never need it, the swing ankle at
every step, the swing knee at 5 % of them, inside its friction band). c_j < 0 is never applied. The FMU itself
is not told of the correction (its inputs stay ω_k held).

Energy accounting with the damper. The FMUs' balances (:func:`cosim.energy.joint_mode_table`) use their own
cumulative outputs: E_mech = ∫ τ_fmu ω_k dt with their held ω_k, and they close to rounding. The whole-robot
balance uses the torque that really acted on the plant, Γ_k + c_k (ω_k − θ̇) through the trapezoidal rule
(:func:`cosim.energy.applied_torque`, from the ``c_iface_i``, ``omega_iface_i`` and ``dtheta_i`` columns). The
difference between the two works per joint, W_plant − E_mech, is the coupling residual
(:func:`cosim.energy.coupling_table`): energy the discrete coupling made or removed (the held ω, the damper's
linearisation), reported per joint and kept below 1 % of the gross work in the tests (measured on the all-IEHA
walk: 0.43 % at h = 0.5 ms, 0.23 % at 0.25 ms; the damper's own work is below 1e-4 J there).
Measured: the all-IEHA gait-2 walk that fell at t = 12, 53 and 106 ms at h = 1, 0.5 and 0.25 ms now runs to
t = 0.278 s at h = 0.5 ms and 0.25 ms alike (the same mid-swing heel scuff, q_p2 = 0.059 rad): there the coupling is
converged and the fall is the actuator's tracking of the swing leg's small torques (fmus/README.md, limitations).
At h = 1 ms it falls at 0.125 s: the swing ankle's chambers' spring acts as a stiffness over more than a step
(k h²/J ≈ 11), which a damper measured over one step does not stand in for. (The 1 ms walk reached 0.276 s too
while the IEHA's sub-steps started from lagged line pressures, before 2026-12-15.) The cost: two probe steps per
damped FMU and step.

The ideal built-in acts at once in both. Before t = 0 the FMUs are run for ``warmup`` with the first
demand and the initial joint rates (ramped up from rest), so that a hydraulic actuator starts pressurised, in
the steady state of the periodic gait's initial torque and motion.

Gait 3 (a reference with a double-support part, :class:`cosim.reference.DoubleSupportPart`): the walk starts
in double support (``WalkSettings(gait="heel_toe")``), the legs are exchanged at every heel strike (4.12) and
kept through the toe impact, and each support has its controller (:class:`Controller`); the single-support
reference is resynchronised at the toe impact (its time starts at T_ds there). With the knee lock (chapter 7's
B cases) the stance knee is locked from the toe impact ((3.46), ``toe_knee_locked``) to the heel strike, so its
actuator is in normal mode in double support and held or storing in single support (:attr:`_Law.knee_held`).
Gait 3 with springs is not walked yet (its springs act by phase and leg, spring modes 1–6).
Measured with the ideal actuator on a gait-3 optimum (case A, 1.2 m/s): one step
tracks within 3e-4 rad; over 4 steps (contact checks off) the error grows at each heel strike to 6e-3 rad,
since the touchdown happens 0.5 ms early and the post-impact state starts off the reference. With the
checks on, the walk stops at the first toe impact: the optimum's rear-toe reaction sits on the friction
cone there (|R2x|/R2y = μ, an active constraint), and the held torques exceed it by 0.19 % at h = 1 ms.

Actuator inertia (the FMUs' ``J_reflected``) is not added to the plant. The gaits are optimised with the
links of Table 3.1 only (model.md §2–§3: (3.2)–(3.6), the impact maps (3.32)–(3.46)); adding a joint
armature to Exudyn alone would make the tracked optimum dynamically inconsistent with the plant. The sizes
(single-support M_θ at mid-step of the gait-2 optimum, swing roles): the electric drive's J_rotor·N² =
0.1 kg·m² per joint is 0.07× the swing hip's diagonal inertia (1.38 kg·m²), 0.5× the swing knee's (0.21) and
38× the swing foot's about the ankle (2.6e-3); the IEHA vane's 5e-4 kg·m² is 0.19× the foot's. So for the
electric drive it changes the swing dynamics, the feed-forward (+J θ̈) and the energies at first order: it
belongs in the optimiser's model (a model.md decision) before the plant. Doing it here would also need
(not tried): a joint-space mass term on the kinematic tree (ObjectKinematicTree has no armature
parameter; e.g. an ObjectGenericODE2 with mass matrix diag(J) on the tree's node), Tᵀ diag(J) T in the
floating model's impact map, and ½ Σ J θ̇² in ``E_robot``.

ZMP guard (:attr:`CoSimSettings.zmp_guard`, on by default): in single support the stance ankle's demand is
limited so that the ZMP predicted at the sample's state from the demanded torques stays 5 mm inside the foot,
or, where the optimum's own ZMP comes nearer an edge, within 5 mm beyond the optimum's and never past the
edge (:mod:`cosim.zmp_guard`). An early or late touchdown starts the next step off the reference, and the feedback
would otherwise ask the stance ankle for more than the foot can carry at once. Measured with the electric drive
on chapter-5 gait-2 optima that stopped on (4.18) right after a touchdown (A at 1.1 m/s, B2-ankle at 0.9, B2-knee
at 0.7, C2 at 1.1): all four now walk 4 steps; the ideal actuator's walks of the same optima never trigger it.
With the look-ahead coupling the guard also acts on the torques the actuators deliver over the step
(:attr:`CoSimSettings.zmp_guard_delivered`, :meth:`_Law.guard_delivered`): at an exchange a drive with a lag delivers
only part of each jump within the step, and the ZMP the demands kept inside left the foot at the first sample after
it. Measured on the chapter-5 gait-1 walks with the electric drive: 12 of the 51 that stopped at the ZMP limit now
complete 4 steps, none of the others changes status; gait 2's and chapter 7's walks keep theirs.

Rear-toe contact (:attr:`CoSimSettings.rear_toe_contact`, on by default): a leaving foot whose toe comes back onto
the ground before it has left is held there by the rigid ground (``WalkSettings.rear_toe_contact``,
:mod:`multibody.exudyn_simulation`): a ``"rear_toe"`` impact, then single support with toe 2 held until its normal
reaction falls to 0, then free single support; the step's timeline, legs and working modes run on
(:meth:`_Law.continue_phase`; the ``phase`` column counts these phases, ``t_rel`` stays the step's). While the toe
is held the ``R2x``, ``R2y`` columns carry its reaction, which must stay in the friction cone (4.19). Measured on
the gait-1 optimum at 0.2 m/s with the electric drive: its toe comes back after every exchange, and the walk that
fell at the first one completes 4 steps. A flat touchdown that leaves the old stance foot turning down about its
toe (heel up) takes the same contact at once: the impact is followed by the ``"rear_toe"`` one at the same instant.
Where the held toe's reaction leaves the friction cone it slides (:attr:`CoSimSettings.rear_toe_sliding`, on by
default): Coulomb friction μ R2y against the slip, until it stops (held again) or lets go; ``R2x`` is then the
friction force and the cumulative ``W_friction`` column its work, a loss in the robot balance. Measured on the
chapter-5 gait-1 walks with the electric drive: the toes slide micrometres, their friction work is micro- to
milli-joules, and 35 of the 63 walks that stopped on that cone as a slip complete 4 steps.

Rear-heel contact (:attr:`CoSimSettings.rear_heel_contact`, on by default), the mirror: a leaving foot that tips back
onto its heel is held there (a ``"rear_heel"`` impact), and slides as the toe does. A heel that its held contact would
pull but that free goes straight back down slides from that instant; where the held end lets go as the other comes
down, the foot rocks onto it (``multibody.exudyn_simulation``, "Rear-heel contact"). Measured on the chapter-5 gait-1
walks with the electric drive, whose old stance ankle still carries its stance current right after the exchange: the
foot tips heel down within 1 ms (the optimum lifts it flat), and 6 walks that stopped there as a fall went on.

Stops are statuses, never exceptions: a walk ends ``"completed"`` after N steps, or with
``"fall"`` (no flat touchdown, a swing point through the ground, the hip below
``CoSimSettings.min_hip_height``), ``"lift_off"`` (4.17), ``"slip"`` (4.19), ``"zmp"`` (4.18),
``"impact"`` (4.21)–(4.23), ``"solver_failure"`` or ``"actuator_failure"``, with time, step and
reason; everything recorded up to then is kept.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from multibody import HYDROID, Biped
from multibody.exudyn_model import SolverSettings
from multibody.exudyn_simulation import WalkSettings, simulate_walk
from multibody.kinematics import B_DS, GENERAL_COORDINATES

from .actuators import (
    PHYSICAL_JOINTS,
    ActuatorError,
    ActuatorSpec,
    IdealActuator,
    make_actuators,
    role_maps,
    working_modes,
)
from .reference import ReferenceGait, theta_of
from .state_dynamics import StateDynamics, ideal_joint_compensation
from .zmp_guard import ZMP_GUARD_MARGIN, ZmpGuard

STATUSES: tuple[str, ...] = (
    "completed",
    "fall",
    "lift_off",
    "slip",
    "zmp",
    "impact",
    "solver_failure",
    "actuator_failure",
)


#: Largest 2 ζ ω_n h accepted: the explicit, held feedback of one step is stable for 2ζω_n h < 2 in the
#: error dynamics; with the half-step lag of the trapezoidal mean (Controller) a factor 4 margin is kept.
MAX_DAMPING_STEP = 0.5

#: Fraction of the warm-up over which the joint rates ramp from 0 to the initial ones (_Law.warm_up).
WARMUP_RAMP = 0.5

#: Rate perturbation of the interface Jacobian's central difference (rad/s, _Law.sensitivity): small against
#: the IEHA's friction smoothing (omega_smooth = 0.01 rad/s), so the tanh is differenced to (δ/ω_s)² = 1e-6
#: relative; the torques' rounding (1e-14 × 100 N·m) gives c to 1e-7 N·m·s/rad.
SENSITIVITY_DELTA = 1e-5

#: CoSimSettings.unlock_lead's default (s): the IEHA distributor's full travel T_31 = 5 ms (fmus/ieha), the time
#: its chambers need to be connected once the pump pilots it. Measured on the 28 chapter-7 gait-2 optima (IEHA
#: knees): 4 walks complete without the lead, 9 with 5 ms, 8 with 10 ms and 20 ms.
UNLOCK_LEAD = 5e-3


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
    """Options of :func:`run_cosim`.

    Attributes:
        h: communication step = Exudyn step (s).
        n_steps: walking steps (touchdowns) to run.
        actuator: which actuator drives the joints (:class:`cosim.actuators.ActuatorSpec`).
        gains: tracking feedback; ``Gains(0, 0)`` is pure feed-forward.
        feedback: False removes the feedback altogether.
        max_phase_duration: a step without touchdown after this long (s) is a fall.
        min_hip_height: the hip below this height (m) is a fall (standing hip ≈ 0.84 m, l1 + l2 + h_p).
        check_contacts: check no take-off, friction cone, ZMP, impact conditions (multibody.exudyn_simulation).
        flat_landing_tolerance: largest |q_p2| (rad) of a flat touchdown.
        tangential_touchdown: a swing foot that comes down to within this height (m) of the ground and turns up
            again touches down there (``WalkSettings.tangential_touchdown``), for a reference whose swing foot
            lands at rest only (:func:`_lands_at_rest`; a foot skimming the ground mid-swing in another gait is
            no landing; gait 3's heel strike, at zero heel velocity, likewise): gait 1 lands with zero velocity
            (model.md §5), tangentially, and a foot tracked to 1e-5 rad skims 1e-6–1e-5 m above the ground
            instead of crossing it. 0.1 mm is the default: a fifth of the optimiser's clearance margin (0.5 mm)
            and far below a walk's tracking errors.
        impulse_tolerance: a normal impact impulse within ± this (N·s) is a touchdown without impact
            (``WalkSettings.impulse_tolerance``): gait 1's zero-velocity landing, taken at the sample of the
            foot's lowest height, leaves a few 0.01 N·s of sampling and tracking (measured −0.031 N·s on the
            gait-1 optimum at 0.5 m/s), whose sign says nothing. 0.05 N·s is the default: 1–2.5 % of gait 2's
            landing impulses (2–5 N·s), an approach speed of a few mm/s. The old stance foot's lift-off
            velocity (4.23) is checked to within impulse_tolerance / total mass (1.1 mm/s) after every impact:
            the knee-locked gait-2 optima leave (4.23) active (the rear foot leaves at 0 m/s), and a walk
            leaves them at −0.3 to −100 µm/s; the next phase's ground check decides whether the foot leaves.
        warmup: the FMUs are first run this long (s) before t = 0 with the initial demand and joint rates
            (the rates ramped up from 0 over the first half, :data:`WARMUP_RAMP`), so that they start the walk
            in the steady state of the gait's initial torque and motion instead of at rest (the IEHA needs
            about 0.1 s to build its pressures); the energies are counted from t = 0.
        coupling: ``"lookahead"`` (default): at t_k every FMU is stepped over [t_k, t_k + h] with the demand and
            the joint state at t_k, and its torque over the step (``step_mean_torque``) acts over the step; when an
            impact cuts the step to τ < h, the FMU state kept before the step is restored (fmi2Get/SetFMUstate) and the
            step redone with τ. ``"delayed"``: the FMU follows the multibody step with its mean rate
            Δθ/Δt, and its torque acts one step later (for FMUs without FMU-state support, used
            automatically then). See the module docstring.
        interface_damping: the look-ahead coupling's interface Jacobian (module docstring, "Interface
            damping"): each FMU's c_j = −∂τ/∂ω over the step, applied in Exudyn as an implicit joint damper
            c_j (ω_k − ω). False: the FMU torque alone, held over the step (explicit in ω).
        feed_forward_lead: extra lead (s) of the feed-forward over the actuator: None is 0 for the ideal
            actuator and the look-ahead coupling, h for the delayed one (its torque acts one step late).
        zmp_guard: the margin (m) from the heel and toe edges inside which the stance ankle's demand keeps the
            predicted ZMP (:mod:`cosim.zmp_guard`, single support); None switches the limit off. Default
            :data:`cosim.zmp_guard.ZMP_GUARD_MARGIN` (5 mm). The walk's ZMP check (4.18) is unchanged: the
            guard acts on the demand (and, with ``zmp_guard_delivered``, on the torques delivered over the step), so
            an actuator can still tip the foot by what it does within the margin. The timeseries column
            ``zmp_guard`` is the change made to the stance ankle's demand (N·m, 0 where none).
        rear_toe_contact: a leaving foot whose toe comes back onto the ground before it has left is held there by
            the rigid ground until its normal reaction falls to 0 (``WalkSettings.rear_toe_contact``; a
            ``"rear_toe"`` impact, then single support with toe 2 held; the step's timeline runs on). Gait 1's
            old stance foot leaves at zero velocity ((4.9)): with the electric drive's lag its toe came back
            10–100 µm into the ground within a few ms in 74 of the 121 chapter-5 gait-1 walks, which stopped
            there as a fall before this contact existed. A flat touchdown whose impact leaves the old stance foot
            turning down about its toe (heel up, toe 1–5 mm/s down in chapter-5 gait-1 walks at 1.2–1.4 m/s,
            where (4.23) stopped them) is followed at once by the same impact and contact. False: such a toe is a
            fall or a (4.23) violation.
        rear_heel_contact: the mirror of ``rear_toe_contact``: a leaving foot that tips back onto its heel before it
            has left, or that a flat impact leaves turning down about its heel, is held on it until its normal
            reaction falls to 0 (``WalkSettings.rear_heel_contact``; a ``"rear_heel"`` impact). With the electric
            drive 6 chapter-5 gait-1 walks had their old stance heel 1–26 µm in the ground within 2 ms of an exchange,
            which stopped them as a fall. False: such a heel is a fall.
        zmp_guard_delivered: with the ZMP guard and the look-ahead coupling, the guard also checks the torques the
            actuators deliver over each step, and corrects the stance ankle's demand for what its actuator misses
            (:meth:`_Law.guard_delivered`). False: the guard acts on the demands only.
        rear_toe_sliding: with the contact, a held toe whose reaction leaves the friction cone (4.19) slides on the
            ground with Coulomb friction μ R2y against the slip until it stops or lets go
            (``WalkSettings.rear_toe_sliding``); its friction work is the timeseries' cumulative ``W_friction``,
            booked in the robot balance and the summary's ``E_friction_loss_J``. Measured on the chapter-5 gait-1
            walks with the electric drive: 63 of them stopped on that cone at the first exchange, the toe asked for
            |R2x|/R2y ≈ 1.0–2 against μ = 0.9. False: leaving the cone is a slip, a stop.
        unlock_lead: how long (s) before the reference releases the locked stance knee its actuator already takes
            up its next role, in normal mode and with that role's first demand, the lock still carrying the knee
            (:meth:`_Law.unlock_demand`; an ideal actuator, which acts at once, is not armed). Default
            :data:`UNLOCK_LEAD`; 0: the actuator leaves its held or storage mode at the release itself.
        computed_torque: the controller adds the change of the inverse dynamics ((3.9); in double support
            (3.15)–(3.20) with annex D's R2x) from the reference's state to the measured one, at the reference's
            accelerations (:class:`Controller`, "Computed torque"), so that the error dynamics are the designed ones
            whatever gravity does. False: the feed-forward at the reference's state plus the mass-matrix-shaped (in
            double support, projected) feedback (the law before 2026-12-15). Only with the feedback on.
        decouple_ideal_joints: with mixed actuators (an FMU at some joints, the ideal actuator at others) and the
            look-ahead coupling, in single support the ideal joints but the stance ankle take up the FMU joints'
            torque errors over each step (:meth:`_Law.decouple_ideal`), so that an IEHA knee's error does not drag
            the light swing foot with it. Measured on the chapter-7 gait-2 optima with IEHA knees (2026-12-15):
            18 of the 28 walk 4 steps with it, 10 without; on the knee-locked walk of ``tests/test_cosim.py`` the
            landings are 0.4–0.8 mrad off flat instead of 1.4–2.3. No effect where every joint has the same kind.
        knee_latch: knee-locked flat-foot gaits (gaits 1, 2: cases C1, C2, D; chapter 7's B): the knee lock is a stop
            at β that engages when the landing knee gets there, not at the touchdown where the knee then is
            (``multibody.exudyn_simulation``, "Knee latch"); until then the knee's actuator drives it, with the
            feed-forward of the reference's lock torque. Measured on the chapter-5 gait-1 optima C1, C2, D at
            0.4–0.9 m/s (2026-12-15): with the electric drive 18 of the 18 walk 4 steps with it, none without (each
            touchdown a few ms early locked the knee 13–28 mrad off β, and the next landing was off flat); with the
            ideal actuator 17 and 10. False: the lock engages at the touchdown (3.43)–(3.45).
        step_mean_torque: with the look-ahead coupling, the torque held on the plant over a step is the FMU's mean
            torque over it (the optional output ``torque_mean``, :data:`cosim.actuators.STEP_MEAN_TORQUE`), where the
            FMU has it, and that FMU is given the joint rate predicted for the time its step acts on the plant
            (:meth:`_Law.fmu_rates`); an FMU without the output keeps its end-of-step torque and the measured rate.
            Second order in h where the end-of-step torque is first order (module docstring, "Step-mean torque":
            on a gait-1 walk with the electric drive, halving h from 1 ms changes E_el per metre by 0.04 % instead
            of 4.5 %). False: the end-of-step torque and the measured rate at every FMU (the coupling before
            2026-12-15).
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
    zmp_guard_delivered: bool = True
    unlock_lead: float = UNLOCK_LEAD
    computed_torque: bool = True
    decouple_ideal_joints: bool = True
    knee_latch: bool = True
    step_mean_torque: bool = True
    progress: Callable[[float, int], None] | None = None

    def __post_init__(self) -> None:
        if not (isinstance(self.h, (int, float)) and math.isfinite(self.h) and 1e-5 <= self.h <= 1e-2):
            raise ValueError(f"CoSimSettings.h must be a step in [1e-5, 1e-2] s, got {self.h!r}")
        if not (isinstance(self.n_steps, int) and not isinstance(self.n_steps, bool) and self.n_steps >= 1):
            raise ValueError(f"CoSimSettings.n_steps must be an integer ≥ 1, got {self.n_steps!r}")
        if not isinstance(self.actuator, ActuatorSpec):
            raise ValueError(f"CoSimSettings.actuator must be an ActuatorSpec, got {type(self.actuator).__name__}")
        if not isinstance(self.gains, Gains):
            raise ValueError(f"CoSimSettings.gains must be a Gains, got {type(self.gains).__name__}")
        if self.feedback and 2.0 * self.gains.zeta * self.gains.omega_n * self.h > MAX_DAMPING_STEP:
            raise ValueError(
                f"CoSimSettings.gains: 2 ζ ω_n h = {2 * self.gains.zeta * self.gains.omega_n * self.h:.3f} exceeds "
                f"{MAX_DAMPING_STEP} (the sample-and-hold loop is not stable); lower gains.omega_n or h"
            )
        if self.coupling not in ("lookahead", "delayed"):
            raise ValueError(f"CoSimSettings.coupling must be 'lookahead' or 'delayed', got {self.coupling!r}")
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


@dataclass
class CoSimResult:
    """Outcome of :func:`run_cosim`.

    Attributes:
        status: one of :data:`STATUSES`; reason: text; t_status: time (s); steps_completed: touchdowns.
        timeseries: one row per sample (see :func:`run_cosim`).
        actuator_log: one row per communication step (:func:`actuator_log`), the input of the energy
            accounting (:mod:`cosim.energy`).
        events: impacts (multibody.exudyn_simulation's events table).
        actuator: description; output_names: the Real outputs recorded per joint.
        reference: the tracked gait; settings: the options; distance_m: hip travel in x (m).
        messages: FMU log messages by joint (at most 100 each).
        wall_time_s: wall time of the walk.
        start_level_m: how far (m) the start state's leaving foot was raised onto the ground, within the optimiser's
            tolerance (``multibody.exudyn_simulation.START_LEVEL_TOLERANCE``); 0 where it was not below it.
        coupling: the coupling the walk used, ``"lookahead"`` or ``"delayed"`` (:attr:`CoSimSettings.coupling`, or
            ``"delayed"`` where an FMU cannot save its state); empty with the ideal actuator at every joint.
    """

    status: str
    reason: str
    t_status: float
    steps_completed: int
    timeseries: pd.DataFrame
    actuator_log: pd.DataFrame
    events: pd.DataFrame
    actuator: str
    output_names: tuple[str, ...]
    reference: ReferenceGait
    settings: CoSimSettings
    distance_m: float
    messages: dict[str, list[tuple[str, str]]]
    wall_time_s: float
    start_level_m: float = 0.0
    coupling: str = ""

    @property
    def completed(self) -> bool:
        return self.status == "completed"


class Controller:
    """Feed-forward plus mass-matrix-shaped PD on the joint angles (:class:`Gains`).

    Γ_ref(t_k) = Γ_ff(τ_k + h) + M_θ(τ_k) (ω_n² e + 2ζω_n ė), with τ_k = t_k − t_step the time in the step,
    e = θ_ref(τ_k) − θ(t_k) and ė = θ̇_ref(τ_k) − θ̇(t_k). Why the feed-forward at τ_k + h: Exudyn's trapezoidal rule
    (Newmark γ = ½) uses the accelerations at both ends of a step, and the start-of-step acceleration was
    computed with the previous step's held torque, so a torque held over step k acts as (Γ_k−1 + Γ_k)/2.
    Sampling at τ_k + h makes that mean Γ_ff(τ_k + h/2) + O(h²), the midpoint value (measured: the
    tracking error of pure feed-forward over 20 ms drops from first to second order in h).
    Γ_ff is the inverse dynamics (3.9) of the reference; Γ2 is 0 while the stance knee is locked.
    Everything that depends on τ only is tabulated once on the grid τ_k = t0 + k h (every phase starts its
    Exudyn steps at its own start, so the grid is the same for every step).

    Computed torque (:attr:`CoSimSettings.computed_torque`, on by default): in single support the law above adds
    ΔΓ = ID(q, q̇, q̈_ref(τ_k)) − ID(q_ref, q̇_ref, q̈_ref)(τ_k), the change of the inverse dynamics (3.9) from the
    reference's state to the measured one (:class:`cosim.state_dynamics.StateDynamics`). Without it the error
    dynamics are ë + 2ζω_n ė + (ω_n² + M_θ⁻¹ ∂G_θ/∂θ) e ≈ 0: gravity's stiffness about the reference adds to the
    feedback's, and on the stance leg it is negative. Measured on the chapter-5 gait-1 optimum A at 0.4 m/s: the
    eigenvalues of M_θ⁻¹ ∂G_θ/∂θ along the step reach −590 to −1020 s⁻² (the stance knee folding under the trunk),
    against ω_n² = 900, so the loop was unstable over part of the step: a 0.3 rad/s error of the stance thigh's
    rate grew to 0.36 rad within 0.1 s, and the electric drive's walk, started 15 mrad off by a 5 ms early
    touchdown, kept that error over the next step and stopped with its ZMP past the toe. With ΔΓ the error
    dynamics are the designed ones up to M_θ's own change, a second-order term. The parallel springs' K e is not
    compensated: it only adds stiffness. With the stance knee locked its row is the lock's and is dropped, as the
    feed-forward's. In double support (gait 3) the law adds the same change of the double-support inverse dynamics
    (3.15)–(3.20), R2x by annex D at each state, so the split of the load between the feet is that of the measured
    state too. Measured on the chapter-7 gait-3 optima (14 walks, 2026-12-15): with the ideal actuator 12 walk 4
    steps with it, 10 without (two stopped at a double support's first sample with the front heel pulled, R1y =
    −140 N: the feed-forward of the reference's state at the state after a heel strike that differed from it); with
    the electric drive 2 and 0. Its cost: one inverse dynamics per double-support step, 1.1 ms on this machine
    (``benchmarks/cosim_computed_torque.py``: a 4-step gait-3 walk at 0.8 m/s takes 1.86 s instead of 1.44 s).

    Gait 3 has one controller per support (:class:`_Law`): ``support="double"`` tracks the double-support
    phase in q_ds (θ = T_ds q_ds, (3.28) with the front foot angle q_p1), its feed-forward is (3.15)–(3.20)
    with R2x by annex D, as the optimiser; the single-support one starts its grid at t0 = T_ds. The
    double-support gains are shaped by the single-support M_θ at the same link angles (q_p1 left out), which
    only scales the feedback.
    """

    def __init__(
        self,
        reference: ReferenceGait,
        h: float,
        gains: Gains,
        feedback: bool,
        horizon: float,
        lead: float = 0.0,
        support: str = "single",
        dynamics: StateDynamics | None = None,
    ) -> None:
        self.ref, self.h = reference, h
        biped = Biped()
        n = math.ceil(horizon / h) + 2
        t0 = reference.double_time if support == "single" else 0.0
        tau = t0 + np.arange(n) * h
        mid = tau + h + lead  # see the class docstring; lead: the actuator's known delay
        T_ss = np.array(biped.joint_angles(np.eye(6), "single")).T  # θ = T q_ss (3.28), as the ZMP guard's
        self.double = support == "double"
        if self.double:
            self.T = theta_of(np.eye(7)).T  # θ = T_ds q_ds
            q_ds, dq_ds, ddq_ds = reference.double.state(tau)  # type: ignore[union-attr]
            q_k = q_ds[:, 1:]
            # The step that ends at the toe impact takes the feed-forward at T_ds, not extrapolated past it.
            self.ff = reference.double_feed_forward(np.minimum(mid, reference.double_time), biped)
        else:
            self.T = T_ss
            q_k, dq_k, ddq_k = reference.state(tau)
            self.ff = reference.feed_forward(mid, biped)
        self.theta_ref, self.dtheta_ref = reference.theta(tau, support)
        #: the reference's joint accelerations θ̈_ref = T q̈_ref on the grid (n, 6) (the step-mean joints' rate, _Law)
        self.ddtheta_ref = (ddq_ds if self.double else ddq_k) @ self.T.T
        if self.double:
            self.q_ref, self.dq_ref = q_ds, dq_ds
        if self.double and feedback and (gains.omega_n > 0 or gains.zeta > 0):
            # The closed chain (rear toe on the ground) has 5 degrees of freedom for 6 joints: feedback on
            # the θ errors would push against the toe constraint (measured: the reactions ring and the heel
            # lifts within 4 ms). The errors are projected on the free motions N (null space of the toe
            # Jacobian, orthonormal) and the torques solve Nᵀ B Γ = Nᵀ A N a, least norm, with a the
            # critically damped correction of the free coordinates: every free mode gets ë + 2ζω ė + ω² e = 0.
            A = biped.mass_matrix(q_ds, "double")  # (n, 7, 7)
            J = biped.jacobian("toe2", q_ds, "double")  # (n, 2, 7)
            Nt = np.linalg.svd(J)[2][:, 2:]  # (n, 5, 7): Nᵀ, the free motions, batched over the grid
            self.P = Nt
            N = np.swapaxes(Nt, 1, 2)
            self.G = np.linalg.pinv(Nt @ B_DS) @ Nt @ A @ N
            self.w2, self.c = gains.omega_n**2, 2.0 * gains.zeta * gains.omega_n
            self.Kp = self.Kd = None
        # M_θ on the grid, single support (computed once: the gains and the interface damper's inertias share it)
        M = None if self.double else self._mass(biped, q_k, T_ss)
        if M is not None and feedback and (gains.omega_n > 0 or gains.zeta > 0):
            self.Kp = gains.omega_n**2 * M
            self.Kd = 2.0 * gains.zeta * gains.omega_n * M
        else:
            self.Kp = self.Kd = None
        #: each joint's own inertia on the grid (n, 6), diag M_θ (the interface damper's criterion, _Law); None in
        #: double support, where every FMU's damper is applied
        self.inertia = None if self.double else np.einsum("nii->ni", M)
        #: the reference's own ZMP on the grid (n,), single support (3.14): the ZMP guard never holds the walk
        #: tighter than the optimum itself goes (cosim.zmp_guard); None in double support
        self.zmp_ref = None
        if not self.double:
            self.zmp_ref = np.asarray(
                biped.single_support(q_k, dq_k, ddq_k, springs=reference.spring_model()).zmp, dtype=float
            )
        self.feedback_ds = self.double and feedback and (gains.omega_n > 0 or gains.zeta > 0)
        #: the stance knee's feed-forward before the knee lock zeroes it: the lock's torque in a knee-locked gait,
        #: which the knee's actuator takes while a landing knee is on its way to its latch (CoSimSettings.knee_latch)
        self.ff_knee = self.ff[:, 1].copy()
        if reference.knee_locked and not self.double:  # gait 3 locks the stance knee in single support only
            self.ff[:, 1] = 0.0
        self.n = n
        #: computed torque (class docstring): the state's inverse dynamics, the reference's accelerations and its
        #: inverse dynamics on the grid; None where it is off (double support, no feedback, or not asked for)
        self.dynamics = dynamics if self.Kp is not None else None
        if self.dynamics is not None:
            self.ddq_ref = np.ascontiguousarray(ddq_k)
            self.id_ref = self.dynamics.reference_torques(q_k, dq_k, ddq_k)
        #: computed torque in double support (class docstring): the biped whose inverse dynamics (3.15)–(3.20)
        #: with annex D's R2x is taken at the measured state; None where it is off
        self.biped_ds = None
        if self.feedback_ds and dynamics is not None:
            self.biped_ds = biped
            self.ddq_ref = np.ascontiguousarray(ddq_ds)
            self.id_ref = np.array(biped.double_support(q_ds, dq_ds, ddq_ds).torque)

    @staticmethod
    def _mass(biped: Biped, q_k: np.ndarray, T_ss: np.ndarray) -> np.ndarray:
        """M_θ = T⁻ᵀ A(q) T⁻¹ at the grid states (n, 6, 6), single support (3.28)."""
        A = biped.mass_matrix(q_k, "single")  # (n, 6, 6) in q_ss
        Tinv = np.linalg.inv(T_ss)
        return np.einsum("ji,njk,kl->nil", Tinv, A, Tinv)

    def index(self, tau: float) -> int:
        k = round(tau / self.h)
        return min(max(k, 0), self.n - 1)

    def torque_ref(self, k: int, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Γ_ref at grid point k for the phase's coordinates q, q̇ (q_ss, or q_ds in double support)."""
        out = self.ff[k].copy()
        if self.Kp is not None:
            e = self.theta_ref[k] - self.T @ q
            de = self.dtheta_ref[k] - self.T @ dq
            out += self.Kp[k] @ e + self.Kd[k] @ de
            if self.dynamics is not None:
                out += self.dynamics.joint_torques(q, dq, self.ddq_ref[k]) - self.id_ref[k]
        elif self.feedback_ds:
            a = self.P[k] @ (self.w2 * (self.q_ref[k] - q) + self.c * (self.dq_ref[k] - dq))
            out += self.G[k] @ a
            if self.biped_ds is not None:
                now = self.biped_ds.double_support(q[None], dq[None], self.ddq_ref[k][None]).torque
                out += np.asarray(now)[0] - self.id_ref[k]
        return out


class _AbortError(Exception):
    """Ends the walk from inside the torque law (actuator failure)."""


class _Law:
    """The torque law handed to simulate_walk: actuators, role mapping and controller per step."""

    def __init__(self, reference: ReferenceGait, settings: CoSimSettings, actuators: list, mode_inputs: dict) -> None:
        self.ref, self.s, self.acts, self.mode_inputs = reference, settings, actuators, mode_inputs
        self.ideal = all(isinstance(a, IdealActuator) for a in actuators)
        self.is_ideal = [isinstance(a, IdealActuator) for a in actuators]
        #: ideal actuators at some joints, FMUs at the others (decouple_ideal)
        self.mixed = any(self.is_ideal) and not self.ideal
        self.lookahead = (
            not self.ideal
            and settings.coupling == "lookahead"
            and all(getattr(a, "can_rollback", False) for a in actuators)
        )
        self.pending: list[tuple] = [()] * len(actuators)
        #: joints whose FMU gets the interface damper (look-ahead coupling only)
        self.damped = [self.lookahead and settings.interface_damping and not i for i in self.is_ideal]
        #: joints whose FMU's step-mean torque acts over the step (CoSimSettings.step_mean_torque)
        self.step_mean = [
            self.lookahead and settings.step_mean_torque and not i and getattr(a, "has_step_mean", False)
            for a, i in zip(actuators, self.is_ideal, strict=True)
        ]
        for act, mean in zip(actuators, self.step_mean, strict=True):
            if mean:
                act.use_step_mean(True)
        self._step_mean_phys = np.array(self.step_mean, dtype=bool)
        self._any_step_mean = bool(self._step_mean_phys.any())
        self.c_role = np.zeros(6)
        self.omega_role = np.zeros(6)
        self.omega_prev = [0.0] * 6  # the physical rates at the previous call (the secant of sensitivity)

        self.h_pending = settings.h
        lead = settings.feed_forward_lead
        if lead is None:
            lead = 0.0 if (self.ideal or self.lookahead) else settings.h
        #: the single-support inverse dynamics at the measured state, shared by the computed torque and the ZMP guard
        self.dynamics = StateDynamics(HYDROID)
        self.controllers = {
            support: Controller(
                reference,
                settings.h,
                settings.gains,
                settings.feedback,
                settings.max_phase_duration,
                lead,
                support,
                self.dynamics if settings.computed_torque else None,
            )
            for support in (("single", "double") if reference.double is not None else ("single",))
        }
        self.controller = self.controllers["double" if reference.double is not None else "single"]
        self._T_inv = np.linalg.inv(self.controllers["single"].T)  # θ = T q_ss (3.28), for decouple_ideal
        #: the stance-ankle limit that keeps the ZMP in the foot (cosim.zmp_guard), single support; None: off
        self.guard = (
            None
            if settings.zmp_guard is None
            else ZmpGuard(settings.zmp_guard, reference.spring_model(), HYDROID, self.dynamics)
        )
        self.T = self.controller.T
        self.phase = -1
        self.t_phase = 0.0
        #: the start of each phase's step timeline (a rear-toe contact's phases continue their step's)
        self.phase_starts: dict[int, float] = {}
        self.stance = "left"
        self.lock_engaged = True
        self.support = ""
        self.k = 0
        self.t_prev: float | None = None
        self.theta_phys_prev = np.zeros(6)
        self.records: list[tuple] = []
        self.next_progress = 0.0
        self.steps = 0
        self.snapshots: list[tuple] = []
        self.set_roles()
        self.torque_ref_phys = np.zeros(6)
        self.held_modes = self.modes
        self.held_codes = self.mode_codes

    def set_knee_lock(self, engaged: bool) -> None:
        """Called by the walk before each phase: whether the stance knee's lock is engaged in it (False while a
        landing knee is on its way to its latch, :attr:`CoSimSettings.knee_latch`). The knee is then driven by its
        actuator in normal mode, with the reference's lock torque as its feed-forward (:attr:`Controller.ff_knee`)."""
        if engaged != self.lock_engaged:
            self.lock_engaged = engaged
            self.set_roles()

    @property
    def knee_held(self) -> bool:
        """The stance knee is locked now: in every phase of a knee-locked flat-foot gait, in single support only
        for gait 3 (locked from the toe impact (3.46) to the heel strike)."""
        support = self.support or ("double" if self.ref.double is not None else "single")
        return self.ref.knee_locked and support == "single" and self.lock_engaged

    def set_roles(self) -> None:
        self.index, self.sign = role_maps(self.stance)
        #: the physical joint that is the stance ankle now (``index`` maps physical joints to roles)
        self.stance_ankle = int(np.flatnonzero(self.index == 0)[0])
        self.modes = working_modes(self.stance, self.knee_held, self.ref.storage)
        self.mode_codes = [self.mode_inputs[j][m] for j, m in enumerate(self.modes)]

    def start_phase(self, phase: int, support: str, t: float) -> None:
        # Flat-foot gaits: every touchdown exchanges the legs (3.47). Gait 3: the heel strike does (4.12), so
        # every double-support phase but the first; the toe impact keeps the labels.
        if self.phase >= 0 and (self.ref.double is None or support == "double"):
            self.stance = "right" if self.stance == "left" else "left"
            self.steps += 1
        self.support = support
        self.set_roles()  # the legs, and for gait 3 the knee lock, change with the phase
        self.controller = self.controllers[support]
        self.T = self.controller.T
        self.phase, self.t_phase, self.support, self.k = phase, t, support, 0
        self.phase_starts[phase] = t

    def continue_phase(self, phase: int, t: float) -> None:
        """A phase that goes on with the current step (a rear-toe contact taken up or let go): same legs, same
        controller and timeline; only the per-phase sample count restarts."""
        self.phase, self.k = phase, 0
        self.phase_starts[phase] = self.t_phase

    def unlock_demand(self, t: float) -> tuple[int, float] | None:
        """The locked stance knee's actuator over the last :attr:`CoSimSettings.unlock_lead` before the reference
        releases the knee: ``(physical joint, demand)``, else None.

        The reference releases the knee at its touchdown (flat-foot gaits, (3.43)–(3.45): the landing knee is
        locked and the old one released) or at its heel strike (gait 3, (3.46)), and the knee then becomes the
        swing knee (role 5), or the rear knee of double support (gait 3, also θ5). Over the lead, the knee's
        actuator leaves its held or storage mode for the normal one and is asked for the feed-forward of that
        next role at its first sample, while the lock still carries the knee (it does not move, so the actuator
        does no work on it; Γ2 stays 0 in the plant). Why: the release gives the knee its post-impact rate at
        once, and an IEHA whose distributor is still centred (S2: both chambers blocked) meets it with its
        chambers shut: the vane compresses the fluid at β D_a ω / V_c (0.85 MPa per ms at the knee at 1.2 rad/s)
        and brakes the swing (measured on chapter 7's gait-2 walks: the knee gave 24 N·m for 5 N·m asked, and
        the toe it should lift struck the ground 6 ms into the swing). With the lead its distributor has opened
        to the side of the coming torque and its chambers hold that torque when the knee is released."""
        lead = self.s.unlock_lead
        if lead <= 0.0 or not self.knee_held:
            return None
        release = self.ref.step_time - self.ref.double_time  # from the start of the locked phase
        if t - self.t_phase < release - lead - 1e-12:
            return None
        j = int(np.flatnonzero(self.index == 1)[0])
        if self.is_ideal[j]:
            return None  # it acts at once
        index, sign = role_maps("right" if self.stance == "left" else "left")
        next_role = 4
        if index[j] != next_role:  # pragma: no cover - the leg exchange (3.47) maps the stance knee to θ5
            raise RuntimeError(f"unlock_lead: the released knee {PHYSICAL_JOINTS[j]} would take role {index[j] + 1}")
        first = self.controllers["double" if self.ref.double is not None else "single"].ff[0]
        return j, float(sign[j] * first[next_role])

    def sync(self, t: float, theta_phys: np.ndarray, omega_phys: np.ndarray | None = None) -> None:
        """Advance every actuator from t_prev to t (the joints moved to ``theta_phys``) and snapshot them."""
        if self.t_prev is None:
            self.warm_up(t, theta_phys, np.zeros(6) if omega_phys is None else omega_phys)
            self.snapshot(t, theta_phys, ("",) * 6, np.zeros(6))
        elif self.lookahead:
            # The pending step [t_prev, t_prev + h] was taken ahead; an impact cut it to t − t_prev.
            dt = t - self.t_prev
            if abs(dt - self.h_pending) > 1e-12:
                for j, act in enumerate(self.acts):
                    act.restore_state()
                    if dt > 1e-15:
                        act.set_inputs(*self.pending[j])
                        act.step(self.t_prev, dt, self.pending[j][1] * dt)
            if dt > 1e-15:
                self.snapshot(t, theta_phys, self.held_modes, self.torque_ref_phys)
        elif t > self.t_prev + 1e-15:
            dt = t - self.t_prev
            dtheta = theta_phys - self.theta_phys_prev
            omega = dtheta / dt
            for j, act in enumerate(self.acts):
                act.set_inputs(self.torque_ref_phys[j], float(omega[j]), float(theta_phys[j]), self.held_codes[j])
                act.step(self.t_prev, dt, float(dtheta[j]))
            self.snapshot(t, theta_phys, self.held_modes, self.torque_ref_phys)
        self.t_prev = t
        self.theta_phys_prev = theta_phys

    def warm_up(self, t: float, theta_phys: np.ndarray, omega_phys: np.ndarray) -> None:
        """Run the actuators from t − warmup to t with the first demand and the initial joint rates
        (settings.warmup), so that they start the walk in the steady state of the gait's initial
        torque and motion (pressures built, pump flow matching the vane flow). The FMUs see θ only as
        a range check (the IEHA's chamber volumes are linearised), so ω can be set freely: it ramps
        from 0 to the initial rate over the first half of the warm-up (:data:`WARMUP_RAMP`) and is
        held over the second half. Starting at the full rate would begin with the joint moving while
        the distributor still blocks the chambers (the FMU starts at zero pressure, in S2), a hydraulic
        lock the walk never sees; from rest the pressures build first, then the flow follows."""
        if self.ideal or self.s.warmup <= 0:
            return
        n = max(1, math.ceil(self.s.warmup / self.s.h - 1e-9))
        h = self.s.warmup / n
        n_ramp = WARMUP_RAMP * n
        for i in range(n):
            ramp = min(1.0, (i + 1) / n_ramp)
            for j, act in enumerate(self.acts):
                act.set_inputs(
                    self.torque_ref_phys[j], ramp * float(omega_phys[j]), float(theta_phys[j]), self.held_codes[j]
                )
                act.step(t - self.s.warmup + i * h, h, 0.0)

    def snapshot(self, t: float, theta_phys: np.ndarray, modes: tuple[str, ...], torque_ref: np.ndarray) -> None:
        """Actuator state at t; ``modes`` and ``torque_ref`` are those of the interval that ends at t."""
        outputs = [act.outputs() for act in self.acts]
        self.snapshots.append((t, outputs, theta_phys.copy(), tuple(modes), np.array(torque_ref, dtype=float)))

    def joint_damping(self) -> tuple[np.ndarray, np.ndarray]:
        """The interface damper of the step just commanded, by role: (c, ω_k) (multibody.exudyn_model,
        ``_PhaseRun.set_damping``; module docstring, "Interface damping")."""
        return self.c_role, self.omega_role

    def sensitivity(self, act: object, t: float, inputs: tuple, delta: float = 0.0, mean: bool = False) -> float:
        """c = −∂τ/∂ω of one FMU over the coming step, by central difference on copies of its state: of its
        end-of-step torque τ(t + h), or with ``mean`` of its step-mean torque (CoSimSettings.step_mean_torque).

        The FMU's state was just saved (``save_state``) with ``inputs`` set. End-of-step torque: it is stepped over
        [t, t + h/2] with ω and that state kept in the probe slot; from there, for each sign, over [t + h/2, t + h]
        with ω ± δ, then back to the probe slot; finally back to the saved state, inputs set again. The late
        perturbation weighs a response that integrates ω (the chambers' spring: ½ δ h at the step's end) as the
        plant's linear rate change over the step does, and a direct one (the friction) fully. Step-mean torque:
        for each sign it is stepped over [t, t + h] with ω ± δ from the saved state; the mean weighs the friction
        fully and the spring by ½ δ h (the linear rate change gives ⅓ δ h: the damper errs on the stable side).
        δ = max(``delta``, :data:`SENSITIVITY_DELTA`), ``delta`` being the joint's last change of rate (a secant
        across the friction's kink). A negative value (the actuator pushing along an unexpected motion) is not
        applied: returns max(c, 0)."""
        torque_ref, omega, theta, code = inputs
        h = self.s.h
        delta = max(SENSITIVITY_DELTA, delta)
        if mean:  # the whole step perturbed, from the saved state
            start, span, slot = t, h, 0
        else:  # its second half perturbed, from the state at t + h/2 kept in the probe slot
            act.step(t, 0.5 * h, omega * 0.5 * h)  # type: ignore[attr-defined]
            act.save_state(1)  # type: ignore[attr-defined]
            start, span, slot = t + 0.5 * h, 0.5 * h, 1
        act.set_inputs(torque_ref, omega + delta, theta, code)  # type: ignore[attr-defined]
        act.step(start, span, (omega + delta) * span)  # type: ignore[attr-defined]
        tau_plus = act.torque()  # type: ignore[attr-defined]
        act.restore_state(slot, read_outputs=False)  # type: ignore[attr-defined]
        act.set_inputs(torque_ref, omega - delta, theta, code)  # type: ignore[attr-defined]
        act.step(start, span, (omega - delta) * span)  # type: ignore[attr-defined]
        tau_minus = act.torque()  # type: ignore[attr-defined]
        act.restore_state(0, read_outputs=False)  # type: ignore[attr-defined]
        act.set_inputs(torque_ref, omega, theta, code)  # type: ignore[attr-defined]
        return max(0.0, -(tau_plus - tau_minus) / (2.0 * delta))

    def fmu_rates(self, rate_phys: np.ndarray, k: int) -> np.ndarray:
        """The joint rates the FMUs are given for the coming step (look-ahead coupling), physical joints.

        The measured rate ω_k, but at a step-mean joint (CoSimSettings.step_mean_torque) the rate at the time its
        step acts on the plant: Exudyn's trapezoidal rule applies the torque held over step k as ½ (Γ_k−1 + Γ_k), so
        the step means τ̄ reach the plant h/2 late, and the FMU's step k acts there centred on t_k+1 (module
        docstring, "Step-mean torque"). Its rate is predicted with the reference's acceleration, ω_k + h θ̈_ref(τ_k)
        (grid point k): smooth, where an extrapolation of the measured rates would feed their step-to-step noise
        back into a stiff actuator. On a phase's first step the rate is ω_k: Exudyn starts a phase from freshly
        computed accelerations, so that step's torque acts over the step itself, not h/2 late (:mod:`cosim.energy`),
        and the FMU goes on from the rate it had (the warm-up's, at the walk's start)."""
        omega = rate_phys.copy()
        if self._any_step_mean and self.k > 0:
            mean = self._step_mean_phys
            acc = self.sign * self.controller.ddtheta_ref[k][self.index]
            omega[mean] += self.s.h * acc[mean]
        return omega

    def decouple_ideal(self, t: float, q: np.ndarray, dq: np.ndarray, omega_phys: list, angle_phys: list) -> None:
        """Mixed actuators (look-ahead coupling, single support): the ideal joints take up the FMU joints' torque
        errors over the coming step, so that their own accelerations are those of the demands
        (:attr:`CoSimSettings.decouple_ideal_joints`).

        With W = M_θ⁻¹ at the measured state (on the free joints: without the locked stance knee), the ideal joints'
        accelerations are unchanged by the FMU joints' errors ΔΓ_F = Γ_F,delivered − Γ_F,demand when the ideal
        torques change by ΔΓ_I = −W_II⁻¹ W_IF ΔΓ_F (:func:`cosim.state_dynamics.ideal_joint_compensation`). A
        controller with torque sensors on the FMU joints can do that. The stance ankle keeps its demand: it carries
        the foot's ZMP, which the ZMP guard then checks with the torques that act.
        """
        roles = [r for r in range(6) if not (self.knee_held and r == 1)]
        delta = np.zeros(6)
        fmu_roles, ideal = [], []  # ideal: (role, physical joint)
        for j in range(6):
            r = int(self.index[j])
            if r not in roles:
                continue
            if self.is_ideal[j]:
                if r != 0:  # the stance ankle carries the foot's ZMP (cosim.zmp_guard): it keeps its demand
                    ideal.append((r, j))
            else:
                fmu_roles.append(r)
                delta[r] = self.sign[j] * (self.acts[j].torque() - self.torque_ref_phys[j])
        if not fmu_roles or not ideal or not np.any(delta):
            return
        M = self.dynamics.maps(q, dq)[2] @ self._T_inv  # M_θ = K_Γ T⁻¹ (θ = T q_ss)
        pos = {r: i for i, r in enumerate(roles)}
        change = ideal_joint_compensation(
            M[np.ix_(roles, roles)], [pos[r] for r, _ in ideal], [pos[r] for r in fmu_roles], delta[fmu_roles]
        )
        h = self.s.h
        for (_, j), c in zip(ideal, change, strict=True):
            act = self.acts[j]
            act.restore_state()
            pending = (self.torque_ref_phys[j] + self.sign[j] * c, omega_phys[j], angle_phys[j], self.held_codes[j])
            self.pending[j] = pending
            act.set_inputs(*pending)
            act.step(t, h, omega_phys[j] * h)

    def guard_delivered(
        self, t: float, q: np.ndarray, dq: np.ndarray, k: int, omega_phys: list, angle_phys: list
    ) -> float:
        """The ZMP guard on the torques the actuators deliver over the coming step (look-ahead coupling).

        Every FMU has just been stepped over [t, t + h] with its demand. Where the ZMP that the torques they apply over
        the step (``FMUActuator.torque``: the step mean or the end-of-step torque) give leaves the guard's bounds, the
        stance ankle's demand is corrected by what its torque misses over the gain its FMU shows over the step: one
        probe step from the saved state with the change itself, then the step again with the corrected demand (a linear
        drive lands on the bound). Returns the change of the stance ankle's demand (role, N·m). The prediction is that
        of those torques at the step's start state; the walk records the ZMP of the torque held over a step at the state
        the step ends in (Exudyn's end-of-step accelerations; measured to 1e-6 m). After an exchange the state can move
        that ZMP by millimetres per step (chapter-5 gait-2 B2-ankle at 0.9 m/s: 2.5–5 mm towards the toe), which the
        guard's margin takes where it has one (not where the optimum's own ZMP runs along an edge).

        Why: at an exchange every joint's demand jumps, and a drive with a lag delivers only part of the jump
        within the step (the electric drive's 0.5 ms current loop: 86 % over 1 ms), so a ZMP the guard kept
        inside with the demands left the foot with the torques that acted (chapter-5 gait-1 walks: 0.3–120 mm
        past the heel at the first sample after an exchange, 28 of the 123 walks stopped there)."""
        role = np.empty(6)
        role[self.index] = self.sign * np.array([act.torque() for act in self.acts])
        missing = self.guard.limit(q, dq, role, self.knee_held, float(self.controller.zmp_ref[k])).change
        if missing == 0.0:
            return 0.0
        j = self.stance_ankle  # its physical joint (index: physical → role)
        act, sign = self.acts[j], float(self.sign[j])
        delivered = act.torque()
        demand = float(self.torque_ref_phys[j])
        change = sign * missing
        h = self.s.h

        def step_with(torque_ref: float) -> float:
            act.restore_state()
            inputs = (torque_ref, omega_phys[j], angle_phys[j], self.held_codes[j])
            self.pending[j] = inputs
            act.set_inputs(*inputs)
            act.step(t, h, omega_phys[j] * h)
            return act.torque()

        gain = (step_with(demand + change) - delivered) / change
        if gain > 0.0:
            change /= gain
            step_with(demand + change)
        self.torque_ref_phys[j] = demand + change
        return sign * change

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        theta = self.T @ q
        dtheta = self.T @ dq
        theta_phys = np.empty(6)
        theta_phys[:] = self.sign * theta[self.index]
        k = self.controller.index(t - self.t_phase)
        ref = self.controller.torque_ref(k, q, dq)
        if self.knee_held:
            ref[1] = 0.0  # the lock carries the stance knee (model.md §3); its actuator is asked for nothing
        elif self.ref.knee_locked and not self.controller.double:  # the knee still on its way to the latch
            ref[1] += self.controller.ff_knee[k]
        guard_change = 0.0
        if self.guard is not None and not self.controller.double:
            limited = self.guard.limit(q, dq, ref, self.knee_held, float(self.controller.zmp_ref[k]))
            ref, guard_change = limited.torque, limited.change
        if self.t_prev is None:  # the warm-up holds the first demand
            self.torque_ref_phys = self.sign * ref[self.index]
        try:
            self.sync(t, theta_phys, self.sign * dtheta[self.index])
        except ActuatorError as exc:
            raise _AbortError(str(exc)) from None
        self.torque_ref_phys = self.sign * ref[self.index]
        modes, codes = self.modes, self.mode_codes
        unlocking = self.unlock_demand(t)
        if unlocking is not None:  # the locked knee's actuator takes up its next role (CoSimSettings.unlock_lead)
            j, demand = unlocking
            self.torque_ref_phys[j] = demand
            ref[1] = self.sign[j] * demand  # recorded as the stance knee's demand; the lock still carries the knee
            modes = tuple("normal" if i == j else m for i, m in enumerate(modes))
            codes = [self.mode_inputs[i][m] for i, m in enumerate(modes)]
        self.held_modes, self.held_codes = modes, codes
        c_phys = np.zeros(6)
        inertia = None if self.controller.inertia is None else self.controller.inertia[k]
        if self.lookahead:  # step the FMUs over [t, t + h] now; their torque over it acts over the step
            # Python floats for the per-joint FMI calls (one conversion each, not one per call).
            omega = self.fmu_rates(self.sign * dtheta[self.index], k)
            omega_phys = omega.tolist()
            # the interface damper's offset, by role: the rate each FMU was given (predicted at the step-mean joints)
            omega_role = np.empty(6)
            omega_role[self.index] = self.sign * omega
            torque_phys, angle_phys = self.torque_ref_phys.tolist(), theta_phys.tolist()
            h = self.s.h
            # Left explicit where the held coupling is stable (h c / J ≤ MAX_DAMPING_STEP, as the PD).
            c_limit = None if inertia is None else (MAX_DAMPING_STEP * inertia[self.index] / h).tolist()
            try:
                for j, act in enumerate(self.acts):
                    pending = (torque_phys[j], omega_phys[j], angle_phys[j], self.held_codes[j])
                    self.pending[j] = pending
                    act.set_inputs(*pending)
                    act.save_state()
                    if self.damped[j]:
                        c = self.sensitivity(
                            act, t, pending, abs(omega_phys[j] - self.omega_prev[j]), self.step_mean[j]
                        )
                        c_phys[j] = 0.0 if c_limit is not None and c <= c_limit[j] else c
                    act.step(t, h, omega_phys[j] * h)
                if self.mixed and self.s.decouple_ideal_joints and not self.controller.double:
                    self.decouple_ideal(t, q, dq, omega_phys, angle_phys)
                if self.guard is not None and not self.controller.double and self.s.zmp_guard_delivered:
                    guard_change += self.guard_delivered(t, q, dq, k, omega_phys, angle_phys)
                    ref[0] = self.sign[self.stance_ankle] * self.torque_ref_phys[self.stance_ankle]
            except ActuatorError as exc:
                raise _AbortError(str(exc)) from None
            self.h_pending = self.s.h
            self.omega_prev = omega_phys
        else:  # delayed coupling (or all ideal): the ideal joints act at once
            for j, act in enumerate(self.acts):
                if self.is_ideal[j]:
                    act.set_inputs(self.torque_ref_phys[j], 0.0, 0.0, self.mode_codes[j])
        phys = np.array([act.torque() for act in self.acts])
        gamma = np.empty(6)
        gamma[self.index] = self.sign * phys
        # The interface damper of this step, by role (Γ_role = s Γ_phys and ω_role = s ω_phys, so c is the same).
        self.c_role = np.zeros(6)
        self.c_role[self.index] = c_phys
        if self.knee_held:
            self.c_role[1] = 0.0  # the lock carries the stance knee (simulate_walk gives it no damper either)
        self.omega_role = omega_role if self.lookahead else np.array(dtheta, dtype=float)

        self.records.append(
            (
                self.phase,
                self.k,
                t,
                self.stance,
                ref.copy(),
                gamma.copy(),
                codes,
                modes,
                self.c_role.copy(),
                self.omega_role.copy(),
                guard_change,
            )
        )
        self.k += 1
        if self.s.progress is not None and t >= self.next_progress:
            self.s.progress(t, self.steps)
            self.next_progress = t + 0.05
        return gamma


def _classify(status: str, reason: str) -> str:
    """Map simulate_walk's status and reason to :data:`STATUSES`."""
    if status == "ok":
        return "completed"
    if status == "no_event":
        return "fall"
    if status == "solver_failure":
        return "solver_failure"
    for tag, name in (("(4.17)", "lift_off"), ("(4.19)", "slip"), ("(4.18)", "zmp")):
        if tag in reason:
            return name
    if "impact" in reason and any(tag in reason for tag in ("(4.21)", "(4.22)", "(4.23)")):
        return "impact"
    return "fall"


def _theta_general(qg: np.ndarray) -> np.ndarray:
    """Role angles θ1..θ6 (3.28) from general coordinates ``(n, 9)``."""
    qp1, qp2, q1, q2, q3, q4, q5 = (qg[:, i] for i in range(7))
    return np.column_stack([q1 - qp1, q2 - q1, q5 - q2, q3 - q5, q4 - q3, qp2 - q4])


def run_cosim(reference: ReferenceGait, settings: CoSimSettings | None = None) -> CoSimResult:
    """Walk ``settings.n_steps`` steps of ``reference`` in co-simulation (module docstring).

    Returns:
        A :class:`CoSimResult`. ``timeseries`` has one row per Exudyn sample (every step start and
        every touchdown, pre- and post-impact): ``t, phase, step, support, stance_leg, x_origin``, the
        general coordinates and rates (``q_*``, ``dq_*`` as :data:`multibody.GENERAL_COORDINATES`),
        role quantities ``theta_i``, ``Gamma_ref_i`` (controller), ``Gamma_i`` (applied, held from the
        sample on), ``theta_ref_i``, reactions ``R1x, R1y, M1``, ``zmp``, ``knee_lock_torque``, and per
        physical joint ``<joint>.<output>`` for every Real FMU output (cumulative energies at the sample),
        ``<joint>.theta`` (physical angle), ``<joint>.torque_ref``, ``<joint>.mode`` (FMU input) and
        ``<joint>.working_mode``; ``E_robot`` the mechanical energy (kinetic + gravity + springs, J), ``E_springs``
        its springs' part; ``dtheta_i``
        the role rates, and per role the interface damper held from the sample on, ``c_iface_i`` (N·m·s/rad,
        0 where none) and ``omega_iface_i`` (its velocity offset ω_k, rad/s) (module docstring).

    Raises:
        ValueError: bad arguments (a wrong type); everything that happens during the walk is a status.
    """
    if not isinstance(reference, ReferenceGait):
        raise ValueError(f"reference must be a cosim.ReferenceGait, got {type(reference).__name__}")
    settings = CoSimSettings() if settings is None else settings
    if not isinstance(settings, CoSimSettings):
        raise ValueError(f"settings must be a CoSimSettings, got {type(settings).__name__}")
    start = time.perf_counter()
    try:
        actuators, mode_inputs, description = make_actuators(settings.actuator, start_time=-settings.warmup)
    except ActuatorError as exc:
        return _empty_result(reference, settings, "actuator_failure", str(exc))
    law = _Law(reference, settings, actuators, mode_inputs)
    walk_settings = WalkSettings(
        gait="flat" if reference.double is None else "heel_toe",
        n_steps=settings.n_steps,
        max_phase_duration=settings.max_phase_duration,
        knee_lock=reference.knee_locked,
        impact_map="exudyn",
        sampling="step",
        solver=SolverSettings(step=settings.h),
        flat_landing_tolerance=settings.flat_landing_tolerance,
        check_contacts=settings.check_contacts,
        tangential_touchdown=settings.tangential_touchdown if _lands_at_rest(reference) else 0.0,
        impulse_tolerance=settings.impulse_tolerance,
        rear_toe_contact=settings.rear_toe_contact,
        rear_toe_sliding=settings.rear_toe_sliding and settings.rear_toe_contact,
        rear_heel_contact=settings.rear_heel_contact,
        knee_latch=(
            float(reference.theta(np.zeros(1))[0][0, 1])  # β: the stance knee's angle, constant while locked
            if (settings.knee_latch and reference.knee_locked and reference.double is None)
            else None
        ),
    )
    q0, dq0 = reference.initial_state()
    aborted = ""
    try:
        walk = simulate_walk(q0, dq0, law, walk_settings, HYDROID, reference.spring_model())
    except _AbortError as exc:
        walk, aborted = None, str(exc)
    try:
        if walk is None:
            frame = _records_only(law, actuators)
            log = actuator_log(law) if law.snapshots else pd.DataFrame()
            status, reason = "actuator_failure", aborted
            t_status = float(frame["t"].iloc[-1]) if len(frame) else 0.0
            events = pd.DataFrame()
            steps = law.steps
        else:
            frame, log, status, reason, t_status = _assemble(walk, law, actuators, reference, settings)
            events = walk.events
            steps = int(walk.steps)
    finally:
        messages = {a.joint: list(getattr(a, "messages", [])) for a in actuators}
        for a in actuators:
            a.close()
    distance = 0.0
    if len(frame) and "q_x_h" in frame:
        xw = frame["x_origin"] + frame["q_x_h"]
        distance = float(xw.iloc[-1] - xw.iloc[0])
    return CoSimResult(
        status=status,
        reason=reason,
        t_status=t_status,
        steps_completed=steps,
        timeseries=frame,
        actuator_log=log,
        events=events,
        actuator=description,
        output_names=tuple(dict.fromkeys(n for a in actuators for n in a.output_names)),
        reference=reference,
        settings=settings,
        distance_m=distance,
        messages=messages,
        wall_time_s=time.perf_counter() - start,
        start_level_m=float(getattr(walk, "start_level", 0.0)) if walk is not None else 0.0,
        coupling="" if law.ideal else ("lookahead" if law.lookahead else "delayed"),
    )


def _empty_result(reference: ReferenceGait, settings: CoSimSettings, status: str, reason: str) -> CoSimResult:
    empty = pd.DataFrame()
    return CoSimResult(
        status=status,
        reason=reason,
        t_status=0.0,
        steps_completed=0,
        timeseries=empty,
        actuator_log=empty,
        events=empty,
        actuator=settings.actuator.name,
        output_names=(),
        reference=reference,
        settings=settings,
        distance_m=0.0,
        messages={},
        wall_time_s=0.0,
    )


def _records_only(law: _Law, actuators: list) -> pd.DataFrame:
    rows = [{"t": r[2], "phase": r[0], "stance_leg": r[3]} for r in law.records]
    return pd.DataFrame(rows)


def _assemble(
    walk: object, law: _Law, actuators: list, reference: ReferenceGait, settings: CoSimSettings
) -> tuple[pd.DataFrame, pd.DataFrame, str, str, float]:
    """Join the walk's samples with the master's per-step records and the actuators' outputs."""
    samples: pd.DataFrame = walk.samples.copy()  # type: ignore[attr-defined]
    status = _classify(walk.status, walk.reason)  # type: ignore[attr-defined]
    reason, t_status = walk.reason, float(walk.t_status)  # type: ignore[attr-defined]
    if status == "completed" and walk.steps < settings.n_steps:  # type: ignore[attr-defined]
        status = "fall"
    n = len(samples)
    qg = samples[list(GENERAL_COORDINATES)].to_numpy()
    theta = _theta_general(qg)
    # Final sync: advance the actuators to the last sample (the walk makes no call there).
    if n:
        last = samples.iloc[-1]
        phys = law.sign * theta[-1][law.index] if last["phase"] == law.phase else law.theta_phys_prev
        try:
            law.sync(float(last["t"]), phys)
        except ActuatorError as exc:
            status, reason, t_status = "actuator_failure", str(exc), float(last["t"])
    # The per-call records, keyed by (phase, k); the outputs after each sync are stored at the call.
    samples["k"] = samples.groupby("phase").cumcount()
    rec = pd.DataFrame(
        {
            "phase": [r[0] for r in law.records],
            "k": [r[1] for r in law.records],
            "stance_leg_phys": [r[3] for r in law.records],
            **{f"Gamma_ref_{i + 1}": [r[4][i] for r in law.records] for i in range(6)},
            **{f"Gamma_cmd_{i + 1}": [r[5][i] for r in law.records] for i in range(6)},
            **{f"c_iface_{i + 1}": [r[8][i] for r in law.records] for i in range(6)},
            **{f"omega_iface_{i + 1}": [r[9][i] for r in law.records] for i in range(6)},
            "zmp_guard": [r[10] for r in law.records],
        }
    )
    frame = samples.merge(rec, on=["phase", "k"], how="left")
    dtheta = _theta_general(samples[[f"d{c}" for c in GENERAL_COORDINATES]].to_numpy())  # linear in q
    for i in range(6):
        frame[f"theta_{i + 1}"] = theta[:, i]
        frame[f"dtheta_{i + 1}"] = dtheta[:, i]
        frame = frame.rename(columns={f"Gamma{i + 1}": f"Gamma_{i + 1}"})
    # Reference angles at each sample (gait 3: the single-support reference starts at T_ds).
    # Each phase's step timeline starts where the law's start_phase put it (a rear-toe phase keeps its step's).
    tau = frame["t"].to_numpy() - frame["phase"].map(law.phase_starts).to_numpy(dtype=float)
    single = frame["support"].to_numpy() == "single"
    theta_ref = np.empty((len(frame), 6))
    theta_ref[single] = reference.theta(tau[single] + reference.double_time, "single")[0]
    if (~single).any():
        theta_ref[~single] = reference.theta(tau[~single], "double")[0]
    for i in range(6):
        frame[f"theta_ref_{i + 1}"] = theta_ref[:, i]
    # Actuator outputs at every sample: the snapshots taken at each sync, matched by time.
    log = actuator_log(law)
    frame = _attach_outputs(frame, log, law)
    # Mechanical energy of the robot (kinetic + gravity + springs), frame-independent in y.
    dqg = frame[[f"d{c}" for c in GENERAL_COORDINATES]].to_numpy()
    springs = reference.spring_model()
    frame["E_robot"] = Biped().energy(qg, dqg, support="general", springs=springs)
    # The springs' share of it (3.23), by role: it jumps at a leg exchange when the springs differ between the
    # roles (case B1: a spring on the support leg only), see cosim.energy.robot_balance.
    frame["E_springs"] = springs.energy(theta) if springs is not None else 0.0
    rename = {c: f"q_{c}" for c in GENERAL_COORDINATES} | {f"d{c}": f"dq_{c}" for c in GENERAL_COORDINATES}
    frame = frame.rename(columns=rename)
    # A fall without a contact violation: the hip too low.
    low = np.flatnonzero(frame["q_y_h"].to_numpy() < settings.min_hip_height)
    if low.size:
        cut = int(low[0])
        frame = frame.iloc[: cut + 1].reset_index(drop=True)
        status = "fall"
        t_status = float(frame["t"].iloc[-1])
        reason = f"hip below {settings.min_hip_height} m at t = {t_status:.4f} s"
    frame["t_rel"] = tau[: len(frame)]
    if reason.startswith(("swing foot lands at", "gait 3 expects a heel strike")) and len(frame):
        reason += _touchdown_context(reference, float(frame["t_rel"].iloc[-1]))
    elif status in ("lift_off", "slip", "zmp") and len(frame):
        last = frame.iloc[-1]
        reason += _phase_context(reference, str(last["support"]), float(last["t_rel"]), int(walk.steps))  # type: ignore[attr-defined]
    t_last = float(frame["t"].iloc[-1]) if len(frame) else 0.0
    log = log[log["t"] <= t_last + 1e-12].reset_index(drop=True)
    return frame, log, status, reason, t_status


#: The reference's swing foot arrives at rest when its heel and toe move slower than this at the touchdown (m/s).
AT_REST_SPEED = 1e-6


def _lands_at_rest(reference: ReferenceGait) -> bool:
    """Whether the reference's swing foot touches down with its contact point at rest: gait 1's whole foot
    ((4.9)), gait 3's heel (its null heel velocity, model.md §4). Only then is a tangential touchdown
    (CoSimSettings.tangential_touchdown) looked for, so that a foot skimming the ground mid-swing in gait 2 is
    not taken for a landing."""
    q, dq, _ = reference.state(np.array([reference.step_time]))
    biped = Biped()
    speeds = {point: np.abs(biped.jacobian(point, q, "single")[0] @ dq[0]).max() for point in ("heel2", "toe2")}
    if reference.double is not None:  # gait 3 strikes with the heel
        return speeds["heel2"] < AT_REST_SPEED
    return max(speeds.values()) < AT_REST_SPEED


#: A touchdown before this share of the reference's single support is a scuff, not a landing.
SCUFF_FRACTION = 0.9


def _touchdown_context(reference: ReferenceGait, tau: float) -> str:
    """Where in the reference's swing an unexpected touchdown happened, ``tau`` (s) into single support: a scuff
    mid-swing (with the optimum's own clearance at that instant, min(y_heel2, y_toe2) of (4.20)) or a landing
    early or late, so that a reader of the status can tell an untracked swing from an off-flat landing."""
    T_ss = reference.step_time - reference.double_time
    if tau < SCUFF_FRACTION * T_ss:
        q, _, _ = reference.state(np.array([tau + reference.double_time]))
        feet = Biped().positions(q, "single", ("heel2", "toe2"))
        clearance = float(min(feet["heel2"][0, 1], feet["toe2"][0, 1]))
        return (
            f"; mid-swing, {tau:.3f} s into the {T_ss:.3f} s single support ({100 * tau / T_ss:.0f} %), where the "
            f"optimum clears the ground by {1e3 * clearance:.2g} mm (4.20): a scuff"
        )
    return f"; {abs(T_ss - tau) * 1e3:.1f} ms {'before' if tau < T_ss else 'after'} the reference's touchdown"


def _phase_context(reference: ReferenceGait, support: str, tau: float, steps_completed: int) -> str:
    """When in its step a contact condition ((4.17)–(4.19)) broke, ``tau`` (s) into the ``support`` phase of
    step ``steps_completed + 1``: so that a reader of the status can tell a stop at a leg exchange (the first
    milliseconds of single support) from one at the end of a step (a late landing) or mid-step."""
    duration = reference.double_time if support == "double" else reference.step_time - reference.double_time
    share = f" ({100 * tau / duration:.0f} %)" if duration > 0.0 else ""
    return f"; step {steps_completed + 1}, {tau:.3f} s into the {duration:.3f} s {support} support{share}"


def actuator_log(law: _Law) -> pd.DataFrame:
    """The actuators' snapshots as a table: ``t`` and per physical joint the Real outputs (cumulative
    energies at t), ``theta`` (physical angle at t), and ``torque_ref``, ``working_mode`` of the interval
    that *ends* at t (empty on the first row)."""
    snaps = law.snapshots
    cols: dict[str, object] = {"t": np.array([s[0] for s in snaps])}
    for j, joint in enumerate(PHYSICAL_JOINTS):
        outputs = np.array([s[1][j] for s in snaps])  # (m, n_out of this joint)
        for m, name in enumerate(law.acts[j].output_names):
            cols[f"{joint}.{name}"] = outputs[:, m]
        cols[f"{joint}.theta"] = np.array([s[2][j] for s in snaps])
        cols[f"{joint}.torque_ref"] = np.array([s[4][j] for s in snaps])
        cols[f"{joint}.working_mode"] = [s[3][j] for s in snaps]
    return pd.DataFrame(cols)


def _attach_outputs(frame: pd.DataFrame, log: pd.DataFrame, law: _Law) -> pd.DataFrame:
    """Every actuator output at each sample (the last snapshot at or before its time), the physical
    angles, and the working mode and FMU mode input held from the sample on."""
    t_snap = log["t"].to_numpy()
    t = frame["t"].to_numpy()
    idx = np.clip(np.searchsorted(t_snap, t + 1e-12, side="right") - 1, 0, len(log) - 1)
    cols: dict[str, object] = {}
    for j, joint in enumerate(PHYSICAL_JOINTS):
        for name in (*law.acts[j].output_names, "theta"):
            cols[f"{joint}.{name}"] = log[f"{joint}.{name}"].to_numpy()[idx]
    # The record held at each sample: its own call, or at a touchdown row the phase's last call (k − 1).
    row_of = {(r[0], r[1]): i for i, r in enumerate(law.records)}
    rows = np.array(
        [row_of.get((p, k), row_of.get((p, k - 1), -1)) for p, k in zip(frame["phase"], frame["k"], strict=True)],
        dtype=int,
    )
    held = rows >= 0
    at = np.where(held, rows, 0)
    n_rec = len(law.records)
    codes = np.array([r[6] for r in law.records], dtype=int).reshape(n_rec, 6)
    modes = np.array([r[7] for r in law.records], dtype=object).reshape(n_rec, 6)
    role_ref = np.array([r[4] for r in law.records], dtype=float).reshape(n_rec, 6)
    # Γ_phys = s Γ_role[index] with the record's stance leg (actuators.role_maps).
    maps = {leg: role_maps(leg) for leg in ("left", "right")}
    left = np.array([r[3] == "left" for r in law.records], dtype=bool)
    index = np.where(left[:, None], maps["left"][0], maps["right"][0])
    sign = np.where(left[:, None], maps["left"][1], maps["right"][1])
    phys_ref = sign * np.take_along_axis(role_ref, index, axis=1) if n_rec else np.zeros((0, 6))
    for j, joint in enumerate(PHYSICAL_JOINTS):
        if n_rec:
            cols[f"{joint}.torque_ref"] = np.where(held, phys_ref[at, j], np.nan)
            cols[f"{joint}.mode"] = np.where(held, codes[at, j], -1)
            cols[f"{joint}.working_mode"] = np.where(held, modes[at, j], "").tolist()
        else:
            cols[f"{joint}.torque_ref"] = np.full(len(frame), np.nan)
            cols[f"{joint}.mode"] = np.full(len(frame), -1)
            cols[f"{joint}.working_mode"] = [""] * len(frame)
    return pd.concat([frame, pd.DataFrame(cols, index=frame.index)], axis=1)
