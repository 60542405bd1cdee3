"""Forward simulation with the Exudyn model: open-loop replay, energy, knee lock, Exudyn pitfalls, hybrid walks.

The test motion is a designed walking step (:class:`DesignedStep`): joint-space interpolation between two
flat-feet configurations (annex B.1) with a swing-leg bump, swing foot kept flat, landing flat at T with
the sole moving down. Its analytic inverse dynamics (3.9) is the open-loop torque; along it the stance
reaction stays positive, inside the friction cone and with the ZMP on the foot, and the flat-foot impact
at T satisfies (4.21)–(4.23) (checked below with the analytic model, so a failure of the Exudyn side is
not a design accident).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pytest

from multibody import Biped, Springs, leg_exchange_matrix
from multibody.exudyn_model import ExudynBiped, SolverSettings
from multibody.exudyn_simulation import EVENT_COLUMNS, SAMPLE_COLUMNS, WalkSettings, simulate_walk

#: Open-loop replay over 0.3 s: the issue's bound (rad). Measured: trapezoidal rule (O(h²)) 7.8e-6 rad at h = 1 ms,
#: so the test runs it at 0.5 ms (2.0e-6); RK44 (O(h⁴)) 7.8e-11 rad at h = 1 ms, held to RK44_REPLAY.
REPLAY = 1e-5
RK44_REPLAY = 1e-9
#: Exudyn's multipliers against the analytic reactions for Exudyn's own (q, q̇, q̈): rounding plus the
#: Newton tolerance (1e-10 relative), relative to the reaction scale (|R1| ≈ weight ≈ 440 N); measured ≤ 2e-10.
MULTIPLIER = 1e-8
#: Post-impact velocities of the walk against :meth:`Biped.impact` at the recorded pre-impact state: the issue's
#: bound; measured 3e-13 rad/s (Exudyn's impact map, from Exudyn's mass matrix and Jacobians).
IMPACT = 1e-10
#: Passive energy drift, max |E − E0| / |E0| over 0.3 s of a falling robot with springs, per (method, h):
#: trapezoidal rule (generalized-α, ρ∞ = 1), O(h²): measured 5.3e-6 at 1 ms, 5.4e-8 at 0.1 ms;
#: RK44, O(h⁴): measured 1.5e-7 at 1 ms, 1.9e-12 at 0.1 ms.
ENERGY_DRIFT = {("trapezoidal", 1e-3): 1e-5, ("trapezoidal", 1e-4): 1e-7, ("rk44", 1e-3): 1e-6, ("rk44", 1e-4): 1e-10}
#: Closed-loop (double support) passive drift over 0.05 s at h = 1 ms: measured 1.3e-7.
ENERGY_DRIFT_DOUBLE = 1e-6
#: The knee lock (an index-3 coordinate constraint) holds the angle to the Newton tolerance (rad).
LOCK = 1e-9
#: The pre-impact state found by the event search is the designed landing state up to the integration error:
#: measured 3.8e-6 rad and 1.2e-4 rad/s (trapezoidal, 1 ms), 4e-11 rad and 7e-10 rad/s (RK44, 1 ms).
LANDING_STATE = 1e-4


@dataclass
class DesignedStep:
    """A walking step q_ss(t), t in [0, T], and its open-loop torque from the analytic inverse dynamics.

    Phase time t restarts at every phase (``start_phase``). ``corrections[phase]`` adds ``c · t (1 − t/T)²``
    in that phase (0 at both ends, rate c at the start, 0 at T): the second step of a walk starts from the
    post-impact velocity instead of the designed one. ``tilt`` raises the swing toe, q_p2 = tilt (t/T)², so
    that the heel lands first (gait 3).
    """

    biped: Biped
    T: float = 0.35  # s, step duration
    bump: float = 0.55  # rad, swing-leg lift amplitude
    hip_share: float = 0.42  # of the bump on the swing hip q3
    knee_share: float = -0.96  # of the bump on the swing shin q4
    tilt: float = 0.0  # rad, swing-foot angle at landing
    corrections: dict[int, np.ndarray] = field(default_factory=dict)
    t_start: float = 0.0
    phases: list[tuple[int, str, float]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.q_start = self.biped.flat_feet_configuration(x_h=-0.07, y_h=0.70, q5=0.0, d=-0.14)[0]
        self.q_end = self.biped.flat_feet_configuration(x_h=0.07, y_h=0.70, q5=0.0, d=0.14)[0]
        self.correction = np.zeros(6)

    def motion(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, q̇, q̈) ``(n, 6)`` at phase times t."""
        s = np.atleast_1d(np.asarray(t, dtype=float))
        u, T = s / self.T, self.T
        w = np.pi / T
        lift = self.bump * np.stack([np.sin(np.pi * u), w * np.cos(np.pi * u), -(w**2) * np.sin(np.pi * u)])
        span = self.q_end - self.q_start
        q = self.q_start + span * u[:, None]
        dq = np.broadcast_to(span / T, q.shape).copy()
        ddq = np.zeros_like(q)
        for j, share in ((3, self.hip_share), (4, self.knee_share)):
            q[:, j] += share * lift[0]
            dq[:, j] += share * lift[1]
            ddq[:, j] += share * lift[2]
        q[:, 0] += self.tilt * u**2
        dq[:, 0] += 2 * self.tilt * u / T
        ddq[:, 0] += 2 * self.tilt / T**2
        phi = np.stack([s * (1 - u) ** 2, (1 - u) ** 2 - 2 * u * (1 - u), -4 / T * (1 - u) + 2 * u / T])
        c = self.correction
        return q + np.outer(phi[0], c), dq + np.outer(phi[1], c), ddq + np.outer(phi[2], c)

    def start_phase(self, phase: int, support: str, t: float) -> None:
        self.t_start = t
        self.correction = self.corrections.get(phase, np.zeros(6))
        self.phases.append((phase, support, t))

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        motion = self.motion(t - self.t_start)
        return self.biped.single_support(*motion).torque[0]

    def second_step_correction(self) -> np.ndarray:
        """Rates of the second step's start: the designed landing through the analytic flat impact, exchanged."""
        q_landing, dq_landing = self.landing()
        after = leg_exchange_matrix("general") @ self.biped.impact("flat", q_landing, dq_landing).dq_plus
        return after[1:7] - self.motion(0.0)[1][0]

    def landing(self) -> tuple[np.ndarray, np.ndarray]:
        """The designed pre-impact state, general coordinates ``(9,)`` and rates."""
        q, dq, _ = self.motion(self.T)
        return self.biped.to_general(q[0], dq[0], support="single")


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
    """The co-simulation's interface damper (cosim.master, "Interface damping"): ``joint_damping`` of a step law is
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


# ------------------------------------------------------------------------------------------------- walking
@pytest.mark.parametrize(
    ("method", "impact_map"), [("trapezoidal", "exudyn"), ("rk44", "exudyn"), ("trapezoidal", "analytic")]
)
def test_hybrid_walk_through_a_known_impact(biped: Biped, step: DesignedStep, method: str, impact_map: str) -> None:
    """Two-step walk: the step lands at the designed state; the post-impact velocity is Biped.impact's; the
    next step starts from it with the legs exchanged; Exudyn's own impact map agrees with the analytic one."""
    q_landing, dq_landing = step.landing()
    exchange = leg_exchange_matrix("general")
    law = DesignedStep(biped, corrections={1: step.second_step_correction()})
    q0, dq0, _ = law.motion(0.0)
    solver = SolverSettings(step=1e-3, method=method)
    settings = WalkSettings(gait="flat", n_steps=2, t_end=step.T + 0.15, solver=solver, impact_map=impact_map)
    result = simulate_walk(q0[0], dq0[0], law, settings)
    assert result.status == "ok", result.reason
    assert result.reason == "end time reached" and result.steps == 1
    assert [p[1] for p in law.phases] == ["single", "single"]
    assert list(result.samples.columns) == list(SAMPLE_COLUMNS)
    assert len(result.events) == 1
    event = result.events.iloc[0]
    assert event.kind == "flat" and event.point in ("heel2", "toe2")
    assert event.t == pytest.approx(step.T, abs=1e-4)
    assert np.max(np.abs(event.q_minus - q_landing)) < LANDING_STATE
    assert np.max(np.abs(event.dq_minus - dq_landing)) < 10 * LANDING_STATE
    analytic = biped.impact("flat", event.q_minus, event.dq_minus)
    assert np.max(np.abs(event.dq_plus - analytic.dq_plus)) < IMPACT
    assert event.impact_map_difference < IMPACT
    assert event.ke_plus < event.ke_minus
    # The next phase starts from E q⁻, E q̇⁺ in the frame of the new stance ankle.
    samples = result.samples
    first = samples[samples.phase == 1].iloc[0]
    expected_q, expected_dq = exchange @ event.q_minus, exchange @ event.dq_plus
    names = ["q_p2", "q1", "q2", "q3", "q4", "q5"]
    assert np.max(np.abs(first[names].to_numpy(float) - expected_q[1:7])) < 1e-12
    assert np.max(np.abs(first[[f"d{n}" for n in names]].to_numpy(float) - expected_dq[1:7])) < 1e-12
    assert first.stance_leg != samples.iloc[0].stance_leg
    ankle2 = biped.positions(samples[samples.phase == 0].iloc[-1][names].to_numpy(float), "single", ("ankle2",))
    assert first.x_origin == pytest.approx(ankle2["ankle2"][0], abs=1e-12)
    # Reactions of the walk are Exudyn's multipliers; they satisfy the contact conditions throughout.
    assert np.all(samples.R1y > 0) and np.all(np.abs(samples.R1x) < biped.params.mu * samples.R1y)
    assert result.violations == []


