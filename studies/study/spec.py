"""Study files: a TOML schema, its validation and the resolution order of derived cases.

A study file (read with :mod:`tomllib`) names its gait, its cases, the speed grid, the
objective, the starts and seed, an optional co-simulation and the reference case::

    [study]
    name = "tiny"            # required; names the results store
    gait = 2                 # 1, 2 or 3
    objective = "torque"     # torque | energy | hydraulic | storage (a case may override it)
    reference = "A"          # the case that savings are computed against, at the same speed
    saving_criterion = "torque"  # optional; defaults to the objective; "objective": each case's own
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
    case = "A"               # the thesis case code (studies.gait.cases.CASES)

    [cases.C2]
    case = "C2"
    knee_angle_from = "C1"   # β fixed at the mean β of case C1's optima (or knee_angle = 10.0 in degrees)
    start_from = "C1"        # optional: one more start at each speed from case C1's best optimum there

    [cases.gait1-A]
    case = "A"
    gait = 1                 # a case may walk another gait than the study's (comparison of gaits)

    [cosim]                  # optional: walk each (case, speed)'s best optimum in co-simulation
    actuator = "ieha"        # ieha | electric | ideal
    joints = { ankle = "electric" }   # optional: another actuator for a joint kind (ankle, knee, hip)
    steps = 4                # walking steps
    h = 1e-3                 # communication step (s)

    [reduced]                # optional: the variant `hydroid study run FILE --reduced` runs (CI)
    speeds = [0.4, 0.5]      # a subset of the grid (2 speeds); the variant has 1 start and no hops
    steps = 2                # co-simulated steps of the variant
    n_grid = 21              # optional: a coarser optimisation grid for the variant
    grid_refinements = 0     # optional: the variant's grid refinement (OptimizerSettings), for CI time

    [k_sweep]                # gait 3 only: the preliminary study of §5.5 on the basic optimum
    case = "A"               # the label of a case-A case (default: the reference)
    speeds = [0.8, 1.2, 1.6] # on the speed grid
    joints = ["ankle", "knee", "hip"]
    modes = [1, 2, 3, 4, 5, 6]
    stiffnesses = [0.0, 50.0, 100.0]   # K (N·m/rad)

Every error is one :class:`ValueError` naming the file, the line of the key, the key and the problem.
"""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from studies.gait.cases import JOINTS as JOINT_KINDS

OBJECTIVES: tuple[str, ...] = ("torque", "energy", "hydraulic", "storage")
CRITERIA: tuple[str, ...] = (
    "torque",
    "energy",
    "hydraulic",
    "storage",
    "hydraulic_physical",
    "storage_physical",
    "cost_of_transport",
)
GAITS: tuple[int, ...] = (1, 2, 3)
ACTUATORS: tuple[str, ...] = ("ieha", "electric", "ideal")
#: Spring activation modes of gait 3 (thesis §5.5), accepted in a case only with gait 3.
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
COSIM_KEYS = {"actuator", "steps", "h", "joints", "parameters"}
K_SWEEP_KEYS = {"case", "speeds", "joints", "modes", "stiffnesses"}
REDUCED_KEYS = {"speeds", "steps", "n_grid", "grid_refinements"}
TOP_KEYS = {"study", "speeds", "optimizer", "cases", "cosim", "k_sweep", "report", "reduced"}
REPORT_KEYS = {"stick_speed"}
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


