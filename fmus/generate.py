"""Generate an FMU's modelDescription.xml and its C variable header from one variable table, and pack the FMU.

The variable table (``fmus/<model>/variables.toml``) is the single place where a variable's name, type,
causality, unit, default and source are written. This script derives from it, so they cannot drift:

* ``modelDescription.xml`` (FMI 2.0, Model Exchange and Co-Simulation), with UnitDefinitions, the
  ``der(x)`` variables of the continuous states and the ModelStructure;
* ``model_vars.h``: the ``ModelData`` struct read through ``M(x)``, the value-reference enum, the
  offset tables the shared FMI boilerplate (``fmus/src/fmu_common.c``) uses for get/set, the defaults
  and the state/derivative lists.

Usage (stdlib only, run by ``fmus/Makefile``)::

    python generate.py files <model_dir> <stage_dir>   # writes <stage_dir>/modelDescription.xml, sources/model_vars.h
    python generate.py pack <stage_dir> <out.fmu>      # zips the staged FMU deterministically
    python generate.py doc <model_dir>                 # prints the variable table as Markdown
    python generate.py readme                          # refreshes the generated tables in fmus/README.md
"""

from __future__ import annotations

import hashlib
import sys
import tomllib
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

#: SI base-unit exponents of every unit a table may use (FMI 2.0 <BaseUnit> attributes).
UNITS: dict[str, dict[str, int]] = {
    "1": {},
    "s": {"s": 1},
    "1/s": {"s": -1},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m3": {"m": 3},
    "m3/s": {"m": 3, "s": -1},
    "m3/rad": {"m": 3, "rad": -1},
    "m3/(s.Pa)": {"kg": -1, "m": 4, "s": 1},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "Pa": {"kg": 1, "m": -1, "s": -2},
    "Pa/s": {"kg": 1, "m": -1, "s": -3},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N.m.s": {"kg": 1, "m": 2, "s": -1},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "N.m/A": {"kg": 1, "m": 2, "s": -2, "A": -1},
    "N.m/s": {"kg": 1, "m": 2, "s": -3},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1},
    "1/(N.m)": {"kg": -1, "m": -2, "s": 2},
    "kg.m2": {"kg": 1, "m": 2},
    "J": {"kg": 1, "m": 2, "s": -2},
    "W": {"kg": 1, "m": 2, "s": -3},
    "A": {"A": 1},
    "A/s": {"A": 1, "s": -1},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
    "Ohm": {"kg": 1, "m": 2, "s": -3, "A": -2},
    "H": {"kg": 1, "m": 2, "s": -2, "A": -2},
}

CAUSALITIES = {"input", "output", "parameter", "calculatedParameter", "local"}
DEFAULT_VARIABILITY = {
    "input": "continuous",
    "output": "continuous",
    "parameter": "fixed",
    "calculatedParameter": "fixed",
    "local": "continuous",
}
TYPES = {"Real": "double", "Integer": "int"}
#: FMI 2.0 'causality' codes shared with fmu_common.c (CAUS_* macros).
CAUSALITY_CODE = {"parameter": 0, "calculatedParameter": 1, "input": 2, "output": 3, "local": 4}
VARIABILITY_CODE = {"constant": 0, "fixed": 1, "tunable": 2, "discrete": 3, "continuous": 4}


@dataclass(frozen=True)
class Var:
    name: str
    type: str
    causality: str
    variability: str
    start: float | int | None
    unit: str | None
    description: str
    source: str | None
    state: bool
    der_unit: str | None
    min: float | None
    max: float | None
    nominal: float | None = None  # states: scale of the absolute tolerance of ME solvers
    is_derivative_of: str | None = None  # set for the generated der(x) variables

    @property
    def c_name(self) -> str:
        return f"der_{self.is_derivative_of}" if self.is_derivative_of else self.name

    @property
    def initial(self) -> str | None:
        """FMI 2.0 'initial' attribute: exact where a start value is given, calculated otherwise."""
        if self.causality in ("parameter", "input"):
            return None  # default 'exact'
        return "calculated"


