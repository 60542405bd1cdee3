"""The walk's time series: Exudyn's samples joined with the torque law's records, the role angles and rates, the
reference's angles, every actuator output and the robot's mechanical energy (:func:`cosim.master.run_cosim` lists
the columns)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from multibody import Biped
from multibody.kinematics import GENERAL_COORDINATES

from .recording import actuator_log, attach_outputs, records_table
from .reference import ReferenceGait

#: The general coordinates' and rates' names in the time series.
_COORDINATE_COLUMNS = {c: f"q_{c}" for c in GENERAL_COORDINATES} | {f"d{c}": f"dq_{c}" for c in GENERAL_COORDINATES}


def theta_general(qg: np.ndarray) -> np.ndarray:
    """Role angles θ1..θ6 (3.28) from general coordinates ``(n, 9)``."""
    qp1, qp2, q1, q2, q3, q4, q5 = (qg[:, i] for i in range(7))
    return np.column_stack([q1 - qp1, q2 - q1, q5 - q2, q3 - q5, q4 - q3, qp2 - q4])


def build_timeseries(
    samples: pd.DataFrame, qg: np.ndarray, theta: np.ndarray, law: object, reference: ReferenceGait
) -> tuple[pd.DataFrame, pd.DataFrame, np.ndarray]:
    """The time series, the actuator log and each row's time in its step, ``t_rel`` (s), from the walk's
    ``samples`` (their general coordinates ``qg`` and role angles ``theta``) and the torque ``law``'s records and
    snapshots; the general coordinates and rates are renamed ``q_*`` and ``dq_*``."""
    # The per-call records, keyed by (phase, k); the outputs after each sync are stored at the call.
    samples["k"] = samples.groupby("phase").cumcount()
    frame = samples.merge(records_table(law.records), on=["phase", "k"], how="left")  # type: ignore[attr-defined]
    dtheta = theta_general(samples[[f"d{c}" for c in GENERAL_COORDINATES]].to_numpy())  # linear in q
    for i in range(6):
        frame[f"theta_{i + 1}"] = theta[:, i]
        frame[f"dtheta_{i + 1}"] = dtheta[:, i]
    frame = frame.rename(columns={f"Gamma{i + 1}": f"Gamma_{i + 1}" for i in range(6)})
    tau = _add_reference_angles(frame, law.phase_starts, reference)  # type: ignore[attr-defined]
    # Actuator outputs at every sample: the snapshots taken at each sync, matched by time.
    log = actuator_log(law)
    frame = attach_outputs(frame, log, law.acts, law.records)  # type: ignore[attr-defined]
    # Mechanical energy of the robot (kinetic + gravity + springs), frame-independent in y.
    dqg = frame[[f"d{c}" for c in GENERAL_COORDINATES]].to_numpy()
    springs = reference.spring_model()
    frame["E_robot"] = Biped().energy(qg, dqg, support="general", springs=springs)
    # The springs' share of it (3.23), by role: it jumps at a leg exchange when the springs differ between the
    # roles (case B1: a spring on the support leg only), see cosim.energy.robot_balance.
    frame["E_springs"] = springs.energy(theta) if springs is not None else 0.0
    return frame.rename(columns=_COORDINATE_COLUMNS), log, tau


def _add_reference_angles(frame: pd.DataFrame, phase_starts: dict[int, float], reference: ReferenceGait) -> np.ndarray:
    """Add the reference's angles ``theta_ref_i`` at each row; returns each row's time in its step (s).

    Each phase's step timeline starts where the torque law's ``start_phase`` put it (a rear-toe phase keeps its
    step's); gait 3's single-support reference starts at T_ds."""
    tau = frame["t"].to_numpy() - frame["phase"].map(phase_starts).to_numpy(dtype=float)
    single = frame["support"].to_numpy() == "single"
    theta_ref = np.empty((len(frame), 6))
    theta_ref[single] = reference.theta(tau[single] + reference.double_time, "single")[0]
    if (~single).any():
        theta_ref[~single] = reference.theta(tau[~single], "double")[0]
    for i in range(6):
        frame[f"theta_ref_{i + 1}"] = theta_ref[:, i]
    return tau


__all__ = ["build_timeseries", "theta_general"]
