"""The walk's steps and phases as the torque law sees them: which leg is the stance leg, which role each physical
joint plays (:mod:`cosim.actuators`), whether the stance knee is locked, each joint's working mode, and where the
current phase sits on its step's timeline."""

from __future__ import annotations

import numpy as np

from .actuators import PHYSICAL_JOINTS, role_maps, working_modes
from .reference import ReferenceGait


class StepRoles:
    """The stance leg, the joints' roles and working modes, and the phase's timeline, updated by the walk's calls.

    Flat-foot gaits exchange the legs at every touchdown (3.47); gait 3 at every heel strike (4.12), so at every
    double-support phase but the first, and keeps them through the toe impact. A rear-toe or rear-heel contact
    continues its step: same legs and timeline (:meth:`continue_phase`).

    Attributes:
        index, sign: physical joint j has role ``index[j]`` and ``θ_phys = sign[j] θ_role`` (``role_maps``).
        stance_ankle: the physical joint that is the stance ankle now.
        modes, mode_codes: each physical joint's working mode and the FMU ``mode`` input for it.
        phase, t_phase, k: the current phase, the start of its step's timeline (s), its call count.
        phase_starts: the start of each phase's step timeline.
        steps: leg exchanges so far.
    """

    def __init__(self, reference: ReferenceGait, mode_inputs: list[dict[str, int]]) -> None:
        self.ref, self.mode_inputs = reference, mode_inputs
        self.phase = -1
        self.t_phase = 0.0
        self.phase_starts: dict[int, float] = {}
        self.stance = "left"
        self.lock_engaged = True
        self.support = ""
        self.k = 0
        self.steps = 0
        self.set_roles()

    @property
    def knee_held(self) -> bool:
        """The stance knee is locked now: in every phase of a knee-locked flat-foot gait, in single support only
        for gait 3 (locked from the toe impact (3.46) to the heel strike)."""
        support = self.support or ("double" if self.ref.double is not None else "single")
        return self.ref.knee_locked and support == "single" and self.lock_engaged

    def set_roles(self) -> None:
        self.index, self.sign = role_maps(self.stance)
        self.stance_ankle = int(np.flatnonzero(self.index == 0)[0])
        self.modes = working_modes(self.stance, self.knee_held, self.ref.storage)
        self.mode_codes = [self.mode_inputs[j][m] for j, m in enumerate(self.modes)]

    def set_knee_lock(self, engaged: bool) -> None:
        """Whether the stance knee's lock is engaged in the coming phase (False while a landing knee is on its way to
        its latch, :attr:`cosim.settings.CoSimSettings.knee_latch`)."""
        if engaged != self.lock_engaged:
            self.lock_engaged = engaged
            self.set_roles()

    def start_phase(self, phase: int, support: str, t: float) -> None:
        """A phase that starts a step (or gait 3's single support after the toe impact)."""
        if self.phase >= 0 and (self.ref.double is None or support == "double"):
            self.stance = "right" if self.stance == "left" else "left"
            self.steps += 1
        self.support = support
        self.set_roles()  # the legs, and for gait 3 the knee lock, change with the phase
        self.phase, self.t_phase, self.support, self.k = phase, t, support, 0
        self.phase_starts[phase] = t

    def continue_phase(self, phase: int, t: float) -> None:
        """A phase that goes on with the current step (a rear-toe contact taken up or let go): same legs and
        timeline; only the per-phase call count restarts."""
        self.phase, self.k = phase, 0
        self.phase_starts[phase] = self.t_phase

    def unlock_demand(
        self, t: float, lead: float, is_ideal: list[bool], next_feed_forward: np.ndarray
    ) -> tuple[int, float] | None:
        """The locked stance knee's actuator over the last ``lead`` seconds before the reference releases the knee:
        ``(physical joint, demand)``, else None (:attr:`cosim.settings.CoSimSettings.unlock_lead`).

        The reference releases the knee at its touchdown (flat-foot gaits, (3.43)–(3.45)) or at its heel strike
        (gait 3, (3.46)), and the knee then becomes the swing knee (role 5). Over the lead its actuator leaves its
        held or storage mode for the normal one and is asked for the feed-forward of that next role at its first
        sample (``next_feed_forward``, the first row of the controller that starts the step), while the lock still
        carries the knee (it does not move, so the actuator does no work on it). Why: the release gives the knee its
        post-impact rate at once, and an IEHA whose distributor is still centred meets it with its chambers shut and
        brakes the swing; with the lead its distributor has opened to the side of the coming torque. An ideal
        actuator acts at once and is not armed.
        """
        if lead <= 0.0 or not self.knee_held:
            return None
        release = self.ref.step_time - self.ref.double_time  # from the start of the locked phase
        if t - self.t_phase < release - lead - 1e-12:
            return None
        j = int(np.flatnonzero(self.index == 1)[0])
        if is_ideal[j]:
            return None
        index, sign = role_maps("right" if self.stance == "left" else "left")
        next_role = 4
        if index[j] != next_role:  # pragma: no cover - the leg exchange (3.47) maps the stance knee to θ5
            raise RuntimeError(f"unlock_lead: the released knee {PHYSICAL_JOINTS[j]} would take role {index[j] + 1}")
        return j, float(sign[j] * next_feed_forward[next_role])


__all__ = ["StepRoles"]
