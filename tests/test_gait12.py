"""Gait 1/2 optimisation: exact gradients, and optima checked against the model independently of the optimiser."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from multibody import Biped, leg_exchange_matrix
from studies.gait.cases import CaseOptions
from studies.gait.criteria import storage_power
from studies.gait.optimize import CompiledProblem, OptimizerSettings, default_guess, optimize_gait
from studies.gait.result import TRAJECTORY_COLUMNS, GaitResult
from studies.gait.single_support_gait import SingleSupportGait

#: Gradient check (issue #4): relative 1e-6 against central differences.
GRADIENT_RTOL = 1e-6
#: The optimiser's fine-grid acceptance (scaled units), and the bound for independent re-checks (SI).
FEASIBLE = OptimizerSettings().feasibility_tolerance
#: Cyclicity of the stored step through impact and leg exchange (issue #4).
CYCLIC = 1e-8
#: Criteria re-integrated from the CSV (issue #4).
CRITERIA_RTOL = 1e-6
FAST = OptimizerSettings(starts=2, seed=1, hops=0)


@pytest.fixture(scope="module")
def biped() -> Biped:
    return Biped()


@pytest.fixture(scope="module")
def gait2(tmp_path_factory: pytest.TempPathFactory) -> tuple[GaitResult, GaitResult]:
    """The gait-2 optimum at 0.5 m/s (case A, C_Γ), and the same reloaded from disk."""
    result = optimize_gait(2, 0.5, CaseOptions(), "torque", FAST)
    out = result.save(tmp_path_factory.mktemp("gait2"))
    return result, GaitResult.load(out)


def _series(df: pd.DataFrame, prefix: str = "") -> np.ndarray:
    return df[[f"{prefix}{c}" for c in ("q_p2", "q1", "q2", "q3", "q4", "q5")]].to_numpy()


@pytest.mark.parametrize(
    "gait,case,objective",
    [
        (2, CaseOptions(), "torque"),
        (1, CaseOptions(), "energy"),
        (2, CaseOptions("C1"), "storage"),
        (2, CaseOptions("B2", joint="knee"), "hydraulic"),
        (1, CaseOptions("D"), "torque"),
    ],
)
def test_gradients_match_finite_differences(biped: Biped, gait: int, case: CaseOptions, objective: str) -> None:
    problem = SingleSupportGait(gait, 0.6, case, objective, biped)
    compiled = CompiledProblem(problem, OptimizerSettings(n_grid=21))
    rng = np.random.default_rng(7)
    for _ in range(2):
        x = default_guess(problem) + 0.2 * problem.layout.spread * rng.standard_normal(problem.layout.size)
        jac = compiled.jacobian(x)
        fd = np.empty_like(jac)
        for j in range(x.size):
            h = 1e-6 * max(1.0, abs(x[j]))
            e = np.zeros_like(x)
            e[j] = h
            fd[:, j] = (compiled.values(x + e) - compiled.values(x - e)) / (2 * h)
        row_scale = np.max(np.abs(jac), axis=1, keepdims=True)
        assert np.all(np.abs(jac - fd) <= GRADIENT_RTOL * (np.abs(jac) + row_scale) + 1e-9)


def test_gait2_optimum_is_optimal_and_feasible(gait2: tuple[GaitResult, GaitResult]) -> None:
    result, _ = gait2
    assert result.status == "optimal", result.message
    assert result.converged and result.max_violation <= FEASIBLE
    assert 0.05 < result.step_length < 1.0
    assert result.step_time == pytest.approx(result.step_length / 0.5, rel=1e-12)


def test_gait2_constraints_hold_on_the_stored_fine_grid(biped: Biped, gait2: tuple[GaitResult, GaitResult]) -> None:
    """Re-checked from trajectory.csv with the model and the limits, not with the optimiser's code."""
    _, loaded = gait2
    df = loaded.trajectory
    assert len(df) == 4 * (OptimizerSettings().n_grid - 1) + 1
    p, lim = biped.params, biped.params.limits
    slack = 1e-9
    torque = df[[f"torque_{i}" for i in range(1, 7)]].to_numpy()
    rate = df[[f"dtheta_{i}" for i in range(1, 7)]].to_numpy()
    theta = df[[f"theta_{i}" for i in range(1, 7)]].to_numpy()
    assert np.all(np.abs(torque) <= np.asarray(lim.torque_max) * (1 + FEASIBLE))
    assert np.all(np.abs(rate) <= np.asarray(lim.dtheta_max) * (1 + FEASIBLE))
    assert np.all(theta >= np.asarray(lim.theta_min) - slack) and np.all(theta <= np.asarray(lim.theta_max) + slack)
    assert np.all(df.R1y > 0)
    assert np.all(np.abs(df.R1x) <= p.mu * df.R1y + slack)
    assert np.all(df.zmp >= -p.l_p - 1e-6) and np.all(df.zmp <= p.toe_length + 1e-6)
    assert np.all(df.heel2_y >= -1e-6) and np.all(df.toe2_y >= -1e-6)
    impulse = loaded.impact
    assert impulse["I2y"] > 0 and abs(impulse["I2x"]) <= p.mu * impulse["I2y"]
    assert -p.l_p <= impulse["M2"] / impulse["I2y"] <= p.toe_length


