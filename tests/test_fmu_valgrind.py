"""Memory: 10,000 Co-Simulation steps in instantiate/step/free cycles (plus FMU-state copies and Model Exchange
calls) under valgrind, driven by a small C harness (tests/fmu_harness/leakcheck.c) that dlopens the binary."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest
from fmpy import read_model_description

from tests.fmu_harness.driver import ELECTRIC_FMU, IEHA_FMU, ROOT, unpacked

HARNESS = Path(__file__).with_name("fmu_harness") / "leakcheck.c"
FMI_HEADERS = ROOT / "fmus" / "build" / "IEHA" / "sources"  # the FMI 2.0 headers shipped with the sources
CYCLES, STEPS_PER_CYCLE = 2000, 5  # 10,000 steps per FMU
#: valgrind slows the FMU ~50×: the whole run stays within a few seconds per FMU.
VALGRIND_TIMEOUT_S = 120


@pytest.fixture(scope="module")
def harness(tmp_path_factory) -> Path:
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc not installed")
    exe = tmp_path_factory.mktemp("leakcheck") / "leakcheck"
    subprocess.run(
        [gcc, "-g", "-O1", "-Wall", "-Wextra", "-Werror", f"-I{FMI_HEADERS}", "-o", str(exe), str(HARNESS), "-ldl"],
        check=True,
        capture_output=True,
    )
    return exe


@pytest.mark.parametrize("fmu", [IEHA_FMU, ELECTRIC_FMU], ids=["IEHA", "ElectricDrive"])
def test_no_leaks_or_memory_errors_under_valgrind(fmu, harness):
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        pytest.skip("valgrind not installed")
    directory, md = unpacked(fmu)
    names = [v.name for v in md.modelVariables]
    assert names[:4] == ["torque_ref", "omega", "theta", "mode"]  # the harness drives value references 0, 1, 3
    assert all(v.type == "Real" for v in md.modelVariables[4:12])  # and reads 4..11
    nx = len(read_model_description(str(fmu)).derivatives)
    binary = Path(directory) / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
    cmd = [
        valgrind,
        "--leak-check=full",
        "--show-leak-kinds=definite,indirect,possible",
        "--errors-for-leak-kinds=definite,indirect,possible",
        "--error-exitcode=3",
        str(harness),
        str(binary),
        md.guid,
        str(CYCLES),
        str(STEPS_PER_CYCLE),
        str(nx),
        str(md.numberOfEventIndicators),
        *(str(v.valueReference) for v in md.modelVariables if v.name == "sensitivity_delta"),  # its two copies too
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=VALGRIND_TIMEOUT_S)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert f"steps {CYCLES * STEPS_PER_CYCLE}" in proc.stdout
    assert re.search(r"ERROR SUMMARY: 0 errors", proc.stderr)
    assert "All heap blocks were freed -- no leaks are possible" in proc.stderr
