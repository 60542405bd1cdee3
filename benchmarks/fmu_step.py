"""doStep cost of the actuator FMUs (fmus/build/IEHA.fmu, ElectricDrive.fmu) per instance at h = 1 ms.

Four ways of stepping one Co-Simulation instance, each over `--steps` steps with a moving demand
(torque_ref = 40 + 25 sin(2π 1.5 t) N·m, omega = 3 sin(2π 0.7 t) rad/s), best of `--repeats`:

* fmpy      — the fmpy calling pattern: FMU2Slave.setReal(inputs), doStep, getReal(6 outputs);
* raw       — the same three calls through fmpy's ctypes function pointers with preallocated arrays;
* doStep    — the ctypes fmi2DoStep call alone (inputs fixed);
* C         — a C loop that dlopens the binary and calls set/doStep/get (no Python): the model's own cost.

Method and results: benchmarks/fmu_step.md. Run after `make -C fmus`:

    .venv/bin/python benchmarks/fmu_step.py [--steps 20000] [--repeats 5]
"""

from __future__ import annotations

import argparse
import ctypes
import math
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave, fmi2True

ROOT = Path(__file__).resolve().parents[1]
FMUS = {"IEHA": ROOT / "fmus" / "build" / "IEHA.fmu", "ElectricDrive": ROOT / "fmus" / "build" / "ElectricDrive.fmu"}
OUTPUTS = ["torque", "P_el", "E_el", "E_mech", "E_loss", "E_stored"]
H = 1e-3
#: Goals of issue #3.
GOAL_RATIO = 3.0
GOAL_FMPY_US = 10.0

C_BENCH = r"""
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "fmi2Functions.h"
static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c, fmi2String m, ...) {
    (void)e; (void)n; (void)s; (void)c; (void)m;
}
int main(int argc, char** argv) {
    void* lib = dlopen(argv[1], RTLD_NOW);
    if (!lib) return 2;
    const long steps = atol(argv[3]);
    fmi2InstantiateTYPE* inst_f = (fmi2InstantiateTYPE*)dlsym(lib, "fmi2Instantiate");
    fmi2SetupExperimentTYPE* setup = (fmi2SetupExperimentTYPE*)dlsym(lib, "fmi2SetupExperiment");
    fmi2EnterInitializationModeTYPE* enter =
        (fmi2EnterInitializationModeTYPE*)dlsym(lib, "fmi2EnterInitializationMode");
    fmi2ExitInitializationModeTYPE* leave = (fmi2ExitInitializationModeTYPE*)dlsym(lib, "fmi2ExitInitializationMode");
    fmi2SetRealTYPE* set = (fmi2SetRealTYPE*)dlsym(lib, "fmi2SetReal");
    fmi2GetRealTYPE* get = (fmi2GetRealTYPE*)dlsym(lib, "fmi2GetReal");
    fmi2DoStepTYPE* step = (fmi2DoStepTYPE*)dlsym(lib, "fmi2DoStep");
    fmi2FreeInstanceTYPE* free_f = (fmi2FreeInstanceTYPE*)dlsym(lib, "fmi2FreeInstance");
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = inst_f("bench", fmi2CoSimulation, argv[2], "file:///tmp", &cb, fmi2False, fmi2False);
    setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    enter(c);
    leave(c);
    const fmi2ValueReference in_vr[2] = {0, 1}, out_vr[6] = {4, 5, 6, 7, 8, 9};
    double u[2], y[6], sink = 0.0, t = 0.0;
    struct timespec a, b;
    clock_gettime(CLOCK_MONOTONIC, &a);
    for (long k = 0; k < steps; ++k) {
        u[0] = 40.0 + 25.0 * sin(2 * M_PI * 1.5 * t);
        u[1] = 3.0 * sin(2 * M_PI * 0.7 * t);
        set(c, in_vr, 2, u);
        step(c, t, 1e-3, fmi2True);
        get(c, out_vr, 6, y);
        sink += y[0];
        t += 1e-3;
    }
    clock_gettime(CLOCK_MONOTONIC, &b);
    printf("%.6f %g\n", ((b.tv_sec - a.tv_sec) * 1e9 + (b.tv_nsec - a.tv_nsec)) / 1e3 / steps, sink);
    free_f(c);
    return 0;
}
"""


def demand(k: int) -> tuple[float, float]:
    t = k * H
    return 40.0 + 25.0 * math.sin(2 * math.pi * 1.5 * t), 3.0 * math.sin(2 * math.pi * 0.7 * t)


def new_slave(fmu: Path, workdir: Path) -> tuple[FMU2Slave, object]:
    md = read_model_description(str(fmu))
    unzip = workdir / fmu.stem
    if not unzip.exists():
        extract(str(fmu), str(unzip))
    s = FMU2Slave(
        guid=md.guid, unzipDirectory=str(unzip), modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench"
    )
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    return s, md


