"""The data dictionary: every column the project writes, with its unit and meaning, in one place.

Files: a study's ``table.csv`` (published as ``results.csv``), ``units.csv`` and ``k_sweep.csv``; an optimised
step's ``trajectory.csv``; a walk's ``timeseries.csv``, ``energy_joints.csv``, ``energy_steps.csv``,
``energy_robot.csv``, ``fmu_log.csv`` and the keys of its ``summary.json`` (its ``joints``, ``steps`` and ``robot``
entries are the rows of the three energy tables).

Names are exact or templates: ``{i}`` is a joint *role* 1..6 (1 stance ankle, 2 stance knee, 3 stance hip, 4 swing
hip, 5 swing knee, 6 swing ankle; model.md §1, (3.28)), always a ``_{i}`` suffix; ``{joint}`` is a *physical* joint
(``left_ankle`` … ``right_hip``), always a ``{joint}.`` prefix; ``{coordinate}`` a general coordinate, ``{angle}``
a link angle, ``{kind}`` a loss kind, ``{criterion}`` a registered criterion. ``docs/columns.csv`` is generated from
here (``.venv/bin/python -m studies.columns_dictionary > docs/columns.csv``); tests/test_columns_dictionary.py fails,
naming the column and the file, when a written column has no entry.
"""

from __future__ import annotations

import csv
import io
import re
import sys
from dataclasses import dataclass


@dataclass(frozen=True)
class Column:
    """One entry: a column name (or template), the files that have it, its unit (``–`` for none) and its meaning."""

    name: str
    files: str
    unit: str
    meaning: str


_TABLE = "table.csv"
_UNITS = "units.csv"
_TS = "timeseries.csv"
_JOINTS = "energy_joints.csv, summary.json joints"
_STEPS = "energy_steps.csv, summary.json steps"
_ROBOT = "energy_robot.csv, summary.json robot"
_SUMMARY = "summary.json"
_LOG = "fmu_log.csv"
_TRAJ = "trajectory.csv"
_KSWEEP = "k_sweep.csv"
_FMU = "the FMU's modelDescription.xml (shipped FMUs: fmus/README.md)"