def test_gait2_state_after_impact_and_exchange_is_the_initial_state(
    biped: Biped, gait2: tuple[GaitResult, GaitResult]
) -> None:
    _, loaded = gait2
    df = loaded.trajectory
    q, dq = _series(df), _series(df, "dq_")
    q_gen, dq_gen = biped.to_general(q[-1], dq[-1], support="single")
    after = biped.impact("flat", q_gen, dq_gen)
    e = leg_exchange_matrix("general")
    new_q, new_dq = e @ q_gen, e @ after.dq_plus
    start_q, start_dq = biped.to_general(q[0], dq[0], support="single")
    assert np.max(np.abs(new_q[:7] - start_q[:7])) < CYCLIC
    assert np.max(np.abs(new_dq - start_dq)) < CYCLIC
    # The swing foot lands flat on the ground.
    pos = biped.positions(q[-1], "single", ("heel2", "toe2"))
    assert abs(pos["heel2"][1]) < CYCLIC and abs(pos["toe2"][1]) < CYCLIC


def test_stored_torques_equal_the_model_on_the_stored_motion(
    biped: Biped, gait2: tuple[GaitResult, GaitResult]
) -> None:
    _, loaded = gait2
    df = loaded.trajectory
    res = biped.single_support(_series(df), _series(df, "dq_"), _series(df, "ddq_"))
    torque = df[[f"torque_{i}" for i in range(1, 7)]].to_numpy()
    assert np.max(np.abs(res.torque - torque)) < 1e-9
    assert np.max(np.abs(res.grf - df[["R1x", "R1y"]].to_numpy())) < 1e-9
    assert np.max(np.abs(res.zmp - df.zmp.to_numpy())) < 1e-12


def _criteria_from_csv(df: pd.DataFrame, d: float, weight: float) -> dict[str, float]:
    t = df.t.to_numpy()
    torque = df[[f"torque_{i}" for i in range(1, 7)]].to_numpy()
    power = torque * df[[f"dtheta_{i}" for i in range(1, 7)]].to_numpy()
    duration = t[-1] - t[0]
    energy = np.trapezoid(np.abs(power).sum(axis=1), t) / d
    return {
        "torque": np.trapezoid((torque**2).sum(axis=1), t) / d,
        "energy": energy,
        "hydraulic": duration * np.abs(power).max(axis=0).sum() / d,
        "cost_of_transport": energy / weight,
    }


def test_stored_criteria_equal_their_definitions(biped: Biped, gait2: tuple[GaitResult, GaitResult]) -> None:
    result, loaded = gait2
    expected = _criteria_from_csv(loaded.trajectory, loaded.step_length, biped.params.weight)
    for name, value in expected.items():
        assert loaded.criteria[name] == pytest.approx(value, rel=CRITERIA_RTOL), name
    assert loaded.criteria["storage"] == pytest.approx(loaded.criteria["hydraulic"], rel=1e-12)  # nothing locked
    assert loaded.criteria == result.criteria and loaded.parameters == result.parameters


