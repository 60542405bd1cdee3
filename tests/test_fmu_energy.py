"""Energy bookkeeping of the actuator FMUs: the balance E_el − E_mech − ΔE_stored − E_loss = 0, storage and
return in the IEHA, and the thesis' storage limit (6.20)."""

from __future__ import annotations

import numpy as np
import pytest

from tests.fmu_harness.driver import ELECTRIC_FMU, IEHA_FMU, Slave, balance, run

SEED = 20261213
H = 1e-3
FMUS = {"IEHA": IEHA_FMU, "ElectricDrive": ELECTRIC_FMU}
ENERGIES = ["torque", "P_el", "E_el", "E_mech", "E_loss", "E_stored"]
LOSSES = {
    "IEHA": ["E_loss_motor", "E_loss_pump", "E_loss_leak", "E_loss_valve", "E_loss_relief", "E_loss_friction"],
    "ElectricDrive": ["E_loss_joule", "E_loss_gear", "E_loss_brake"],
}
#: The issue's bound for the balance; each loss is computed with the efforts the integrator uses, so it closes
#: to rounding (measured ≈ 1e-14 relative).
BALANCE_REL_TOL = 1e-6
#: Rounding allowance when checking that cumulative losses never decrease (J).
MONOTONE_ATOL = 1e-12


