"""report.md's co-simulation section: each best optimum walked, beside the criterion that estimates its energy per
metre; why a walk stopped (:mod:`cosim.diagnosis`), and why its energy differs from the criterion where it does."""

from __future__ import annotations

import math

import pandas as pd

from cosim import WalkStatus
from cosim.actuators import JOINT_KIND
from cosim.diagnosis import STOP_WINDOW, TorqueShortfall
from cosim.energy import PERIODIC_METHOD, PERIODIC_TOLERANCE

from .every_joint import every_joint_lines, every_joint_sizing
from .markdown import fmt, fmt_count
from .spec_types import StudySpec, shown_actuator
from .store import UnitRecord

#: A walk whose energy per metre differs from its criterion by more than this (%) is explained in the report.
COSIM_DISAGREEMENT_PCT = 10.0


def _stop_diagnosis(spec: StudySpec, row) -> str:
    """``"; largest actuator torque error …; with the ideal actuator at every joint: …"`` for a stopped walk's report
    line (:mod:`cosim.diagnosis`), empty where the walk has neither."""
    assert spec.cosim is not None
    text = ""
    if isinstance(row.cosim_shortfall_joint, str) and row.cosim_shortfall_joint:
        shortfall = TorqueShortfall(
            row.cosim_shortfall_joint,
            spec.cosim.actuator_spec().name_for(JOINT_KIND[row.cosim_shortfall_joint]),
            row.cosim_shortfall_t_s,
            row.cosim_shortfall_demand_Nm,
            row.cosim_shortfall_delivered_Nm,
            row.cosim_shortfall_unmet_J,
            STOP_WINDOW,
        )
        text += f"; {shortfall.describe()}"
    if isinstance(row.cosim_ideal_status, str) and row.cosim_ideal_status:
        said = row.cosim_ideal_status
        if said != WalkStatus.COMPLETED:
            said += f" ({row.cosim_ideal_reason})"
        text += f"; with the ideal actuator at every joint: {said}"
    return text


def cosim_section(spec: StudySpec, table: pd.DataFrame, walks: list[UnitRecord]) -> list[str]:
    """report.md: each best optimum walked with the study's actuator, beside the criterion it estimates."""
    assert spec.cosim is not None
    lines = [
        "",
        f"## Co-simulation ({spec.cosim.label}, {spec.cosim.steps} steps, h = {spec.cosim.h:g} s)",
        "",
        "Each (case, speed)'s best optimum walked by the Exudyn biped with one actuator per physical joint. "
        "E/m: measured electrical energy per metre over the whole walk; periodic: the same over the periodic "
        "gait's cycle, the last two steps once a settling walk has brought the accumulators and other slow states "
        "to where the cycle returns them (the periodic steady state below); the criterion is the optimiser's "
        "estimate of the same quantity; Δ = 100 (E/m − criterion) / criterion. E/m is given for completed walks "
        "only (the table's cosim columns keep what a stopped walk measured).",
        "",
        "| case | v (m/s) | walk | steps | E/m (J/m) | periodic (J/m) | criterion | value (J/m) | Δ (%) "
        "| tracking (rad) | balance |",
        "|---|---:|---|---:|---:|---:|---|---:|---:|---:|---:|",
    ]
    for row in table.itertuples(index=False):
        lines.append(
            f"| {row.case} | {row.speed:g} | {row.cosim_status} | {fmt_count(row.cosim_steps)} | "
            f"{fmt(row.cosim_energy_per_metre if row.cosim_status == WalkStatus.COMPLETED else math.nan)} | "
            f"{fmt(row.cosim_periodic_energy_per_metre if row.cosim_status == WalkStatus.COMPLETED else math.nan)} | "
            f"{row.cosim_criterion} | {fmt(row.cosim_criterion_value)} | "
            f"{fmt(row.cosim_vs_criterion_pct, 1)} | {fmt(row.cosim_tracking_error_max_rad)} | "
            f"{fmt(row.cosim_balance_residual)} |"
        )
    slid = table[table["cosim_E_friction_J"].fillna(0.0) != 0.0]
    if len(slid):
        lines += [
            "",
            f"A rear toe or heel slid on the ground in {len(slid)} walks (`CoSimSettings.rear_toe_sliding`): a held "
            "toe or heel whose reaction left the friction cone (or that the ground could neither hold nor let go) "
            "slides with Coulomb friction until it stops or lets go. Its friction "
            f"loss (column `cosim_E_friction_J`) is at most {fmt(slid['cosim_E_friction_J'].max())} J, against "
            f"{fmt(slid['cosim_E_el_J'].min())} J and more of electrical energy in those walks.",
        ]
    lines += rocking_lines(table)
    lines += _stopped_lines(spec, table)
    if spec.cosim.also_every_joint:
        sized = every_joint_sizing(spec.cosim.actuator, spec.cosim.sizing) == "gait"
        lines += every_joint_lines(shown_actuator(spec.cosim.actuator), spec.cosim.steps, sized, table)
    lines += _coupling_lines(walks)
    lines += _periodic_lines(walks)
    lines += _storage_lines(walks)
    lines += _sizing_lines(spec, walks)
    by_key = {(w.key.case, w.key.speed): w for w in walks}
    far = table[table["cosim_vs_criterion_pct"].abs() > COSIM_DISAGREEMENT_PCT]
    if len(far):
        lines += ["", f"Where the walk and the criterion differ by more than {COSIM_DISAGREEMENT_PCT:g} %:", ""]
        for r in far.itertuples(index=False):
            lines.append(f"- {r.case} at {r.speed:g} m/s: {_disagreement(r, by_key.get((r.case, r.speed)))}")
    return lines


