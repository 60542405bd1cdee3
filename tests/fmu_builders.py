"""FMUs for the swap and conformance tests: GearedDC exported with pythonfmu (studies/examples/swap/geared_dc.py), and
copies of the shipped ElectricDrive with one thing broken in its model description or archive."""

from __future__ import annotations

import re
import subprocess
import sys
import zipfile
from collections.abc import Callable
from pathlib import Path

from cosim.actuators import FMU_BUILD

ROOT = Path(__file__).resolve().parents[1]
#: The example of writing an actuator FMU with pythonfmu (README "Swap an actuator").
MODEL = ROOT / "studies" / "examples" / "swap" / "geared_dc.py"
ELECTRIC = FMU_BUILD / "ElectricDrive.fmu"


def pythonfmu_build(out: Path, state: bool = True, behaviour: str = "conforming") -> Path:
    """GearedDC.fmu exported by pythonfmu into ``out`` (with FMU-state support when ``state``); ``behaviour`` selects
    the model's variant (``"error_at"``: doStep returns fmi2Error from t = ERROR_AT on)."""
    out.mkdir(parents=True, exist_ok=True)
    # pythonfmu imports the model's module into the process's interpreter: one module name per variant.
    source = out / "src" / f"geared_dc_{behaviour}.py"
    source.parent.mkdir(exist_ok=True)
    source.write_text(MODEL.read_text().replace('BEHAVIOUR = "conforming"', f"BEHAVIOUR = {behaviour!r}"))
    flags = ["--handle-state", "--serialize-state"] if state else []
    cmd = [sys.executable, "-m", "pythonfmu", "build", "-f", str(source), "-d", str(out), *flags]
    subprocess.run(cmd, check=True, capture_output=True)
    return out / "GearedDC.fmu"


def edited_copy(out: Path, edit_xml: Callable[[str], str] | None = None, drop_binaries: bool = False) -> Path:
    """A copy of ElectricDrive.fmu at ``out`` with ``edit_xml`` applied to its modelDescription.xml, or without its
    ``binaries/`` folder."""
    with zipfile.ZipFile(ELECTRIC) as src, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            if drop_binaries and item.filename.startswith("binaries/"):
                continue
            data = src.read(item.filename)
            if item.filename == "modelDescription.xml" and edit_xml is not None:
                data = edit_xml(data.decode()).encode()
            dst.writestr(item.filename, data)
    return out


def real_mode(xml: str) -> str:
    """The ``mode`` input declared Real instead of Integer."""
    pattern = r'(<ScalarVariable name="mode"[^>]*variability=")discrete("[^>]*>\s*)<Integer([^/]*)/>'
    edited, n = re.subn(pattern, r"\1continuous\2<Real\3/>", xml)
    assert n == 1, "the mode variable was not found"
    return edited


def no_state(xml: str) -> str:
    """canGetAndSetFMUstate (and serialisation) off."""
    return xml.replace('canGetAndSetFMUstate="true"', 'canGetAndSetFMUstate="false"').replace(
        'canSerializeFMUstate="true"', 'canSerializeFMUstate="false"'
    )


BOUNCING_BALL = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="BouncingBall" guid="{1AE5E10D-9521-4DE3-80B9-D0EAAA7D5AF1}"
  numberOfEventIndicators="1">
  <CoSimulation modelIdentifier="BouncingBall" canHandleVariableCommunicationStepSize="true"/>
  <UnitDefinitions><Unit name="m"><BaseUnit m="1"/></Unit><Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit></UnitDefinitions>
  <ModelVariables>
    <ScalarVariable name="time" valueReference="0"
      causality="independent" variability="continuous"><Real/></ScalarVariable>
    <ScalarVariable name="h" valueReference="1"
      causality="output" variability="continuous" initial="exact"><Real start="1" unit="m"/></ScalarVariable>
    <ScalarVariable name="der(h)" valueReference="2"
      causality="local" variability="continuous"><Real derivative="2" unit="m/s"/></ScalarVariable>
    <ScalarVariable name="v" valueReference="3"
      causality="output" variability="continuous" initial="exact"><Real start="0" unit="m/s"/></ScalarVariable>
    <ScalarVariable name="der(v)" valueReference="4"
      causality="local" variability="continuous"><Real derivative="4" unit="m/s2"/></ScalarVariable>
    <ScalarVariable name="g" valueReference="5"
      causality="parameter" variability="fixed" initial="exact"><Real start="-9.81" unit="m/s2"/></ScalarVariable>
    <ScalarVariable name="e" valueReference="6"
      causality="parameter" variability="tunable" initial="exact"><Real start="0.7"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure><Outputs><Unknown index="2"/><Unknown index="4"/></Outputs>
    <Derivatives><Unknown index="3"/><Unknown index="5"/></Derivatives></ModelStructure>
</fmiModelDescription>
"""


def bouncing_ball(out: Path) -> Path:
    """An FMU with the interface of Reference-FMUs' BouncingBall (h, v, g, e) and none of the common one; its binary
    is a placeholder (the static checks refuse it before anything is loaded)."""
    with zipfile.ZipFile(out, "w") as dst:
        dst.writestr("modelDescription.xml", BOUNCING_BALL)
        dst.writestr("binaries/linux64/BouncingBall.so", b"")
    return out


_SHIM = """#include "fmu_common.h"
fmi2Status real_model_do_step(ModelInstance* inst, double h);
fmi2Status model_do_step(ModelInstance* inst, double h) {
    if (inst->time >= FAIL_AT) {
        log_error(inst, "misbehaving drive: doStep fails at t = %g s", inst->time);
        return fmi2Error;
    }
    return real_model_do_step(inst, h);
}
"""


def failing_electric(out: Path, fail_at: float = 0.05) -> Path:
    """ElectricDrive rebuilt with gcc from its own sources around a doStep that returns fmi2Error (and logs why) from
    ``fail_at`` (s) on: a misbehaving C FMU."""
    work = out.parent / f"{out.stem}_build"
    sources = work / "sources"
    sources.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(ELECTRIC) as src:
        for name in src.namelist():
            if name.startswith("sources/") and not name.endswith("/"):
                (work / name).write_bytes(src.read(name))
    (sources / "shim.c").write_text(_SHIM)
    so = work / "ElectricDrive.so"
    flags = ["-std=c99", "-O1", "-fPIC", "-fvisibility=hidden", f"-I{sources}", f"-DFAIL_AT={fail_at!r}"]
    objects = []
    for name, extra in (("model.c", ["-Dmodel_do_step=real_model_do_step"]), ("fmu_common.c", []), ("shim.c", [])):
        obj = work / f"{name}.o"
        subprocess.run(["gcc", *flags, *extra, "-c", str(sources / name), "-o", str(obj)], check=True)
        objects.append(str(obj))
    subprocess.run(["gcc", "-shared", "-o", str(so), *objects, "-lm"], check=True)
    with zipfile.ZipFile(ELECTRIC) as src, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            data = so.read_bytes() if item.filename.endswith("ElectricDrive.so") else src.read(item.filename)
            dst.writestr(item.filename, data)
    return out