def test_result_reloads_losslessly(gait2: tuple[GaitResult, GaitResult]) -> None:
    result, loaded = gait2
    assert list(loaded.trajectory.columns) == list(result.trajectory.columns)
    assert set(TRAJECTORY_COLUMNS) <= set(loaded.trajectory.columns)
    assert np.array_equal(loaded.trajectory.to_numpy(), result.trajectory.to_numpy())
    for key in ("status", "gait", "case", "speed", "objective", "step_length", "step_time", "max_violation"):
        assert getattr(loaded, key) == getattr(result, key)
    assert loaded.provenance["git_commit"] and "settings" in loaded.provenance


def test_knee_locked_gait_has_a_still_knee_and_no_knee_power(biped: Biped) -> None:
    result = optimize_gait(2, 0.5, CaseOptions("C2", knee_angle=0.2), "torque", FAST)
    assert result.status == "optimal", result.message
    df = result.trajectory
    assert np.max(np.abs(df.dtheta_2)) < 1e-10
    assert np.max(np.abs(df.theta_2 - 0.2)) < 1e-10
    assert np.max(np.abs(df.torque_2 * df.dtheta_2)) == 0.0 and np.all(df.torque_2 == 0.0)
    assert np.max(np.abs(df.knee_lock_torque)) > 1.0  # the lock carries the knee
    assert set(result.impact) == {"I2x", "I2y", "M2", "Ik2"}


def test_zero_stiffness_spring_gives_the_basic_criterion() -> None:
    one = OptimizerSettings(starts=1, hops=0)
    basic = optimize_gait(2, 0.5, CaseOptions(), "torque", one)
    spring = optimize_gait(2, 0.5, CaseOptions("B1", joint="knee", stiffness=0.0), "torque", one)
    assert basic.status == spring.status == "optimal"
    assert spring.criteria["torque"] == pytest.approx(basic.criteria["torque"], rel=1e-9)


def test_gait1_swing_foot_lands_with_zero_velocity(biped: Biped) -> None:
    result = optimize_gait(1, 0.5, CaseOptions(), "torque", FAST)
    assert result.status == "optimal", result.message
    df = result.trajectory
    q, dq = _series(df), _series(df, "dq_")
    ch = biped.single
    sole = ch.velocities(q[-1:], dq[-1:], [ch.point_index("sole2")])[0, 0]
    assert np.max(np.abs(sole)) < 1e-10 and abs(dq[-1, 0]) < 1e-12
    # No impact: the next step starts with E applied to this state.
    e = leg_exchange_matrix("single")
    assert np.max(np.abs(e @ dq[-1] - dq[0])) < CYCLIC
    assert result.impact == {}


def test_impossible_speed_is_reported_infeasible() -> None:
    result = optimize_gait(2, 6.0, CaseOptions(), "torque", OptimizerSettings(starts=1, hops=0, max_iterations=60))
    assert result.status in ("infeasible", "not_converged") and not result.ok
    if result.status == "infeasible":
        assert "violated:" in result.message  # the violated constraints are named


def test_storage_power_solves_6_20() -> None:
    t = np.linspace(0.0, 2.0, 2001)
    demand = np.where(t > 1.0, 100.0, 0.0)  # held for 1 s, then a 100 W pulse for 1 s
    p = storage_power(demand, t, storing_time=1.0)
    excess = np.trapezoid(np.maximum(demand - p, 0.0), t)
    assert p * 1.0 == pytest.approx(excess, rel=1e-9)
    assert p == pytest.approx(50.0, rel=2e-3)  # half the pulse: the motor runs 2 s for 1 s of need
    assert storage_power(demand, t, storing_time=0.0) == 100.0


def test_bad_requests_are_named(biped: Biped) -> None:
    with pytest.raises(ValueError, match="speed must be a positive"):
        SingleSupportGait(2, -0.5, CaseOptions(), "torque", biped)
    with pytest.raises(ValueError, match="objective must be one of"):
        SingleSupportGait(2, 0.5, CaseOptions(), "speed", biped)
    with pytest.raises(ValueError, match="gait must be 1 or 2"):
        SingleSupportGait(3, 0.5, CaseOptions(), "torque", biped)
    with pytest.raises(ValueError, match="case must be one of"):
        CaseOptions("E")
    with pytest.raises(ValueError, match="needs joint"):
        CaseOptions("B1")
    with pytest.raises(ValueError, match="does not apply"):
        CaseOptions("A", joint="knee")
    with pytest.raises(ValueError, match="bounds contradict"):
        CaseOptions("B1", joint="hip", stiffness=500.0, k_max=100.0)
    with pytest.raises(ValueError, match="C2 needs a fixed knee"):
        CaseOptions("C2")
    with pytest.raises(ValueError, match="starts must be"):
        OptimizerSettings(starts=0)
    with pytest.raises(ValueError, match="grid_refinements must be an integer in"):
        OptimizerSettings(grid_refinements=-1)