@dataclass(frozen=True)
class CaseSpec:
    """One case of a study: the optimiser's options, and where a derived value comes from.

    Attributes:
        label: the table name under ``[cases]`` (unique in the study).
        case: the thesis case code (A, B1, B2, C1, C2, D).
        joint, stiffness, k_max: spring options (``stiffness`` None: K optimised).
        knee_angle: fixed lock angle β in radians (the file gives degrees), or None.
        knee_angle_from: label of the case whose optima's mean β fixes this case's β.
        start_from: label of a case whose best optimum at each speed is one more start of this case there (a
            nested case: a spring case from the case without it, K = 0, where that optimum is feasible as it is).
        objective: the case's objective (the study's unless overridden).
        mode: gait-3 spring activation mode, or None.
        description: free text for the report.
        gait: the case's gait (the study's unless overridden: a comparison of gaits).
    """

    label: str
    case: str
    joint: str | None = None
    stiffness: float | None = None
    k_max: float | None = None
    knee_angle: float | None = None
    knee_angle_from: str | None = None
    start_from: str | None = None
    objective: str = "torque"
    mode: int | None = None
    description: str = ""
    gait: int = 2

    @property
    def knee_locked(self) -> bool:
        """The case locks the stance knee (C1, C2, D): it has a β."""
        return self.case in ("C1", "C2", "D")

    def options(self, knee_angle: float | None = None) -> Any:
        """The :class:`studies.gait.cases.CaseOptions`, with a derived β when given."""
        from studies.gait.cases import DEFAULT_K_MAX, CaseOptions

        return CaseOptions(
            case=self.case,
            joint=self.joint,
            stiffness=self.stiffness,
            k_max=self.k_max if self.k_max is not None else DEFAULT_K_MAX,
            knee_angle=knee_angle if knee_angle is not None else self.knee_angle,
            mode=self.mode,
        )

    @property
    def stores_energy(self) -> bool:
        """Chapter 7: a locked stance knee stores energy in its IEHA when the case optimises C_s."""
        return self.knee_locked and self.objective == "storage"


@dataclass(frozen=True)
class CosimSpec:
    """The optional co-simulation of each (case, speed)'s best optimum (issue #7).

    Attributes:
        actuator: ``"ieha"``, ``"electric"`` or ``"ideal"`` (one instance per physical joint).
        steps: walking steps from the optimised periodic state.
        h: the communication step (s).
        joints: per joint kind (``ankle``, ``knee``, ``hip``), another actuator than ``actuator``.
        parameters: per joint kind, FMU parameter values set after the presets (``cosim.ActuatorSpec``), e.g.
            ``{ knee = { tau_direction = 0.1 } }``.
    """

    actuator: str
    steps: int
    h: float = 1e-3
    joints: tuple[tuple[str, str], ...] = ()
    parameters: tuple[tuple[str, tuple[tuple[str, float], ...]], ...] = ()

    @property
    def label(self) -> str:
        """``ieha`` or e.g. ``ieha, ankle: electric, knee tau_direction = 0.1``."""
        params = [f"{kind} {name} = {value:g}" for kind, values in self.parameters for name, value in values]
        return ", ".join([self.actuator, *(f"{kind}: {name}" for kind, name in self.joints), *params])

    def actuator_spec(self):  # -> cosim.ActuatorSpec (imported here: the spec module stays light)
        """The walk's :class:`cosim.ActuatorSpec`: the actuator, its per-joint choices and FMU parameters."""
        from cosim import ActuatorSpec

        return ActuatorSpec(
            self.actuator,
            joints=dict(self.joints) or None,
            parameters={kind: dict(values) for kind, values in self.parameters} or None,
        )


@dataclass(frozen=True)
class KSweepSpec:
    """Gait 3's preliminary study (§5.5): the basic optimum re-evaluated with springs, K swept, not re-optimised."""

    case: str
    speeds: tuple[float, ...]
    joints: tuple[str, ...]
    modes: tuple[int, ...]
    stiffnesses: tuple[float, ...]