def random_inputs(
    rng: np.random.Generator, n: int, hold: int, tau_max: float, omega: float, mode: int | None
) -> dict[str, np.ndarray]:
    """Piecewise-constant random torque demand and joint velocity (a new value every `hold` steps); mode
    fixed, or random when None."""
    m = -(-n // hold)
    pick = {
        "torque_ref": rng.uniform(-tau_max, tau_max, m),
        "omega": rng.uniform(-omega, omega, m),
        "mode": rng.integers(0, 2, m) if mode is None else np.full(m, mode),
    }
    return {k: np.repeat(v, hold)[:n] for k, v in pick.items()}


def energy_scale(rec) -> float:
    return float(np.max(np.abs(rec["E_el"]) + np.abs(rec["E_mech"]) + rec["E_loss"] + np.abs(rec["E_stored"])))


@pytest.mark.parametrize("model", FMUS)
@pytest.mark.parametrize("mode", [0, 1, None], ids=["normal", "held", "switching"])
def test_energy_balance_closes_for_random_inputs(model, mode):
    rng = np.random.default_rng(SEED)
    s = Slave(FMUS[model])
    tau_max, omega_max = s.get("tau_max", "omega_max")
    n = 2000  # 2 s at h = 1 ms
    u = random_inputs(rng, n, hold=20, tau_max=tau_max, omega=omega_max / 2, mode=mode)
    rec = run(s, H, n, lambda k, _t: {name: v[k] for name, v in u.items()}, ENERGIES + LOSSES[model])
    assert np.max(np.abs(balance(rec))) <= BALANCE_REL_TOL * energy_scale(rec)
    np.testing.assert_allclose(rec["E_loss"], sum(rec[name] for name in LOSSES[model]), rtol=1e-12, atol=1e-12)
    for name in LOSSES[model]:
        assert np.all(np.diff(rec[name]) >= -MONOTONE_ATOL), f"{name} decreased: a loss must be dissipation"
    # E_el integrates P_el (the mean power of each step)
    np.testing.assert_allclose(
        np.cumsum(rec["P_el"][1:]) * H, rec["E_el"][1:] - rec["E_el"][0], rtol=1e-9, atol=1e-9 * energy_scale(rec)
    )
    assert energy_scale(rec) > 1.0, "the test must move energy"
    s.free()


def test_ieha_balance_closes_at_other_step_sizes():
    """The bookkeeping does not depend on h: the same closure at 0.2 ms and 5 ms communication steps."""
    for h in (2e-4, 5e-3):
        rng = np.random.default_rng(SEED)
        n = round(1.0 / h)
        u = random_inputs(rng, n, hold=max(1, round(0.02 / h)), tau_max=100.0, omega=5.0, mode=None)
        rec = run(Slave(IEHA_FMU), h, n, lambda k, _t, u=u: {name: v[k] for name, v in u.items()}, ENERGIES)
        assert np.max(np.abs(balance(rec))) <= BALANCE_REL_TOL * energy_scale(rec), f"h = {h}"


STORAGE_OUT = [*ENERGIES, "p_acc", "E_acc_in", "E_acc_out", "E_unmet", "limited", "V_acc", *LOSSES["IEHA"]]


def hold_then_store(s: Slave, tau: float, t_hold: float, t_store: float) -> dict[str, np.ndarray]:
    n1, n2 = round(t_hold / H), round(t_store / H)
    return run(s, H, n1 + n2, lambda k, _t: {"torque_ref": tau, "omega": 0.0, "mode": int(k >= n1)}, STORAGE_OUT)


def test_storage_mode_charges_the_accumulator_with_the_motor_power():
    """Joint held (omega = 0, mode 1): p_acc and E_stored rise, the motor runs at P_limit, and the
    electrical energy equals the stored energy plus the losses."""
    p_limit = 200.0
    s = Slave(IEHA_FMU, params={"P_limit": p_limit})
    rec = hold_then_store(s, tau=60.0, t_hold=0.2, t_store=0.5)
    k0 = round(0.2 / H)
    store = slice(k0 + 1, None)
    assert np.all(np.diff(rec["p_acc"][store]) > 0.0)
    assert rec["E_stored"][-1] - rec["E_stored"][k0] > 0.3 * p_limit * 0.5  # well above what leaks away
    np.testing.assert_allclose(rec["P_el"][k0 + 2 :], p_limit, rtol=1e-3)  # the energy manager keeps P_el = P_limit
    d_el = rec["E_el"][-1] - rec["E_el"][k0]
    d_stored = rec["E_stored"][-1] - rec["E_stored"][k0]
    d_loss = rec["E_loss"][-1] - rec["E_loss"][k0]
    assert d_el == pytest.approx(d_stored + d_loss, rel=BALANCE_REL_TOL)
    assert d_el == pytest.approx(p_limit * 0.5, rel=1e-3)
    # the accumulator receives less than the motor draws: motor, storage unit and leakage take their share
    acc_in = rec["E_acc_in"][-1] - rec["E_acc_in"][k0]
    eta_m, eta_s = s.get("eta_motor", "eta_hm_storage")
    assert 0.5 * eta_m * eta_s * d_el < acc_in < eta_m * eta_s * d_el
    assert rec["E_acc_out"][-1] == 0.0
    s.free()


def test_a_full_accumulator_is_held_without_topping_up_its_leak():
    """Storage mode at the rated P_limit fills the accumulator within about 0.4 s; then the storage unit stays
    disconnected (min_storage_efficiency): V_acc stays put and the motor only turns the pump against its idle drag,
    P_el = T_drag Ω / η_motor. With the threshold at 0 the taper holds the unit connected at zero net flow, feeding
    its leak (G_leak_storage p_acc ≈ 135 W at 14 MPa with the default sizing) through the motor."""
    tail = slice(-300, None)  # the last 0.3 s of 1.2 s in storage mode
    held = {}
    for threshold in (0.5, 0.0):
        s = Slave(IEHA_FMU, params={"min_storage_efficiency": threshold})
        rec = hold_then_store(s, tau=0.0, t_hold=0.05, t_store=1.2)
        T_drag, Omega, eta_m, p_max = s.get("T_drag", "Omega", "eta_motor", "p_acc_max")
        s.free()
        assert rec["p_acc"][-1] > 0.99 * p_max  # full
        scale = np.max(np.abs(rec["E_el"]) + rec["E_loss"] + np.abs(rec["E_stored"]))
        assert np.max(np.abs(balance(rec) - balance(rec)[0])) <= BALANCE_REL_TOL * scale
        held[threshold] = (rec, T_drag * Omega / eta_m)
    rec, drag_power = held[0.5]
    assert np.ptp(rec["V_acc"][tail]) == 0.0
    np.testing.assert_allclose(rec["P_el"][tail], drag_power, rtol=1e-6)
    assert np.ptp(rec["E_loss_leak"][tail]) < 1e-9
    trickle, _ = held[0.0]
    assert np.min(trickle["P_el"][tail]) > drag_power + 100.0  # the leak fed through the motor


def test_reuse_in_normal_spends_the_stored_energy_first():
    """reuse_in_normal = 1: after storing, a demand well below P_limit (the drag-dominated swing of a knee) is
    fed from the accumulator first, so it costs less electricity than with the deficit rule alone, which
    never touches the accumulator below P_limit; same torque, balance closed."""
    tau, w, t_move = 20.0, 1.0, 0.3  # 20 W, far below P_limit
    results = {}
    for reuse in (0, 1):
        s = Slave(IEHA_FMU, params={"P_limit": 100.0, "reuse_in_normal": reuse})
        hold_then_store(s, tau=tau, t_hold=0.2, t_store=0.5)
        rec = run(s, H, round(t_move / H), lambda k, _t: {"torque_ref": tau, "omega": w, "mode": 0}, STORAGE_OUT)
        results[reuse] = rec
        scale = np.max(np.abs(rec["E_el"]) + np.abs(rec["E_mech"]) + rec["E_loss"] + np.abs(rec["E_stored"]))
        assert np.max(np.abs(balance(rec) - balance(rec)[0])) <= BALANCE_REL_TOL * scale
        s.free()
    spend, keep = results[1], results[0]
    assert keep["E_acc_out"][-1] == keep["E_acc_out"][0], "the deficit rule does not discharge below P_limit"
    reused = spend["E_acc_out"][-1] - spend["E_acc_out"][0]
    assert reused > 0.0
    d_el = {r: rec["E_el"][-1] - rec["E_el"][0] for r, rec in results.items()}
    assert d_el[1] < d_el[0] - 0.5 * reused, "the motor draws less while the accumulator feeds the shaft"
    np.testing.assert_allclose(spend["torque"][10:], keep["torque"][10:], atol=0.05)


def test_stored_energy_meets_a_later_demand_above_p_limit():
    """After storing, a demand of about twice P_limit is met, with the accumulator giving the difference;
    without the stored energy the same demand is not met (limited, warning, unmet work)."""
    p_limit, tau, w = 150.0, 60.0, 5.0  # demand τ·ω = 300 W
    ramp, plateau = 0.06, 0.15

    def omega(t):
        x = t
        if x < 0.0 or x > 2 * ramp + plateau:
            return 0.0
        if x < ramp:
            return w * 0.5 * (1 - np.cos(np.pi * x / ramp))
        if x > ramp + plateau:
            return w * 0.5 * (1 - np.cos(np.pi * (2 * ramp + plateau - x) / ramp))
        return w

    results = {}
    for stored in (True, False):
        s = Slave(IEHA_FMU, params={"P_limit": p_limit})
        pre = hold_then_store(s, tau=tau, t_hold=0.2, t_store=0.8 if stored else 1e-3)
        t_on = s.time
        n = round((2 * ramp + plateau + 0.02) / H)
        rec = run(
            s,
            H,
            n,
            lambda k, t, t_on=t_on: {"torque_ref": tau, "omega": omega(t - t_on + H / 2), "mode": 0},
            STORAGE_OUT,
        )
        demand = sum(tau * omega(t - t_on + H / 2) * H for t in rec["time"][:-1])
        results[stored] = (rec, demand, pre, s.warnings())
        s.free()
    rec, demand, pre, warnings = results[True]
    assert rec["E_acc_out"][-1] > 0.1 * demand
    assert rec["E_mech"][-1] - rec["E_mech"][0] >= 0.95 * demand
    assert rec["E_unmet"][-1] - rec["E_unmet"][0] <= 0.05 * demand
    assert np.max(rec["P_el"]) <= 1.02 * p_limit
    assert not any("not met" in m for m in warnings)
    rec0, demand0, _, warnings0 = results[False]
    assert rec0["E_unmet"][-1] - rec0["E_unmet"][0] >= 0.2 * demand0
    assert rec0["limited"].max() == 1
    assert any("power demand not met" in m for m in warnings0)


# ---- the thesis' storage limit (6.20) ------------------------------------------------------------

#: Parameters that remove every loss the thesis' idealisation (6.13)-(6.20) ignores: efficiencies 1, no
#: leakage, no drag, no friction, and distributor paths 10× more open (valve loss about 0.1 pct).
LOSSLESS = {
    "eta_motor": 1.0,
    "eta_hm_pump": 1.0,
    "eta_hm_storage": 1.0,
    "G_leak_pump": 0.0,
    "G_leak_act": 0.0,
    "G_leak_storage": 0.0,
    "T_drag": 0.0,
    "b_visc": 0.0,
    "T_coulomb": 0.0,
    "G_spool_leak": 1e-18,
}
#: The issue's bounds: E_el ≈ P·T within 2 pct; "met" = at most 2 pct of the demanded work not delivered.
THESIS_ENERGY_REL_TOL = 0.02
DEMAND_MET_FRACTION = 0.02
#: 10 pct below P the shortfall is about 10 pct of the demand; detection requires more than half of it.
SHORTFALL_DETECTED_FRACTION = 0.05


def p_of_6_20(demand: np.ndarray, h: float, t_store: float) -> float:
    """The smallest constant P with P·T_s = ∫ max(0, |Γθ̇| − P) dt (6.20), by bisection on the profile."""
    lo, hi = 0.0, float(demand.max())
    for _ in range(200):
        p = 0.5 * (lo + hi)
        if p * t_store > np.sum(np.maximum(0.0, demand - p)) * h:
            hi = p
        else:
            lo = p
    return 0.5 * (lo + hi)


def test_thesis_storage_limit_6_20():
    """A held interval T_s, then a demand pulse: with P_limit = P of (6.20) the demand is met and E_el = P·T;
    10 pct below, the failure is detected (E_unmet, limited, a warning)."""
    tau, w, t_store, t_pulse, ramp, t_a = 80.0, 5.0, 0.5, 0.25, 0.04, 0.3
    t_cycle = t_store + t_pulse

    def omega(t):  # joint velocity of the pulse, t from the start of the cycle
        x = t - t_store
        if x < 0.0 or x > t_pulse:
            return 0.0
        edge = min(x, t_pulse - x)
        return w if edge >= ramp else w * 0.5 * (1 - np.cos(np.pi * edge / ramp))

    mids = np.arange(round(t_cycle / H)) * H + H / 2
    demand_power = np.array([abs(tau * omega(t)) for t in mids])
    P = p_of_6_20(demand_power, H, t_store)
    demanded = float(np.sum(demand_power) * H)
    assert demand_power.max() > 2.5 * P  # a real pulse: storage is needed

    outcome = {}
    for fraction in (1.0, 0.9):
        s = Slave(
            IEHA_FMU, params={**LOSSLESS, "G_dist": 10 * Slave(IEHA_FMU).get("G_dist")[0], "P_limit": fraction * P}
        )
        pre = run(s, H, round(t_a / H), lambda k, t: {"torque_ref": tau, "omega": 0.0, "mode": 0}, ENERGIES)
        s.set(charge_in_normal=1)  # the thesis' motor runs at constant power P over the whole cycle
        rec = run(
            s,
            H,
            len(mids),
            lambda k, t: {"torque_ref": tau, "omega": omega(mids[k]), "mode": int(mids[k] < t_store)},
            STORAGE_OUT,
        )
        assert pre["torque"][-1] == pytest.approx(tau, rel=0.01)  # the joint holds its torque when storing starts
        outcome[fraction] = {
            "E_el": rec["E_el"][-1] - rec["E_el"][0],
            "unmet": rec["E_unmet"][-1] - rec["E_unmet"][0],
            "limited": rec["limited"].max(),
            "warned": any("power demand not met" in m for m in s.warnings()),
        }
        s.free()
    ok, short = outcome[1.0], outcome[0.9]
    assert ok["E_el"] == pytest.approx(P * t_cycle, rel=THESIS_ENERGY_REL_TOL)
    # at exactly P the accumulator empties as the pulse ends (the small valve and compression losses make it
    # run dry a few ms early): the demand is met to within DEMAND_MET_FRACTION
    assert ok["unmet"] <= DEMAND_MET_FRACTION * demanded
    assert short["E_el"] <= 0.9 * P * t_cycle * (1 + THESIS_ENERGY_REL_TOL)  # the limit holds
    assert short["unmet"] >= SHORTFALL_DETECTED_FRACTION * demanded
    assert short["limited"] == 1 and short["warned"]


# ---- electric drive -----------------------------------------------------------------------------


def test_electric_braking_energy_is_recovered_only_with_regen():
    """Braking (torque opposing omega): with regen = 1 the supply takes energy back (P_el < 0); with regen = 0
    P_el ≥ 0 and the chopper dissipates it."""
    n = 500
    inputs = lambda k, t: {"torque_ref": -60.0, "omega": 6.0}  # noqa: E731
    out = [*ENERGIES, "E_loss_brake"]
    regen = run(Slave(ELECTRIC_FMU, params={"regen": 1}), H, n, inputs, out)
    burn = run(Slave(ELECTRIC_FMU, params={"regen": 0}), H, n, inputs, out)
    assert regen["E_mech"][-1] < 0 and burn["E_mech"][-1] == pytest.approx(regen["E_mech"][-1], rel=1e-12)
    assert regen["P_el"][-1] < 0.0 and regen["E_el"][-1] < 0.0
    assert np.all(burn["P_el"] >= 0.0)
    assert regen["E_loss_brake"][-1] == 0.0 and burn["E_loss_brake"][-1] > 0.0
    # what regen returns is what the chopper burns
    assert burn["E_el"][-1] - regen["E_el"][-1] == pytest.approx(burn["E_loss_brake"][-1], rel=1e-9)


def test_electric_brake_holds_at_no_electrical_cost():
    s = Slave(ELECTRIC_FMU)
    rec = run(s, H, 300, lambda k, t: {"torque_ref": 80.0, "omega": 0.0, "mode": int(k >= 100)}, [*ENERGIES, "current"])
    held = slice(120, None)  # 20 ms = 40 current-loop time constants after the brake engages
    np.testing.assert_allclose(rec["torque"][held], 80.0, rtol=1e-9)
    assert np.all(np.abs(rec["current"][held]) < 1e-6)
    assert rec["E_el"][-1] - rec["E_el"][120] == pytest.approx(0.0, abs=1e-6)
    s.free()


@pytest.mark.parametrize("model", FMUS)
def test_step_mean_torque_is_the_impulse_of_the_step(model):
    """``torque_mean`` is the torque's angular impulse over the last step divided by h (fmus/README.md,
    Interface; the look-ahead coupling applies it over the step, cosim/master.py "Step-mean torque").

    Three properties no bookkeeping slip can fake:
    - work: with ω held over the step, torque_mean·ω·h is the step's ΔE_mech (the FMU's own ∫ torque·ω dt) to
      rounding (1e-9 of the step's work scale);
    - additivity: the same inputs over two half steps give two means whose average is the whole step's, to 1e-9 of the
      torque. The electric drive integrates a held input exactly; the IEHA's sub-steps (0.1 ms) are the same either
      way, and a step starts from the line pressures its previous sub-step ended with (fmus/ieha/config.h);
    - it is not the end-of-step torque: after a jump of the demand, the electric drive's current loop rises
      monotonically over the step, so the mean lies strictly between the torques at the step's start and end."""
    rng = np.random.default_rng(SEED)
    whole, halves = Slave(FMUS[model]), Slave(FMUS[model])
    tau_max, omega_max = whole.get("tau_max", "omega_max")
    n = 400
    u = random_inputs(rng, n, hold=20, tau_max=0.8 * tau_max, omega=omega_max / 2, mode=0)
    u["omega"] = np.where(np.abs(u["omega"]) < 0.05 * omega_max, 0.05 * omega_max, u["omega"])
    names = ["torque", "torque_mean", "E_mech"]
    worst_work = worst_split = scale = 0.0
    for k in range(n):
        inputs = {name: v[k] for name, v in u.items()}
        e0 = whole.get("E_mech")[0]
        whole.set(**inputs)
        whole.step(H)
        _, mean, e1 = whole.get(*names)
        worst_work = max(worst_work, abs(mean * inputs["omega"] * H - (e1 - e0)) / (abs(e1 - e0) + 1e-3 * H))
        means = []
        for _ in range(2):
            halves.set(**inputs)
            halves.step(0.5 * H)
            means.append(halves.get("torque_mean")[0])
        worst_split = max(worst_split, abs(0.5 * sum(means) - mean))
        scale = max(scale, abs(mean))
    assert worst_work <= 1e-9, f"torque_mean·ω·h against ΔE_mech: {worst_work:.2e}"
    split_tolerance = 1e-9
    assert worst_split <= split_tolerance * scale, f"torque_mean over h against its halves: {worst_split:.2e} N·m"
    whole.free()
    halves.free()

    if model == "ElectricDrive":
        s = Slave(FMUS[model])
        s.set(torque_ref=0.0, omega=1.0, mode=0)
        s.step(H)
        start = s.get("torque")[0]
        s.set(torque_ref=0.5 * tau_max, omega=1.0, mode=0)
        s.step(H)
        end, mean = s.get("torque", "torque_mean")
        assert start + 0.05 * (end - start) < mean < end - 0.05 * (end - start), (start, mean, end)
        s.free()
