"""A unit's payload (the worker's JSON-able input) and its store key (:class:`~studies.study.store.UnitKey`).

The key's hash covers the whole payload, so a changed input invalidates exactly the units it changes. Bumping
:data:`UNIT_FORMAT` or :data:`COSIM_FORMAT` invalidates every stored optimisation or every stored walk.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import asdict
from typing import Any

from .planning import SEARCH, Unit
from .spec import StudySpec
from .store import COSIM_START, RESEED_START, UnitKey, UnitRecord, settings_hash

#: The meaning of an optimisation unit's inputs; bumping it recomputes every stored optimisation.
UNIT_FORMAT = 2
#: The meaning of a walk (the co-simulation's master and FMUs); bumping it re-runs every stored walk.
COSIM_FORMAT = 34

#: What varies between the units of one problem structure: not part of :func:`structure_of`.
_PER_UNIT = frozenset({"speed", "start", "x0", "x0_named", "optimum", "result"})


def _added_settings() -> dict[str, object]:
    # studies.study.runner.ADDED_SETTINGS, looked up at each call so that a value set there takes effect (imported
    # here, not at the top: the runner imports this module).
    from . import runner

    return runner.ADDED_SETTINGS


def settings_payload(settings: Any) -> dict:
    """A unit's optimiser settings as stored in its key: ``asdict``, without the fields of
    :data:`studies.study.runner.ADDED_SETTINGS` at their old-behaviour value (the worker rebuilds them from the
    defaults)."""
    out = asdict(settings)
    for name, value in _added_settings().items():
        if out.get(name) == value:
            del out[name]
    return out


def settings_for(spec: StudySpec, single_point: bool = False, reseed: bool = False) -> Any:
    """The :class:`OptimizerSettings` of one unit: the study's optimiser table, its starts and seed; a unit from one
    given point (a warm start, a case start, a re-seed) is one local solve, without hops. A re-seed refines its grid
    once at least (``grid_refinements``): it starts from another case's optimum, often feasible here, and a solve
    that converges on the optimisation grid but dips between its points must not lose it."""
    from studies.gait.optimize import OptimizerSettings

    settings = OptimizerSettings(**{"starts": spec.starts, "seed": spec.seed, **spec.optimizer})
    if single_point:
        settings = dataclasses.replace(settings, starts=1, hops=0)
    if reseed:
        settings = dataclasses.replace(settings, grid_refinements=max(1, settings.grid_refinements))
    return settings


def unit_payload(
    spec: StudySpec, unit: Unit, knee_angle: float | None, x0: list[float] | None, x0_named: dict | None = None
) -> tuple[dict, UnitKey]:
    """The worker's input for ``unit`` (JSON-able) and its store key; ``x0_named``: a case start's or a re-seed's
    source optimum (``{"case", "digest", "parameters", "knee_angle"}``), in the payload only when given."""
    case = spec.cases[unit.case]
    options = case.options(knee_angle=knee_angle)
    settings = settings_for(spec, single_point=unit.start != SEARCH, reseed=unit.start == RESEED_START)
    payload = {
        "format": UNIT_FORMAT,
        "gait": case.gait,
        "speed": unit.speed,
        "case_options": asdict(options),
        "objective": case.objective,
        "settings": settings_payload(settings),
        "start": unit.start,
        "x0": x0,
    }
    if x0_named is not None:
        payload["x0_named"] = x0_named
    key = UnitKey(spec.name, unit.case, unit.speed, unit.start, settings_hash(payload))
    return payload, key


def cosim_payload(spec: StudySpec, unit: Unit, best: UnitRecord) -> tuple[dict, UnitKey]:
    """The co-simulation worker's input (the walked optimum itself travels along as ``optimum``) and its key.

    The hash covers the optimum (its unit's digest and start), the walk's settings and the actuators' build
    (:func:`cosim.actuators.build_digest`: the FMUs' content and presets), so a new optimum, another actuator,
    step count or h, or an FMU rebuilt from changed sources re-runs exactly that walk.
    """
    from cosim.actuators import build_digest

    assert spec.cosim is not None
    case = spec.cases[unit.case]
    payload = {
        "format": COSIM_FORMAT,
        "kind": "cosim",
        "optimum": {"start": best.key.start, "digest": best.key.digest},
        "actuator": spec.cosim.actuator,
        "steps": spec.cosim.steps,
        "h": spec.cosim.h,
        "storage": case.stores_energy,
    }
    if spec.cosim.joints:  # only when set: a walk without per-joint actuators has no such key
        payload["joints"] = dict(spec.cosim.joints)
    if spec.cosim.parameters:  # likewise: FMU parameters over the presets, per joint kind
        payload["parameters"] = {kind: dict(values) for kind, values in spec.cosim.parameters}
    if spec.cosim.modes:  # likewise: the FMU mode input of a working mode, per joint kind
        payload["modes"] = {kind: dict(values) for kind, values in spec.cosim.modes}
    if spec.cosim.sizing != "table":  # likewise: the IEHAs sized from the walked gait (cosim.sizing_from_gait)
        payload["sizing"] = spec.cosim.sizing
    if spec.cosim.also_every_joint:  # likewise: a second walk with the actuator at every joint (every_joint)
        payload["also_every_joint"] = True
    if spec.cosim.rocking_landing:  # likewise: a foot landing on one end rocks flat (CoSimSettings.rocking_landing)
        payload["rocking_landing"] = True
    payload["build"] = build_digest([spec.cosim.actuator, *dict(spec.cosim.joints or ()).values()])
    key = UnitKey(spec.name, unit.case, unit.speed, COSIM_START, settings_hash(payload))
    return payload, key


def structure_of(payload: dict) -> str:
    """A cheap proxy of the problem structure of a unit's payload (the optimiser's ``_structure_key``).

    An optimisation's structure is everything in its payload but the speed (traced), start and initial
    point: its gait, case options, objective and settings. All of a study's units share its settings,
    so within a study this is 1:1 with ``_structure_key``. A walk's is its actuator and walk settings.
    """
    return json.dumps({k: v for k, v in payload.items() if k not in _PER_UNIT}, sort_keys=True, default=repr)
