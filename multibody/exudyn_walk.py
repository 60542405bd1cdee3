"""One walk of :func:`multibody.exudyn_simulation.simulate_walk`: :class:`_Walk` runs, records and checks its phases.

``_Walk`` is built up in layers, one concept per module, each class adding to the one below it:

* :class:`multibody.exudyn_walk_state._WalkState`: the settings, the Exudyn models, the walk's counters and
  contact flags, the tables being filled, and the impact map with its cross-check;
* :class:`multibody.exudyn_walk_checks._ContactChecks`: the ground-contact conditions (4.17)–(4.23);
* :class:`multibody.exudyn_walk_levelling._Levelling`: putting a touchdown or start state onto the ground;
* :class:`multibody.exudyn_rear_contact._RearContacts`: the rear-toe and rear-heel contacts;
* :class:`multibody.exudyn_walk_impacts._Touchdowns`: the impacts and leg exchanges after a touchdown, and the
  knee latch;
* :class:`_Walk` (here): running one phase with its model and options, and recording its samples.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from .exudyn_model import ExudynBiped
from .exudyn_phase import PhaseOptions, PhaseRecord
from .exudyn_walk_impacts import _Touchdowns
from .exudyn_walk_types import SAMPLE_COLUMNS
from .kinematics import GENERAL_COORDINATES


class _Walk(_Touchdowns):
    """State of one :func:`~multibody.exudyn_simulation.simulate_walk` call, and its phases (module docstring)."""

    def run_phase(
        self, support: str, q: np.ndarray, dq: np.ndarray, t: float, continuing: bool = False
    ) -> tuple[PhaseRecord, str | None]:
        """Integrate, record and check one phase; returns the record and a terminal status (or None).

        ``continuing``: the phase goes on with the previous one's step (a rear-toe contact taken up or let go): the
        torque law's ``continue_phase`` is called instead of its ``start_phase``."""
        model = self.model(support)
        self._tell_torque_law(support, t, continuing)
        duration = min(self.s.max_phase_duration, self.s.t_end - t)
        rec = model.simulate(q, dq, duration, self.torque, self.s.sampling, options=self._phase_options(support, t))
        forces, toe_x = self.record(support, rec)
        first = self.check_samples(support, rec, forces, toe_x)
        if first >= 0 and self.s.stop_on_violation:
            self.rows[-1] = self.rows[-1].iloc[: first + 1]
            return rec, "violation"
        return rec, self._phase_status(rec, t)

    def _tell_torque_law(self, support: str, t: float, continuing: bool) -> None:
        """The torque law's optional hooks before a phase: whether the knee lock is engaged (a landing knee on its way
        to its latch is free), and the phase's start or continuation."""
        set_knee_lock = getattr(self.torque, "set_knee_lock", None)
        if set_knee_lock is not None:
            set_knee_lock(not self.latching)
        hook = getattr(self.torque, "continue_phase" if continuing else "start_phase", None)
        if hook is not None:
            hook(self.phase, t) if continuing else hook(self.phase, support, t)

    def _phase_options(self, support: str, t: float) -> PhaseOptions:
        """What ends the next phase: in single support the swing foot's landing (or, with a rear point held, none but
        its release, slide or stop; with the landing foot held on one end, the other end's touchdown) and the knee's
        latch; in double support toe 1's landing, heel 2 watched."""
        single = support == "single"
        contacts: tuple[str, ...] = ()
        events: tuple[str, ...]
        watch: tuple[str, ...]
        armed: tuple[str, ...] = ()
        rocking = single and self.rocking is not None and (self.toe_held or self.heel_held)
        if rocking:  # the landing foot held on one end: the other one's touchdown is the flat landing
            events = armed = ("heel2",) if self.toe_held else ("toe2",)
            watch = ()
        elif single and self.toe_held:
            events, watch = (), ("heel2",)
        elif single and self.heel_held:
            events, watch = (), ("toe2",)
        elif single:
            events, watch = ("heel2", "toe2"), ()
            contacts = (("toe2",) if self.s.rear_toe_contact else ()) + (("heel2",) if self.s.rear_heel_contact else ())
        else:
            events, watch = ("toe1",), ("heel2",)
        cone = friction = None
        if single and (self.toe_held or self.heel_held) and self.s.rear_toe_sliding:
            if self.toe_slide:
                friction = (self.toe_slide, self.toe_normal)
            else:
                cone = self.p.mu
        return PhaseOptions(
            t0=t,
            events=events,
            watch=watch,
            knee_lock=self.s.knee_lock and single and not self.latching,
            ground_check=self.s.check_contacts,
            tangential_touchdown=self.s.tangential_touchdown if single and not rocking else 0.0,
            contacts=contacts,
            armed=armed,
            toe_cone=cone,
            toe_friction=friction,
            latch=self.latch if (self.latching and single) else None,
        )

    def _phase_status(self, rec: PhaseRecord, t: float) -> str | None:
        """The walk's terminal status after a phase without contact violation, or None to go on."""
        if rec.status != "ok":
            if rec.status == "violation":
                self.violate(rec.t[-1] if rec.t.size else t, rec.reason)
            return rec.status
        if rec.event is None:
            if rec.t[-1] >= self.s.t_end - 1e-12:
                return "ok"
            return "no_event"
        return None

    def record(self, support: str, rec: PhaseRecord) -> tuple[dict, float]:
        """Append the phase's samples to the table; returns the contact forces and the rear-toe ground x."""
        model = self.model(support)
        n = rec.t.size
        forces = model.reactions(rec.lam[:n]) if n else {}
        qg, dqg = model.general_state(rec.q[:n], rec.dq[:n]) if n else (np.zeros((0, 9)), np.zeros((0, 9)))
        toe_x = model.toe_ground_x() if support == "double" else 0.0
        r1, r2, m1, zmp = self._sample_forces(support, rec, forces, n, toe_x)
        knee = forces["knee"] if self.s.knee_lock and support == "single" else np.full(n, np.nan)
        data = {
            "t": rec.t[:n],
            "phase": np.full(n, self.phase),
            "step": np.full(n, self.steps),
            "support": [support] * n,
            "stance_leg": [self.stance_leg] * n,
            "x_origin": np.full(n, self.x_origin),
        }
        for j, c in enumerate(GENERAL_COORDINATES):
            data[c] = qg[:, j]
        for j, c in enumerate(GENERAL_COORDINATES):
            data[f"d{c}"] = dqg[:, j]
        for i in range(6):
            data[f"Gamma{i + 1}"] = rec.torque[:n, i]
        data.update(R1x=r1[:, 0], R1y=r1[:, 1], M1=m1, R2x=r2[:, 0], R2y=r2[:, 1], zmp=zmp, knee_lock_torque=knee)
        data["W_friction"] = self.friction_work(model, rec, n)
        self.rows.append(pd.DataFrame(data, columns=list(SAMPLE_COLUMNS)))
        return {"R1": r1, "R2": r2, "zmp": zmp}, toe_x

    def _sample_forces(
        self, support: str, rec: PhaseRecord, forces: dict[str, np.ndarray], n: int, toe_x: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The table's R1, R2, M1 and ZMP of a phase's n samples: single support, the stance foot's own ZMP (4.18)
        and R2 of a held rear point (its friction force in x while it slides), NaN without one; double support, the
        ZMP in the double-support frame (3.20) and no M1."""
        if support == "single":
            r1, m1 = forces["R1"], forces["M1"]
            with np.errstate(divide="ignore", invalid="ignore"):
                zmp = (m1 - self.p.h_p * r1[:, 0]) / r1[:, 1]  # the stance foot's own (4.18)
            r2 = forces["R2"] if (self.toe_held or self.heel_held) else np.full((n, 2), np.nan)
            if self.toe_slide and n:
                assert rec.toe_force is not None  # a sliding toe's phase records its friction force
                r2 = np.column_stack([rec.toe_force[:n], r2[:, 1]])  # the friction force is the ground's x force
            return r1, r2, m1, zmp
        r1, r2, m1 = forces["R1"], forces["R2"], np.full(n, np.nan)
        with np.errstate(divide="ignore", invalid="ignore"):
            zmp = toe_x * r2[:, 1] / (r1[:, 1] + r2[:, 1])
        return r1, r2, m1, zmp

    def friction_work(self, model: ExudynBiped, rec: PhaseRecord, n: int) -> np.ndarray:
        """The sliding toe's friction work since the walk's start at each of the phase's n samples (J).

        The force F_k is held from sample k on; the trapezoidal rule takes the accelerations at both ends of a
        step, the start's with the previous step's force, so step k's force acts as ½ (F_k−1 + F_k) (F_−1 = F_0:
        the solver starts with F_0 in place), over the toe's displacement Δx_k."""
        work = np.full(n, self.w_friction)
        if self.toe_slide and n > 1:
            point = str(model.held_point)
            x = model.point_positions(rec.q[:n], (point,))[point][:, 0]
            assert rec.toe_force is not None  # a sliding toe's phase records its friction force
            force = rec.toe_force[:n]
            mean = 0.5 * (np.concatenate([force[:1], force[:-2]]) + force[:-1])
            work[1:] += np.cumsum(mean * np.diff(x))
            self.w_friction = float(work[-1])
        return work
