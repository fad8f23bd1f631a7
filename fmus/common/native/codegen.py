"""Builder of a native co-simulation FMU, FMI 2.0 or 3.0: the generic C layer (fmu_core.c under
fmi2_layer.c or fmi3_layer.c) over one model.

A model's builder (e.g. fmus/catenary_modal/native/build.py) computes everything in Python and
hands it over as a `NativeModel`: the port table (fmus/common/ports.py, value-reference order),
the ports its build fixes (declared causality="local" variability="constant"), the start values
and ranges of the others (with the rule each range stands for), its step data arrays and its C
files. `build()` then generates

- `config.h`: the variable table of the layer and one C field per non-constant variable
  (`contact[k].force` -> `double contact_force[K]` in CfgReal), which the model's C code uses;
- the step data (stepdata.py): the model's arrays plus the layer's tables (`fmu:start`,
  `fmu:min`, `fmu:max`, `rule:*`, `const:*`, `accept:*`, `foldcase:*`, `guid`), as
  `resources/<file>` or, with `embedded=True`, as a constant array in `sources/stepdata_embedded.c`
  (no file reading, nothing allocated but at instantiation through the importer's callbacks);
- `modelDescription.xml`: variability and initial from ports.fmi_variability / fmi_initial,
  constants, outputs without direct feedthrough (`dependencies=""`), calculated outputs in
  InitialUnknowns, units with their SI base units (ports.base_unit); with `fmi_version=3` the FMI
  3.0 description (model_description_3) and `sources/buildDescription.xml` instead;

and compiles the binaries (fmus/common/compiler.py: linux64 against glibc 2.17 with zig, win64 and
darwin64 cross-compiled with zig; strict warnings are errors; -ffp-contract=off keeps the
arithmetic of a numba kernel).
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import escape

import numpy as np

from ..compiler import GLIBC_TARGET, CompilerError, host_compiler, shipped_compiler, zig_compiler
from ..fmu_build import BuildError
from .. import ports as _ports
from ..ports import OUTPUT_BOUNDS, Port, base_unit, fmi_initial, fmi_variability
from . import stepdata

HERE = Path(__file__).resolve().parent
LAYER_SOURCES = ("fmi2_layer.c", "fmu_core.c", "stepdata.c")
LAYER_HEADERS = ("file_uri.h", "fmu_core.h", "fmu_model.h", "fmu_vars.h", "stepdata.h")
FMI_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
# FMI 3.0 front end over the same core: its sources, headers and platform folders
LAYER_SOURCES_3 = ("fmi3_layer.c", "fmu_core.c", "stepdata.c")
FMI_HEADERS_3 = ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")
PLATFORM_FOLDERS_3 = {"linux64": "x86_64-linux", "win64": "x86_64-windows", "darwin64": "x86_64-darwin"}
EMBEDDED_SOURCE = "stepdata_embedded.c"
# FMI 2.0 platform folder -> (zig target, shared library suffix)
PLATFORMS = {"linux64": (GLIBC_TARGET, ".so"), "win64": ("x86_64-windows-gnu", ".dll"),
             "darwin64": ("x86_64-macos", ".dylib")}
CFLAGS = ["-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-shared"]
UNBOUNDED = float(np.finfo(float).max)


class NativeBuildError(BuildError):
    """A native FMU could not be built; the message says which step failed and why."""


def parameter_values(port_list: list[Port], overrides: dict, fmu: str) -> dict:
    """{name: value} of every parameter port of port_list: its start value, or the override. An
    override that names no parameter port raises NativeBuildError naming it and the known ones;
    fmu names the FMU in that message."""
    parameter_names = [p.name for p in port_list if p.causality == "parameter"]
    for name in overrides:
        if name not in parameter_names:
            raise NativeBuildError(f"override {name!r}: not a parameter of the {fmu} FMU; "
                                   f"known: {', '.join(parameter_names)}")
    return {**{p.name: p.start for p in port_list if p.causality == "parameter"}, **overrides}


@dataclass
class NativeModel:
    """Everything a native FMU is made of, computed in Python (see the module docstring)."""

    identifier: str                    # modelIdentifier and binary name
    description: str
    ports: list[Port]                  # value-reference order
    constants: dict                    # port name -> value fixed by the build
    starts: dict                       # port name -> start value, every other port
    arrays: dict                       # the model's step data
    sources: tuple[Path, ...]          # the model's C files (.c compiled, .h shipped)
    prefix: str                        # of every external C name of the model and the layer
    stepdata_file: str                 # resources/<stepdata_file> in a resource build
    experiment: dict                   # startTime, stopTime, stepSize
    rebuild_hint: str                  # command that rebuilds with another constant: '<hint> NAME=VALUE'
    accept: dict = field(default_factory=dict)   # String constant -> (spellings, case-insensitive)
    limits: dict = field(default_factory=dict)   # parameter/input -> (min, max, rule)
    step_var: str = "step"             # the fixed parameter holding the internal step
    fixed_step: float | None = None    # or the internal step the build fixes (then step_var names what sets it)
    constant_note: str = "[fixed by this native build; to change it: {hint} {name}=VALUE]"
    cflags: tuple[str, ...] = ()       # the model's compiler flags, after CFLAGS (e.g. -O3)


# --- the variable table ----------------------------------------------------------------------

_INDEXED = re.compile(r"^(.*)\[(\d+)\](.*)$")


def c_field(name: str) -> tuple[str, int | None]:
    """(C field, 0-based index or None) of port `name`: contact[2].force -> (contact_force, 1)."""
    m = _INDEXED.match(name)
    base, index = (m.group(1) + m.group(3), int(m.group(2)) - 1) if m else (name, None)
    ident = re.sub(r"[^A-Za-z0-9_]", "_", base)
    if not re.match(r"^[A-Za-z_]", ident):
        ident = "v_" + ident
    return ident, index


# the constants of fmus/common/ports.py that config.h carries as CFG_<NAME> (the models' state checks use them)
PORT_CONSTANTS = ("MAX_SUBSTEPS", "MIN_STEP", "MAX_SPEED", "MAX_CONTACT_FORCE", "MAX_POSITION", "MAX_OFFSET",
                  "MAX_WIRE_HEIGHT", "MAX_WIRE_VELOCITY", "MAX_START_TIME", "MAX_RUN_TIME")


def output_bound(port: Port) -> float | None:
    """|value| a reachable state holds for output `port` (ports.OUTPUT_BOUNDS by the field of its
    name), or None."""
    name = port.name.split(".")[-1] if "]." in port.name else port.name
    return OUTPUT_BOUNDS.get(name) if port.type == "Real" else None


_STRUCTS = {"Real": ("CfgReal", "double", "FMU_REAL"), "Integer": ("CfgInteger", "int32_t", "FMU_INTEGER"),
            "Boolean": ("CfgBoolean", "int32_t", "FMU_BOOLEAN"), "String": (None, None, "FMU_STRING")}
_CAUSALITY = {"input": "FMU_INPUT", "output": "FMU_OUTPUT", "parameter": "FMU_PARAMETER"}


def config_h(model: NativeModel, embedded: bool) -> str:
    fields: dict[str, dict[str, int | None]] = {"Real": {}, "Integer": {}, "Boolean": {}}
    rows = []
    for p in model.ports:
        struct, _, ftype = _STRUCTS[p.type]
        if p.name in model.constants:
            rows.append(f'    {{"{p.name}", {ftype}, FMU_CONSTANT, 0, 0.0}},')
            continue
        if struct is None:
            raise NativeBuildError(f"port {p.name!r}: a String port must be a constant of the build")
        ident, index = c_field(p.name)
        seen = fields[p.type]
        if ident in seen and (seen[ident] is None) != (index is None):
            raise NativeBuildError(f"port {p.name!r}: C field {ident} is both a scalar and an array")
        seen[ident] = max(seen.get(ident) or 0, index + 1) if index is not None else None
        offset = f"offsetof({struct}, {ident})" + (f" + {index} * sizeof({_STRUCTS[p.type][1]})" if index else "")
        reach = output_bound(p) if p.causality == "output" else None
        rows.append(f'    {{"{p.name}", {ftype}, {_CAUSALITY[p.causality]}, {offset}, {reach or 0.0!r}}},')
    step_field, _ = c_field(model.step_var)
    if model.fixed_step is not None:
        if not (np.isfinite(model.fixed_step) and model.fixed_step > 0):
            raise NativeBuildError(f"fixed_step = {model.fixed_step!r} s must be a finite positive number")
        step_lines = [f"#define CFG_FIXED_STEP {float(model.fixed_step)!r}",
                      f'#define CFG_STEP_NAME "{model.step_var} (fixed by this build)"',
                      '#define CFG_STEP_HINT "use a communication step that is a whole number of internal steps"']
    elif step_field not in fields["Real"]:
        raise NativeBuildError(f"step_var {model.step_var!r} is not a Real parameter of the model")
    else:
        step_lines = [f"#define CFG_STEP {step_field}", f'#define CFG_STEP_NAME "`{model.step_var}`"',
                      f'#define CFG_STEP_HINT "set `{model.step_var}` to a divisor of the communication step"']
    out = ["/* Generated by fmus/common/native/codegen.py from the port table (fmus/common/ports.py): the",
           " * variable table of fmu_core.c (value reference = row index) and the fields the model uses. */",
           "#ifndef CATHIL_CONFIG_H", "#define CATHIL_CONFIG_H", "", '#include "fmu_vars.h"', "",
           f"#define CFG_PREFIX(name) {model.prefix}##name",
           f'#define CFG_MODEL_IDENTIFIER "{model.identifier}"',
           f'#define CFG_STEPDATA_FILE "{model.stepdata_file}"',
           f"#define CFG_EMBEDDED {int(embedded)}",
           f'#define CFG_REBUILD_HINT "{model.rebuild_hint}"',
           *step_lines,
           "/* the bounds of fmus/common/ports.py (CFG_MAX_SUBSTEPS: internal steps one doStep may ask for) */",
           *[f"#define CFG_{name} {getattr(_ports, name)!r}" for name in PORT_CONSTANTS],
           "/* the step data format of stepdata.py, which stepdata.c reads */",
           *[f"#define CFG_SD_{name} {value}" for name, value in stepdata.c_constants(n_arrays(model)).items()],
           f"#define CFG_N_VARS {len(model.ports)}", ""]
    for typ in ("Real", "Integer", "Boolean"):
        struct, ctype, _ = _STRUCTS[typ]
        out.append("typedef struct {")
        for ident, length in fields[typ].items():
            out.append(f"    {ctype} {ident}{f'[{length}]' if length else ''};")
        if not fields[typ]:
            out.append("    int32_t none_; /* no variable of this type (C99 has no empty struct) */")
        out.append(f"}} {struct};")
        for ident, length in fields[typ].items():
            if length:
                out.append(f"#define CFG_LEN_{ident} {length}")
        out.append("")
    out += ["#ifdef CFG_DEFINE_TABLE", "static const FmuVar CFG_VARS[CFG_N_VARS] = {", *rows, "};", "#endif", "",
            "#endif", ""]
    return "\n".join(out)


# --- step data -------------------------------------------------------------------------------

def _number(port: Port, value) -> float:
    if port.type == "Boolean":
        return float(bool(value))
    if port.type == "Integer":
        return float(int(value))
    if port.type == "Real":
        return float(value)
    return 0.0


def bounds(port: Port, limit: tuple | None) -> tuple[float, float, str]:
    """(min, max, rule) a native FMU enforces on `port`: the port table's min/max
    (fmus/common/ports.py, the range of every build of the port), narrowed by the model's own
    `limit` (min, max, rule) where that is tighter; the rule names whichever bound applies."""
    lo = -UNBOUNDED if port.min is None else float(port.min)
    hi = UNBOUNDED if port.max is None else float(port.max)
    if limit is None:
        return lo, hi, port.description if (port.min is not None or port.max is not None) else ""
    a, b, rule = float(limit[0]), float(limit[1]), limit[2]
    if a >= lo and b <= hi:
        return a, b, rule
    if a <= lo and b >= hi:
        return lo, hi, port.description
    if max(a, lo) > min(b, hi):
        raise NativeBuildError(f"{port.name}: the model's range [{a}, {b}] and the port table's "
                               f"[{port.min}, {port.max}] do not overlap")
    return max(a, lo), min(b, hi), f"{rule}; and the port's range: {port.description}"


def _range_attrs(model: NativeModel, port: Port) -> str:
    """ min="..." max="..." of a non-constant Real port: the range the FMU enforces (bounds())."""
    if port.type != "Real" or port.name in model.constants or port.causality == "output":
        return ""
    lo, hi, _ = bounds(port, model.limits.get(port.name))
    return (f' min="{lo!r}"' if lo > -UNBOUNDED else "") + (f' max="{hi!r}"' if hi < UNBOUNDED else "")


def n_arrays(model: NativeModel) -> int:
    """The arrays of the build's step data: the model's, the layer's and the GUID (stage_sources)."""
    return len({**model.arrays, **layer_arrays(model), "guid": None})


