"""Energy accounting of a co-simulated walk: pure functions of recorded signals (thesis §6.4, (6.4)–(6.16)).

Per physical joint × working mode (:func:`joint_mode_table`), from the actuators' cumulative outputs
of the common FMU interface (``fmus/README.md``): over every communication interval the increments of
E_el, E_mech, E_stored, E_loss (and the model's own E_loss_* and accumulator flows) are added to the
working mode of that interval. Each FMU's own balance E_el − E_mech − ΔE_stored − E_loss = 0 therefore
closes per row to rounding.

Whole robot (:func:`robot_balance`): the change of mechanical energy E = T + V_g + V_springs
((3.3), (3.5), (3.23)) equals the actuator work on the joints minus the kinetic energy lost in the
impacts (3.35). The work uses the torque Exudyn's trapezoidal rule actually applied: a torque held
over step k acts as (Γ_k−1 + Γ_k)/2, except on the first step of a phase and on the located last step,
which start from freshly computed accelerations (:class:`cosim.master.Controller`). With the look-ahead
coupling's interface damper (:mod:`cosim.interface_damping`) the torque that acted is Γ + c (ω_k − θ̇)
(:func:`applied_torque`); the FMUs' own E_mech integrate the rate they were given over each step (held; with the
step-mean torque the rate predicted for the time it acts, :mod:`cosim.master`), and the difference per joint is the
coupling residual (:func:`coupling_table`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from .actuators import PHYSICAL_JOINTS, role_maps

#: Issue #7: every actuator's balance E_el − E_mech − ΔE_stored − E_loss closes per joint × mode row to this
#: (relative); the FMUs close it to ≤ 2e-13 per step (fmus/README.md), so 10³ steps stay far below.
JOINT_BALANCE_TOLERANCE = 1e-6
#: Issue #7: the whole-robot balance ΔE = W − E_impact closes to this share of the gross work.
ROBOT_BALANCE_TOLERANCE = 1e-2


def balance_failure(summary: dict) -> str:
    """Why a walk's energy balances do not close (empty if they do), from its ``summary.json`` record
    (:func:`cosim.output.summary`): a joint × mode row over :data:`JOINT_BALANCE_TOLERANCE`, or the robot over
    :data:`ROBOT_BALANCE_TOLERANCE`. The study report marks such a walk ``recheck_failed`` (issue #9)."""
    rows = [j for j in summary.get("joints") or [] if isinstance(j.get("residual_rel"), (int, float))]
    worst = max(rows, key=lambda j: abs(j["residual_rel"]), default=None)
    if worst is not None and not abs(worst["residual_rel"]) <= JOINT_BALANCE_TOLERANCE:
        return (
            f"energy balance of {worst.get('joint')} ({worst.get('working_mode')}) does not close: "
            f"{worst['residual_rel']:.2e} > {JOINT_BALANCE_TOLERANCE:g} (relative)"
        )
    robot = (summary.get("robot") or {}).get("residual_rel")
    if not isinstance(robot, (int, float)) or not abs(robot) <= ROBOT_BALANCE_TOLERANCE:
        return f"robot energy balance does not close: residual {robot} > {ROBOT_BALANCE_TOLERANCE:g} of the gross work"
    return ""


#: Cumulative outputs summed per interval (J), when the actuator has them.
ENERGY_OUTPUTS: tuple[str, ...] = ("E_el", "E_mech", "E_stored", "E_loss", "E_unmet", "E_acc_in", "E_acc_out")


def interval_increments(log: pd.DataFrame, joint: str, names: tuple[str, ...]) -> pd.DataFrame:
    """Increments of the cumulative outputs ``names`` of ``joint`` over each logged interval, with the
    interval's working mode (the row that ends it; see :func:`cosim.master.actuator_log`)."""
    if len(log) < 2:
        return pd.DataFrame(columns=["working_mode", *names])
    data = {"working_mode": log[f"{joint}.working_mode"].to_numpy()[1:]}
    for name in names:
        data[name] = np.diff(log[f"{joint}.{name}"].to_numpy(dtype=float))
    return pd.DataFrame(data)


def joint_mode_table(log: pd.DataFrame, output_names: tuple[str, ...]) -> pd.DataFrame:
    """Energy balance per physical joint × working mode (J).

    Columns: ``joint``, ``working_mode``, ``duration_s``, ``E_el`` (electrical in), ``W_pos``, ``W_neg``
    (mechanical work on the joint, positive and negative parts of the per-interval increments),
    ``E_mech`` = W_pos + W_neg, ``dE_stored`` (change of stored energy), ``E_stored_in`` / ``E_reused``
    (accumulator energy in / out, IEHA), ``E_loss`` and every ``E_loss_<kind>`` the actuator reports,
    ``E_unmet``, ``residual`` = E_el − E_mech − dE_stored − E_loss and ``residual_rel`` = |residual| /
    (|E_el| + |E_mech| + |dE_stored| + E_loss) (0 when all are 0).
    """
    losses = tuple(n for n in output_names if n.startswith("E_loss_"))
    names = tuple(n for n in (*ENERGY_OUTPUTS, *losses) if n in output_names)
    t = log["t"].to_numpy(dtype=float) if len(log) else np.zeros(0)
    dt = np.diff(t)
    rows = []
    for joint in PHYSICAL_JOINTS:
        have = tuple(n for n in names if f"{joint}.{n}" in log)
        inc = interval_increments(log, joint, have)
        for n in names:
            if n not in inc:
                inc[n] = 0.0
        inc["dt"] = dt
        for mode, part in inc.groupby("working_mode", sort=True):
            if mode == "":
                continue
            w = part["E_mech"].to_numpy()
            row = {
                "joint": joint,
                "working_mode": mode,
                "duration_s": float(part["dt"].sum()),
                "E_el": float(part["E_el"].sum()),
                "W_pos": float(w[w > 0].sum()),
                "W_neg": float(w[w < 0].sum()),
                "E_mech": float(w.sum()),
                "dE_stored": float(part["E_stored"].sum()),
                "E_stored_in": float(part["E_acc_in"].sum()) if "E_acc_in" in part else 0.0,
                "E_reused": float(part["E_acc_out"].sum()) if "E_acc_out" in part else 0.0,
                "E_loss": float(part["E_loss"].sum()),
                **{n: float(part[n].sum()) for n in losses},
                "E_unmet": float(part["E_unmet"].sum()) if "E_unmet" in part else 0.0,
            }
            row["residual"] = row["E_el"] - row["E_mech"] - row["dE_stored"] - row["E_loss"]
            scale = abs(row["E_el"]) + abs(row["E_mech"]) + abs(row["dE_stored"]) + abs(row["E_loss"])
            row["residual_rel"] = abs(row["residual"]) / scale if scale > 0 else 0.0
            rows.append(row)
    return pd.DataFrame(rows)


def _trapezoid_intervals(phase: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Over each sample interval k ``(n − 1,)``: ``inside`` (both ends in one phase; the impact between two
    phases carries no torque) and ``fresh`` (the first interval of a phase or its located last one, which
    start from freshly computed accelerations and so carry their own start torque)."""
    phase = np.asarray(phase)
    n = phase.shape[0]
    if n < 2:
        return np.zeros(0, dtype=bool), np.zeros(0, dtype=bool)
    inside = phase[1:] == phase[:-1]
    first = np.concatenate(([True], phase[1 : n - 1] != phase[: n - 2]))
    last = np.concatenate((phase[2:] != phase[: n - 2], [True]))
    return inside, first | last


def effective_torque(gamma_held: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """Torque acting over each sample interval ``(n − 1, 6)`` under Exudyn's trapezoidal rule.

    Args:
        gamma_held: ``(n, 6)`` the torque held from each sample on.
        phase: ``(n,)`` the phase of each sample; an interval between two phases (the impact) has no
            torque. Within a phase of m samples: interval 0 and the last (located) interval carry
            their own held torque, interval k in between (Γ_k−1 + Γ_k)/2 (module docstring).
    """
    inside, fresh = _trapezoid_intervals(phase)
    start = gamma_held[:-1]
    previous = np.concatenate((start[:1], start[:-1]))  # Γ_k−1 (row 0 is fresh, its value unused)
    out = np.where(fresh[:, None], start, 0.5 * (previous + start))
    return np.where(inside[:, None], out, 0.0)


def applied_torque(timeseries: pd.DataFrame) -> np.ndarray:
    """Torque (role 1..6) that acted on the plant over each sample interval ``(n − 1, 6)``.

    Without the interface damper (no ``c_iface_i`` columns, or all 0) this is :func:`effective_torque` of the
    held ``Gamma_i``. With it (:class:`cosim.master.CoSimSettings` ``interface_damping``), the torque at the
    end of step k is F_k = Γ_k + c_k (ω_k − θ̇_k+1) (``c_iface_i``, ``omega_iface_i``, ``dtheta_i``), and the
    trapezoidal rule applies ½ (start + F_k), the start being F_k−1 inside a phase and Γ_k (the damper is 0
    at θ̇ = ω_k) on the first step of a phase and on the located last step (fresh accelerations), as in
    :func:`effective_torque`.
    """
    gamma = timeseries[[f"Gamma_{i}" for i in range(1, 7)]].to_numpy(dtype=float)
    phase = timeseries["phase"].to_numpy()
    if "c_iface_1" not in timeseries:
        return effective_torque(gamma, phase)
    c = np.nan_to_num(timeseries[[f"c_iface_{i}" for i in range(1, 7)]].to_numpy(dtype=float))
    if not np.any(c):
        return effective_torque(gamma, phase)
    w = np.nan_to_num(timeseries[[f"omega_iface_{i}" for i in range(1, 7)]].to_numpy(dtype=float))
    rate = timeseries[[f"dtheta_{i}" for i in range(1, 7)]].to_numpy(dtype=float)
    inside, fresh = _trapezoid_intervals(phase)
    end = gamma[:-1] + c[:-1] * (w[:-1] - rate[1:])  # F_k, the torque at the end of step k
    previous = np.concatenate((end[:1], end[:-1]))  # F_k−1 (row 0 is fresh, its value unused)
    start = np.where(fresh[:, None], gamma[:-1], previous)
    return np.where(inside[:, None], 0.5 * (start + end), 0.0)


def coupling_table(timeseries: pd.DataFrame, log: pd.DataFrame) -> pd.DataFrame:
    """Per physical joint: the work the plant received against the FMU's own E_mech (J).

    ``W_plant`` is Σ applied torque · Δθ (:func:`applied_torque`, the work used in :func:`robot_balance`),
    ``W_damper`` the part of it due to the interface damper (W_plant − the work of the held FMU torques
    alone), ``E_mech`` the FMU's cumulative output over the walk (∫ τ_fmu ω_k dt with its held ω_k, used in
    :func:`joint_mode_table`); ``residual`` = W_plant − E_mech is the coupling residual (the energy the
    discrete coupling created or removed at that joint), ``residual_rel`` = |residual| / Σ |interval work|.
    """
    theta = timeseries[[f"theta_{i}" for i in range(1, 7)]].to_numpy(dtype=float)
    gamma = timeseries[[f"Gamma_{i}" for i in range(1, 7)]].to_numpy(dtype=float)
    phase = timeseries["phase"].to_numpy()
    same = (phase[1:] == phase[:-1])[:, None]
    d_theta = np.diff(theta, axis=0) * same
    work = applied_torque(timeseries) * d_theta
    held = effective_torque(gamma, phase) * d_theta
    # The physical stance leg of each interval (the master's record at its start sample).
    stance = timeseries["stance_leg_phys"].ffill().to_numpy()[:-1]
    rows = []
    for j, joint in enumerate(PHYSICAL_JOINTS):
        w_j = np.zeros(len(work))
        h_j = np.zeros(len(work))
        for leg in ("left", "right"):
            sel = stance == leg
            role = role_maps(leg)[0][j]
            w_j[sel] = work[sel, role]
            h_j[sel] = held[sel, role]
        e_mech = log[f"{joint}.E_mech"].to_numpy(dtype=float) if f"{joint}.E_mech" in log else np.zeros(2)
        row: dict[str, Any] = {
            "joint": joint,
            "W_plant": float(w_j.sum()),
            "W_damper": float(w_j.sum() - h_j.sum()),
            "E_mech": float(e_mech[-1] - e_mech[0]) if len(e_mech) else 0.0,
        }
        row["residual"] = row["W_plant"] - row["E_mech"]
        gross = float(np.abs(w_j).sum())
        row["residual_rel"] = abs(row["residual"]) / gross if gross > 0 else 0.0
        rows.append(row)
    return pd.DataFrame(rows)


def _impact_terms(events: pd.DataFrame, t_last: float, phase: np.ndarray) -> tuple[float, float]:
    """The kinetic energy the impacts took and the energy their levelling changed, up to the walk's last sample."""
    if not len(events):
        return 0.0, 0.0
    done = events[events["t"] <= t_last + 1e-12]
    # The impacts at the very end count only if the walk recorded their post-impact row: a walk that ends at its
    # last touchdown has not, and there may be two (a flat touchdown whose old stance toe the ground catches).
    at_end = (done["t"] >= t_last - 1e-12).to_numpy()
    if at_end.any() and phase[-1] == phase[-2]:
        done = done[~at_end]
    loss = float((done["ke_minus"] - done["ke_plus"]).sum())
    levelling = float(done["E_level"].sum()) if "E_level" in done else 0.0
    return loss, levelling


def robot_balance(timeseries: pd.DataFrame, events: pd.DataFrame) -> dict[str, float]:
    """Whole-robot balance: ΔE = W_act − E_impact + residual (module docstring).

    Args:
        timeseries: :attr:`cosim.master.CoSimResult.timeseries` (``t``, ``phase``, ``theta_i``,
            ``Gamma_i``, ``E_robot``).
        events: the impacts (``t``, ``ke_minus``, ``ke_plus``); only those up to the last sample count.

    ΔE = W_act − E_impact + E_spring_switch + W_friction + E_levelling + residual, where E_spring_switch is what
    a support-leg spring (case B1) gains at the leg exchanges, engaged deflected on the new stance joint (3.23;
    no actuator supplies it; the jumps of ``E_springs``), W_friction ≤ 0 a sliding rear toe's work
    (``CoSimSettings.rear_toe_sliding``), and E_levelling the energy that putting a tangential touchdown on the
    ground changes (the events' ``E_level``).

    Returns:
        ``dE_robot``, ``W_actuators``, ``W_pos``, ``W_neg``, ``E_impact_loss``, ``E_spring_switch``, ``W_friction``,
        ``E_levelling``, ``residual`` (J) and ``residual_rel`` = |residual| / (W_pos − W_neg + E_impact_loss +
        |E_spring_switch| + |W_friction| + |E_levelling|).
    """
    keys = (
        "dE_robot",
        "W_actuators",
        "W_pos",
        "W_neg",
        "E_impact_loss",
        "E_spring_switch",
        "W_friction",
        "E_levelling",
        "residual",
        "residual_rel",
    )
    if len(timeseries) < 2:
        return dict.fromkeys(keys, 0.0)
    theta = timeseries[[f"theta_{i}" for i in range(1, 7)]].to_numpy(dtype=float)
    phase = timeseries["phase"].to_numpy()
    same = phase[1:] == phase[:-1]
    work = applied_torque(timeseries) * np.diff(theta, axis=0) * same[:, None]
    loss, levelling = _impact_terms(events, float(timeseries["t"].iloc[-1]), phase)
    energy = timeseries["E_robot"].to_numpy(dtype=float)
    d_e = float(energy[-1] - energy[0])
    w = float(work.sum())
    w_pos, w_neg = float(work[work > 0].sum()), float(work[work < 0].sum())
    switch = 0.0
    if "E_springs" in timeseries:
        springs = timeseries["E_springs"].to_numpy(dtype=float)
        switch = float(np.diff(springs)[~same].sum())  # the jumps across the phase boundaries
    friction = 0.0
    if "W_friction" in timeseries:
        cumulative = timeseries["W_friction"].to_numpy(dtype=float)
        friction = float(cumulative[-1] - cumulative[0])
    residual = d_e - (w - loss + switch + friction + levelling)
    scale = w_pos - w_neg + loss + abs(switch) + abs(friction) + abs(levelling)
    return dict(
        zip(
            keys,
            (
                d_e,
                w,
                w_pos,
                w_neg,
                loss,
                switch,
                friction,
                levelling,
                residual,
                abs(residual) / scale if scale > 0 else 0.0,
            ),
            strict=True,
        )
    )


#: Columns of :func:`step_table` (and, per loss kind an actuator reports, ``E_loss_<kind>_J``).
STEP_COLUMNS: tuple[str, ...] = (
    "step",
    "t_start",
    "t_end",
    "distance_m",
    "E_el_J",
    "E_mech_J",
    "E_loss_J",
    "E_stored_delta_J",
    "complete",
)
#: The cumulative joint outputs whose increments over a step make its parts: E_el = E_mech + E_loss + ΔE_stored per
#: joint (the FMU's balance), and E_loss is split by the kinds the actuators report.
_STEP_PARTS = {"E_el_J": "E_el", "E_mech_J": "E_mech", "E_loss_J": "E_loss", "E_stored_delta_J": "E_stored"}


def _loss_kinds(timeseries: pd.DataFrame) -> list[str]:
    """The loss kinds (``motor``, ``pump``, …) any joint reports as a cumulative ``<joint>.E_loss_<kind>``."""
    kinds: list[str] = []
    for column in timeseries.columns:
        joint, _, name = column.partition(".")
        if joint in PHYSICAL_JOINTS and name.startswith("E_loss_") and name[7:] not in kinds:
            kinds.append(name[7:])
    return kinds


def step_table(timeseries: pd.DataFrame, completed: bool) -> pd.DataFrame:
    """Electrical energy and its parts per walking step, from the samples' cumulative outputs.

    A step runs from its first sample to its touchdown (its last sample, pre-impact); its distance is the hip's
    travel in x over it. A step is complete when the walk went through its touchdown: every step before the last
    one, and the last one when the walk ``completed``. The steps' E_el add up to the walk's (the joints' E_el,
    counted from t = 0). Its parts: the joints' net mechanical work ``E_mech_J``, their losses ``E_loss_J`` and by
    kind ``E_loss_<kind>_J``, and the change of their stored energy; per joint E_el = E_mech + E_loss + ΔE_stored.
    """
    needed = ["t", "step", "x_origin", "q_x_h", *(f"{j}.E_el" for j in PHYSICAL_JOINTS)]
    if not len(timeseries) or any(c not in timeseries for c in needed):
        return pd.DataFrame(columns=list(STEP_COLUMNS))
    parts = {**_STEP_PARTS, **{f"E_loss_{k}_J": f"E_loss_{k}" for k in _loss_kinds(timeseries)}}

    def summed(output: str) -> np.ndarray | float:
        cols = [f"{j}.{output}" for j in PHYSICAL_JOINTS if f"{j}.{output}" in timeseries]
        return timeseries[cols].to_numpy().sum(axis=1) if cols else 0.0

    frame = pd.DataFrame(
        {
            "step": timeseries["step"].to_numpy(),
            "t": timeseries["t"].to_numpy(),
            "x": (timeseries["x_origin"] + timeseries["q_x_h"]).to_numpy(),
            **{name: summed(output) for name, output in parts.items()},
        }
    )
    g = frame.groupby("step", sort=True)
    first, last = g.first(), g.last()
    steps = first.index.to_numpy()
    out = pd.DataFrame(
        {
            "step": steps,
            "t_start": first["t"].to_numpy(),
            "t_end": last["t"].to_numpy(),
            "distance_m": (last["x"] - first["x"]).to_numpy(),
            **{name: (last[name] - first[name]).to_numpy() for name in parts},
            "complete": (steps < steps.max()) | bool(completed),
        }
    )
    return out[[*STEP_COLUMNS, *(c for c in parts if c not in STEP_COLUMNS)]]


def totals(
    table: pd.DataFrame,
    robot: dict[str, float],
    steps: int,
    distance: float,
    weight: float,
    per_step: pd.DataFrame | None = None,
) -> dict:
    """Totals of a walk: electrical, mechanical, stored, lost (J), per step, per metre and the specific
    cost of transport E_el / (m g distance) (model.md §6, Table 2.1); with ``per_step`` (:func:`step_table`)
    also the last complete step's electrical energy per metre and accumulator change (NaN without one)."""
    e_el = float(table["E_el"].sum()) if len(table) else 0.0
    e_mech = float(table["E_mech"].sum()) if len(table) else 0.0
    e_stored = float(table["dE_stored"].sum()) if len(table) else 0.0
    e_loss = float(table["E_loss"].sum()) if len(table) else 0.0
    per_m = e_el / distance if distance > 0 else float("nan")
    return {
        "E_el_J": e_el,
        "E_mech_J": e_mech,
        "E_stored_delta_J": e_stored,
        "E_loss_J": e_loss,
        "E_impact_loss_J": robot.get("E_impact_loss", 0.0),
        "E_friction_loss_J": -robot.get("W_friction", 0.0),
        "E_el_per_step_J": e_el / steps if steps > 0 else float("nan"),
        "energy_per_metre_J_per_m": per_m,
        "cost_of_transport": per_m / weight if distance > 0 else float("nan"),
        "balance_residual": robot.get("residual_rel", 0.0),
        **_last_step(per_step),
        **periodic_cycle(per_step),
    }


#: The measured cycle's stored energy may change by at most this share of its electrical energy for the walk to be in
#: its periodic steady state (:func:`periodic_cycle`); measured 2.7e-5 on the main job's storage case at 0.4 m/s.
PERIODIC_TOLERANCE = 1e-3
#: How a walk reaches its periodic steady state (the summary's ``periodic_method``).
PERIODIC_METHOD = (
    "settling walk: the steps before the last two settle the accumulators and other slow states; the last two "
    "complete steps, one cycle of both legs, are measured"
)


def periodic_cycle(per_step: pd.DataFrame | None) -> dict:
    """The periodic gait's energy per metre: the last two complete steps (each physical joint once in each role, so
    a knee that stores in one stance spends in the next swing), after a settling walk of the steps before them; the
    stored energy's change over that cycle and whether it is within :data:`PERIODIC_TOLERANCE` of its E_el; and its
    parts per metre (``periodic_parts_J_per_m``: the :func:`step_table` parts, net mechanical work, each loss kind,
    the losses of no reported kind as ``E_loss_other``, and the stored energy's change), which add up to its E/m. NaN
    (and ``periodic`` False) with fewer than three complete steps: at least one to settle."""
    done = per_step[per_step["complete"].astype(bool)] if per_step is not None and len(per_step) else None
    if done is None or len(done) < 3:
        return {
            "periodic_energy_per_metre_J_per_m": float("nan"),
            "periodic_E_stored_delta_J": float("nan"),
            "periodic_steps": [],
            "periodic": False,
            "periodic_method": PERIODIC_METHOD,
            "periodic_parts_J_per_m": {},
        }
    cycle = done.iloc[-2:]
    e_el, dist, stored = (float(cycle[c].sum()) for c in ("E_el_J", "distance_m", "E_stored_delta_J"))
    return {
        "periodic_energy_per_metre_J_per_m": e_el / dist if dist > 0 else float("nan"),
        "periodic_E_stored_delta_J": stored,
        "periodic_steps": [int(k) for k in cycle["step"]],
        "periodic": bool(abs(stored) <= PERIODIC_TOLERANCE * abs(e_el)),
        "periodic_method": PERIODIC_METHOD,
        "periodic_parts_J_per_m": _parts(cycle, dist) if dist > 0 else {},
    }


def _parts(cycle: pd.DataFrame, distance: float) -> dict[str, float]:
    """The cycle's E_el per metre split into its parts (:func:`periodic_cycle`), keys without the ``_J`` suffix."""
    kinds = [c for c in cycle.columns if c.startswith("E_loss_") and c != "E_loss_J"]
    total = {c: float(cycle[c].sum()) for c in ("E_mech_J", "E_loss_J", "E_stored_delta_J", *kinds) if c in cycle}
    if "E_mech_J" not in total:  # a step table of E_el and distances only: no parts to give
        return {}
    parts = {"E_mech": total["E_mech_J"] / distance}
    parts.update({k.removesuffix("_J"): total[k] / distance for k in kinds})
    parts["E_loss_other"] = (total["E_loss_J"] - sum(total[k] for k in kinds)) / distance
    parts["E_stored_delta"] = total["E_stored_delta_J"] / distance
    return parts


def _last_step(per_step: pd.DataFrame | None) -> dict[str, float]:
    done = per_step[per_step["complete"].astype(bool)] if per_step is not None and len(per_step) else None
    if done is None or not len(done) or not done["distance_m"].iloc[-1] > 0:
        return {"last_step_energy_per_metre_J_per_m": float("nan"), "last_step_E_stored_delta_J": float("nan")}
    last = done.iloc[-1]
    return {
        "last_step_energy_per_metre_J_per_m": float(last["E_el_J"] / last["distance_m"]),
        "last_step_E_stored_delta_J": float(last["E_stored_delta_J"]),
    }
