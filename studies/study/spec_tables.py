"""The validation of each table of a study file, one function per table (:func:`studies.study.spec.parse_study`
calls them in file order).

The gaits, criteria and actuators a study may name are read from their registries
(:data:`studies.gait.gaits.GAITS`, :data:`studies.gait.criteria.CRITERIA`, :data:`cosim.actuators.ACTUATORS`) when
the file is parsed, so a gait or criterion registered at run time is accepted.
"""

from __future__ import annotations

import math
from itertools import pairwise
from typing import Any

from studies.gait.cases import JOINTS as JOINT_KINDS

from .spec_reader import NAME_PATTERN, Locator, get, is_number, listing, no_unknown_keys, on_grid
from .spec_types import CosimSpec, FmuParameters, KSweepSpec

#: Spring activation modes (thesis §5.5), accepted in a case only with a gait that has spring modes.
SPRING_MODES: tuple[int, ...] = (1, 2, 3, 4, 5, 6)
#: OptimizerSettings fields a study may set (``starts`` and ``seed`` are the study's own).
OPTIMIZER_KEYS: dict[str, type] = {
    "design": str,
    "hops": int,
    "hop_scale": float,
    "time_limit": float,
    "n_grid": int,
    "check_refinement": int,
    "max_iterations": int,
    "ftol": float,
    "feasibility_tolerance": float,
    "margin": float,
    "restarts": int,
    "kkt_tolerance": float,
    "grid_refinements": int,
}
STUDY_KEYS = {
    "name",
    "gait",
    "objective",
    "reference",
    "saving_criterion",
    "starts",
    "seed",
    "warm_start",
    "warm_start_down",
    "nesting_closure",
    "title",
}
SPEED_KEYS = {"values", "start", "stop", "step"}
COSIM_KEYS = {"actuator", "steps", "h", "joints", "parameters", "sizing", "also_every_joint", "rocking_landing"}
K_SWEEP_KEYS = {"case", "speeds", "joints", "modes", "stiffnesses"}
REDUCED_KEYS = {"speeds", "steps", "n_grid", "grid_refinements"}
TOP_KEYS = {"study", "speeds", "optimizer", "cases", "cosim", "k_sweep", "report", "reduced"}
REPORT_KEYS = {"stick_speed"}

STUDY = ("study",)


def check_gait(loc: Locator, where: tuple[str, ...], gait: int) -> None:
    """An error at ``where.gait`` unless ``gait`` is registered (:data:`studies.gait.gaits.GAITS`)."""
    from studies.gait.gaits import GAITS

    if gait not in GAITS:
        raise loc.error(where, "gait", f"must be {listing(tuple(GAITS))}, got {gait}")


def gaits_with_spring_modes() -> str:
    """The gaits whose spring cases take an activation mode, for an error message (``"3"``)."""
    from studies.gait.gaits import GAITS

    return listing([n for n, g in GAITS.items() if g.spring_modes])


def check_objective(loc: Locator, where: tuple[str, ...], objective: str) -> None:
    """An error at ``where.objective`` unless ``objective`` is a registered criterion that can be minimised."""
    from studies.gait.criteria import objective_names

    if objective not in objective_names():
        raise loc.error(where, "objective", f"must be one of {', '.join(objective_names())}, got {objective!r}")


def study_values(loc: Locator, study: dict) -> dict[str, Any]:
    """The ``[study]`` table's values but ``reference`` (checked once the cases are known), as StudySpec fields."""
    no_unknown_keys(loc, STUDY, study, STUDY_KEYS)
    name = get(loc, STUDY, study, "name", str, required=True)
    if not NAME_PATTERN.match(name):
        raise loc.error(STUDY, "name", f"must be letters, digits, '_', '-' or '.', got {name!r}")
    gait = get(loc, STUDY, study, "gait", int, required=True)
    check_gait(loc, STUDY, gait)
    objective = get(loc, STUDY, study, "objective", str, default="torque")
    check_objective(loc, STUDY, objective)
    saving = get(loc, STUDY, study, "saving_criterion", str, default=objective)
    from studies.gait.criteria import criterion_names

    if saving not in (*criterion_names(), "objective"):
        raise loc.error(
            STUDY, "saving_criterion", f"must be one of {', '.join(criterion_names())} or objective, got {saving!r}"
        )
    from studies.gait.search import DEFAULT_STARTS

    starts = get(loc, STUDY, study, "starts", int, default=DEFAULT_STARTS)
    if starts < 1:
        raise loc.error(STUDY, "starts", f"must be ≥ 1, got {starts}")
    seed = get(loc, STUDY, study, "seed", int, default=0)
    if seed < 0:
        raise loc.error(STUDY, "seed", f"must be ≥ 0, got {seed}")
    return {
        "name": name,
        "gait": gait,
        "objective": objective,
        "saving_criterion": saving,
        "starts": starts,
        "seed": seed,
        "warm_start": get(loc, STUDY, study, "warm_start", bool, default=False),
        "warm_start_down": get(loc, STUDY, study, "warm_start_down", bool, default=False),
        "nesting_closure": get(loc, STUDY, study, "nesting_closure", bool, default=True),
        "title": get(loc, STUDY, study, "title", str, default=""),
    }