def layer_arrays(model: NativeModel) -> dict:
    """The generic layer's step data: start values, ranges, rules and String constants."""
    names = {p.name for p in model.ports}
    for name in list(model.constants) + list(model.limits):
        if name not in names:
            raise NativeBuildError(f"{name!r} is not a port of {model.identifier}")
    start, lo, hi = [], [], []
    out: dict = {}
    for p in model.ports:
        if p.name in model.constants:
            value = model.constants[p.name]
            if p.type == "String":
                out[f"const:{p.name}"] = str(value) + "\0"
                spellings, fold = model.accept.get(p.name, ([str(value)], False))
                for sp in spellings:
                    if stepdata.SPELLING_SEPARATOR in sp or "\0" in sp:
                        raise NativeBuildError(f"String constant {p.name} = {sp[:60]!r}: a spelling may not hold "
                                               f"NUL or the unit separator 0x1F")
                out[f"accept:{p.name}"] = stepdata.SPELLING_SEPARATOR.join(spellings) + "\0"
                out[f"foldcase:{p.name}"] = np.int64(fold)
            start.append(_number(p, value))
        else:
            start.append(_number(p, model.starts[p.name]))
        a, b, rule = bounds(p, model.limits.get(p.name))
        if not a <= start[-1] <= b and p.name not in model.constants:
            raise NativeBuildError(f"{p.name} = {start[-1]!r}: the start value is outside its range [{a}, {b}] ({rule})")
        lo.append(float(a))
        hi.append(float(b))
        if rule:
            out[f"rule:{p.name}"] = rule + "\0"
    out.update({"fmu:start": np.array(start), "fmu:min": np.array(lo), "fmu:max": np.array(hi)})
    return out


