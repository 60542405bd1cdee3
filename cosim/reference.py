"""The gait a co-simulation tracks, as plain data: :class:`ReferenceGait`.

``cosim`` may not import ``studies`` (layers point one way, README "Layout"), so the optimiser's
``GaitResult`` is converted by the caller (``studies.cosim_command``) into this small dataclass of
arrays. One step of a periodic flat-foot gait (gaits 1 and 2, §4.4–§4.5) in single support:

* ``t (n,)`` from 0 to the step time T; ``q, dq, ddq (n, 6)`` in ``q_ss = [q_p2, q1, q2, q3, q4, q5]``
  (joint trajectories are cubic splines in time (4.1)–(4.2): between samples the reference is the
  cubic Hermite interpolant of (q, q̇), exact on every spline piece);
* ``torque (n, 6)`` the optimal actuator torques Γ (3.9) (roles 1..6, without the spring part);
* ``knee_lock_torque (n,)`` what the lock carries while the stance knee is locked (else zeros);
* the step length d, the springs, whether the stance knee is locked and whether it stores (chapter 7).

The state at t = 0 is the post-impact, leg-exchanged state of the periodic gait (4.5): the walk
starts from it.

Gait 3 (§4.6: a double-support phase after the heel strike, then single support after the toe impact)
adds :class:`DoubleSupportPart`, the double-support phase on [0, T_ds] in ``q_ds = [q_p1, q_p2, q1..q5]``
(front heel pinned, rear toe on the ground); the single-support arrays then cover [T_ds, T] and the walk
starts from the double-support state at t = 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import CubicHermiteSpline

from multibody import Biped, Springs

#: q_ss names, the column order of ``q``, ``dq``, ``ddq`` (model.md §1).
COORDINATES: tuple[str, ...] = ("q_p2", "q1", "q2", "q3", "q4", "q5")
#: q_ds names, the column order of the double-support arrays (model.md §1).
DOUBLE_COORDINATES: tuple[str, ...] = ("q_p1", *COORDINATES)


def theta_of(q: np.ndarray) -> np.ndarray:
    """Role angles θ1..θ6 (3.28) ``(m, 6)`` from q_ss ``(m, 6)`` (q_p1 = 0) or q_ds ``(m, 7)``."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    if q.shape[1] == 6:
        q = np.column_stack([np.zeros(q.shape[0]), q])
    qp1, qp2, q1, q2, q3, q4, q5 = (q[:, i] for i in range(7))
    return np.column_stack([q1 - qp1, q2 - q1, q5 - q2, q3 - q5, q4 - q3, qp2 - q4])


def _spline_state(splines: tuple, tau: object) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """q, q̇, q̈ at ``tau`` from the Hermite splines (q with q̇ as slopes, q̇ with q̈ as slopes)."""
    tau = np.asarray(tau, dtype=float)
    q_spline, dq_spline = splines
    return q_spline(tau), q_spline(tau, 1), dq_spline(tau, 1)


@dataclass(frozen=True)
class DoubleSupportPart:
    """The double-support phase of a gait-3 step on [0, T_ds] (see the module docstring).

    Attributes:
        t: ``(m,)`` s, increasing from 0 to T_ds (the toe impact).
        q, dq, ddq: ``(m, 7)`` in ``q_ds = [q_p1, q_p2, q1..q5]``.
        torque: ``(m, 6)`` the optimal actuator torques Γ1..Γ6 (3.15)–(3.20), R2x by annex D.
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    torque: np.ndarray
    _splines: tuple = field(default=(), repr=False, compare=False)

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float)
        if t.ndim != 1 or t.size < 2 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0) or t[0] != 0.0:
            raise ValueError("DoubleSupportPart.t must be an increasing 1-D array of times (s) starting at 0")
        object.__setattr__(self, "t", t)
        for name, width in (("q", 7), ("dq", 7), ("ddq", 7), ("torque", 6)):
            a = np.asarray(getattr(self, name), dtype=float)
            if a.shape != (t.size, width) or not np.all(np.isfinite(a)):
                raise ValueError(f"DoubleSupportPart.{name} must be a finite ({t.size}, {width}) array")
            object.__setattr__(self, name, a)
        splines = (
            CubicHermiteSpline(t, self.q, self.dq, axis=0, extrapolate=True),
            CubicHermiteSpline(t, self.dq, self.ddq, axis=0, extrapolate=True),
        )
        object.__setattr__(self, "_splines", splines)

    @property
    def duration(self) -> float:
        """T_ds (s)."""
        return float(self.t[-1])

    def state(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q_ds, q̇_ds, q̈_ds ``(m, 7)`` at times ``tau`` from the heel strike."""
        return _spline_state(self._splines, tau)

    def scaled(self, factor: float) -> DoubleSupportPart:
        return DoubleSupportPart(self.t / factor, self.q, self.dq * factor, self.ddq * factor**2, self.torque)