def time_fmpy(fmu: Path, workdir: Path, steps: int) -> float:
    s, md = new_slave(fmu, workdir)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    vin, vout = [vr["torque_ref"], vr["omega"]], [vr[o] for o in OUTPUTS]
    inputs = [list(demand(k)) for k in range(steps)]
    t = 0.0
    start = time.perf_counter()
    for k in range(steps):
        s.setReal(vin, inputs[k])
        s.doStep(t, H)
        s.getReal(vout)
        t += H
    elapsed = time.perf_counter() - start
    s.terminate()
    s.freeInstance()
    return elapsed / steps * 1e6


def time_raw(fmu: Path, workdir: Path, steps: int, step_only: bool) -> float:
    s, md = new_slave(fmu, workdir)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    vin = (ctypes.c_uint * 2)(vr["torque_ref"], vr["omega"])
    vout = (ctypes.c_uint * len(OUTPUTS))(*[vr[o] for o in OUTPUTS])
    u = (ctypes.c_double * 2)()
    y = (ctypes.c_double * len(OUTPUTS))()
    inputs = [demand(k) for k in range(steps)]
    set_real, do_step, get_real, comp = s.fmi2SetReal, s.fmi2DoStep, s.fmi2GetReal, s.component
    n_out = len(OUTPUTS)
    t = 0.0
    if step_only:
        u[0], u[1] = inputs[0]
        set_real(comp, vin, 2, u)
        start = time.perf_counter()
        for _ in range(steps):
            do_step(comp, t, H, fmi2True)
            t += H
    else:
        start = time.perf_counter()
        for k in range(steps):
            u[0], u[1] = inputs[k]
            set_real(comp, vin, 2, u)
            do_step(comp, t, H, fmi2True)
            get_real(comp, vout, n_out, y)
            t += H
    elapsed = time.perf_counter() - start
    s.terminate()
    s.freeInstance()
    return elapsed / steps * 1e6


def time_c(fmu: Path, workdir: Path, steps: int) -> float | None:
    gcc = shutil.which("gcc")
    if gcc is None:
        return None
    exe = workdir / "fmu_step_c"
    if not exe.exists():
        src = workdir / "fmu_step_c.c"
        src.write_text(C_BENCH)
        headers = ROOT / "fmus" / "build" / "IEHA" / "sources"
        subprocess.run([gcc, "-O2", f"-I{headers}", "-o", str(exe), str(src), "-ldl", "-lm"], check=True)
    md = read_model_description(str(fmu))
    binary = workdir / fmu.stem / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
    names = [v.name for v in md.modelVariables]
    assert names[:2] == ["torque_ref", "omega"] and names[4:10] == OUTPUTS, "C loop assumes these value references"
    out = subprocess.run([str(exe), str(binary), md.guid, str(steps)], check=True, capture_output=True, text=True)
    return float(out.stdout.split()[0])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    for fmu in FMUS.values():
        if not fmu.is_file():
            print(f"{fmu} missing: run make -C fmus first", file=sys.stderr)
            return 1
    results: dict[str, dict[str, float | None]] = {}
    with tempfile.TemporaryDirectory(prefix="hydroid_bench_") as tmp:
        work = Path(tmp)
        for name, fmu in FMUS.items():
            row = {
                "fmpy": min(time_fmpy(fmu, work, args.steps) for _ in range(args.repeats)),
                "raw": min(time_raw(fmu, work, args.steps, False) for _ in range(args.repeats)),
                "doStep": min(time_raw(fmu, work, args.steps, True) for _ in range(args.repeats)),
            }
            c_times = [time_c(fmu, work, args.steps) for _ in range(args.repeats)]
            row["C"] = None if c_times[0] is None else min(c_times)
            results[name] = row
    cols = ["fmpy", "raw", "doStep", "C"]
    print(f"µs per step, h = 1 ms, best of {args.repeats} × {args.steps} steps")
    print("| FMU | " + " | ".join(cols) + " |")
    print("|---|" + "---:|" * len(cols))
    for name, row in results.items():
        cells = ["n/a" if row[c] is None else f"{row[c]:.2f}" for c in cols]
        print(f"| {name} | " + " | ".join(cells) + " |")
    ratio = {c: results["IEHA"][c] / results["ElectricDrive"][c] for c in cols if results["IEHA"][c] is not None}
    print("| IEHA / ElectricDrive | " + " | ".join(f"{ratio[c]:.1f}×" if c in ratio else "n/a" for c in cols) + " |")
    ieha_fmpy = results["IEHA"]["fmpy"]
    print(
        f"goal IEHA ≤ {GOAL_FMPY_US:g} µs per step through fmpy: {'met' if ieha_fmpy <= GOAL_FMPY_US else 'MISSED'}"
        f" ({ieha_fmpy:.2f} µs)"
    )
    for c in cols:
        if c in ratio:
            print(f"goal IEHA ≤ {GOAL_RATIO:g}× electric ({c}): {'met' if ratio[c] <= GOAL_RATIO else 'missed'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