def embedded_c(blob: bytes, prefix: str) -> str:
    """The step data as a constant array of little-endian 64-bit words (8-byte aligned, in place)."""
    words = np.frombuffer(blob, dtype="<u8")
    lines = ["/* Generated by fmus/common/native/codegen.py: the step data of this build (format in",
             " * fmus/common/native/stepdata.py), compiled in; stepdata.c indexes them in place. */",
             '#include "stepdata.h"', "",
             f"const uint64_t CFG_PREFIX(stepdata)[{len(words)}] = {{"]
    for i in range(0, len(words), 6):
        lines.append("    " + ", ".join(f"0x{int(w):016x}u" for w in words[i:i + 6]) + ",")
    lines += ["};", f"const size_t CFG_PREFIX(stepdata_bytes) = {len(blob)}u;", ""]
    return "\n".join(lines)


# --- model description -----------------------------------------------------------------------

def _fmt(port: Port, value) -> str:
    if port.type == "Real":
        return repr(float(value))
    if port.type == "Integer":
        return str(int(value))
    if port.type == "Boolean":
        return "true" if value else "false"
    # line breaks and tabs as character references: an XML reader normalises literal ones to spaces
    return escape(str(value), {'"': "&quot;", "\n": "&#10;", "\r": "&#13;", "\t": "&#9;"})


