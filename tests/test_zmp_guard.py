"""The ZMP guard of the co-simulation's controller (cosim.zmp_guard): its affine prediction of the ZMP agrees with
the analytic forward dynamics, free and with the stance knee locked, and it moves only an outside demand."""

from __future__ import annotations

import numpy as np
import pytest

from cosim import CoSimSettings
from cosim.zmp_guard import ZmpGuard
from multibody import HYDROID, Biped, Springs

#: A single-support posture near mid-step of the gait-2 optimum (q_ss = q_p2, q1..q5) and joint rates.
Q0 = np.array([0.0, -0.2, -0.04, 0.2, 0.06, -0.05])
DQ0 = np.array([0.0, -0.2, -1.6, 1.2, -2.8, 0.7])
HEEL, TOE = -HYDROID.l_p, HYDROID.L_p - HYDROID.l_p


def _zmp_free(biped: Biped, q: np.ndarray, dq: np.ndarray, torque: np.ndarray, springs=None) -> float:
    """ZMP (3.14) of the motion the torques make, by the analytic forward dynamics (an independent route)."""
    ddq = biped.forward_dynamics(q, dq, torque, "single", springs=springs).ddq
    return float(biped.single_support(q, dq, ddq, springs=springs).zmp)


def _zmp_locked(biped: Biped, T: np.ndarray, q: np.ndarray, dq: np.ndarray, torque: np.ndarray) -> float:
    """ZMP with the stance knee locked: A q̈ + C q̇ + G = B (Γ + λ e2), θ̈2 = T[1] q̈ = 0 (a KKT solve)."""
    A = biped.mass_matrix(q, "single")
    rhs = biped.actuation_matrix("single") @ torque - biped.coriolis_matrix(q, dq, "single") @ dq
    rhs -= biped.gravity_vector(q, "single")
    b2 = biped.actuation_matrix("single")[:, 1]
    kkt = np.block([[A, -b2[:, None]], [T[1][None, :], np.zeros((1, 1))]])
    ddq = np.linalg.solve(kkt, np.concatenate([rhs, [0.0]]))[:6]
    return float(biped.single_support(q, dq, ddq).zmp)


@pytest.mark.parametrize("margin", [0.0, 0.005])
def test_guard_puts_an_outside_zmp_on_the_bound_and_leaves_an_inside_one(margin: float) -> None:
    biped, guard = Biped(), ZmpGuard(margin)
    rng = np.random.default_rng(1)
    moved = 0
    for _ in range(20):
        q = Q0 + 0.03 * rng.standard_normal(6)
        dq = DQ0 + 0.3 * rng.standard_normal(6)
        torque = biped.single_support(q, dq, np.zeros(6)).torque + 15.0 * rng.standard_normal(6)
        before = _zmp_free(biped, q, dq, torque)
        out = guard.limit(q, dq, torque)
        after = _zmp_free(biped, q, dq, out.torque)
        assert np.array_equal(out.torque[1:], torque[1:])  # only the stance ankle is moved
        if HEEL + margin <= before <= TOE - margin:
            assert out.change == 0.0 and after == before
        else:
            moved += 1
            bound = HEEL + margin if before < HEEL + margin else TOE - margin
            assert after == pytest.approx(bound, abs=1e-9)  # the affine prediction is exact for a given state
    assert moved >= 3  # the sample exercises both branches


def test_guard_with_springs_counts_their_torque_on_the_ankle() -> None:
    springs = Springs(stiffness=[120.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    biped, guard = Biped(), ZmpGuard(0.005, springs)
    torque = biped.single_support(Q0, DQ0, np.zeros(6), springs=springs).torque.copy()
    torque[0] += 80.0  # far beyond the toe
    out = guard.limit(Q0, DQ0, torque)
    assert out.change < 0
    assert _zmp_free(biped, Q0, DQ0, out.torque, springs) == pytest.approx(TOE - 0.005, abs=1e-9)


def test_guard_with_the_knee_locked_predicts_the_constrained_motion() -> None:
    biped, guard = Biped(), ZmpGuard(0.005)
    T = guard.T
    rng = np.random.default_rng(2)
    moved = 0
    for _ in range(10):
        q = Q0 + 0.03 * rng.standard_normal(6)
        dq = DQ0 + 0.3 * rng.standard_normal(6)
        dq -= T[1] * (T[1] @ dq) / (T[1] @ T[1])  # the locked knee does not turn
        torque = 20.0 * rng.standard_normal(6)
        torque[1] = 0.0  # the lock carries the knee; its actuator is asked for nothing
        before = _zmp_locked(biped, T, q, dq, torque)
        out = guard.limit(q, dq, torque, knee_locked=True)
        after = _zmp_locked(biped, T, q, dq, out.torque)
        if HEEL + 0.005 <= before <= TOE - 0.005:
            assert out.change == 0.0
        else:
            moved += 1
            assert min(abs(after - (HEEL + 0.005)), abs(after - (TOE - 0.005))) < 1e-9
    assert moved >= 2


def test_bad_margins_are_refused_with_the_setting_named() -> None:
    with pytest.raises(ValueError, match="zmp_guard"):
        CoSimSettings(zmp_guard=-0.001)
    with pytest.raises(ValueError, match="zmp_guard"):
        CoSimSettings(zmp_guard=0.2)
    with pytest.raises(ValueError, match="half the foot"):
        ZmpGuard(0.5)
    assert CoSimSettings(zmp_guard=None).zmp_guard is None


def test_guard_never_holds_the_zmp_tighter_than_the_reference_goes() -> None:
    """Where the optimum's own ZMP runs along the toe (1 mm from it), a demand 2 mm from the toe is left as it
    is, and one beyond the toe is cut back to the toe itself, not to the 5 mm margin."""
    biped, guard = Biped(), ZmpGuard(0.005)
    base = biped.single_support(Q0, DQ0, np.zeros(6)).torque

    def demand_at(zmp: float) -> np.ndarray:  # the ankle demand that puts the ZMP at ``zmp`` (bisection)
        lo, hi = -200.0, 200.0
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            torque = base.copy()
            torque[0] += mid
            lo, hi = (mid, hi) if _zmp_free(biped, Q0, DQ0, torque) < zmp else (lo, mid)
        torque = base.copy()
        torque[0] += 0.5 * (lo + hi)
        return torque

    inside = demand_at(TOE - 0.002)
    assert guard.limit(Q0, DQ0, inside).change != 0.0  # without the reference: held to the 5 mm margin
    assert guard.limit(Q0, DQ0, inside, zmp_ref=TOE - 0.001).change == 0.0
    beyond = demand_at(TOE + 0.01)
    out = guard.limit(Q0, DQ0, beyond, zmp_ref=TOE - 0.001)
    assert _zmp_free(biped, Q0, DQ0, out.torque) == pytest.approx(TOE, abs=1e-9)
