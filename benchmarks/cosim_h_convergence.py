"""How a study's walks depend on the communication step h, with the step-mean torque and with the coupling before it:
``python benchmarks/cosim_h_convergence.py STORE CASE@SPEED[,CASE@SPEED...] [--h 1e-3,5e-4,2.5e-4] [--steps 4]
[--actuator NAME] [--old]``.

STORE is a study's result directory (``hydroid study run --out``); each CASE@SPEED names a row of its table, whose
best optimum is walked at every h with the study's own actuators (``[cosim]``; ``--actuator`` puts one at every joint)
and the step-mean torque (``cosim.CoSimSettings.step_mean_torque``; with ``--old`` also the end-of-step torque).
Printed per walk: the status, the electrical energy per metre (a walk that stops has none), the first touchdown and
the coupling residual Σ_j (W_plant − E_mech) over the gross work (``cosim.energy.coupling_table``).
Results: ``cosim/master.py``, "Step-mean torque", and the main README, "Co-simulation".
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("store", help="a study's result directory")
    parser.add_argument("rows", help="CASE@SPEED[,CASE@SPEED...], e.g. A@0.5,C1@0.1")
    parser.add_argument("--h", default="1e-3,5e-4,2.5e-4", help="communication steps (s), comma-separated")
    parser.add_argument("--steps", type=int, default=4)
    parser.add_argument("--actuator", default=None, help="one actuator at every joint (default: the study's)")
    parser.add_argument("--old", action="store_true", help="also walk with the end-of-step torque coupling")
    args = parser.parse_args()

    from cosim import ActuatorSpec, CoSimSettings, run_cosim
    from cosim.energy import coupling_table, joint_mode_table, robot_balance
    from studies.cosim_command import reference_gait
    from studies.study.report import read_manifest, study_table

    spec, records = read_manifest(Path(args.store))
    _, best = study_table(spec, records)
    if args.actuator is not None:
        actuator = ActuatorSpec(args.actuator)
    elif spec.cosim is not None:
        actuator = spec.cosim.actuator_spec()
    else:
        raise SystemExit(f"{args.store}: the study walks no optimum; name an --actuator")
    steps = [float(h) for h in args.h.split(",")]
    couplings = (True, False) if args.old else (True,)
    for row in args.rows.split(","):
        case, speed = row.split("@")
        optimum = best.get((case, float(speed)))
        if optimum is None:
            raise SystemExit(f"{args.store}: no optimum for case {case!r} at {speed} m/s")
        reference = reference_gait(optimum, storage=spec.cases[case].stores_energy)
        for mean in couplings:
            for h in steps:
                settings = CoSimSettings(n_steps=args.steps, h=h, actuator=actuator, step_mean_torque=mean)
                walk = run_cosim(reference, settings)
                per_metre = math.nan
                if walk.completed:
                    per_metre = joint_mode_table(walk.actuator_log, walk.output_names).E_el.sum() / walk.distance_m
                robot = robot_balance(walk.timeseries, walk.events)
                residual = coupling_table(walk.timeseries, walk.actuator_log).residual.sum()
                touchdown = float(walk.events["t"].iloc[0]) if len(walk.events) else math.nan
                print(
                    f"{case} {float(speed):g} m/s  {'step mean' if mean else 'end-of-step'}  h = {h * 1e3:g} ms: "
                    f"{walk.status}, {per_metre:.3f} J/m, first touchdown {touchdown:.5f} s, coupling residual "
                    f"{100 * residual / (robot['W_pos'] - robot['W_neg']):+.3f} %",
                    flush=True,
                )


if __name__ == "__main__":
    main()
