"""The co-simulation's controller (cosim.controller): tracking with the ideal actuator, the computed torque's error
dynamics in single and double support, a gait-3 step.

The gaits come from the optimiser at test time (a few seconds each), never from pinned numbers.
"""

from __future__ import annotations

import numpy as np
import pytest

from cosim import CoSimSettings, ReferenceGait, run_cosim
from cosim.energy import ROBOT_BALANCE_TOLERANCE, robot_balance
from cosim.reference import theta_of
from multibody import HYDROID, Biped
from tests.cosim_helpers import TRACKING_TOLERANCE, _tracking_error, gait2_ideal_walk, gait2_reference


@pytest.fixture(scope="module")
def gait2() -> ReferenceGait:
    return gait2_reference()


@pytest.fixture(scope="module")
def ideal_walk():
    """The gait-2 optimum walked 4 steps with the ideal actuator (default settings)."""
    return gait2_ideal_walk()


def test_state_dynamics_is_the_inverse_dynamics_at_the_state() -> None:
    """cosim.state_dynamics: L_Γ + K_Γ q̈ is (3.9) at any acceleration, to rounding; a new state is recomputed even
    when its array is the one asked for before, changed in place (the cache keys on the values)."""
    from cosim.state_dynamics import StateDynamics

    rng = np.random.default_rng(7)
    dynamics = StateDynamics()
    q, dq = rng.uniform(-0.4, 0.4, 6), rng.uniform(-2.0, 2.0, 6)
    for _ in range(2):
        ddq = rng.uniform(-10.0, 10.0, 6)
        direct = dynamics.reference_torques(q[None], dq[None], ddq[None])[0]
        np.testing.assert_allclose(dynamics.joint_torques(q, dq, ddq), direct, rtol=1e-12, atol=1e-10)
        q += 0.1  # in place
    L_G, _, K_G, _ = dynamics.maps(q, dq)
    biped, B = Biped(), Biped.actuation_matrix("single")
    A, C, G = biped.mass_matrix(q, "single"), biped.coriolis_matrix(q, dq, "single"), biped.gravity_vector(q, "single")
    np.testing.assert_allclose(K_G, np.linalg.solve(B, A), rtol=1e-10, atol=1e-10)  # B⁻¹ A
    np.testing.assert_allclose(L_G, np.linalg.solve(B, C @ dq + G), rtol=1e-10, atol=1e-10)  # B⁻¹ (C q̇ + G)


def test_ideal_actuator_tracks_gait2_over_four_steps(ideal_walk) -> None:
    assert ideal_walk.status == "completed", ideal_walk.reason
    assert ideal_walk.steps_completed == 4
    assert _tracking_error(ideal_walk.timeseries) < TRACKING_TOLERANCE
    assert ideal_walk.distance_m == pytest.approx(4 * ideal_walk.reference.step_length, rel=0.02)
    # A walk that tracks its optimum never asks the stance ankle for more than the foot carries (cosim.zmp_guard).
    assert (ideal_walk.timeseries["zmp_guard"].fillna(0.0) == 0.0).all()


#: How closely a kicked walk's tracking error follows the designed ë + 2ζω_n ė + ω_n² e = 0, as a share of its peak
#: (sample-and-hold at ω_n h = 0.03 and M_θ's change along the step; measured 4.9 %).
ERROR_DYNAMICS_TOLERANCE = 0.08


def test_tracking_error_follows_the_designed_dynamics(gait2: ReferenceGait, monkeypatch) -> None:
    """Computed torque (cosim.controller.Controller): the walk started with the stance thigh's rate 0.1 rad/s off the
    optimum's has, in every joint, the error e(t) = ė0 t exp(−ω_n t) of the critically damped design (ideal actuator,
    contact checks and ZMP guard off: the controller alone). Without the state's inverse dynamics, gravity's negative
    stiffness about the stance leg (eigenvalues of M_θ⁻¹ ∂G_θ/∂θ to −1000 s⁻², against ω_n² = 900) bends it away."""
    kick = np.zeros(6)
    kick[2] = 0.1  # q̇2, the stance thigh (q_ss = q_p2, q1..q5)
    start = ReferenceGait.initial_state
    monkeypatch.setattr(ReferenceGait, "initial_state", lambda self: (start(self)[0], start(self)[1] + kick))
    theta_kick = Biped().joint_rates(kick, "single")
    deviation = {}
    for computed in (True, False):
        settings = CoSimSettings(
            n_steps=1,
            computed_torque=computed,
            check_contacts=False,
            zmp_guard=None,
            rear_toe_contact=False,
            rear_heel_contact=False,
        )
        frame = run_cosim(gait2, settings).timeseries
        early = frame[frame["t"] <= 0.2]
        t = early["t"].to_numpy()
        theta = early[[f"theta_{i}" for i in range(1, 7)]].to_numpy()
        error = theta - early[[f"theta_ref_{i}" for i in range(1, 7)]].to_numpy()
        omega = settings.gains.omega_n
        designed = theta_kick[None, :] * (t * np.exp(-omega * t))[:, None]
        deviation[computed] = float(np.max(np.abs(error - designed)) / np.max(np.abs(designed)))
    assert deviation[True] < ERROR_DYNAMICS_TOLERANCE
    assert deviation[False] > 0.5, "without it gravity's stiffness shows (measured 148 % of the peak)"


