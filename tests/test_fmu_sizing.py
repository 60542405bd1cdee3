"""The IEHA sized from a gait (fmus/sizing.py, cosim/sizing_from_gait.py): a sized joint delivers its gait's peak
power, a storing joint's accumulator holds the energy of (6.20) and gives it back, the balances still close, and bad
input is a named error."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from cosim.sizing_from_gait import (
    SizedRangeError,
    SizingCriterionError,
    check_ranges,
    joint_demands,
    sized_parameters,
    sizing_rules,
    storage_power,
)
from tests.cosim_helpers import gait2_reference, needs_fmus
from tests.fmu_harness.driver import IEHA_FMU, Slave, balance, run

H = 1e-3
OUTPUTS = ["torque", "P_el", "E_el", "E_mech", "E_loss", "E_stored", "E_unmet", "limited", "E_acc_in", "p_acc"]
#: The FMU's balance closes to rounding at any size (fmus/README.md "Integration"); measured 1e-14–7e-14 relative.
BALANCE_REL_TOL = 1e-12
#: The sized joint holds its peak-power operating point: torque within this relative error, power at least
#: (1 − this) of the peak (measured 3e-5 to 1.6e-4).
PEAK_TOLERANCE = 1e-3
#: Demanded work not delivered over the storage cycle, relative (measured 0.37 pct: the held torque's decay in
#: storage mode, caught up in the pulse's first 20 ms).
UNMET_FRACTION = 0.01


def _relative_balance(rec: dict[str, np.ndarray]) -> float:
    """The largest balance residual over the largest energy, every energy counted from the record's start."""
    rec = {**rec, **{k: rec[k] - rec[k][0] for k in ("E_el", "E_mech", "E_loss", "E_stored")}}
    scale = np.max(np.abs(rec["E_el"]) + np.abs(rec["E_mech"]) + rec["E_loss"] + np.abs(rec["E_stored"]))
    return float(np.max(np.abs(balance(rec))) / scale)


@needs_fmus
@pytest.mark.slow
def test_a_sized_ieha_delivers_its_joints_peak_power_of_the_gait() -> None:
    """Each joint kind of the gait-2 optimum (case A, C_Γ, 0.5 m/s), sized for C_hex physical, held at the operating
    point where its |Γθ̇| peaks over the two-step cycle: the torque is met, the power limit does not cap it, the
    electrical power stays below the rated P_limit, and the balance closes."""
    reference = gait2_reference()
    demands = joint_demands(reference)
    sized = sized_parameters(reference)
    for kind, demand in demands.items():
        assert demand.motor_power == demand.power, "without storage the motor is sized for the peak (6.18)"
        tau, omega = demand.torque_at_peak, demand.power / demand.torque_at_peak
        slave = Slave(IEHA_FMU, params=sized[kind])
        rec = run(
            slave, H, 400, lambda k, t, tau=tau, w=omega: {"torque_ref": tau, "omega": w * min(1.0, t / 0.1)}, OUTPUTS
        )
        held = slice(-100, None)
        assert np.max(np.abs(rec["torque"][held] - tau)) < PEAK_TOLERANCE * tau, kind
        assert np.mean(rec["torque"][held] * omega) > (1.0 - PEAK_TOLERANCE) * demand.power, kind
        assert rec["limited"][held].max() == 0, kind
        assert rec["P_el"][held].max() < sized[kind]["P_limit"], kind
        assert _relative_balance(rec) < BALANCE_REL_TOL, kind
        slave.free()


def _storage_cycle() -> tuple[np.ndarray, float, float]:
    """A knee's physical cycle as in (6.20): held and storing for T_is = 0.5 s, then a 0.25 s pulse of 80 N·m at up to
    5 rad/s. Returns the mid-step times, the joint speed at each and T_is."""
    w, t_store, t_pulse, ramp = 5.0, 0.5, 0.25, 0.04
    mids = np.arange(round((t_store + t_pulse) / H)) * H + H / 2
    x = mids - t_store
    edge = np.minimum(x, t_pulse - x)
    omega = np.where(
        (x < 0) | (x > t_pulse), 0.0, np.where(edge >= ramp, w, w * 0.5 * (1 - np.cos(np.pi * edge / ramp)))
    )
    return mids, omega, t_store


