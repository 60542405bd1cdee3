"""Physical behaviour of the actuator FMUs: the IEHA's mechanical feedback and passive distributor, torque
tracking of both drives, the stability and convergence of the IEHA integrator, robustness to bad inputs,
and the electric drive against its closed-form solution."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from tests.fmu_harness.driver import ELECTRIC_FMU, IEHA_FMU, Slave, balance, run

SEED = 20261213
H = 1e-3
FMUS = {"IEHA": IEHA_FMU, "ElectricDrive": ELECTRIC_FMU}


# ---- mechanical feedback: the carriage follows the micro-valve and stops on it -------------------

#: The issue's bound on the measured carriage time constant.
TAU_REL_TOL = 0.05


def valve_steps(
    params: dict, commands: list[tuple[float, float]], h: float, t_end: float, out: list[str]
) -> dict[str, np.ndarray]:
    """Manual valve (control = 1), joint held still; commands = [(t, command in units of E_max), ...]."""
    s = Slave(IEHA_FMU, params={"control": 1, **params})
    n = round(t_end / h)

    def inputs(k, t):
        for t_c, u in commands:
            if abs(t - t_c) < h / 2:
                s.set(valve_cmd_manual=u)
        return {"torque_ref": 0.0, "omega": 0.0, "mode": 0}

    rec = run(s, h, n, inputs, out)
    s.free()
    return rec


def test_carriage_settles_on_the_valve_with_its_time_constant():
    h, t_step = 1e-4, 0.02
    s = Slave(IEHA_FMU)
    tau_c, e_max = s.get("tau_carriage", "E_max")
    s.free()
    rec = valve_steps({}, [(t_step, 0.4), (0.12, -0.2)], h, 0.22, ["eccentricity", "x_valve"])
    t, e, xv = rec["time"], rec["eccentricity"], rec["x_valve"]
    # dE/dt = (x_valve − E)/τ_c integrates to ∫(x_valve − E) dt = τ_c ΔE over each settling interval
    for t0, t1, target in ((t_step, 0.12, 0.4), (0.12, 0.22, -0.2)):
        m = (t >= t0 - h / 2) & (t <= t1 + h / 2)
        tau_est = np.trapezoid(xv[m] - e[m], t[m]) / (e[m][-1] - e[m][0])
        assert tau_est == pytest.approx(tau_c, rel=TAU_REL_TOL)
        late = m & (t > t0 + 15 * tau_c)  # settled: on the valve, which is on its command, and stays there
        assert np.max(np.abs(e[late] - xv[late])) < 1e-4 * e_max
        assert np.max(np.abs(e[late] - target * e_max)) < 1e-3 * e_max


def test_carriage_alone_is_a_first_order_lag_with_tau_carriage():
    """With a (nearly) instantaneous valve the eccentricity's step response crosses 63.2 pct at τ_c."""
    h, t_step = 1e-4, 0.01
    rec = valve_steps({"tau_valve": 1e-6}, [(t_step, 0.5)], h, 0.06, ["eccentricity"])
    s = Slave(IEHA_FMU)
    tau_c, e_max = s.get("tau_carriage", "E_max")
    s.free()
    frac = rec["eccentricity"] / (0.5 * e_max)
    k = np.argmax(frac >= 1 - np.exp(-1.0))
    t63 = np.interp(1 - np.exp(-1.0), frac[k - 1 : k + 1], rec["time"][k - 1 : k + 1]) - t_step
    assert t63 == pytest.approx(tau_c, rel=TAU_REL_TOL)


# ---- passive distributor S1 / S2 / S3 -------------------------------------------------------------


