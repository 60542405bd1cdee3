"""Both FMUs in two independent FMI masters (fmpy: CS and ME with CVode; libcosim on FMI Library), several
instances in one process, FMU state save/restore, and Model Exchange against Co-Simulation."""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import simulate_fmu

from tests.fmu_harness.driver import ELECTRIC_FMU, IEHA_FMU, Slave, balance, run, unpacked

SEED = 20261213
H = 1e-3
FMUS = {"IEHA": IEHA_FMU, "ElectricDrive": ELECTRIC_FMU}
OUTPUTS = ["torque", "P_el", "E_el", "E_mech", "E_loss", "E_stored"]
#: libcosim and fmpy call the same binary with the same inputs; they differ only in how the step size is
#: formed (libcosim: integer nanoseconds), which moves results at the 1e-14 relative level.
MASTERS_REL_TOL = 1e-9
#: CVode (rtol 1e-6) integrates the energy integrals as separate states: the balance closes to about its
#: tolerance (measured 3e-7 IEHA, 7e-9 electric, relative to the energies handled).
ME_BALANCE_REL_TOL = 1e-5
#: ME (CVode, inputs interpolated linearly) against CS (midpoint sub-steps, inputs held at mid-step over 1 ms):
#: two independent integrators of the same equations. Measured: E_el within 3e-4 (IEHA) and 2e-5, torque rms
#: 0.05 N.m (0.04 pct of tau_max) and 0.11 N.m; the bounds leave a factor 3-10.
ME_CS_ENERGY_REL_TOL = 2e-3
ME_CS_TORQUE_RMS_FRACTION = 0.005


def smooth_inputs(t: np.ndarray, tau_max: float, omega_max: float) -> dict[str, np.ndarray]:
    """A torque demand that stays on one side (no distributor reversal) under a moving joint."""
    return {
        "torque_ref": 0.4 * tau_max + 0.2 * tau_max * np.sin(2 * np.pi * 2.0 * t),
        "omega": 0.3 * omega_max * np.sin(2 * np.pi * 0.7 * t),
    }


def signal_array(t: np.ndarray, columns: dict[str, np.ndarray]) -> np.ndarray:
    dtype = [("time", float)] + [(k, np.int32 if k == "mode" else float) for k in columns]
    sig = np.zeros(len(t), dtype=dtype)
    sig["time"] = t
    for k, v in columns.items():
        sig[k] = v
    return sig


@pytest.mark.parametrize("model", FMUS)
def test_model_exchange_with_cvode_agrees_with_co_simulation(model):
    fmu = FMUS[model]
    s = Slave(fmu)
    tau_max, omega_max = s.get("tau_max", "omega_max")
    s.free()
    stop = 1.0
    t = np.arange(0.0, stop + H / 2, H)
    cols = smooth_inputs(t, tau_max, omega_max / 2)  # omega_max is twice the Table 3.2 speed
    me = simulate_fmu(
        str(fmu),
        fmi_type="ModelExchange",
        solver="CVode",
        relative_tolerance=1e-6,
        input=signal_array(t, cols),
        output_interval=H,
        stop_time=stop,
        output=OUTPUTS,
    )
    scale = np.max(np.abs(me["E_el"]) + np.abs(me["E_mech"]) + me["E_loss"] + np.abs(me["E_stored"]))
    assert np.max(np.abs(balance(me))) <= ME_BALANCE_REL_TOL * scale

    # CS with the inputs held at their mid-step value (the best ZOH of the linear interpolation ME sees)
    mid = {k: np.interp(t[:-1] + H / 2, t, v) for k, v in cols.items()}
    cs = run(Slave(fmu), H, len(t) - 1, lambda k, _t: {k2: v[k] for k2, v in mid.items()}, OUTPUTS)
    me_torque = np.interp(cs["time"], me["time"], me["torque"])
    settled = cs["time"] > 0.2
    rms = np.sqrt(np.mean((me_torque[settled] - cs["torque"][settled]) ** 2))
    assert rms <= ME_CS_TORQUE_RMS_FRACTION * tau_max, f"torque rms difference {rms:.3g} N.m"
    for name in ("E_el", "E_mech"):
        assert me[name][-1] == pytest.approx(cs[name][-1], rel=ME_CS_ENERGY_REL_TOL), name


