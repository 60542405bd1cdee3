"""Per-joint parameter presets of the actuator FMUs, sized from Table 3.2 (writes fmus/presets.toml).

Each rule below is the documented source of a parameter default. The FMUs' variable tables
(``fmus/<model>/variables.toml``) carry the knee values as defaults; ``tests/test_fmu_interface.py``
regenerates this file, diffs it against the committed one and checks the knee defaults.

Usage::

    python fmus/sizing.py            # rewrite fmus/presets.toml
    python fmus/sizing.py --check    # exit 1 if fmus/presets.toml is not what this script writes
"""

from __future__ import annotations

import math
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

#: Table 3.2 (thesis-model.txt; multibody.parameters.JointLimits): Γ_max [N·m], θ̇_max [deg/s], θ range [deg].
#: One entry per physical joint; the FMU of a joint serves both of its roles (stance and swing).
TABLE_3_2 = {
    "ankle": {"torque_max": 157.0, "dtheta_max_deg": 245.0, "theta_deg": (-30.0, 30.0)},
    "knee": {"torque_max": 108.0, "dtheta_max_deg": 401.0, "theta_deg": (-90.0, 90.0)},
    "hip": {"torque_max": 150.0, "dtheta_max_deg": 155.0, "theta_deg": (-90.0, 90.0)},
}

# ---- IEHA design constants (the same for every joint); each is an assumption stated in fmus/README.md
P_RELIEF = 15e6  # Pa, line/chamber relief: a usual rating of compact hydraulics (thesis gives none)
P_DESIGN_FRACTION = 0.8  # Γ_max is reached at 80 pct of the relief pressure (margin for control)
OMEGA_MOTOR = 1000.0  # rad/s, constant motor speed (≈ 9550 rpm, a small brushless motor)
VOLUMETRIC_EFF_PUMP = 0.95  # pump volumetric efficiency at the design pressure and full displacement
ACT_LEAK_FRACTION = 0.001  # actuator internal leakage at the design pressure, fraction of the full-speed flow
PUMP_MARGIN = 1.1  # pump full flow / flow needed at full joint speed (control authority)
V_DEAD = 5e-6  # m3, dead volume per chamber incl. the lumped line volume (5 cm3)
DP_DIST = 3e5  # Pa, drop across a fully open distributor path at full-speed flow
DP_SWITCH = 2e5  # Pa, pilot pressure difference that moves the passive distributor out of S2
CENTRE_FLOW_FRACTION = 0.02  # the centre (S2) passes this fraction of pump flow at 1.5 × DP_SWITCH
DP_RELIEF_OVERRIDE = 1e6  # Pa, relief pressure rise at full-speed flow
DP_ANTICAV = 5e4  # Pa, suction below tank pressure at full-speed flow through an anti-cavitation valve
DRAG_FRACTION = 0.02  # pump idle drag torque, fraction of its torque at full displacement and design pressure
FRICTION_COULOMB_FRACTION = 0.01  # vane seal Coulomb friction, fraction of Γ_max
FRICTION_VISCOUS_FRACTION = 0.005  # vane seal viscous friction at θ̇_max, fraction of Γ_max
P0_ACC = 4e6  # Pa absolute, accumulator gas precharge (Table 3.2 presets)
P_ACC_MAX = 14e6  # Pa gauge, the energy manager charges up to it (below the 15 MPa accumulator relief)
P_ATM = 101325.0  # Pa, tank (ambient) absolute pressure
STORAGE_VOL_EFF = 0.95  # storage pump-motor volumetric efficiency at p_acc_max

# ---- electric drive design constants
V_BUS = 48.0  # V, supply bus
BACK_EMF_FRACTION = 0.8  # back-EMF at N·θ̇_max uses 80 pct of the bus (the rest drives the current)
K_M = 0.09  # N·m/√W, motor constant of a 200-W class brushless motor
L_OVER_R = 3e-4  # s, electrical time constant
GEAR_RATIO = 100.0
ETA_GEAR = 0.8
I_MAX_MARGIN = 1.2
BRAKE_MARGIN = 1.5

