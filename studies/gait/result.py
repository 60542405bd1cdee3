"""The outcome of a gait optimisation: ``GaitResult``, saved as ``result.json`` + ``trajectory.csv``."""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import Any

import pandas as pd

RESULT_FILE = "result.json"
TRAJECTORY_FILE = "trajectory.csv"
COORDINATES = ("q_p2", "q1", "q2", "q3", "q4", "q5")


class GaitStatus(StrEnum):
    """How an optimisation ended (a ``str``: results and stores keep the plain strings)."""

    #: a gait: converged, every constraint holds on the fine grid, and the search ran to its end
    OPTIMAL = "optimal"
    #: a gait, the best found before the search's time limit or an interrupt stopped it
    CUT_SHORT = "cut_short"
    #: no start reached a feasible point (the message names the violated constraints)
    INFEASIBLE = "infeasible"
    #: the best start did not converge
    NOT_CONVERGED = "not_converged"


STATUSES: tuple[str, ...] = tuple(s.value for s in GaitStatus)
#: The statuses whose point is a gait.
GAIT_STATUSES: tuple[str, ...] = (GaitStatus.OPTIMAL.value, GaitStatus.CUT_SHORT.value)


@dataclass
class GaitResult:
    """One optimised (or failed) step, with everything needed to check it.

    Attributes:
        status: ``"optimal"`` (converged and every constraint holds on the fine grid),
            ``"infeasible"`` (no start reached a feasible point) or ``"not_converged"``.
        message: the reason, naming the violated constraints when infeasible.
        gait, case, speed, objective: the request.
        case_options: the case's options (springs, knee lock) as a dict.
        parameters: the optimisation vector by name.
        criteria: every criterion of the step (:class:`studies.gait.criteria.Criteria`), exact, from ``trajectory``.
        step_length, step_time: d (m) and T = d / v (s).
        knee_lock_angle: β (rad) when the knee is locked, else None.
        springs: per-role stiffness K_1..K_6 (N·m/rad).
        converged: the optimiser's own success flag for the chosen start.
        iterations: its iteration count; starts: how many starts were run; seed: their seed.
        max_violation: the largest constraint violation (scaled units, see the CLI's summary) re-checked
            on a grid ``check_refinement`` × finer than the optimisation grid; worst_constraint: its name.
        wall_time_s: wall time of the whole multi-start optimisation.
        impact: impulses of the end-of-step impact by label (gait 2, knee-locked gait 1; gait 3: the toe impact).
        provenance: git commit, package versions, settings.
        trajectory: one row per time sample (see :data:`TRAJECTORY_COLUMNS` for the required columns;
            gait 3 adds :data:`GAIT3_COLUMNS`).
        double_support_time: gait 3: T_ds (s); foot_gap: gait 3: the heel-to-toe gap d of (B.18) (m),
            ``step_length`` being the distance walked per step, d + L_p.
        spring_mode: gait 3: the spring activation mode (§5.5); springs_double_support: gait 3: per-role
            K engaged in double support (``springs``: in single support).
        search: how the search went (:meth:`studies.gait.search.SearchLog.summary`): starts, hops, local solves,
            the distinct optima found (value, step length, step time, how many solves reached each), how many
            reached the best within 0.1 % (``best_reached``), and whether a time limit cut it short.
    """

    status: str
    message: str
    gait: int
    case: str
    speed: float
    objective: str
    case_options: dict
    parameters: dict[str, float]
    criteria: dict[str, float]
    step_length: float
    step_time: float
    knee_lock_angle: float | None
    springs: list[float]
    converged: bool
    iterations: int
    starts: int
    seed: int
    max_violation: float
    worst_constraint: str
    wall_time_s: float
    impact: dict[str, float] = field(default_factory=dict)
    provenance: dict = field(default_factory=dict)
    trajectory: pd.DataFrame = field(default_factory=pd.DataFrame, repr=False)
    double_support_time: float | None = None
    foot_gap: float | None = None
    spring_mode: int | None = None
    springs_double_support: list[float] | None = None
    search: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """The search ran to its end and found a gait."""
        return self.status == "optimal"

    @property
    def is_gait(self) -> bool:
        """The point is a gait (:data:`GAIT_STATUSES`), possibly from a search cut short."""
        return self.status in GAIT_STATUSES

    def certainty(self) -> str:
        """One line on how sure the best is: distinct optima found, solves that reached the best."""
        s = self.search
        if not s:
            return "no search record"
        line = (
            f"{s['best_reached']} of {s['local_solves']} local solves reached the best within 0.1 %; "
            f"{s['distinct_optima']} distinct optima found ({s['starts']} starts, {s['hops']} hops)"
        )
        if s.get("cut_short"):
            line += f"; cut short: {s['stop_reason']}"
        return line

    def summary(self) -> str:
        """A short human summary."""
        head = f"gait {self.gait}, case {self.case}, v = {self.speed:g} m/s, objective {self.objective}: {self.status}"
        if not self.is_gait:
            return f"{head}\n  {self.message}" + (f"\n  search: {self.certainty()}" if self.search else "")
        c = self.criteria
        lines = [
            head,
            f"  step length d = {self.step_length:.4f} m, step time T = {self.step_time:.4f} s",
            f"  C_Γ = {c['torque']:.2f} N²·m·s   C_E = {c['energy']:.3f} J/m   C_hex = {c['hydraulic']:.3f} J/m   "
            f"C_s = {c['storage']:.3f} J/m   CoT = {c['cost_of_transport']:.4f}",
            f"  converged in {self.iterations} iterations, {self.wall_time_s:.2f} s in all (seed {self.seed}); "
            f"max violation on the fine grid {self.max_violation:.2e} ({self.worst_constraint})",
        ]
        if self.search:
            lines.append(f"  search: {self.certainty()}")
            if self.search.get("best_found_by"):
                lines.append(f"  best found by: {self.search['best_found_by']}")
        if self.status == "cut_short":
            lines.append(f"  {self.message}")
        if self.double_support_time is not None:
            lines.append(
                f"  double support T_ds = {self.double_support_time:.4f} s, heel-to-toe gap d = {self.foot_gap:.4f} m"
            )
        if self.knee_lock_angle is not None:
            lines.append(f"  knee locked at β = {self.knee_lock_angle:.4f} rad")
        if any(self.springs) or any(self.springs_double_support or []):
            lines.append("  springs K = [" + ", ".join(f"{k:.2f}" for k in self.springs) + "] N·m/rad")
            if self.springs_double_support is not None:
                lines.append(
                    f"  (single support; mode {self.spring_mode}, double support K = ["
                    + ", ".join(f"{k:.2f}" for k in self.springs_double_support)
                    + "])"
                )
        return "\n".join(lines)

    def to_json_dict(self) -> dict:
        data = asdict(self)
        data.pop("trajectory")
        data["step_length"] = self.step_length
        data["step_time"] = self.step_time
        return _finite_json(data)

    def trajectory_csv(self) -> str:
        """The text of ``trajectory.csv`` (full float precision), as :meth:`save` writes it."""
        return self.trajectory.to_csv(index=False, float_format="%.17g")

    def save(self, directory: str | Path, trajectory_csv: str | None = None) -> Path:
        """Write ``result.json`` and ``trajectory.csv`` (full float precision) into ``directory``, each through a
        temporary file renamed into place, ``result.json`` last: a reader never sees half a file.

        ``trajectory_csv``: the file's text when already rendered by :meth:`trajectory_csv` (the study runner's
        workers render it, so that the process that writes the store does not format every trajectory)."""
        out = Path(directory)
        out.mkdir(parents=True, exist_ok=True)
        text = self.trajectory_csv() if trajectory_csv is None else trajectory_csv
        result_json = json.dumps(self.to_json_dict(), indent=2, allow_nan=False)
        for name, content in ((TRAJECTORY_FILE, text), (RESULT_FILE, result_json)):
            tmp = out / (name + ".tmp")
            tmp.write_text(content)
            tmp.replace(out / name)
        return out

    @classmethod
    def load(cls, directory: str | Path) -> GaitResult:
        """Read a result saved by :meth:`save`, every field checked (:func:`studies.gait.result_file.load_result`:
        an :class:`~multibody.errors.InputError` names the file and the problem)."""
        from .result_file import load_result

        return load_result(directory)


def _finite_json(value: Any) -> Any:
    """Replace non-finite floats by None so that the JSON is standard."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite_json(v) for v in value]
    return value


TRAJECTORY_COLUMNS: tuple[str, ...] = (
    "t",
    *COORDINATES,
    *(f"dq_{c}" for c in COORDINATES),
    *(f"ddq_{c}" for c in COORDINATES),
    *(f"theta_{i}" for i in range(1, 7)),
    *(f"dtheta_{i}" for i in range(1, 7)),
    *(f"torque_{i}" for i in range(1, 7)),
    *(f"spring_torque_{i}" for i in range(1, 7)),
    "knee_lock_torque",
    "R1x",
    "R1y",
    "zmp",
    "cog_x",
    "cog_y",
    "heel2_y",
    "toe2_y",
)

#: Columns a gait-3 trajectory adds: the phase ("double"/"single"), the front foot angle and its
#: rates, the rear-toe reaction (zero in single support) and the front toe height.
GAIT3_COLUMNS: tuple[str, ...] = ("phase", "q_p1", "dq_q_p1", "ddq_q_p1", "R2x", "R2y", "toe1_y")