class TableError(ValueError):
    pass


def load_table(model_dir: Path) -> tuple[dict, list[Var]]:
    """Read ``variables.toml`` and return (model header, variables incl. generated derivatives), checked."""
    path = model_dir / "variables.toml"
    with path.open("rb") as f:
        data = tomllib.load(f)
    model = data.get("model")
    if not isinstance(model, dict) or "identifier" not in model:
        raise TableError(f"{path}: missing [model] table with an 'identifier'")
    raw = data.get("var", [])
    variables: list[Var] = []
    names: set[str] = set()
    for i, entry in enumerate(raw):
        var = _variable(entry, f"{path}: var #{i + 1} ({entry.get('name', '?')})")
        if var.name in names:
            raise TableError(f"{path}: var #{i + 1} ({var.name}): duplicate name")
        names.add(var.name)
        variables.append(var)
    derivatives = [
        Var(
            name=f"der({v.name})",
            type="Real",
            causality="local",
            variability="continuous",
            start=None,
            unit=v.der_unit,
            description=f"time derivative of {v.name}",
            source=None,
            state=False,
            der_unit=None,
            min=None,
            max=None,
            is_derivative_of=v.name,
        )
        for v in variables
        if v.state
    ]
    return model, variables + derivatives


#: The keys a ``[[var]]`` entry may have.
VAR_KEYS = frozenset(
    {
        "name",
        "type",
        "causality",
        "variability",
        "start",
        "unit",
        "description",
        "source",
        "state",
        "der_unit",
        "min",
        "max",
        "nominal",
    }
)


def _variable(entry: dict, where: str) -> Var:
    """One ``[[var]]`` entry of the table, checked (the message starts with ``where``)."""
    unknown = set(entry) - VAR_KEYS
    if unknown:
        raise TableError(f"{where}: unknown keys {sorted(unknown)}")
    name = entry["name"]
    if not name.isidentifier():
        raise TableError(f"{where}: name must be a C identifier")
    vtype = entry.get("type", "Real")
    if vtype not in TYPES:
        raise TableError(f"{where}: type must be one of {sorted(TYPES)}")
    causality = entry["causality"]
    if causality not in CAUSALITIES:
        raise TableError(f"{where}: causality must be one of {sorted(CAUSALITIES)}")
    variability = entry.get("variability", DEFAULT_VARIABILITY[causality])
    if vtype == "Integer" and variability == "continuous":
        variability = "discrete"
    unit = entry.get("unit")
    if vtype == "Real" and unit is None:
        raise TableError(f'{where}: every Real needs a unit (use "1" for dimensionless)')
    if unit is not None and unit not in UNITS:
        raise TableError(f"{where}: unit {unit!r} is not in generate.UNITS")
    _check_start_and_source(entry, causality, where)
    state = bool(entry.get("state", False))
    der_unit = entry.get("der_unit")
    if state and (vtype != "Real" or der_unit not in UNITS):
        raise TableError(f"{where}: a state must be Real and give a der_unit from generate.UNITS")
    nominal = entry.get("nominal")
    if state and not (isinstance(nominal, float | int) and nominal > 0):
        raise TableError(f"{where}: a state needs a positive 'nominal' (its typical magnitude)")
    return Var(
        name=name,
        type=vtype,
        causality=causality,
        variability=variability,
        start=entry.get("start"),
        unit=unit,
        description=entry.get("description", ""),
        source=entry.get("source"),
        state=state,
        der_unit=der_unit,
        min=entry.get("min"),
        max=entry.get("max"),
        nominal=nominal,
    )


def _check_start_and_source(entry: dict, causality: str, where: str) -> None:
    """Parameters and inputs have a start value, nothing else does; every parameter names its source."""
    start = entry.get("start")
    if causality in ("parameter", "input") and start is None:
        raise TableError(f"{where}: parameters and inputs need a start value")
    if causality not in ("parameter", "input") and start is not None:
        raise TableError(f"{where}: only parameters and inputs take a start value (others are calculated)")
    if causality == "parameter" and not entry.get("source"):
        raise TableError(f"{where}: every parameter needs a 'source' (where its default comes from)")