def test_walk_with_the_stance_knee_locked_records_the_lock_torque(biped: Biped, step: DesignedStep) -> None:
    q0, dq0, _ = step.motion(0.0)
    dq0 = dq0[0].copy()
    dq0[2] = dq0[1]  # the stance knee at rest when it locks
    settings = WalkSettings(knee_lock=True, t_end=0.1, check_contacts=False, sampling="step")
    result = simulate_walk(q0[0], dq0, step, settings)
    assert result.status == "ok", result.reason
    samples = result.samples
    knee = samples.q2 - samples.q1
    assert np.max(np.abs(knee - knee.iloc[0])) < LOCK
    assert np.all(samples.Gamma2 == 0.0) and np.all(np.isfinite(samples.knee_lock_torque))
    q = samples[["q_p2", "q1", "q2", "q3", "q4", "q5"]].to_numpy(float)
    dq = samples[["dq_p2", "dq1", "dq2", "dq3", "dq4", "dq5"]].to_numpy(float)
    # The lock torque equals the knee torque of (3.9) for the recorded motion; the accelerations come from central
    # differences of the recorded rates (O(h²), measured 2e-6 relative), hence the bound.
    ddq = np.gradient(dq, samples.t.to_numpy(), axis=0)
    required = biped.single_support(q, dq, ddq).joint_torque[:, 1]
    inner = slice(5, -5)
    error = np.max(np.abs(samples.knee_lock_torque.to_numpy()[inner] - required[inner]))
    assert error < 1e-4 * np.max(np.abs(required))


