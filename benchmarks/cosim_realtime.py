"""Real-time factor of the co-simulation: 4 walking steps of the gait-2 optimum at h = 1 ms, side by side
with 6 IEHA FMUs (Table 3.2's presets, and sized from the gait: ``sizing="gait"``), 6 electric FMUs, the ideal
actuator, and the Exudyn walk alone (the plant with a tabulated torque law, no master):
``python benchmarks/cosim_realtime.py [--repeat N]``.

Real-time factor = simulated time / wall time of ``run_cosim`` (best of N, set-up included); µs per step =
wall time / communication steps. "loop µs/step" is the walk loop alone: the wall time between the first and the
last progress callback (from t = 0, after the FMUs' instantiation and warm-up, to the last 0.05 s mark) over the
communication steps between them, without the set-up and the assembly of the tables. The FMU coupling cost is
given both ways: a walk that stops early (the IEHA) spreads its fixed set-up over fewer steps.
The timing runs switch the contact checks off and accept any touchdown
(``check_contacts=False``, ``flat_landing_tolerance=0.5``), so that an actuator walks on through a scuff or an
off-flat landing; the status of a normal run (checks on) is printed beside. A timing walk that still stops early
spreads its set-up over fewer steps than the others', so its whole-run figure and its loop figure differ.
Results and method: ``benchmarks/cosim_realtime.md``.
"""

from __future__ import annotations

import argparse
import platform
import time
from typing import Any

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--steps", type=int, default=4)
    args = parser.parse_args()

    from cosim import ActuatorSpec, CoSimSettings, ReferenceGait, run_cosim
    from studies.gait.cases import CaseOptions
    from studies.gait.optimize import OptimizerSettings, optimize_gait

    result = optimize_gait(2, 0.5, CaseOptions(), "torque", OptimizerSettings(starts=2, hops=0, design="perturbed"))
    assert result.ok, result.message
    ref = ReferenceGait.from_trajectory(result.trajectory, result.step_length)
    print(f"machine: {platform.processor() or platform.machine()}, Python {platform.python_version()}")
    print(
        f"gait 2, case A, v = 0.5 m/s, T = {ref.step_time:.4f} s, {args.steps} steps, h = 1 ms, best of {args.repeat}"
    )
    print(f"{'actuator':<22} {'checked':<10} {'sim s':>7} {'wall s':>7} {'RTF':>7} {'µs/step':>8} {'loop µs/step':>13}")

    rows = {}
    cases = (("ideal", "table"), ("electric", "table"), ("ieha", "table"), ("ieha sized", "gait"))
    for name, sizing in (*cases, ("ieha sized, FMI probes", "gait")):
        actuator = ActuatorSpec(name.split()[0])
        _fmi_probes(name.endswith("FMI probes"))
        best = None
        checked = run_cosim(ref, CoSimSettings(n_steps=args.steps, actuator=actuator, sizing=sizing)).status
        marks: list[tuple[float, float]] = []  # (wall, simulated) time at each progress callback
        timing = CoSimSettings(
            n_steps=args.steps,
            actuator=actuator,
            sizing=sizing,
            check_contacts=False,
            flat_landing_tolerance=0.5,
            min_hip_height=0.0,
            progress=lambda t, steps, marks=marks: marks.append((time.perf_counter(), t)),
        )
        loop = np.inf
        for _ in range(args.repeat):
            marks.clear()
            res = run_cosim(ref, timing)
            if best is None or res.wall_time_s < best.wall_time_s:
                best = res
            (w0, t0), (w1, t1) = marks[0], marks[-1]
            loop = min(loop, 1e6 * (w1 - w0) / max(round((t1 - t0) / timing.h), 1))
        sim = best.t_status
        n = len(best.actuator_log)
        rows[name] = (checked, sim, best.wall_time_s, sim / best.wall_time_s, 1e6 * best.wall_time_s / max(n, 1), loop)
        print(
            f"{name:<22} {rows[name][0]:<10} {sim:7.3f} {best.wall_time_s:7.3f} "
            f"{rows[name][3]:7.2f} {rows[name][4]:8.1f} {loop:13.1f}"
        )

    _plant_alone(ref, args.repeat, args.steps)
    ideal = rows["ideal"][4]
    for name in ("electric", "ieha", "ieha sized", "ieha sized, FMI probes"):
        print(
            f"FMU coupling cost per step, {name}: {rows[name][4] / ideal:.2f}× the ideal actuator "
            f"(walk loop alone: {rows[name][5] / rows['ideal'][5]:.2f}×)"
        )


def _fmi_probes(on: bool) -> None:
    """Whether the interface damper takes its probe steps through fmi2SetFMUstate even where the FMU computes them
    itself (cosim.actuators.RATE_SENSITIVITY): the row that measures what the FMU's own probe saves."""
    from cosim import fmu_stepping

    init = getattr(fmu_stepping.FmuBank, "_own_init", fmu_stepping.FmuBank.__init__)
    fmu_stepping.FmuBank._own_init = init  # type: ignore[attr-defined]

    def without_own_probe(self: Any, *args: Any, **kwargs: Any) -> None:
        init(self, *args, **kwargs)
        self.own_probe = [False] * len(self.own_probe)

    fmu_stepping.FmuBank.__init__ = without_own_probe if on else init  # type: ignore[method-assign]


def _plant_alone(ref: Any, repeat: int, steps: int) -> None:
    """The plant alone: simulate_walk with a torque law that only looks up the tabulated feed-forward."""
    from multibody.exudyn_simulation import WalkSettings, simulate_walk

    h = 1e-3
    tau = np.arange(int(ref.step_time / h) + 50) * h
    table = ref.feed_forward(tau + h)

    class Law:
        def __init__(self) -> None:
            self.t0 = 0.0

        def start_phase(self, phase: int, support: str, t: float) -> None:
            self.t0 = t

        def __call__(self, t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
            return table[min(round((t - self.t0) / h), len(table) - 1)]

    best_wall, sim = np.inf, 0.0
    for _ in range(repeat):
        start = time.perf_counter()
        walk = simulate_walk(
            ref.q[0],
            ref.dq[0],
            Law(),
            WalkSettings(n_steps=steps, sampling="step", check_contacts=False, flat_landing_tolerance=0.5),
        )
        wall = time.perf_counter() - start
        if wall < best_wall:
            best_wall, sim, n = wall, walk.t_status, len(walk.samples)
    print(
        f"{'Exudyn walk alone':<22} {walk.status:<10} {sim:7.3f} {best_wall:7.3f} {sim / best_wall:7.2f} "
        f"{1e6 * best_wall / n:8.1f}"
    )


if __name__ == "__main__":
    main()
