"""One contact phase with the Exudyn model (:meth:`ExudynBiped.simulate`): open-loop replay, energy, the knee lock,
the torque hooks and Exudyn's pitfalls, double-support events and watched points.

The test motion is the designed walking step of :mod:`tests.exudyn_helpers`.
"""

from __future__ import annotations

import numpy as np
import pytest

from multibody import Biped, Springs
from multibody.exudyn_model import ExudynBiped, SolverSettings

from .exudyn_helpers import ENERGY_DRIFT_DOUBLE, LOCK, DesignedStep

#: Open-loop replay over 0.3 s: the issue's bound (rad). Measured: trapezoidal rule (O(h²)) 7.8e-6 rad at h = 1 ms,
#: so the test runs it at 0.5 ms (2.0e-6); RK44 (O(h⁴)) 7.8e-11 rad at h = 1 ms, held to RK44_REPLAY.
REPLAY = 1e-5
RK44_REPLAY = 1e-9
#: Exudyn's multipliers against the analytic reactions for Exudyn's own (q, q̇, q̈): rounding plus the
#: Newton tolerance (1e-10 relative), relative to the reaction scale (|R1| ≈ weight ≈ 440 N); measured ≤ 2e-10.
MULTIPLIER = 1e-8
#: Passive energy drift, max |E − E0| / |E0| over 0.3 s of a falling robot with springs, per (method, h):
#: trapezoidal rule (generalized-α, ρ∞ = 1), O(h²): measured 5.3e-6 at 1 ms, 5.4e-8 at 0.1 ms;
#: RK44, O(h⁴): measured 1.5e-7 at 1 ms, 1.9e-12 at 0.1 ms.
ENERGY_DRIFT = {("trapezoidal", 1e-3): 1e-5, ("trapezoidal", 1e-4): 1e-7, ("rk44", 1e-3): 1e-6, ("rk44", 1e-4): 1e-10}


@pytest.fixture
def step(biped: Biped) -> DesignedStep:
    return DesignedStep(biped)


def test_the_designed_step_is_a_valid_walking_step(biped: Biped, step: DesignedStep) -> None:
    """Preconditions of the tests below, with the analytic model: contacts valid, flat landing, valid impact."""
    p = biped.params
    q, dq, ddq = step.motion(np.linspace(0.0, step.T, 351))
    ss = biped.single_support(q, dq, ddq)
    assert np.all(ss.grf[:, 1] > 0) and np.all(np.abs(ss.grf[:, 0]) < p.mu * ss.grf[:, 1])
    assert np.all((ss.zmp > -p.l_p) & (ss.zmp < p.toe_length))
    heights = biped.positions(q[1:-1], "single", ("heel2", "toe2"))
    assert min(heights["heel2"][:, 1].min(), heights["toe2"][:, 1].min()) > 0
    assert np.all(q[:, 0] == 0.0)  # the swing foot stays flat
    qg, dqg = biped.to_general(q[-1], dq[-1], support="single")
    assert biped.general.velocities(qg[None], dqg[None], [biped.general.point_index("sole2")])[0, 0, 1] < 0
    impact = biped.impact("flat", qg, dqg)
    ix, iy, m = impact.impulse
    assert iy > 0 and abs(ix) < p.mu * iy and -p.l_p < m / iy < p.toe_length
    lift = biped.general.velocities(
        qg[None], impact.dq_plus[None], [biped.general.point_index(n) for n in ("heel1", "toe1")]
    )
    assert np.all(lift[0, :, 1] > 0)


# --------------------------------------------------------------------------------------------------- replay
@pytest.mark.parametrize(("method", "h", "bound"), [("trapezoidal", 5e-4, REPLAY), ("rk44", 1e-3, RK44_REPLAY)])
def test_open_loop_replay_reproduces_the_trajectory(
    biped: Biped, step: DesignedStep, method: str, h: float, bound: float
) -> None:
    """Analytic inverse-dynamics torques fed open loop to Exudyn for 0.3 s reproduce q(t) to 1e-5 rad."""
    eb = ExudynBiped("single", settings=SolverSettings(step=h, method=method))
    q0, dq0, _ = step.motion(0.0)
    rec = eb.simulate(q0[0], dq0[0], 0.3, torque=step)
    assert rec.status == "ok" and rec.event is None
    assert rec.t[-1] == pytest.approx(0.3)
    q_ref, _, _ = step.motion(rec.t)
    assert np.max(np.abs(rec.q - q_ref)) < bound
    # The reaction is Exudyn's (the held foot's multipliers, or for RK44 the held tree's M q̈ − f) and
    # equals (3.11) for the motion Exudyn computed.
    reactions = eb.reactions(rec.lam)
    analytic = biped.single_support(rec.q, rec.dq, rec.ddq)
    assert np.max(np.abs(reactions["R1"] - analytic.grf)) / np.max(np.abs(analytic.grf)) < MULTIPLIER
    assert np.max(np.abs(rec.torque - analytic.torque)) / np.max(np.abs(analytic.torque)) < 1e-3  # open loop


