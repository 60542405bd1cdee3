"""The thesis' study cases as optimiser options (model.md §8, thesis-studies.txt).

| case | meaning |
|---|---|
| A  | basic robot |
| B1 | a spring on one joint of the stance leg only (ankle, knee or hip) |
| B2 | identical springs on a joint pair (both ankles, both knees or both hips) |
| C1 | stance knee locked through single support, lock angle β optimised |
| C2 | stance knee locked, β fixed (the thesis: the mean β of C1) |
| D  | knee locked (β optimised unless given) plus identical hip springs |
| B3 | gait 3 only: hip springs, activation mode 4 (§5.5) |

Gait 3 (§5.5): a spring case engages its springs by activation ``mode`` (1–6, see
:data:`studies.gait.double_support_gait.SPRING_MODES`); by default B1 = mode 6, B2 = mode 3, B3 = mode 4
as in the thesis; B3's joint defaults to the hip. Gaits 1/2 take no mode and no B3.

A spring's stiffness K is optimised within ``[0, k_max]`` unless ``stiffness`` is given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

CASES: tuple[str, ...] = ("A", "B1", "B2", "B3", "C1", "C2", "D")
MODES: tuple[int, ...] = (1, 2, 3, 4, 5, 6)
JOINTS: tuple[str, ...] = ("ankle", "knee", "hip")
#: Default upper bound of an optimised spring stiffness (N·m/rad). Assumption: about 4× the
#: stiffness that holds the heaviest joint torque of Table 3.2 (157 N·m) over 0.5 rad.
DEFAULT_K_MAX = 1200.0
#: Bounds of an optimised knee lock angle β (rad): a straight to a strongly bent knee (about 69°), inside Table 3.2's
#: ±90° knee range.
KNEE_ANGLE_BOUNDS = (0.0, 1.2)


@dataclass(frozen=True)
class CaseOptions:
    """What distinguishes one case from another.

    Attributes:
        case: one of :data:`CASES`.
        joint: the spring joint for B1/B2 (D always uses the hips).
        stiffness: fixed K (N·m/rad), or None to optimise it in ``[0, k_max]``.
        k_max: upper bound of an optimised K.
        knee_angle: fixed lock angle β (rad) for C2 (optional for D), None to optimise it.
        mode: gait 3's spring activation mode 1..6 (§5.5), None for the case's thesis default.
    """

    case: str = "A"
    joint: str | None = None
    stiffness: float | None = None
    k_max: float = DEFAULT_K_MAX
    knee_angle: float | None = None
    mode: int | None = None

    def __post_init__(self) -> None:
        if self.case not in CASES:
            raise ValueError(f"case must be one of {', '.join(CASES)}; got {self.case!r}")
        self._check_spring()
        self._check_stiffness()
        self._check_knee()

    def _check_spring(self) -> None:
        """The spring's joint and gait-3 mode fit the case (B3's joint defaults to the hip)."""
        if self.case == "B3":
            if self.joint is None:
                object.__setattr__(self, "joint", "hip")
            elif self.joint not in JOINTS:
                raise ValueError(f"case B3 needs joint = 'ankle', 'knee' or 'hip'; got {self.joint!r}")
        if self.mode is not None:
            if self.case not in ("B1", "B2", "B3"):
                raise ValueError(f"case {self.case} has no gait-3 spring; a mode does not apply")
            if isinstance(self.mode, bool) or self.mode not in MODES:
                raise ValueError(f"mode must be one of 1..6 (§5.5), got {self.mode!r}")
        if self.case in ("B1", "B2", "B3"):
            if self.joint not in JOINTS:
                raise ValueError(f"case {self.case} needs joint = 'ankle', 'knee' or 'hip'; got {self.joint!r}")
        elif self.case == "D":
            if self.joint not in (None, "hip"):
                raise ValueError(f"case D uses hip springs; joint {self.joint!r} does not apply")
        elif self.joint is not None:
            raise ValueError(f"case {self.case} has no spring; joint {self.joint!r} does not apply")

    def _check_stiffness(self) -> None:
        """A fixed K only with a spring, finite, ≥ 0 and within a positive k_max."""
        if self.stiffness is not None:
            if not self.has_springs:
                raise ValueError(f"case {self.case} has no spring; a stiffness does not apply")
            if not math.isfinite(self.stiffness) or self.stiffness < 0:
                raise ValueError(f"stiffness must be a finite value ≥ 0, got {self.stiffness}")
        if not (math.isfinite(self.k_max) and self.k_max > 0):
            raise ValueError(f"k_max must be positive, got {self.k_max}")
        if self.stiffness is not None and self.stiffness > self.k_max:
            raise ValueError(f"stiffness {self.stiffness} exceeds k_max {self.k_max}: the bounds contradict")

    def _check_knee(self) -> None:
        """A fixed β only where the knee locks (and C2 needs one), in [0, π/2)."""
        if self.case == "C2" and self.knee_angle is None:
            raise ValueError("case C2 needs a fixed knee lock angle (knee_angle, e.g. the mean β of C1)")
        if self.knee_angle is not None:
            if not self.knee_locked:
                raise ValueError(f"case {self.case} does not lock the knee; a knee angle does not apply")
            if not (0.0 <= self.knee_angle < math.pi / 2):
                raise ValueError(f"knee_angle must lie in [0, π/2) rad (a forward-bent knee), got {self.knee_angle}")

    @property
    def knee_locked(self) -> bool:
        return self.case in ("C1", "C2", "D")

    @property
    def has_springs(self) -> bool:
        return self.case in ("B1", "B2", "B3", "D")

    @property
    def spring_joint(self) -> str | None:
        return "hip" if self.case == "D" else self.joint

    @property
    def spring_legs(self) -> str:
        """``"stance"`` (B1) or ``"both"`` (B2, D), as :meth:`multibody.Springs.on` takes it."""
        return "stance" if self.case == "B1" else "both"

    @property
    def optimise_stiffness(self) -> bool:
        return self.has_springs and self.stiffness is None

    @property
    def optimise_knee_angle(self) -> bool:
        return self.knee_locked and self.knee_angle is None