@pytest.fixture(scope="module")
def gait3() -> ReferenceGait:
    """A gait-3 optimum (heel strike, double support, toe impact, single support), case A, 1.2 m/s."""
    from studies.gait.cases import CaseOptions
    from studies.gait.optimize import OptimizerSettings, optimize_gait

    result = optimize_gait(3, 1.2, CaseOptions("A"), "torque", OptimizerSettings(starts=1, hops=0))
    assert result.ok, result.message
    return ReferenceGait.from_trajectory(result.trajectory, result.step_length, label="gait 3 A")


#: The optimum's rear-toe reaction reaches the friction cone at the toe impact (an active constraint,
#: |R2x|/R2y = μ); the walk's held torques move it by O(h): measured 0.19 % over μ at h = 1 ms, 0.07 % at 0.5 ms.
ACTIVE_CONE_EXCESS = 5e-3


#: One communication step at the default settings (s): the toe impact is located within the step it falls in.
STEP = CoSimSettings().h


def test_ideal_actuator_walks_a_gait3_step(gait3: ReferenceGait) -> None:
    """The walk starts in double support from the optimum's state after the heel strike, follows the
    double-support reference (feed-forward (3.15)–(3.20) with annex D's R2x, feedback on the free motions of
    the closed chain), then single support after the toe impact, and ends at the next heel strike."""
    assert gait3.double is not None and 0 < gait3.double_time < gait3.step_time
    res = run_cosim(gait3, CoSimSettings(n_steps=1, check_contacts=False))
    assert res.status == "completed", res.reason
    assert list(res.events["kind"]) == ["toe", "heel"]
    assert res.timeseries.groupby("phase")["support"].first().tolist() == ["double", "single"]
    assert res.events["t"].iloc[0] == pytest.approx(gait3.double_time, abs=STEP)
    assert _tracking_error(res.timeseries) < TRACKING_TOLERANCE
    assert res.distance_m == pytest.approx(gait3.step_length, rel=0.02)
    assert robot_balance(res.timeseries, res.events)["residual_rel"] < ROBOT_BALANCE_TOLERANCE
    # With the contact checks on, the walk may stop at the toe impact: the rear toe sits on its friction cone.
    checked = run_cosim(gait3, CoSimSettings(n_steps=1))
    assert checked.status in ("completed", "slip"), checked.reason
    if checked.status == "slip":
        assert checked.t_status == pytest.approx(gait3.double_time, abs=STEP)
        last = checked.timeseries.iloc[-1]
        assert abs(last["R2x"]) / last["R2y"] < HYDROID.mu * (1 + ACTIVE_CONE_EXCESS)


#: As ERROR_DYNAMICS_TOLERANCE, in gait 3's double support at h = 0.25 ms (ω_n h = 0.0075; measured 7.2 %; at 1 ms the
#: sample-and-hold of the 56 ms phase alone leaves 17 %).
DOUBLE_SUPPORT_ERROR_TOLERANCE = 0.10


def test_double_support_tracking_error_follows_the_designed_dynamics(gait3: ReferenceGait, monkeypatch) -> None:
    """Computed torque in double support (cosim.controller.Controller): the gait-3 walk started with its rates 0.1 rad/s
    off the optimum's along a free motion of the closed chain (rear toe held, front heel a pivot) has, in every
    joint, the error e(t) = ė0 t exp(−ω_n t) of the critically damped design (ideal actuator, checks off). Without
    the inverse dynamics at the measured state (annex D's split of the load included) it deviates (measured 26 %)."""
    q0 = gait3.initial_state()[0]
    free = np.linalg.svd(Biped().jacobian("toe2", q0[None], "double")[0])[2][2:]  # (5, 7): J_toe2 N = 0
    kick = 0.1 * free[0] / np.abs(free[0]).max()
    start = ReferenceGait.initial_state
    monkeypatch.setattr(ReferenceGait, "initial_state", lambda self: (start(self)[0], start(self)[1] + kick))
    theta_kick = theta_of(kick[None])[0]
    deviation = {}
    for computed in (True, False):
        settings = CoSimSettings(n_steps=1, h=2.5e-4, computed_torque=computed, check_contacts=False, zmp_guard=None)
        frame = run_cosim(gait3, settings).timeseries
        double = frame[frame["support"] == "double"]
        t = double["t"].to_numpy()
        error = double[[f"theta_{i}" for i in range(1, 7)]].to_numpy()
        error -= double[[f"theta_ref_{i}" for i in range(1, 7)]].to_numpy()
        designed = theta_kick[None, :] * (t * np.exp(-settings.gains.omega_n * t))[:, None]
        deviation[computed] = float(np.max(np.abs(error - designed)) / np.max(np.abs(designed)))
    assert deviation[True] < DOUBLE_SUPPORT_ERROR_TOLERANCE, deviation
    assert deviation[False] > 2 * DOUBLE_SUPPORT_ERROR_TOLERANCE, deviation
