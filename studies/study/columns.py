"""The tidy table's schema: its columns (:func:`table_columns`), the statuses a row may have besides its units', and
how the saving criterion is named.

The criterion columns are every criterion registered when the table is built
(:func:`studies.gait.criteria.criterion_names`); with ``[cosim]`` the walk columns follow (:data:`COSIM_COLUMNS`).
"""

from __future__ import annotations

from studies.gait.criteria import criterion, criterion_names

#: Status of a row whose optimum failed the physics re-check (studies.study.verify): its numbers are left out.
RECHECK_FAILED = "recheck_failed"
#: Status of a row without any unit.
MISSING = "missing"

# The columns, in order: study, gait, case (label), thesis_case, objective, speed (m/s), status, reason (failed
# rows), best_start (−2, −3: the warm starts from the previous and the next speed, −4: the start from the best
# optimum of the case's ``start_from`` case at the same speed, −5: a re-seed), starts, optimal_starts; every
# registered criterion (studies.gait.criteria.CRITERIA: torque C_Γ, energy C_E, hydraulic C_hex, storage C_s, their
# physical versions, cost_of_transport, ...); objective_value (the case's own criterion); d (m), T (s), T_ds (s,
# double support: gait 3 only, else NaN), K (N·m/rad, the spring stiffness; NaN without springs), beta (rad),
# beta_deg; the end-of-step impulses foot_impulse_x, foot_impulse_y (N·s), foot_impulse_moment (N·m·s),
# knee_impulse (N·m·s, knee locked); converged, iterations, max_violation, worst_constraint; saving_criterion,
# reference_value and saving_pct = 100 (C_ref − C) / C_ref against the reference case at the same speed;
# beaten_by_nested: the cases this case contains whose optimum at the same speed is cheaper, so that this optimum
# is a local one (:mod:`studies.study.nesting`; "" for none); cheaper_elsewhere: the cases whose optimum, projected
# onto this case, is a feasible point here at a lower cost ("" for none); the search behind the row
# (:mod:`studies.gait.search`): best_from (the unit that found the best: the search, a warm start, a case start, a
# re-seed), reseeded_from (the cases the nesting closure re-seeded this row from), local_solves (over all its
# units), local_optima (the distinct optima they found) and best_reached (how many of the solves reached the best
# within 0.1 %). With ``[cosim]``: the walk of the best optimum (:data:`COSIM_COLUMNS`).
_BEFORE_CRITERIA = (
    "study",
    "gait",
    "case",
    "thesis_case",
    "objective",
    "speed",
    "status",
    "reason",
    "best_start",
    "starts",
    "optimal_starts",
)
_AFTER_CRITERIA = (
    "objective_value",
    "d",
    "T",
    "T_ds",
    "K",
    "beta",
    "beta_deg",
    "foot_impulse_x",
    "foot_impulse_y",
    "foot_impulse_moment",
    "knee_impulse",
    "converged",
    "iterations",
    "max_violation",
    "worst_constraint",
    "saving_criterion",
    "reference_value",
    "saving_pct",
    "beaten_by_nested",
    "cheaper_elsewhere",
    "best_from",
    "reseeded_from",
    "local_solves",
    "local_optima",
    "best_reached",
)
#: The integer columns (nullable: a failed row has none).
COUNT_COLUMNS = (
    "best_start",
    "starts",
    "optimal_starts",
    "iterations",
    "gait",
    "local_solves",
    "local_optima",
    "best_reached",
)
#: Co-simulation columns (present when the study has ``[cosim]``): cosim_status (completed, a fall …, not_walked,
#: error), cosim_reason, cosim_steps, cosim_distance_m, cosim_E_el_J (electrical energy of the six actuators),
#: cosim_E_mech_J, cosim_E_loss_J, cosim_E_stored_delta_J, cosim_E_unmet_J (motoring work demanded but not delivered),
#: cosim_energy_per_metre (J/m), cosim_last_step_energy_per_metre (J/m: the last complete step alone, the walk's steady
#: state once the start has settled, e.g. once an IEHA accumulator has filled, :func:`cosim.energy.step_table`),
#: cosim_periodic_energy_per_metre (J/m: the periodic gait's, measured over the last two steps after a settling walk;
#: NaN unless the stored energy returned over them, :func:`cosim.energy.periodic_cycle`), cosim_cost_of_transport,
#: cosim_tracking_error_max_rad, cosim_balance_residual (whole robot, relative), cosim_E_impact_J (kinetic energy lost
#: in the impacts), cosim_E_spring_switch_J (spring energy gained at the leg exchanges,
#: :func:`cosim.energy.robot_balance`), cosim_E_friction_J (lost by a rear toe that slid on the ground,
#: ``CoSimSettings.rear_toe_sliding``; 0 without a slide), cosim_off_flat_touchdowns (swing-foot touchdowns on the toe
#: or heel held there to rock flat, ``[cosim] rocking_landing``; 0 without), cosim_criterion (the criterion the walk is
#: compared with: the ``comparison`` of the case's objective, :class:`studies.gait.criteria.Criterion`),
#: cosim_criterion_value (its value, J/m) and cosim_vs_criterion_pct = 100 (E/m co-simulated − criterion) / criterion. A
#: walk that stopped also has (:mod:`cosim.diagnosis`) the largest torque error of an FMU joint in the 20 ms before the
#: stop: cosim_shortfall_joint, cosim_shortfall_demand_Nm, cosim_shortfall_delivered_Nm, cosim_shortfall_t_s and
#: cosim_shortfall_unmet_J (motoring work asked for and not delivered in that window); and cosim_ideal_status,
#: cosim_ideal_reason: the same walk with the ideal actuator at every joint (completed: the stop is the actuators').
COSIM_COLUMNS: tuple[str, ...] = (
    "cosim_status",
    "cosim_reason",
    "cosim_steps",
    "cosim_distance_m",
    "cosim_E_el_J",
    "cosim_E_mech_J",
    "cosim_E_loss_J",
    "cosim_E_stored_delta_J",
    "cosim_E_unmet_J",
    "cosim_energy_per_metre",
    "cosim_last_step_energy_per_metre",
    "cosim_periodic_energy_per_metre",
    "cosim_cost_of_transport",
    "cosim_tracking_error_max_rad",
    "cosim_balance_residual",
    "cosim_E_impact_J",
    "cosim_E_spring_switch_J",
    "cosim_E_friction_J",
    "cosim_off_flat_touchdowns",
    "cosim_criterion",
    "cosim_criterion_value",
    "cosim_vs_criterion_pct",
    "cosim_shortfall_joint",
    "cosim_shortfall_demand_Nm",
    "cosim_shortfall_delivered_Nm",
    "cosim_shortfall_t_s",
    "cosim_shortfall_unmet_J",
    "cosim_ideal_status",
    "cosim_ideal_reason",
)


