"""Energy criteria of a walking step, (4.14), (4.15), (6.17)–(6.20), model.md §6.

Pure functions of recorded time series (numpy), so that they can be re-checked
from a saved trajectory. Conventions: ``t (n,)`` samples of one step of
duration T = t[-1] − t[0]; ``torque (n, 6)`` actuator torques Γ (a locked
joint's is 0), ``joint_rate (n, 6)`` θ̇; ``d`` the step length. Integrals use
the trapezoidal rule on the samples.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from multibody._arrays import Array, ArrayModule

#: Joint-role pairs that are one physical joint on alternate steps: ankles, knees, hips (model.md §6).
PHYSICAL_PAIRS: tuple[tuple[int, int], ...] = ((0, 5), (1, 4), (2, 3))
KNEE_PAIR = (1, 4)


def trapezoid(values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """∫ values dt along axis 0 by the trapezoidal rule."""
    dt = np.diff(t)
    return np.tensordot(dt, 0.5 * (values[1:] + values[:-1]), axes=(0, 0))


def smooth_abs(power: Array, delta: float, xp: ArrayModule = np) -> Array:
    """|p| smoothed to √(p² + δ²) − δ (W): the differentiable surrogate of C_E's integrand (4.15)."""
    return xp.sqrt(power**2 + delta**2) - delta


def peak_power_cost(peak: Array, duration: Array, step_length: Array, knee_stores: bool, xp: ArrayModule = np) -> Array:
    """The surrogate of C_hex (6.18) or C_s (6.19)–(6.20) that the optimisers minimise, T Σ_i P_i / d, from
    the peak-power variables P (one per joint role); with the stance knee locked and storing (C_s), the
    fifth variable is the one motor of both knee roles and counts for both knees."""
    if knee_stores:
        return duration * (xp.sum(peak[:4]) + 2.0 * peak[4]) / step_length
    return duration * xp.sum(peak) / step_length


def storage_power(power: np.ndarray, t: np.ndarray, storing_time: float) -> float:
    """The smallest constant motor power P with P·T_is = ∫ max(0, |p(t)| − P) dt, (6.20).

    With no storing time (T_is = 0) this is the peak max |p|. f(P) = P·T_is − ∫ max(0, |p| − P) dt
    increases strictly with P, so bisection finds the root to rounding.
    """
    demand = np.abs(np.asarray(power, dtype=float))
    peak = float(demand.max(initial=0.0))
    if storing_time <= 0.0 or peak == 0.0:
        return peak
    lo, hi = 0.0, peak
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid * storing_time - float(trapezoid(np.maximum(demand - mid, 0.0), t)) < 0.0:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-15 * peak:
            break
    return 0.5 * (lo + hi)


#: A per-sample integrand ``(torque (n, 6), power (n, 6), xp) -> (n,)`` of an integral criterion (1/d) ∫ f dt.
Integrand = Callable[[Array, Array, ArrayModule], Array]


@dataclass(frozen=True)
class Criterion:
    """One criterion of the registry :data:`CRITERIA`: its name (the key in results, study files and the CLI), how
    it is shown, and how it is computed.

    Attributes:
        name: the key (``result.criteria[name]``, ``--objective name``, a study's ``objective``).
        symbol, unit, equation, meaning: for tables, figures and reports (``label`` is ``"symbol (unit)"``).
        kind: ``"integral"``: (1/d) ∫ ``integrand`` dt, evaluated generically by the gait problems and
            :func:`compute_criteria`; ``"peak"``: the peak-power criteria, optimised through epigraph variables
            by the gait problems themselves; ``"derived"``: computed from the others, never an objective.
        objective: whether it can be minimised.
        integrand: the exact integrand (``kind == "integral"``).
        surrogate: a smooth integrand for the optimiser, ``(torque, power, xp, tuning) -> (n,)``; None: the exact one.
        scale: the objective is divided by this for SLSQP, so that it is O(1) (model.md §9); a peak criterion's
            scale comes from the gait's :class:`~studies.gait.tuning.Scales` instead.
        comparison: the criterion a co-simulated walk's measured energy per metre is set beside (a criterion in
            J/m that one actuator per physical joint measures).
    """

    name: str
    symbol: str
    unit: str
    equation: str
    meaning: str
    kind: str
    objective: bool
    integrand: Integrand | None = None
    surrogate: Callable[[Array, Array, ArrayModule, Any], Array] | None = None
    scale: float = 1.0
    comparison: str = "energy"

    def __post_init__(self) -> None:
        if self.kind not in ("integral", "peak", "derived"):
            raise ValueError(f"criterion {self.name}: kind must be integral, peak or derived, got {self.kind!r}")
        if self.kind == "integral" and self.integrand is None:
            raise ValueError(f"criterion {self.name}: an integral criterion needs its integrand")
        if self.kind == "derived" and self.objective:
            raise ValueError(f"criterion {self.name}: a derived criterion cannot be an objective")

    @property
    def label(self) -> str:
        return f"{self.symbol} ({self.unit})"


