"""Each physical joint's IEHA sized from the gait it walks (model.md §6, (6.18)–(6.20)): the bridge from a
:class:`~cosim.reference.ReferenceGait` to the sizing rules of ``fmus/sizing.py``.

A physical joint serves two roles on alternate steps (stance, then swing; :mod:`cosim.actuators`), so its IEHA is
sized for the two-step cycle of both, as the physical criteria do:

* ``"hydraulic_physical"`` (C_hex physical, (6.18)): the motor gives the larger of the two roles' peak |Γθ̇|;
* ``"storage_physical"`` (C_s physical, (6.19)–(6.20)): the motor of the locked, storing knee gives the smallest
  constant P_i with P_i T_is = ∫ max(0, |Γθ̇| − P_i) dt over the cycle, T_is the single-support time it is locked,
  and its accumulator gives back that energy; the other joints are sized as for C_hex (they never store).

The sized values override ``fmus/presets.toml`` through :class:`~cosim.actuators.ActuatorSpec`'s per-kind
parameters, and the caller's own parameters override them in turn.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from dataclasses import replace
from functools import cache
from types import ModuleType

import numpy as np

from multibody.errors import FMUError, InputError

from .actuators import FMU_BUILD, NAMED_FMUS, ROOT, ActuatorSpec
from .reference import ReferenceGait, theta_of

#: The sizing criteria, by the name of the physical criterion they size for (studies.gait.criteria).
CRITERIA: tuple[str, ...] = ("hydraulic_physical", "storage_physical")
#: Role pairs (stance, swing) of each joint kind (model.md §1, §6).
ROLE_PAIRS: dict[str, tuple[int, int]] = {"ankle": (0, 5), "knee": (1, 4), "hip": (2, 3)}


class SizingCriterionError(InputError):
    """The gait lacks what the sizing criterion needs (C_s physical for a gait whose knee is not locked and storing)."""


class SizedRangeError(FMUError):
    """A sized parameter falls outside the range its FMU declares (modelDescription.xml min/max)."""


@cache
def sizing_rules() -> ModuleType:
    """``fmus/sizing.py``, loaded by path (``fmus/`` holds the FMUs' build, not a package)."""
    path = ROOT / "fmus" / "sizing.py"
    spec = importlib.util.spec_from_file_location("fmus_sizing", path)
    if spec is None or spec.loader is None:
        raise FMUError(f"cannot load the sizing rules {path}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclass resolves its annotations through sys.modules
    spec.loader.exec_module(module)
    return module


def _role_steps(reference: ReferenceGait, samples: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One step's times ``(m,)``, role torques ``(m, 6)`` and role rates ``(m, 6)``: the double-support phase (gait 3)
    then single support, each sampled at ``samples`` points of the spline reference (the optimiser's Γ interpolated)."""
    parts = []
    if reference.double is not None:
        ds = reference.double
        tau = np.linspace(0.0, ds.duration, samples)
        _, dq, _ = ds.state(tau)
        torque = np.column_stack([np.interp(tau, ds.t, ds.torque[:, i]) for i in range(6)])
        parts.append((tau, torque, theta_of(dq)))
    tau = np.linspace(reference.t[0], reference.t[-1], samples)
    _, rate = reference.theta(tau)
    torque = np.column_stack([np.interp(tau, reference.t, reference.torque[:, i]) for i in range(6)])
    if reference.knee_locked:
        torque[:, 1] = 0.0
        rate[:, 1] = 0.0
    parts.append((tau, torque, rate))
    return tuple(np.concatenate(a) for a in zip(*parts, strict=True))  # type: ignore[return-value]


def storage_power(power: np.ndarray, t: np.ndarray, storing_time: float) -> float:
    """The smallest constant motor power P with P·T_is = ∫ max(0, |p(t)| − P) dt, (6.20), by bisection (the left side
    minus the right increases strictly with P); the peak max |p| when T_is = 0. The trapezoidal rule on the samples,
    as ``studies.gait.criteria.storage_power``."""
    demand = np.abs(np.asarray(power, dtype=float))
    peak = float(demand.max(initial=0.0))
    if storing_time <= 0.0 or peak == 0.0:
        return peak
    lo, hi = 0.0, peak
    while hi - lo > 1e-14 * peak:
        mid = 0.5 * (lo + hi)
        excess = np.maximum(demand - mid, 0.0)
        if mid * storing_time < float(np.sum(np.diff(t) * 0.5 * (excess[1:] + excess[:-1]))):
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def default_criterion(reference: ReferenceGait) -> str:
    """C_s physical for a gait whose locked knee stores, C_hex physical otherwise."""
    return "storage_physical" if reference.knee_locked and reference.storage else "hydraulic_physical"


def joint_demands(reference: ReferenceGait, criterion: str | None = None, samples: int = 2001) -> dict:
    """What each joint kind's gait asks of its IEHA (``fmus/sizing.py``'s ``GaitDemand``), for ``criterion``
    (:data:`CRITERIA`; None: :func:`default_criterion`). A named error when the gait lacks what it needs."""
    criterion = default_criterion(reference) if criterion is None else criterion
    if criterion not in CRITERIA:
        raise InputError(f"sizing criterion must be one of {', '.join(CRITERIA)}, got {criterion!r}")
    stores = criterion == "storage_physical"
    if stores and not (reference.knee_locked and reference.storage):
        raise SizingCriterionError(
            f"sizing for C_s physical (6.19)–(6.20) needs a gait whose stance knee is locked and stores; "
            f"{reference.label or 'this gait'} has knee_locked={reference.knee_locked}, storage={reference.storage}"
        )
    t, torque, rate = _role_steps(reference, samples)
    power = torque * rate
    step = float(t[-1] - t[0]) if reference.double is None else reference.step_time
    cycle_t = np.concatenate([t, t + step])
    rules = sizing_rules()
    demands = {}
    for kind, (stance, swing) in ROLE_PAIRS.items():
        cycle = np.concatenate([power[:, stance], power[:, swing]])
        cycle_torque = np.concatenate([torque[:, stance], torque[:, swing]])
        at_peak = int(np.argmax(np.abs(cycle)))
        storing = reference.step_time - reference.double_time if stores and kind == "knee" else 0.0
        motor = storage_power(cycle, cycle_t, storing * rules.round_trip_efficiency())
        excess = np.maximum(np.abs(cycle) - motor, 0.0)
        demands[kind] = rules.GaitDemand(
            torque=float(np.max(np.abs(cycle_torque))),
            speed=float(np.max(np.abs(rate[:, [stance, swing]]))),
            power=float(np.abs(cycle[at_peak])),
            torque_at_peak=float(abs(cycle_torque[at_peak])),
            motor_power=motor,
            stored_energy=float(np.sum(np.diff(cycle_t) * 0.5 * (excess[1:] + excess[:-1]))) if storing else 0.0,
            criterion_power=storage_power(cycle, cycle_t, storing),
            role_torque=float(np.max(np.abs(torque[:, [stance, swing]]), axis=0).min()),
        )
    return demands


def _declared_ranges(model: str) -> dict[str, tuple[float, float]]:
    """The (min, max) each Real parameter of the named FMU declares (±inf where it declares none)."""
    from .fmu_check import parameter_names, parameter_ranges

    path = FMU_BUILD / NAMED_FMUS[model]
    ranges = parameter_ranges(path)
    return {name: ranges[name] for name, kind in parameter_names(path).items() if kind == "Real"}


def check_ranges(kind: str, params: dict[str, float], model: str = "ieha") -> None:
    """A :class:`SizedRangeError` naming the first sized parameter outside its FMU's declared range (or unknown)."""
    ranges = _declared_ranges(model)
    for name, value in params.items():
        if name not in ranges:
            raise SizedRangeError(f"{kind}: sized parameter {name} is not a Real parameter of the {model} FMU")
        lo, hi = ranges[name]
        if not (math.isfinite(value) and lo <= value <= hi):
            raise SizedRangeError(
                f"{kind}: sized {name} = {value:.6g} is outside the {model} FMU's declared range [{lo:g}, {hi:g}]"
            )


def sized_parameters(reference: ReferenceGait, criterion: str | None = None) -> dict[str, dict[str, float]]:
    """Per joint kind, the IEHA parameters sized from ``reference`` (module docstring), range-checked."""
    rules = sizing_rules()
    out = {}
    for kind, demand in joint_demands(reference, criterion).items():
        params = rules.ieha_from_gait(kind, demand)
        check_ranges(kind, params)
        out[kind] = params
    return out


#: The stance leg of a walk's first step (cosim.roles.StepRoles starts with the left leg in stance), so the right knee
#: swings first.
FIRST_SWING_KNEE = "right_knee"


def sized_spec(spec: ActuatorSpec, reference: ReferenceGait, criterion: str | None = None) -> ActuatorSpec:
    """``spec`` with the gait-sized parameters at every joint kind driven by the IEHA; the caller's parameters win.

    With a storing knee, the first swing knee's accumulator starts with what one stance at the sized power stores
    (``fmus/sizing.py``'s ``charged_volume``), and the first stance knee's starts empty, as the cycle leaves them at
    a touchdown. The FMUs' warm-up at the first demand (``CoSimSettings.warmup``) then moves both accumulators
    before t = 0. The swing knee's motor, sized at the P of (6.20), cannot hold that demand alone, and the
    accumulator covers it. The settling walk brings them to the cycle's state (:func:`cosim.energy.periodic_cycle`).
    """
    kinds = spec.kinds_driven_by("ieha")
    if not kinds:
        return spec
    criterion = default_criterion(reference) if criterion is None else criterion
    sized = sized_parameters(reference, criterion)
    own = spec.parameters or {}
    parameters = {k: dict(v) for k, v in own.items()}
    for kind in kinds:
        parameters[kind] = {**sized[kind], **own.get(kind, {})}
    if criterion == "storage_physical" and "knee" in kinds:
        storing = reference.step_time - reference.double_time
        start = {"V_acc_start": sizing_rules().charged_volume(parameters["knee"], storing)}
        parameters[FIRST_SWING_KNEE] = {**start, **own.get(FIRST_SWING_KNEE, {})}
    return replace(spec, parameters=parameters)