def reference_case(loc: Locator, study: dict, cases: dict) -> str:
    """``[study] reference``: the label of one of the cases."""
    reference = get(loc, STUDY, study, "reference", str, required=True)
    if reference not in cases:
        raise loc.error(STUDY, "reference", f"unknown case {reference!r}; the cases are {', '.join(cases)}")
    return reference


#: Two speeds closer than this (m/s) are the same speed: a study's units and table rows are keyed by speed.
SAME_SPEED = 1e-9


def speeds(loc: Locator, table: dict) -> tuple[float, ...]:
    """``[speeds]``: ``values = [...]`` or ``start``/``stop``/``step`` (stop included); ascending, positive, unique."""
    t = ("speeds",)
    no_unknown_keys(loc, t, table, SPEED_KEYS)
    if "values" in table:
        values = _listed_speeds(loc, t, table)
    elif {"start", "stop", "step"} <= set(table):
        start, stop, step = (get(loc, t, table, k, float) for k in ("start", "stop", "step"))
        if step <= 0:
            raise loc.error(t, "step", f"must be positive, got {step}")
        if stop < start:
            raise loc.error(t, "stop", f"stop {stop} is below start {start}: the bounds contradict")
        n = math.floor((stop - start) / step + 1e-9) + 1
        values = [round(start + i * step, 12) for i in range(n)]
    else:
        missing = sorted({"start", "stop", "step"} - set(table))
        raise loc.error(t, missing[0] if table else "values", "give values = [...] or start, stop and step")
    if not values:
        raise loc.error(t, "values", "the speed grid is empty")
    for v in values:
        if v <= 0:
            raise loc.error(t, "values", f"every speed must be positive (m/s), got {v}")
    ordered = sorted(values)
    if any(b - a <= SAME_SPEED for a, b in pairwise(ordered)):
        raise loc.error(t, "values", f"speeds repeat (equal within {SAME_SPEED:g} m/s): {values}")
    return tuple(ordered)


def _listed_speeds(loc: Locator, t: tuple[str, ...], table: dict) -> list[float]:
    extra = sorted(set(table) & {"start", "stop", "step"})
    if extra:
        raise loc.error(t, extra[0], "give either values or start/stop/step, not both")
    raw = table["values"]
    if not isinstance(raw, list):
        raise loc.error(t, "values", f"must be a list of speeds (m/s), got {raw!r}")
    values = []
    for v in raw:
        if not is_number(v) or not math.isfinite(v):
            raise loc.error(t, "values", f"every speed must be a finite number, got {v!r}")
        values.append(float(v))
    return values


def optimizer(loc: Locator, table: dict | None) -> dict[str, Any]:
    """``[optimizer]``: OptimizerSettings fields (:data:`OPTIMIZER_KEYS`), checked by OptimizerSettings itself."""
    if table is None:
        return {}
    t = ("optimizer",)
    no_unknown_keys(loc, t, table, set(OPTIMIZER_KEYS))
    out = {k: get(loc, t, table, k, OPTIMIZER_KEYS[k]) for k in table}
    from studies.gait.optimize import OptimizerSettings

    try:
        OptimizerSettings(**out)
    except ValueError as exc:
        key = next((k for k in out if k in str(exc)), next(iter(out)))
        raise loc.error(t, key, str(exc)) from None
    return out


