"""Torsional springs in parallel to the joint actuators, (3.21)–(3.24).

A spring on joint j stores U_j = ½ K_j (θ_j − θ_0j)² (3.23). Its torque on
the model is Γ_s = ∂U/∂q = B K (θ − θ_0) (3.22), (3.24), so an actuator in
parallel provides only Γ = Γ_joint + K (θ − θ_0): the part of the joint torque
the spring does not. Offsets θ_0 are 0 in all the thesis' studies.

Joints are in the order of (3.28): stance ankle, stance knee, stance hip,
swing hip, swing knee, swing ankle (roles, relabelled at every step).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .parameters import JOINT_NAMES, N_JOINTS

_JOINT_PAIRS = {"ankle": (0, 5), "knee": (1, 4), "hip": (2, 3)}


def _six(name: str, values: object) -> tuple[float, ...]:
    arr = np.asarray(values, dtype=float).reshape(-1)
    if arr.shape != (N_JOINTS,):
        raise ValueError(f"Springs.{name}: expected {N_JOINTS} values (one per joint), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"Springs.{name}: values must be finite, got {arr.tolist()}")
    return tuple(float(v) for v in arr)


@dataclass(frozen=True)
class Springs:
    """Per-joint parallel springs.

    Attributes:
        stiffness: K_j (N·m/rad) for the six joints, ≥ 0 (0 = no spring).
        offset: θ_0j (rad), the spring's rest angle.
    """

    stiffness: tuple[float, ...] = field(default=(0.0,) * N_JOINTS)
    offset: tuple[float, ...] = field(default=(0.0,) * N_JOINTS)

    def __post_init__(self) -> None:
        k = _six("stiffness", self.stiffness)
        if any(v < 0 for v in k):
            raise ValueError(f"Springs.stiffness must be ≥ 0, got {k}")
        object.__setattr__(self, "stiffness", k)
        object.__setattr__(self, "offset", _six("offset", self.offset))

    @classmethod
    def on(cls, joint: str, stiffness: float, legs: str = "stance", offset: float = 0.0) -> Springs:
        """Springs of the thesis' cases: one joint type on the stance leg (B1) or on both legs (B2).

        Args:
            joint: ``"ankle"``, ``"knee"`` or ``"hip"``.
            stiffness: K (N·m/rad), ≥ 0.
            legs: ``"stance"`` (support-leg joint only), ``"swing"`` or ``"both"`` (identical pair).
            offset: θ_0 (rad).
        """
        if joint not in _JOINT_PAIRS:
            raise ValueError(f"joint must be 'ankle', 'knee' or 'hip', got {joint!r}")
        stance, swing = _JOINT_PAIRS[joint]
        chosen = {"stance": (stance,), "swing": (swing,), "both": (stance, swing)}.get(legs)
        if chosen is None:
            raise ValueError(f"legs must be 'stance', 'swing' or 'both', got {legs!r}")
        k = np.zeros(N_JOINTS)
        k[list(chosen)] = stiffness
        theta0 = np.zeros(N_JOINTS)
        theta0[list(chosen)] = offset
        return cls(stiffness=tuple(k), offset=tuple(theta0))

    @property
    def K(self) -> np.ndarray:
        """Stiffness ``(6,)``."""
        return np.asarray(self.stiffness)

    @property
    def theta0(self) -> np.ndarray:
        """Offsets ``(6,)``."""
        return np.asarray(self.offset)

    def torque(self, theta: np.ndarray) -> np.ndarray:
        """Spring torque K (θ − θ_0) ``(n, 6)`` that the actuators are spared, (3.24)."""
        return (theta - self.theta0) * self.K

    def energy(self, theta: np.ndarray) -> np.ndarray:
        """Stored energy Σ_j ½ K_j (θ_j − θ_0j)² ``(n,)``, (3.23)."""
        return 0.5 * ((theta - self.theta0) ** 2) @ self.K

    def describe(self) -> str:
        parts = [f"{JOINT_NAMES[j]} K={k:g}" for j, k in enumerate(self.stiffness) if k > 0]
        return ", ".join(parts) if parts else "no springs"
