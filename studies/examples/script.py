"""A study as a Python script, to copy: optimise a few cases over a few speeds, walk each optimum with a chosen
actuator, and build a pandas table and a plot of your own.

    .venv/bin/python studies/examples/script.py --out results/script                # gait 2: A, B1-knee, C1
    .venv/bin/python studies/examples/script.py --actuator ieha --cases A C1 --speeds 0.4 0.6
    .venv/bin/python studies/examples/script.py --quick --out /tmp/script             # one local solve each (CI)

It uses the public API only: ``optimize_gait`` and its settings, ``CaseOptions``, ``reference_gait`` (an optimum
as the co-simulation's reference), ``run_cosim`` with an ``ActuatorSpec``, and ``summarise`` (a walk's energy).
A study file and ``hydroid study run`` do the same with resumable units, parallel workers and a full report.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from studies.study.threads import use_single_thread_defaults

use_single_thread_defaults()  # one compute thread: set before numpy and JAX are imported

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from cosim import ActuatorSpec, CoSimSettings, run_cosim  # noqa: E402
from cosim.output import summarise  # noqa: E402
from studies.cosim_command import reference_gait  # noqa: E402
from studies.gait.cases import CaseOptions  # noqa: E402
from studies.gait.optimize import OptimizerSettings, optimize_gait  # noqa: E402


def case_options(label: str) -> CaseOptions:
    """``A``, ``C1``, ... or a spring case with its joint, ``B1-knee``."""
    code, _, joint = label.partition("-")
    return CaseOptions(code, joint=joint or None)


def run(cases: list[str], speeds: list[float], actuator: str, steps: int, settings: OptimizerSettings) -> pd.DataFrame:
    """One row per case and speed: the optimum's criteria and search record, and its walk's measured energy."""
    rows = []
    for label in cases:
        for speed in speeds:
            result = optimize_gait(2, speed, case_options(label), "torque", settings)
            row = {"case": label, "speed": speed, "status": result.status, **result.criteria}
            row.update(step_length=result.step_length, best_reached=result.search.get("best_reached"))
            if result.is_gait:
                walk = run_cosim(reference_gait(result), CoSimSettings(n_steps=steps, actuator=ActuatorSpec(actuator)))
                summary, _joints, _robot = summarise(walk)
                row.update(walk=str(walk.status), walk_energy_per_metre=summary.get("energy_per_metre_J_per_m"))
            rows.append(row)
            print(f"{label} at {speed:g} m/s: {result.status}, walk {row.get('walk', '-')}", flush=True)
    return pd.DataFrame(rows)


def plot(table: pd.DataFrame, path: Path) -> None:
    """C_Γ and the walk's measured energy per metre against speed, one line per case."""
    fig, (left, right) = plt.subplots(1, 2, figsize=(9, 3.5))
    for label, rows in table.groupby("case"):
        left.plot(rows["speed"], rows["torque"], "o-", label=label)
        if "walk_energy_per_metre" in rows:
            right.plot(rows["speed"], rows["walk_energy_per_metre"], "o-", label=label)
    left.set(xlabel="speed (m/s)", ylabel="C_Γ (N²·m·s)", title="criterion")
    right.set(xlabel="speed (m/s)", ylabel="E_el per metre (J/m)", title="walked")
    left.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="+", default=["A", "B1-knee", "C1"])
    parser.add_argument("--speeds", nargs="+", type=float, default=[0.4, 0.6])
    parser.add_argument("--actuator", default="electric", help="ieha, electric, ideal, or the path of an FMU")
    parser.add_argument("--steps", type=int, default=2, help="walking steps of each walk")
    parser.add_argument("--quick", action="store_true", help="one local solve per optimum on a coarse grid")
    parser.add_argument("--out", type=Path, default=Path("results") / "script")
    args = parser.parse_args(argv)
    settings = OptimizerSettings(starts=1, hops=0, n_grid=21) if args.quick else OptimizerSettings()
    table = run(args.cases, args.speeds, args.actuator, args.steps, settings)
    args.out.mkdir(parents=True, exist_ok=True)
    table.to_csv(args.out / "table.csv", index=False)
    plot(table, args.out / "energy.png")
    print(table.to_string(index=False, columns=["case", "speed", "status", "torque", "walk", "walk_energy_per_metre"]))
    print(f"table and figure in {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
