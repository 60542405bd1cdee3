"""Actuator FMUs: standard compliance, the one swappable interface, the variable table as single source,
the presets, parameter validation and the rebuild from the sources shipped inside each FMU."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import tomllib
import zipfile

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from tests.fmu_harness.driver import ELECTRIC_FMU, IEHA_FMU, ROOT, Slave, run

FMUS_DIR = ROOT / "fmus"
sys.path.insert(0, str(FMUS_DIR))
import generate  # noqa: E402  (fmus/ is not a package: its scripts are stdlib-only tools)
import sizing  # noqa: E402

MODELS = {"IEHA": (IEHA_FMU, FMUS_DIR / "ieha"), "ElectricDrive": (ELECTRIC_FMU, FMUS_DIR / "electric")}

#: The swappable interface of issue #3: name → (causality, type, unit).
COMMON_INTERFACE = {
    "torque_ref": ("input", "Real", "N.m"),
    "omega": ("input", "Real", "rad/s"),
    "theta": ("input", "Real", "rad"),
    "mode": ("input", "Integer", None),
    "torque": ("output", "Real", "N.m"),
    "P_el": ("output", "Real", "W"),
    "E_el": ("output", "Real", "J"),
    "E_mech": ("output", "Real", "J"),
    "E_loss": ("output", "Real", "J"),
    "E_stored": ("output", "Real", "J"),
    "E_unmet": ("output", "Real", "J"),
    "limited": ("output", "Integer", None),
    "J_reflected": ("calculatedParameter", "Real", "kg.m2"),
}
IEHA_OUTPUTS = [
    "p_A",
    "p_B",
    "p_acc",
    "eccentricity",
    "x_valve",
    "distributor",
    "E_acc_in",
    "E_acc_out",
    "E_loss_motor",
    "E_loss_pump",
    "E_loss_leak",
    "E_loss_valve",
    "E_loss_relief",
]
ELECTRIC_OUTPUTS = ["current", "voltage", "E_loss_joule", "E_loss_gear"]
#: SI base-unit exponents that the UnitDefinitions must declare for the interface units.
EXPECTED_SI = {
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "rad/s": {"rad": 1, "s": -1},
    "W": {"kg": 1, "m": 2, "s": -3},
    "J": {"kg": 1, "m": 2, "s": -2},
    "Pa": {"kg": 1, "m": -1, "s": -2},
}


@pytest.mark.parametrize("model", MODELS)
def test_fmu_passes_fmpy_validation(model):
    fmu, _ = MODELS[model]
    assert fmu.is_file(), f"{fmu} missing: run make -C fmus"
    assert validate_fmu(str(fmu)) == []


@pytest.mark.parametrize("model", MODELS)
def test_fmu_holds_binary_and_sources_and_both_interfaces(model):
    fmu, _ = MODELS[model]
    names = set(zipfile.ZipFile(fmu).namelist())
    assert f"binaries/linux64/{model}.so" in names
    for src in (
        "fmu_common.c",
        "fmu_common.h",
        "model.c",
        "config.h",
        "model_vars.h",
        "build.sh",
        "fmi2Functions.h",
        "fmi2FunctionTypes.h",
        "fmi2TypesPlatform.h",
    ):
        assert f"sources/{src}" in names
    md = read_model_description(str(fmu))
    assert md.fmiVersion == "2.0"
    assert md.modelExchange.modelIdentifier == model
    assert md.coSimulation.modelIdentifier == model


def test_both_fmus_share_the_swappable_interface():
    for model, (fmu, _) in MODELS.items():
        md = read_model_description(str(fmu))
        by_name = {v.name: v for v in md.modelVariables}
        units = {u.name: u for u in md.unitDefinitions}
        for name, (causality, vtype, unit) in COMMON_INTERFACE.items():
            v = by_name.get(name)
            assert v is not None, f"{model} lacks {name}"
            assert (v.causality, v.type, v.unit) == (causality, vtype, unit), f"{model}.{name}"
        for unit, exponents in EXPECTED_SI.items():
            if unit == "Pa" and model != "IEHA":
                continue
            base = units[unit].baseUnit
            got = {k: getattr(base, k) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad") if getattr(base, k)}
            assert got == exponents, f"{model}: unit {unit}"
        extra = IEHA_OUTPUTS if model == "IEHA" else ELECTRIC_OUTPUTS
        for name in extra:
            assert by_name[name].causality == "output", f"{model}.{name}"
        for v in md.modelVariables:
            if v.type == "Real" and not v.name.startswith("der("):
                assert v.unit is not None, f"{model}.{v.name} has no unit"
            if v.causality == "parameter":
                assert v.start is not None and v.description, f"{model}.{v.name}"


@pytest.mark.parametrize("model", MODELS)
def test_built_fmu_matches_its_variable_table(model, tmp_path):
    """The XML and the C header inside the FMU are exactly what the table generates now, and the header's
    value-reference enum equals the XML's value references (no drift between table, XML and C)."""
    fmu, folder = MODELS[model]
    generate.write_files(folder, tmp_path)
    with zipfile.ZipFile(fmu) as zf:
        assert zf.read("modelDescription.xml").decode() == (tmp_path / "modelDescription.xml").read_text()
        header = zf.read("sources/model_vars.h").decode()
    assert header == (tmp_path / "sources" / "model_vars.h").read_text()
    enum = dict(re.findall(r"^\s+vr_(\w+) = (\d+),$", header, flags=re.M))
    md = read_model_description(str(fmu))
    xml = {v.name.replace("der(", "der_").rstrip(")"): v.valueReference for v in md.modelVariables}
    assert {k: int(v) for k, v in enum.items()} == xml
    _, table = generate.load_table(folder)
    assert [v.name for v in table] == [v.name for v in md.modelVariables]


