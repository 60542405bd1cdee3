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
P0_ACC = 4e6  # Pa absolute, accumulator gas precharge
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


def ieha(joint: str) -> dict[str, float]:
    """IEHA parameters that depend on the joint (all others keep the table defaults)."""
    t = TABLE_3_2[joint]
    gamma = t["torque_max"]
    dtheta = math.radians(t["dtheta_max_deg"])
    lo, hi = (math.radians(a) for a in t["theta_deg"])
    p_design = P_DESIGN_FRACTION * P_RELIEF
    D_a = gamma / p_design
    q_max = D_a * dtheta
    G_leak_act = ACT_LEAK_FRACTION * q_max / p_design
    D_p_max = PUMP_MARGIN * (1.0 + ACT_LEAK_FRACTION) * q_max / (VOLUMETRIC_EFF_PUMP * OMEGA_MOTOR)
    G_leak_pump = (1.0 - VOLUMETRIC_EFF_PUMP) * D_p_max * OMEGA_MOTOR / p_design
    p_limit = gamma * dtheta
    p_acc_max = 14e6
    D_s_max = p_limit / ((P0_ACC - 101325.0) * OMEGA_MOTOR)
    return {
        "D_a": D_a,
        "V_c": D_a * (hi - lo) / 2.0 + V_DEAD,
        "G_leak_act": G_leak_act,
        "D_p_max": D_p_max,
        "G_leak_pump": G_leak_pump,
        "T_drag": DRAG_FRACTION * D_p_max * p_design,
        "G_dist": q_max / DP_DIST,
        "G_centre": CENTRE_FLOW_FRACTION * D_p_max * OMEGA_MOTOR / (1.5 * DP_SWITCH),
        "G_relief": q_max / DP_RELIEF_OVERRIDE,
        "G_anticav": q_max / DP_ANTICAV,
        "G_spool_leak": 1e-4 * q_max / DP_DIST,
        "T_coulomb": FRICTION_COULOMB_FRACTION * gamma,
        "b_visc": FRICTION_VISCOUS_FRACTION * gamma / dtheta,
        "D_s_max": D_s_max,
        "G_leak_storage": (1.0 - STORAGE_VOL_EFF) * D_s_max * OMEGA_MOTOR / p_acc_max,
        "G_relief_acc": D_s_max * OMEGA_MOTOR / DP_RELIEF_OVERRIDE,
        "P_limit": p_limit,
        "tau_max": gamma,
        "omega_max": 2.0 * dtheta,
        "theta_min": lo,
        "theta_max": hi,
    }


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