@dataclass(frozen=True)
class StudySpec:
    """A validated study file."""

    path: Path
    name: str
    gait: int
    objective: str
    reference: str
    saving_criterion: str
    starts: int
    seed: int
    warm_start: bool
    speeds: tuple[float, ...]
    cases: dict[str, CaseSpec]
    optimizer: dict[str, Any] = field(default_factory=dict)
    cosim: CosimSpec | None = None
    k_sweep: KSweepSpec | None = None
    stick_speed: float | None = None
    title: str = ""
    reduced_speeds: tuple[float, ...] | None = None
    reduced_steps: int = 2
    reduced_n_grid: int | None = None
    reduced_grid_refinements: int | None = None
    variant: str = "full"
    warm_start_down: bool = False
    nesting_closure: bool = True

    def reduced(self) -> StudySpec:
        """The study's reduced variant (``[reduced]``): its speeds, one start, no hops and no warm start, fewer
        walking steps, optionally a coarser grid; named ``<name>-reduced`` so that its results never mix
        with the full study's. The nesting closure stays (one local solve per re-seed)."""
        if self.reduced_speeds is None:
            raise ValueError(f"{self.path}: no [reduced] table: the study has no reduced variant")
        speeds = self.reduced_speeds
        cosim = dataclasses.replace(self.cosim, steps=self.reduced_steps) if self.cosim is not None else None
        sweep = self.k_sweep
        if sweep is not None:
            kept = tuple(v for v in sweep.speeds if any(math.isclose(v, s) for s in speeds)) or speeds[:1]
            sweep = dataclasses.replace(sweep, speeds=kept)
        stick = self.stick_speed if self.stick_speed in speeds else None
        return dataclasses.replace(
            self,
            name=f"{self.name}-reduced",
            speeds=speeds,
            starts=1,
            warm_start=False,
            warm_start_down=False,
            optimizer={
                **self.optimizer,
                "hops": 0,
                **({"n_grid": self.reduced_n_grid} if self.reduced_n_grid else {}),
                **(
                    {"grid_refinements": self.reduced_grid_refinements}
                    if self.reduced_grid_refinements is not None
                    else {}
                ),
            },
            cosim=cosim,
            k_sweep=sweep,
            stick_speed=stick,
            reduced_speeds=None,
            variant="reduced",
        )

    def order(self) -> list[str]:
        """Case labels in an order where every case comes after the cases it derives from."""
        return _resolution_order(self.cases)


class _Locator:
    """Finds the line of a key in the TOML text (tomllib gives no positions for semantic errors)."""

    _HEADER = re.compile(r"^\s*\[\[?\s*([^\]]+?)\s*\]\]?\s*(#.*)?$")

    def __init__(self, path: Path, text: str) -> None:
        self.path = path
        self.lines = text.splitlines()
        self.headers: list[tuple[int, tuple[str, ...]]] = []
        for i, line in enumerate(self.lines, start=1):
            m = self._HEADER.match(line)
            if m:
                parts = tuple(p.strip().strip('"').strip("'") for p in m.group(1).split("."))
                self.headers.append((i, parts))

    def line(self, table: tuple[str, ...], key: str | None = None) -> int | None:
        """Line of ``key`` inside ``[table]`` (or of the header when key is None); None when not found."""
        for k, (start, parts) in enumerate(self.headers):
            if parts != table:
                continue
            if key is None:
                return start
            end = self.headers[k + 1][0] if k + 1 < len(self.headers) else len(self.lines) + 1
            pattern = re.compile(rf"^\s*[\"']?{re.escape(key)}[\"']?\s*=")
            for i in range(start + 1, end):
                if pattern.match(self.lines[i - 1]):
                    return i
            return start
        # A key given as a dotted key or an inline table: the first line that names it.
        if key is not None:
            pattern = re.compile(rf"(^|[\s{{,.]){re.escape(key)}\s*=")
            for i, line in enumerate(self.lines, start=1):
                if pattern.search(line):
                    return i
        return None

    def error(self, table: tuple[str, ...], key: str | None, problem: str) -> ValueError:
        line = self.line(table, key)
        where = f"{self.path}:{line}" if line is not None else f"{self.path}"
        name = ".".join((*table, key) if key else table) or "(top level)"
        return ValueError(f"{where}: {name}: {problem}")


