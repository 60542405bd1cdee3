"""Ground contact in the walk: flat and tangential touchdowns, the rear toe held and sliding, a foot coming back from
micrometres, the ZMP guard on the delivered torques.

The gaits come from the optimiser at test time (a few seconds each), never from pinned numbers.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from cosim import ActuatorSpec, CoSimSettings, ReferenceGait, run_cosim
from cosim.energy import ROBOT_BALANCE_TOLERANCE, robot_balance
from multibody import HYDROID, Biped
from tests.cosim_helpers import _optimum, _reference, gait2_ideal_walk, gait2_reference


@pytest.fixture(scope="module")
def gait2() -> ReferenceGait:
    return gait2_reference()


@pytest.fixture(scope="module")
def ideal_walk():
    """The gait-2 optimum walked 4 steps with the ideal actuator (default settings)."""
    return gait2_ideal_walk()


def test_flat_touchdown_leaves_both_feet_on_the_ground(ideal_walk) -> None:
    """After every flat touchdown the new swing foot (the old stance foot, flat on the ground) starts at
    y = 0: the landing state is levelled onto the ground with both feet (multibody.exudyn_simulation,
    ``level_flat_landing``). Dropping the new stance foot's small angle alone moved it 0.3–1.4 µm below the
    ground, past the 1e-8 m lift-off check, so an actuator that lifts the foot a little late fell."""
    from multibody.exudyn_model import CONTACT_TOLERANCE

    biped = Biped()
    frame = ideal_walk.timeseries
    starts = frame.groupby("phase").head(1).iloc[1:]  # the first sample of every phase after a touchdown
    assert len(starts) == 3
    q = starts[[f"q_{c}" for c in ("q_p2", "q1", "q2", "q3", "q4", "q5")]].to_numpy()
    assert np.all(np.abs(q[:, 0]) < 1e-15), "the new swing foot starts flat (q_p2 = 0)"
    pos = biped.positions(q, "single", ("heel2", "toe2"))
    heights = np.abs(np.concatenate([pos["heel2"][:, 1], pos["toe2"][:, 1]]))
    assert heights.max() < 1e-3 * CONTACT_TOLERANCE
    events = ideal_walk.events
    for q_minus in events["q_minus"]:  # the impact is taken at the levelled state: foot 2 flat
        assert q_minus[1] == 0.0


def _assert_exchanges_are_booked(frame: pd.DataFrame, events: pd.DataFrame) -> None:
    """Across every exchange with a recorded post-impact row, the jump of E_robot is what the events book: the
    levelling of the touchdown state (E_level) minus the kinetic energy of each impact at that instant, to 1e-9 of the
    robot's energy (about 380 J; measured 1.9e-7 J: the next phase's start state against the impact's, rounding)."""
    t = frame["t"].to_numpy()
    energy = frame["E_robot"].to_numpy()
    instant = np.concatenate([[0], np.cumsum(np.diff(events["t"].to_numpy()) > 1e-12)])  # events of one instant
    for _, group in events.groupby(instant):
        t_e = float(group["t"].iloc[0])
        rows = np.flatnonzero(np.abs(t - t_e) <= 1e-12)  # the pre-impact sample, then the phases that start there
        if rows.size < 2:  # the walk ended there: no post-impact row
            continue
        booked = float((group["E_level"] - (group["ke_minus"] - group["ke_plus"])).sum())
        jump = energy[rows[-1]] - energy[rows[0]]
        assert jump == pytest.approx(booked, abs=1e-9 * abs(energy[rows[0]])), (t_e, list(group["kind"]))


def test_gait1_lands_at_rest_by_the_tangential_touchdown() -> None:
    """Gait 1 lands with zero foot velocity ((4.9), model.md §5): the foot meets the ground tangentially, and a walk
    that tracks it to 1e-5 rad skims 1e-6 m above the ground without crossing it. The co-simulation looks for the
    tangential touchdown (CoSimSettings.tangential_touchdown) for such references only; the first landing is then
    an impact without impulse (−0.03 N·s measured, within CoSimSettings.impulse_tolerance), and the walk goes on."""
    from cosim.master import _lands_at_rest

    reference = _reference(_optimum(1, "A", "torque"))
    assert _lands_at_rest(reference)
    res = run_cosim(reference, CoSimSettings(n_steps=2))
    assert res.status == "completed", res.reason
    settings = CoSimSettings()
    touchdowns = res.events["t"].to_numpy()
    assert len(touchdowns) == 2
    assert abs(touchdowns[0] - reference.step_time) < 2 * settings.h, "it lands when the reference does"
    first = res.events["impulse"].iloc[0]  # by label: I2x, I2y, M2 of the landing foot
    assert abs(first["I2y"]) <= settings.impulse_tolerance, ("the first landing is without impact", first)
    # (later landings come with the walk's own tracking errors and may be small impacts: 0.36 N·s measured)
    robot = robot_balance(res.timeseries, res.events)
    assert robot["residual_rel"] < ROBOT_BALANCE_TOLERANCE
    _assert_exchanges_are_booked(res.timeseries, res.events)
    missed = run_cosim(reference, CoSimSettings(n_steps=2, tangential_touchdown=0.0))
    assert missed.status != "completed" and missed.t_status > reference.step_time + 2 * settings.h, (
        "without it the foot passes its landing"
    )


