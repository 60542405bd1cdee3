"""The walk columns of the tidy table (:data:`~studies.study.columns.COSIM_COLUMNS`): each (case, speed)'s best
optimum walked in co-simulation, beside the criterion that estimates its energy per metre.

A completed walk whose energy balances do not close (:func:`cosim.energy.balance_failure`: per joint × mode to
1e-6, the robot to 1 %) gets the walk status ``recheck_failed`` and is not set beside the criterion.
"""

from __future__ import annotations

import math

from cosim import WalkStatus
from cosim.diagnosis import IDEAL_WALK
from cosim.energy import balance_failure
from studies.gait.criteria import criterion

from .columns import COSIM_COLUMNS, MISSING, RECHECK_FAILED
from .store import UnitRecord


def walk_columns(walk: UnitRecord | None, summary: dict | None, objective: str, row: dict) -> dict:
    """The :data:`~studies.study.columns.COSIM_COLUMNS` of one (case, speed) from its co-simulation unit and that
    unit's ``summary.json`` (``summary``, None where it has none); ``row``: the optimisation columns of the same row
    (the criterion the walk is compared with is one of them)."""
    out: dict = {c: math.nan for c in COSIM_COLUMNS}
    compared = criterion(objective).comparison
    out.update(
        cosim_criterion=compared,
        cosim_criterion_value=row.get(compared, math.nan),
        cosim_reason="",
        cosim_shortfall_joint="",
        cosim_ideal_status="",
        cosim_ideal_reason="",
    )
    if walk is None:
        out["cosim_status"] = MISSING
        return out
    out["cosim_status"] = walk.status
    if walk.status != WalkStatus.COMPLETED:
        out["cosim_reason"] = (walk.reason or "").splitlines()[0] if walk.reason else ""
    if summary is None:
        return out

    def num(key: str) -> float:
        v = summary.get(key)
        return float(v) if isinstance(v, (int, float)) else math.nan

    robot = summary.get("robot") or {}
    periodic = num("periodic_energy_per_metre_J_per_m") if summary.get("periodic") else math.nan
    out.update(
        cosim_steps=summary.get("steps_completed", math.nan),
        cosim_distance_m=num("distance_m"),
        cosim_E_el_J=num("E_el_J"),
        cosim_E_mech_J=num("E_mech_J"),
        cosim_E_loss_J=num("E_loss_J"),
        cosim_E_stored_delta_J=num("E_stored_delta_J"),
        cosim_E_unmet_J=sum(float(j.get("E_unmet") or 0.0) for j in summary.get("joints", [])),
        cosim_energy_per_metre=num("energy_per_metre_J_per_m"),
        cosim_last_step_energy_per_metre=num("last_step_energy_per_metre_J_per_m"),
        cosim_periodic_energy_per_metre=periodic,
        cosim_cost_of_transport=num("cost_of_transport"),
        cosim_tracking_error_max_rad=num("tracking_error_max_rad"),
        cosim_balance_residual=float(robot.get("residual_rel", math.nan) or math.nan),
        cosim_E_impact_J=float(robot.get("E_impact_loss", math.nan) or math.nan),
        cosim_E_spring_switch_J=float(robot.get("E_spring_switch", 0.0) or 0.0),
        cosim_E_friction_J=-float(robot.get("W_friction", 0.0) or 0.0),
        cosim_off_flat_touchdowns=summary.get("off_flat_touchdowns", 0),
    )
    if shortfall := summary.get("torque_shortfall"):
        out.update(
            cosim_shortfall_joint=shortfall["joint"],
            cosim_shortfall_demand_Nm=float(shortfall["demand"]),
            cosim_shortfall_delivered_Nm=float(shortfall["delivered"]),
            cosim_shortfall_t_s=float(shortfall["t"]),
            cosim_shortfall_unmet_J=float(shortfall["unmet_J"]),
        )
    if ideal := summary.get(IDEAL_WALK):
        said = "" if ideal["status"] == WalkStatus.COMPLETED else (ideal.get("reason") or "")
        out.update(cosim_ideal_status=ideal["status"], cosim_ideal_reason=said)
    if walk.status == WalkStatus.COMPLETED and (problem := balance_failure(summary)):
        # the co-simulation's physics check: a walk whose balances do not close is not reported
        out.update(cosim_status=RECHECK_FAILED, cosim_reason=problem)
        return out
    ref = out["cosim_criterion_value"]
    if walk.status == WalkStatus.COMPLETED and isinstance(ref, float) and math.isfinite(ref) and ref != 0:
        out["cosim_vs_criterion_pct"] = 100.0 * (out["cosim_energy_per_metre"] - ref) / ref
    return out