def test_model_exchange_handles_the_storage_mode_switch():
    """A discrete input change (mode 0 → 1 → 0) in ME: CVode restarts at the time events and the energy
    balance still closes."""
    stop = 1.2
    t = np.arange(0.0, stop + H / 2, H)
    cols = {
        "torque_ref": np.full_like(t, 50.0),
        "omega": np.zeros_like(t),
        "mode": ((t >= 0.4) & (t < 0.8)).astype(np.int32),
    }
    me = simulate_fmu(
        str(IEHA_FMU),
        fmi_type="ModelExchange",
        solver="CVode",
        relative_tolerance=1e-6,
        input=signal_array(t, cols),
        output_interval=H,
        stop_time=stop,
        output=[*OUTPUTS, "E_acc_in", "p_acc"],
    )
    scale = np.max(np.abs(me["E_el"]) + np.abs(me["E_mech"]) + me["E_loss"] + np.abs(me["E_stored"]))
    assert np.max(np.abs(balance(me))) <= ME_BALANCE_REL_TOL * scale
    during = (me["time"] > 0.45) & (me["time"] < 0.8)
    assert np.all(np.diff(me["p_acc"][during]) >= 0.0), "the accumulator charges in storage mode"
    assert me["E_acc_in"][-1] > 0.0


def test_model_exchange_follows_the_distributor_through_torque_reversals():
    """A demand through zero: the passive distributor goes S1 → S2 → S3 and back. In ME its spool target is a
    discrete state switched at state events (p_B − p_A crossing the relay thresholds), so CVode meets no
    sliding mode; ME and CS pass through the same positions at the same times."""
    stop = 1.0
    t = np.arange(0.0, stop + H / 2, H)
    cols = {"torque_ref": 60.0 * np.sin(2 * np.pi * 2.0 * t), "omega": np.sin(2 * np.pi * 0.7 * t)}
    out = ["distributor", "torque"]
    me = simulate_fmu(
        str(IEHA_FMU),
        fmi_type="ModelExchange",
        solver="CVode",
        relative_tolerance=1e-6,
        input=signal_array(t, cols),
        output_interval=H,
        stop_time=stop,
        output=out,
    )
    mid = {k: np.interp(t[:-1] + H / 2, t, v) for k, v in cols.items()}
    cs = run(Slave(IEHA_FMU), H, len(t) - 1, lambda k, _t: {k2: v[k] for k2, v in mid.items()}, out)
    assert {1, 2, 3} <= set(cs["distributor"].astype(int))
    d_me = np.round(np.interp(cs["time"], me["time"], me["distributor"]))
    assert np.mean(d_me == cs["distributor"]) >= 0.99  # measured 0.998: event times differ by < 1 step
    rms = np.sqrt(np.mean((np.interp(cs["time"], me["time"], me["torque"]) - cs["torque"]) ** 2))
    assert rms <= ME_CS_TORQUE_RMS_FRACTION * 108.0


@pytest.mark.parametrize("model", FMUS)
def test_fmpy_co_simulation_runs_with_simulate_fmu(model):
    t = np.arange(0.0, 0.5 + H / 2, H)
    cols = {"torque_ref": 30.0 * np.sin(2 * np.pi * t), "omega": np.cos(2 * np.pi * t)}
    res = simulate_fmu(
        str(FMUS[model]),
        fmi_type="CoSimulation",
        input=signal_array(t, cols),
        output_interval=H,
        stop_time=0.5,
        output=OUTPUTS,
    )
    assert len(res) == len(t)
    assert np.all(np.isfinite(res["torque"]))
    assert abs(balance(res)[-1]) <= 1e-9 * max(1.0, abs(res["E_el"][-1]))