def test_a_gait2_reference_does_not_land_at_rest(gait2: ReferenceGait) -> None:
    from cosim.master import _lands_at_rest

    assert not _lands_at_rest(gait2)


def test_a_leaving_toe_that_comes_back_is_held_by_the_ground() -> None:
    """Gait 1's old stance foot leaves at zero velocity ((4.9)); behind the electric drive's lag its toe comes back
    below the ground a few ms after the exchange. With the rear-toe contact (default) the ground holds it: a
    ``"rear_toe"`` impact that leaves toe 2 at rest and creates no energy, the step held on its timeline, and the
    walk goes on (measured at 0.2 m/s: 4 steps, a contact after every exchange). The robot's balance closes with
    those impacts. Without the contact the same walk falls at the first one."""
    reference = _reference(_optimum(1, "A", "torque", speed=0.2))
    electric = ActuatorSpec("electric")
    res = run_cosim(reference, CoSimSettings(n_steps=4, actuator=electric))
    assert res.status == "completed", res.reason
    contacts = res.events[res.events["kind"] == "rear_toe"]
    assert len(contacts) >= 1 and (res.events["kind"] == "flat").sum() == 4
    biped = Biped()
    for _, row in contacts.iterrows():
        toe = biped.jacobian("toe2", row["q_minus"]) @ row["dq_plus"]
        assert np.max(np.abs(toe)) < 1e-10 and row["ke_plus"] <= row["ke_minus"] * (1 + 1e-12)
    held = res.timeseries["R2y"].notna()
    assert held.any() and (res.timeseries.loc[held, "support"] == "single").all()
    assert robot_balance(res.timeseries, res.events)["residual_rel"] < ROBOT_BALANCE_TOLERANCE
    off = run_cosim(reference, CoSimSettings(n_steps=4, actuator=electric, rear_toe_contact=False))
    assert off.status == "fall" and "toe2 went below the ground" in off.reason
    assert off.t_status == pytest.approx(float(contacts["t"].iloc[0]), abs=2e-3)


def test_a_held_toe_that_leaves_its_friction_cone_slides_and_the_walk_goes_on() -> None:
    """The gait-1 optimum at 0.9 m/s with the electric drive: after every exchange the old stance toe is held, and its
    reaction leaves the friction cone (4.19) within the first ms (|R2x|/R2y ≈ 1.1 against μ = 0.9). With the sliding
    rear toe (default) it slides with Coulomb friction μ R2y, the force of each step from the normal reaction at its
    start, and stops or lets go; the walk completes 4 steps, the friction work (≤ 0, micro-joules for a slide of
    micrometres) is booked in the robot balance, which closes. Without sliding the same walk stops there as a slip."""
    reference = _reference(_optimum(1, "A", "torque", speed=0.9))
    electric = ActuatorSpec("electric")
    res = run_cosim(reference, CoSimSettings(n_steps=4, actuator=electric))
    assert res.status == "completed", res.reason
    frame = res.timeseries
    robot = robot_balance(frame, res.events)
    assert robot["W_friction"] < 0.0 and robot["residual_rel"] < ROBOT_BALANCE_TOLERANCE
    assert robot["W_friction"] == pytest.approx(frame["W_friction"].iloc[-1] - frame["W_friction"].iloc[0], abs=0)
    _assert_exchanges_are_booked(frame, res.events)
    sliding = frame["W_friction"].diff().fillna(0.0) != 0.0  # the samples a slide moved the toe to
    assert sliding.any()
    # In a sliding phase the force held from each sample on is μ R2y there; the first sample's is the held toe's last
    # normal reaction, from which the slide starts, and the last (where it stops or lets go) repeats the one before.
    slides = frame[frame["phase"].isin(frame.loc[sliding, "phase"])]
    inner = (slides.groupby("phase").cumcount() > 0) & (slides.groupby("phase").cumcount(ascending=False) > 0)
    later = slides[inner]
    assert len(later) >= 3
    np.testing.assert_allclose(later["R2x"].abs(), HYDROID.mu * later["R2y"].clip(lower=0.0), rtol=1e-12, atol=1e-12)
    stick = run_cosim(reference, CoSimSettings(n_steps=4, actuator=electric, rear_toe_sliding=False))
    assert stick.status == "slip" and "rear-toe contact" in stick.reason and stick.steps_completed == 1