def rocking_lines(table: pd.DataFrame) -> list[str]:
    """The walks whose swing foot touched down off flat and rocked onto its sole (``[cosim] rocking_landing``): how
    many, how many of them completed, and the most such touchdowns in one walk; nothing where there were none."""
    counts = table["cosim_off_flat_touchdowns"] if "cosim_off_flat_touchdowns" in table else pd.Series(dtype=float)
    rocked = table[counts.fillna(0) > 0]
    if not len(rocked):
        return []
    done = int((rocked["cosim_status"] == WalkStatus.COMPLETED).sum())
    return [
        "",
        f"A swing foot touched down off flat, on its toe or heel, in {len(rocked)} walks, {done} of them completed "
        "(`[cosim] rocking_landing`): held on that end, it rocked onto its sole, the other end's touchdown being the "
        f"landing; up to {fmt_count(rocked['cosim_off_flat_touchdowns'].max())} such touchdowns in one walk (column "
        "`cosim_off_flat_touchdowns`).",
    ]


def _coupling_lines(walks: list[UnitRecord]) -> list[str]:
    """What the walks' coupling gave up (a downgraded coupling, a missing step mean: ``coupling_notes`` of their
    summaries) and how many warnings their FMUs logged (``fmu_warnings``, the messages in each walk's fmu_log.csv)."""
    notes: dict[str, list[str]] = {}
    warned = []
    for walk in walks:
        summary = walk.cosim_summary() or {}
        where = f"{walk.key.case} at {walk.key.speed:g} m/s"
        for note in summary.get("coupling_notes") or []:
            notes.setdefault(note, []).append(where)
        if summary.get("fmu_warnings"):
            warned.append(f"{where} ({summary['fmu_warnings']})")
    lines = []
    if notes:
        lines += ["", "Coupling:", ""]
        lines += [f"- {note} ({', '.join(at)})" for note, at in notes.items()]
    if warned:
        lines += ["", f"FMU warnings (each walk's `fmu_log.csv` lists them): {', '.join(warned)}."]
    return lines


def _periodic_lines(walks: list[UnitRecord]) -> list[str]:
    """Each walk's periodic energy per metre (``cosim.energy.periodic_cycle``: a settling walk, then the last two
    steps measured) and whether its stored energy came back to where the cycle started."""
    rows = []
    for walk in sorted(walks, key=lambda w: (w.key.case, w.key.speed)):
        summary = walk.cosim_summary() or {}
        if summary.get("periodic_steps"):
            steps = "–".join(str(k + 1) for k in summary["periodic_steps"])
            rows.append(
                f"| {walk.key.case} | {walk.key.speed:g} | {steps} | "
                f"{fmt(summary.get('periodic_energy_per_metre_J_per_m'))} | "
                f"{fmt(summary.get('periodic_E_stored_delta_J'))} | {'yes' if summary.get('periodic') else 'no'} |"
            )
    if not rows:
        return []
    return [
        "",
        f"Periodic steady state ({PERIODIC_METHOD}; periodic: the cycle's ΔE_stored within "
        f"{PERIODIC_TOLERANCE:g} of its E_el):",
        "",
        "| case | v (m/s) | measured steps | periodic E/m (J/m) | ΔE_stored (J) | periodic |",
        "|---|---:|---|---:|---:|---|",
        *rows,
    ]


#: The losses by kind of the working-mode table (cosim.energy.joint_mode_table), in this order where a walk has them.
LOSS_KINDS = ("motor", "pump", "leak", "valve", "relief", "friction")