def test_hybrid_walk_of_gait_three_through_heel_and_toe_impacts(biped: Biped) -> None:
    """Single support → heel strike (legs exchanged first, (4.12)) → double support → toe landing → single."""
    tilted = DesignedStep(biped, tilt=0.15)  # the swing toe rises: the heel lands first

    def law(t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        if len(q) == 7:  # double support: push the rear heel up with the rear ankle
            return np.array([0.0, 0.0, 0.0, 0.0, 0.0, -30.0])
        return tilted(t, q, dq) if t < tilted.T else np.zeros(6)

    q0, dq0, _ = tilted.motion(0.0)
    settings = WalkSettings(gait="heel_toe", n_steps=3, t_end=0.37, check_contacts=False)
    result = simulate_walk(q0[0], dq0[0], law, settings)
    assert result.status == "ok", result.reason
    assert list(result.events.kind) == ["heel", "toe"]
    assert list(result.events.point) == ["heel2", "toe1"]
    for _, event in result.events.iterrows():
        analytic = biped.impact(event.kind, event.q_minus, event.dq_minus)
        assert np.max(np.abs(event.dq_plus - analytic.dq_plus)) < IMPACT
        assert event.impact_map_difference < IMPACT
    supports = result.samples.groupby("phase").support.first().tolist()
    assert supports == ["single", "double", "single"]
    double = result.samples[result.samples.support == "double"]
    # Double support: both contacts carry load (R1 heel, R2 toe from Exudyn's multipliers).
    assert np.all(np.isfinite(double[["R1x", "R1y", "R2x", "R2y"]].to_numpy()))
    heel = result.events.iloc[0]
    first = double.iloc[0]
    assert (
        np.max(np.abs(first[["q_p1", "q_p2", "q1", "q2", "q3", "q4", "q5"]].to_numpy(float) - heel.q_minus[:7])) < 1e-12
    )


def test_a_contact_violation_is_a_status_with_time_and_reason(biped: Biped) -> None:
    """The second step of the designed walk, continued open loop, drives the ZMP past the toe: the walk stops
    with status "violation" at the first sample where the analytic ZMP of the recorded motion is outside."""
    correction = {1: DesignedStep(biped).second_step_correction()}
    law = DesignedStep(biped, corrections=correction)
    q0, dq0, _ = law.motion(0.0)
    result = simulate_walk(q0[0], dq0[0], law, WalkSettings(n_steps=2, t_end=1.0))
    assert result.status == "violation"
    assert "ZMP outside the stance foot" in result.reason
    assert len(result.violations) == 1 and result.violations[0].phase == 1
    last = result.samples.iloc[-1]
    assert last.t == result.t_status
    assert last.zmp > biped.params.toe_length
    past = 1e3 * (last.zmp - biped.params.toe_length)
    assert result.reason.endswith(f"x = {last.zmp:.4f} m, {past:.3g} mm past the toe (4.18)"), "names the ZMP (4.18)"
    assert np.all(result.samples.zmp.iloc[:-1] <= biped.params.toe_length)
    # Collecting instead of stopping: the walk goes on and lists every violated condition once.
    again = DesignedStep(biped, corrections=correction)
    relaxed = simulate_walk(q0[0], dq0[0], again, WalkSettings(n_steps=2, t_end=0.75, stop_on_violation=False))
    assert relaxed.status == "violation" and relaxed.samples.t.iloc[-1] > result.t_status
    assert any("ZMP" in v.reason for v in relaxed.violations)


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


def test_a_violation_in_double_support_matches_the_recorded_reactions(biped: Biped) -> None:
    """The passive robot buckles at once: the walk reports the first violated contact condition, and the
    recorded reactions (Exudyn's multipliers) at the reported time show it."""
    q0 = biped.heel_toe_configuration(q_p1=0.1, q_p2=-0.2, q1=0.2, q2=0.25, q5=0.0, d=0.2)[0]
    result = simulate_walk(q0, np.zeros(7), None, WalkSettings(gait="heel_toe", n_steps=1))
    assert result.status == "violation" and "front-heel reaction outside the friction cone" in result.reason
    assert list(result.events.columns) == list(EVENT_COLUMNS) and result.events.empty
    row = result.samples.iloc[-1]
    assert row.t == result.t_status and row.support == "double"
    assert abs(row.R1x) > biped.params.mu * row.R1y
    assert f"|R1x|/R1y = {abs(row.R1x) / row.R1y:.4g} (4.19)" in result.reason


@pytest.mark.parametrize(
    "call,match",
    [
        (lambda: simulate_walk(np.zeros(5), np.zeros(5)), r"q0: expected q_ss \(6,\) or q_ds \(7,\)"),
        (lambda: simulate_walk(np.zeros(7), np.zeros(7)), "needs gait='heel_toe'"),
        (lambda: simulate_walk(np.zeros(6), np.zeros(5)), r"dq0: expected shape"),
        (lambda: simulate_walk(np.zeros(6), np.zeros(6), torque=3), "torque must be a callable"),
        (lambda: simulate_walk(np.zeros(6), np.zeros(6), settings={"gait": "flat"}), "settings must be a WalkSettings"),
        (lambda: WalkSettings(gait="run"), "WalkSettings.gait must be one of"),
        (lambda: WalkSettings(n_steps=-1), "WalkSettings.n_steps"),
        (lambda: WalkSettings(impact_map="guess"), "WalkSettings.impact_map"),
        (lambda: WalkSettings(max_phase_duration=0.0), "WalkSettings.max_phase_duration"),
        (
            lambda: WalkSettings(knee_lock=True, solver=SolverSettings(method="rk44")),
            "WalkSettings.knee_lock needs solver method 'trapezoidal'",
        ),
        (
            lambda: WalkSettings(rear_toe_contact=True, solver=SolverSettings(method="rk44")),
            "WalkSettings.rear_toe_contact needs solver method 'trapezoidal'",
        ),
        (lambda: WalkSettings(rear_toe_sliding=True), "rear_toe_sliding needs rear_toe_contact"),
        (lambda: ExudynBiped("single", toe_slide=True), "toe_slide: only the rear-toe and rear-heel models"),
        (
            lambda: WalkSettings(rear_heel_contact=True, solver=SolverSettings(method="rk44")),
            "WalkSettings.rear_heel_contact needs solver method 'trapezoidal'",
        ),
        (lambda: ExudynBiped("double", rear_heel=True), "rear_heel: the rear-heel contact belongs to the single"),
        (lambda: ExudynBiped("single", rear_toe=True, rear_heel=True), "without rear_toe"),
        (
            lambda: ExudynBiped("single", rear_toe=True, toe_slide=True).simulate(np.zeros(6), np.zeros(6), 0.01),
            r"toe_friction: \(c, N0\) is required",
        ),
        (
            lambda: ExudynBiped("single", rear_toe=True).simulate(np.zeros(6), np.zeros(6), 0.01, toe_cone=-1.0),
            "toe_cone: a friction coefficient > 0",
        ),
    ],
)
def test_bad_walk_input_is_a_value_error(call, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        call()


@pytest.mark.parametrize("impulse_tolerance", [0.0, 0.05])
def test_lift_off_velocity_4_23_is_checked_to_the_speed_of_the_impulse_tolerance(impulse_tolerance: float) -> None:
    """(4.23) after a real flat impact (I2y = 3 N·s): the old stance foot may leave at −v only for
    v ≤ impulse_tolerance / total mass (1.1 mm/s at 0.05 N·s; 1e-8 m/s with no tolerance)."""
    from multibody import GENERAL_COORDINATES, HYDROID
    from multibody.exudyn_simulation import CONTACT_TOLERANCE, _Walk

    walk = _Walk(WalkSettings(impulse_tolerance=impulse_tolerance), HYDROID, None, None)
    q_ss = Biped().flat_feet_configuration(0.1, 0.7, 0.0, 0.3)[0]
    qg, _ = walk.models["single"].general_state(q_ss, np.zeros(6))
    v_tol = max(CONTACT_TOLERANCE, impulse_tolerance / HYDROID.total_mass)
    labels, impulse = ("I2x", "I2y", "M2"), np.array([0.0, 3.0, 0.0])
    for factor, accepted in ((0.5, True), (2.0, False)):
        dq_plus = np.zeros(9)
        dq_plus[GENERAL_COORDINATES.index("y_h")] = -factor * v_tol  # every point, foot 1 too, moves down at v
        walk.violations.clear()
        assert walk.check_impact(0.0, "flat", impulse, labels, qg, dq_plus) is accepted
        if not accepted:
            assert "(4.23)" in walk.violations[-1].reason


# ------------------------------------------------------------------------------------------- rear-toe contact
#: Exudyn's rear-toe contact (single support with toe 2 held) against the analytic KKT system: accelerations
#: (rad/s² on O(10), the Newton tolerance) and the toe reaction (N, relative to the robot's weight). Measured on
#: the test's five states (seed SEED): 4.0e-8 and 9.4e-12. The passive drift with the toe held: 8.3e-9 in 0.05 s.
TOE_CONTACT_ACCELERATION = 1e-7
TOE_CONTACT_REACTION = 1e-8


def _toe_contact_states(
    biped: Biped, rng: np.random.Generator, n: int, point: str = "toe2"
) -> tuple[np.ndarray, np.ndarray]:
    """Both feet flat (annex B.1), so toe 2 (heel 2) is on the ground, with rates that leave that point at rest."""
    d = rng.uniform(0.2, 0.4, n)
    q = biped.flat_feet_configuration(x_h=0.5 * d, y_h=rng.uniform(0.62, 0.68, n), q5=rng.uniform(-0.1, 0.1, n), d=d)
    jac = biped.jacobian(point, q, "single")  # (n, 2, 6)
    dq = rng.uniform(-0.5, 0.5, (n, 6))
    dq -= np.einsum("nij,nj->ni", np.linalg.pinv(jac), np.einsum("nij,nj->ni", jac, dq))
    return q, dq


@pytest.mark.parametrize("point", ["toe2", "heel2"])
def test_rear_toe_contact_agrees_with_the_analytic_kkt_dynamics(
    biped: Biped, rng: np.random.Generator, point: str
) -> None:
    """Single support with toe 2 held (the rear-toe model; heel 2, the rear-heel model): Exudyn's accelerations and
    multipliers at the start of a phase solve A q̈ + C q̇ + G = Bᵀ Γ + J_pᵀ R2, J_p q̈ + J̇_p q̇ = 0 with the
    analytic model (q_ss)."""
    q, dq = _toe_contact_states(biped, rng, 5, point)
    torque = rng.uniform(-20.0, 20.0, 6)
    eb = ExudynBiped("single", rear_toe=point == "toe2", rear_heel=point == "heel2")
    chain = biped.chain("single")
    actuation = biped.actuation_matrix("single")
    for qi, dqi in zip(q, dq, strict=True):
        rec = eb.simulate(qi, dqi, 1e-3, lambda t, x, v: torque, ground_check=False)
        assert rec.status == "ok"  # sample 0 is the start (a pulling R2y ends the phase there: "release")
        mass = biped.mass_matrix(qi, "single")
        bias = biped.coriolis_matrix(qi, dqi, "single") @ dqi + biped.gravity_vector(qi, "single")
        jac = biped.jacobian(point, qi, "single")
        drift = chain.accelerations(qi[None], dqi[None], np.zeros((1, 6)), [chain.point_index(point)])[0, 0]
        kkt = np.block([[mass, -jac.T], [jac, np.zeros((2, 2))]])
        sol = np.linalg.solve(kkt, np.concatenate([actuation @ torque - bias, -drift]))
        assert np.max(np.abs(rec.ddq[0] - sol[:6])) < TOE_CONTACT_ACCELERATION
        assert np.max(np.abs(eb.reactions(rec.lam[:1])["R2"][0] - sol[6:])) / biped.params.weight < TOE_CONTACT_REACTION


@pytest.mark.parametrize("point", ["toe2", "heel2"])
def test_passive_rear_toe_contact_conserves_energy_and_holds_the_toe(
    biped: Biped, rng: np.random.Generator, point: str
) -> None:
    """The passive robot on its stance foot and rear toe (rear heel): a closed loop like double support
    (ENERGY_DRIFT_DOUBLE), the point held to rounding (index 3); with the contact off the same start lets it move."""
    q, dq = _toe_contact_states(biped, rng, 1, point)
    eb = ExudynBiped("single", rear_toe=point == "toe2", rear_heel=point == "heel2")
    rec = eb.simulate(q[0], dq[0], 0.05, ground_check=False)
    assert rec.status == "ok"
    energy = eb.energy(rec.q, rec.dq)
    assert np.max(np.abs(energy - energy[0])) / abs(energy[0]) < ENERGY_DRIFT_DOUBLE
    toe = biped.positions(rec.q, "single", (point,))[point]
    assert np.max(np.abs(toe - toe[0])) < 1e-12
    assert eb.toe_ground_x() == pytest.approx(toe[0, 0], abs=1e-12)
    free = ExudynBiped("single").simulate(q[0], dq[0], 0.05, ground_check=False)  # the plain single support
    toe_free = biped.positions(free.q, "single", (point,))[point]
    assert np.max(np.abs(toe_free - toe_free[0])) > 1e-3


def test_a_held_rear_toe_lets_go_where_its_normal_reaction_vanishes(biped: Biped, rng: np.random.Generator) -> None:
    """A torque that lifts the toe: the phase ends (``contact_event="release"``) at the first sample with R2y ≤ 0,
    every earlier sample pressing the toe down."""
    q, _ = _toe_contact_states(biped, rng, 1)
    eb = ExudynBiped("single", rear_toe=True)
    lift = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 30.0])  # swing ankle: toe up (θ6 = q_p2 − q4)
    rec = eb.simulate(q[0], np.zeros(6), 0.05, lambda t, x, v: lift * min(1.0, 50.0 * t), "step", ground_check=False)
    r2y = eb.reactions(rec.lam)["R2"][:, 1]
    assert rec.contact_event == "release" and rec.event == "toe2" and r2y.size > 2
    assert r2y[-1] <= 0.0 and np.all(r2y[:-1] > 0.0)