_ENTRIES: tuple[tuple[str, str, str, str], ...] = (
    # ---------------------------------------------------------------- table.csv (results.csv)
    ("study", _TABLE, "–", "the study's name"),
    ("gait", _TABLE, "–", "gait 1 (impactless), 2 (flat-foot impact) or 3 (double support)"),
    ("case", f"{_TABLE}, {_UNITS}", "–", "the case's label in the study file"),
    ("thesis_case", _TABLE, "–", "the thesis case code (A, B1, B2, B3, C1, C2, D; chapter 5)"),
    ("objective", _TABLE, "–", "the criterion the case minimises"),
    ("speed", f"{_TABLE}, {_UNITS}", "m/s", "walking speed d/T"),
    (
        "status",
        f"{_TABLE}, {_UNITS}, {_SUMMARY}",
        "–",
        "optimal, infeasible, not_converged, …; a walk's: completed, fall, …",
    ),
    ("reason", f"{_TABLE}, {_UNITS}, {_SUMMARY}", "–", "why a row or unit failed, or why a walk stopped"),
    ("best_start", _TABLE, "–", "the start that found the best optimum (−2/−3 warm starts, −4 case start, −5 re-seed)"),
    ("starts", _TABLE, "–", "starts of the row's search"),
    ("optimal_starts", _TABLE, "–", "starts that ended optimal"),
    ("{criterion}", _TABLE, "the criterion's unit", "a registered criterion's value (studies.gait.criteria)"),
    ("objective_value", f"{_TABLE}, {_UNITS}", "the objective's unit", "the case's own criterion at its optimum"),
    ("d", _TABLE, "m", "step length"),
    ("T", _TABLE, "s", "step time"),
    ("T_ds", _TABLE, "s", "double-support time (gait 3; NaN otherwise)"),
    ("K", _TABLE, "N·m/rad", "spring stiffness (NaN without springs)"),
    ("beta", _TABLE, "rad", "the locked knee's angle β"),
    ("beta_deg", _TABLE, "deg", "β in degrees"),
    ("foot_impulse_x", _TABLE, "N·s", "the landing foot's impulse along x"),
    ("foot_impulse_y", _TABLE, "N·s", "the landing foot's impulse along y"),
    ("foot_impulse_moment", _TABLE, "N·m·s", "the landing foot's angular impulse"),
    ("knee_impulse", _TABLE, "N·m·s", "the locked knee's impulse at the impact"),
    ("converged", _TABLE, "–", "SLSQP converged"),
    ("iterations", _TABLE, "–", "SLSQP iterations of the best solve"),
    ("max_violation", _TABLE, "constraint's unit", "largest constraint violation on the 4× finer grid"),
    ("worst_constraint", _TABLE, "–", "the constraint of max_violation"),
    ("saving_criterion", _TABLE, "–", "the criterion savings are computed on"),
    ("reference_value", _TABLE, "the criterion's unit", "the reference case's value at the same speed"),
    ("saving_pct", _TABLE, "%", "100 (C_ref − C) / C_ref"),
    ("beaten_by_nested", _TABLE, "–", "cases this case contains whose optimum is cheaper here"),
    ("cheaper_elsewhere", _TABLE, "–", "cases whose optimum, projected here, is feasible and cheaper"),
    ("best_from", _TABLE, "–", "the unit that found the best: search, warm start, case start, re-seed"),
    ("reseeded_from", _TABLE, "–", "cases the nesting closure re-seeded this row from"),
    ("local_solves", _TABLE, "–", "local solves over the row's units"),
    ("local_optima", _TABLE, "–", "distinct optima they found"),
    ("best_reached", _TABLE, "–", "solves that reached the best within 0.1 %"),
    ("seed_a", _TABLE, "–", "with a replicate run (study report --replicate): this run's seed"),
    ("seed_b", _TABLE, "–", "the replicate run's seed"),
    ("objective_seed_a", _TABLE, "criterion's", "this run's best objective at the point"),
    ("objective_seed_b", _TABLE, "criterion's", "the replicate run's best objective at the point"),
    ("seed_gap_pct", _TABLE, "%", "100 |a − b| / min(a, b) of the two runs' best (inf: only one has an optimum)"),
    ("seeds_agree", _TABLE, "–", "the two runs agree within 0.5 %"),
    ("published_seed", _TABLE, "–", "the seed of the run whose (lower) optimum the row shows"),
    ("cosim_status", _TABLE, "–", "the walk's status (completed, fall, …, not_walked, error, recheck_failed)"),
    ("cosim_reason", _TABLE, "–", "why the walk stopped"),
    ("cosim_steps", _TABLE, "–", "steps walked"),
    ("cosim_distance_m", _TABLE, "m", "hip travel"),
    ("cosim_E_el_J", _TABLE, "J", "electrical energy of the six actuators, from t = 0"),
    ("cosim_E_mech_J", _TABLE, "J", "their mechanical work"),
    ("cosim_E_loss_J", _TABLE, "J", "their losses"),
    ("cosim_E_stored_delta_J", _TABLE, "J", "change of their stored energy"),
    ("cosim_E_unmet_J", _TABLE, "J", "motoring work demanded and not delivered"),
    ("cosim_energy_per_metre", _TABLE, "J/m", "cosim_E_el_J / cosim_distance_m"),
    ("cosim_last_step_energy_per_metre", _TABLE, "J/m", "the same over the last complete step"),
    (
        "cosim_periodic_energy_per_metre",
        _TABLE,
        "J/m",
        "the periodic gait's (summary periodic_energy_per_metre_J_per_m)",
    ),
    ("cosim_cost_of_transport", _TABLE, "–", "energy per metre / (m g)"),
    ("cosim_tracking_error_max_rad", _TABLE, "rad", "largest |θ_i − θ_ref,i| over the walk, all roles"),
    ("cosim_balance_residual", _TABLE, "–", "the whole robot's balance residual, relative"),
    ("cosim_E_impact_J", _TABLE, "J", "kinetic energy lost in the impacts"),
    ("cosim_E_spring_switch_J", _TABLE, "J", "spring energy gained at the leg exchanges"),
    ("cosim_E_friction_J", _TABLE, "J", "lost by a rear toe or heel sliding"),
    ("cosim_off_flat_touchdowns", _TABLE, "–", "swing-foot touchdowns on the toe or heel, held there to rock flat"),
    ("cosim_criterion", _TABLE, "–", "the criterion the walk is compared with"),
    ("cosim_criterion_value", _TABLE, "J/m", "its value"),
    ("cosim_vs_criterion_pct", _TABLE, "%", "100 (E/m − criterion) / criterion"),
    ("cosim_shortfall_joint", _TABLE, "–", "a stopped walk's physical joint with the largest torque error before it"),
    ("cosim_shortfall_demand_Nm", _TABLE, "N·m", "its demand there"),
    ("cosim_shortfall_delivered_Nm", _TABLE, "N·m", "its delivered torque there"),
    ("cosim_shortfall_t_s", _TABLE, "s", "when"),
    ("cosim_shortfall_unmet_J", _TABLE, "J", "motoring work not delivered in the 20 ms before the stop"),
    ("cosim_ideal_status", _TABLE, "–", "the same walk with the ideal actuator at every joint"),
    ("cosim_ideal_reason", _TABLE, "–", "why that walk stopped"),
    ("cosim_every_joint_status", _TABLE, "–", "the same walk with the study's actuator at every joint"),
    ("cosim_every_joint_reason", _TABLE, "–", "why that walk stopped"),
    ("cosim_every_joint_steps", _TABLE, "–", "its complete steps"),
    ("cosim_every_joint_energy_per_metre", _TABLE, "J/m", "its E_el per metre (completed walks)"),
    ("cosim_every_joint_periodic_energy_per_metre", _TABLE, "J/m", "its periodic gait's E_el per metre"),
    ("cosim_every_joint_shortfall", _TABLE, "–", "its largest actuator torque error before a stop"),
    # ---------------------------------------------------------------- units.csv
    ("start", _UNITS, "–", "the unit's start index (negative: warm, case or re-seed starts; a walk's own)"),
    ("digest", _UNITS, "–", "hash of the unit's inputs (its key)"),
    ("wall_time_s", f"{_UNITS}, {_SUMMARY}", "s", "wall time"),
    ("worker", _UNITS, "–", "the process or Dask worker that ran it"),
    # ---------------------------------------------------------------- timeseries.csv: the samples
    (
        "t",
        f"{_TS}, {_LOG}",
        "s",
        "time since the walk's start (the FMU log: the step a message came from; < 0 in the warm-up)",
    ),
    ("t_rel", _TS, "s", "time in the current step"),
    ("phase", _TS, "–", "the walk's phase index"),
    ("k", _TS, "–", "sample index in the phase"),
    ("step", f"{_TS}, {_STEPS}", "–", "walking step (1-based in energy_steps)"),
    ("support", _TS, "–", "single or double"),
    ("stance_leg", _TS, "–", "the model's stance leg of the phase"),
    ("stance_leg_phys", _TS, "–", "the physical stance leg (left/right) of the torque law's call"),
    ("x_origin", _TS, "m", "x of the stance foot's frame origin"),
    ("q_{coordinate}", _TS, "rad or m", "general coordinate (q_p1, q_p2, q1..q5 rad; x_h, y_h m)"),
    ("dq_{coordinate}", _TS, "rad/s or m/s", "its rate"),
    ("theta_{i}", _TS, "rad", "joint angle of role i (3.28)"),
    ("dtheta_{i}", _TS, "rad/s", "its rate"),
    ("theta_ref_{i}", _TS, "rad", "the reference's angle of role i"),
    ("Gamma_{i}", _TS, "N·m", "torque applied at role i, held from the sample on"),
    ("Gamma_ref_{i}", _TS, "N·m", "the controller's demand at role i"),
    ("Gamma_cmd_{i}", _TS, "N·m", "the torque handed to Exudyn at role i"),
    ("c_iface_{i}", _TS, "N·m·s/rad", "interface damper at role i (0: none)"),
    ("omega_iface_{i}", _TS, "rad/s", "its velocity offset"),
    ("R1x", _TS, "N", "stance foot reaction along x"),
    ("R1y", _TS, "N", "stance foot reaction along y"),
    ("M1", _TS, "N·m", "stance foot reaction moment"),
    ("R2x", _TS, "N", "rear foot reaction along x (double support, held toe)"),
    ("R2y", _TS, "N", "rear foot reaction along y"),
    ("zmp", _TS, "m", "zero-moment point in the stance foot's frame (4.18)"),
    ("zmp_guard", _TS, "N·m", "the ZMP guard's change of the stance ankle's demand"),
    ("knee_lock_torque", _TS, "N·m", "torque the knee lock carries"),
    ("W_friction", f"{_TS}, {_ROBOT}", "J", "work of a sliding rear toe's friction (cumulative in the time series)"),
    ("E_robot", _TS, "J", "mechanical energy of the robot: kinetic + gravity + springs"),
    ("E_springs", _TS, "J", "its springs' part (3.23)"),
    # ---------------------------------------------------------------- timeseries.csv: per physical joint
    ("{joint}.torque", _TS, "N·m", "torque the actuator applies at the physical joint (end of step)"),
    ("{joint}.torque_mean", _TS, "N·m", "its mean over the last step (optional FMU output)"),
    (
        "{joint}.torque_mean_rate_sensitivity",
        _TS,
        "N·m·s/rad",
        "−∂torque_mean/∂ω over the last step, the interface damper's probe (optional FMU output; 0 where not asked)",
    ),
    ("{joint}.torque_ref", _TS, "N·m", "demand at the physical joint (sign of the physical angle)"),
    ("{joint}.theta", _TS, "rad", "physical joint angle, distal link relative to proximal"),
    ("{joint}.P_el", _TS, "W", "electrical power, mean over the last step"),
    ("{joint}.E_el", _TS, "J", "electrical energy, cumulative since the FMU's start at t = −warmup (not 0 at t = 0)"),
    ("{joint}.E_mech", _TS, "J", "mechanical work on the joint, cumulative since the FMU's start"),
    ("{joint}.E_loss", _TS, "J", "losses, cumulative since the FMU's start"),
    ("{joint}.E_stored", _TS, "J", "energy held in the actuator"),
    ("{joint}.E_unmet", _TS, "J", "motoring work demanded and not delivered, cumulative (optional FMU output)"),
    ("{joint}.E_loss_{kind}", _TS, "J", "a loss by kind, cumulative (optional FMU outputs; join the loss breakdown)"),
    ("{joint}.limited", _TS, "–", "1 while a limit caps the torque (optional Integer FMU output)"),
    ("{joint}.mode", _TS, "–", "the FMU's mode input held from the sample on (−1: none)"),
    ("{joint}.working_mode", _TS, "–", "normal, storage or held"),
    ("{joint}.{output}", _TS, "the FMU's", f"any other output of the joint's FMU: unit and meaning in {_FMU}"),
    # ---------------------------------------------------------------- energy_joints.csv
    ("joint", f"{_JOINTS}, {_LOG}", "–", "the physical joint"),
    ("working_mode", _JOINTS, "–", "normal, storage or held"),
    ("duration_s", _JOINTS, "s", "time spent in this mode"),
    ("E_el", _JOINTS, "J", "electrical energy in, from t = 0"),
    ("W_pos", f"{_JOINTS}, {_ROBOT}", "J", "positive part of the mechanical work"),
    ("W_neg", f"{_JOINTS}, {_ROBOT}", "J", "negative part of the mechanical work"),
    ("E_mech", _JOINTS, "J", "W_pos + W_neg"),
    ("dE_stored", _JOINTS, "J", "change of stored energy"),
    ("E_stored_in", _JOINTS, "J", "accumulator energy in (IEHA)"),
    ("E_reused", _JOINTS, "J", "accumulator energy given back (IEHA)"),
    ("E_loss", _JOINTS, "J", "all losses"),
    ("E_loss_{kind}", _JOINTS, "J", "the losses by kind the FMU reports (E_loss_motor, E_loss_joule, …)"),
    ("E_unmet", _JOINTS, "J", "motoring work demanded and not delivered"),
    ("residual", f"{_JOINTS}, {_ROBOT}", "J", "the balance's residual (joint: E_el − E_mech − dE_stored − E_loss)"),
    ("residual_rel", f"{_JOINTS}, {_ROBOT}", "–", "|residual| over the energies moved"),
    # ---------------------------------------------------------------- energy_steps.csv, energy_robot.csv
    ("t_start", _STEPS, "s", "the step's first sample"),
    ("t_end", _STEPS, "s", "its touchdown"),
    ("distance_m", f"{_STEPS}, {_SUMMARY}", "m", "hip travel"),
    ("E_el_J", f"{_STEPS}, {_SUMMARY}", "J", "electrical energy of all actuators, from t = 0 (or over the step)"),
    ("E_mech_J", _STEPS, "J", "the actuators' net mechanical work on the joints"),
    ("E_loss_J", _STEPS, "J", "their losses"),
    ("E_loss_{kind}_J", _STEPS, "J", "their losses by kind (the kinds the FMUs report)"),
    ("E_stored_delta_J", f"{_STEPS}, {_SUMMARY}", "J", "change of their stored energy"),
    ("complete", _STEPS, "–", "the step ended with a touchdown"),
    ("dE_robot", _ROBOT, "J", "change of the robot's mechanical energy"),
    ("W_actuators", _ROBOT, "J", "the actuators' work on the plant"),
    ("E_impact_loss", _ROBOT, "J", "kinetic energy lost in the impacts"),
    ("E_spring_switch", _ROBOT, "J", "spring energy gained at leg exchanges"),
    ("E_levelling", _ROBOT, "J", "potential energy of the touchdown levelling"),
    # ---------------------------------------------------------------- summary.json
    ("t_status_s", _SUMMARY, "s", "when the walk ended"),
    ("steps_completed", _SUMMARY, "–", "touchdowns"),
    ("actuator", _SUMMARY, "–", "which actuators drove the joints"),
    ("sizing", _SUMMARY, "–", "how the IEHA was sized: table or gait"),
    ("actuator_parameters", _SUMMARY, "–", "the sized FMU parameters per joint kind"),
    ("h_s", _SUMMARY, "s", "communication step"),
    ("start_level_m", _SUMMARY, "m", "how far the start's leaving foot was raised onto the ground"),
    ("tracking_error_max_rad", _SUMMARY, "rad", "largest |θ_i − θ_ref,i|"),
    ("zmp_guard_steps", _SUMMARY, "–", "samples where the ZMP guard changed the demand"),
    ("off_flat_touchdowns", _SUMMARY, "–", "swing-foot touchdowns on the toe or heel, held there to rock flat"),
    ("E_mech_J", _SUMMARY, "J", "mechanical work of all actuators"),
    ("E_loss_J", _SUMMARY, "J", "their losses"),
    ("E_impact_loss_J", _SUMMARY, "J", "impact losses"),
    ("E_friction_loss_J", _SUMMARY, "J", "sliding friction losses"),
    ("E_el_per_step_J", _SUMMARY, "J", "E_el_J per step"),
    ("energy_per_metre_J_per_m", _SUMMARY, "J/m", "E_el_J / distance_m"),
    ("cost_of_transport", _SUMMARY, "–", "energy per metre / (m g)"),
    ("balance_residual", _SUMMARY, "–", "the actuators' balance residual, relative"),
    ("last_step_energy_per_metre_J_per_m", _SUMMARY, "J/m", "energy per metre of the last complete step"),
    ("last_step_E_stored_delta_J", _SUMMARY, "J", "its change of stored energy"),
    ("periodic_energy_per_metre_J_per_m", _SUMMARY, "J/m", "energy per metre of the last two steps (the cycle)"),
    ("periodic_E_stored_delta_J", _SUMMARY, "J", "its change of stored energy"),
    ("periodic_steps", _SUMMARY, "–", "the steps of the measured cycle"),
    ("periodic", _SUMMARY, "–", "the cycle's stored energy unchanged to 1e-3 of its E_el"),
    ("periodic_method", _SUMMARY, "–", "how the walk reaches its periodic steady state"),
    (
        "periodic_parts_J_per_m",
        _SUMMARY,
        "J/m",
        "the cycle's E/m in parts: E_mech, E_loss_<kind>, E_loss_other, E_stored_delta (they add up to it)",
    ),
    ("robot", _SUMMARY, "–", "the whole-robot balance (the row of energy_robot.csv)"),
    ("real_time_factor", _SUMMARY, "–", "simulated time / wall time"),
    ("joints", _SUMMARY, "–", "the rows of energy_joints.csv"),
    ("steps", _SUMMARY, "–", "the rows of energy_steps.csv"),
    ("torque_shortfall", _SUMMARY, "–", "a stopped walk's largest torque error before the stop (cosim.diagnosis)"),
    ("ideal_actuator_walk", _SUMMARY, "–", "the same walk with ideal actuators (--compare-ideal, studies)"),
    ("coupling", _SUMMARY, "–", "lookahead or delayed (empty: ideal actuators only)"),
    ("coupling_notes", _SUMMARY, "–", "what the coupling gave up: a downgrade without FMU state, a missing step mean"),
    ("fmu_messages", _SUMMARY, "–", "log messages of the FMUs (in fmu_log.csv)"),
    ("fmu_warnings", _SUMMARY, "–", "FMU warnings: messages and call statuses at fmi2Warning"),
    ("fmu_log", _SUMMARY, "–", "the file of the FMU messages, null when none"),
    # ---------------------------------------------------------------- trajectory.csv (an optimised step)
    ("t", _TRAJ, "s", "time in the step"),
    ("{angle}", _TRAJ, "rad", "absolute link angle of the single-support model (annex C)"),
    ("dq_{angle}", _TRAJ, "rad/s", "its rate"),
    ("ddq_{angle}", _TRAJ, "rad/s²", "its acceleration"),
    ("theta_{i}", _TRAJ, "rad", "joint angle of role i (3.28)"),
    ("dtheta_{i}", _TRAJ, "rad/s", "its rate"),
    ("torque_{i}", _TRAJ, "N·m", "the optimum's actuator torque at role i (inverse dynamics (3.9), springs taken off)"),
    ("spring_torque_{i}", _TRAJ, "N·m", "the spring torque at role i (0 without springs)"),
    ("knee_lock_torque", _TRAJ, "N·m", "torque the knee lock carries"),
    ("R1x", _TRAJ, "N", "stance foot reaction along x"),
    ("R1y", _TRAJ, "N", "stance foot reaction along y"),
    ("zmp", _TRAJ, "m", "zero-moment point (4.18)"),
    ("cog_x", _TRAJ, "m", "centre of gravity, x"),
    ("cog_y", _TRAJ, "m", "centre of gravity, y"),
    ("heel2_y", _TRAJ, "m", "swing heel height (4.20)"),
    ("toe2_y", _TRAJ, "m", "swing toe height (4.20)"),
    # ---------------------------------------------------------------- k_sweep.csv (gait 3, §5.5)
    ("mode", _KSWEEP, "–", "spring activation mode 1–6 (§5.5)"),
    ("joint", _KSWEEP, "–", "the spring's joint kind"),
    ("K", _KSWEEP, "N·m/rad", "the spring's stiffness"),
    ("{criterion}", _KSWEEP, "the criterion's unit", "the basic optimum's criterion with the spring engaged"),
    ("max_violation", _KSWEEP, "constraint's unit", "largest constraint violation with the spring"),
    ("worst_constraint", _KSWEEP, "–", "the constraint of max_violation"),
    ("feasible", _KSWEEP, "–", "every constraint holds"),
    ("status", _KSWEEP, "–", "evaluated, or no_basic_optimum"),
    ("speed", _KSWEEP, "m/s", "walking speed"),
    # ---------------------------------------------------------------- fmu_log.csv
    ("status", _LOG, "–", "the message's FMI status: OK, Warning, Discard, Error, Fatal"),
    ("message", _LOG, "–", "the FMU's message"),
)