PRESETS = Path(__file__).with_name("presets.toml")


def _table_default(name: str) -> float:
    """The default of an IEHA parameter in its variable table (fmus/ieha/variables.toml)."""
    table = tomllib.loads((Path(__file__).parent / "ieha" / "variables.toml").read_text())
    return float(next(v["start"] for v in table["var"] if v["name"] == name))


#: Efficiencies and gas law of the variable table, which the gait sizing converts powers and energies with.
ETA_MOTOR = _table_default("eta_motor")
ETA_HM_PUMP = _table_default("eta_hm_pump")
ETA_HM_STORAGE = _table_default("eta_hm_storage")
N_POLY = _table_default("n_poly")
BETA = _table_default("beta")


def _ieha_rated(gamma: float, dtheta: float, theta: tuple[float, float]) -> dict[str, float]:
    """The IEHA parameters that follow from a rated torque Γ_r (N·m), a rated speed θ̇_r (rad/s) and the joint's
    range: actuator displacement at the design pressure, pump at Ω, valves, leakages, drag and seal friction.

    Every size-dependent parameter is proportional to a displacement (D_a or D_p_max) or to Γ_r, the scaling laws of
    fmus/README.md ("Sizing from a gait"), so the table presets and the gait sizing share this one rule set.
    """
    lo, hi = theta
    p_design = P_DESIGN_FRACTION * P_RELIEF
    D_a = gamma / p_design
    q_max = D_a * dtheta
    D_p_max = PUMP_MARGIN * (1.0 + ACT_LEAK_FRACTION) * q_max / (VOLUMETRIC_EFF_PUMP * OMEGA_MOTOR)
    return {
        "D_a": D_a,
        "V_c": D_a * (hi - lo) / 2.0 + V_DEAD,
        "G_leak_act": ACT_LEAK_FRACTION * q_max / p_design,
        "D_p_max": D_p_max,
        "G_leak_pump": (1.0 - VOLUMETRIC_EFF_PUMP) * D_p_max * OMEGA_MOTOR / p_design,
        "T_drag": DRAG_FRACTION * D_p_max * p_design,
        "G_dist": q_max / DP_DIST,
        "G_centre": CENTRE_FLOW_FRACTION * D_p_max * OMEGA_MOTOR / (1.5 * DP_SWITCH),
        "G_relief": q_max / DP_RELIEF_OVERRIDE,
        "G_anticav": q_max / DP_ANTICAV,
        "G_spool_leak": 1e-4 * q_max / DP_DIST,
        "T_coulomb": FRICTION_COULOMB_FRACTION * gamma,
        "b_visc": FRICTION_VISCOUS_FRACTION * gamma / dtheta,
    }


def _storage_unit(power: float, p0_abs: float, p_acc_max: float) -> dict[str, float]:
    """Storage pump-motor that passes ``power`` (W, ideal) at the accumulator's precharge, its leakage at
    STORAGE_VOL_EFF at ``p_acc_max`` and the accumulator relief's conductance."""
    D_s_max = power / ((p0_abs - P_ATM) * OMEGA_MOTOR)
    return {
        "D_s_max": D_s_max,
        "G_leak_storage": (1.0 - STORAGE_VOL_EFF) * D_s_max * OMEGA_MOTOR / p_acc_max,
        "G_relief_acc": D_s_max * OMEGA_MOTOR / DP_RELIEF_OVERRIDE,
    }