@dataclass(frozen=True)
class ReferenceGait:
    """One optimised step as arrays (see the module docstring).

    Attributes:
        t: ``(n,)`` s, increasing, t[0] = 0, t[-1] = step time T.
        q, dq, ddq: ``(n, 6)`` single-support coordinates and their rates (rad, rad/s, rad/s²).
        torque: ``(n, 6)`` feed-forward actuator torques Γ1..Γ6 (N·m), roles as model.md §1.
        step_length: d (m), the distance walked per step.
        knee_locked: the stance knee is locked through single support (cases C, D; chapter-7 B).
        storage: with the knee locked, its actuator stores energy while locked (chapter-7 B2/B3).
        springs: per-role parallel stiffness K1..K6 (N·m/rad), θ0 = 0 (3.21).
        knee_lock_torque: ``(n,)`` torque the lock carries (N·m), zeros when not locked.
        label: free text (gait, case, speed) for reports.
        double: gait 3: the double-support phase on [0, T_ds]; the arrays above then start at t[0] = T_ds.
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    torque: np.ndarray
    step_length: float
    knee_locked: bool = False
    storage: bool = False
    springs: tuple[float, ...] = (0.0,) * 6
    knee_lock_torque: np.ndarray | None = None
    label: str = ""
    double: DoubleSupportPart | None = None
    _splines: tuple = field(default=(), repr=False, compare=False)

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float)
        if self.double is not None and not isinstance(self.double, DoubleSupportPart):
            raise ValueError("ReferenceGait.double must be a DoubleSupportPart or None")
        t0 = 0.0 if self.double is None else self.double.duration
        if t.ndim != 1 or t.size < 2 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0) or t[0] != t0:
            raise ValueError(
                f"ReferenceGait.t must be an increasing 1-D array of times (s) starting at {t0:g}"
                + (" (the end of the double-support part)" if self.double is not None else "")
            )
        if self.double is not None and any(self.springs):
            raise ValueError("ReferenceGait: gait 3 (double support) is walked without springs only")
        arrays = {}
        for name in ("q", "dq", "ddq", "torque"):
            a = np.asarray(getattr(self, name), dtype=float)
            if a.shape != (t.size, 6) or not np.all(np.isfinite(a)):
                raise ValueError(f"ReferenceGait.{name} must be a finite ({t.size}, 6) array, got shape {a.shape}")
            arrays[name] = a
        d = self.step_length
        if not (isinstance(d, (int, float)) and math.isfinite(d) and d > 0):
            raise ValueError(f"ReferenceGait.step_length must be a positive length (m), got {self.step_length!r}")
        if len(self.springs) != 6 or any(not (math.isfinite(k) and k >= 0) for k in self.springs):
            raise ValueError(f"ReferenceGait.springs must be 6 finite stiffnesses ≥ 0, got {self.springs!r}")
        if self.storage and not self.knee_locked:
            raise ValueError("ReferenceGait.storage: storing while locked needs knee_locked=True")
        lock = np.zeros(t.size) if self.knee_lock_torque is None else np.asarray(self.knee_lock_torque, dtype=float)
        if lock.shape != (t.size,):
            raise ValueError(f"ReferenceGait.knee_lock_torque must have shape ({t.size},), got {lock.shape}")
        object.__setattr__(self, "t", t)
        for name, a in arrays.items():
            object.__setattr__(self, name, a)
        object.__setattr__(self, "knee_lock_torque", lock)
        object.__setattr__(self, "springs", tuple(float(k) for k in self.springs))
        splines = (
            CubicHermiteSpline(t, arrays["q"], arrays["dq"], axis=0, extrapolate=True),
            CubicHermiteSpline(t, arrays["dq"], arrays["ddq"], axis=0, extrapolate=True),
        )
        object.__setattr__(self, "_splines", splines)

    @property
    def step_time(self) -> float:
        """T (s)."""
        return float(self.t[-1])

    @property
    def speed(self) -> float:
        """v = d / T (m/s)."""
        return self.step_length / self.step_time

    def spring_model(self) -> Springs | None:
        """The parallel springs as :class:`multibody.Springs`, or None when all K are 0."""
        if not any(self.springs):
            return None
        return Springs(stiffness=self.springs)

    @property
    def double_time(self) -> float:
        """T_ds (s): 0 for gaits 1 and 2."""
        return 0.0 if self.double is None else self.double.duration

    def initial_state(self) -> tuple[np.ndarray, np.ndarray]:
        """The state the walk starts from: q_ss, q̇_ss ``(6,)``, or for gait 3 q_ds, q̇_ds ``(7,)``."""
        if self.double is not None:
            return self.double.q[0], self.double.dq[0]
        return self.q[0], self.dq[0]

    def theta(self, tau: np.ndarray, support: str = "single") -> tuple[np.ndarray, np.ndarray]:
        """Reference role angles θ and rates θ̇ ``(m, 6)`` at step times ``tau`` in a ``support`` phase."""
        if support == "double":
            if self.double is None:
                raise ValueError("ReferenceGait.theta: this gait has no double-support phase")
            q, dq, _ = self.double.state(tau)
        else:
            q, dq, _ = self.state(tau)
        return theta_of(q), theta_of(dq)

    def state(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reference q, q̇, q̈ ``(m, 6)`` at step times ``tau (m,)`` (extrapolated past T by the last piece)."""
        return _spline_state(self._splines, tau)

    def feed_forward(self, tau: np.ndarray, biped: Biped | None = None) -> np.ndarray:
        """Feed-forward Γ ``(m, 6)`` at step times ``tau``: the single-support inverse dynamics (3.9) of the
        interpolated reference (springs included as in (3.21)–(3.24)); Γ2 = 0 while the knee is locked."""
        biped = Biped() if biped is None else biped
        q, dq, ddq = self.state(tau)
        torque = np.array(biped.single_support(q, dq, ddq, springs=self.spring_model()).torque)
        if self.knee_locked:
            torque[:, 1] = 0.0
        return torque

    def double_feed_forward(self, tau: np.ndarray, biped: Biped | None = None) -> np.ndarray:
        """Gait 3: feed-forward Γ ``(m, 6)`` at times ``tau`` of the double-support phase, the inverse dynamics
        (3.15)–(3.20) of the interpolated reference with R2x by annex D (as the optimiser)."""
        if self.double is None:
            raise ValueError("ReferenceGait.double_feed_forward: this gait has no double-support phase")
        biped = Biped() if biped is None else biped
        q, dq, ddq = self.double.state(tau)
        return np.array(biped.double_support(q, dq, ddq).torque)

    def time_scaled(self, factor: float) -> ReferenceGait:
        """The same path walked ``factor`` times faster (t → t/factor; q̇ ×factor, q̈ ×factor²).

        The stored optimal torques are re-timed, not recomputed: the feed-forward no longer matches
        the motion (used to provoke a fall in tests)."""
        if not (math.isfinite(factor) and factor > 0):
            raise ValueError(f"factor must be positive, got {factor!r}")
        return ReferenceGait(
            t=self.t / factor,
            q=self.q,
            dq=self.dq * factor,
            ddq=self.ddq * factor**2,
            torque=self.torque,
            step_length=self.step_length,
            knee_locked=self.knee_locked,
            storage=self.storage,
            springs=self.springs,
            knee_lock_torque=self.knee_lock_torque,
            label=f"{self.label} ×{factor:g} speed",
            double=None if self.double is None else self.double.scaled(factor),
        )

    @classmethod
    def from_trajectory(
        cls,
        trajectory: object,
        step_length: float,
        knee_locked: bool = False,
        storage: bool = False,
        springs: tuple[float, ...] = (0.0,) * 6,
        label: str = "",
    ) -> ReferenceGait:
        """From a trajectory table with columns ``t``, ``q_*``, ``dq_*``, ``ddq_*``, ``torque_1..6`` and
        optionally ``knee_lock_torque`` (a pandas DataFrame, e.g. ``GaitResult.trajectory``). A gait-3 table
        (a ``phase`` column, "double" then "single", and ``q_p1`` with its rates) gives a reference with
        its :class:`DoubleSupportPart`."""
        try:
            columns = set(trajectory.columns)  # type: ignore[attr-defined]
        except AttributeError:
            raise ValueError("trajectory must be a table (pandas DataFrame) with named columns") from None
        need = [
            "t",
            *COORDINATES,
            *(f"dq_{c}" for c in COORDINATES),
            *(f"ddq_{c}" for c in COORDINATES),
            *(f"torque_{i}" for i in range(1, 7)),
        ]
        missing = [c for c in need if c not in columns]
        if missing:
            raise ValueError(f"trajectory: missing columns {missing}")
        double = None
        rows = np.ones(len(trajectory), dtype=np.bool_)  # type: ignore[arg-type]
        if "phase" in columns:
            phase = np.asarray(trajectory["phase"]).astype(str)  # type: ignore[index]
            ds = phase == "double"
            if not ds.any() or ds[~ds.cumsum().astype(bool)].any() or np.any(np.diff(ds.astype(int)) > 0):
                raise ValueError("trajectory: a gait-3 table has its 'double' rows first, then 'single'")
            missing = [c for c in ("q_p1", "dq_q_p1", "ddq_q_p1") if c not in columns]
            if missing:
                raise ValueError(f"trajectory: missing columns {missing}")
            part = trajectory[ds]  # type: ignore[index]

            def ds_block(names: list[str]) -> np.ndarray:
                return np.column_stack([np.asarray(part[n], dtype=np.float64) for n in names])

            t_ds = np.asarray(part["t"], dtype=np.float64)
            double = DoubleSupportPart(
                t=t_ds - t_ds[0],
                q=ds_block(list(DOUBLE_COORDINATES)),
                dq=ds_block([f"dq_{c}" for c in DOUBLE_COORDINATES]),
                ddq=ds_block([f"ddq_{c}" for c in DOUBLE_COORDINATES]),
                torque=ds_block([f"torque_{i}" for i in range(1, 7)]),
            )
            rows = ~ds

        def block(names: list[str]) -> np.ndarray:
            return np.column_stack([np.asarray(trajectory[n], dtype=np.float64)[rows] for n in names])  # type: ignore[index]

        t_all = np.asarray(trajectory["t"], dtype=np.float64)  # type: ignore[index]
        t = t_all[rows]
        lock = None
        if "knee_lock_torque" in columns:
            lock = np.asarray(trajectory["knee_lock_torque"], dtype=np.float64)[rows]  # type: ignore[index]
        if lock is not None:
            lock = np.nan_to_num(lock)
        return cls(
            t=t - t_all[0],
            q=block(list(COORDINATES)),
            dq=block([f"dq_{c}" for c in COORDINATES]),
            ddq=block([f"ddq_{c}" for c in COORDINATES]),
            torque=block([f"torque_{i}" for i in range(1, 7)]),
            step_length=float(step_length),
            knee_locked=bool(knee_locked),
            storage=bool(storage),
            springs=tuple(float(k) for k in springs),
            knee_lock_torque=lock,
            label=label,
            double=double,
        )