#: The table's columns of the second walk (after the walk's own, with ``[cosim] also_every_joint``,
#: :mod:`studies.study.every_joint`): its status, why it stopped, its complete steps, E/m over the walk and over the
#: periodic cycle (completed walks only, NaN otherwise) and, where it stopped, its largest actuator torque error before
#: the stop (:mod:`cosim.diagnosis`).
EVERY_JOINT_COLUMNS: tuple[str, ...] = (
    "cosim_every_joint_status",
    "cosim_every_joint_reason",
    "cosim_every_joint_steps",
    "cosim_every_joint_energy_per_metre",
    "cosim_every_joint_periodic_energy_per_metre",
    "cosim_every_joint_shortfall",
)


def table_columns(cosim: bool = False, every_joint: bool = False) -> list[str]:
    """The table's columns, in order, with every criterion registered now; with ``cosim`` the walk's too, and with
    ``every_joint`` the second walk's."""
    walks = (*COSIM_COLUMNS, *(EVERY_JOINT_COLUMNS if every_joint else ())) if cosim else ()
    return [*_BEFORE_CRITERIA, *criterion_names(), *_AFTER_CRITERIA, *walks]


#: The table's columns without ``[cosim]``, with the criteria registered when this module was imported (a table
#: built later has :func:`table_columns`).
TABLE_COLUMNS: tuple[str, ...] = tuple(table_columns())


def saving_column(criterion_name: str) -> str:
    """The table column savings are computed on: a criterion, or each case's own objective value."""
    return "objective_value" if criterion_name == "objective" else criterion_name


def saving_label(criterion_name: str) -> str:
    """How a saving criterion is shown: the criterion's label (``C_Γ (N²·m·s)``), or what ``"objective"`` means."""
    return "each case's own objective criterion" if criterion_name == "objective" else criterion(criterion_name).label