def ieha(joint: str) -> dict[str, float]:
    """IEHA parameters that depend on the joint, sized from Table 3.2 (all others keep the table defaults)."""
    t = TABLE_3_2[joint]
    gamma = t["torque_max"]
    dtheta = math.radians(t["dtheta_max_deg"])
    lo, hi = (math.radians(a) for a in t["theta_deg"])
    p_limit = gamma * dtheta
    return {
        **_ieha_rated(gamma, dtheta, (lo, hi)),
        **_storage_unit(p_limit, P0_ACC, P_ACC_MAX),
        "P_limit": p_limit,
        **_ranges(joint),
    }


def _ranges(joint: str) -> dict[str, float]:
    """The FMU's range of validity: torque clamp Γ_max, speed clamp 2 θ̇_max, angle range (Table 3.2)."""
    t = TABLE_3_2[joint]
    lo, hi = (math.radians(a) for a in t["theta_deg"])
    return {
        "tau_max": t["torque_max"],
        "omega_max": 2.0 * math.radians(t["dtheta_max_deg"]),
        "theta_min": lo,
        "theta_max": hi,
    }


# ---- sizing from a gait (fmus/README.md "Sizing from a gait"); each margin is a stated assumption
TORQUE_MARGIN = 2.0  # rated torque / the gait's peak |Γ|: authority for the tracking controller's corrections
SPEED_MARGIN = 1.5  # rated speed / the gait's peak |θ̇|: the same for the flow
POWER_MARGIN = 1.2  # rated motor power / the power the gait asks of the motor (peak of (6.18) or P_i of (6.20))
ACC_MARGIN = 1.5  # accumulator capacity / the energy it must give back, after the storage path's losses
J_ACT_KNEE = 5e-4  # kg·m², vane rotor inertia of the Table 3.2 knee (the FMU default), scaled by similarity
BREAKAWAY_FRACTION = 0.1  # tau_direction / T_coulomb: the break-away compensation's torque scale (the knee's 0.1 N·m)
BREAKAWAY_MIN_RATIO = 10.0  # break-away compensation only where the smaller role's peak |Γ| ≥ this × T_coulomb
T_BUILD = 0.1  # s, the motor pressurises a chamber's fluid volume V_c to the design pressure within this (the
#                 FMUs' warm-up builds the walk's pressures in about this, cosim.settings.CoSimSettings.warmup)
#: s, the distributor's S2 passage: the spool crosses its S2 band (2 s_band of its stroke of 2) at 2/T_13, in
#: s_band T_13 = 1.5 ms with the variable table's spool (fmus/README.md "Sizing from a gait", side hold)
SIDE_HOLD_TIME = _table_default("s_band") * _table_default("T_13")
SIDE_HOLD_FRACTION = 0.5  # the side hold's band at the gait's peak speed, at most this fraction of the smaller role's
#                           peak |Γ|: the torque error the hold accepts stays inside what the joint must deliver
CTRL_BANDWIDTH = 300.0  # rad/s, torque-loop crossover of a sized joint: 57 deg phase margin with the 1 ms valve and
#                         1 ms carriage lags (90 − 2 atan(0.3) deg)


@dataclass(frozen=True)
class GaitDemand:
    """What one physical joint's gait asks of its IEHA over the two-step cycle (both of its roles).

    Attributes:
        torque: peak |Γ| (N·m); speed: peak |θ̇| (rad/s); power: peak |Γθ̇| (W), the motor power of C_hex (6.18);
        torque_at_peak: |Γ| where |Γθ̇| peaks (N·m), the operating point the motor is rated at;
        motor_power: the constant power the motor must give at the joint (W): ``power`` without storage; with
            storage the P of (6.20) with the storing time scaled by the storage path's round trip
            (:func:`round_trip_efficiency`), so that what the accumulator gives back after its losses covers the
            demand above it;
        stored_energy: what the accumulator must give at the joint, ∫ max(0, |Γθ̇| − motor_power) dt (J); 0 for a
            joint that does not store;
        criterion_power: P_i of (6.20) as the criterion C_s computes it, lossless (W; = ``power`` without storage);
        role_torque: the smaller of the two roles' peak |Γ| (N·m; 0: unknown, no side hold).
    """

    torque: float
    speed: float
    power: float
    torque_at_peak: float
    motor_power: float
    stored_energy: float = 0.0
    criterion_power: float = 0.0
    role_torque: float = 0.0