def _storage_lines(walks: list[UnitRecord]) -> list[str]:
    """Each walk with a storing joint: per physical joint with an actuator model (losses or storage; not an ideal
    one) and working mode, E_el, what went into the accumulator (E_stored_in), what came back (E_reused), and the
    losses by kind (``energy_joints.csv``)."""
    rows = []
    for walk in sorted(walks, key=lambda w: (w.key.case, w.key.speed)):
        path = walk.path / "energy_joints.csv"
        if not path.is_file():
            continue
        joints = pd.read_csv(path)
        if "E_stored_in" not in joints or not (joints["working_mode"] == "storage").any():
            continue
        modelled = (joints["E_loss"].abs() > 0) | (joints["E_stored_in"].abs() > 0) | (joints["E_reused"].abs() > 0)
        for j in joints[modelled].itertuples(index=False):
            losses = " / ".join(fmt(getattr(j, f"E_loss_{k}", math.nan)) for k in LOSS_KINDS)
            rows.append(
                f"| {walk.key.case} | {walk.key.speed:g} | {j.joint} | {j.working_mode} | {fmt(j.E_el)} | "
                f"{fmt(j.E_stored_in)} | {fmt(j.E_reused)} | {losses} |"
            )
    if not rows:
        return []
    return [
        "",
        "Storage and re-use per joint (the joints with an actuator model; J over the walk; losses: "
        + " / ".join(LOSS_KINDS)
        + "):",
        "",
        "| case | v (m/s) | joint | mode | E_el | E_stored_in | E_reused | losses |",
        "|---|---:|---|---|---:|---:|---:|---|",
        *rows,
    ]


#: The sized IEHA parameters the report shows (the rest are in each walk's summary.json, ``actuator_parameters``).
SIZED_SHOWN = ("P_limit", "D_a", "T_coulomb", "T_drag", "V0_acc")


def _sizing_lines(spec: StudySpec, walks: list[UnitRecord]) -> list[str]:
    """With ``[cosim] sizing = "gait"``: each walk's sized IEHA knee (fmus/README.md, "Sizing from a gait")."""
    assert spec.cosim is not None
    if spec.cosim.sizing != "gait":
        return []
    rows = []
    for walk in sorted(walks, key=lambda w: (w.key.case, w.key.speed)):
        params = (walk.cosim_summary() or {}).get("actuator_parameters") or {}
        for kind, values in sorted(params.items()):
            if "D_a" in values:  # sized (an IEHA joint), not only the study's own parameters
                cells = " | ".join(fmt(values.get(name, math.nan)) for name in SIZED_SHOWN)
                rows.append(f"| {walk.key.case} | {walk.key.speed:g} | {kind} | {cells} |")
    if not rows:
        return []
    return [
        "",
        "The IEHAs sized from each walked optimum (`cosim.sizing_from_gait`: the motor for C_hex physical, or with "
        "storage for the P of (6.20), and an accumulator for the rest; SI units):",
        "",
        "| case | v (m/s) | joint | " + " | ".join(SIZED_SHOWN) + " |",
        "|---|---:|---|" + "---:|" * len(SIZED_SHOWN),
        *rows,
    ]


def _stopped_lines(spec: StudySpec, table: pd.DataFrame) -> list[str]:
    """The walks that did not complete, each with its stop's diagnosis, and how many of them the ideal actuators
    complete."""
    assert spec.cosim is not None
    stopped = table[table["cosim_status"] != WalkStatus.COMPLETED]
    if not len(stopped):
        return []
    lines = ["", "Walks that did not complete:", ""]
    lines += [
        f"- {r.case} at {r.speed:g} m/s: {r.cosim_status}: {r.cosim_reason}{_stop_diagnosis(spec, r)}"
        for r in stopped.itertuples(index=False)
    ]
    compared = stopped[stopped["cosim_ideal_status"].fillna("") != ""]
    if len(compared):
        ideal_ok = int((compared["cosim_ideal_status"] == WalkStatus.COMPLETED).sum())
        rest = len(compared) - ideal_ok
        text = (
            f"Of the {len(compared)} walks that stopped with an actuator FMU at some joint, {ideal_ok} "
            f"complete {spec.cosim.steps} steps with the ideal actuator (torque = demand) at every joint: those "
            "stops are the actuators', whose largest torque error before the stop is given above "
            "(`cosim.diagnosis`)."
        )
        if rest:
            text += (
                f" The other {rest} stop{'s' if rest == 1 else ''} with ideal actuators too: there the gait or "
                "the co-simulation is the cause."
            )
        lines += ["", text]
    return lines


#: A walk that spends more than its criterion: the measured parts the criterion does not count, largest first,
#: are named as the reason when the largest, or the two largest together, make up this share of the excess ...
EXCESS_EXPLAINED = 0.8
#: ... or the largest alone makes up this share.
EXCESS_DOMINANT = 0.5