def _reduced_optimizer_value(loc: object, where: tuple, table: dict, key: str) -> int | None:
    """An OptimizerSettings field of the ``[reduced]`` table (``n_grid``, ``grid_refinements``), or None where it is
    not given; a value the optimiser refuses is an error that names the key."""
    value = _get(loc, where, table, key, int, default=None)
    if value is not None:
        from studies.gait.optimize import OptimizerSettings

        try:
            OptimizerSettings(**{key: value})
        except ValueError as exc:
            raise loc.error(where, key, str(exc)) from None
    return value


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
    """Validate the parsed TOML ``data`` of ``path`` (``text`` locates the keys)."""
    loc = _Locator(path, text)
    _unknown(loc, (), data, TOP_KEYS)
    study = _table(loc, data, "study", required=True)
    _unknown(loc, ("study",), study, STUDY_KEYS)

    name = _get(loc, ("study",), study, "name", str, required=True)
    if not _NAME.match(name):
        raise loc.error(("study",), "name", f"must be letters, digits, '_', '-' or '.', got {name!r}")
    gait = _get(loc, ("study",), study, "gait", int, required=True)
    if gait not in GAITS:
        raise loc.error(("study",), "gait", f"must be 1, 2 or 3, got {gait}")
    objective = _get(loc, ("study",), study, "objective", str, default="torque")
    if objective not in OBJECTIVES:
        raise loc.error(("study",), "objective", f"must be one of {', '.join(OBJECTIVES)}, got {objective!r}")
    saving = _get(loc, ("study",), study, "saving_criterion", str, default=objective)
    if saving not in (*CRITERIA, "objective"):
        raise loc.error(
            ("study",), "saving_criterion", f"must be one of {', '.join(CRITERIA)} or objective, got {saving!r}"
        )
    from studies.gait.search import DEFAULT_STARTS

    starts = _get(loc, ("study",), study, "starts", int, default=DEFAULT_STARTS)
    if starts < 1:
        raise loc.error(("study",), "starts", f"must be ≥ 1, got {starts}")
    seed = _get(loc, ("study",), study, "seed", int, default=0)
    if seed < 0:
        raise loc.error(("study",), "seed", f"must be ≥ 0, got {seed}")
    warm = _get(loc, ("study",), study, "warm_start", bool, default=False)
    warm_down = _get(loc, ("study",), study, "warm_start_down", bool, default=False)
    closure = _get(loc, ("study",), study, "nesting_closure", bool, default=True)
    title = _get(loc, ("study",), study, "title", str, default="")

    speeds = _speeds(loc, _table(loc, data, "speeds", required=True))
    optimizer = _optimizer(loc, _table(loc, data, "optimizer", required=False))

    cases_table = _table(loc, data, "cases", required=True)
    if not cases_table:
        raise loc.error(("cases",), None, "a study needs at least one case")
    cases: dict[str, CaseSpec] = {}
    for label, raw in cases_table.items():
        if not isinstance(raw, dict):
            raise loc.error(("cases",), label, f"must be a table [cases.{label}], got {type(raw).__name__}")
        if not _NAME.match(label):
            raise loc.error(("cases", label), None, "case label must be letters, digits, '_', '-' or '.'")
        cases[label] = _case(loc, label, raw, gait, objective)
    for label, spec in cases.items():
        if spec.knee_angle_from is not None and spec.knee_angle_from not in cases:
            raise loc.error(
                ("cases", label),
                "knee_angle_from",
                f"unknown case {spec.knee_angle_from!r}; the cases are {', '.join(cases)}",
            )
        if spec.knee_angle_from is not None and not cases[spec.knee_angle_from].knee_locked:
            raise loc.error(
                ("cases", label),
                "knee_angle_from",
                f"case {spec.knee_angle_from!r} ({cases[spec.knee_angle_from].case}) does not lock the knee: "
                "it has no β",
            )
        source = spec.start_from
        if source is not None and source not in cases:
            raise loc.error(
                ("cases", label), "start_from", f"unknown case {source!r}; the cases are {', '.join(cases)}"
            )
        if source is not None and cases[source].gait != spec.gait:
            raise loc.error(
                ("cases", label),
                "start_from",
                f"case {source!r} walks gait {cases[source].gait}, this case gait {spec.gait}: an optimum of one "
                "gait is no start of another",
            )
    try:
        _resolution_order(cases)
    except ValueError as exc:
        raise loc.error(("cases",), None, str(exc)) from None

    reference = _get(loc, ("study",), study, "reference", str, required=True)
    if reference not in cases:
        raise loc.error(("study",), "reference", f"unknown case {reference!r}; the cases are {', '.join(cases)}")

    cosim = None
    cosim_table = _table(loc, data, "cosim", required=False)
    if cosim_table is not None:
        _unknown(loc, ("cosim",), cosim_table, COSIM_KEYS)
        actuator = _get(loc, ("cosim",), cosim_table, "actuator", str, required=True)
        if actuator not in ACTUATORS:
            raise loc.error(("cosim",), "actuator", f"must be one of {', '.join(ACTUATORS)}, got {actuator!r}")
        steps = _get(loc, ("cosim",), cosim_table, "steps", int, default=4)
        if steps < 1:
            raise loc.error(("cosim",), "steps", f"must be ≥ 1, got {steps}")
        h = _get(loc, ("cosim",), cosim_table, "h", float, default=1e-3)
        if not 1e-5 <= h <= 1e-2:
            raise loc.error(("cosim",), "h", f"must lie in [1e-5, 1e-2] s, got {h}")
        joints_raw = cosim_table.get("joints", {})
        if not isinstance(joints_raw, dict):
            raise loc.error(("cosim",), "joints", f'must be a table {{ knee = "ieha" }}, got {joints_raw!r}')
        for kind, joint_actuator in joints_raw.items():
            if kind not in JOINT_KINDS:
                raise loc.error(("cosim",), "joints", f"joint kinds are {', '.join(JOINT_KINDS)}; got {kind!r}")
            if joint_actuator not in ACTUATORS:
                raise loc.error(
                    ("cosim",), "joints", f"{kind}: must be one of {', '.join(ACTUATORS)}, got {joint_actuator!r}"
                )
        params_raw = cosim_table.get("parameters", {})
        if not isinstance(params_raw, dict):
            raise loc.error(
                ("cosim",), "parameters", f"must be a table {{ knee = {{ name = value }} }}, got {params_raw!r}"
            )
        params: list[tuple[str, tuple[tuple[str, float], ...]]] = []
        for kind, values in sorted(params_raw.items()):
            if kind not in JOINT_KINDS:
                raise loc.error(("cosim",), "parameters", f"joint kinds are {', '.join(JOINT_KINDS)}; got {kind!r}")
            if not isinstance(values, dict) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in values.values()
            ):
                raise loc.error(("cosim",), "parameters", f"{kind}: must be a table of numbers, got {values!r}")
            params.append((kind, tuple(sorted((k, float(v)) for k, v in values.items()))))
        cosim = CosimSpec(actuator, steps, h, tuple(sorted(joints_raw.items())), tuple(params))

    k_sweep = _k_sweep(loc, _table(loc, data, "k_sweep", required=False), gait, cases, reference, speeds)

    reduced_speeds, reduced_steps, reduced_n_grid, reduced_refinements = None, 2, None, None
    reduced_table = _table(loc, data, "reduced", required=False)
    if reduced_table is not None:
        r = ("reduced",)
        _unknown(loc, r, reduced_table, REDUCED_KEYS)
        raw = reduced_table.get("speeds")
        if (
            not isinstance(raw, list)
            or not raw
            or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in raw)
        ):
            raise loc.error(r, "speeds", f"must be a non-empty list of speeds (m/s), got {raw!r}")
        for v in raw:
            if not any(math.isclose(float(v), s) for s in speeds):
                raise loc.error(r, "speeds", f"{v} is not on the speed grid {list(speeds)}")
        reduced_speeds = tuple(sorted(min(speeds, key=lambda s, v=v: abs(s - v)) for v in raw))
        reduced_steps = _get(loc, r, reduced_table, "steps", int, default=2)
        if reduced_steps < 1:
            raise loc.error(r, "steps", f"must be ≥ 1, got {reduced_steps}")
        reduced_n_grid, reduced_refinements = (
            _reduced_optimizer_value(loc, r, reduced_table, key) for key in ("n_grid", "grid_refinements")
        )

    stick_speed = None
    report = _table(loc, data, "report", required=False)
    if report is not None:
        _unknown(loc, ("report",), report, REPORT_KEYS)
        stick_speed = _get(loc, ("report",), report, "stick_speed", float, default=None)
        if stick_speed is not None and not any(math.isclose(stick_speed, v) for v in speeds):
            raise loc.error(("report",), "stick_speed", f"{stick_speed} is not on the speed grid {list(speeds)}")

    return StudySpec(
        path=path,
        name=name,
        gait=gait,
        objective=objective,
        reference=reference,
        saving_criterion=saving,
        starts=starts,
        seed=seed,
        warm_start=warm,
        warm_start_down=warm_down,
        nesting_closure=closure,
        speeds=speeds,
        cases=cases,
        optimizer=optimizer,
        cosim=cosim,
        k_sweep=k_sweep,
        stick_speed=stick_speed,
        reduced_speeds=reduced_speeds,
        reduced_steps=reduced_steps,
        reduced_n_grid=reduced_n_grid,
        reduced_grid_refinements=reduced_refinements,
        title=title,
    )


