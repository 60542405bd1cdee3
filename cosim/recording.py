"""What the torque law records: one :class:`StepRecord` per call (the demands, the torques and dampers handed to
Exudyn), the actuators' snapshots as the actuator log (the input of :mod:`cosim.energy`), and both attached to the
walk's samples."""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np
import pandas as pd

from .actuators import PHYSICAL_JOINTS, role_maps

#: Simulated time (s) between two calls of CoSimSettings.progress.
PROGRESS_INTERVAL = 0.05


class StepRecord(NamedTuple):
    """One call of the torque law, at the start of an Exudyn step (roles are the model's θ1..θ6)."""

    phase: int
    k: int
    t: float
    stance: str  # the physical stance leg
    torque_ref: np.ndarray  # Γ_ref by role (controller, guard, unlock lead)
    torque: np.ndarray  # Γ handed to Exudyn by role
    mode_codes: list[int]  # the FMU mode input per physical joint
    modes: tuple[str, ...]  # the working mode per physical joint
    c_iface: np.ndarray  # the interface damper by role (N·m·s/rad)
    omega_iface: np.ndarray  # its velocity offset by role (rad/s)
    zmp_guard: float  # the ZMP guard's change of the stance ankle's demand (N·m)


class Recorder:
    """The records of the walk's calls, and the progress callback (about every :data:`PROGRESS_INTERVAL`)."""

    def __init__(self, progress: Callable[[float, int], None] | None) -> None:
        self.records: list[StepRecord] = []
        self.progress = progress
        self.next_progress = 0.0

    def record(self, record: StepRecord) -> None:
        self.records.append(record)

    def report(self, t: float, steps: int) -> None:
        if self.progress is not None and t >= self.next_progress:
            self.progress(t, steps)
            self.next_progress = t + PROGRESS_INTERVAL


def actuator_log(law: object) -> pd.DataFrame:
    """The actuators' snapshots (``law.snapshots``, of ``law.acts``) as a table: ``t`` and per physical joint the Real
    outputs (cumulative energies at t), ``theta`` (physical angle at t), and ``torque_ref``, ``working_mode`` of the
    interval that *ends* at t (empty on the first row)."""
    snaps = law.snapshots  # type: ignore[attr-defined]
    acts = law.acts  # type: ignore[attr-defined]
    cols: dict[str, object] = {"t": np.array([s.t for s in snaps])}
    for j, joint in enumerate(PHYSICAL_JOINTS):
        outputs = np.array([s.outputs[j] for s in snaps])  # (m, n_out of this joint)
        for m, name in enumerate(acts[j].output_names):
            cols[f"{joint}.{name}"] = outputs[:, m]
        cols[f"{joint}.theta"] = np.array([s.theta[j] for s in snaps])
        cols[f"{joint}.torque_ref"] = np.array([s.torque_ref[j] for s in snaps])
        cols[f"{joint}.working_mode"] = [s.modes[j] for s in snaps]
    return pd.DataFrame(cols)


def records_only(records: list[StepRecord]) -> pd.DataFrame:
    """The timeline of a walk that an actuator failure ended inside the torque law (no samples to join)."""
    rows = [{"t": r.t, "phase": r.phase, "stance_leg": r.stance} for r in records]
    return pd.DataFrame(rows)


def records_table(records: list[StepRecord]) -> pd.DataFrame:
    """The records as columns keyed by (phase, k): the physical stance leg, and per role the demand
    ``Gamma_ref_i``, the torque handed to Exudyn ``Gamma_cmd_i``, the damper ``c_iface_i``, ``omega_iface_i``."""
    return pd.DataFrame(
        {
            "phase": [r.phase for r in records],
            "k": [r.k for r in records],
            "stance_leg_phys": [r.stance for r in records],
            **{f"Gamma_ref_{i + 1}": [r.torque_ref[i] for r in records] for i in range(6)},
            **{f"Gamma_cmd_{i + 1}": [r.torque[i] for r in records] for i in range(6)},
            **{f"c_iface_{i + 1}": [r.c_iface[i] for r in records] for i in range(6)},
            **{f"omega_iface_{i + 1}": [r.omega_iface[i] for r in records] for i in range(6)},
            "zmp_guard": [r.zmp_guard for r in records],
        }
    )


def attach_outputs(frame: pd.DataFrame, log: pd.DataFrame, acts: list, records: list[StepRecord]) -> pd.DataFrame:
    """Every actuator output at each sample (the last snapshot at or before its time), the physical
    angles, and the working mode and FMU mode input held from the sample on."""
    t_snap = log["t"].to_numpy()
    t = frame["t"].to_numpy()
    idx = np.clip(np.searchsorted(t_snap, t + 1e-12, side="right") - 1, 0, len(log) - 1)
    cols: dict[str, object] = {}
    for j, joint in enumerate(PHYSICAL_JOINTS):
        for name in (*acts[j].output_names, "theta"):
            cols[f"{joint}.{name}"] = log[f"{joint}.{name}"].to_numpy()[idx]
    cols |= _held_demands(frame, records)
    return pd.concat([frame, pd.DataFrame(cols, index=frame.index)], axis=1)


def _held_demands(frame: pd.DataFrame, records: list[StepRecord]) -> dict[str, object]:
    """Per physical joint the demand, FMU mode input and working mode held at each sample: its own call's record, or
    at a touchdown row the phase's last call (k − 1); NaN, −1 and empty where there is none."""
    row_of = {(r.phase, r.k): i for i, r in enumerate(records)}
    rows = np.array(
        [row_of.get((p, k), row_of.get((p, k - 1), -1)) for p, k in zip(frame["phase"], frame["k"], strict=True)],
        dtype=int,
    )
    held = rows >= 0
    at = np.where(held, rows, 0)
    n_rec = len(records)
    codes = np.array([r.mode_codes for r in records], dtype=int).reshape(n_rec, 6)
    modes = np.array([r.modes for r in records], dtype=object).reshape(n_rec, 6)
    role_ref = np.array([r.torque_ref for r in records], dtype=float).reshape(n_rec, 6)
    # Γ_phys = s Γ_role[index] with the record's stance leg (actuators.role_maps).
    maps = {leg: role_maps(leg) for leg in ("left", "right")}
    left = np.array([r.stance == "left" for r in records], dtype=bool)
    index = np.where(left[:, None], maps["left"][0], maps["right"][0])
    sign = np.where(left[:, None], maps["left"][1], maps["right"][1])
    phys_ref = sign * np.take_along_axis(role_ref, index, axis=1) if n_rec else np.zeros((0, 6))
    cols: dict[str, object] = {}
    for j, joint in enumerate(PHYSICAL_JOINTS):
        if n_rec:
            cols[f"{joint}.torque_ref"] = np.where(held, phys_ref[at, j], np.nan)
            cols[f"{joint}.mode"] = np.where(held, codes[at, j], -1)
            cols[f"{joint}.working_mode"] = np.where(held, modes[at, j], "").tolist()
        else:
            cols[f"{joint}.torque_ref"] = np.full(len(frame), np.nan)
            cols[f"{joint}.mode"] = np.full(len(frame), -1)
            cols[f"{joint}.working_mode"] = [""] * len(frame)
    return cols


__all__ = [
    "PROGRESS_INTERVAL",
    "Recorder",
    "StepRecord",
    "actuator_log",
    "attach_outputs",
    "records_only",
    "records_table",
]