def test_a_toe_that_comes_back_while_sliding_slides_through_its_impact() -> None:
    """Gait 1, case B2 (identical knee springs) at 0.6 m/s, electric drive: in every step the old stance toe slides,
    its normal reaction chatters down to 0 at one sample (a release), and the toe comes back onto the ground at
    once, still sliding at about 0.15 m/s. The no-slip impact would stop it with an impulse outside the friction
    cone (4.21) (it stopped 7 chapter-5 gait-1 walks there); the toe slides through the impact instead, its impulse
    on the cone's edge (I2x = c I2y, c = ±μ), and the walk completes 4 steps with its balance closed.

    The walk uses the coupling before the step-mean torque (``step_mean_torque=False``): this sequence of events
    arises with it at h = 1 ms. With the default coupling no chapter-5 gait-1 walk takes a sliding impact (52 walks of
    the B cases and A at 0.2–1.1 m/s scanned), and this one stops in its second step at the ZMP limit,
    as it does with the old coupling at h = 0.5 and 0.25 ms; the impact itself is tested in ``tests/test_impacts.py``
    and ``tests/test_exudyn_rear_contact.py``."""
    reference = _reference(_optimum(1, "B2", "torque", speed=0.6, joint="knee"))
    res = run_cosim(reference, CoSimSettings(n_steps=4, actuator=ActuatorSpec("electric"), step_mean_torque=False))
    assert res.status == "completed", res.reason
    robot = robot_balance(res.timeseries, res.events)
    assert robot["residual_rel"] < ROBOT_BALANCE_TOLERANCE
    biped, mu = Biped(), HYDROID.mu
    toe = [e for e in res.events.itertuples() if "I2x_toe" in e.impulse]
    sliding = [e for e in toe if 0 < mu * e.impulse["I2y_toe"] == abs(e.impulse["I2x_toe"])]
    assert len(sliding) >= 3
    for e in sliding:
        assert e.ke_plus <= e.ke_minus
        stick = biped.impact("rear_toe", e.q_minus, e.dq_minus)  # what the no-slip contact would have needed
        assert stick.component("I2y_toe") > CoSimSettings().impulse_tolerance
        assert abs(stick.component("I2x_toe")) > mu * stick.component("I2y_toe")


def test_a_leaving_foot_that_comes_back_from_a_few_micrometres_is_no_touchdown() -> None:
    """Gait 1, case C1 (knee locked) at 0.2 m/s, electric drive: the old stance foot leaves the ground flat and at
    rest (4.9), rises a few µm and comes back onto its toe 1.6 ms after the exchange. Armed at 1 µm, that counted as
    the next touchdown: a second step 1.6 ms long, whose knee-locked impact gave a normal impulse of −2.6 N·s (4.21)
    and stopped the walk. A point has now left the ground only once 0.1 mm high (EVENT_ARM_HEIGHT); below it the
    toe's return is a rear-toe contact, and the walk completes 4 steps of the optimum's length."""
    reference = _reference(_optimum(1, "C1", "torque", speed=0.2))
    res = run_cosim(reference, CoSimSettings(n_steps=4, actuator=ActuatorSpec("electric")))
    assert res.status == "completed", res.reason
    steps = res.timeseries.groupby("step")["t"].min().diff().dropna()
    np.testing.assert_allclose(steps, reference.step_time, rtol=0.01)
    assert robot_balance(res.timeseries, res.events)["residual_rel"] < ROBOT_BALANCE_TOLERANCE


def test_the_zmp_guard_also_holds_the_torques_the_drive_delivers() -> None:
    """Gait 1, case B1-ankle at 0.7 m/s, electric drive. At each exchange every demand jumps and the drive delivers
    only part of a jump over the first 1 ms step, so the ZMP that the guard kept inside with the demands comes out
    past the heel with the torques that act, and the walk stops at its first sample. The guard also checks the
    delivered torques (the look-ahead step tells them) and corrects the stance ankle's demand by what its drive
    misses: the walk completes 4 steps, its ZMP inside the foot at every sample, its balance closed. (Until the
    step-mean torque coupling this test walked B1-ankle at 0.5 m/s, which completed at h = 1 ms only: at 0.25 ms
    it fell mid-swing, and with the step-mean torque it stops 0.03 mm past the heel early in its second step.)"""
    reference = _reference(_optimum(1, "B1", "torque", speed=0.7, joint="ankle"))
    electric = ActuatorSpec("electric")
    res = run_cosim(reference, CoSimSettings(n_steps=4, actuator=electric))
    assert res.status == "completed", res.reason
    frame = res.timeseries
    single = frame[frame["support"] == "single"]
    assert single["zmp"].between(-HYDROID.l_p, HYDROID.toe_length).all()
    assert robot_balance(frame, res.events)["residual_rel"] < ROBOT_BALANCE_TOLERANCE
    demands_only = run_cosim(reference, CoSimSettings(n_steps=4, actuator=electric, zmp_guard_delivered=False))
    assert demands_only.status == "zmp" and demands_only.steps_completed == 1, demands_only.reason
    first = demands_only.timeseries.iloc[-1]
    assert first["t_rel"] == 0.0 and first["zmp"] < -HYDROID.l_p, "at the first sample after the exchange"