def _unit_xml(unit: str) -> str:
    try:
        exps = base_unit(unit)
    except ValueError as e:
        raise NativeBuildError(f"{e} (ports.UNIT_SYMBOLS)") from None
    attrs = " ".join(f'{k}="{e}"' for k, e in exps.items())
    return f'    <Unit name="{escape(unit)}"><BaseUnit {attrs}/></Unit>'


_LOG_CATEGORIES = ['  <LogCategories>',
                   '    <Category name="logStatusError" description="refused calls and model errors"/>',
                   '    <Category name="logStatusWarning" description="warnings"/>',
                   '    <Category name="logAll" description="informative messages (never on the step path)"/>',
                   '  </LogCategories>']


def _units(model: NativeModel, extra: tuple[str, ...] = ()) -> list[str]:
    """<UnitDefinitions> of the units the Real ports use (and `extra`), each with its SI base units."""
    units = []
    for unit in [p.unit for p in model.ports if p.type == "Real" and p.unit] + list(extra):
        if unit not in units:
            units.append(unit)
    return ['  <UnitDefinitions>', *[_unit_xml(u) for u in units], '  </UnitDefinitions>']


def experiment_of(slave) -> dict:
    """The default experiment of a pythonfmu slave class (its `default_experiment`) as NativeModel.experiment:
    a native build runs the experiment of its pythonfmu twin."""
    exp = slave.default_experiment
    return {"startTime": exp.start_time, "stopTime": exp.stop_time, "stepSize": exp.step_size}