# --------------------------------------------------------------------------------------------------- energy
@pytest.mark.parametrize(("method", "h"), sorted(ENERGY_DRIFT))
def test_passive_single_support_conserves_energy(rng: np.random.Generator, method: str, h: float) -> None:
    """Energy (3.3) + (3.5) + (3.23) of the passive robot: drift stated per integrator and step in ENERGY_DRIFT."""
    springs = Springs(stiffness=(40.0, 80.0, 20.0, 20.0, 80.0, 40.0))
    eb = ExudynBiped("single", springs=springs, settings=SolverSettings(step=h, method=method))
    q0, dq0 = rng.uniform(-0.3, 0.3, 6), rng.uniform(-1.0, 1.0, 6)
    rec = eb.simulate(q0, dq0, 0.3)
    assert rec.status == "ok"
    energy = eb.energy(rec.q, rec.dq)
    assert np.max(np.abs(energy - energy[0])) / abs(energy[0]) < ENERGY_DRIFT[method, h]


def test_passive_double_support_conserves_energy_with_the_toe_held(biped: Biped) -> None:
    q0 = biped.heel_toe_configuration(q_p1=0.1, q_p2=-0.2, q1=0.2, q2=0.25, q5=0.0, d=0.2)[0]
    eb = ExudynBiped("double")
    rec = eb.simulate(q0, np.zeros(7), 0.05)
    assert rec.status == "ok"
    energy = eb.energy(rec.q, rec.dq)
    assert np.max(np.abs(energy - energy[0])) / abs(energy[0]) < ENERGY_DRIFT_DOUBLE
    toe = biped.positions(rec.q, "double", ("toe2",))["toe2"]
    assert np.max(np.abs(toe - toe[0])) < 1e-12  # index-3 constraint: the toe does not drift
    # The multipliers are the toe and heel reactions (3.18)–(3.19) of the simulated motion. The passive robot
    # buckles and nearly falls freely (reactions of a few N), so errors are measured against its weight.
    reactions = eb.reactions(rec.lam)
    ds = biped.double_support(rec.q, rec.dq, rec.ddq, R2x=reactions["R2"][:, 0])
    scale = biped.params.weight
    assert np.max(np.abs(reactions["R2"] - ds.R2)) / scale < MULTIPLIER
    assert np.max(np.abs(reactions["R1"] - ds.R1)) / scale < MULTIPLIER
    assert np.max(np.abs(ds.torque)) / scale < MULTIPLIER  # passive: the joints need no torque


# ----------------------------------------------------------------------------------------------- knee lock
def test_knee_lock_holds_the_knee_and_records_its_torque(biped: Biped, step: DesignedStep) -> None:
    """The stance knee is held by a constraint; Γ2 = 0 and the lock carries the knee torque of (3.9)."""
    q0, dq0, _ = step.motion(0.0)
    dq0 = dq0[0].copy()
    dq0[2] = dq0[1]  # θ̇2 = q̇2 − q̇1 = 0 at the lock
    eb = ExudynBiped("single")
    rec = eb.simulate(q0[0], dq0, 0.1, torque=step, knee_lock=True)
    assert rec.status == "ok"
    theta = eb.joint_angles(rec.q)
    assert np.max(np.abs(theta[:, 1] - theta[0, 1])) < LOCK
    assert np.all(rec.torque[:, 1] == 0.0)
    lock = eb.reactions(rec.lam)["knee"]
    analytic = biped.single_support(rec.q, rec.dq, rec.ddq)
    assert np.max(np.abs(lock - analytic.joint_torque[:, 1])) / np.max(np.abs(lock)) < MULTIPLIER
    others = [0, 2, 3, 4, 5]
    assert np.max(np.abs(rec.torque[:, others] - analytic.torque[:, others])) < 1e-6 * np.max(np.abs(lock))