def cosim(loc: Locator, table: dict | None) -> CosimSpec | None:
    """``[cosim]``: the actuator (a name of the registry or a path to an FMU, relative to the study file), per joint
    kind another one with its parameters and mode mapping (``[cosim.joints.<kind>]``), steps and h. Every FMU is
    checked against the common interface, and every parameter against its FMU, here, before anything runs."""
    if table is None:
        return None
    t = ("cosim",)
    no_unknown_keys(loc, t, table, COSIM_KEYS)
    actuator = _actuator(loc, t, "actuator", get(loc, t, table, "actuator", str, required=True))
    steps = get(loc, t, table, "steps", int, default=4)
    if steps < 1:
        raise loc.error(t, "steps", f"must be ≥ 1, got {steps}")
    h = get(loc, t, table, "h", float, default=1e-3)
    if not 1e-5 <= h <= 1e-2:
        raise loc.error(t, "h", f"must lie in [1e-5, 1e-2] s, got {h}")
    joints = table.get("joints", {})
    if not isinstance(joints, dict):
        raise loc.error(t, "joints", f'must be a table {{ knee = "ieha" }} or [cosim.joints.knee], got {joints!r}')
    params = dict(_fmu_parameters(loc, t, table.get("parameters", {})))
    choices: dict[str, str] = {}
    modes: dict[str, tuple[tuple[str, int], ...]] = {}
    for kind, entry in joints.items():
        if kind not in JOINT_KINDS:
            raise loc.error(t, "joints", f"joint kinds are {', '.join(JOINT_KINDS)}; got {kind!r}")
        choice, own, mapping = _joint_entry(loc, kind, entry)
        if choice is not None:
            choices[kind] = choice
        if own:
            if kind in params:
                raise loc.error(("cosim", "joints", kind), "parameters", f"{kind}: also set in [cosim] parameters")
            params[kind] = own
        if mapping:
            modes[kind] = mapping
    spec = CosimSpec(
        actuator,
        steps,
        h,
        tuple(sorted(choices.items())),
        tuple(sorted(params.items())),
        tuple(sorted(modes.items())),
        sizing=_sizing(loc, t, table, "ieha" in {actuator, *choices.values()}),
        also_every_joint=_also_every_joint(loc, t, table, actuator, choices),
        rocking_landing=get(loc, t, table, "rocking_landing", bool, default=False),
    )
    _check_fmus(loc, spec, joints)
    return spec


def _also_every_joint(loc: Locator, t: tuple[str, ...], table: dict, actuator: str, choices: dict[str, str]) -> bool:
    """``[cosim] also_every_joint``: a second walk of each optimum with ``actuator`` at all six joints; it needs
    ``joints`` that put another actuator somewhere (else the walk already is that one), and an FMU to walk."""
    also = get(loc, t, table, "also_every_joint", bool, default=False)
    if also and not any(choice != actuator for choice in choices.values()):
        raise loc.error(t, "also_every_joint", f"the walk already drives every joint with {actuator!r} (no joints)")
    if also and actuator == "ideal":
        raise loc.error(
            t, "also_every_joint", "the ideal actuator at every joint is already each stopped walk's diagnosis"
        )
    return also


def _sizing(loc: Locator, t: tuple[str, ...], table: dict, ieha: bool) -> str:
    """``[cosim] sizing``: ``"gait"`` sizes every IEHA joint from the walked optimum (``cosim.sizing_from_gait``), the
    default of a study that walks an IEHA (issue #27: the thesis' premise, model.md §6, is a motor sized for its gait);
    ``"table"`` keeps Table 3.2's presets, the default otherwise (only IEHAs are sized)."""
    from cosim.settings import SIZINGS

    sizing = get(loc, t, table, "sizing", str, default="gait" if ieha else "table")
    if sizing not in SIZINGS:
        raise loc.error(t, "sizing", f"must be one of {', '.join(SIZINGS)}, got {sizing!r}")
    if sizing == "gait" and not ieha:
        raise loc.error(t, "sizing", "'gait' sizes IEHA joints only, and this [cosim] drives none with one")
    return sizing


#: The keys of a ``[cosim.joints.<kind>]`` table.
JOINT_TABLE_KEYS = {"fmu", "parameters", "storage_mode", "held_mode"}


def _actuator(loc: Locator, where: tuple[str, ...], key: str, value: str) -> str:
    """A name of the actuator registry (:data:`cosim.actuators.ACTUATORS`) as it is, any other value as the absolute
    path of an existing ``.fmu`` file, relative to the study file's folder."""
    from cosim.actuators import ACTUATOR_NAMES, ActuatorError, resolve_actuator

    if value in ACTUATOR_NAMES:
        return value
    try:
        path = resolve_actuator(value, base=loc.path.parent)
    except ActuatorError as exc:
        raise loc.error(where, key, str(exc)) from None
    assert path is not None  # only the ideal built-in resolves to None, and it is a name
    return str(path.resolve())


