"""The conformance check of an actuator FMU against the common interface (fmus/README.md "Interface"), behind
``hydroid fmus check PATH`` and the static checks every walk and study runs before it starts.

Static checks (the model description and the archive, nothing is loaded): the file is an FMI 2.0 Co-Simulation FMU
with a binary for this platform; every required variable has its name, type, causality and variability, and its unit
where it declares one; the optional outputs it has; whether it can get and set its FMU state, and so which coupling a
walk gives it (:mod:`cosim.coupling`). A driven run (:func:`driven_findings`) then steps one instance: the energy
balance closes, the torque tracks a step and a sine, the working modes switch, and no output is NaN.
"""

from __future__ import annotations

import math
import zipfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from enum import StrEnum
from functools import lru_cache
from pathlib import Path

import numpy as np

from multibody.errors import InputError

from .actuators import (
    ACTUATORS,
    COMMON_INPUTS,
    FMU_BUILD,
    OPTIONAL_OUTPUTS,
    RATE_SENSITIVITY,
    REQUIRED_OUTPUTS,
    STEP_MEAN_TORQUE,
    ActuatorError,
    ActuatorSpec,
    FMUActuator,
    default_mode_inputs,
    resolve_actuator,
)


class Verdict(StrEnum):
    """One check's outcome: ``warn`` is a limitation a walk works around (and reports), ``fail`` stops it."""

    PASS = "pass"
    WARN = "warn"
    FAIL = "fail"


@dataclass(frozen=True)
class Finding:
    """One checked item: what was checked, its verdict and the reason."""

    item: str
    verdict: Verdict
    detail: str

    def line(self) -> str:
        return f"{self.verdict.upper():4}  {self.item}: {self.detail}"


class FMUCheckError(InputError):
    """An FMU that fails the static checks of the common interface: bad input (exit 2), named before a walk starts."""


@dataclass(frozen=True)
class Required:
    """A required variable of the common interface: its types, causality, variabilities and units."""

    types: tuple[str, ...]
    causality: str
    variabilities: tuple[str, ...]
    units: tuple[str, ...]


_TORQUE_UNITS = ("N.m", "N·m", "Nm", "N*m")
_REAL = ("Real",)
_CONTINUOUS = ("continuous", "discrete")  # a Co-Simulation input is held over a step either way
_UNITS = {"torque_ref": _TORQUE_UNITS, "omega": ("rad/s",), "theta": ("rad",), "torque": _TORQUE_UNITS, "P_el": ("W",)}
#: The required variables (fmus/README.md "Interface"): inputs torque_ref, omega, theta and mode, the outputs of
#: :data:`cosim.actuators.REQUIRED_OUTPUTS`.
REQUIRED: dict[str, Required] = {
    **{n: Required(_REAL, "input", _CONTINUOUS, _UNITS[n]) for n in COMMON_INPUTS},
    "mode": Required(("Integer", "Enumeration"), "input", ("discrete",), ()),
    **{n: Required(_REAL, "output", _CONTINUOUS, _UNITS.get(n, ("J",))) for n in REQUIRED_OUTPUTS},
}
#: Units of the optional outputs, where declared.
OPTIONAL_UNITS: dict[str, tuple[str, ...]] = {
    "E_unmet": ("J",),
    STEP_MEAN_TORQUE: _TORQUE_UNITS,
    "limited": (),
    "J_reflected": ("kg.m2", "kg·m²", "kg.m^2", "kg*m^2"),
    RATE_SENSITIVITY[1]: ("N.m.s/rad", "N·m·s/rad"),
}