# ------------------------------------------------------------------------------------------ Exudyn pitfalls
def test_step_hook_gets_the_start_of_the_step_and_a_restart_uses_the_new_state(biped: Biped) -> None:
    """PreStepUserFunction receives the END of the step: the hook must see t_k = k h; and a second
    simulate() from another state must really start there (Exudyn silently keeps the old state otherwise)."""
    h = 1e-3
    eb = ExudynBiped("single", settings=SolverSettings(step=h))
    seen: list[float] = []

    def hook(t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        seen.append(t)
        return np.zeros(6)

    q_a = biped.flat_feet_configuration(x_h=0.0, y_h=0.72, q5=0.0, d=0.2)[0]
    rec_a = eb.simulate(q_a, np.zeros(6), 0.01, torque=hook, sampling="step", t0=2.0)
    assert np.allclose(seen, 2.0 + h * np.arange(10), atol=1e-12, rtol=0)
    assert np.allclose(rec_a.t, 2.0 + h * np.arange(11), atol=1e-12, rtol=0)
    q_b = q_a + np.array([0.0, 0.05, 0.05, -0.05, -0.05, 0.1])
    rec_b = eb.simulate(q_b, np.full(6, 0.3), 0.01)
    assert np.max(np.abs(rec_b.q[0] - q_b)) < 1e-15 and np.max(np.abs(rec_b.dq[0] - 0.3)) < 1e-15
    # The second run continues smoothly from q_b (no jump back to q_a's trajectory).
    assert np.max(np.abs(rec_b.q[1] - q_b)) < 1e-2


def test_a_step_hook_is_called_once_per_step_taken_and_not_during_the_event_search(step: DesignedStep) -> None:
    """A stateful hook (an FMU behind it) must see each step once: the event search re-uses the held torque."""
    calls: list[float] = []

    def hook(t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        calls.append(t)
        return step(t, q, dq)

    q0, dq0, _ = step.motion(0.0)
    rec = ExudynBiped("single").simulate(q0[0], dq0[0], 0.5, torque=hook, sampling="step", events=("heel2", "toe2"))
    assert rec.status == "ok" and rec.event in ("heel2", "toe2")
    assert len(calls) == rec.t.size - 1  # steps taken: the full ones and the last, shortened one
    assert np.allclose(calls, rec.t[:-1], atol=1e-12, rtol=0)
    assert 0 < rec.t[-1] - rec.t[-2] <= 1e-3


def test_step_and_continuous_sampling_agree_for_a_constant_torque() -> None:
    torque = np.array([20.0, -10.0, 5.0, 3.0, -2.0, 0.5])
    q0 = np.array([0.0, -0.05, 0.0, 0.1, 0.0, 0.02])
    runs = [
        ExudynBiped("single").simulate(q0, np.zeros(6), 0.05, torque=lambda t, q, dq: torque, sampling=mode)
        for mode in ("continuous", "step")
    ]
    assert np.max(np.abs(runs[0].q - runs[1].q)) < 1e-12
    assert np.all(runs[1].torque == torque)


#: The step law's damper and the continuous law −c θ̇ are both solved by the implicit trapezoidal rule: they agree
#: to the Newton tolerance (measured 1e-12 rad).
DAMPER_AGREEMENT = 1e-8


#: The damper's velocity offset (rad/s): the torque is c (offset − θ̇6).
OFFSET_RATE = 0.3


class _DampedStep:
    """A step law (torque held over the step) with a joint damper c on the swing ankle, velocity offset fixed."""

    def __init__(self, torque: np.ndarray, c: float) -> None:
        self.torque, self.c = torque, c

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        return self.torque

    def joint_damping(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array([0, 0, 0, 0, 0, self.c]), np.array([0, 0, 0, 0, 0, OFFSET_RATE])


def test_a_step_laws_joint_damper_is_implicit() -> None:
    """The co-simulation's interface damper (cosim.interface_damping): ``joint_damping`` of a step law is
    the tree's joint D-control, in the implicit solver. c = 157 N·m·s/rad on the swing ankle (the IEHA's seal
    friction near rest) is c h / J ≈ 60 on the 2.6e-3 kg·m² foot: held explicitly (c (ω − θ̇_k) over the step) it
    diverges at h = 1 ms; as the damper it equals the continuous law c (ω − θ̇6)."""
    c = 157.0
    torque = np.array([20.0, -10.0, 5.0, 3.0, -2.0, 0.5])
    q0 = np.array([0.0, -0.05, 0.0, 0.1, 0.0, 0.02])
    eb = ExudynBiped("single")
    theta_rate = eb.P[5] @ eb.S  # θ̇6 = (P S) q̇
    dq0 = np.linalg.solve(eb.P @ eb.S, np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]))  # the swing ankle at 1 rad/s

    def continuous(t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        return torque + np.array([0, 0, 0, 0, 0, c]) * (OFFSET_RATE - theta_rate @ dq)

    damped = eb.simulate(q0, dq0, 0.05, torque=_DampedStep(torque, c), sampling="step")
    reference = eb.simulate(q0, dq0, 0.05, torque=continuous)
    assert np.max(np.abs(damped.q - reference.q)) < DAMPER_AGREEMENT
    assert np.all(damped.torque == torque), "the recorded torque is the held one; the damper is the law's to report"
    held = eb.simulate(q0, dq0, 0.05, torque=continuous, sampling="step")
    rates = np.abs(held.dq @ theta_rate)
    assert held.status == "solver_failure" or rates.max() > 100.0 * rates[0], "the held damper diverges"
    after = eb.simulate(q0, dq0, 0.05, torque=lambda t, q, dq: torque, sampling="step")
    free = eb.simulate(q0, dq0, 0.05, torque=lambda t, q, dq: torque)
    assert np.max(np.abs(after.q - free.q)) < 1e-12, "the damper is removed at the end of the phase"


@pytest.mark.parametrize("sampling", ["continuous", "step"])
def test_a_faulty_torque_law_raises_its_own_error_and_the_model_stays_usable(sampling: str) -> None:
    eb = ExudynBiped("single")

    def faulty(t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        if t > 0.005:
            raise KeyError("controller state lost")
        return np.zeros(6)

    with pytest.raises(KeyError, match="controller state lost"):
        eb.simulate(np.zeros(6), np.zeros(6), 0.01, torque=faulty, sampling=sampling)
    with pytest.raises(ValueError, match="torque: the torque law must return 6 finite values"):
        eb.simulate(np.zeros(6), np.zeros(6), 0.01, torque=lambda t, q, dq: np.zeros(5), sampling=sampling)
    rec = eb.simulate(np.zeros(6), np.zeros(6), 0.01)
    assert rec.status == "ok" and rec.t.size == 11
    assert np.max(np.abs(eb.mass_matrix(np.zeros(6)) - Biped().mass_matrix(np.zeros(6), "single"))) < 1e-12


def test_double_support_events_and_watched_points(biped: Biped) -> None:
    """Passive double support: the front toe landing is an event located to 1e-12 m; the rear heel reaching
    the ground (a watched point, (4.20)) ends the phase with a violation, not an exception."""
    eb = ExudynBiped("double")
    q_toe = biped.heel_toe_configuration(q_p1=0.1, q_p2=-0.1, q1=0.25, q2=0.3, q5=0.0, d=0.12)[0]
    rec = eb.simulate(q_toe, np.zeros(7), 0.3, events=("toe1",), watch=("heel2",))
    assert rec.status == "ok" and rec.event == "toe1"
    assert abs(eb.point_positions(rec.q[-1], ("toe1",))["toe1"][1]) < 1e-12
    assert rec.t[-1] - rec.t[-2] <= eb.settings.step
    q_heel = biped.heel_toe_configuration(q_p1=0.1, q_p2=-0.05, q1=0.25, q2=0.3, q5=0.0, d=0.12)[0]
    rec = eb.simulate(q_heel, np.zeros(7), 0.3, events=("toe1",), watch=("heel2",))
    assert rec.status == "violation" and "heel2 reached the ground" in rec.reason
    assert (
        eb.point_positions(rec.q[-1], ("heel2",))["heel2"][1]
        < 0
        < eb.point_positions(rec.q[-2], ("heel2",))["heel2"][1]
    )