def test_distributor_follows_the_line_pressures_with_non_symmetric_switching():
    h = 1e-4
    s = Slave(IEHA_FMU)
    s_band, t13, t31 = s.get("s_band", "T_13", "T_31")
    s.free()
    commands = [(0.005, 0.3), (0.065, -0.3), (0.125, 0.3), (0.185, -0.3)]
    rec = valve_steps({}, commands, h, 0.245, ["distributor", "spool", "p_A", "p_B", "Q_load"])
    t, d, sp = rec["time"], rec["distributor"].astype(int), rec["spool"]

    # (a) away from the switching, the position follows the sign of p_B − p_A. A reversal first drains the
    # loaded chamber (from the relief pressure, about 20 ms), so 'settled' starts 35 ms after a command.
    settled = np.zeros_like(t, dtype=bool)
    for (t0, _), t1 in zip(commands, [c[0] for c in commands[1:]] + [t[-1]], strict=True):
        settled |= (t > t0 + 0.035) & (t < t1)
    dp = rec["p_B"] - rec["p_A"]
    assert np.all(d[settled & (dp > 0)] == 1) and np.all(d[settled & (dp < 0)] == 3)
    assert {1, 3} <= set(d[settled])

    # (b) S1 → S3 and S3 → S1 take different times: the dwell in S2 is s_band·T (the spool crosses the band at
    # full speed 2/T), and the spool speed is 2/T_13 down, 2/T_31 up
    dwell = {"13": [], "31": []}
    for k in range(1, len(d)):
        if d[k] == 2 and d[k - 1] in (1, 3):
            j = k
            while j < len(d) and d[j] == 2:
                j += 1
            if j < len(d) and d[j] != d[k - 1]:
                dwell["13" if d[k - 1] == 1 else "31"].append((j - k) * h)
    assert len(dwell["13"]) == 2 and len(dwell["31"]) == 1
    for key, T in (("13", t13), ("31", t31)):
        for value in dwell[key]:
            assert value == pytest.approx(s_band * T, abs=2 * h), key
    assert min(dwell["13"]) > max(dwell["31"])
    v = np.diff(sp) / h
    transit = (np.abs(sp[1:]) < 0.8) & (np.abs(sp[:-1]) < 0.8)
    assert np.median(v[transit & (v < 0)]) == pytest.approx(-2.0 / t13, rel=0.02)
    assert np.median(v[transit & (v > 0)]) == pytest.approx(2.0 / t31, rel=0.02)

    # (c) in S2 the actuator ports are closed: no flow to the actuator
    assert np.any(d == 2)
    assert np.all(rec["Q_load"][d == 2] == 0.0)
    assert np.max(np.abs(rec["Q_load"][d != 2])) > 0.0


# ---- torque tracking ------------------------------------------------------------------------------

#: Stated tracking performance (fmus/README.md). IEHA: hydraulic pressure build-up through the valve
#: (1 ms) and carriage (1 ms) lags, loop crossover 100 rad/s; electric: current loop 0.5 ms.
TRACKING = {
    "IEHA": {"rise": 0.025, "overshoot": 0.10, "settled_err": 0.02, "sine_rms": 0.10, "sine_max": 0.20},
    "ElectricDrive": {"rise": 0.003, "overshoot": 0.01, "settled_err": 0.01, "sine_rms": 0.02, "sine_max": 0.20},
}


def moving_joint(t):
    return 3.0 * np.sin(2 * np.pi * 0.7 * t)


@pytest.mark.parametrize("model", FMUS)
def test_torque_step_under_a_moving_joint(model):
    lo, hi, t_step = 10.0, 60.0, 0.2
    rec = run(
        Slave(FMUS[model]),
        H,
        500,
        lambda k, t: {"torque_ref": hi if t >= t_step - H / 2 else lo, "omega": moving_joint(t + H / 2)},
        ["torque"],
    )
    t, tau = rec["time"], rec["torque"]
    after = t > t_step
    step = hi - lo
    t10 = t[after][np.argmax(tau[after] >= lo + 0.1 * step)]
    t90 = t[after][np.argmax(tau[after] >= lo + 0.9 * step)]
    spec = TRACKING[model]
    assert t90 - t10 <= spec["rise"]
    assert np.max(tau[after]) - hi <= spec["overshoot"] * step
    settled = t > t_step + 0.1
    assert np.max(np.abs(tau[settled] - hi)) <= spec["settled_err"] * step


@pytest.mark.parametrize("model", FMUS)
def test_torque_follows_a_2_hz_sine_under_a_moving_joint(model):
    offset, amp = 50.0, 30.0

    def ref(t):
        return offset + amp * np.sin(2 * np.pi * 2.0 * t)

    rec = run(
        Slave(FMUS[model]), H, 2000, lambda k, t: {"torque_ref": ref(t), "omega": moving_joint(t + H / 2)}, ["torque"]
    )
    t = rec["time"][1:]
    err = rec["torque"][1:] - ref(t - H)  # the output at t answers the reference held over [t − h, t]
    m = t > 0.5
    spec = TRACKING[model]
    assert np.sqrt(np.mean(err[m] ** 2)) <= spec["sine_rms"] * amp
    assert np.max(np.abs(err[m])) <= spec["sine_max"] * amp