#: Every criterion, in the order of the report's columns. Adding an integral criterion is one :func:`register` call
#: (here, or in a user's script): the optimisers, the study files, the CLI and the reports read this table.
CRITERIA: dict[str, Criterion] = {}


def register(criterion: Criterion) -> Criterion:
    """Add ``criterion`` to :data:`CRITERIA` (a ValueError if its name is taken)."""
    if criterion.name in CRITERIA:
        raise ValueError(f"a criterion named {criterion.name!r} is already registered")
    CRITERIA[criterion.name] = criterion
    return criterion


def unregister(name: str) -> None:
    """Remove a criterion added by :func:`register` (the built-in ones stay)."""
    if name in BUILT_IN:
        raise ValueError(f"{name!r} is a built-in criterion")
    CRITERIA.pop(name, None)


def criterion(name: str) -> Criterion:
    """The registered criterion ``name``; a ValueError naming the known ones otherwise."""
    if name not in CRITERIA:
        raise ValueError(f"unknown criterion {name!r}; the criteria are {', '.join(CRITERIA)}")
    return CRITERIA[name]


def criterion_names() -> tuple[str, ...]:
    """Every registered criterion, in report order."""
    return tuple(CRITERIA)


def objective_names() -> tuple[str, ...]:
    """The criteria that can be minimised."""
    return tuple(name for name, c in CRITERIA.items() if c.objective)


for _c in (
    Criterion(
        "torque", "C_Γ", "N²·m·s", "(4.14)", "Joule losses of electric actuators, (1/d) ∫ ΓᵀΓ dt", "integral", True,
        integrand=lambda torque, power, xp: xp.sum(torque * torque, axis=1),
        surrogate=lambda torque, power, xp, tuning: xp.sum(torque**2, axis=1),
        scale=1.0e3,
    ),
    Criterion(
        "energy", "C_E", "J/m", "(4.15), (6.17)", "actuator energy, (1/d) ∫ Σ |Γ_i θ̇_i| dt", "integral", True,
        integrand=lambda torque, power, xp: xp.sum(xp.abs(power), axis=1),
        # |p| smoothed by δ = tuning.power_smoothing: the optimiser needs a differentiable integrand
        surrogate=lambda torque, power, xp, tuning: xp.sum(smooth_abs(power, tuning.power_smoothing, xp), axis=1),
        scale=1.0e2,
    ),
    Criterion(
        "hydraulic", "C_hex", "J/m", "(6.18)", "IEHA without storage, motors sized for each role's peak power",
        "peak", True, comparison="hydraulic_physical",
    ),
    Criterion(
        "storage", "C_s", "J/m", "(6.19)–(6.20)", "IEHA with storage in the locked knee", "peak", True,
        comparison="storage_physical",
    ),
    Criterion(
        "hydraulic_physical", "C_hex physical", "J/m", "(6.18), model.md §6",
        "C_hex with one motor per physical joint for both of its roles", "derived", False,
        comparison="hydraulic_physical",
    ),
    Criterion(
        "storage_physical", "C_s physical", "J/m", "(6.19)–(6.20), model.md §6",
        "C_s with one motor per physical joint for both of its roles", "derived", False,
        comparison="storage_physical",
    ),
    Criterion(
        "cost_of_transport", "cost of transport", "–", "Table 2.1", "C_E / (m g)", "derived", False,
    ),
):  # fmt: skip
    register(_c)


def integrand_for_search(c: Criterion, torque: Array, power: Array, xp: ArrayModule, tuning: Array) -> Array:
    """The integrand the optimiser integrates for the integral criterion ``c``: its smooth surrogate, or its exact
    integrand when it has none."""
    if c.surrogate is not None:
        return c.surrogate(torque, power, xp, tuning)
    assert c.integrand is not None
    return c.integrand(torque, power, xp)


#: The criteria this module defines (``unregister`` refuses them).
BUILT_IN: frozenset[str] = frozenset(CRITERIA)