def _criteria() -> tuple[Column, ...]:
    """One entry per criterion registered now, with its symbol, unit and meaning (studies.gait.criteria)."""
    from studies.gait.criteria import CRITERIA

    return tuple(Column(n, _TABLE, c.unit, f"{c.symbol}: {c.meaning}") for n, c in CRITERIA.items())


#: Every entry, in the order of the files above (the criteria as the ``{criterion}`` template: :func:`columns`).
COLUMNS: tuple[Column, ...] = tuple(Column(*entry) for entry in _ENTRIES)


def columns() -> tuple[Column, ...]:
    """:data:`COLUMNS` with the criteria registered now before the ``{criterion}`` template (which covers one
    registered later)."""
    out: list[Column] = []
    for column in COLUMNS:
        if column.name == "{criterion}":
            out += _criteria()
        out.append(column)
    return tuple(out)


def _template(name: str) -> re.Pattern[str]:
    """The pattern of an entry's name: its placeholders (module docstring) as the names they stand for."""
    from cosim.actuators import PHYSICAL_JOINTS
    from multibody.kinematics import GENERAL_COORDINATES
    from studies.gait.criteria import criterion_names

    fills = {
        "i": "[1-6]",
        "joint": "|".join(PHYSICAL_JOINTS),
        "coordinate": "|".join(GENERAL_COORDINATES),
        "criterion": "|".join(criterion_names()),
        "angle": "q_p1|q_p2|q1|q2|q3|q4|q5",
        "kind": "[A-Za-z0-9_]+",
        "output": "[A-Za-z0-9_]+",
    }
    parts = re.split(r"\{(\w+)\}", name)
    pattern = "".join(re.escape(p) if k % 2 == 0 else f"(?:{fills[p]})" for k, p in enumerate(parts))
    return re.compile(f"^{pattern}$")


