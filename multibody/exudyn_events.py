"""What ends a contact phase of the Exudyn model, and where inside a step.

After every sample of a phase (:class:`multibody.exudyn_phase._PhaseRun`), :class:`PhaseEnds` decides whether the
phase ends there and why (a :class:`Stop`), from its :class:`~multibody.exudyn_phase.PhaseOptions`:

* ``"event"``: a point of ``events`` that had left the ground (risen above :data:`EVENT_ARM_HEIGHT`) reached it;
* ``"tangential"`` (``tangential_touchdown`` = h): such a point came down to within h of the ground and turned up
  again (a zero-velocity landing): the phase ends at the sample before, its lowest, not refined; the caller puts
  the point on the ground;
* ``"contact"``: a point of ``contacts`` went below the ground before it had left it (a rear-toe or rear-heel
  contact): it starts where the point reached the ground, or at the last sample but one if that one is already
  within :data:`CONTACT_TOLERANCE` below it; ``"violation"``: any other point of ``events`` did so (with
  ``ground_check``), or a ``watch`` point reached the ground;
* ``"release"``, ``"slide"``: the held rear point's normal reaction let go (R2y ≤ 0), or its reaction left the
  friction cone (``toe_cone``), both taken at the sample; ``"stick"``: the sliding point stopped, c·ẋ ≥ 0
  (``toe_friction``);
* ``"latch"``: the free stance knee reached its latch angle (``latch``); ``"latch_late"``: it was there at the
  phase start, or the latch's deadline came, taken at the sample. The caller then engages the knee lock with its
  impact.

The run locates a crossing between the last two samples with :func:`locate_zero`, a regula falsi on the length τ
of one restarted step: ``"event"`` and ``"contact"`` on the point's height (to :data:`EVENT_HEIGHT_TOLERANCE`),
``"stick"`` on the slip (to :data:`STICK_VELOCITY_TOLERANCE`, unless the point did not slide at the sample before),
``"latch"`` on the knee angle (to :data:`LATCH_LOCATION_TOLERANCE`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

if TYPE_CHECKING:
    from .exudyn_model import ExudynBiped
    from .exudyn_phase import PhaseOptions, Sample

#: Event refinement: stop when the event point is this close to the ground (m).
EVENT_HEIGHT_TOLERANCE = 1e-12
#: A point of ``events`` counts as having left the ground once this high (m), or once higher than the tangential
#: touchdown's height where that is larger (:attr:`PhaseEnds.arm_height`); before that it may not go down. 0.1 mm, a
#: fifth of the optimiser's clearance margin: a leaving foot that rises less and comes back is a contact of that foot,
#: not a landing (gait 1 and the knee-locked gait-2 optima leave the ground at 0 m/s and rise µm in the first ms).
EVENT_ARM_HEIGHT = 1e-4
#: Largest tangential-touchdown height (m, exclusive): beyond a centimetre a "touchdown" is no contact.
MAX_TANGENTIAL_TOUCHDOWN = 0.01
#: The sliding toe's stop (``contact_event="stick"``): located inside the step to this slip speed (m/s).
STICK_VELOCITY_TOLERANCE = 1e-9
#: A contact that a phase starts from must hold to this (m, m/s, rad/s), and no point may sink deeper (m).
CONTACT_TOLERANCE = 1e-8
#: The knee latch engages once the stance knee is within this of its latch angle β (rad): an assumption, a tenth of a
#: milliradian, 1/20 of the flat-landing tolerance on the swing foot's angle (cosim.CoSimSettings.knee_latch).
LATCH_TOLERANCE = 1e-4
#: The latch instant is located to this (rad) on the knee angle.
LATCH_LOCATION_TOLERANCE = 1e-9
#: At most this many secant iterations to locate an event inside a step.
EVENT_MAX_ITERATIONS = 60
#: A located event's restarted step shorter than this share of the step h, which the solver cannot take (it fails on
#: steps of order 1e-15 s, the regula falsi's step when the value at the last sample is already about 0), is replaced
#: by the bracket's converged end (:func:`locate_zero`).
EVENT_MIN_STEP = 1e-6


class Stop(NamedTuple):
    """Why a phase ends at its last sample: the kind of end (module docstring) and the point it concerns
    (``"knee"`` for the latch), or for ``"violation"`` the reason."""

    kind: str
    name: str


class EventLocationError(Exception):
    """The solver failed while an event was being located."""


class PhaseEnds:
    """The end conditions of one phase (:class:`~multibody.exudyn_phase.PhaseOptions`), checked after each sample.

    Besides the options it keeps what the checks carry from one sample to the next: which event points have left
    the ground (:attr:`armed`), the knee's distance from its latch (:attr:`latch_prev`) and the sliding toe's slip
    (:attr:`slip_prev`) at the last sample checked; the latter two start the regula falsi of a located end.

    Args:
        model: the phase's model: which point of foot 2 it holds and whether it slides.
        options: the phase's options (normalised by :func:`multibody.exudyn_phase.check_phase`).
        knee_row: the stance knee angle θ2 as a row on the integrated system's coordinates x (θ2 = w·x).
    """

    def __init__(self, model: ExudynBiped, options: PhaseOptions, knee_row: np.ndarray) -> None:
        self.events, self.contacts = options.events, options.contacts
        self.watch = options.watch if options.ground_check else ()
        self.ground_check, self.tangential = options.ground_check, options.tangential_touchdown
        #: a point of ``events`` has left the ground once this high: EVENT_ARM_HEIGHT, or the tangential touchdown's
        #: height where that is larger (a foot that has not risen above the height within which a touchdown is taken
        #: as tangential has not left it)
        self.arm_height = max(EVENT_ARM_HEIGHT, options.tangential_touchdown)
        self.armed = {name: name in options.armed for name in options.events}
        self.toe_cone, self.latch, self.knee_row = options.toe_cone, options.latch, knee_row
        self.rear_contact, self.toe_slide, self.held_point = model.rear_contact, model.toe_slide, str(model.held_point)
        layout = model.multiplier_layout()
        key = "rear_heel" if model.rear_heel else "toe"
        #: the held point's reaction rows (x, y) in Exudyn's multipliers; −1 without a held rear point
        self.toe_x = int(layout[key][0]) if model.rear_contact else -1
        self.toe_y = int(layout[key][1]) if model.rear_contact else -1
        #: the latch gap at the last sample checked (> 0: the knee not yet at its latch)
        self.latch_prev = 0.0
        #: the sliding toe's slip −c·ẋ_toe at the last sample checked (> 0 while it slides against the friction)
        self.slip_prev = 0.0

    # ----------------------------------------------------------- held rear point
    def tangential_reaction(self, lam: np.ndarray) -> float:
        """R2x (N) of the held rear point from Exudyn's multipliers (see :meth:`normal_reaction`)."""
        return -float(lam[self.toe_x])

    def normal_reaction(self, lam: np.ndarray) -> float:
        """R2y (N) of the held rear point from Exudyn's multipliers (M z̈ = f − C_zᵀ λ: the reaction is −λ)."""
        return -float(lam[self.toe_y])

    def latch_gap(self, x: np.ndarray) -> float:
        """How far the stance knee still is from engaging its latch: side (β − θ2) − LATCH_TOLERANCE, > 0 before."""
        assert self.latch is not None  # asked only while a latch is armed
        beta, side, _ = self.latch
        return side * (beta - float(self.knee_row @ x)) - LATCH_TOLERANCE

    # ----------------------------------------------------------- the checks
    def after_sample(self, samples: Sequence[Sample], slip: Callable[[], float]) -> Stop | None:
        """Whether the phase ends at its last sample k, and why; None: it goes on.

        ``slip``: the sliding toe's slip now (the solver holds sample k's state). The order matters: a latch reached
        inside the step ends the phase before a release, slide or stop of a held point noticed at the sample (those
        are taken at the sample, and the latch's impulse changes them).
        """
        k = len(samples) - 1
        last = samples[k]
        gap = None if self.latch is None else self.latch_gap(last.x)
        return (
            self._latch_crossed(k, gap)
            or self._rear_point_end(k, last.lam, slip)
            or self._event_point_end(samples, k)
            or self._watched_point_down(last.heights)
            or self._latch_due(last.t, gap)
        )

    def _latch_crossed(self, k: int, gap: float | None) -> Stop | None:
        """The knee reached its latch inside the step that ends at sample k."""
        if gap is not None and gap <= 0.0 and k > 0 and self.latch_prev > 0.0:
            return Stop("latch", "knee")
        return None

    def _rear_point_end(self, k: int, lam: np.ndarray, slip: Callable[[], float]) -> Stop | None:
        """The held rear point lets go (R2y ≤ 0), leaves the friction cone (``toe_cone``) or stops sliding."""
        if not self.rear_contact:
            return None
        normal = self.normal_reaction(lam)
        if normal <= 0.0:
            return Stop("release", self.held_point)
        if self.toe_cone is not None and abs(self.tangential_reaction(lam)) > self.toe_cone * normal:
            return Stop("slide", self.held_point)
        if self.toe_slide:
            now = slip()
            if k > 0 and now <= 0.0:
                return Stop("stick", self.held_point)
            self.slip_prev = now
        return None

    def _event_point_end(self, samples: Sequence[Sample], k: int) -> Stop | None:
        """A point of ``events`` lands (crossing or tangential), or sinks without having left the ground."""
        now = samples[k].heights
        for i, name in enumerate(self.events):
            if self._lowest_before(samples, k, i, name):
                return Stop("tangential", name)
            if now[i] > self.arm_height:
                self.armed[name] = True
            elif self.armed[name] and now[i] <= 0.0:
                return Stop("event", name)
            elif self.ground_check and not self.armed[name] and now[i] < -CONTACT_TOLERANCE:
                return self._sunk(name, now[i])
        return None

    def _lowest_before(self, samples: Sequence[Sample], k: int, i: int, name: str) -> bool:
        """Sample k − 1 was the lowest point of a descent of event point i that ends within the tangential height."""
        if not (self.tangential > 0.0 and self.armed[name] and k >= 2):
            return False
        low = samples[k - 1].heights[i]
        return bool(low <= self.tangential and low < samples[k].heights[i] and low <= samples[k - 2].heights[i])

    def _sunk(self, name: str, y: float) -> Stop:
        """A point of ``events`` below the ground without having left it: a rear contact, or a violation."""
        if name in self.contacts:
            return Stop("contact", name)
        return Stop(
            "violation",
            f"{name} went below the ground (y = {y:.3e} m) without having left it (risen above "
            f"{self.arm_height:.2g} m)",
        )

    def _watched_point_down(self, now: np.ndarray) -> Stop | None:
        """A ``watch`` point reached the ground (4.20)."""
        for j, name in enumerate(self.watch):
            y = now[len(self.events) + j]
            if y < -CONTACT_TOLERANCE:
                return Stop("violation", f"{name} reached the ground (y = {y:.3e} m)")
        return None

    def _latch_due(self, t: float, gap: float | None) -> Stop | None:
        """The knee is at its latch at the phase's first sample (a crossing inside a step is found first), or the
        latch's deadline has come; else remember the gap for the next sample."""
        if gap is None:
            return None
        assert self.latch is not None  # a gap exists only while a latch is armed
        if gap <= 0.0 or t >= self.latch[2] - 1e-12:
            return Stop("latch_late", "knee")
        self.latch_prev = gap
        return None