def _experiment(model: NativeModel) -> str:
    exp = model.experiment
    return (f'  <DefaultExperiment startTime="{float(exp["startTime"])!r}" stopTime="{float(exp["stopTime"])!r}" '
            f'stepSize="{float(exp["stepSize"])!r}"/>')


def _variable(model: NativeModel, port: Port) -> tuple[str, object, str, str | None]:
    """(causality/variability/initial attributes, start value or None, description, initial) of a
    port in either model description: a constant of the build, or the port's own FMI attributes."""
    if port.name in model.constants:
        note = model.constant_note.format(hint=model.rebuild_hint, name=port.name)
        return 'causality="local" variability="constant"', model.constants[port.name], f"{port.description} {note}", None
    attrs = f'causality="{port.causality}" variability="{fmi_variability(port)}"'
    initial = fmi_initial(port)
    if initial:
        attrs += f' initial="{initial}"'
    start = None if initial == "calculated" else model.starts[port.name]
    return attrs, start, port.description, initial


def model_description(model: NativeModel, guid: str, source_files: list[str]) -> str:
    q = {'"': "&quot;"}
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<fmiModelDescription fmiVersion="2.0" modelName="{model.identifier}" guid="{guid}" '
             f'description="{escape(model.description, q)}" generationTool="catenary-hil native build" '
             'variableNamingConvention="structured" numberOfEventIndicators="0">',
             f'  <CoSimulation modelIdentifier="{model.identifier}" needsExecutionTool="false" '
             'canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0" '
             'canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" '
             'canNotUseMemoryManagementFunctions="false" canGetAndSetFMUstate="true" canSerializeFMUstate="true" '
             'providesDirectionalDerivative="false">',
             '    <SourceFiles>', *[f'      <File name="{f}"/>' for f in source_files], '    </SourceFiles>',
             '  </CoSimulation>', *_units(model), *_LOG_CATEGORIES, _experiment(model), '  <ModelVariables>']
    outputs, initial_unknowns = [], []
    for vr, port in enumerate(model.ports):
        attrs, start, desc, initial = _variable(model, port)
        if port.causality == "output" and port.name not in model.constants:
            outputs.append(vr + 1)
            if initial == "calculated":
                initial_unknowns.append(vr + 1)
        unit = f' unit="{escape(port.unit)}"' if port.type == "Real" and port.unit else ""
        unit += _range_attrs(model, port)
        start_attr = f' start="{_fmt(port, start)}"' if start is not None else ""
        lines += [f'    <ScalarVariable name="{escape(port.name, q)}" valueReference="{vr}" {attrs} '
                  f'description="{escape(desc, q)}">',
                  f'      <{port.type}{unit}{start_attr}/>', '    </ScalarVariable>']
    lines += ['  </ModelVariables>', '  <ModelStructure>', '    <Outputs>']
    # co-simulation without direct feedthrough: an output changes only in a step or at initialisation
    lines += [f'      <Unknown index="{i}" dependencies=""/>' for i in outputs]
    if initial_unknowns:
        lines += ['    </Outputs>', '    <InitialUnknowns>', *[f'      <Unknown index="{i}"/>' for i in initial_unknowns],
                  '    </InitialUnknowns>']
    else:
        lines.append('    </Outputs>')
    lines += ['  </ModelStructure>', '</fmiModelDescription>', '']
    return "\n".join(lines)