def entry_for(column: str, written_to: str) -> Column | None:
    """The first entry whose name matches ``column`` and whose files name ``written_to`` (e.g. ``timeseries.csv``)."""
    for entry in columns():
        if written_to in (f.strip() for f in entry.files.split(",")) and _template(entry.name).match(column):
            return entry
    return None


def missing(columns: dict[str, list[str]]) -> list[str]:
    """The columns without an entry, as ``"<file>: <column>"``; ``columns``: the columns written to each file."""
    return [f"{file}: {c}" for file, names in columns.items() for c in names if entry_for(c, file) is None]


def what_to_add(absent: list[str]) -> str:
    """The message of the dictionary test: the columns without an entry and exactly what to add for each."""
    lines = [f"{len(absent)} written columns have no entry in studies/columns_dictionary.py; add to _ENTRIES:"]
    for item in absent:
        file, _, name = item.partition(": ")
        lines.append(f'    ("{name}", "{file}", "<unit, or –>", "<what it is>"),')
    lines.append("then regenerate: .venv/bin/python -m studies.columns_dictionary > docs/columns.csv")
    return "\n".join(lines)


def as_csv() -> str:
    """``docs/columns.csv``: name, files, unit, meaning."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(("name", "files", "unit", "meaning"))
    for entry in columns():
        writer.writerow((entry.name, entry.files, entry.unit, entry.meaning))
    return out.getvalue()


if __name__ == "__main__":
    sys.stdout.write(as_csv())