@needs_fmus
def test_a_sized_storing_knee_holds_the_6_20_energy_and_gives_it_back() -> None:
    """The knee sized for C_s: its motor's surplus over the storing time puts at least the (6.20) energy P_i T_is into
    the accumulator, which then covers the pulse above the motor's power; the balance closes."""
    rules = sizing_rules()
    tau = 80.0
    mids, omega, t_store = _storage_cycle()
    power = tau * omega
    motor = storage_power(power, mids, t_store * rules.round_trip_efficiency())
    excess = np.maximum(power - motor, 0.0)
    p_i = storage_power(power, mids, t_store)
    demand = rules.GaitDemand(
        torque=tau,
        speed=5.0,
        power=float(power.max()),
        torque_at_peak=tau,
        motor_power=motor,
        stored_energy=float(np.sum(excess) * H),
        criterion_power=p_i,
    )
    params = rules.ieha_from_gait("knee", demand)
    check_ranges("knee", params)
    slave = Slave(IEHA_FMU, params=params)
    run(slave, H, 300, lambda k, t: {"torque_ref": tau, "omega": 0.0, "mode": 0}, OUTPUTS)
    rec = run(
        slave,
        H,
        len(mids),
        lambda k, t: {"torque_ref": tau, "omega": omega[k], "mode": int(mids[k] < t_store)},
        OUTPUTS,
    )
    stored = rec["E_stored"][round(t_store / H)] - rec["E_stored"][0]
    assert stored >= p_i * t_store, "the accumulator holds the (6.20) energy P_i T_is after storing"
    demanded = float(np.sum(power) * H)
    assert rec["E_unmet"][-1] - rec["E_unmet"][0] < UNMET_FRACTION * demanded
    assert _relative_balance(rec) < BALANCE_REL_TOL
    slave.free()


@needs_fmus
@pytest.mark.slow
def test_sizing_for_storage_needs_a_storing_knee_and_ranges_are_checked() -> None:
    reference = gait2_reference()
    with pytest.raises(SizingCriterionError, match="locked and stores"):
        joint_demands(reference, "storage_physical")
    with pytest.raises(SizingCriterionError, match="locked and stores"):
        joint_demands(replace(reference, knee_locked=True, storage=False), "storage_physical")
    sized = sized_parameters(reference)["ankle"]
    with pytest.raises(SizedRangeError, match="p0_acc"):
        check_ranges("ankle", {**sized, "p0_acc": -1.0})
    with pytest.raises(SizedRangeError, match="not a Real parameter"):
        check_ranges("ankle", {"no_such": 1.0})


def test_gait_sizing_of_a_walk_without_an_ieha_is_a_named_error() -> None:
    """``CoSimSettings(sizing="gait")`` sizes IEHA joints only: asked of a walk that drives none with one, it is refused
    (as ``--sizing gait`` and ``[cosim] sizing = "gait"`` are), not a walk whose record claims a sizing it never had."""
    from cosim import ActuatorSpec, CoSimSettings

    for spec in (ActuatorSpec("electric"), ActuatorSpec("ideal")):
        with pytest.raises(ValueError, match="sizes IEHA joints only"):
            CoSimSettings(actuator=spec, sizing="gait")
    assert CoSimSettings(actuator=ActuatorSpec("ideal", joints={"knee": "ieha"}), sizing="gait").sizing == "gait"