def locate_zero(value_after: Callable[[float], float], g_a: float, h: float, tolerance: float) -> float:
    """The step length τ in (0, h] after which ``value_after(τ)`` reaches 0, to |value| ≤ ``tolerance``.

    ``value_after(τ)`` restarts the solver from the sample before the crossing, takes one step of length τ and reads
    the value there (> 0 before the crossing: ``g_a`` at τ = 0; ≤ 0 at τ = h for the continued step). Regula falsi,
    Illinois variant (the stale end's value halved), at most :data:`EVENT_MAX_ITERATIONS` iterations. On return the
    solver holds the state after the returned τ. Raises :class:`EventLocationError` where the solver fails, except
    for a step shorter than :data:`EVENT_MIN_STEP` · h, for which the bracket's converged end is taken instead.
    """
    lo, g_lo, hi = 0.0, g_a, h
    g_hi = value_after(hi)
    side = 0
    tau, g = hi, g_hi
    for _ in range(EVENT_MAX_ITERATIONS):
        # g_hi > 0: the restarted step (its initial accelerations recomputed) does not reach the crossing the
        # continued one did; the end of the step is then taken, as without the refinement
        if abs(g) <= tolerance or hi - lo < 1e-15 or g_hi > 0.0:
            break
        tau = hi - g_hi * (hi - lo) / (g_hi - g_lo)
        try:
            g = value_after(tau)  # the system now holds the state at t_a + tau
        except EventLocationError:
            if tau >= EVENT_MIN_STEP * h:
                raise
            # A crossing within EVENT_MIN_STEP·h of the sample before (its value there already about 0): the solver
            # does not take a step that short, so the bracket's converged end is taken instead.
            tau = hi
            value_after(hi)
            break
        if g > 0.0:  # Illinois variant of regula falsi: halve the stale end's value
            lo, g_lo = tau, g
            if side == -1:
                g_hi *= 0.5
            side = -1
        else:
            hi, g_hi = tau, g
            if side == 1:
                g_lo *= 0.5
            side = 1
    return tau