@dataclass(frozen=True)
class Criteria:
    """All criteria of one step (per metre walked).

    Attributes:
        torque: C_Γ = (1/d) ∫ ΓᵀΓ dt, N²·m·s (4.14).
        energy: C_E = (1/d) ∫ Σ |Γ_i θ̇_i| dt, J/m (4.15), (6.17).
        hydraulic: C_hex = (1/d) Σ_i T max_t |Γ_i θ̇_i|, J/m (6.18), per joint role.
        storage: C_s = (1/d) Σ_i P_i T, J/m (6.19)–(6.20), per role except the locked knee, which
            uses the physical-knee bookkeeping of model.md §6 and is counted for both knees.
        hydraulic_physical, storage_physical: every physical joint sized once for both of its roles
            and counted twice (model.md §6); what the co-simulation measures.
        cost_of_transport: C_E / (m g), dimensionless (Table 2.1's specific cost of transport).
        extra: every other registered integral criterion (:data:`CRITERIA`), by name.
    """

    torque: float
    energy: float
    hydraulic: float
    storage: float
    hydraulic_physical: float
    storage_physical: float
    cost_of_transport: float
    extra: dict[str, float] = field(default_factory=dict)

    def as_dict(self) -> dict[str, float]:
        out = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "extra"}
        return {**out, **self.extra}


def compute_criteria(
    t: np.ndarray,
    torque: np.ndarray,
    joint_rate: np.ndarray,
    step_length: float,
    weight: float,
    stance_knee_locked: bool,
    knee_storing_time: float | None = None,
) -> Criteria:
    """Every criterion of one step from its time series (see the module docstring for shapes).

    ``knee_storing_time``: gait 3 locks the stance knee only through single support, so the physical
    knee stores for T_is = T_ss (this value) and spends as the front knee in double support (role 2)
    and as the swing knee (role 5) through the next step: its (6.20) runs over the two-step cycle
    [role 2 of this step, role 5 of the next], both steps sampled as given (``t`` may repeat a
    time at a phase boundary). None (gaits 1/2): locked the whole step, T_is = T.
    """
    if step_length <= 0:
        raise ValueError(f"step_length must be positive, got {step_length}")
    duration = float(t[-1] - t[0])
    power = torque * joint_rate
    d = step_length
    integrals = {
        name: float(trapezoid(c.integrand(torque, power, np), t)) / d
        for name, c in CRITERIA.items()
        if c.kind == "integral" and c.integrand is not None  # every integral criterion has one (__post_init__)
    }
    c_torque, c_energy = integrals.pop("torque"), integrals.pop("energy")
    peaks = np.max(np.abs(power), axis=0)
    c_hex = duration * float(np.sum(peaks)) / d

    # Per role, except the locked knee (physical bookkeeping): it stores through its stance step
    # (T_is = T, no demand) and spends through its swing step (role 5), sized once, counted twice.
    role_power = [float(peaks[i]) for i in range(6)]
    two_step_t = np.concatenate([t, t + duration])
    if stance_knee_locked and knee_storing_time is not None:
        cycle = np.concatenate([power[:, KNEE_PAIR[0]], power[:, KNEE_PAIR[1]]])
        knee = storage_power(cycle, two_step_t, knee_storing_time)
        role_power[KNEE_PAIR[0]] = role_power[KNEE_PAIR[1]] = knee
    elif stance_knee_locked:
        knee = storage_power(power[:, KNEE_PAIR[1]], t, duration)
        role_power[KNEE_PAIR[0]] = role_power[KNEE_PAIR[1]] = knee
    c_storage = duration * sum(role_power) / d

    # Fully physical: one motor per physical joint for both roles, counted for both joints of the pair.
    hex_phys = 0.0
    storage_phys = 0.0
    for stance, swing in PHYSICAL_PAIRS:
        hex_phys += 2.0 * max(peaks[stance], peaks[swing])
        locked_pair = stance_knee_locked and (stance, swing) == KNEE_PAIR
        if knee_storing_time is None:
            cycle_t = np.concatenate([t, t[1:] + duration])
            cycle_power = np.concatenate([power[:, stance], power[1:, swing]])
            storing = duration if locked_pair else 0.0
        else:
            cycle_t = two_step_t
            cycle_power = np.concatenate([power[:, stance], power[:, swing]])
            storing = knee_storing_time if locked_pair else 0.0
        storage_phys += 2.0 * storage_power(cycle_power, cycle_t, storing)
    return Criteria(
        torque=c_torque,
        energy=c_energy,
        hydraulic=c_hex,
        storage=c_storage,
        hydraulic_physical=float(duration * hex_phys / d),
        storage_physical=float(duration * storage_phys / d),
        cost_of_transport=c_energy / weight,
        extra=integrals,
    )