def _turning_after_a_flat_touchdown(walk) -> tuple[np.ndarray, Callable[[float, float], np.ndarray]]:
    """Both feet flat (general coordinates), and ``turning(v_heel, v_toe)``: a post-impact velocity with foot 2 (the
    one that landed) at rest on the ground and foot 1 turning with these heel and toe speeds (m/s, vertical)."""
    from multibody import GENERAL_COORDINATES

    q_ss = Biped().flat_feet_configuration(0.15, 0.66, 0.05, 0.3)[0]
    qg, _ = walk.models["single"].general_state(q_ss, np.zeros(6))
    floating = walk.models["floating"]
    n = len(GENERAL_COORDINATES)
    points = ("heel1", "toe1", "heel2", "toe2")
    columns = [floating.point_velocities(qg, np.eye(n)[i], points) for i in range(n)]
    # rows: heel 1 and toe 1 vertical, then foot 2 x and y at heel and toe, (6, 9)
    jac = np.array(
        [[c["heel1"][1] for c in columns], [c["toe1"][1] for c in columns]]
        + [[c[p][k] for c in columns] for p in ("heel2", "toe2") for k in (0, 1)]
    )

    def turning(v_heel: float, v_toe: float) -> np.ndarray:
        return np.linalg.pinv(jac) @ np.array([v_heel, v_toe, 0.0, 0.0, 0.0, 0.0])

    return qg, turning