def breakaway_scale(rated: dict[str, float], demand: GaitDemand) -> float:
    """``tau_direction`` of a sized joint: BREAKAWAY_FRACTION × T_coulomb where the smaller role's peak |Γ| is at least
    BREAKAWAY_MIN_RATIO × T_coulomb, else 0 (friction compensated at the measured ω). Near rest the break-away
    compensation expects the friction along the demand; where the demand is of the order of the seal friction its sign
    is not that of the motion (the swing ankle holds the foot's weight while the foot turns either way), and a wrong
    guess costs 2 T_coulomb."""
    t_c = rated["T_coulomb"]
    return BREAKAWAY_FRACTION * t_c if demand.role_torque >= BREAKAWAY_MIN_RATIO * t_c else 0.0


def side_hold_time(rated: dict[str, float], demand: GaitDemand) -> float:
    """The controller's side hold (fmus/ieha/model.c, ``wanted_side``) of a sized joint: SIDE_HOLD_TIME where the band
    it opens at the gait's peak speed, β D_a² |θ̇| t / V_c (the torque the vane builds in the blocked chambers over an
    S2 passage), is at most SIDE_HOLD_FRACTION of the smaller role's peak |Γ|; else 0 (the swing ankle: its band is
    several times its whole swing demand, and a held side would leave it uncontrolled)."""
    band = BETA * rated["D_a"] ** 2 * demand.speed * SIDE_HOLD_TIME / rated["V_c"]
    return SIDE_HOLD_TIME if band <= SIDE_HOLD_FRACTION * demand.role_torque else 0.0


def round_trip_efficiency() -> float:
    """The storage unit's round trip, accumulator in (pumping) and out (motoring): (η_hm,s η_v,s)². It scales the
    storing time of (6.20): x η_rt T_is = ∫ max(0, |p| − x) dt is the balance with the motor giving x at the joint,
    its shaft's surplus charging at η_hm,s η_v,s and the accumulator's return reaching the shaft at the same."""
    return (ETA_HM_STORAGE * STORAGE_VOL_EFF) ** 2


def forward_efficiency() -> float:
    """Shaft to joint through the pump: η_hm η_v."""
    return ETA_HM_PUMP * VOLUMETRIC_EFF_PUMP


def pressurising_power(rated: dict[str, float]) -> float:
    """The motor's power floor (W, electrical): the power that compresses a chamber's V_c to the design pressure within
    T_BUILD, ½ (V_c/β) p_design² / T_BUILD through the pump's η_hm, plus the idle drag, through the motor's η. A joint
    whose gait asks little power (the locked knee's swing: 0.29 W) must still build the torque its feedback asks when it
    leaves the lock; the chambers' fluid, mostly the dead volume, sets that energy, not the gait."""
    p_design = P_DESIGN_FRACTION * P_RELIEF
    build = 0.5 * rated["V_c"] / BETA * p_design**2 / T_BUILD
    return (build / ETA_HM_PUMP + rated["T_drag"] * OMEGA_MOTOR) / ETA_MOTOR


def electrical_power(rated: dict[str, float], power: float, torque: float) -> float:
    """Motor rating (W, electrical) that gives ``power`` W at the joint at ``torque`` N·m through the sized IEHA
    ``rated``: the chamber pressure carries the torque and the seal friction, the pump's flow the vane's and the
    leakages, the distributor paths drop Q²/G_dist, the pump loses (1/η_hm − 1) and its idle drag T_drag Ω."""
    if power <= 0.0:
        return rated["T_drag"] * OMEGA_MOTOR / ETA_MOTOR
    omega = power / torque
    dp = (torque + rated["T_coulomb"] + rated["b_visc"] * omega) / rated["D_a"]
    flow = rated["D_a"] * omega + (rated["G_leak_act"] + rated["G_leak_pump"] + rated["G_spool_leak"]) * dp
    hydraulic = dp * flow + 2.0 * flow**2 / rated["G_dist"]
    return (hydraulic / ETA_HM_PUMP + rated["T_drag"] * OMEGA_MOTOR) / ETA_MOTOR