def _joint_entry(
    loc: Locator, kind: str, entry: object
) -> tuple[str | None, tuple[tuple[str, float], ...], tuple[tuple[str, int], ...]]:
    """One joint kind of ``[cosim] joints``: a name or path (``knee = "ieha"``), or a table ``[cosim.joints.knee]``
    with ``fmu``, ``parameters``, ``storage_mode`` and ``held_mode`` (each optional): (actuator, parameters, modes)."""
    t = ("cosim", "joints", kind)
    if isinstance(entry, str):
        return _actuator(loc, ("cosim",), "joints", entry), (), ()
    if not isinstance(entry, dict):
        problem = f"{kind}: must be an actuator or a table [cosim.joints.{kind}], got {entry!r}"
        raise loc.error(("cosim",), "joints", problem)
    no_unknown_keys(loc, t, entry, JOINT_TABLE_KEYS)
    fmu = get(loc, t, entry, "fmu", str)
    choice = None if fmu is None else _actuator(loc, t, "fmu", fmu)
    raw = entry.get("parameters", {})
    if not isinstance(raw, dict) or not all(is_number(v) for v in raw.values()):
        raise loc.error(t, "parameters", f"must be a table of numbers {{ name = value }}, got {raw!r}")
    params = tuple(sorted((k, float(v)) for k, v in raw.items()))
    modes = []
    for mode in ("storage", "held"):
        code = get(loc, t, entry, f"{mode}_mode", int)
        if code is not None:
            if code < 0:
                raise loc.error(t, f"{mode}_mode", f"must be an FMU mode input ≥ 0, got {code}")
            modes.append((mode, code))
    return choice, params, tuple(modes)


def _check_fmus(loc: Locator, spec: CosimSpec, joints: dict) -> None:
    """Each joint kind's FMU against the common interface and its parameters against the FMU
    (:func:`cosim.fmu_check.check_actuator_spec`); a named FMU not built yet is left to the walk's own error."""
    from cosim.fmu_check import FMUCheckError, check_actuator_spec

    actuator = spec.actuator_spec()
    for kind in JOINT_KINDS:
        try:
            check_actuator_spec(actuator, kinds=(kind,), skip_unbuilt=True)
        except FMUCheckError as exc:
            entry = joints.get(kind)
            if isinstance(entry, dict):
                key = "fmu" if "fmu" in entry and "parameters" not in str(exc) else "parameters"
                raise loc.error(("cosim", "joints", kind), key, str(exc)) from None
            key = "joints" if kind in joints else "parameters" if "no parameter" in str(exc) else "actuator"
            raise loc.error(("cosim",), key, str(exc)) from None


def _fmu_parameters(loc: Locator, t: tuple[str, ...], raw: object) -> FmuParameters:
    """``[cosim] parameters``: per joint kind, a table of FMU parameter values."""
    if not isinstance(raw, dict):
        raise loc.error(t, "parameters", f"must be a table {{ knee = {{ name = value }} }}, got {raw!r}")
    params: list[tuple[str, tuple[tuple[str, float], ...]]] = []
    for kind, values in sorted(raw.items()):
        if kind not in JOINT_KINDS:
            raise loc.error(t, "parameters", f"joint kinds are {', '.join(JOINT_KINDS)}; got {kind!r}")
        if not isinstance(values, dict) or not all(is_number(v) for v in values.values()):
            raise loc.error(t, "parameters", f"{kind}: must be a table of numbers, got {values!r}")
        params.append((kind, tuple(sorted((k, float(v)) for k, v in values.items()))))
    return tuple(params)


