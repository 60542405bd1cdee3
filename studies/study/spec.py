"""Study files: the TOML schema, :func:`load_study` and :func:`parse_study`.

A study file (read with :mod:`tomllib`) names its gait, its cases, the speed grid, the
objective, the starts and seed, an optional co-simulation and the reference case::

    [study]
    name = "tiny"            # required; names the results store
    title = "..."            # optional: the report's heading
    gait = 2                 # a registered gait (studies.gait.gaits.GAITS: 1, 2, 3)
    objective = "torque"     # a criterion that can be minimised (studies.gait.criteria.objective_names: torque,
                             # energy, hydraulic, storage); a case may override it
    reference = "A"          # the case that savings are computed against, at the same speed
    saving_criterion = "torque"  # optional: any registered criterion; defaults to the objective; "objective":
                                 # each case's own
    starts = 32              # optional: starts of each (case, speed)'s search (the default guess + a space-filling
                             # design, then basin hopping; studies.gait.optimize.OptimizerSettings); default 32
    seed = 0                 # seed of the design and the hops
    warm_start = false       # one more start at each speed from the best optimum at the previous one
    warm_start_down = false  # and one more start at each speed from the best optimum at the next one
    nesting_closure = true   # re-seed every case from the other cases' optima until no case is dearer than a
                             # case it contains (studies.study.nesting); default true

    [speeds]                 # either values = [...] or start/stop/step (stop included)
    values = [0.4, 0.5]

    [optimizer]              # optional: OptimizerSettings fields (hops, n_grid, max_iterations, ftol, ...)
    n_grid = 21

    [cases.A]                # one table per case; the table name is the case's label
    case = "A"               # the thesis case code, one of its gait's (studies.gait.gaits.GAITS[gait].cases)

    [cases.C2]
    case = "C2"
    knee_angle_from = "C1"   # β fixed at the mean β of case C1's optima (or knee_angle = 10.0 in degrees)
    start_from = "C1"        # optional: one more start at each speed from case C1's best optimum there

    [cases.gait1-A]
    case = "A"
    gait = 1                 # a case may walk another gait than the study's (comparison of gaits)

    [cosim]                  # optional: walk each (case, speed)'s best optimum in co-simulation
    actuator = "ieha"        # a named actuator (cosim.actuators.ACTUATORS: ideal, ieha, electric) or a path to
                             # an FMU with the common interface, relative to this file
    joints = { ankle = "electric" }   # optional: another actuator for a joint kind (ankle, knee, hip), or a table:
    parameters = { knee = { tau_direction = 0.1 } }   # optional: FMU parameters over the presets, per joint kind
    steps = 4                # walking steps
    h = 1e-3                 # communication step (s)
    sizing = "gait"          # optional: IEHAs sized from each optimum ("gait", the default with an IEHA) or "table"
    also_every_joint = true  # optional: walk each optimum again with `actuator` at all six joints (needs `joints`)
    rocking_landing = true   # optional: a swing foot landing on its toe or heel is held there and rocks flat (off)

    [cosim.joints.knee]      # optional, per joint kind: its FMU (a name or path), parameters and mode mapping
    fmu = "drives/Knee.fmu"  # optional: another actuator for this joint kind
    parameters = { i_max = 40.0 }     # optional: FMU parameters (each checked against the FMU when the file is read)
    storage_mode = 1         # optional: the FMU's mode input in the storage working mode (default 1)
    held_mode = 1            # optional: ... in the held one (default 1; 0 for the IEHA)

    [reduced]                # optional: the variant `hydroid study run FILE --reduced` runs (CI)
    speeds = [0.4, 0.5]      # a subset of the grid (2 speeds); the variant has 1 start and no hops
    steps = 2                # co-simulated steps of the variant
    n_grid = 21              # optional: a coarser optimisation grid for the variant
    grid_refinements = 0     # optional: the variant's grid refinement (OptimizerSettings), for CI time

    [report]                 # optional
    stick_speed = 0.5        # the speed of the stick, joint and reaction figures (default: the middle one)

    [k_sweep]                # gaits with spring modes (gait 3) only: the preliminary study of §5.5 on the basic
                             # optimum
    case = "A"               # the label of a case-A case (default: the reference)
    speeds = [0.8, 1.2, 1.6] # on the speed grid
    joints = ["ankle", "knee", "hip"]
    modes = [1, 2, 3, 4, 5, 6]
    stiffnesses = [0.0, 50.0, 100.0]   # K (N·m/rad)

Every error is one :class:`ValueError` naming the file, the line of the key, the key and the problem. The
dataclasses are in :mod:`~studies.study.spec_types`, the validation of each table in
:mod:`~studies.study.spec_tables` and :mod:`~studies.study.spec_cases`.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

from . import spec_tables as tables
from .spec_cases import CASE_KEYS, cases
from .spec_reader import NAME_PATTERN, Locator, no_unknown_keys, required_table, sub_table
from .spec_tables import (
    COSIM_KEYS,
    K_SWEEP_KEYS,
    OPTIMIZER_KEYS,
    REDUCED_KEYS,
    REPORT_KEYS,
    SPEED_KEYS,
    SPRING_MODES,
    STUDY_KEYS,
    TOP_KEYS,
)
from .spec_types import CaseSpec, CosimSpec, KSweepSpec, StudySpec, resolution_order

__all__ = [
    "CASE_KEYS",
    "COSIM_KEYS",
    "K_SWEEP_KEYS",
    "NAME_PATTERN",
    "OPTIMIZER_KEYS",
    "REDUCED_KEYS",
    "REPORT_KEYS",
    "SPEED_KEYS",
    "SPRING_MODES",
    "STUDY_KEYS",
    "TOP_KEYS",
    "CaseSpec",
    "CosimSpec",
    "KSweepSpec",
    "Locator",
    "StudySpec",
    "load_study",
    "parse_study",
    "resolution_order",
]


def load_study(path: str | Path) -> StudySpec:
    """Read and validate a study file; raises one :class:`ValueError` naming file, line, key and problem."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such study file")
    text = path.read_text(encoding="utf-8")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not valid TOML: {exc}") from None
    return parse_study(data, path, text)


def parse_study(data: dict, path: Path, text: str) -> StudySpec:
    """Validate the parsed TOML ``data`` of ``path`` (``text`` locates the keys), table by table in file order."""
    loc = Locator(path, text)
    no_unknown_keys(loc, (), data, TOP_KEYS)
    study = required_table(loc, data, "study")
    values = tables.study_values(loc, study)
    speeds = tables.speeds(loc, required_table(loc, data, "speeds"))
    optimizer = tables.optimizer(loc, sub_table(loc, data, "optimizer"))
    all_cases = cases(loc, required_table(loc, data, "cases"), values["gait"], values["objective"])
    reference = tables.reference_case(loc, study, all_cases)
    cosim = tables.cosim(loc, sub_table(loc, data, "cosim"))
    k_sweep = tables.k_sweep(loc, sub_table(loc, data, "k_sweep"), values["gait"], all_cases, reference, speeds)
    reduced = tables.reduced(loc, sub_table(loc, data, "reduced"), speeds)
    stick_speed = tables.stick_speed(loc, sub_table(loc, data, "report"), speeds)
    return StudySpec(
        path=path,
        **values,
        reference=reference,
        speeds=speeds,
        cases=all_cases,
        optimizer=optimizer,
        cosim=cosim,
        k_sweep=k_sweep,
        stick_speed=stick_speed,
        **reduced,
        text=text,
    )