def _read(path: Path) -> tuple[object | None, list[Finding]]:
    """The model description of ``path`` and the findings on the file itself (a zip, FMI 2.0, Co-Simulation)."""
    from fmpy import read_model_description

    if not path.is_file():
        return None, [Finding("file", Verdict.FAIL, f"no file at {path}")]
    try:
        md = read_model_description(str(path))
    except Exception as exc:  # fmpy raises several types for a broken archive or XML
        return None, [Finding("file", Verdict.FAIL, f"not a readable FMU: {exc}")]
    found = []
    if md.fmiVersion != "2.0":
        found.append(Finding("FMI version", Verdict.FAIL, f"FMI {md.fmiVersion}; the co-simulation needs FMI 2.0"))
    if md.coSimulation is None:
        found.append(Finding("co-simulation", Verdict.FAIL, "no Co-Simulation interface (Model Exchange only)"))
    return md, found


def _binary(path: Path, md: object) -> Finding:
    from fmpy import platform, sharedLibraryExtension

    ident = md.coSimulation.modelIdentifier  # type: ignore[attr-defined]
    member = f"binaries/{platform}/{ident}{sharedLibraryExtension}"
    with zipfile.ZipFile(path) as archive:
        names = set(archive.namelist())
    if member in names:
        return Finding("binary", Verdict.PASS, member)
    have = sorted({n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") >= 2})
    other = f" (it has binaries for {', '.join(have)})" if have else " (it has no binaries/ folder)"
    return Finding("binary", Verdict.FAIL, f"no {member}: it cannot run on {platform}{other}")


def _variable(name: str, want: Required, var: object | None) -> Finding:
    """The finding on one required variable."""
    if var is None:
        needs = f"an {want.causality} of type {want.types[0]}"
        return Finding(name, Verdict.FAIL, f"missing: the common interface needs {needs}")
    problems = []
    if var.type not in want.types:  # type: ignore[attr-defined]
        problems.append(f"type {var.type}, must be {' or '.join(want.types)}")  # type: ignore[attr-defined]
    if var.causality != want.causality:  # type: ignore[attr-defined]
        problems.append(f"causality {var.causality}, must be {want.causality}")  # type: ignore[attr-defined]
    if var.variability not in want.variabilities:  # type: ignore[attr-defined]
        problems.append(f"variability {var.variability}, must be {' or '.join(want.variabilities)}")  # type: ignore[attr-defined]
    unit = _unit(var)
    if unit and want.units and unit not in want.units:
        problems.append(f"unit {unit!r}, must be {want.units[0]!r}")
    if problems:
        return Finding(name, Verdict.FAIL, "; ".join(problems))
    described = f"{var.type} {var.causality}, {var.variability}"  # type: ignore[attr-defined]
    return Finding(name, Verdict.PASS, described + (f", {unit}" if unit else ", no unit declared"))


def _unit(var: object) -> str:
    unit = getattr(var, "unit", None)
    if not unit and getattr(var, "declaredType", None) is not None:
        unit = getattr(var.declaredType, "unit", None)  # type: ignore[attr-defined]
    return unit or ""


def _optional(variables: dict) -> list[Finding]:
    """The optional outputs it has (and their units), the extra E_loss_* outputs that join the loss breakdown."""
    found = []
    for name, units in OPTIONAL_UNITS.items():
        var = variables.get(name)
        if var is None:
            found.append(Finding(f"optional {name}", Verdict.PASS, "absent (" + _ABSENT[name] + ")"))
            continue
        unit = _unit(var)
        if unit and units and unit not in units:
            found.append(Finding(f"optional {name}", Verdict.FAIL, f"unit {unit!r}, must be {units[0]!r}"))
        else:
            found.append(Finding(f"optional {name}", Verdict.PASS, f"present ({var.type} {var.causality})"))
    delta, rate = (variables.get(n) for n in RATE_SENSITIVITY)
    if (rate is not None) != (delta is not None and delta.causality == "input" and delta.type == "Real"):
        found.append(
            Finding(
                "rate sensitivity",
                Verdict.FAIL,
                f"{RATE_SENSITIVITY[1]} needs the Real input {RATE_SENSITIVITY[0]}, and the input the output",
            )
        )
    losses = [n for n, v in variables.items() if n.startswith("E_loss_") and v.causality == "output"]
    bad = [n for n in losses if variables[n].type != "Real" or _unit(variables[n]) not in ("", "J")]
    if bad:
        found.append(Finding("loss breakdown", Verdict.FAIL, f"{', '.join(bad)} must be Real outputs in J"))
    elif losses:
        found.append(Finding("loss breakdown", Verdict.PASS, f"{', '.join(losses)} join the energy tables"))
    return found


_ABSENT = {
    "E_unmet": "the undelivered work counts as 0 J",
    STEP_MEAN_TORQUE: "the look-ahead applies the torque at the step's end, first order in h",
    "limited": "no limit flag in the time series",
    "J_reflected": "no reflected inertia reported",
    RATE_SENSITIVITY[1]: "the interface damper takes its two probe steps through fmi2SetFMUstate",
}


def coupling_of(md: object) -> Finding:
    """Which coupling a walk gives the FMU: look-ahead with FMU states (canGetAndSetFMUstate), delayed without."""
    cs = md.coSimulation  # type: ignore[attr-defined]
    names = {v.name for v in md.modelVariables}  # type: ignore[attr-defined]
    if cs is not None and cs.canGetAndSetFMUstate:
        mean = "with" if STEP_MEAN_TORQUE in names else f"without (no {STEP_MEAN_TORQUE} output)"
        return Finding(
            "FMU state", Verdict.PASS, f"canGetAndSetFMUstate: look-ahead coupling, interface damper, {mean} step mean"
        )
    return Finding(
        "FMU state",
        Verdict.WARN,
        "no canGetAndSetFMUstate: the walk downgrades to the delayed coupling (its torque acts one step late; "
        "no interface damper, no step-mean torque) and says so in its summary",
    )


def static_findings(path: str | Path) -> list[Finding]:
    """Every static check of ``path`` (module docstring); nothing is loaded or run."""
    path = Path(path)
    md, found = _read(path)
    if md is None or md.coSimulation is None:  # type: ignore[attr-defined]
        return found
    found.append(_binary(path, md))
    variables = {v.name: v for v in md.modelVariables}  # type: ignore[attr-defined]
    found += [_variable(name, want, variables.get(name)) for name, want in REQUIRED.items()]
    found += _optional(variables)
    found.append(coupling_of(md))
    return found


@lru_cache(maxsize=64)
def _parameters(path: Path, mtime_ns: int) -> dict[str, str]:
    from fmpy import read_model_description

    md = read_model_description(str(path))
    return {v.name: v.type for v in md.modelVariables if v.causality == "parameter" and v.variability != "constant"}


@lru_cache(maxsize=64)
def _ranges(path: Path, mtime_ns: int) -> dict[str, tuple[float, float]]:
    from fmpy import read_model_description

    md = read_model_description(str(path))
    return {
        v.name: (-math.inf if v.min is None else float(v.min), math.inf if v.max is None else float(v.max))
        for v in md.modelVariables
        if v.causality == "parameter" and v.type in ("Real", "Integer")
    }


def parameter_ranges(path: str | Path) -> dict[str, tuple[float, float]]:
    """The declared ``[min, max]`` of the FMU's Real and Integer parameters, ±inf where it declares none (cached by
    file); FMI 2.0 makes a value set outside it an error of the FMU."""
    path = Path(path).resolve()
    return _ranges(path, path.stat().st_mtime_ns)


def out_of_range(path: str | Path, values: Mapping[str, object]) -> list[str]:
    """``name = value (declared range [min, max])`` for each of ``values`` outside the FMU's declared range."""
    ranges = parameter_ranges(path)
    found = []
    for name, value in values.items():
        lo, hi = ranges.get(name, (-math.inf, math.inf))
        if isinstance(value, (int, float)) and not isinstance(value, bool) and not lo <= float(value) <= hi:
            found.append(f"{name} = {value!r} (declared range [{lo:g}, {hi:g}])")
    return found


@lru_cache(maxsize=64)
def _cached_static(path: Path, mtime_ns: int, size: int) -> tuple[Finding, ...]:
    return tuple(static_findings(path))


def failures(findings: list[Finding] | tuple[Finding, ...]) -> list[Finding]:
    return [f for f in findings if f.verdict == Verdict.FAIL]


def require_conforming(path: str | Path, what: str = "actuator") -> tuple[Finding, ...]:
    """The static findings of ``path``, cached by file; :class:`FMUCheckError` naming every failed item."""
    path = Path(path)
    if not path.is_file():
        raise FMUCheckError(f"{what}: no FMU at {path}")
    stat = path.stat()
    found = _cached_static(path.resolve(), stat.st_mtime_ns, stat.st_size)
    bad = failures(found)
    if bad:
        reasons = "; ".join(f"{f.item}: {f.detail}" for f in bad)
        raise FMUCheckError(f"{what} {path}: does not conform to the common interface (hydroid fmus check): {reasons}")
    return found


def parameter_names(path: str | Path) -> dict[str, str]:
    """The FMU's settable parameters (causality ``parameter``): name → type (cached by file)."""
    path = Path(path).resolve()
    return _parameters(path, path.stat().st_mtime_ns)


def check_actuator_spec(
    spec: ActuatorSpec, kinds: tuple[str, ...] = ("ankle", "knee", "hip"), skip_unbuilt: bool = False
) -> dict[str, Finding]:
    """The static checks a walk runs before it starts: every joint kind's FMU conforms (:func:`require_conforming`)
    and has every parameter set for that kind (of ``kinds``; ``skip_unbuilt``: a named FMU not built yet is skipped).
    Returns each FMU kind's coupling finding (:func:`coupling_of`).

    Raises:
        FMUCheckError: a name that resolves to nothing, a non-conforming FMU, a parameter the FMU lacks or set
            outside its declared range, a parameter set at a joint kind whose actuator is the ideal built-in.
    """
    coupling: dict[str, Finding] = {}
    for kind in kinds:
        name = spec.name_for(kind)
        named = ACTUATORS.get(name)
        if skip_unbuilt and named is not None and named.fmu is not None and not (FMU_BUILD / named.fmu).is_file():
            continue
        try:
            path = resolve_actuator(name)
        except ActuatorError as exc:
            raise FMUCheckError(f"{kind}: {exc}") from None
        wanted = sorted((spec.parameters or {}).get(kind, {}))
        if path is None:
            if wanted:
                raise FMUCheckError(f"{kind}: the ideal actuator has no parameters; got {', '.join(wanted)}")
            continue
        found = require_conforming(path, f"{kind} actuator")
        lacking = [n for n in wanted if n not in parameter_names(path)]
        if lacking:
            have = ", ".join(sorted(parameter_names(path))) or "none"
            problem = f"no parameter {', '.join(lacking)} (its parameters: {have})"
            raise FMUCheckError(f"{kind} actuator {path.name}: {problem}")
        outside = out_of_range(path, (spec.parameters or {}).get(kind, {}))
        if outside:
            raise FMUCheckError(f"{kind} actuator {path.name}: outside the FMU's declared range: {'; '.join(outside)}")
        coupling[kind] = next(f for f in found if f.item == "FMU state")
    return coupling


# ---------------------------------------------------------------------------------------------- the driven run
#: Driven-run tolerances. The tracking feedback's bandwidth is ω_n = 30 rad/s (cosim.settings.Gains) and an actuator's
#: torque loop should be about 3× faster (the IEHA's crossover is 100 rad/s): 5 time constants of 100 rad/s, 50 ms,
#: bring a step within 5 %; a 1 Hz sine (a gait's rhythm) lags such a loop by 2π/100, about 6 % of its amplitude, so
#: the rms error may be 10 % of it. Worse tracking is a warning (a walk's feedback may still carry it); an error
#: above the demand itself (:data:`NO_TRACKING`) is a failure. The balance closes to rounding in a conforming FMU;
#: 1e-6 of the energy moved. The demand is a quarter of the FMU's ``tau_max`` where it has one (its rated range:
#: seal and gear friction make every drive track small torques worse), else :data:`DEFAULT_TORQUE`.
STEP_SETTLE_S = 0.05
STEP_TOLERANCE = 0.05
SINE_TOLERANCE = 0.10
NO_TRACKING = 1.0
BALANCE_TOLERANCE = 1e-6
DEFAULT_TORQUE = 10.0
TORQUE_SHARE = 0.25


#: A demand or a joint rate as a function of time.
Signal = Callable[[float], float]


@dataclass
class _Run:
    """One driven instance and what it recorded."""

    act: FMUActuator
    h: float
    t: float = 0.0
    theta: float = 0.0
    nan_at: float | None = None

    def hold(self, duration: float, torque_ref: Signal, omega: Signal, mode: int) -> np.ndarray:
        """Step for ``duration`` with ``torque_ref(t)``, ``omega(t)`` and ``mode``; returns (n, 2): ref, torque."""
        rows = []
        for _ in range(round(duration / self.h)):
            ref, w = float(torque_ref(self.t)), float(omega(self.t))
            self.act.set_inputs(ref, w, self.theta, mode)
            self.act.step(self.t, self.h, w * self.h)
            self.t += self.h
            self.theta += w * self.h
            out = self.act.outputs()
            if self.nan_at is None and not np.all(np.isfinite(out)):
                self.nan_at = self.t
            rows.append((ref, out[0]))
        return np.array(rows)


def driven_findings(path: str | Path, torque: float | None = None, h: float = 1e-3) -> list[Finding]:
    """Step one instance of ``path`` with its own defaults (module docstring): a torque step of ``torque`` N·m at rest
    (None: :data:`TORQUE_SHARE` of its ``tau_max``), a sine of that amplitude at 1 Hz with the joint swinging
    ±0.2 rad, each working mode for 0.1 s, then the sine again; the balance, tracking, mode and NaN verdicts."""
    if torque is None:
        tau_max = _start_value(Path(path), "tau_max")
        torque = TORQUE_SHARE * tau_max if tau_max and tau_max > 0 else DEFAULT_TORQUE
    try:
        act = FMUActuator(Path(path), "check", {}, 0.0)
    except ActuatorError as exc:
        return [Finding("instantiation", Verdict.FAIL, str(exc))]
    found = [Finding("instantiation", Verdict.PASS, f"its own defaults; demands of {torque:.3g} N·m")]
    run = _Run(act, h)
    e0 = dict(zip(act.output_names, act.outputs(), strict=True))
    try:
        found += _drive(run, torque)
    except ActuatorError as exc:
        found.append(Finding("driven run", Verdict.FAIL, str(exc)))
        act.close()
        return found
    end = dict(zip(act.output_names, act.outputs(), strict=True))
    found += _balance(e0, end)
    found.append(
        Finding("no NaN", Verdict.PASS, f"every output finite over {run.t:.2f} s")
        if run.nan_at is None
        else Finding("no NaN", Verdict.FAIL, f"an output is not finite at t = {run.nan_at:.4f} s")
    )
    if act.warnings:
        found.append(Finding("FMU log", Verdict.WARN, f"{act.warnings} warnings, e.g. {act.messages[-1][2]!r}"))
    act.close()
    return found


def _drive(run: _Run, torque: float) -> list[Finding]:
    """The step, the sine, the working modes and the sine again."""
    rest = _constant(0.0)
    run.hold(0.05, rest, rest, 0)
    step = run.hold(0.2, _constant(torque), rest, 0)
    n_settle = round(STEP_SETTLE_S / run.h)
    step_error = float(np.max(np.abs(step[n_settle:, 1] - torque))) / abs(torque)
    found = [_tracking("torque step", step_error, STEP_TOLERANCE, f"max error after {1e3 * STEP_SETTLE_S:.0f} ms")]
    sine = _sine(torque)
    swing = _sine(0.2 * 2 * math.pi, phase=math.pi / 2)  # θ = 0.2 sin(2π t): ω = 0.4π cos(2π t)
    first = run.hold(1.0, sine, swing, 0)
    found.append(_tracking("torque sine", _rms(first) / abs(torque), SINE_TOLERANCE, "rms error, 1 Hz"))
    codes = default_mode_inputs(run.act.model_identifier)
    for mode in ("storage", "held"):
        run.hold(0.1, _constant(torque), rest, codes[mode])
    again = run.hold(1.0, sine, swing, codes["normal"])
    worse = _rms(again) / abs(torque)
    verdict = Verdict.PASS if worse <= max(SINE_TOLERANCE, 1.5 * _rms(first) / abs(torque)) else Verdict.FAIL
    modes = ", ".join(f"{m} = {c}" for m, c in codes.items())
    found.append(
        Finding("mode switching", verdict, f"{modes} accepted; back in normal the sine's rms error {100 * worse:.2f} %")
    )
    return found


def _constant(value: float) -> Signal:
    return lambda t: value


def _sine(amplitude: float, phase: float = 0.0) -> Signal:
    return lambda t: amplitude * math.sin(2 * math.pi * t + phase)


def _rms(rows: np.ndarray) -> float:
    return float(np.sqrt(np.mean((rows[:, 1] - rows[:, 0]) ** 2)))


def _tracking(item: str, error: float, tolerance: float, what: str) -> Finding:
    """Within ``tolerance`` passes, beyond it warns, beyond :data:`NO_TRACKING` (or NaN) fails."""
    verdict = Verdict.PASS if error <= tolerance else Verdict.WARN if error <= NO_TRACKING else Verdict.FAIL
    return Finding(item, verdict, f"{what} {100 * error:.2f} % of the demand (tolerance {100 * tolerance:.0f} %)")


def _start_value(path: Path, name: str) -> float | None:
    from fmpy import read_model_description

    var = next((v for v in read_model_description(str(path)).modelVariables if v.name == name), None)
    try:
        return None if var is None or var.start is None else float(var.start)
    except ValueError:
        return None


def _balance(e0: dict[str, float], end: dict[str, float]) -> list[Finding]:
    """E_el − E_mech − ΔE_stored − E_loss over the run, and the E_loss_* outputs against E_loss."""
    d = {n: end[n] - e0[n] for n in end}
    residual = d["E_el"] - d["E_mech"] - d["E_stored"] - d["E_loss"]
    scale = max(abs(d["E_el"]), abs(d["E_mech"]), abs(d["E_loss"]), 1e-12)
    found = [
        Finding(
            "energy balance",
            Verdict.PASS if abs(residual) <= BALANCE_TOLERANCE * scale else Verdict.FAIL,
            f"E_el − E_mech − ΔE_stored − E_loss = {residual:.3e} J of {scale:.3g} J "
            f"(tolerance {BALANCE_TOLERANCE:g} relative)",
        )
    ]
    losses = [n for n in d if n.startswith("E_loss_")]
    if losses:
        gap = sum(d[n] for n in losses) - d["E_loss"]
        ok = abs(gap) <= BALANCE_TOLERANCE * scale
        found.append(
            Finding(
                "loss breakdown sum",
                Verdict.PASS if ok else Verdict.WARN,
                f"Σ E_loss_* − E_loss = {gap:.3e} J" + ("" if ok else ": the breakdown does not add up to E_loss"),
            )
        )
    return found


def check(path: str | Path, run: bool = True) -> list[Finding]:
    """The static findings and, when they pass and ``run``, the driven run's (``hydroid fmus check``)."""
    found = static_findings(path)
    if run and not failures(found):
        found += driven_findings(path)
    return found


__all__ = [
    "OPTIONAL_OUTPUTS",
    "REQUIRED",
    "FMUCheckError",
    "Finding",
    "Verdict",
    "check",
    "check_actuator_spec",
    "coupling_of",
    "driven_findings",
    "failures",
    "out_of_range",
    "parameter_names",
    "parameter_ranges",
    "require_conforming",
    "static_findings",
]