def k_sweep(
    loc: Locator, table: dict | None, gait: int, cases: dict, reference: str, grid: tuple[float, ...]
) -> KSweepSpec | None:
    """``[k_sweep]`` (gaits with spring modes): a case-A case, speeds on the grid, joints, modes and stiffnesses."""
    if table is None:
        return None
    t = ("k_sweep",)
    no_unknown_keys(loc, t, table, K_SWEEP_KEYS)
    from studies.gait.gaits import GAITS

    if not GAITS[gait].spring_modes:
        problem = f"the K sweep of the activation modes exists only for gait {gaits_with_spring_modes()}"
        raise loc.error(t, None, f"{problem} (this is gait {gait})")
    label = get(loc, t, table, "case", str, default=reference)
    if label not in cases:
        raise loc.error(t, "case", f"unknown case {label!r}; the cases are {', '.join(cases)}")
    if cases[label].case != "A":
        raise loc.error(t, "case", f"case {label!r} is {cases[label].case}: the sweep re-evaluates a case-A optimum")
    at = [float(v) for v in _listed(loc, t, table, "speeds", (int, float), [])]
    for v in at:
        on_grid(loc, t, "speeds", v, grid)
    joints = _listed(loc, t, table, "joints", str, list(JOINT_KINDS))
    for j in joints:
        if j not in JOINT_KINDS:
            raise loc.error(t, "joints", f"must be among {', '.join(JOINT_KINDS)}, got {j!r}")
    modes = _listed(loc, t, table, "modes", int, list(SPRING_MODES))
    for m in modes:
        if m not in SPRING_MODES:
            raise loc.error(t, "modes", f"must be among 1–6, got {m}")
    ks = [float(k) for k in _listed(loc, t, table, "stiffnesses", (int, float), [])]
    if any(not math.isfinite(k) or k < 0 for k in ks):
        raise loc.error(t, "stiffnesses", f"every K must be finite and ≥ 0 (N·m/rad), got {ks}")
    return KSweepSpec(label, tuple(at), tuple(joints), tuple(int(m) for m in modes), tuple(ks))


def _listed(loc: Locator, t: tuple[str, ...], table: dict, key: str, kind: type | tuple, default: list) -> list:
    """``table[key]``: a non-empty list of strings (``kind`` str) or of numbers of ``kind``."""
    raw = table.get(key, default)
    if not isinstance(raw, list) or not raw:
        raise loc.error(t, key, f"must be a non-empty list, got {raw!r}")
    for v in raw:
        ok = isinstance(v, str) if kind is str else not isinstance(v, bool) and isinstance(v, kind)
        if not ok:
            raise loc.error(t, key, f"every entry must be {'a string' if kind is str else 'a number'}, got {v!r}")
    return raw


def reduced(loc: Locator, table: dict | None, grid: tuple[float, ...]) -> dict[str, Any]:
    """``[reduced]``: the reduced variant's speeds (on the grid), walking steps and optimiser values, as the
    StudySpec fields ``reduced_*`` (none when the table is absent)."""
    if table is None:
        return {}
    t = ("reduced",)
    no_unknown_keys(loc, t, table, REDUCED_KEYS)
    raw = table.get("speeds")
    if not isinstance(raw, list) or not raw or not all(is_number(v) for v in raw):
        raise loc.error(t, "speeds", f"must be a non-empty list of speeds (m/s), got {raw!r}")
    for v in raw:
        on_grid(loc, t, "speeds", v, grid)
    steps = get(loc, t, table, "steps", int, default=2)
    if steps < 1:
        raise loc.error(t, "steps", f"must be ≥ 1, got {steps}")
    return {
        "reduced_speeds": tuple(sorted(_nearest(grid, v) for v in raw)),
        "reduced_steps": steps,
        "reduced_n_grid": _reduced_optimizer_value(loc, t, table, "n_grid"),
        "reduced_grid_refinements": _reduced_optimizer_value(loc, t, table, "grid_refinements"),
    }


def _nearest(grid: tuple[float, ...], value: float) -> float:
    """The speed of ``grid`` nearest ``value``."""
    return min(grid, key=lambda s: abs(s - value))


def _reduced_optimizer_value(loc: Locator, where: tuple, table: dict, key: str) -> int | None:
    """An OptimizerSettings field of the ``[reduced]`` table (``n_grid``, ``grid_refinements``), or None where it is
    not given; a value the optimiser refuses is an error that names the key."""
    value = get(loc, where, table, key, int, default=None)
    if value is not None:
        from studies.gait.optimize import OptimizerSettings

        try:
            OptimizerSettings(**{key: value})
        except ValueError as exc:
            raise loc.error(where, key, str(exc)) from None
    return value


def stick_speed(loc: Locator, table: dict | None, grid: tuple[float, ...]) -> float | None:
    """``[report] stick_speed``: the speed of the stick, joint and reaction figures (on the grid), or None."""
    if table is None:
        return None
    no_unknown_keys(loc, ("report",), table, REPORT_KEYS)
    value = get(loc, ("report",), table, "stick_speed", float, default=None)
    if value is not None:
        on_grid(loc, ("report",), "stick_speed", value, grid)
    return value
