"""The HYDROID parameter set: the one source of truth for the biped's numbers.

Every value carries its unit and its source. Symbols follow ``model.md`` §2
(Table 3.1 and Table 3.2 of the thesis). Where the thesis is illegible the
value is an **assumption**, named as such and documented where it is defined.

Other robots are built with :func:`dataclasses.replace`::

    heavier = dataclasses.replace(HYDROID, m5=35.0)

The legs are identical: thigh 2 has the thigh's parameters (l3 = l2) and
shin 2 the shin's (l4 = l1).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

#: Number of actuated joints (model.md §1, order of θ_i in (3.28)).
N_JOINTS = 6

#: Joint names in the order of Γ_1..Γ_6 and θ_1..θ_6 (model.md §1).
JOINT_NAMES: tuple[str, ...] = (
    "stance_ankle",
    "stance_knee",
    "stance_hip",
    "swing_hip",
    "swing_knee",
    "swing_ankle",
)


def _deg(values: tuple[float, ...]) -> tuple[float, ...]:
    return tuple(math.radians(v) for v in values)


@dataclass(frozen=True)
class JointLimits:
    """Joint position, velocity and torque limits of Table 3.2, per joint i = 1..6.

    Angles in rad, velocities in rad/s, torques in N·m; joint order of (3.28).
    The limits are symmetric in the thesis (min = −max) but are stored both ways.
    """

    theta_min: tuple[float, ...] = _deg((-30, -90, -90, -90, -90, -30))  # rad, Table 3.2
    theta_max: tuple[float, ...] = _deg((30, 90, 90, 90, 90, 30))  # rad, Table 3.2
    dtheta_max: tuple[float, ...] = _deg((245, 401, 155, 155, 401, 245))  # rad/s, Table 3.2
    torque_max: tuple[float, ...] = (157.0, 108.0, 150.0, 150.0, 108.0, 157.0)  # N·m, Table 3.2

    def __post_init__(self) -> None:
        for name in ("theta_min", "theta_max", "dtheta_max", "torque_max"):
            values = getattr(self, name)
            if len(values) != N_JOINTS:
                raise ValueError(f"JointLimits.{name}: expected {N_JOINTS} values, got {len(values)}")
            if not all(math.isfinite(v) for v in values):
                raise ValueError(f"JointLimits.{name}: values must be finite, got {values}")
        for name in ("dtheta_max", "torque_max"):
            if any(v <= 0 for v in getattr(self, name)):
                raise ValueError(f"JointLimits.{name}: values must be positive, got {getattr(self, name)}")
        for i, (lo, hi) in enumerate(zip(self.theta_min, self.theta_max, strict=True)):
            if lo >= hi:
                raise ValueError(
                    f"JointLimits.theta_min[{i}] = {lo} must be below theta_max[{i}] = {hi} (joint {JOINT_NAMES[i]})"
                )

    def as_arrays(self) -> dict[str, np.ndarray]:
        """The limits as ``(6,)`` float arrays keyed by field name."""
        return {f.name: np.asarray(getattr(self, f.name), dtype=float) for f in dataclasses.fields(self)}


@dataclass(frozen=True)
class BipedParameters:
    """Geometric and inertial parameters of the 7-link planar biped (Table 3.1).

    Lengths in m, masses in kg, inertias in kg·m² about the link's centre of
    mass and the z axis, g in m/s². Leg 2 mirrors leg 1 (l3 = l2, l4 = l1).
    """

    # Foot (Table 3.1, link 0).
    m_p: float = 0.678  # kg, foot mass, Table 3.1
    L_p: float = 0.207  # m, foot length heel to toe, Table 3.1
    h_p: float = 0.06425  # m, ankle height above the sole, Table 3.1
    S_px: float = 0.01350  # m, foot CoM ahead of the ankle, Table 3.1
    S_py: float = 0.03213  # m, foot CoM below the ankle, Table 3.1 (≈ h_p / 2)
    I_p: float = 0.00175  # kg·m², foot inertia about its CoM, Table 3.1
    #: m, heel behind the ankle. **Assumption** (model.md §2): illegible in
    #: Table 3.1; the foot is a block with its CoM at mid-length, so
    #: l_p = L_p / 2 − S_px = 0.0900 m and the toe is L_p − l_p = 0.1170 m ahead.
    l_p: float = 0.207 / 2 - 0.01350

    # Shin (Table 3.1, link 1): q1 (stance) and q4 (swing).
    m1: float = 2.188  # kg, Table 3.1
    l1: float = 0.392  # m, knee to ankle, Table 3.1
    s1: float = 0.16856  # m, CoM below the knee, Table 3.1 / (E.1)
    I1: float = 0.02765  # kg·m², Table 3.1

    # Thigh (Table 3.1, link 2): q2 (stance) and q3 (swing).
    m2: float = 5.025  # kg, Table 3.1
    l2: float = 0.392  # m, hip to knee, Table 3.1
    s2: float = 0.16856  # m, CoM below the hip, Table 3.1 / (E.1)
    I2: float = 0.06645  # kg·m², Table 3.1

    # Torso with the arms merged (Table 3.1, link 3): q5.
    m5: float = 29.27  # kg, Table 3.1
    l5: float = 0.5428  # m, torso length, Table 3.1 (not used by the dynamics)
    s5: float = 0.192065  # m, CoM above the hip, Table 3.1 / (E.1)
    I5: float = 0.81496  # kg·m², Table 3.1

    g: float = 9.81  # m/s², model.md §2
    #: Ground friction coefficient. **Assumption** (model.md §2): the limit
    #: drawn in the thesis' friction plots.
    mu: float = 0.9

    limits: JointLimits = field(default_factory=JointLimits)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            if f.name == "limits":
                continue
            value = getattr(self, f.name)
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
                raise ValueError(f"BipedParameters.{f.name} must be a finite number, got {value!r}")
            if value <= 0:
                raise ValueError(f"BipedParameters.{f.name} must be positive, got {value!r}")
        if self.l_p >= self.L_p:
            raise ValueError(f"BipedParameters.l_p = {self.l_p} must be shorter than the foot length L_p = {self.L_p}")
        if self.s1 > self.l1:
            raise ValueError(f"BipedParameters.s1 = {self.s1} must lie on the shin (≤ l1 = {self.l1})")
        if self.s2 > self.l2:
            raise ValueError(f"BipedParameters.s2 = {self.s2} must lie on the thigh (≤ l2 = {self.l2})")
        if not isinstance(self.limits, JointLimits):
            raise ValueError(f"BipedParameters.limits must be a JointLimits, got {type(self.limits).__name__}")

    # Leg symmetry (model.md §1).
    @property
    def l3(self) -> float:
        """Thigh 2 length (= l2)."""
        return self.l2

    @property
    def l4(self) -> float:
        """Shin 2 length (= l1)."""
        return self.l1

    @property
    def toe_length(self) -> float:
        """Toe ahead of the ankle, L_p − l_p (m)."""
        return self.L_p - self.l_p

    @property
    def total_mass(self) -> float:
        """2 (m_p + m1 + m2) + m5 (kg); 45.052 kg for HYDROID (model.md §2)."""
        return 2.0 * (self.m_p + self.m1 + self.m2) + self.m5

    @property
    def weight(self) -> float:
        """Total weight (N)."""
        return self.total_mass * self.g


#: The HYDROID biped of the thesis (Tables 3.1 and 3.2, model.md §2).
HYDROID = BipedParameters()