def accumulator(energy: float) -> dict[str, float]:
    """Precharge and gas volume of an accumulator that gives ``energy`` J (gauge work ∫ p dV) between its precharge
    and P_ACC_MAX, polytropic with N_POLY. The precharge is the energy-optimal fraction (1/n)^(n/(n−1)) of the
    absolute maximum pressure (the maximum of p0·[(p_max/p0)^((n−1)/n) − 1] over p0); the volume is then linear in
    the energy."""
    n = N_POLY
    p_max = P_ACC_MAX + P_ATM
    p0 = p_max * (1.0 / n) ** (n / (n - 1.0))
    r = (p_max / p0) ** (1.0 / n)  # V0 / (V0 − V_max)
    per_volume = p0 / (n - 1.0) * (r ** (n - 1.0) - 1.0) - P_ATM * (1.0 - 1.0 / r)
    return {"p0_acc": p0, "V0_acc": energy / per_volume}


def accumulator_energy(params: dict[str, float], volume: float) -> float:
    """The gauge energy ∫ p dV (J) of the accumulator ``params`` (``p0_acc``, ``V0_acc``) holding ``volume`` m³ of
    liquid, polytropic with N_POLY: the FMU's E_acc (fmus/ieha/model.c)."""
    n, p0, v0 = N_POLY, params["p0_acc"], params["V0_acc"]
    return p0 * v0 / (n - 1.0) * ((v0 / (v0 - volume)) ** (n - 1.0) - 1.0) - P_ATM * volume


def charged_volume(params: dict[str, float], storing_time: float) -> float:
    """The liquid volume of a sized accumulator after ``storing_time`` s of storage mode from empty: the motor's shaft
    surplus P_limit η_motor − T_drag Ω into it at η_hm,s η_v,s, at most up to P_ACC_MAX (by bisection on the volume).
    It is where the periodic cycle returns the accumulator of the knee that ends its stance."""
    energy = (params["P_limit"] * ETA_MOTOR - params["T_drag"] * OMEGA_MOTOR) * ETA_HM_STORAGE * STORAGE_VOL_EFF
    energy *= storing_time
    v0 = params["V0_acc"]
    full = v0 * (1.0 - (params["p0_acc"] / (P_ACC_MAX + P_ATM)) ** (1.0 / N_POLY))
    lo, hi = 0.0, full
    if accumulator_energy(params, full) <= energy:
        return full
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if accumulator_energy(params, mid) < energy else (lo, mid)
    return lo