def test_a_study_chooses_the_sizing_and_it_reaches_the_walk(tmp_path) -> None:
    """``[cosim] sizing``: "gait" by default for a study that walks an IEHA, "table" for one that does not; "table"
    keeps the walk's payload and key as before the sizing existed, "gait" is in the payload (so another key), the label
    and the walk's settings; any other value is a named error."""
    from studies.study.planning import Unit
    from studies.study.runner import cosim_payload
    from studies.study.spec import load_study
    from studies.study.store import COSIM_START, UnitKey, UnitRecord
    from tests.study_helpers import TINY, _write

    text = TINY + '\n[cosim]\nactuator = "ieha"\n'
    sized = load_study(_write(tmp_path, text))
    plain = load_study(_write(tmp_path, text + 'sizing = "table"\n'))
    assert plain.cosim.sizing == "table" and sized.cosim.sizing == "gait"
    knees = load_study(_write(tmp_path, TINY + '\n[cosim]\nactuator = "ideal"\njoints = { knee = "ieha" }\n'))
    assert knees.cosim.sizing == "gait", "an IEHA at one joint kind is an IEHA study"
    assert load_study(_write(tmp_path, TINY + '\n[cosim]\nactuator = "electric"\n')).cosim.sizing == "table"
    assert "sized from the gait" in sized.cosim.label and "sized" not in plain.cosim.label
    best = UnitRecord(UnitKey(plain.name, "A", 0.4, 0, "d0"), "optimal", "", 0.0, "", tmp_path, {})
    walk = Unit("A", 0.4, COSIM_START, [("A", 0.4, 0)])
    payload, key = cosim_payload(plain, walk, best)
    assert "sizing" not in payload
    payload, other = cosim_payload(sized, walk, best)
    assert payload["sizing"] == "gait" and other.digest != key.digest
    with pytest.raises(ValueError, match="sizing"):
        load_study(_write(tmp_path, text + 'sizing = "thesis"\n'))


#: A sign-changing dip of the swing knee's demand while it moves (fmus/README.md "Side hold"): the torque may pass
#: the dip's −0.08 N·m by at most this (N·m) with the sized side hold (measured: it stops 0.009 N·m short, held in S1
#: by the seal friction); without it the S2 passage's chamber lock overshoots by more than OVERSHOOT_WITHOUT (0.2).
OVERSHOOT_WITH_HOLD = 0.03
OVERSHOOT_WITHOUT = 0.1


@needs_fmus
def test_the_side_hold_keeps_a_moving_knee_on_its_side_through_a_small_opposite_demand() -> None:
    """The gait-sized knee (side_hold_time from fmus/sizing.py) moving at 3 rad/s, asked 0.3 N·m with a 10 ms dip to
    −0.08 N·m: the distributor stays in S1 and the torque follows the dip without overshoot; with the hold off it
    goes through S2 into S3, where the vane compresses its blocked chambers and the torque overshoots the dip."""
    sized = sized_parameters(gait2_reference())
    knee = sized["knee"]
    assert knee["side_hold_time"] == sizing_rules().SIDE_HOLD_TIME
    assert sized["ankle"]["side_hold_time"] == 0.0, "the swing ankle's band exceeds its whole swing demand"
    dip, low = (0.3, 0.31), -0.08
    minimum = {}
    for hold in (knee["side_hold_time"], 0.0):
        slave = Slave(IEHA_FMU, params={**knee, "side_hold_time": hold})
        rec = run(
            slave,
            H,
            400,
            lambda k, t: {"torque_ref": low if dip[0] <= t < dip[1] else 0.3, "omega": 3.0 * min(1.0, t / 0.1)},
            [*OUTPUTS, "distributor"],
        )
        window = slice(round(dip[0] / H), round((dip[1] + 0.03) / H))
        if hold:
            assert set(rec["distributor"][window]) == {1}, "held in S1"
        else:
            assert {2, 3} <= set(rec["distributor"][window]), "through S2 into S3"
        minimum[hold] = rec["torque"][window].min()
        assert _relative_balance(rec) < BALANCE_REL_TOL
        slave.free()
    assert minimum[knee["side_hold_time"]] > low - OVERSHOOT_WITH_HOLD
    assert minimum[0.0] < low - OVERSHOOT_WITHOUT