_TYPES_3 = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}


def model_description_3(model: NativeModel, token: str) -> str:
    """The FMI 3.0 modelDescription of the same variables (Real -> Float64, Integer -> Int32)."""
    q = {'"': "&quot;"}
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<fmiModelDescription fmiVersion="3.0" modelName="{model.identifier}" instantiationToken="{token}" '
             f'description="{escape(model.description, q)}" generationTool="catenary-hil native build" '
             'variableNamingConvention="structured">',
             f'  <CoSimulation modelIdentifier="{model.identifier}" needsExecutionTool="false" '
             'canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="true" canSerializeFMUState="true" '
             'providesDirectionalDerivatives="false" providesAdjointDerivatives="false" '
             'canHandleVariableCommunicationStepSize="true" maxOutputDerivativeOrder="0" '
             'providesIntermediateUpdate="false" canReturnEarlyAfterIntermediateUpdate="false" '
             'hasEventMode="false" providesEvaluateDiscreteStates="false"/>',
             *_units(model, ("s",)), *_LOG_CATEGORIES, _experiment(model), '  <ModelVariables>',
             # the independent variable, after the ports' value references (fmi3_layer.c: CFG_N_VARS)
             f'    <Float64 name="time" valueReference="{len(model.ports)}" causality="independent" '
             'variability="continuous" unit="s" description="simulation time"/>']
    outputs, initial_unknowns = [], []
    for vr, port in enumerate(model.ports):
        attrs, start, desc, initial = _variable(model, port)
        if port.causality == "output" and port.name not in model.constants:
            outputs.append(vr)
            if initial == "calculated":
                initial_unknowns.append(vr)
        tag = _TYPES_3[port.type]
        unit = f' unit="{escape(port.unit)}"' if port.type == "Real" and port.unit else ""
        unit += _range_attrs(model, port)
        head = f'    <{tag} name="{escape(port.name, q)}" valueReference="{vr}" {attrs}{unit}'
        desc_attr = f' description="{escape(desc, q)}"'
        if start is None:
            lines.append(f"{head}{desc_attr}/>")
        elif port.type == "String":
            lines += [f"{head}{desc_attr}>", f'      <Start value="{_fmt(port, start)}"/>', f"    </{tag}>"]
        else:
            lines.append(f'{head} start="{_fmt(port, start)}"{desc_attr}/>')
    lines += ['  </ModelVariables>', '  <ModelStructure>']
    # co-simulation without direct feedthrough: an output changes only in a step or at initialisation
    lines += [f'    <Output valueReference="{vr}" dependencies=""/>' for vr in outputs]
    lines += [f'    <InitialUnknown valueReference="{vr}"/>' for vr in initial_unknowns]
    lines += ['  </ModelStructure>', '</fmiModelDescription>', '']
    return "\n".join(lines)