def test_a_flat_touchdown_that_leaves_the_old_toe_moving_down_is_caught_by_the_ground() -> None:
    """A flat impact whose old stance foot turns about its toe, heel up and toe 1 down faster than (4.23) accepts
    (measured 1.2–5 mm/s in chapter-5 gait-1 walks at 1.2–1.4 m/s with the electric drive): with the rear-toe
    contact the ground catches that toe, a ``rear_toe`` impact in the new labels, and the step starts with it held.
    The impact leaves toe 2 and foot 1 at rest and creates no kinetic energy. Without the contact it is (4.23)."""
    from multibody import HYDROID
    from multibody.exudyn_simulation import _Walk

    exchange = leg_exchange_matrix("general")
    walk = _Walk(WalkSettings(rear_toe_contact=True, impulse_tolerance=0.05), HYDROID, None, None)
    qg, turning = _turning_after_a_flat_touchdown(walk)
    floating = walk.models["floating"]
    v_tol = walk.lift_off_tolerance()

    labels, impulse = ("I2x", "I2y", "M2"), np.array([0.0, 3.0, 0.0])
    dq_plus = turning(10 * v_tol, -3 * v_tol)
    assert walk.catches_rear_toe(qg, dq_plus)
    assert not walk.catches_rear_toe(qg, turning(10 * v_tol, -0.5 * v_tol)), "within (4.23): it leaves"
    assert not walk.catches_rear_toe(qg, turning(-3 * v_tol, -3 * v_tol)), "the heel goes down too"
    assert not _Walk(WalkSettings(impulse_tolerance=0.05), HYDROID, None, None).catches_rear_toe(qg, dq_plus), (
        "no rear-toe contact"
    )
    assert not walk.check_impact(0.0, "flat", impulse, labels, qg, dq_plus)
    assert "(4.23)" in walk.violations[-1].reason
    walk.violations.clear()
    assert walk.check_impact(0.0, "flat", impulse, labels, qg, dq_plus, caught="toe1")
    q_next, dq_next = exchange @ qg, exchange @ dq_plus
    caught = walk.catch_rear(0.0, "toe2", q_next, dq_next)
    assert not walk.violations, walk.violations
    support, q, dq = caught
    assert support == "single" and walk.toe_held and walk.events[-1]["kind"] == "rear_toe"
    qg_next, dqg_next = walk.models["single"].general_state(q, dq)
    after = floating.point_velocities(qg_next, dqg_next, ("toe2", "heel1", "toe1"))
    assert max(np.abs(v).max() for v in after.values()) < 1e-12, "toe 2 and foot 1 at rest"
    assert floating.kinetic_energy(q_next, dqg_next) <= floating.kinetic_energy(q_next, dq_next) * (1 + 1e-12)


# ------------------------------------------------------------------------------------------- sliding rear toe
#: The sliding rear toe against the analytic model with the Coulomb force as an applied load: accelerations (rad/s²)
#: and the normal reaction (relative to the weight). Measured on the test's five states: 4.4e-8 and 1.9e-12.
TOE_SLIDE_ACCELERATION = 1e-7
TOE_SLIDE_REACTION = 1e-8
#: The sliding toe's energy balance, ΔE − W_actuators − W_friction, relative to the gross work, at h = 0.25 ms: the
#: trapezoidal rule's error over the test's slide (measured 5.5e-5).
TOE_SLIDE_BALANCE = 1e-4


@pytest.mark.parametrize("point", ["toe2", "heel2"])
def test_sliding_rear_toe_agrees_with_the_analytic_dynamics(biped: Biped, rng: np.random.Generator, point: str) -> None:
    """The sliding model holds toe 2 (heel 2) in y only and loads it with F = c N0 in x: Exudyn's accelerations and
    normal multiplier at the phase start solve A q̈ + C q̇ + G = Bᵀ Γ + J_yᵀ R2y + J_xᵀ F, J_y q̈ + J̇_y q̇ = 0."""
    q, dq = _toe_contact_states(biped, rng, 5, point)
    torque = rng.uniform(-20.0, 20.0, 6)
    eb = ExudynBiped("single", rear_toe=point == "toe2", rear_heel=point == "heel2", toe_slide=True)
    chain = biped.chain("single")
    actuation = biped.actuation_matrix("single")
    c, n0 = -0.9, 40.0
    for qi, dqi in zip(q, dq, strict=True):
        rec = eb.simulate(qi, dqi, 1e-3, lambda t, x, v: torque, "step", toe_friction=(c, n0), ground_check=False)
        assert rec.toe_force[0] == c * n0
        mass = biped.mass_matrix(qi, "single")
        bias = biped.coriolis_matrix(qi, dqi, "single") @ dqi + biped.gravity_vector(qi, "single")
        jac = biped.jacobian(point, qi, "single")
        drift = chain.accelerations(qi[None], dqi[None], np.zeros((1, 6)), [chain.point_index(point)])[0, 0]
        kkt = np.block([[mass, -jac[1:].T], [jac[1:], np.zeros((1, 1))]])
        rhs = np.concatenate([actuation @ torque - bias + jac[0] * c * n0, -drift[1:]])
        sol = np.linalg.solve(kkt, rhs)
        assert np.max(np.abs(rec.ddq[0] - sol[:6])) < TOE_SLIDE_ACCELERATION
        normal = eb.reactions(rec.lam[:1])["R2"][0, 1]
        assert abs(normal - sol[6]) / biped.params.weight < TOE_SLIDE_REACTION