@pytest.mark.parametrize("model", FMUS)
def test_libcosim_runs_the_same_fmu_with_the_same_outputs_as_fmpy(model, tmp_path, monkeypatch):
    libcosimpy = pytest.importorskip("libcosimpy", reason="libcosimpy (PyPI, second FMI master) is not installed")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    del libcosimpy
    monkeypatch.setenv("TMPDIR", str(tmp_path))  # libcosim unpacks into libcosim_* folders there
    log_output_level(CosimLogLevel.ERROR)
    fmu = FMUS[model]
    _, md = unpacked(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    n = 400
    rng = np.random.default_rng(SEED)
    tau = rng.uniform(-80.0, 80.0, n)
    om = rng.uniform(-4.0, 4.0, n)
    mode = (np.arange(n) // 100) % 2  # normal, held, normal, held

    ex = CosimExecution.from_step_size(step_size=round(H * 1e9))
    idx = ex.add_local_slave(CosimLocalSlave(fmu_path=str(fmu), instance_name="actuator"))
    manipulator = CosimManipulator.create_override()
    ex.add_manipulator(manipulator)
    observer = CosimObserver.create_last_value()
    ex.add_observer(observer)
    lc = np.empty((n, len(OUTPUTS)))
    for k in range(n):
        manipulator.slave_real_values(idx, [vr["torque_ref"], vr["omega"]], [tau[k], om[k]])
        manipulator.slave_integer_values(idx, [vr["mode"]], [int(mode[k])])
        assert ex.step()
        lc[k] = observer.last_real_values(idx, [vr[o] for o in OUTPUTS])

    s = Slave(fmu)
    fp = run(s, H, n, lambda k, _t: {"torque_ref": tau[k], "omega": om[k], "mode": mode[k]}, OUTPUTS)
    for j, name in enumerate(OUTPUTS):
        ref = fp[name][1:]
        np.testing.assert_allclose(
            lc[:, j], ref, rtol=MASTERS_REL_TOL, atol=MASTERS_REL_TOL * np.max(np.abs(ref)), err_msg=name
        )


@pytest.mark.parametrize("model", FMUS)
def test_six_instances_in_one_process_stay_independent(model):
    """Six instances stepped interleaved, each with its own inputs, give exactly what each gives alone."""
    fmu = FMUS[model]
    n, k_inst = 300, 6
    rng = np.random.default_rng(SEED)
    tau = rng.uniform(-60.0, 60.0, (k_inst, n))
    om = rng.uniform(-3.0, 3.0, (k_inst, n))
    alone = []
    for i in range(k_inst):
        s = Slave(fmu, name=f"alone{i}")
        alone.append(run(s, H, n, lambda k, _t, i=i: {"torque_ref": tau[i, k], "omega": om[i, k]}, OUTPUTS))
        s.free()
    together = [Slave(fmu, name=f"joint{i}") for i in range(k_inst)]
    rec = np.empty((k_inst, n, len(OUTPUTS)))
    for k in range(n):
        for i, s in enumerate(together):
            s.set(torque_ref=tau[i, k], omega=om[i, k])
            s.step(H)
        for i, s in enumerate(together):
            rec[i, k] = s.get(*OUTPUTS)
    for i in range(k_inst):
        for j, name in enumerate(OUTPUTS):
            np.testing.assert_array_equal(rec[i, :, j], alone[i][name][1:], err_msg=f"instance {i} {name}")
    assert len({tuple(rec[i, -1]) for i in range(k_inst)}) == k_inst, "different inputs, different results"


@pytest.mark.parametrize("model", FMUS)
def test_fmu_state_restore_replays_exactly(model):
    """getFMUstate / setFMUstate (and serialisation) restore every state: the replay is identical."""
    s = Slave(FMUS[model])
    rng = np.random.default_rng(SEED)
    tau, om = rng.uniform(-60, 60, 200), rng.uniform(-3, 3, 200)
    for k in range(100):
        s.set(torque_ref=tau[k], omega=om[k])
        s.step(H)
    state = s.fmu.getFMUstate()
    serialized = s.fmu.serializeFMUstate(state)
    t_saved = s.time

    def tail():
        out = []
        for k in range(100, 200):
            s.set(torque_ref=tau[k], omega=om[k])
            s.step(H)
            out.append(s.get(*OUTPUTS))
        return np.array(out)

    first = tail()
    s.fmu.setFMUstate(state)
    s.time = t_saved
    np.testing.assert_array_equal(tail(), first)
    restored = s.fmu.deSerializeFMUstate(serialized)
    s.fmu.setFMUstate(restored)
    s.time = t_saved
    np.testing.assert_array_equal(tail(), first)
    s.fmu.freeFMUstate(state)
    s.fmu.freeFMUstate(restored)
    s.free()