def _k_sweep(
    loc: _Locator,
    table: dict | None,
    gait: int,
    cases: dict[str, CaseSpec],
    reference: str,
    speeds: tuple[float, ...],
) -> KSweepSpec | None:
    if table is None:
        return None
    t = ("k_sweep",)
    _unknown(loc, t, table, K_SWEEP_KEYS)
    if gait != 3:
        raise loc.error(t, None, f"the K sweep of the activation modes exists only for gait 3 (this is gait {gait})")
    from studies.gait.cases import JOINTS

    label = _get(loc, t, table, "case", str, default=reference)
    if label not in cases:
        raise loc.error(t, "case", f"unknown case {label!r}; the cases are {', '.join(cases)}")
    if cases[label].case != "A":
        raise loc.error(t, "case", f"case {label!r} is {cases[label].case}: the sweep re-evaluates a case-A optimum")

    def listed(key: str, kind: type, default: list) -> list:
        raw = table.get(key, default)
        if not isinstance(raw, list) or not raw:
            raise loc.error(t, key, f"must be a non-empty list, got {raw!r}")
        for v in raw:
            ok = isinstance(v, str) if kind is str else not isinstance(v, bool) and isinstance(v, kind)
            if not ok:
                raise loc.error(t, key, f"every entry must be {'a string' if kind is str else 'a number'}, got {v!r}")
        return raw

    at = [float(v) for v in listed("speeds", (int, float), [])]
    for v in at:
        if not any(math.isclose(v, s) for s in speeds):
            raise loc.error(t, "speeds", f"{v} is not on the speed grid {list(speeds)}")
    joints = listed("joints", str, list(JOINTS))
    for j in joints:
        if j not in JOINTS:
            raise loc.error(t, "joints", f"must be among {', '.join(JOINTS)}, got {j!r}")
    modes = listed("modes", int, list(SPRING_MODES))
    for m in modes:
        if m not in SPRING_MODES:
            raise loc.error(t, "modes", f"must be among 1–6, got {m}")
    ks = [float(k) for k in listed("stiffnesses", (int, float), [])]
    if any(not math.isfinite(k) or k < 0 for k in ks):
        raise loc.error(t, "stiffnesses", f"every K must be finite and ≥ 0 (N·m/rad), got {ks}")
    return KSweepSpec(label, tuple(at), tuple(joints), tuple(int(m) for m in modes), tuple(ks))


