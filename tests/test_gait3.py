"""Gait 3 (double support with heel and toe rotation): exact gradients, and an optimum checked independently.

The optimum at 1.2 m/s is re-checked from its trajectory.csv with the model (multibody), not with the
optimiser's code: constraints on the fine grid in both phases, cyclicity through the heel contact and
the leg exchange, the toe impact (3.42), the inverse dynamics of both phases, and the criteria.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest

from multibody import Biped, Springs, leg_exchange_matrix
from multibody.support_dynamics import double_support_terms, optimal_r2x
from studies.gait.cases import CaseOptions
from studies.gait.criteria import compute_criteria
from studies.gait.double_support_gait import SPRING_MODES, DoubleSupportGait, spring_mask
from studies.gait.optimize import (
    CompiledProblem,
    OptimizerSettings,
    default_guess,
    make_problem,
    optimize_gait,
    stiffness_sweep,
)
from studies.gait.result import GAIT3_COLUMNS, TRAJECTORY_COLUMNS, GaitResult
from studies.gait.single_support_gait import SingleSupportGait

from .conftest import heel_toe_states

#: Gradient check: relative 1e-6 against central differences (as gaits 1/2).
GRADIENT_RTOL = 1e-6
#: The optimiser's fine-grid acceptance (scaled units); SI re-checks use it as a relative slack.
FEASIBLE = OptimizerSettings().feasibility_tolerance
#: Cyclicity through the heel contact and E (issue #6).
CYCLIC = 1e-8
#: The toe impact leaves foot 1 still: post-impact foot velocity (issue #6).
STILL = 1e-10
#: Torques re-evaluated from the CSV: O(100) N·m from two code paths, rounding only.
DYNAMICS = 1e-8
#: Criteria re-integrated from the CSV.
CRITERIA_RTOL = 1e-6
SPEED = 1.2
ONE = OptimizerSettings(starts=1, hops=0)
COORDS = ("q_p1", "q_p2", "q1", "q2", "q3", "q4", "q5")


@pytest.fixture(scope="module")
def optimum(tmp_path_factory: pytest.TempPathFactory) -> tuple[GaitResult, GaitResult]:
    """The gait-3 optimum at 1.2 m/s (case A, C_Γ, R2x by annex D), and the same reloaded from disk."""
    result = optimize_gait(3, SPEED, CaseOptions(), "torque", ONE)
    out = result.save(tmp_path_factory.mktemp("gait3"))
    return result, GaitResult.load(out)


#: The knee-locked gait at 0.8 m/s, inside chapter 7's knee-locked range (0.4–1.0 m/s): at 1.2 m/s it needs the joint
#: rates within 0.998 of their limits, closer than the optimiser's margin (the module docstring of
#: studies/gait/double_support_gait.py). At 1.0 m/s its optimisation took 124 s of the suite, at 0.8 m/s 45 s.
KNEE_LOCKED_SPEED = 0.8


@pytest.fixture(scope="module")
def knee_locked(tmp_path_factory: pytest.TempPathFactory) -> tuple[GaitResult, GaitResult]:
    """Stance knee locked through single support, β optimised, objective C_s (chapter 7's case B2), reloaded."""
    result = optimize_gait(3, KNEE_LOCKED_SPEED, CaseOptions("C1"), "storage", ONE)
    out = result.save(tmp_path_factory.mktemp("gait3_knee_locked"))
    return result, GaitResult.load(out)


def _phase(df: pd.DataFrame, phase: str) -> pd.DataFrame:
    return df[df.phase == phase]


def _q(df: pd.DataFrame, prefix: str = "", single: bool = False) -> np.ndarray:
    names = COORDS[1:] if single else COORDS
    return df[[f"{prefix}{c}" for c in names]].to_numpy()


def _cols(df: pd.DataFrame, label: str) -> np.ndarray:
    return df[[f"{label}_{i}" for i in range(1, 7)]].to_numpy()


@pytest.mark.parametrize(
    "case,objective",
    [(CaseOptions(), "torque"), (CaseOptions("C1"), "storage"), (CaseOptions("B2", joint="knee"), "energy")],
)
def test_gradients_match_finite_differences(biped: Biped, case: CaseOptions, objective: str) -> None:
    """The Jacobian SLSQP sees (the search problem: R2x as a cubic) against 5-point central differences.

    Two step sizes: the impact and closure solves leave ~1e-11 of rounding noise in their rows, which
    h = 1e-6 amplifies to ~1e-5 (h = 1e-4 is accurate there), while the smoothed |p| of C_E (δ = 0.5 W)
    has curvature 1/δ, whose truncation error h = 1e-4 does not resolve (h = 1e-6 does). Every entry
    must match the differences at one of them.
    """
    problem = make_problem(3, SPEED, case, objective, biped)
    compiled = CompiledProblem(problem, OptimizerSettings(n_grid=11))
    rng = np.random.default_rng(11)
    x = default_guess(problem) + 0.1 * problem.layout.spread * rng.standard_normal(problem.layout.size)
    jac = compiled.jacobian(x)
    row_scale = np.max(np.abs(jac), axis=1, keepdims=True)
    matched = np.zeros(jac.shape, dtype=bool)
    for step in (1e-4, 1e-6):
        fd = np.empty_like(jac)
        for j in range(x.size):
            h = step * max(1.0, abs(x[j]))
            e = np.zeros_like(x)
            e[j] = h
            values = [compiled.values(x + k * e) for k in (-2, -1, 1, 2)]
            fd[:, j] = (values[0] - 8 * values[1] + 8 * values[2] - values[3]) / (12 * h)
        matched |= np.abs(jac - fd) <= GRADIENT_RTOL * (np.abs(jac) + row_scale) + 1e-9
    assert np.all(matched)


def test_r2x_closed_form_is_the_minimiser_within_the_clamps(biped: Biped, rng: np.random.Generator) -> None:
    """Annex D: perturbing R2x to any other value satisfying the contact conditions never lowers ΓᵀΓ."""
    q, dq, ddq = heel_toe_states(biped, rng, 200)
    e, f, m2y, n_y, sum_f, _ = double_support_terms(biped.double, q, dq, ddq)
    mu = biped.params.mu
    r2x, ok = optimal_r2x(e, f, m2y, n_y, sum_f[:, 0], sum_f[:, 1], mu)
    # The JAX path (what the optimiser differentiates) gives the same R2x.
    r2x_jax, ok_jax = optimal_r2x(*(jnp.asarray(a) for a in (e, f, m2y, n_y, sum_f[:, 0], sum_f[:, 1])), mu)
    assert np.max(np.abs(np.asarray(r2x_jax) - r2x)) < 1e-9 and np.array_equal(np.asarray(ok_jax), ok)
    assert ok.sum() > 50

    def cost(r: np.ndarray) -> np.ndarray:
        g = e + f * r[:, None]
        return np.sum(g * g, axis=1)

    def holds(r: np.ndarray) -> np.ndarray:
        r2y = m2y + n_y * r
        r1x, r1y = sum_f[:, 0] - r, sum_f[:, 1] - r2y
        return (r2y >= 0) & (r1y >= 0) & (np.abs(r) <= mu * r2y) & (np.abs(r1x) <= mu * r1y)

    best = cost(r2x)
    checked = 0
    for shift in np.concatenate([-np.geomspace(1e-3, 300.0, 25), np.geomspace(1e-3, 300.0, 25)]):
        other = r2x + shift
        valid = ok & holds(other)
        checked += int(valid.sum())
        assert np.all(cost(other)[valid] >= best[valid] * (1 - 1e-12) - 1e-9)
    assert checked > 500


@pytest.mark.parametrize("mode", sorted(SPRING_MODES))
def test_each_mode_engages_exactly_its_table(biped: Biped, mode: int) -> None:
    """Per phase, the spring torque is non-zero on exactly the roles the mode's table names."""
    roles = {"front": 0, "stance": 0, "rear": 1, "swing": 1}
    pairs = {"ankle": (0, 5), "knee": (1, 4), "hip": (2, 3)}
    for joint, pair in pairs.items():
        problem = DoubleSupportGait(SPEED, CaseOptions("B1", joint=joint, stiffness=100.0, mode=mode), "torque", biped)
        x = default_guess(problem)
        step = problem.step(x, problem.grids(11), np)
        for phase, key in (("double", "ds"), ("single", "ss")):
            expected = sorted(pair[roles[leg]] for leg in SPRING_MODES[mode][phase])
            engaged = np.flatnonzero(np.max(np.abs(step[key]["spring_torque"]), axis=0) > 0)
            assert engaged.tolist() == expected, (joint, phase)
            assert np.flatnonzero(spring_mask(mode, joint)[phase]).tolist() == expected


def test_thesis_cases_use_their_modes(biped: Biped) -> None:
    for case, joint, mode in (("B1", "ankle", 6), ("B2", "knee", 3), ("B3", "hip", 4)):
        problem = DoubleSupportGait(SPEED, CaseOptions(case, joint=joint), "torque", biped)
        assert problem.mode == mode and problem.layout.has("stiffness")


def test_knee_locked_gait_has_a_still_stance_knee_through_single_support(biped: Biped) -> None:
    problem = DoubleSupportGait(SPEED, CaseOptions("C2", knee_angle=0.2), "torque", biped)
    assert problem.impact_kind == "toe_knee_locked"
    rng = np.random.default_rng(3)
    x = default_guess(problem) + 0.2 * problem.layout.spread * rng.standard_normal(problem.layout.size)
    step = problem.step(x, problem.grids(21, 4), np)
    ss = step["ss"]
    assert np.max(np.abs(ss["theta_rate"][:, 1])) < 1e-10
    assert np.max(np.abs(ss["theta"][:, 1] - 0.2)) < 1e-10
    assert np.all(ss["torque"][:, 1] == 0.0) and np.max(np.abs(ss["knee_lock_torque"])) > 0
    assert step["impulse_labels"] == ("I1x", "I1y", "M1", "Ik1")
    # The (3.46) impact holds the knee: θ̇2 = 0 just after it.
    assert abs(step["dq_plus_general"][3] - step["dq_plus_general"][2]) < 1e-10


def test_gait3_optimum_is_optimal(optimum: tuple[GaitResult, GaitResult]) -> None:
    result, _ = optimum
    assert result.status == "optimal", result.message
    assert result.converged and result.max_violation <= FEASIBLE
    assert result.step_time == pytest.approx(result.step_length / SPEED, rel=1e-12)
    assert 0.0 < result.double_support_time < result.step_time


def _check_stored_constraints(biped: Biped, loaded: GaitResult) -> None:
    """Both phases, from trajectory.csv with the limits (not the optimiser's code)."""
    df = loaded.trajectory
    assert set(TRAJECTORY_COLUMNS) <= set(df.columns) and set(GAIT3_COLUMNS) <= set(df.columns)
    assert set(df.phase) == {"double", "single"}
    p, lim = biped.params, biped.params.limits
    slack = 1e-9
    torque, rate, theta = _cols(df, "torque"), _cols(df, "dtheta"), _cols(df, "theta")
    assert np.all(np.abs(torque) <= np.asarray(lim.torque_max) * (1 + FEASIBLE))
    assert np.all(np.abs(rate) <= np.asarray(lim.dtheta_max) * (1 + FEASIBLE))
    assert np.all(theta >= np.asarray(lim.theta_min) - slack) and np.all(theta <= np.asarray(lim.theta_max) + slack)
    ds, ss = _phase(df, "double"), _phase(df, "single")
    weight_slack = FEASIBLE * p.weight
    for rx, ry in ((ds.R1x, ds.R1y), (ds.R2x, ds.R2y), (ss.R1x, ss.R1y)):
        assert np.all(ry >= -weight_slack) and np.all(np.abs(rx) <= p.mu * ry + weight_slack)
    assert np.all(ss.zmp >= -p.l_p - 1e-5) and np.all(ss.zmp <= p.toe_length + 1e-5)
    assert np.all(ds.toe1_y >= -1e-6) and np.all(ds.heel2_y >= -1e-6)
    assert np.all(ss.heel2_y >= -1e-6) and np.all(ss.toe2_y >= -1e-6)
    imp = loaded.impact
    assert imp["I1y"] > -FEASIBLE and abs(imp["I1x"]) <= p.mu * imp["I1y"] + FEASIBLE


def _check_cycle(biped: Biped, loaded: GaitResult) -> None:
    """SS end → heel contact (zero heel velocity, so no impulse) → E = the DS start, to 1e-8."""
    df = loaded.trajectory
    ss, ds = _phase(df, "single"), _phase(df, "double")
    q_end, dq_end = _q(ss, single=True)[-1], _q(ss, "dq_", single=True)[-1]
    heel = biped.single.velocities(q_end[None], dq_end[None], [biped.single.point_index("heel2")])[0, 0]
    assert np.max(np.abs(heel)) < STILL  # the thesis' NOTE: zero heel velocity at first contact
    q_gen, dq_gen = biped.to_general(q_end, dq_end, support="single")
    e = leg_exchange_matrix("general")
    after = biped.impact("heel", e @ q_gen, e @ dq_gen)
    assert np.max(np.abs(after.impulse)) < 1e-8 and np.max(np.abs(after.dq_plus - e @ dq_gen)) < CYCLIC
    start_q, start_dq = biped.to_general(_q(ds)[0], _q(ds, "dq_")[0], support="double")
    assert np.max(np.abs((e @ q_gen)[:7] - start_q[:7])) < CYCLIC
    assert np.max(np.abs(after.dq_plus - start_dq)) < CYCLIC


def _check_toe_impact(biped: Biped, loaded: GaitResult, kind: str) -> None:
    """The stored pre-impact state through ``kind``'s impact map gives the stored single-support start."""
    df = loaded.trajectory
    ds, ss = _phase(df, "double"), _phase(df, "single")
    q_gen, dq_gen = biped.to_general(_q(ds)[-1], _q(ds, "dq_")[-1], support="double")
    after = biped.impact(kind, q_gen, dq_gen)
    foot = biped.general.velocities(q_gen[None], after.dq_plus[None], [biped.general.point_index("sole1")])[0, 0]
    assert np.max(np.abs(foot)) <= STILL and abs(after.dq_plus[0]) <= STILL
    assert after.kinetic_energy_after <= after.kinetic_energy_before
    start_q, start_dq = biped.to_general(_q(ss, single=True)[0], _q(ss, "dq_", single=True)[0], support="single")
    assert np.max(np.abs(after.dq_plus - start_dq)) < CYCLIC and np.max(np.abs(q_gen[:7] - start_q[:7])) < CYCLIC
    assert dict(zip(after.labels, after.impulse, strict=True)) == pytest.approx(loaded.impact, abs=1e-8)


def test_gait3_constraints_hold_on_the_stored_fine_grid(biped: Biped, optimum: tuple[GaitResult, GaitResult]) -> None:
    _check_stored_constraints(biped, optimum[1])


def test_gait3_heel_contact_and_leg_exchange_close_the_cycle(
    biped: Biped, optimum: tuple[GaitResult, GaitResult]
) -> None:
    _check_cycle(biped, optimum[1])


def test_gait3_toe_impact_satisfies_3_42(biped: Biped, optimum: tuple[GaitResult, GaitResult]) -> None:
    _check_toe_impact(biped, optimum[1], "toe")


def test_gait3_stored_torques_equal_both_inverse_dynamics(biped: Biped, optimum: tuple[GaitResult, GaitResult]) -> None:
    _, loaded = optimum
    df = loaded.trajectory
    ds, ss = _phase(df, "double"), _phase(df, "single")
    res = biped.double_support(_q(ds), _q(ds, "dq_"), _q(ds, "ddq_"), R2x=ds.R2x.to_numpy())
    assert np.max(np.abs(res.joint_torque - (_cols(ds, "torque") - _cols(ds, "spring_torque")))) < DYNAMICS
    assert np.max(np.abs(res.R1 - ds[["R1x", "R1y"]].to_numpy())) < DYNAMICS
    assert np.max(np.abs(res.R2[:, 1] - ds.R2y.to_numpy())) < DYNAMICS
    # Annex D chose R2x: the closed form on the stored motion gives it back.
    best = biped.double_support(_q(ds), _q(ds, "dq_"), _q(ds, "ddq_"))
    assert np.max(np.abs(best.R2[:, 0] - ds.R2x.to_numpy())) < DYNAMICS
    res = biped.single_support(_q(ss, single=True), _q(ss, "dq_", single=True), _q(ss, "ddq_", single=True))
    assert np.max(np.abs(res.torque - _cols(ss, "torque"))) < DYNAMICS
    assert np.max(np.abs(res.grf - ss[["R1x", "R1y"]].to_numpy())) < DYNAMICS


def test_gait3_stored_criteria_equal_their_definitions(biped: Biped, optimum: tuple[GaitResult, GaitResult]) -> None:
    result, loaded = optimum
    df, d = loaded.trajectory, loaded.step_length
    t = df.t.to_numpy()
    torque = _cols(df, "torque")
    power = torque * _cols(df, "dtheta")
    energy = np.trapezoid(np.abs(power).sum(axis=1), t) / d
    expected = {
        "torque": np.trapezoid((torque**2).sum(axis=1), t) / d,
        "energy": energy,
        "hydraulic": (t[-1] - t[0]) * np.abs(power).max(axis=0).sum() / d,
        "cost_of_transport": energy / biped.params.weight,
    }
    for name, value in expected.items():
        assert loaded.criteria[name] == pytest.approx(value, rel=CRITERIA_RTOL), name
    assert loaded.criteria == result.criteria and loaded.parameters == result.parameters


def test_k_sweep_reevaluates_the_basic_optimum(optimum: tuple[GaitResult, GaitResult]) -> None:
    result, _ = optimum
    table = stiffness_sweep(result, "knee", [0.0, 50.0], modes=(2, 6), settings=OptimizerSettings(n_grid=41))
    assert len(table) == 4 and set(table["mode"]) == {2, 6}
    zero = table[table.K == 0.0]
    assert np.allclose(zero.torque, result.criteria["torque"], rtol=1e-9)  # K = 0 is the basic gait
    assert (table[table.K == 50.0].torque != result.criteria["torque"]).all()
    # every column k_sweep.csv gets has an entry in the data dictionary (docs/columns.csv)
    from studies.columns_dictionary import missing, what_to_add
    from studies.study.k_sweep_report import sweep_rows

    rows = sweep_rows(result, "knee", [0.0], [2], SPEED)
    assert list(rows["status"]) == ["evaluated"] and rows["torque"].iloc[0] == pytest.approx(result.criteria["torque"])
    without = sweep_rows(None, "knee", [0.0], [2], SPEED)  # no basic optimum at that speed
    absent = missing({"k_sweep.csv": sorted({*rows.columns, *without.columns})})
    assert not absent, what_to_add(absent)


def test_bad_gait3_requests_are_named(biped: Biped) -> None:
    with pytest.raises(ValueError, match="gait-1/2 case"):
        DoubleSupportGait(SPEED, CaseOptions("D"), "torque", biped)
    with pytest.raises(ValueError, match="gait-3 case"):
        SingleSupportGait(2, 0.5, CaseOptions("B3"), "torque", biped)
    with pytest.raises(ValueError, match="gait-3 option"):
        SingleSupportGait(2, 0.5, CaseOptions("B1", joint="knee", mode=3), "torque", biped)
    with pytest.raises(ValueError, match="mode does not apply"):
        CaseOptions("A", mode=2)
    with pytest.raises(ValueError, match=r"mode must be one of 1\.\.6"):
        CaseOptions("B2", joint="knee", mode=7)
    with pytest.raises(ValueError, match=r"mode must be one of 1\.\.6"):
        spring_mask(0, "knee")


def test_spring_torque_matches_the_springs_model(biped: Biped) -> None:
    """The phase masks applied to θ equal multibody.Springs with the same per-role stiffness."""
    problem = DoubleSupportGait(SPEED, CaseOptions("B3", stiffness=80.0), "torque", biped)
    x = default_guess(problem)
    step = problem.step(x, problem.grids(11), np)
    springs = Springs(stiffness=tuple(np.asarray(problem.stiffness(x, np, "double"))))
    expected = springs.torque(biped.joint_angles(step["ds"]["q"], "double"))
    assert np.max(np.abs(step["ds"]["spring_torque"] - expected)) < 1e-12


def test_knee_locked_layouts_count_the_thesis_parameters(biped: Biped) -> None:
    """22 (basic), 19 (knee locked, β optimised) and 18 (β fixed) parameters (model.md §5), less the two
    heel-velocity conditions the layout solves (the NOTE of §4.6.2) and the one equality it imposes."""
    for case, thesis in ((CaseOptions(), 22), (CaseOptions("C1"), 19), (CaseOptions("C2", knee_angle=0.2), 18)):
        problem = DoubleSupportGait(SPEED, case, "torque", biped, r2x_closed_form=True)
        assert problem.layout.size - 1 == thesis - 2, case.case


def test_straight_locked_knee_has_a_default_guess(biped: Biped) -> None:
    """β = 0 (C2 at the straight knee C1 reaches at 1.0 m/s), at KNEE_LOCKED_SPEED: the guess' hip stays in reach."""
    problem = DoubleSupportGait(KNEE_LOCKED_SPEED, CaseOptions("C2", knee_angle=0.0), "storage", biped)
    assert np.all(np.isfinite(default_guess(problem)))


def test_knee_locked_optimum_is_optimal_with_a_still_stance_knee(
    biped: Biped, knee_locked: tuple[GaitResult, GaitResult]
) -> None:
    """Locked at the toe impact (3.46), θ2 = β and θ̇2 = 0 through single support, released at the heel contact."""
    result, loaded = knee_locked
    assert result.status == "optimal", result.message
    assert result.converged and result.max_violation <= FEASIBLE
    beta = result.knee_lock_angle
    assert beta is not None and 0.0 <= beta <= 1.2
    df = loaded.trajectory
    ds, ss = _phase(df, "double"), _phase(df, "single")
    assert np.max(np.abs(ss.dtheta_2)) < STILL and np.max(np.abs(ss.theta_2 - beta)) < STILL
    # The knee arrives at β and still at the toe impact; it moves in the double support (free).
    assert abs(ds.theta_2.iloc[-1] - beta) < STILL and abs(ds.dtheta_2.iloc[-1]) < STILL
    assert np.ptp(ds.dtheta_2) > 0
    # The lock, not the actuator, carries the stance knee: the inverse dynamics' knee torque is the lock's.
    assert np.all(ss.torque_2 == 0.0)
    res = biped.single_support(_q(ss, single=True), _q(ss, "dq_", single=True), _q(ss, "ddq_", single=True))
    assert np.max(np.abs(res.torque[:, 1] - ss.knee_lock_torque)) < DYNAMICS
    others = [0, 2, 3, 4, 5]
    assert np.max(np.abs(res.torque[:, others] - _cols(ss, "torque")[:, others])) < DYNAMICS
    assert set(loaded.impact) == {"I1x", "I1y", "M1", "Ik1"}
    _check_toe_impact(biped, loaded, "toe_knee_locked")
    _check_cycle(biped, loaded)
    _check_stored_constraints(biped, loaded)


def test_knee_locked_storage_criterion_equals_its_definition(
    biped: Biped, knee_locked: tuple[GaitResult, GaitResult]
) -> None:
    """C_s (6.19)–(6.20) re-integrated from trajectory.csv: the physical knee stores while locked
    (T_is = T_ss) and spends as the front knee and the swing knee (model.md §6)."""
    result, loaded = knee_locked
    df = loaded.trajectory
    t, torque, rate = df.t.to_numpy(), _cols(df, "torque"), _cols(df, "dtheta")
    t_ss = loaded.step_time - loaded.double_support_time
    again = compute_criteria(t, torque, rate, loaded.step_length, biped.params.weight, True, knee_storing_time=t_ss)
    for name, value in again.as_dict().items():
        assert loaded.criteria[name] == pytest.approx(value, rel=CRITERIA_RTOL), name
    assert loaded.criteria == result.criteria
    # The epigraph variables (held in units of Scales.power) bound the role powers on the optimisation grid.
    problem = make_problem(3, KNEE_LOCKED_SPEED, CaseOptions("C1"), "storage", biped)
    x = np.array([loaded.parameters[n] for n in problem.layout.names])
    step = problem.step(x, problem.grids(ONE.n_grid), np)
    sampled = np.abs(np.concatenate([step["ds"]["power"], step["ss"]["power"]])).max(axis=0)[[0, 2, 3, 5]]
    slack = FEASIBLE * problem.scales.power
    assert np.all(np.asarray(problem.peak_powers(x))[:4] >= sampled - slack)


#: The lock is a constraint of the implicit solver: the stance knee's rate in single support, rounding only (rad/s).
LOCKED_KNEE_RATE = 1e-9


def test_knee_locked_gait3_walks_with_the_knee_locked_in_single_support_only(
    knee_locked: tuple[GaitResult, GaitResult],
) -> None:
    """Issue #7 on gait 3 with the knee lock (chapter 7, B2): the co-simulation walks the double support with the
    stance knee free and in normal mode, the knee-locked toe impact (3.46), then single support with the knee
    held by the lock (θ̇2 = 0, the lock torque reported) and its actuator in storage mode, and the heel strike
    into the next step."""
    from cosim import CoSimSettings, run_cosim
    from cosim.energy import ROBOT_BALANCE_TOLERANCE, robot_balance
    from studies.cosim_command import reference_gait

    _, loaded = knee_locked
    settings = CoSimSettings(n_steps=2)
    res = run_cosim(reference_gait(loaded), settings)
    # Two whole steps: the heel arrives at rest ((4.12) with a null heel velocity) and is found as a tangential
    # touchdown (CoSimSettings.tangential_touchdown), an impact without impulse.
    assert res.status == "completed", res.reason
    assert list(res.events["kind"]) == ["toe_knee_locked", "heel"] * 2
    for impulse in res.events["impulse"][res.events["kind"] == "heel"]:
        assert abs(impulse["I1y_heel"]) <= settings.impulse_tolerance, impulse
    assert robot_balance(res.timeseries, res.events)["residual_rel"] < ROBOT_BALANCE_TOLERANCE
    frame = res.timeseries
    double, single = frame[frame.support == "double"], frame[frame.support == "single"]
    assert len(single) > 100, f"single support walked for {len(single)} steps only ({res.status}: {res.reason})"
    assert np.abs(single["dtheta_2"]).max() < LOCKED_KNEE_RATE
    assert np.abs(double["dtheta_2"]).max() > 0.1, "the knee moves in double support"
    assert double["knee_lock_torque"].isna().all() and np.isfinite(single["knee_lock_torque"]).all()

    def stance_knee_mode(rows: pd.DataFrame) -> set[str]:
        return {row[f"{row.stance_leg_phys}_knee.working_mode"] for _, row in rows.iterrows()}

    assert stance_knee_mode(double.dropna(subset=["stance_leg_phys"])) == {"normal"}
    assert stance_knee_mode(single.dropna(subset=["stance_leg_phys"])) == {"storage"}
