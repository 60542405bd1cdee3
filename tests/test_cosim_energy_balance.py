"""The co-simulation's energy accounting (cosim.energy): the trapezoidal rule's torque, the joint × mode table, the
robot balance with springs, impacts and the interface damper, the balance check of a walk.

The gaits come from the optimiser at test time (a few seconds each), never from pinned numbers.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from cosim import CoSimSettings, run_cosim
from cosim.actuators import PHYSICAL_JOINTS
from cosim.energy import (
    ROBOT_BALANCE_TOLERANCE,
    applied_torque,
    balance_failure,
    effective_torque,
    joint_mode_table,
    robot_balance,
)
from tests.cosim_helpers import PLAIN_TWO_STARTS, _reference, gait2_ideal_walk


@pytest.fixture(scope="module")
def ideal_walk():
    """The gait-2 optimum walked 4 steps with the ideal actuator (default settings)."""
    return gait2_ideal_walk()


def test_effective_torque_of_the_trapezoidal_rule() -> None:
    rng = np.random.default_rng(7)
    gamma = rng.normal(size=(6, 2))
    phase = np.array([0, 0, 0, 0, 1, 1])
    out = effective_torque(gamma, phase)
    np.testing.assert_array_equal(out[0], gamma[0])  # first step of a phase
    np.testing.assert_array_equal(out[1], 0.5 * (gamma[0] + gamma[1]))
    np.testing.assert_array_equal(out[2], gamma[2])  # located last step
    np.testing.assert_array_equal(out[3], 0.0)  # the impact
    np.testing.assert_array_equal(out[4], gamma[4])


def test_joint_mode_table_is_a_pure_function_of_the_log() -> None:
    t = np.linspace(0.0, 0.01, 11)
    e_mech = np.cumsum(np.r_[0.0, np.tile([1.0, -0.5], 5)])
    log = pd.DataFrame({"t": t})
    for joint in PHYSICAL_JOINTS:
        log[f"{joint}.E_mech"] = e_mech
        log[f"{joint}.E_el"] = 2.0 * t + e_mech
        log[f"{joint}.E_loss"] = 2.0 * t
        log[f"{joint}.E_stored"] = 0.0
        log[f"{joint}.E_unmet"] = 0.0
        log[f"{joint}.working_mode"] = ["", *(["normal"] * 5), *(["storage"] * 5)]
    table = joint_mode_table(log, ("E_el", "E_mech", "E_loss", "E_stored", "E_unmet"))
    assert len(table) == 12
    normal = table[(table.joint == "left_knee") & (table.working_mode == "normal")].iloc[0]
    assert normal.W_pos == pytest.approx(3.0) and normal.W_neg == pytest.approx(-1.0)
    assert table.residual_rel.max() < 1e-12


def test_ideal_actuator_mechanical_balance_closes(ideal_walk) -> None:
    robot = robot_balance(ideal_walk.timeseries, ideal_walk.events)
    assert robot["E_impact_loss"] > 0, "gait 2 loses kinetic energy at every flat-foot impact"
    assert robot["residual_rel"] < ROBOT_BALANCE_TOLERANCE
    table = joint_mode_table(ideal_walk.actuator_log, ideal_walk.output_names)
    assert set(table.joint) == set(PHYSICAL_JOINTS)
    # The ideal actuator's work is the multibody work of the applied torque, up to the trapezoidal mean.
    assert table.E_mech.sum() == pytest.approx(robot["W_actuators"], rel=ROBOT_BALANCE_TOLERANCE)


def test_energy_per_step_adds_up_to_the_walk(ideal_walk) -> None:
    """The steps' electrical energies add up to the walk's (to rounding); each step of a tracked walk covers the
    optimum's step length; the last step's E/m is its own E_el over its own distance."""
    from cosim.energy import step_table, totals

    steps = step_table(ideal_walk.timeseries, ideal_walk.completed)
    table = joint_mode_table(ideal_walk.actuator_log, ideal_walk.output_names)
    assert len(steps) == 4 and steps["complete"].all()
    assert steps["E_el_J"].sum() == pytest.approx(table["E_el"].sum(), rel=1e-12, abs=1e-12)
    np.testing.assert_allclose(steps["distance_m"], ideal_walk.reference.step_length, rtol=0.02)
    # up to the landings' levelling (the touchdown puts the foot flat, moving the hip by nanometres)
    assert steps["distance_m"].sum() == pytest.approx(ideal_walk.distance_m, abs=1e-6)
    robot = robot_balance(ideal_walk.timeseries, ideal_walk.events)
    tot = totals(table, robot, ideal_walk.steps_completed, ideal_walk.distance_m, 1.0, steps)
    last = steps.iloc[-1]
    assert tot["last_step_energy_per_metre_J_per_m"] == pytest.approx(last["E_el_J"] / last["distance_m"], rel=1e-12)
    # A stopped walk's last step is incomplete: only the steps it went through count.
    stopped = step_table(ideal_walk.timeseries, completed=False)
    assert list(stopped["complete"]) == [True, True, True, False]


def test_applied_torque_adds_the_interface_damper() -> None:
    """The torque that acted on the plant with the damper c (ω_k − θ̇): F_k = Γ_k + c_k (ω_k − θ̇_k+1) at the end of
    step k, the trapezoidal mean ½ (F_k−1 + F_k) inside a phase, ½ (Γ_k + F_k) on its first and located last step."""
    rng = np.random.default_rng(3)
    n = 6
    frame = pd.DataFrame({"phase": [0, 0, 0, 0, 1, 1]})
    gamma, c, w, rate = (rng.normal(size=(n, 6)) for _ in range(4))
    c = np.abs(c)
    for i in range(6):
        frame[f"Gamma_{i + 1}"] = gamma[:, i]
        frame[f"c_iface_{i + 1}"] = c[:, i]
        frame[f"omega_iface_{i + 1}"] = w[:, i]
        frame[f"dtheta_{i + 1}"] = rate[:, i]
    out = applied_torque(frame)
    end = gamma[:-1] + c[:-1] * (w[:-1] - rate[1:])
    np.testing.assert_allclose(out[0], 0.5 * (gamma[0] + end[0]))
    np.testing.assert_allclose(out[1], 0.5 * (end[0] + end[1]))
    np.testing.assert_allclose(out[2], 0.5 * (gamma[2] + end[2]))  # located last step
    np.testing.assert_array_equal(out[3], 0.0)  # the impact
    np.testing.assert_allclose(out[4], 0.5 * (gamma[4] + end[4]))
    frame[[f"c_iface_{i + 1}" for i in range(6)]] = 0.0
    np.testing.assert_array_equal(applied_torque(frame), effective_torque(gamma, frame["phase"].to_numpy()))


def test_balance_failure_names_the_row_that_does_not_close() -> None:
    """The study report's physics check of a walk (issue #9): the issue's tolerances, per joint × mode and robot."""
    good = {
        "joints": [{"joint": "left_knee", "working_mode": "storage", "residual_rel": 1e-12}],
        "robot": {"residual_rel": 3e-3},
    }
    assert balance_failure(good) == ""
    bad_joint = {
        **good,
        "joints": [*good["joints"], {"joint": "right_hip", "working_mode": "normal", "residual_rel": 2e-6}],
    }
    assert "right_hip (normal)" in balance_failure(bad_joint) and "> 1e-06" in balance_failure(bad_joint)
    assert "robot energy balance" in balance_failure({**good, "robot": {"residual_rel": 2e-2}})
    assert "robot energy balance" in balance_failure({**good, "robot": {}}), "a missing residual is not a pass"


def test_support_leg_spring_engagement_is_booked_in_the_robot_balance() -> None:
    """Case B1 (a spring on the support ankle only): at every leg exchange the spring is released with its
    deflection and engaged on the new stance ankle at its angle, so the stored energy (3.23) jumps. The robot
    balance books that as E_spring_switch, the jumps of ½ K (θ1 − θ0)², and then closes; without it the
    residual is the jumps themselves."""
    from studies.gait.cases import CaseOptions
    from studies.gait.optimize import OptimizerSettings, optimize_gait

    result = optimize_gait(2, 0.5, CaseOptions("B1", joint="ankle"), "torque", OptimizerSettings(**PLAIN_TWO_STARTS))
    assert result.ok, result.message
    reference = _reference(result)
    K = reference.springs[0]
    assert K > 0 and not any(reference.springs[1:]), reference.springs
    res = run_cosim(reference, CoSimSettings(n_steps=3))
    assert res.status == "completed", res.reason
    frame = res.timeseries
    robot = robot_balance(frame, res.events)
    assert robot["residual_rel"] < ROBOT_BALANCE_TOLERANCE
    theta0 = reference.spring_model().theta0[0]
    stored = 0.5 * K * (frame["theta_1"].to_numpy() - theta0) ** 2
    np.testing.assert_allclose(frame["E_springs"], stored, rtol=1e-12, atol=1e-12)
    boundary = np.flatnonzero(frame["phase"].to_numpy()[1:] != frame["phase"].to_numpy()[:-1])
    jumps = stored[boundary + 1] - stored[boundary]
    assert len(boundary) >= 2 and robot["E_spring_switch"] == pytest.approx(jumps.sum(), rel=1e-12)
    assert abs(robot["E_spring_switch"]) > 10 * abs(robot["residual"]), "the term is what closes the balance"


def test_impacts_at_the_walks_last_instant_count_only_with_their_post_impact_row() -> None:
    """A walk that ends at its last touchdown records no post-impact row, so the impacts of that instant are not in
    its energy change and not in the balance: there may be two (a flat touchdown, then the rear-toe impact of the
    old stance toe the ground catches). With the post-impact row recorded, they count."""
    n = 4
    frame = pd.DataFrame({"t": [0.0, 0.001, 0.002, 0.002], "phase": [0, 0, 0, 1], "E_robot": [10.0, 10.0, 10.0, 7.0]})
    for i in range(1, 7):
        frame[f"theta_{i}"] = 0.0
        frame[f"Gamma_{i}"] = 0.0
    events = pd.DataFrame({"t": [0.002, 0.002], "ke_minus": [5.0, 3.0], "ke_plus": [3.0, 2.0]})
    with_row = robot_balance(frame, events)
    assert with_row["E_impact_loss"] == 3.0 and with_row["residual"] == 0.0
    without_row = robot_balance(frame.iloc[: n - 1], events)
    assert without_row["E_impact_loss"] == 0.0 and without_row["residual"] == 0.0


def test_periodic_cycle_is_the_last_two_complete_steps() -> None:
    """cosim.energy.periodic_cycle: the settling walk's measured cycle is its last two complete steps, E/m over both,
    periodic when their stored energy comes back to within PERIODIC_TOLERANCE of their E_el; fewer than three complete
    steps leave nothing to settle."""
    from cosim.energy import PERIODIC_TOLERANCE, periodic_cycle

    steps = pd.DataFrame(
        {
            "step": [0, 1, 2, 3, 4],
            "distance_m": [0.2, 0.25, 0.25, 0.25, 0.1],
            "E_el_J": [1.0, 2.0, 3.0, 5.0, 9.0],
            "E_stored_delta_J": [0.5, 0.1, 0.004, -0.002, 0.3],
            "complete": [True, True, True, True, False],
        }
    )
    cycle = periodic_cycle(steps)
    assert cycle["periodic_steps"] == [2, 3]
    assert cycle["periodic_energy_per_metre_J_per_m"] == pytest.approx(8.0 / 0.5, rel=1e-15)
    assert cycle["periodic_E_stored_delta_J"] == pytest.approx(0.002, rel=1e-12)
    assert cycle["periodic"] and PERIODIC_TOLERANCE * 8.0 >= 0.002, "0.002 J on 8 J is within the tolerance"
    unsettled = periodic_cycle(steps.assign(E_stored_delta_J=[0.5, 0.1, 0.05, 0.0, 0.3]))
    assert not unsettled["periodic"], "0.05 J on 8 J is not periodic"
    short = periodic_cycle(steps.iloc[:2])
    assert short["periodic_steps"] == [] and not short["periodic"]
    # Its parts per metre: the joints' work, each loss kind, the losses of no kind, the stored change; they add up.
    with_parts = steps.assign(
        E_mech_J=[0.2, 1.0, 1.5, 2.5, 5.0],
        E_loss_J=[0.3, 0.9, 1.496, 2.502, 3.7],
        E_loss_pump_J=[0.1, 0.5, 1.0, 2.0, 3.0],
    )
    parts = periodic_cycle(with_parts)["periodic_parts_J_per_m"]
    assert parts == pytest.approx(
        {"E_mech": 8.0, "E_loss_pump": 6.0, "E_loss_other": 1.996, "E_stored_delta": 0.004}, rel=1e-12
    )
    assert sum(parts.values()) == pytest.approx(cycle["periodic_energy_per_metre_J_per_m"], rel=1e-12)
    assert cycle["periodic_parts_J_per_m"] == {}, "a step table of E_el and distances only has no parts"