def guid(model: dict, variables: list[Var]) -> str:
    """A GUID that changes whenever the interface changes (hash of the table content)."""
    digest = hashlib.sha256(repr((sorted(model.items()), variables)).encode()).hexdigest()
    return "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, "hydroid-fmu:" + digest)) + "}"


def _fmt(value: float | int) -> str:
    return repr(int(value)) if isinstance(value, bool | int) else repr(float(value))


def _scalar_variable(i: int, v: Var, index: dict[str, int]) -> list[str]:
    """The ``<ScalarVariable>`` element of variable ``v`` (value reference ``i``; ``index``: 1-based, by name)."""
    attrs = [
        f'name="{v.name}"',
        f'valueReference="{i}"',
        f"description={quoteattr(v.description)}",
        f'causality="{v.causality}"',
        f'variability="{v.variability}"',
    ]
    if v.initial:
        attrs.append(f'initial="{v.initial}"')
    inner = []
    if v.unit:
        inner.append(f'unit="{v.unit}"')
    if v.min is not None:
        inner.append(f'min="{_fmt(v.min)}"')
    if v.max is not None:
        inner.append(f'max="{_fmt(v.max)}"')
    if v.nominal is not None:
        inner.append(f'nominal="{_fmt(float(v.nominal))}"')
    if v.start is not None:
        inner.append(f'start="{_fmt(v.start)}"')
    if v.is_derivative_of:
        inner.append(f'derivative="{index[v.is_derivative_of]}"')
    return [
        f"    <!-- index {i + 1} -->",
        f"    <ScalarVariable {' '.join(attrs)}>",
        f"      <{v.type} {' '.join(inner)}/>",
        "    </ScalarVariable>",
    ]