def build_description_3(model: NativeModel, c_files: list[str]) -> str:
    """sources/buildDescription.xml of an FMI 3.0 source-code FMU."""
    return "\n".join(['<?xml version="1.0" encoding="UTF-8"?>', '<fmiBuildDescription fmiVersion="3.0">',
                      f'  <BuildConfiguration modelIdentifier="{model.identifier}">',
                      '    <SourceFileSet language="C99">', *[f'      <SourceFile name="{f}"/>' for f in c_files],
                      '    </SourceFileSet>', '    <Library name="m"/>', '  </BuildConfiguration>',
                      '</fmiBuildDescription>', ''])


# --- compilation -----------------------------------------------------------------------------

def fmi_headers_dir() -> Path:
    import fmpy

    return Path(fmpy.__file__).resolve().parent / "c-code"


def compile_commands(src: Path, files: list[str], identifier: str, work: Path, platforms, use_system: bool = False,
                     extra_flags: tuple[str, ...] = ()) -> dict:
    """{platform: (command, output path)} compiling `files` of `src` (fmus.common.compiler): linux64
    with zig against glibc 2.17, else the host compiler (always with use_system); win64 and darwin64
    with zig."""
    cmds = {}
    for plat in platforms:
        target, suffix = PLATFORMS[plat]
        out_dir = work / plat
        out_dir.mkdir(parents=True, exist_ok=True)
        out = out_dir / (identifier + suffix)
        flags = CFLAGS + list(extra_flags) + [f"-I{src}"] + (["-fPIC", "-fvisibility=hidden"] if plat != "win64" else [])
        paths = [str(src / f) for f in files]
        libm = ["-lm"] if plat == "linux64" else []
        try:
            cc = ((host_compiler() if use_system else shipped_compiler(target)) if plat == "linux64"
                  else zig_compiler(target))
        except CompilerError as e:
            raise NativeBuildError(f"cannot build the {plat} binary: {e}") from None
        if cc is None:
            raise NativeBuildError(f"cannot build the {plat} binary: no C compiler for target {target} "
                                   f"(install the 'ziglang' package)")
        cmds[plat] = (cc + flags + paths + ["-o", str(out)] + libm, out)
    return cmds


def compile_all(src: Path, files: list[str], identifier: str, work: Path, platforms, use_system: bool = False,
                extra_flags: tuple[str, ...] = ()) -> dict[str, Path]:
    """Compile for every platform in parallel; {platform: shared library}."""
    cmds = compile_commands(src, files, identifier, work, platforms, use_system, extra_flags)
    procs = {plat: subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, cwd=work / plat)
             for plat, (cmd, _) in cmds.items()}
    errors = []
    for plat, proc in procs.items():
        out, _ = proc.communicate()
        if proc.returncode != 0:
            errors.append(f"{plat}: {' '.join(cmds[plat][0][:6])} ... exited with {proc.returncode}:\n"
                          f"{out.decode(errors='replace')[-4000:]}")
    if errors:
        raise NativeBuildError("compilation failed:\n" + "\n".join(errors))
    return {plat: out for plat, (_, out) in cmds.items()}


# --- the FMU ---------------------------------------------------------------------------------