def _excess_parts(row, gap: float) -> list[str]:
    """The parts of a walk's excess over its criterion (``gap`` > 0, J) that the criterion does not count: the
    actuators' losses and the energy still in the IEHA accumulators at the end (charged from E_el, not yet
    re-used). The largest if it makes up :data:`EXCESS_EXPLAINED` of the gap, else the two largest if together
    they do, else the largest if it makes up :data:`EXCESS_DOMINANT`; else none."""
    parts = {
        "actuator losses the criterion does not count": row.cosim_E_loss_J,
        "energy charged into the IEHA accumulators and still there at the end (bought with E_el, not yet re-used)": (
            row.cosim_E_stored_delta_J
        ),
    }
    ranked = sorted(((v, k) for k, v in parts.items() if math.isfinite(v) and v > 0.0), reverse=True)
    if not ranked:
        return []
    (top, top_name), rest = ranked[0], ranked[1:]
    if top >= EXCESS_EXPLAINED * gap:
        return [top_name]
    if rest and top + rest[0][0] >= EXCESS_EXPLAINED * gap:
        return [top_name, rest[0][1]]
    return [top_name] if top >= EXCESS_DOMINANT * gap else []


def _disagreement(row, walk: UnitRecord | None) -> str:
    """The reason found for a walk's energy differing from its criterion: the measured parts, per metre."""
    dist = row.cosim_distance_m
    gap = (row.cosim_energy_per_metre - row.cosim_criterion_value) * dist
    parts = {"actuator losses": row.cosim_E_loss_J, "impacts": row.cosim_E_impact_J}
    if row.cosim_E_spring_switch_J:  # energy no actuator supplied: the support-leg spring engaged deflected
        parts["spring engagement at the leg exchanges"] = row.cosim_E_spring_switch_J
    stored = row.cosim_E_stored_delta_J
    if math.isfinite(stored) and abs(stored) > 1e-3 * max(abs(row.cosim_E_el_J), 1e-9):
        # E_el counts what charged the IEHA accumulators; what is still in them at the end was bought, not spent
        parts["left in the accumulators (ΔE_stored)"] = stored
    losses: dict[str, float] = {}
    if walk is not None and (walk.path / "energy_joints.csv").is_file():
        joints = pd.read_csv(walk.path / "energy_joints.csv")
        losses = {c.removeprefix("E_loss_"): float(joints[c].sum()) for c in joints.columns if c.startswith("E_loss_")}
        parts["positive work W+"] = float(joints["W_pos"].sum())
        parts["braking work |W−|"] = -float(joints["W_neg"].sum())
    text = f"{row.cosim_vs_criterion_pct:+.1f} %, Δ = {gap / dist:+.3g} J/m. Measured per metre: "
    text += ", ".join(f"{k} {v / dist:.3g}" for k, v in parts.items() if math.isfinite(v))
    if losses:
        top = sorted(losses.items(), key=lambda kv: -abs(kv[1]))[:3]
        text += " (losses: " + ", ".join(f"{k} {v / dist:.3g}" for k, v in top) + ")"
    if math.isfinite(row.cosim_tracking_error_max_rad) and row.cosim_tracking_error_max_rad > 1e-2:
        text += f"; tracking effort: the joints left the plan by up to {row.cosim_tracking_error_max_rad:.3g} rad"
    if math.isfinite(row.cosim_E_unmet_J) and row.cosim_E_unmet_J > 0:
        text += f"; {row.cosim_E_unmet_J / dist:.3g} J/m demanded but not delivered (power limit)"
    spring = row.cosim_E_spring_switch_J if math.isfinite(row.cosim_E_spring_switch_J) else 0.0
    if gap < 0 and spring >= 0.5 * -gap:
        text += (
            ". Reason: the spring engaged deflected at every leg exchange gives energy no actuator supplies "
            "(E_spring_switch), which the criterion does not see"
        )
    elif gap > 0 and (explained := _excess_parts(row, gap)):
        text += ". Reason: " + " and ".join(explained)
    elif gap > 0 and math.isfinite(row.cosim_tracking_error_max_rad) and row.cosim_tracking_error_max_rad > 1e-2:
        text += ". Reason: tracking effort"
    elif gap < 0 and parts.get("braking work |W−|", 0.0) >= 0.5 * -gap:
        text += (
            ". Reason: the criterion counts braking work as spent (C_E = ∫ Σ |Γ θ̇| dt / d, (4.15)); the drive draws"
            " little or no electrical energy while it brakes (its chopper burns, or regeneration returns, that work)"
        )
    else:
        text += ". Reason: impacts and the difference of the walked gait from the plan"
    return text + "."