def test_readme_parameter_tables_are_generated_from_the_variable_tables():
    text = (FMUS_DIR / "README.md").read_text()
    assert generate.readme_with_tables(text) == text, "run python fmus/generate.py readme"


def test_presets_are_generated_by_the_sizing_rules_and_match_the_table_defaults():
    assert sizing.presets_text() == (FMUS_DIR / "presets.toml").read_text(), "run python fmus/sizing.py"
    presets = tomllib.loads((FMUS_DIR / "presets.toml").read_text())
    for model, (_fmu, folder) in MODELS.items():
        _, table = generate.load_table(folder)
        params = {v.name: v for v in table if v.causality == "parameter"}
        assert set(presets[model]) == {"ankle", "knee", "hip"}
        for joint, values in presets[model].items():
            unknown = set(values) - set(params)
            assert not unknown, f"{model}.{joint}: not parameters {unknown}"
        for name, value in presets[model]["knee"].items():
            assert params[name].start == pytest.approx(value, rel=1e-12), f"{model}.{name}: default is the knee"


def test_presets_follow_table_3_2_of_the_biped_model():
    """The sizing script's copy of Table 3.2 equals multibody.parameters.JointLimits, and every preset
    initialises its FMU (so each joint's parameters are valid together)."""
    from multibody.parameters import JointLimits

    lim = JointLimits()
    for i, joint in ((0, "ankle"), (1, "knee"), (2, "hip")):
        t = sizing.TABLE_3_2[joint]
        assert t["torque_max"] == lim.torque_max[i]
        assert np.radians(t["dtheta_max_deg"]) == pytest.approx(lim.dtheta_max[i], rel=1e-12)
        assert np.radians(t["theta_deg"][1]) == pytest.approx(lim.theta_max[i], rel=1e-12)
    presets = tomllib.loads((FMUS_DIR / "presets.toml").read_text())
    for model, (fmu, _) in MODELS.items():
        for joint, values in presets[model].items():
            s = Slave(fmu, name=f"{model}_{joint}", params=values)
            assert s.errors() == []
            s.free()


INVALID_PARAMETERS = {
    "IEHA": [
        ("V_c", -1e-5),
        ("beta", 0.0),
        ("eta_motor", 1.5),
        ("T_13", 0.0),
        ("V0_acc", -1.0),
        ("p0_acc", 5e4),
        ("s_band", 1.0),
        ("p_acc_max", 20e6),
        ("h_sub_max", 0.0),
        ("theta_max", -2.0),
        ("reuse_in_normal", 2),
    ],
    "ElectricDrive": [("R", -0.1), ("tau_i", 0.0), ("eta_gear", 0.0), ("K_t", 0.0), ("i_max", -1.0), ("regen", 2)],
}


@pytest.mark.parametrize("model,name,value", [(m, n, v) for m, lst in INVALID_PARAMETERS.items() for n, v in lst])
def test_invalid_parameter_fails_initialisation_with_a_message(model, name, value):
    fmu, _ = MODELS[model]
    s = Slave(fmu, params={name: value}, init=False)
    with pytest.raises(FMICallException) as info:
        s.fmu.exitInitializationMode()
    assert info.value.status == 3  # fmi2Error
    assert any(name in m for m in s.errors()), s.messages
    s.fmu.freeInstance()


def test_invalid_tunable_parameter_is_rejected_and_the_old_value_kept():
    s = Slave(IEHA_FMU)
    (before,) = s.get("P_limit")
    with pytest.raises(FMICallException):
        s.set(P_limit=-1.0)
    assert s.get("P_limit") == [before]
    assert any("P_limit" in m for m in s.errors())
    s.set(P_limit=100.0)  # a valid change is accepted while stepping
    s.step(1e-3)
    assert s.get("P_limit") == [100.0]
    with pytest.raises(FMICallException):
        s.set(V_c=1e-5)  # fixed parameters cannot change after initialisation
    s.free()


@pytest.mark.parametrize("model", MODELS)
def test_sources_in_the_fmu_rebuild_an_identical_binary(model, tmp_path):
    """A user can rebuild from sources/ alone (gcc, -Werror): the rebuilt FMU gives the same outputs."""
    fmu, _ = MODELS[model]
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc not installed")
    unzip = tmp_path / "fmu"
    extract(str(fmu), str(unzip))
    src = unzip / "sources"
    cmd = [
        gcc,
        "-O2",
        "-std=c99",
        "-Wall",
        "-Wextra",
        "-Werror",
        "-shared",
        "-fPIC",
        "-fvisibility=hidden",
        "-I.",
        "-o",
        f"{model}.so",
        "fmu_common.c",
        "model.c",
        "-lm",
    ]
    subprocess.run(cmd, cwd=src, check=True, capture_output=True)
    assert f"-o {model}.so fmu_common.c model.c -lm" in (src / "build.sh").read_text()
    rebuilt = tmp_path / "rebuilt.fmu"
    shutil.copy(src / f"{model}.so", unzip / "binaries" / "linux64" / f"{model}.so")
    generate.pack(unzip, rebuilt)
    rng = np.random.default_rng(7)
    tau, om = rng.uniform(-50, 50, 200), rng.uniform(-2, 2, 200)

    def inputs(k, t):
        return {"torque_ref": tau[k], "omega": om[k]}

    outs = ["torque", "E_el", "E_loss", "E_stored"]
    a = run(Slave(fmu), 1e-3, 200, inputs, outs)
    b = run(Slave(rebuilt), 1e-3, 200, inputs, outs)
    for name in outs:
        np.testing.assert_array_equal(a[name], b[name])