def _guid(cfg: str, files: list[Path], arrays: dict) -> str:
    """Deterministic: the same sources, variable table and step data give the same FMU identity."""
    h = hashlib.sha256(cfg.encode())
    for f in files:
        h.update(f.read_bytes())
    for name in sorted(arrays):
        h.update(name.encode())
        value = arrays[name]
        h.update(value.encode() if isinstance(value, str) else np.ascontiguousarray(value).tobytes())
    hx = h.hexdigest()
    return "{" + f"{hx[:8]}-{hx[8:12]}-{hx[12:16]}-{hx[16:20]}-{hx[20:32]}" + "}"


def stage_sources(model: NativeModel, src: Path, embedded: bool, fmi_version: int = 2) -> tuple[list[str], str]:
    """Copy the layer, the model and the FMI headers into `src`, write config.h and the step data
    (stepdata_embedded.c when embedded); ([C files to compile], GUID). The step data of a
    resource build are left in src/../<stepdata_file>."""
    cfg = config_h(model, embedded)
    layer_sources = LAYER_SOURCES if fmi_version == 2 else LAYER_SOURCES_3
    layer = [HERE / f for f in layer_sources + LAYER_HEADERS]
    mine = [Path(f) for f in model.sources]
    arrays = {**model.arrays, **layer_arrays(model)}
    guid = _guid(cfg, layer + mine, arrays)
    arrays["guid"] = guid + "\0"
    for f in layer + mine:
        shutil.copy2(f, src / f.name)
    for f in FMI_HEADERS if fmi_version == 2 else FMI_HEADERS_3:
        shutil.copy2(fmi_headers_dir() / f, src / f)
    (src / "config.h").write_text(cfg)
    blob = stepdata.encode(arrays)
    c_files = list(layer_sources) + [f.name for f in mine if f.suffix == ".c"]
    if embedded:
        (src / EMBEDDED_SOURCE).write_text(embedded_c(blob, model.prefix))
        c_files.append(EMBEDDED_SOURCE)
    else:
        (src.parent / model.stepdata_file).write_bytes(blob)
    return c_files, guid


def build(model: NativeModel, out_dir, *, fmu_name: str | None = None, platforms=tuple(PLATFORMS),
          use_system_compiler: bool = False, embedded: bool = False, readme: Path | None = None,
          fmi_version: int = 2) -> Path:
    """Build `<out_dir>/<fmu_name or identifier>.fmu` from `model` as an FMI 2.0 (default) or 3.0
    co-simulation FMU; returns its path. It appears atomically (written elsewhere, then renamed),
    so a reader never sees half an FMU."""
    if fmi_version not in (2, 3):
        raise NativeBuildError(f"fmi_version = {fmi_version!r}: the native layer implements FMI 2.0 and 3.0")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="cathil-native-") as tmp:
        tmp = Path(tmp)
        src = tmp / "sources"
        src.mkdir()
        c_files, guid = stage_sources(model, src, embedded, fmi_version)
        binaries = compile_all(src, c_files, model.identifier, tmp / "binaries", platforms, use_system_compiler,
                               model.cflags)
        if fmi_version == 2:
            md = model_description(model, guid, c_files)
        else:
            md = model_description_3(model, guid)
            (src / "buildDescription.xml").write_text(build_description_3(model, c_files))
        fmu = out_dir / f"{fmu_name or model.identifier}.fmu"
        part = fmu.with_name(f".{fmu.name}.{os.getpid()}.part")
        with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("modelDescription.xml", md)
            for f in sorted(src.iterdir()):
                z.write(f, f"sources/{f.name}")
            for plat, lib in binaries.items():
                folder = plat if fmi_version == 2 else PLATFORM_FOLDERS_3[plat]
                z.write(lib, f"binaries/{folder}/{lib.name}")
            if not embedded:
                z.write(tmp / model.stepdata_file, f"resources/{model.stepdata_file}")
            if readme is not None and Path(readme).is_file():
                z.write(readme, "documentation/README.md")
        os.replace(part, fmu)
    return fmu