def test_a_held_toe_slides_where_its_reaction_leaves_the_cone_and_loses_its_friction_work(
    biped: Biped, rng: np.random.Generator
) -> None:
    """``toe_cone``: the held phase ends (``"slide"``) at the first sample with |R2x| > μ R2y. The sliding phase from
    there (c = μ with R2x's sign) keeps the toe on the ground, the friction opposes the slip, and the robot's energy
    changes by the actuators' work plus the friction work ½ (F_k−1 + F_k) Δx_k (:meth:`_Walk.friction_work`)."""
    from multibody import HYDROID
    from multibody.exudyn_simulation import _Walk

    mu = HYDROID.mu
    # The swing ankle presses the toe down (inside the cone at the start: these passive states are outside it), then
    # the swing hip's growing torque drives the rear leg on until the toe's reaction leaves the cone.
    press = np.array([0.0, 0.0, 0.0, 0.0, 0.0, -40.0])
    push = press + np.array([0.0, 0.0, 0.0, 0.0, -80.0, 0.0])
    held = ExudynBiped("single", rear_toe=True)
    q = _toe_contact_states(biped, rng, 1)[0]
    rec = held.simulate(
        q[0], np.zeros(6), 0.05, lambda t, x, v: press + (push - press) * min(1.0, 20.0 * t), "step", toe_cone=mu
    )
    r2 = held.reactions(rec.lam)["R2"]
    assert rec.contact_event == "slide" and rec.event == "toe2" and rec.t.size > 3
    assert abs(r2[-1, 0]) > mu * r2[-1, 1] > 0.0 and np.all(np.abs(r2[:-1, 0]) <= mu * r2[:-1, 1])
    c = math.copysign(mu, r2[-1, 0])
    balance = {}
    for h in (1e-3, 2.5e-4):
        walk = _Walk(
            WalkSettings(rear_toe_contact=True, rear_toe_sliding=True, solver=SolverSettings(step=h)),
            HYDROID,
            None,
            None,
        )
        slide = walk.models["rear_toe_slide"]
        qg, dqg = walk.models["single"].general_state(rec.q[-1], rec.dq[-1])
        dq0 = walk.impact("rear_toe", qg, dqg)[0][1:7]  # the held toe's index-3 rounding taken up, as the walk does
        out = slide.simulate(rec.q[-1], dq0, 0.05, lambda t, x, v: push, "step", toe_friction=(c, r2[-1, 1]))
        assert out.status == "ok" and out.t.size > 5
        toe = biped.positions(out.q, "single", ("toe2",))["toe2"]
        assert np.max(np.abs(toe[:, 1])) < 1e-12, "the toe keeps its height"
        assert np.all(np.sign(np.diff(toe[:, 0])) == -np.sign(c)), "it slides against the friction force"
        walk.toe_slide = c
        work = walk.friction_work(slide, out, out.t.size)
        assert work[0] == 0.0 and np.all(np.diff(work) < 0.0), "friction only dissipates"
        energy = slide.energy(out.q, out.dq)
        theta = out.q @ (slide.P @ slide.S).T
        actuators = float(push @ (theta[-1] - theta[0]))  # a constant torque: its work is exact
        balance[h] = abs(energy[-1] - energy[0] - actuators - work[-1]) / (abs(actuators) + abs(work[-1]))
    # The balance closes as h → 0 (measured 3.1e-3 at 1 ms over this violent slide, R2y from 208 N to a −360 N pull at
    # its release, and 5.5e-5 at 0.25 ms); the walks' slides are micrometres (cosim tests).
    assert balance[2.5e-4] < TOE_SLIDE_BALANCE and balance[1e-3] > 8 * balance[2.5e-4], balance


def test_a_sliding_toe_that_stops_is_held_again_at_the_instant_its_slip_vanishes(
    biped: Biped, rng: np.random.Generator
) -> None:
    """``toe_friction``: a toe that starts sliding (a sliding rear-toe impact leaves it moving) under a friction force
    against its slip stops within the first step; the phase ends there (``"stick"``), located inside the step to
    |ẋ_toe| ≤ STICK_VELOCITY_TOLERANCE, not at the next sample where the slip has reversed (measured: −0.03 m/s at
    1 ms from 0.05 m/s, which holding the toe again would remove with an impulse)."""
    from multibody import HYDROID
    from multibody.exudyn_model import STICK_VELOCITY_TOLERANCE

    slide = ExudynBiped("single", rear_toe=True, toe_slide=True)
    h = slide.settings.step
    for q, dq in zip(*_toe_contact_states(biped, rng, 3), strict=True):
        dq = dq + np.linalg.pinv(biped.jacobian("toe2", q, "single")) @ np.array([0.05, 0.0])  # slipping in +x
        rec = slide.simulate(
            q, dq, 0.05, lambda t, x, v: np.zeros(6), "step", toe_friction=(-HYDROID.mu, 100.0), ground_check=False
        )
        assert rec.status == "ok" and rec.contact_event == "stick" and rec.event == "toe2"
        assert 0.0 < rec.t[-1] < h and rec.t.size == 2, "located inside the first step"
        velocity = biped.jacobian("toe2", rec.q[-1], "single") @ rec.dq[-1]
        assert abs(velocity[0]) <= STICK_VELOCITY_TOLERANCE


def test_a_toe_that_stops_right_after_a_sample_is_located_without_a_solver_failure(
    biped: Biped, rng: np.random.Generator
) -> None:
    """The stop of a toe that slips at 1e-14 m/s lies 1e-15 s after the phase's start: a restarted step the solver
    cannot take (chapter 5's gait-1 D at 0.1 m/s stopped there as a solver failure). The locator takes the bracket's
    converged end instead (EVENT_MIN_STEP): the phase ends in a stick at the end of its first step, where the slip,
    reversed by the friction of one step, is then held."""
    from multibody import HYDROID

    slide = ExudynBiped("single", rear_toe=True, toe_slide=True)
    h = slide.settings.step
    q, dq = (a[0] for a in _toe_contact_states(biped, rng, 1))
    dq = dq + np.linalg.pinv(biped.jacobian("toe2", q, "single")) @ np.array([1e-14, 0.0])
    rec = slide.simulate(
        q, dq, 0.05, lambda t, x, v: np.zeros(6), "step", toe_friction=(-HYDROID.mu, 100.0), ground_check=False
    )
    assert rec.status == "ok", rec.reason
    assert rec.contact_event == "stick" and rec.event == "toe2"
    assert rec.t[-1] == pytest.approx(h, rel=1e-9)