def _table(loc: _Locator, data: dict, key: str, required: bool) -> dict | None:
    if key not in data:
        if required:
            raise loc.error((), key, f"missing table [{key}]")
        return None
    value = data[key]
    if not isinstance(value, dict):
        raise loc.error((), key, f"must be a table [{key}], got {type(value).__name__}")
    return value


def _unknown(loc: _Locator, table: tuple[str, ...], data: dict, known: set[str]) -> None:
    for key in data:
        if key not in known:
            raise loc.error(table, key, f"unknown key; allowed: {', '.join(sorted(known))}")


def _get(
    loc: _Locator,
    table: tuple[str, ...],
    data: dict,
    key: str,
    kind: type,
    required: bool = False,
    default: Any = None,
) -> Any:
    if key not in data:
        if required:
            raise loc.error(table, key, "missing (required)")
        return default
    value = data[key]
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise loc.error(table, key, f"must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise loc.error(table, key, f"must be finite, got {value}")
        return value
    if kind is int and (isinstance(value, bool) or not isinstance(value, int)):
        raise loc.error(table, key, f"must be an integer, got {value!r}")
    if kind is bool and not isinstance(value, bool):
        raise loc.error(table, key, f"must be true or false, got {value!r}")
    if kind is str and not isinstance(value, str):
        raise loc.error(table, key, f"must be a string, got {value!r}")
    return value


def _speeds(loc: _Locator, table: dict) -> tuple[float, ...]:
    t = ("speeds",)
    _unknown(loc, t, table, SPEED_KEYS)
    if "values" in table:
        extra = sorted(set(table) & {"start", "stop", "step"})
        if extra:
            raise loc.error(t, extra[0], "give either values or start/stop/step, not both")
        raw = table["values"]
        if not isinstance(raw, list):
            raise loc.error(t, "values", f"must be a list of speeds (m/s), got {raw!r}")
        values = []
        for v in raw:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise loc.error(t, "values", f"every speed must be a finite number, got {v!r}")
            values.append(float(v))
    elif {"start", "stop", "step"} <= set(table):
        start, stop, step = (_get(loc, t, table, k, float) for k in ("start", "stop", "step"))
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
    if len(set(values)) != len(values):
        raise loc.error(t, "values", f"speeds repeat: {values}")
    return tuple(sorted(values))


def _optimizer(loc: _Locator, table: dict | None) -> dict[str, Any]:
    if table is None:
        return {}
    t = ("optimizer",)
    _unknown(loc, t, table, set(OPTIMIZER_KEYS))
    out = {k: _get(loc, t, table, k, OPTIMIZER_KEYS[k]) for k in table}
    from studies.gait.optimize import OptimizerSettings

    try:
        OptimizerSettings(**out)
    except ValueError as exc:
        key = next((k for k in out if k in str(exc)), next(iter(out)))
        raise loc.error(t, key, str(exc)) from None
    return out


def _case(loc: _Locator, label: str, raw: dict, gait: int, objective: str) -> CaseSpec:
    t = ("cases", label)
    _unknown(loc, t, raw, CASE_KEYS)
    from studies.gait.cases import CASES, JOINTS

    code = _get(loc, t, raw, "case", str, required=True)
    if code not in CASES:
        raise loc.error(t, "case", f"unknown case {code!r}; the cases are {', '.join(CASES)}")
    joint = _get(loc, t, raw, "joint", str)
    if joint is not None and joint not in JOINTS:
        raise loc.error(t, "joint", f"must be one of {', '.join(JOINTS)}, got {joint!r}")
    stiffness = _get(loc, t, raw, "stiffness", float)
    k_max = _get(loc, t, raw, "k_max", float)
    knee_deg = _get(loc, t, raw, "knee_angle", float)
    knee_from = _get(loc, t, raw, "knee_angle_from", str)
    if knee_deg is not None and knee_from is not None:
        raise loc.error(t, "knee_angle_from", "give either knee_angle (degrees) or knee_angle_from, not both")
    gait = _get(loc, t, raw, "gait", int, default=gait)
    if gait not in GAITS:
        raise loc.error(t, "gait", f"must be 1, 2 or 3, got {gait}")
    obj = _get(loc, t, raw, "objective", str, default=objective)
    if obj not in OBJECTIVES:
        raise loc.error(t, "objective", f"must be one of {', '.join(OBJECTIVES)}, got {obj!r}")
    mode = _get(loc, t, raw, "mode", int)
    if mode is not None:
        if gait != 3:
            raise loc.error(t, "mode", f"spring activation modes exist only for gait 3 (this case has gait {gait})")
        if mode not in SPRING_MODES:
            raise loc.error(t, "mode", f"must be one of 1–6, got {mode}")
    description = _get(loc, t, raw, "description", str, default="")
    start_from = _get(loc, t, raw, "start_from", str)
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
    # Let the optimiser's own checks speak, with a placeholder β where the value is derived later.
    placeholder = 0.1 if knee_from is not None else None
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
    return spec


def _resolution_order(cases: dict[str, CaseSpec]) -> list[str]:
    order: list[str] = []
    state: dict[str, int] = {}

    def visit(label: str, chain: list[str]) -> None:
        if state.get(label) == 2:
            return
        if state.get(label) == 1:
            raise ValueError("cases derive from each other in a cycle: " + " → ".join([*chain, label]))
        state[label] = 1
        for source in (cases[label].knee_angle_from, cases[label].start_from):
            if source is not None:
                visit(source, [*chain, label])
        state[label] = 2
        order.append(label)

    for label in cases:
        visit(label, [])
    return order
