"""The rear-toe and rear-heel contacts: Exudyn's held and sliding rear-point models against the analytic dynamics,
and the walk's take-up, release, slide and catch of a leaving foot (:mod:`multibody.exudyn_rear_contact`).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from multibody import GENERAL_COORDINATES, Biped, leg_exchange_matrix
from multibody.exudyn_model import ExudynBiped, SolverSettings
from multibody.exudyn_simulation import WalkSettings

from .exudyn_helpers import ENERGY_DRIFT_DOUBLE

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
    (mm/s in gait-1 walks with the electric drive): with the rear-toe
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
    cannot take. The locator takes the bracket's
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
    """An old stance heel, held, that pulls the ground ((−118, −73) N) is let go; free, it goes straight back down,
    so it is caught again at the same instant. The ground can do neither, so the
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
    accelerations can leave the point above the ground where the continued step had gone below (heel 2 −1.6 µm at the
    sample, +3.7 µm and rising after the restart), and
    :meth:`ExudynBiped.simulate` then takes the step's end. Nothing touches there: the single support goes on free,
    with no impact (holding it would take a pulling impulse, (4.21))."""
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


# ------------------------------------------------------------------------------------------- rocking landing
#: The off-flat start of the rocking-landing test: the swing foot's angle q_p2 (rad; < 0 toe first) and its landing
#: end's height (m) and downward speed (m/s) there, the robot's weight held by gravity compensation but at the swing
#: ankle.
ROCKING_FOOT_ANGLE = 0.02
ROCKING_HEIGHT, ROCKING_SPEED = 2e-4, 0.05


#: What the rocking-landing test's foot touches with, in order: on its toe it rocks flat about it; on its heel, its
#: ankle passive, the heel's impact stops it and lets it go at once (the foot tips forward), so it lands on its
#: toe, then flat.
ROCKING_SEQUENCES = {"toe2": ("toe2", "heel2"), "heel2": ("heel2", "toe2", "heel2")}


@pytest.mark.parametrize("point", ["toe2", "heel2"])
def test_a_foot_landing_on_one_end_is_held_there_and_rocks_flat(biped: Biped, point: str) -> None:
    """WalkSettings.rocking_landing: a swing foot that touches down 20 mrad off flat on its toe (heel) is held there
    by that end's impact (``landing_toe``, ``landing_heel``), rocks about it, and lands flat when its other end
    arrives (the flat impact (3.35), the step counted). Each impact stops what it holds (the landing end with the
    stance foot at rest, then the whole landing foot) to 1e-12 m/s, never creates kinetic energy, and agrees with the
    analytic impact map to 1e-12; a held end does not move, pressed onto the ground, until it lets go. Without the
    rocking landing the same touchdown is a violation."""
    from multibody import HYDROID
    from multibody.exudyn_simulation import _Walk, simulate_walk

    rear = {"rear_toe_contact": True, "rear_toe_sliding": True, "rear_heel_contact": True, "impulse_tolerance": 0.05}
    q = biped.flat_feet_configuration(0.03, 0.66, 0.05, 0.25)[0].copy()  # the centre of mass over the stance foot
    q[0] = -ROCKING_FOOT_ANGLE if point == "toe2" else ROCKING_FOOT_ANGLE
    q = _Walk(WalkSettings(**rear), HYDROID, None, None)._put_at_height(q, point, ROCKING_HEIGHT, True)
    dq = np.linalg.pinv(biped.jacobian(point, q, "single")) @ np.array([0.0, -ROCKING_SPEED])
    actuation = biped.actuation_matrix("single")

    def hold_weight(t: float, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Gravity compensation at every joint but the swing ankle, which lets the landing foot turn and load its
        landing end."""
        torque = np.linalg.lstsq(actuation, biped.gravity_vector(x, "single"), rcond=None)[0]
        torque[5] = 0.0
        return torque

    res = simulate_walk(q, dq, hold_weight, WalkSettings(n_steps=1, rocking_landing=True, **rear))
    assert res.status == "ok", res.reason
    points = ROCKING_SEQUENCES[point]
    assert list(res.events["kind"]) == [*(f"landing_{p[:-1]}" for p in points[:-1]), "flat"]
    assert list(res.events["point"]) == list(points)
    eb = ExudynBiped("floating")
    samples = res.samples
    for k, event in enumerate(res.events.itertuples()):
        assert event.ke_plus <= event.ke_minus * (1.0 + 1e-12), "an impact never creates kinetic energy"
        assert event.impact_map_difference < 1e-12
        flat = k == len(points) - 1  # the old stance foot leaves the flat impact (4.23)
        stopped = ("heel2", "toe2") if flat else (event.point, "heel1", "toe1")
        after = eb.point_velocities(event.q_minus, event.dq_plus, stopped)
        assert max(np.abs(v).max() for v in after.values()) < 1e-12
        if flat:
            assert abs(event.q_minus[1]) < 1e-9, "the foot is flat when its other end lands"
            continue
        t_next = res.events["t"].iloc[k + 1]
        rocking = samples[(samples["phase"] > event.phase) & (samples["t"] <= t_next)]
        rocking = rocking[rocking["phase"] == rocking["phase"].iloc[0]]  # until it lets go or lands flat
        held = eb.point_positions(rocking[list(GENERAL_COORDINATES)].to_numpy(), (event.point,))[event.point]
        assert np.max(np.abs(held - held[0])) < 1e-9, "the landing end is held"
        assert (rocking["R2y"].iloc[:-1] > 0.0).all(), "and pressed onto the ground"
        assert len(rocking) > (5 if k == len(points) - 2 else 0), "the last end held rocks the foot flat"
    off = simulate_walk(q, dq, hold_weight, WalkSettings(n_steps=1, **rear))
    assert off.status == "violation" and "not flat" in off.reason
    with pytest.raises(ValueError, match="rocking_landing needs"):
        WalkSettings(rocking_landing=True)


def test_an_end_whose_no_slip_stop_would_pull_slides_against_its_motion() -> None:
    """A swing foot's end that touches the ground moving forward: stopping it without slip would take a pulling
    normal impulse, which the ground cannot give, so it slides, c = −μ sign(ẋ) (against its motion); with no
    horizontal motion there is nothing to slide (None); a normal impulse within ``impulse_tolerance`` is no impact."""
    from multibody import HYDROID

    walk = _rear_heel_walk()
    labels = ("I1x", "I1y", "M1", "I2x_heel", "I2y_heel")
    pull = np.array([0.0, 1.0, 0.0, -0.4, -0.3])
    assert walk.sliding_coefficient(pull, labels, "heel2", slip=0.8) == -HYDROID.mu
    assert walk.sliding_coefficient(pull, labels, "heel2", slip=-0.8) == HYDROID.mu
    assert walk.sliding_coefficient(pull, labels, "heel2", slip=0.0) is None
    tiny = np.array([0.0, 1.0, 0.0, -0.4, -0.01])
    assert walk.sliding_coefficient(tiny, labels, "heel2", slip=0.8) is None
    outside = np.array([0.0, 1.0, 0.0, -0.4, 0.3])  # |I2x| > μ I2y: slides with the no-slip impulse's sign
    assert walk.sliding_coefficient(outside, labels, "heel2", slip=0.8) == -HYDROID.mu