def ieha_from_gait(joint: str, demand: GaitDemand) -> dict[str, float]:
    """IEHA parameters of one joint kind sized from its gait (fmus/README.md "Sizing from a gait").

    Rated torque and speed are the gait's peaks times TORQUE_MARGIN and SPEED_MARGIN; D_a, the pump and every
    size-dependent parameter follow from them by the rules of :func:`_ieha_rated`; the motor's ``P_limit`` is the
    electrical power that gives POWER_MARGIN × ``demand.motor_power`` at the joint (:func:`electrical_power`); a
    joint that stores gets an accumulator that gives ACC_MARGIN × ``demand.stored_energy`` at the joint after the
    return path's losses, and a storage unit that passes both the motor's surplus and the deficit at the precharge.
    """
    if (
        min(demand.torque, demand.speed, demand.torque_at_peak) <= 0.0
        or min(demand.motor_power, demand.stored_energy) < 0.0
    ):
        raise ValueError(f"{joint}: a gait demand needs positive peak torque and speed, got {demand}")
    gamma = TORQUE_MARGIN * demand.torque
    dtheta = SPEED_MARGIN * demand.speed
    lo, hi = (math.radians(a) for a in TABLE_3_2[joint]["theta_deg"])
    rated = _ieha_rated(gamma, dtheta, (lo, hi))
    p_limit = electrical_power(rated, POWER_MARGIN * demand.motor_power, demand.torque_at_peak)
    if demand.stored_energy == 0.0:  # a storing joint's accumulator covers what its motor cannot (energy manager)
        p_limit = max(p_limit, pressurising_power(rated))
    params = {
        **rated,
        "P_limit": p_limit,
        "J_act": J_ACT_KNEE * (rated["D_a"] / ieha("knee")["D_a"]) ** (5.0 / 3.0),
        "tau_direction": breakaway_scale(rated, demand),
        "side_hold_time": side_hold_time(rated, demand),
        "ctrl_bandwidth": CTRL_BANDWIDTH,
    }
    if demand.stored_energy > 0.0:
        back = ETA_HM_STORAGE * STORAGE_VOL_EFF * forward_efficiency()  # accumulator → joint
        acc = accumulator(ACC_MARGIN * demand.stored_energy / back)
        surplus = p_limit * ETA_MOTOR - rated["T_drag"] * OMEGA_MOTOR  # shaft power that charges while held
        deficit = max(0.0, demand.power - demand.motor_power) / back
        params |= acc | _storage_unit(max(surplus, deficit), acc["p0_acc"], P_ACC_MAX)
    else:
        params |= _storage_unit(p_limit, P0_ACC, P_ACC_MAX)
    # the torque clamp at what the relief lets D_a give: the controller's bands (its torque-sign dead band, its
    # integration band) are fractions of tau_max, so they scale with the sized joint, not with Table 3.2's
    return {**params, **_ranges(joint), "tau_max": rated["D_a"] * P_RELIEF}


def electric(joint: str) -> dict[str, float]:
    """ElectricDrive parameters that depend on the joint."""
    t = TABLE_3_2[joint]
    gamma = t["torque_max"]
    dtheta = math.radians(t["dtheta_max_deg"])
    lo, hi = (math.radians(a) for a in t["theta_deg"])
    K_t = BACK_EMF_FRACTION * V_BUS / (GEAR_RATIO * dtheta)
    R = (K_t / K_M) ** 2
    return {
        "K_t": K_t,
        "R": R,
        "L": L_OVER_R * R,
        "i_max": I_MAX_MARGIN * gamma / (ETA_GEAR * GEAR_RATIO * K_t),
        "tau_brake_max": BRAKE_MARGIN * gamma,
        "tau_max": gamma,
        "omega_max": 2.0 * dtheta,
        "theta_min": lo,
        "theta_max": hi,
    }


def presets_text() -> str:
    lines = [
        "# Per-joint parameter presets of the actuator FMUs: [<modelIdentifier>.<joint>] tables of FMI parameter",
        "# values; parameters not listed keep the FMU defaults. GENERATED by fmus/sizing.py from Table 3.2 --",
        "# do not edit; change the rules there. The co-simulation reads this file.",
        "",
    ]
    for model, fn in (("IEHA", ieha), ("ElectricDrive", electric)):
        for joint in TABLE_3_2:
            lines.append(f"[{model}.{joint}]")
            lines += [f"{k} = {v!r}" for k, v in fn(joint).items()]
            lines.append("")
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    text = presets_text()
    if argv == ["--check"]:
        if PRESETS.read_text() != text:
            print(f"{PRESETS} is stale: run python fmus/sizing.py", file=sys.stderr)
            return 1
        return 0
    if argv:
        print(__doc__, file=sys.stderr)
        return 2
    PRESETS.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