def model_description(model: dict, variables: list[Var], sources: list[str]) -> str:
    """The FMI 2.0 ``modelDescription.xml`` of the table: interfaces, units, variables, model structure."""
    ident = model["identifier"]
    index = {v.name: i + 1 for i, v in enumerate(variables)}
    used_units = sorted({v.unit for v in variables if v.unit})
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        "<fmiModelDescription",
        '  fmiVersion="2.0"',
        f"  modelName={quoteattr(model.get('name', ident))}",
        f'  guid="{guid(model, variables)}"',
        f"  description={quoteattr(model.get('description', ''))}",
        '  generationTool="hydroid fmus/generate.py"',
        '  variableNamingConvention="structured"',
        f'  numberOfEventIndicators="{int(model.get("event_indicators", 0))}">',
    ]
    src = "".join(f'<File name="{s}"/>' for s in sources)
    lines += [
        f'  <ModelExchange modelIdentifier="{ident}" canGetAndSetFMUstate="true" canSerializeFMUstate="true"'
        f' canNotUseMemoryManagementFunctions="true">',
        f"    <SourceFiles>{src}</SourceFiles>",
        "  </ModelExchange>",
        f'  <CoSimulation modelIdentifier="{ident}" canHandleVariableCommunicationStepSize="true"'
        f' canGetAndSetFMUstate="true" canSerializeFMUstate="true" canNotUseMemoryManagementFunctions="true">',
        f"    <SourceFiles>{src}</SourceFiles>",
        "  </CoSimulation>",
        "  <UnitDefinitions>",
    ]
    for u in used_units:
        attrs = " ".join(f'{k}="{e}"' for k, e in UNITS[u].items())
        lines.append(f'    <Unit name="{u}"><BaseUnit {attrs}/></Unit>' if attrs else f'    <Unit name="{u}"/>')
    lines += [
        "  </UnitDefinitions>",
        "  <LogCategories>",
        '    <Category name="logEvents" description="mode and distributor changes, initialisation"/>',
        '    <Category name="logStatusWarning" description="clamped inputs, unmet power demand"/>',
        '    <Category name="logStatusError" description="invalid parameters and calls"/>',
        "  </LogCategories>",
        '  <DefaultExperiment startTime="0" stopTime="2" stepSize="0.001"/>',
        "  <ModelVariables>",
    ]
    for i, v in enumerate(variables):
        lines += _scalar_variable(i, v, index)
    lines += ["  </ModelVariables>", "  <ModelStructure>", "    <Outputs>"]
    lines += [f'      <Unknown index="{index[v.name]}"/>' for v in variables if v.causality == "output"]
    lines += ["    </Outputs>", "    <Derivatives>"]
    lines += [f'      <Unknown index="{index[v.name]}"/>' for v in variables if v.is_derivative_of]
    lines += ["    </Derivatives>", "    <InitialUnknowns>"]
    state_names = {v.name for v in variables if v.state}
    initial_unknowns = [
        v
        for v in variables
        if (v.causality == "output" and v.initial == "calculated")
        or v.causality == "calculatedParameter"
        or v.is_derivative_of
        or (v.name in state_names and v.initial == "calculated")
    ]
    lines += [f'      <Unknown index="{index[v.name]}"/>' for v in initial_unknowns]
    lines += ["    </InitialUnknowns>", "  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)


def c_header(model: dict, variables: list[Var]) -> str:
    ident = model["identifier"]
    out = [
        f"/* GENERATED by fmus/generate.py from {model.get('table', 'variables.toml')} -- do not edit. */",
        f"#ifndef MODEL_VARS_{ident.upper()}_H",
        f"#define MODEL_VARS_{ident.upper()}_H",
        "#include <stddef.h>",
        "",
        f'#define MODEL_IDENTIFIER_STRING "{ident}"',
        f'#define MODEL_GUID "{guid(model, variables)}"',
        f"#define MODEL_NZ {int(model.get('event_indicators', 0))}",
        f"#define MODEL_NVARS {len(variables)}",
        "",
        "/* Every variable of the table, read and written in model.c through M(x). */",
        "typedef struct {",
    ]
    for v in variables:
        unit = f" [{v.unit}]" if v.unit else ""
        out.append(f"    {TYPES[v.type]} {v.c_name}; /* {v.causality}{unit}: {v.description[:90]} */")
    out += ["} ModelData;", "", "/* Value references (index in the table, as in modelDescription.xml). */", "enum {"]
    out += [f"    vr_{v.c_name} = {i}," for i, v in enumerate(variables)]
    out += ["};", ""]
    out.append("/* Per value reference: 0 = Real, 1 = Integer; causality and variability codes (fmu_common.h). */")
    out.append(
        "static const unsigned char VAR_TYPE[MODEL_NVARS] = {"
        + ", ".join("0" if v.type == "Real" else "1" for v in variables)
        + "};"
    )
    out.append(
        "static const unsigned char VAR_CAUSALITY[MODEL_NVARS] = {"
        + ", ".join(str(CAUSALITY_CODE[v.causality]) for v in variables)
        + "};"
    )
    out.append(
        "static const unsigned char VAR_VARIABILITY[MODEL_NVARS] = {"
        + ", ".join(str(VARIABILITY_CODE[v.variability]) for v in variables)
        + "};"
    )
    out.append("static const size_t VAR_OFFSET[MODEL_NVARS] = {")
    out += [f"    offsetof(ModelData, {v.c_name})," for v in variables]
    out += ["};", "", "static const char* const VAR_NAME[MODEL_NVARS] = {"]
    out += [f'    "{v.name}",' for v in variables]
    out += ["};", ""]
    states = [v for v in variables if v.state]
    out.append(f"#define MODEL_NX {len(states)}")
    if states:
        out.append(
            "static const size_t STATE_OFFSET[MODEL_NX] = {"
            + ", ".join(f"offsetof(ModelData, {v.c_name})" for v in states)
            + "};"
        )
        out.append(
            "static const size_t DER_OFFSET[MODEL_NX] = {"
            + ", ".join(f"offsetof(ModelData, der_{v.c_name})" for v in states)
            + "};"
        )
        out.append(
            "static const double STATE_NOMINAL[MODEL_NX] = {" + ", ".join(_fmt(float(v.nominal)) for v in states) + "};"
        )
    out += [
        "",
        "/* Start values of parameters and inputs (the table's defaults). */",
        "static inline void model_set_defaults(ModelData* m) {",
    ]
    out.append("    *m = (ModelData){0};")
    for v in variables:
        if v.start is not None:
            out.append(f"    m->{v.c_name} = {_fmt(v.start)};")
    out += ["}", "", "#endif", ""]
    return "\n".join(out)


def write_files(model_dir: Path, stage_dir: Path) -> None:
    model, variables = load_table(model_dir)
    model["table"] = f"{model_dir.name}/variables.toml"
    sources = list(model.get("sources", []))
    (stage_dir / "sources").mkdir(parents=True, exist_ok=True)
    _write_if_changed(stage_dir / "modelDescription.xml", model_description(model, variables, sources))
    _write_if_changed(stage_dir / "sources" / "model_vars.h", c_header(model, variables))
    _write_if_changed(stage_dir / "sources" / "build.sh", build_script(model["identifier"], sources))


def build_script(identifier: str, sources: list[str]) -> str:
    """The command that rebuilds the binary from sources/ alone (the FMI 2.0 headers are included)."""
    return (
        "#!/bin/sh\n"
        f"# Rebuild {identifier}.so from these sources (Linux, gcc): sh build.sh, then put the result in\n"
        "# binaries/linux64/ of the FMU. Generated by hydroid fmus/generate.py.\n"
        'cd "$(dirname "$0")" && \\\n'
        "${CC:-gcc} -O2 -std=c99 -Wall -Wextra -shared -fPIC -fvisibility=hidden -I. \\\n"
        f"    -o {identifier}.so {' '.join(sources)} -lm\n"
    )


def _write_if_changed(path: Path, text: str) -> None:
    """Write text; when the content is unchanged only refresh the time stamp (make then sees it up to date)."""
    if path.exists() and path.read_text() == text:
        path.touch()
    else:
        path.write_text(text)


def pack(stage_dir: Path, out: Path) -> None:
    """Zip the staged FMU with sorted names and a fixed timestamp (identical input → identical file)."""
    tmp = out.with_suffix(".fmu.tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        for path in sorted(p for p in stage_dir.rglob("*") if p.is_file()):
            info = zipfile.ZipInfo(path.relative_to(stage_dir).as_posix(), date_time=(2020, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, path.read_bytes())
    tmp.replace(out)


def doc(model_dir: Path) -> str:
    _, variables = load_table(model_dir)
    rows = ["| name | causality | type | unit | default | description | source |", "|---|---|---|---|---|---|---|"]
    for v in variables:
        if v.is_derivative_of:
            continue
        default = "" if v.start is None else _fmt(v.start)
        cells = [f"`{v.name}`", v.causality, v.type, v.unit or "", default, v.description, v.source or ""]
        rows.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(rows)


README = Path(__file__).with_name("README.md")
README_TABLES = {"ieha": "IEHA", "electric": "ElectricDrive"}


def readme_with_tables(text: str) -> str:
    """fmus/README.md with each block between <!-- BEGIN/END GENERATED: <folder> --> replaced by doc()."""
    for folder in README_TABLES:
        begin, end = f"<!-- BEGIN GENERATED: {folder} -->", f"<!-- END GENERATED: {folder} -->"
        head, rest = text.split(begin, 1)
        _, tail = rest.split(end, 1)
        text = f"{head}{begin}\n{doc(README.parent / folder)}\n{end}{tail}"
    return text


def main(argv: list[str]) -> int:
    if len(argv) == 3 and argv[0] == "files":
        write_files(Path(argv[1]), Path(argv[2]))
    elif len(argv) == 3 and argv[0] == "pack":
        pack(Path(argv[1]), Path(argv[2]))
    elif len(argv) == 2 and argv[0] == "doc":
        print(doc(Path(argv[1])))
    elif argv == ["readme"]:
        README.write_text(readme_with_tables(README.read_text()))
    else:
        print(__doc__, file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
