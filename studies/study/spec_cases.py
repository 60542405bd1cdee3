"""The ``[cases]`` table of a study file: each case on its own, then what the cases take from each other.

A case's code must be one of its gait's cases (:data:`studies.gait.gaits.GAITS`), its objective a registered
criterion that can be minimised (:func:`studies.gait.criteria.objective_names`); the optimiser's own checks of the
options (:class:`studies.gait.cases.CaseOptions`) are reported at the key they concern.
"""

from __future__ import annotations

import math

from .spec_reader import NAME_PATTERN, Locator, get, no_unknown_keys
from .spec_tables import SPRING_MODES, check_gait, check_objective, gaits_with_spring_modes
from .spec_types import CaseSpec, resolution_order

CASE_KEYS = {
    "case",
    "gait",
    "joint",
    "stiffness",
    "k_max",
    "knee_angle",
    "knee_angle_from",
    "start_from",
    "objective",
    "mode",
    "description",
}


def cases(loc: Locator, table: dict, gait: int, objective: str) -> dict[str, CaseSpec]:
    """Every case of ``[cases]`` (``gait`` and ``objective``: the study's, a case may override them), checked
    against each other: the cases they derive from exist, and none derives from itself."""
    if not table:
        raise loc.error(("cases",), None, "a study needs at least one case")
    out: dict[str, CaseSpec] = {}
    for label, raw in table.items():
        if not isinstance(raw, dict):
            raise loc.error(("cases",), label, f"must be a table [cases.{label}], got {type(raw).__name__}")
        if not NAME_PATTERN.match(label):
            raise loc.error(("cases", label), None, "case label must be letters, digits, '_', '-' or '.'")
        out[label] = case(loc, label, raw, gait, objective)
    for label, spec in out.items():
        _check_sources(loc, label, spec, out)
    try:
        resolution_order(out)
    except ValueError as exc:
        raise loc.error(("cases",), None, str(exc)) from None
    return out


def case(loc: Locator, label: str, raw: dict, gait: int, objective: str) -> CaseSpec:
    """One ``[cases.<label>]`` table."""
    t = ("cases", label)
    no_unknown_keys(loc, t, raw, CASE_KEYS)
    from studies.gait.cases import CASES, JOINTS
    from studies.gait.gaits import GAITS

    code = get(loc, t, raw, "case", str, required=True)
    if code not in CASES:
        raise loc.error(t, "case", f"unknown case {code!r}; the cases are {', '.join(CASES)}")
    joint = get(loc, t, raw, "joint", str)
    if joint is not None and joint not in JOINTS:
        raise loc.error(t, "joint", f"must be one of {', '.join(JOINTS)}, got {joint!r}")
    stiffness = get(loc, t, raw, "stiffness", float)
    k_max = get(loc, t, raw, "k_max", float)
    knee_deg = get(loc, t, raw, "knee_angle", float)
    knee_from = get(loc, t, raw, "knee_angle_from", str)
    if knee_deg is not None and knee_from is not None:
        raise loc.error(t, "knee_angle_from", "give either knee_angle (degrees) or knee_angle_from, not both")
    gait = get(loc, t, raw, "gait", int, default=gait)
    check_gait(loc, t, gait)
    if code not in GAITS[gait].cases:
        raise loc.error(t, "case", f"gait {gait} has no case {code}; its cases are {', '.join(GAITS[gait].cases)}")
    obj = get(loc, t, raw, "objective", str, default=objective)
    check_objective(loc, t, obj)
    mode = get(loc, t, raw, "mode", int)
    if mode is not None:
        if not GAITS[gait].spring_modes:
            problem = f"spring activation modes exist only for gait {gaits_with_spring_modes()}"
            raise loc.error(t, "mode", f"{problem} (this case has gait {gait})")
        if mode not in SPRING_MODES:
            raise loc.error(t, "mode", f"must be one of 1–6, got {mode}")
    description = get(loc, t, raw, "description", str, default="")
    start_from = get(loc, t, raw, "start_from", str)
    spec = CaseSpec(
        label=label,
        case=code,
        joint=joint,
        stiffness=stiffness,
        k_max=k_max,
        knee_angle=math.radians(knee_deg) if knee_deg is not None else None,
        knee_angle_from=knee_from,
        start_from=start_from,
        objective=obj,
        mode=mode,
        description=description,
        gait=gait,
    )
    _check_options(loc, t, raw, spec)
    return spec


def _check_options(loc: Locator, t: tuple[str, ...], raw: dict, spec: CaseSpec) -> None:
    """The optimiser's own checks of the case's options, with a placeholder β where the value is derived later;
    its error is reported at the key it names."""
    placeholder = 0.1 if spec.knee_angle_from is not None else None
    try:
        spec.options(knee_angle=placeholder)
    except ValueError as exc:
        message = str(exc)
        key = "case"
        for candidate in ("stiffness", "k_max", "knee_angle", "joint"):
            if candidate in message and candidate in raw:
                key = candidate
                break
        if "bounds contradict" in message:
            key = "stiffness"
        raise loc.error(t, key, message) from None


def _check_sources(loc: Locator, label: str, spec: CaseSpec, cases: dict[str, CaseSpec]) -> None:
    """The cases ``spec`` takes its β (``knee_angle_from``) or a start (``start_from``) from exist and fit."""
    t = ("cases", label)
    knee_from = spec.knee_angle_from
    if knee_from is not None and knee_from not in cases:
        raise loc.error(t, "knee_angle_from", f"unknown case {knee_from!r}; the cases are {', '.join(cases)}")
    if knee_from is not None and not cases[knee_from].knee_locked:
        raise loc.error(
            t, "knee_angle_from", f"case {knee_from!r} ({cases[knee_from].case}) does not lock the knee: it has no β"
        )
    source = spec.start_from
    if source is not None and source not in cases:
        raise loc.error(t, "start_from", f"unknown case {source!r}; the cases are {', '.join(cases)}")
    if source is not None and cases[source].gait != spec.gait:
        raise loc.error(
            t,
            "start_from",
            f"case {source!r} walks gait {cases[source].gait}, this case gait {spec.gait}: an optimum of one "
            "gait is no start of another",
        )