def test_ieha_torque_reverses_sign_with_the_reference():
    """A sine through zero under motion: the passive distributor reverses (S1 ↔ S3) with the demand. The
    reversals cost transients (fmus/README.md), but away from zero the torque has the demanded sign."""
    amp = 60.0
    out = ["torque", "distributor"]
    rec = run(
        Slave(IEHA_FMU),
        H,
        2000,
        lambda k, t: {"torque_ref": amp * np.sin(2 * np.pi * 2.0 * t), "omega": moving_joint(t + H / 2)},
        out,
    )
    t = rec["time"][1:]
    ref = amp * np.sin(2 * np.pi * 2.0 * (t - H))
    big = (np.abs(ref) > 0.5 * amp) & (t > 0.3)
    agree = np.sign(rec["torque"][1:][big]) == np.sign(ref[big])
    assert np.mean(agree) >= 0.97
    assert {1, 3} <= set(rec["distributor"].astype(int))


#: Break-away compensation: at rest the hydraulic torque settles on τ_ref + T_c tanh(τ_ref/τ_direction) to this
#: (relative; measured 0.3 % after 0.2 s with the torque loop's integral).
BREAKAWAY_REL_TOL = 2e-2


@pytest.mark.parametrize("tau_ref", [0.5, -0.3])
@pytest.mark.parametrize("tau_direction", [0.1, 0.0])
def test_ieha_demand_below_the_seal_friction_starts_the_motion_it_asks_for(tau_ref, tau_direction):
    """A demand smaller than the seal friction T_c on a joint at rest (the swing foot, fmus/README.md): with the
    break-away compensation the pressure difference is raised by T_c in the demand's direction, so the joint
    starts the motion the demand asks for; with tau_direction = 0 the controller compensates the friction at the
    measured ω = 0 only (none) and the hydraulic torque stays at or below τ_ref, under the break-away torque."""
    s = Slave(IEHA_FMU, params={"tau_direction": tau_direction})
    T_c, D_a = s.get("T_coulomb", "D_a")
    rec = run(s, H, 300, lambda k, t: {"torque_ref": tau_ref, "omega": 0.0}, ["p_1", "p_2", "torque"])
    s.free()
    hydraulic = D_a * (rec["p_1"] - rec["p_2"])
    settled = rec["time"] > 0.2
    np.testing.assert_allclose(rec["torque"][settled], hydraulic[settled], rtol=1e-12)  # ω = 0: no friction yet
    if tau_direction > 0:
        expected = tau_ref + T_c * np.tanh(tau_ref / tau_direction)
        np.testing.assert_allclose(hydraulic[settled], expected, rtol=BREAKAWAY_REL_TOL)
        assert abs(expected) > T_c, "the joint breaks away"
    else:  # at most the demand (inside the 'no torque' band even nothing): the seal holds the joint
        assert np.all(np.abs(hydraulic[settled]) <= abs(tau_ref) * (1 + BREAKAWAY_REL_TOL))


# ---- IEHA integrator: stable at h = 1 ms and convergent --------------------------------------------

#: Sub-step refinement (10×) and a 4× smaller communication step move the torque by less than 0.1 pct of
#: tau_max rms (measured 0.016 N.m and 0.004 N.m for the default parameters, 1e-3 N.m for the stiff ones).
CONVERGENCE_RMS_FRACTION = 1e-3


def _released_knee_excess(lead: float, demand: float = 5.0, omega: float = -1.2, t_release: float = 0.2) -> float:
    """The knee IEHA (presets) held in storage mode at rest, switched to normal mode with ``demand`` ``lead``
    before the lock releases it, then moved at ``omega`` (the impact's rate jump): the largest |torque − demand|
    over the 10 ms after the release. The energy balance holds throughout."""
    presets = tomllib.loads((Path(__file__).parents[1] / "fmus" / "presets.toml").read_text())["IEHA"]["knee"]
    s = Slave(IEHA_FMU, params={**presets, "tau_direction": 0.1})

    def inputs(k, t):
        if t < t_release - lead - H / 2:
            return {"torque_ref": 0.0, "omega": 0.0, "mode": 1}
        return {"torque_ref": demand, "omega": 0.0 if t < t_release - H / 2 else omega, "mode": 0}

    rec = run(s, H, round((t_release + 0.03) / H), inputs, ["torque", "E_el", "E_mech", "E_loss", "E_stored"])
    s.free()
    assert np.max(np.abs(balance(rec))) < 1e-9 * np.max(np.abs(rec["E_el"]) + rec["E_loss"])
    after = (rec["time"] > t_release + H / 2) & (rec["time"] <= t_release + 0.01 + H / 2)
    return float(np.max(np.abs(rec["torque"][after] - demand)))