def test_a_zmp_on_the_edge_to_rounding_is_on_it_and_a_micrometre_past_it_is_named() -> None:
    """(4.18) in double support, with ZMP_EDGE_TOLERANCE (1 nm): a ZMP past heel 1 by its quotient's rounding
    (1.5e-14 m, as walked in chapter 5's gait-1 D at 1.1 m/s) or by half the tolerance is on the edge; 2 µm past it
    is a violation whose reason gives the ZMP and its distance past the heel."""
    from types import SimpleNamespace

    from multibody import HYDROID
    from multibody.exudyn_simulation import ZMP_EDGE_TOLERANCE, _Walk

    walk = _Walk(WalkSettings(), HYDROID, None, None)
    heel, toe2 = 0.0, -0.3
    rec = SimpleNamespace(t=np.array([0.0, 1e-3, 2e-3]), contact_event=None)
    forces = {"R1": np.tile([0.0, 300.0], (3, 1)), "R2": np.tile([0.0, 300.0], (3, 1))}
    on_edge = np.array([heel - 0.01, heel + 1.5e-14, heel + 0.5 * ZMP_EDGE_TOLERANCE])
    assert walk.check_samples("double", rec, forces | {"zmp": on_edge}, toe_x=toe2) == -1 and not walk.violations
    past = on_edge.copy()
    past[2] = heel + 2e-6
    assert walk.check_samples("double", rec, forces | {"zmp": past}, toe_x=toe2) == 2
    assert walk.violations[-1].t == 2e-3
    assert walk.violations[-1].reason.endswith(f"x = {past[2]:.4f} m, 0.002 mm past the heel 1 (4.18)")


def test_the_walk_accepts_the_single_support_zmp_where_the_optimiser_accepts_it() -> None:
    """(4.18) in single support: the walk stops where the optimiser's own scaled row (ZMP + l_p)(L_p − l_p − ZMP)
    R1y² / (w L_p)² (flat_foot_conditions, the same function) is below −feasibility_tolerance, no sooner: under the
    robot's weight 1.9 µm past the heel is accepted (ch5-gait2 C2 at 1.4 m/s was walked so by ideal actuators),
    2.2 µm is not; under half the weight the accepted distance is four times longer (the row goes with R1y²)."""
    from types import SimpleNamespace

    from multibody import HYDROID
    from multibody.exudyn_simulation import ZMP_ROW_TOLERANCE, _Walk
    from studies.gait.optimize import OptimizerSettings
    from studies.gait.single_support_gait import flat_foot_conditions

    assert OptimizerSettings().feasibility_tolerance == ZMP_ROW_TOLERANCE
    p, heel = HYDROID, -HYDROID.l_p
    limit = ZMP_ROW_TOLERANCE * p.L_p  # m past an edge at R1y = w, to first order
    rec = SimpleNamespace(t=np.array([0.0, 1e-3, 2e-3]), contact_event=None)
    for load, factor in ((p.weight, 1.0), (0.5 * p.weight, 4.0)):
        walk = _Walk(WalkSettings(), p, None, None)
        r1 = np.tile([0.0, load], (3, 1))
        zmp = np.array([heel + 0.01, heel - 0.95 * factor * limit, heel - 1.05 * factor * limit])
        rows = dict(flat_foot_conditions(p, r1, zmp * r1[:, 1]))["ZMP in the foot (4.18)"]
        assert rows[1] > -ZMP_ROW_TOLERANCE > rows[2]
        assert walk.check_samples("single", rec, {"R1": r1, "zmp": zmp}, toe_x=0.0) == 2
        assert walk.violations[-1].reason.endswith(f"{1e3 * 1.05 * factor * limit:.3g} mm past the heel (4.18)")
        toe_past = np.array([0.0, p.toe_length + 0.95 * factor * limit, 0.0])
        assert walk.check_samples("single", rec, {"R1": r1, "zmp": toe_past}, toe_x=0.0) == -1
    assert limit == pytest.approx(2.07e-6)


def test_a_start_with_the_leaving_foot_a_rounding_in_the_ground_is_levelled_onto_it(biped: Biped) -> None:
    """The optimised start has the old stance foot on the ground to the optimiser's tolerance (chapter 5's gait-1
    optima at 1.3 m/s: 0.6 µm in it), a hundred times the contact check's: :func:`simulate_walk` raises foot 2 onto
    the ground there (``start_level``), foot 1 and foot 2's angle unchanged, and the designed step walks. Deeper
    than :data:`START_LEVEL_TOLERANCE` it still stops at t = 0. The constant is the optimiser's accepted landing
    height."""
    from multibody import HYDROID
    from multibody.exudyn_simulation import START_LEVEL_TOLERANCE, _Walk
    from studies.gait.optimize import OptimizerSettings
    from studies.gait.tuning import Scales

    assert pytest.approx(OptimizerSettings().feasibility_tolerance * Scales().length) == START_LEVEL_TOLERANCE
    step = DesignedStep(biped)
    q0, dq0, _ = step.motion(0.0)
    walk = _Walk(WalkSettings(), HYDROID, None, None)
    settings = WalkSettings(gait="flat", n_steps=1, t_end=0.05)
    for depth, levelled in ((6e-7, True), (2 * START_LEVEL_TOLERANCE, False)):
        sunk = walk._put_at_height(q0[0].copy(), "heel2", -depth, keep_foot_angle=True)
        assert biped.positions(sunk, "single", ("toe2",))["toe2"][1] == pytest.approx(-depth, abs=1e-12)
        result = simulate_walk(sunk, dq0[0], DesignedStep(biped), settings)
        if levelled:
            assert result.status == "ok", result.reason
            assert result.start_level == pytest.approx(depth, rel=1e-9)
            first = result.samples.iloc[0]
            q_first = first[["q_p2", "q1", "q2", "q3", "q4", "q5"]].to_numpy(float)
            feet = biped.positions(q_first, "single", ("heel2", "toe2"))
            assert min(feet["heel2"][1], feet["toe2"][1]) == pytest.approx(0.0, abs=1e-12)
            assert q_first[0] == pytest.approx(sunk[0], abs=1e-15), "foot 2 keeps its angle"
            assert np.max(np.abs(q_first - sunk)) < 1e-5, "a correction of the order of the depth"
        else:
            assert result.status == "violation" and result.t_status == 0.0 and result.start_level == 0.0
            assert "heel2 went below the ground" in result.reason


# ------------------------------------------------------------------------------------------- rear-heel contact
def _rear_heel_walk():
    from multibody import HYDROID
    from multibody.exudyn_simulation import _Walk

    settings = WalkSettings(
        rear_toe_contact=True, rear_toe_sliding=True, rear_heel_contact=True, impulse_tolerance=0.05
    )
    return _Walk(settings, HYDROID, None, None)