def test_gait2_optimum_satisfies_the_kkt_conditions(biped: Biped, gait2: tuple[GaitResult, GaitResult]) -> None:
    """First-order optimality checked independently of SLSQP: ∇f = Σ λ ∇g with λ ≥ 0 on the active set."""
    result, _ = gait2
    problem = SingleSupportGait(2, 0.5, CaseOptions(), "torque", biped)
    compiled = CompiledProblem(problem, OptimizerSettings())
    x = np.array(list(result.parameters.values()))
    residual = compiled.kkt_residual(x, problem.layout.lower, problem.layout.upper)
    assert residual <= OptimizerSettings().kkt_tolerance


def test_initial_points_are_checked_and_used() -> None:
    with pytest.raises(ValueError, match=r"initial_points\[0\]: expected 17 finite values"):
        optimize_gait(2, 0.5, initial_points=[np.zeros(3)])
    with pytest.raises(ValueError, match="at least one start"):
        optimize_gait(2, 0.5, initial_points=[])


def test_problems_of_one_structure_share_their_compiled_code(biped: Biped) -> None:
    """The speed is traced (compiled._compiled_functions): a problem at another speed of the same case
    reuses the compiled code, and its values and Jacobian equal a fresh compilation's exactly."""
    import studies.gait.compiled as gopt

    settings = OptimizerSettings(n_grid=21)
    first = CompiledProblem(SingleSupportGait(2, 0.5, CaseOptions("C1"), "hydraulic", biped), settings)
    x = default_guess(first.problem)
    first.values(x)
    other = SingleSupportGait(2, 0.8, CaseOptions("C1"), "hydraulic", biped)
    reused = CompiledProblem(other, settings)
    key = gopt._structure_key(other, settings)
    assert key == gopt._structure_key(first.problem, settings) and key in gopt._COMPILED
    values, jac = reused.values(x), reused.jacobian(x)
    gopt._COMPILED.clear()
    fresh = CompiledProblem(SingleSupportGait(2, 0.8, CaseOptions("C1"), "hydraulic", biped), settings)
    np.testing.assert_array_equal(values, fresh.values(x))
    np.testing.assert_array_equal(jac, fresh.jacobian(x))
    assert not np.array_equal(values, first.values(x)), "the speed must change the values"
    for changed in (
        SingleSupportGait(2, 0.8, CaseOptions("C1"), "torque", biped),
        SingleSupportGait(2, 0.8, CaseOptions("C2", knee_angle=0.2), "hydraulic", biped),
        SingleSupportGait(1, 0.8, CaseOptions("C1"), "hydraulic", biped),
    ):
        assert gopt._structure_key(changed, settings) != key


def test_a_start_that_dips_between_grid_points_is_refined_onto_a_denser_grid() -> None:
    """Chapter 5's gait-2 B1-hip at 1.0 m/s: SLSQP converges on the 41-point grid, but the swing foot dips into
    the ground between its points by more than the margin covers, so the fine re-check (161 points) rejects it
    (4.20). With ``grid_refinements`` the converged start is solved again on 81 points from where it ended, and
    the same fine re-check accepts it; the result says so."""
    case = CaseOptions("B1", joint="hip")
    plain = optimize_gait(2, 1.0, case, "torque", OptimizerSettings(starts=1, hops=0))
    assert plain.status == "infeasible" and "swing heel and toe above the ground (4.20)" in plain.message
    refined = optimize_gait(2, 1.0, case, "torque", OptimizerSettings(starts=1, hops=0, grid_refinements=1))
    assert refined.status == "optimal", refined.message
    assert refined.message.endswith("grid refined to 81 points")
    assert refined.max_violation <= OptimizerSettings().feasibility_tolerance
    assert refined.iterations > plain.iterations