def test_ieha_released_from_storage_with_its_distributor_centred_brakes_the_knee():
    """Why the co-simulation arms a locked knee's actuator before it releases the knee (CoSimSettings.unlock_lead):
    left in storage mode until the release, the IEHA meets the knee's post-impact rate with its distributor
    centred (S2, chambers blocked), and the vane compresses the fluid: measured 24.6 N·m for 5 N·m asked
    (excess 19.6 N·m). Switched to normal mode with the demand 5 ms before (the distributor's travel T_31), it
    has opened to the side of the torque: excess 3.3 N·m."""
    demand = 5.0
    blocked, armed = _released_knee_excess(0.0, demand), _released_knee_excess(5e-3, demand)
    assert blocked > 3.0 * demand
    assert armed < 0.25 * blocked


def smooth_demand(t):
    return {"torque_ref": 40.0 + 25.0 * np.sin(2 * np.pi * 1.5 * t), "omega": moving_joint(t)}


def _torque_at_1ms(params: dict, h: float) -> np.ndarray:
    """Torque at the 1 ms grid, inputs piecewise constant on that grid whatever the communication step."""
    n = round(1.0 / h)
    per = round(H / h)
    rec = run(
        Slave(IEHA_FMU, params=params),
        h,
        n,
        lambda k, t: smooth_demand((k // per) * H + H / 2),
        ["torque", "E_el", "E_mech", "E_loss", "E_stored"],
    )
    assert np.max(np.abs(balance(rec))) < 1e-9 * np.max(np.abs(rec["E_el"]) + rec["E_loss"])
    return rec["torque"][::per]


@pytest.mark.parametrize(
    "params", [{}, {"G_dist": 20 * 2.0996310901491784e-10, "G_anticav": 2e-7}], ids=["default", "stiff"]
)
def test_ieha_integrator_converges_under_sub_step_and_step_refinement(params):
    """At h = 1 ms the midpoint sub-steps are stable and accurate: refining the sub-step 10×, or the
    communication step 4×, leaves the torque unchanged. 'stiff' raises the distributor conductance 20× (the
    sub-step follows, h_sub = 2 V_c/(beta G_dist)) and the anti-cavitation conductance 160×, so that valve's
    mode has h_sub·G/C ≈ 100 when it opens: the A-stable midpoint rule still shows no growth."""
    tau_max = 108.0
    s = Slave(IEHA_FMU, params=params)
    (h_sub,) = s.get("h_sub")
    s.free()
    base = _torque_at_1ms(params, H)
    fine_sub = _torque_at_1ms({**params, "h_sub_max": h_sub / 10}, H)
    fine_step = _torque_at_1ms(params, H / 4)
    for other in (fine_sub, fine_step):
        assert np.all(np.isfinite(other))
        rms = np.sqrt(np.mean((other[200:] - base[200:]) ** 2))
        assert rms <= CONVERGENCE_RMS_FRACTION * tau_max


# ---- robustness ------------------------------------------------------------------------------------


@pytest.mark.parametrize("model", FMUS)
def test_ten_seconds_of_random_in_range_inputs_stay_finite(model):
    rng = np.random.default_rng(SEED)
    s = Slave(FMUS[model])
    tau_max, omega_max, th_lo, th_hi = s.get("tau_max", "omega_max", "theta_min", "theta_max")
    n, hold = 10_000, 10
    m = n // hold
    u = {
        "torque_ref": rng.uniform(-tau_max, tau_max, m),
        "omega": rng.uniform(-omega_max, omega_max, m),
        "theta": rng.uniform(th_lo, th_hi, m),
        "mode": rng.integers(0, 2, m),
    }
    outputs = [v.name for v in s.md.modelVariables if v.causality == "output"]
    rec = run(s, H, n, lambda k, t: {name: v[k // hold] for name, v in u.items()}, outputs)
    for name in outputs:
        assert np.all(np.isfinite(rec[name])), name
    assert s.warnings() == [] or all("not met" in w or "i_max" in w for w in s.warnings())
    if model == "IEHA":
        p_relief, p_atm = s.get("p_relief", "p_atm")
        for name in ("p_A", "p_B", "p_1", "p_2"):
            assert np.max(rec[name]) < 1.5 * p_relief, name
            assert np.min(rec[name]) > -5 * p_atm, name  # anti-cavitation valves: no deep suction
        assert np.max(rec["p_acc"]) < s.get("p_relief_acc")[0] * 1.05
    s.free()


@pytest.mark.parametrize("model", FMUS)
@pytest.mark.parametrize(
    "name,value",
    [("torque_ref", 1e6), ("torque_ref", -np.inf), ("omega", 1e3), ("omega", np.nan), ("theta", 10.0), ("mode", 7)],
)
def test_out_of_range_input_is_clamped_with_a_warning(model, name, value):
    s = Slave(FMUS[model])
    lo = {"torque_ref": -s.get("tau_max")[0], "omega": -s.get("omega_max")[0], "theta": s.get("theta_min")[0]}
    hi = {"torque_ref": s.get("tau_max")[0], "omega": s.get("omega_max")[0], "theta": s.get("theta_max")[0]}
    s.set(torque_ref=20.0, omega=1.0)
    s.step(H)
    s.set(**{name: value})
    s.fmu.doStep(s.time, H)  # returns fmi2Warning (fmpy raises only above it)
    s.time += H
    warnings = s.warnings()
    assert len(warnings) == 1 and name in warnings[0] and "clamped" in warnings[0]
    for _ in range(20):  # further violations are not repeated
        s.step(H)
    assert len(s.warnings()) == 1
    outputs = s.get("torque", "E_el", "E_stored", "P_el")
    assert all(np.isfinite(outputs))
    if name in lo and np.isfinite(value) and not np.isnan(value):
        # the clamped run equals a run at the bound
        ref = Slave(FMUS[model])
        ref.set(torque_ref=20.0, omega=1.0)
        ref.step(H)
        ref.set(**{name: hi[name] if value > 0 else lo[name]})
        for _ in range(21):
            ref.step(H)
        assert ref.get("torque", "E_el") == s.get("torque", "E_el")
    s.free()


# ---- electric drive against its closed form --------------------------------------------------------


def test_electric_current_follows_the_first_order_loop_exactly():
    s = Slave(ELECTRIC_FMU)
    K_t, N, eta, tau_i, R = s.get("K_t", "N", "eta_gear", "tau_i", "R")
    h, tau_ref = 1e-4, 50.0
    rec = run(s, h, 100, lambda k, t: {"torque_ref": tau_ref, "omega": 0.0}, ["current", "torque", "E_loss_joule"])
    i_ref = tau_ref / (eta * N * K_t)
    t = rec["time"]
    np.testing.assert_allclose(rec["current"], i_ref * (1 - np.exp(-t / tau_i)), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(rec["torque"], eta * N * K_t * rec["current"], rtol=1e-12)
    joule = R * i_ref**2 * (t - 2 * tau_i * (1 - np.exp(-t / tau_i)) + tau_i / 2 * (1 - np.exp(-2 * t / tau_i)))
    np.testing.assert_allclose(rec["E_loss_joule"], joule, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize(
    "tau_ref,omega", [(60.0, 4.0), (-60.0, 4.0), (60.0, -4.0)], ids=["motoring", "braking", "braking-reverse"]
)
def test_electric_steady_state_meets_the_torque_through_the_gearbox(tau_ref, omega):
    s = Slave(ELECTRIC_FMU, params={"regen": 1})
    K_t, N, eta, R = s.get("K_t", "N", "eta_gear", "R")
    rec = run(s, H, 50, lambda k, t: {"torque_ref": tau_ref, "omega": omega}, ["torque", "current", "voltage", "P_el"])
    assert rec["torque"][-1] == pytest.approx(tau_ref, rel=1e-12)
    i = rec["current"][-1]
    assert rec["voltage"][-1] == pytest.approx(R * i + K_t * N * omega, rel=1e-12)
    assert rec["P_el"][-1] == pytest.approx(rec["voltage"][-1] * i, rel=1e-9)
    motoring = tau_ref * omega > 0
    # the gearbox costs (1 − η) both ways: motoring the motor gives τω/η, braking it receives η·|τω|
    expected_em = tau_ref * omega / eta if motoring else tau_ref * omega * eta
    assert K_t * N * omega * i == pytest.approx(expected_em, rel=1e-12)