def test_a_flat_touchdown_that_leaves_the_old_heel_moving_down_is_caught_by_the_ground() -> None:
    """The mirror of the toe's catch: a flat impact whose old stance foot tips back, heel 1 down faster than (4.23)
    accepts and toe 1 up: with the rear-heel contact the ground catches that heel, a ``rear_heel`` impact in the new
    labels, and the step starts with heel 2 held. Heel 2 and foot 1 end at rest, no kinetic energy is created."""
    walk = _rear_heel_walk()
    qg, turning = _turning_after_a_flat_touchdown(walk)
    floating = walk.models["floating"]
    v_tol = walk.lift_off_tolerance()
    dq_plus = turning(-3 * v_tol, 10 * v_tol)
    assert walk.catches_rear_heel(qg, dq_plus) and not walk.catches_rear_toe(qg, dq_plus)
    labels, impulse = ("I2x", "I2y", "M2"), np.array([0.0, 3.0, 0.0])
    assert walk.check_impact(0.0, "flat", impulse, labels, qg, dq_plus, caught="heel1")
    exchange = leg_exchange_matrix("general")
    q_next, dq_next = exchange @ qg, exchange @ dq_plus
    support, q, dq = walk.hold(0.0, "heel2", q_next, dq_next)
    assert not walk.violations, walk.violations
    assert support == "single" and walk.heel_held and not walk.toe_held
    assert walk.events[-1]["kind"] == "rear_heel" and walk.model("single") is walk.models["rear_heel"]
    qg_next, dqg_next = walk.models["single"].general_state(q, dq)
    after = floating.point_velocities(qg_next, dqg_next, ("heel2", "heel1", "toe1"))
    assert max(np.abs(v).max() for v in after.values()) < 1e-12, "heel 2 and foot 1 at rest"
    assert floating.kinetic_energy(q_next, dqg_next) <= floating.kinetic_energy(q_next, dq_next) * (1 + 1e-12)


def test_a_heel_let_go_and_caught_at_one_instant_slides_against_its_sticking_pull(biped: Biped) -> None:
    """At a chapter-5 gait-1 exchange the old stance heel, held, pulled the ground ((−118, −73) N), so it was let go;
    free, it went straight back down, so it was caught again at the same instant. The ground can do neither, so the
    heel slides: taken up at the instant it was let go it starts sliding, c = μ with the sign of the pull's R2x
    (:meth:`_Walk.take_up`). Taken up later, it is held."""
    from types import SimpleNamespace

    from multibody import HYDROID

    q, dq = _toe_contact_states(biped, np.random.default_rng(5), 1, "heel2")
    rec = SimpleNamespace(t=np.array([0.1]), q=q, dq=dq)
    for released, slide in (((0.1, "heel2", -118.0), -HYDROID.mu), ((0.1 - 1e-3, "heel2", -118.0), 0.0)):
        walk = _rear_heel_walk()
        walk.released = released
        support, _, _ = walk.take_up(rec, "heel2")
        assert support == "single" and walk.heel_held and walk.toe_slide == slide
        assert walk.released is None and walk.events[-1]["kind"] == "rear_heel"
        expected = "rear_heel_slide" if slide else "rear_heel"
        assert walk.model("single") is walk.models[expected]


def test_a_foot_rocks_onto_its_other_end_where_the_held_one_lets_go(biped: Biped) -> None:
    """The held toe lets go at the sample where the heel has come down within that step (below the ground by 1 µm,
    moving down): the foot rocks onto its heel, which is levelled onto the ground and held (:meth:`_Walk.rocks_onto`;
    the levelling's energy is a few µJ and booked). A heel still above the ground, or rising, is left free."""
    from types import SimpleNamespace

    walk = _rear_heel_walk()
    q, _ = _toe_contact_states(biped, np.random.default_rng(6), 1, "toe2")
    sunk = walk._put_at_height(q[0].copy(), "heel2", -1e-6, keep_foot_angle=False)
    down = np.linalg.pinv(biped.jacobian("heel2", sunk, "single")) @ np.array([0.0, -1e-3])
    rec = SimpleNamespace(t=np.array([0.2]), q=sunk[None], dq=down[None])
    rocked = walk.rocks_onto("toe2", rec)
    assert rocked is not None
    point, q_level, level = rocked
    assert point == "heel2"
    assert biped.positions(q_level, "single", ("heel2",))["heel2"][1] == pytest.approx(0.0, abs=1e-12)
    assert np.max(np.abs(q_level - sunk)) < 1e-4 and abs(level) < 1e-3
    assert walk.rocks_onto("toe2", SimpleNamespace(t=rec.t, q=sunk[None], dq=-down[None])) is None, "rising"
    above = walk._put_at_height(q[0].copy(), "heel2", 1e-3, keep_foot_angle=False)
    assert walk.rocks_onto("toe2", SimpleNamespace(t=rec.t, q=above[None], dq=down[None])) is None, "above"
    support, _, _ = walk.take_up(rec, point, q_level, level)
    assert support == "single" and walk.heel_held and walk.events[-1]["E_level"] == level


def test_a_located_contact_above_the_ground_is_not_taken_up(biped: Biped) -> None:
    """The event search restarts the step from the sample before; after a torque jump its recomputed initial
    accelerations can leave the point above the ground where the continued step had gone below (chapter 5's gait-1
    B1-knee at 1.1 m/s: heel 2 −1.6 µm at the sample, +3.7 µm and rising after the restart), and
    :meth:`ExudynBiped.simulate` then takes the step's end. Nothing touches there: the single support goes on free,
    with no impact (holding it took a pulling impulse, (4.21))."""
    from types import SimpleNamespace

    walk = _rear_heel_walk()
    q, _ = _toe_contact_states(biped, np.random.default_rng(7), 1, "toe2")
    above = walk._put_at_height(q[0].copy(), "heel2", 3.7e-6, keep_foot_angle=False)
    up = np.linalg.pinv(biped.jacobian("heel2", above, "single")) @ np.array([0.0, 0.01])
    rec = SimpleNamespace(t=np.array([0.35]), q=above[None], dq=up[None])
    support, q_next, dq_next = walk.take_up(rec, "heel2")
    assert support == "single" and not (walk.heel_held or walk.toe_held) and not walk.events
    np.testing.assert_array_equal(q_next, above)
    np.testing.assert_array_equal(dq_next, up)
