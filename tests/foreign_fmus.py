"""FMUs as another tool would export them, for the port-map tests (tests/test_portmap.py).

- `their_pantograph(units)`: a plain pythonfmu slave (not the project's PortSlave, not
  fmus/common/ports.py) wrapping our lumped pantograph model (fmus/pantograph_lumped/model.py)
  behind other names and units, with its own model description units as a Modelica or Simulink
  export writes them (UnitDefinitions with factor/offset to the SI base unit):

      F_contact          output  kN    contact force on the wire, upward
      head_height        output  mm    head height above the rail
      wire_height        input   mm    contact wire height above the rail (nominal 5300 mm)
      wire_sink_rate     input   mm/s  the wire's velocity, downward positive
      v_train            input   km/h  train speed
      h_int              parameter s   internal step
      extrapolate        parameter     Boolean: move the wire with its velocity over the step
      variant            parameter     String: the preset (our model's 3mass-hs, en50318)

  `units="si"` builds the same slave with SI units and no offset or sign (the same names); the
  test's bad maps use both.
- `renamed_fmi3(fmu, names)`: an FMI 3.0 FMU with its variables renamed in modelDescription.xml
  (the binary works by value reference, so its physics is unchanged).

The slave module gets a unique name (the builder's package cathil_<folder>_<digest>), so it
shares the one pythonfmu interpreter with our pantograph without a clash.
"""

from __future__ import annotations

import shutil
import tempfile
import textwrap
import zipfile
from pathlib import Path

from fmus.common.compiler import host_compiler

ROOT = Path(__file__).resolve().parents[1]
NOMINAL_MM = 5300.0  # their wire height origin: the rail; ours is the nominal contact wire height

_SOURCE = '''
"""A pantograph as another tool exports it: our lumped model behind other names and units."""
import sys
from pathlib import Path

from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Variability
from pythonfmu.variables import Boolean, Real, String

from ..pantograph_lumped.model import pantograph
from ..pantograph_lumped.parameters import preset

Z_SCALE = {z_scale!r}  # their length unit in m
F_SCALE = {f_scale!r}  # their force unit in N
V_SCALE = {v_scale!r}  # their speed unit in m/s
Z0 = {z0!r}  # wire height origin, their unit
SINK = {sink!r}  # -1: velocity downward positive
_REFS = []


class TheirPantograph(Fmi2Slave):
    author = "another tool"
    description = "third-party pantograph export (test)"

    def __init__(self, **kw):
        super().__init__(**kw)
        try:  # pythonfmu 0.7 drops a reference to the module dict per instance: hold one
            name = (Path(kw.get("resources")) / "slavemodule.txt").read_text().splitlines()[0].strip()
            _REFS.append(sys.modules[name].__dict__)
        except (OSError, IndexError, TypeError, KeyError):
            pass
        self.F_contact = 0.0
        self.head_height = Z0
        self.wire_height = Z0
        self.wire_sink_rate = 0.0
        self.v_train = 300.0 / 3.6 / V_SCALE
        self.h_int = 0.5e-3
        self.extrapolate = True
        self.variant = "3mass-hs"
        self.model = None
        out = dict(causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                   initial=Fmi2Initial.calculated)
        self.register_variable(Real("F_contact", description="contact force", **out))
        self.register_variable(Real("head_height", description="head height", **out))
        for n in ("wire_height", "wire_sink_rate", "v_train"):
            self.register_variable(Real(n, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous))
        self.register_variable(Real("h_int", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Boolean("extrapolate", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.fixed))
        self.register_variable(String("variant", causality=Fmi2Causality.parameter,
                                      variability=Fmi2Variability.fixed))

    def _wire(self):
        z = (self.wire_height - Z0) * Z_SCALE
        vz = SINK * self.wire_sink_rate * Z_SCALE
        return [z], [vz]

    def _outputs(self):
        self.F_contact = float(self.model.force[0]) / F_SCALE
        self.head_height = self.model.z_head / Z_SCALE + Z0

    def exit_initialization_mode(self):
        z, _ = self._wire()
        self.model = pantograph(preset(self.variant, n_strips=1, step=self.h_int), z, self.v_train * V_SCALE)
        self._outputs()

    def do_step(self, current_time, step_size):
        n = int(round(step_size / self.h_int))
        z, vz = self._wire()
        self.model.advance(n, z, vz if self.extrapolate else [0.0], self.v_train * V_SCALE)
        self._outputs()
        return True
'''

# (name, unit) of their Real variables, and the unit definitions (kg, m, s exponents, factor, offset)
_UNITS = {"kn": {"F_contact": "kN", "head_height": "mm", "wire_height": "mm", "wire_sink_rate": "mm/s",
                 "v_train": "km/h", "h_int": "s"},
          "si": {"F_contact": "N", "head_height": "m", "wire_height": "m", "wire_sink_rate": "m/s",
                 "v_train": "m/s", "h_int": "s"}}
_DEFS = {"kN": (1, 1, -2, 1000.0), "mm": (0, 1, 0, 1e-3), "mm/s": (0, 1, -1, 1e-3), "km/h": (0, 1, -1, 1 / 3.6),
         "N": (1, 1, -2, 1.0), "m": (0, 1, 0, 1.0), "m/s": (0, 1, -1, 1.0), "s": (0, 0, 1, 1.0)}
_BUILT: dict = {}


def their_pantograph(units: str = "kn", extra_units: dict | None = None) -> Path:
    """The third-party pantograph FMU (built once per test process and units)."""
    key = (units, tuple(sorted((extra_units or {}).items())))
    if key in _BUILT:
        return _BUILT[key]
    from fmus.common.fmu_build import build_fmu

    kn = units == "kn"
    root = Path(tempfile.mkdtemp(prefix="cathil-foreign-"))
    folder = root / f"their_pantograph_{units}"
    folder.mkdir()
    (folder / "fmu.py").write_text(textwrap.dedent(_SOURCE).lstrip().format(
        z_scale=1e-3 if kn else 1.0, f_scale=1e3 if kn else 1.0, v_scale=1 / 3.6 if kn else 1.0,
        z0=NOMINAL_MM if kn else 0.0, sink=-1.0 if kn else 1.0))
    shutil.copytree(ROOT / "fmus" / "pantograph_lumped", root / "pantograph_lumped",
                    ignore=shutil.ignore_patterns("__pycache__"))
    fmu = build_fmu(folder, "TheirPantograph", root / "out", uses=("pantograph_lumped",))
    _with_units(fmu, {**_UNITS[units], **(extra_units or {})})
    _BUILT[key] = fmu
    return fmu


def _rewrite(fmu: Path, edit) -> None:
    """Rewrite modelDescription.xml of an FMU in place (`edit(root)` changes the XML tree)."""
    import xml.etree.ElementTree as ET

    with zipfile.ZipFile(fmu) as z:
        items = {n: z.read(n) for n in z.namelist()}
    root = ET.fromstring(items["modelDescription.xml"])
    edit(root)
    items["modelDescription.xml"] = ET.tostring(root, xml_declaration=True, encoding="UTF-8")
    tmp = fmu.with_suffix(".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        for n, data in items.items():
            z.writestr(n, data)
    tmp.replace(fmu)


def _with_units(fmu: Path, units: dict) -> None:
    import xml.etree.ElementTree as ET

    def edit(root):
        used = []
        for sv in root.iter("ScalarVariable"):
            real = sv.find("Real")
            if real is not None and sv.get("name") in units:
                real.set("unit", units[sv.get("name")])
                used.append(units[sv.get("name")])
        defs = ET.Element("UnitDefinitions")
        for u in dict.fromkeys(used):
            unit = ET.SubElement(defs, "Unit", {"name": u})
            if u not in _DEFS:
                continue  # a unit the test declares without its BaseUnit
            kg, m, s, factor = _DEFS[u]
            ET.SubElement(unit, "BaseUnit", {k: str(e) for k, e in (("kg", kg), ("m", m), ("s", s)) if e}
                          | ({"factor": repr(factor)} if factor != 1.0 else {}))
        pos = next(i for i, c in enumerate(list(root)) if c.tag == "CoSimulation") + 1
        root.insert(pos, defs)
        # the outputs are calculated at initialisation: initial unknowns
        structure = root.find("ModelStructure")
        if structure.find("InitialUnknowns") is None:
            node = ET.SubElement(structure, "InitialUnknowns")
            for i, sv in enumerate(root.find("ModelVariables"), 1):
                if sv.get("causality") == "output":
                    ET.SubElement(node, "Unknown", {"index": str(i)})

    _rewrite(fmu, edit)


def renamed_fmi3(fmu: Path, names: dict[str, str], out: Path) -> Path:
    """A copy of FMI 3.0 FMU `fmu` with variables renamed ({old: new}) in its model description."""
    out = Path(out)
    shutil.copyfile(fmu, out)

    def edit(root):
        for v in root.find("ModelVariables"):
            if v.get("name") in names:
                v.set("name", names[v.get("name")])

    _rewrite(out, edit)
    return out


# --- an FMI 3.0 pantograph in C, written by hand --------------------------------------------------
# The one-mass pantograph of tests/test_orchestrator_doubles.py (spring_pantograph: constant uplift,
# damper to ground, penalty contact, semi-implicit Euler, the wire held over the step), with one strip,
# as a tool would export it: its own names, kN and mm at its ports, its own FMI 3.0 layer.
_C3 = r'''
#include <math.h>
#include <stdlib.h>
#include <string.h>

/* fmi3Boolean is C's bool (_Bool), fmi3Status an int, fmi3ValueReference an unsigned int */
typedef void (*log_fn)(void *env, int status, const char *category, const char *message);
enum { VR_TIME, VR_ZWIRE, VR_VWIRE, VR_FC, VR_ZHEAD, VR_M, VR_FUP, VR_C, VR_K, VR_DT, N_VR };
typedef struct { double v[N_VR]; double z, vz; void *env; log_fn log; } Inst;

static double force_n(const Inst *s) {  /* contact force (N) on the wire at zWire (mm) */
    double f = s->v[VR_K] * (s->z - s->v[VR_ZWIRE] * 1e-3);
    return f > 0.0 ? f : 0.0;
}

static void outputs(Inst *s) {
    s->v[VR_FC] = force_n(s) / 1000.0;
    s->v[VR_ZHEAD] = s->z * 1000.0;
}

const char *fmi3GetVersion(void) { return "3.0"; }
int fmi3SetDebugLogging(void *i, _Bool on, size_t n, const char *const c[]) {
    (void)i; (void)on; (void)n; (void)c; return 0;
}

void *fmi3InstantiateCoSimulation(const char *name, const char *token, const char *res, _Bool visible, _Bool logging,
                                  _Bool event_mode, _Bool early_return, const unsigned *req, size_t n_req, void *env,
                                  log_fn log, void *update) {
    (void)name; (void)res; (void)visible; (void)logging; (void)req; (void)n_req; (void)update;
    if (strcmp(token, "{5f0c5a3e-7d2b-4c55-9a61-3c1e2b7d9f40}") != 0 || event_mode || early_return) return NULL;
    Inst *s = calloc(1, sizeof(Inst));
    if (!s) return NULL;
    s->v[VR_M] = 10.0; s->v[VR_FUP] = 120.0; s->v[VR_C] = 50.0; s->v[VR_K] = 5.0e4; s->v[VR_DT] = 0.5e-3;
    s->env = env; s->log = log;
    return s;
}

void fmi3FreeInstance(void *i) { free(i); }
int fmi3EnterInitializationMode(void *i, _Bool tol_defined, double tol, double t0, _Bool stop_defined, double stop) {
    (void)i; (void)tol_defined; (void)tol; (void)t0; (void)stop_defined; (void)stop; return 0;
}
int fmi3ExitInitializationMode(void *i) {  /* static equilibrium pressed on the wire */
    Inst *s = i;
    s->z = s->v[VR_ZWIRE] * 1e-3 + s->v[VR_FUP] / (1 * s->v[VR_K]);
    s->vz = 0.0;
    outputs(s);
    return 0;
}
int fmi3Terminate(void *i) { (void)i; return 0; }
int fmi3Reset(void *i) { (void)i; return 3; }

int fmi3GetFloat64(void *i, const unsigned *vr, size_t n, double *values, size_t nv) {
    Inst *s = i;
    if (nv != n) return 3;
    for (size_t j = 0; j < n; j++) {
        if (vr[j] >= N_VR) return 3;
        values[j] = s->v[vr[j]];
    }
    return 0;
}

int fmi3SetFloat64(void *i, const unsigned *vr, size_t n, const double *values, size_t nv) {
    Inst *s = i;
    if (nv != n) return 3;
    for (size_t j = 0; j < n; j++) {
        if (vr[j] == VR_TIME || vr[j] == VR_FC || vr[j] == VR_ZHEAD || vr[j] >= N_VR || !isfinite(values[j])) {
            if (s->log) s->log(s->env, 3, "logStatusError", "fmi3SetFloat64: not a settable variable or not finite");
            return 3;
        }
        s->v[vr[j]] = values[j];
    }
    return 0;
}

int fmi3DoStep(void *i, double t, double dt, _Bool no_set_prior, _Bool *event, _Bool *terminate, _Bool *early,
               double *last) {
    Inst *s = i;
    (void)no_set_prior;
    int n_sub = (int)lround(dt / s->v[VR_DT]);
    if (n_sub < 1) n_sub = 1;
    double h = dt / n_sub;
    for (int k = 0; k < n_sub; k++) {
        double f = force_n(s);
        s->vz += h * (s->v[VR_FUP] - s->v[VR_C] * s->vz - f) / s->v[VR_M];
        s->z += h * s->vz;
    }
    outputs(s);
    s->v[VR_TIME] = t + dt;
    *event = 0; *terminate = 0; *early = 0; *last = t + dt;
    return 0;
}
'''

_XML3 = '''<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="their_pantograph3" description="one-mass pantograph (test)"
  instantiationToken="{5f0c5a3e-7d2b-4c55-9a61-3c1e2b7d9f40}" generationTool="hand-written C">
  <CoSimulation modelIdentifier="their_pantograph3" canHandleVariableCommunicationStepSize="true"/>
  <UnitDefinitions>
    <Unit name="kN"><BaseUnit kg="1" m="1" s="-2" factor="1000"/></Unit>
    <Unit name="N"><BaseUnit kg="1" m="1" s="-2"/></Unit>
    <Unit name="mm"><BaseUnit m="1" factor="0.001"/></Unit>
    <Unit name="mm/s"><BaseUnit m="1" s="-1" factor="0.001"/></Unit>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="N.s/m"><BaseUnit kg="1" s="-1"/></Unit>
    <Unit name="N/m"><BaseUnit kg="1" s="-2"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Float64 name="zWire" valueReference="1" causality="input" unit="mm" start="0"/>
    <Float64 name="vWire" valueReference="2" causality="input" unit="mm/s" start="0"/>
    <Float64 name="Fc" valueReference="3" causality="output" unit="kN" initial="calculated"/>
    <Float64 name="zHead" valueReference="4" causality="output" unit="mm" initial="calculated"/>
    <Float64 name="m" valueReference="5" causality="parameter" variability="fixed" unit="kg" start="10"/>
    <Float64 name="F_up" valueReference="6" causality="parameter" variability="fixed" unit="N" start="120"/>
    <Float64 name="c" valueReference="7" causality="parameter" variability="fixed" unit="N.s/m" start="50"/>
    <Float64 name="k" valueReference="8" causality="parameter" variability="fixed" unit="N/m" start="50000"/>
    <Float64 name="dt_int" valueReference="9" causality="parameter" variability="fixed" unit="s" start="0.0005"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="3"/>
    <Output valueReference="4"/>
    <InitialUnknown valueReference="3"/>
    <InitialUnknown valueReference="4"/>
  </ModelStructure>
</fmiModelDescription>
'''


def their_pantograph_fmi3(out: Path) -> Path:
    """The hand-written FMI 3.0 C pantograph (gcc), as out/their_pantograph3.fmu. fmpy binds every
    FMI 3.0 function at load: those this model does not implement return fmi3Error."""
    import subprocess

    from fmpy.fmi3 import _FMU3

    out = Path(out)
    work = out / "their_pantograph3"
    (work / "binaries" / "x86_64-linux").mkdir(parents=True, exist_ok=True)
    done = {"fmi3GetVersion", "fmi3SetDebugLogging", "fmi3InstantiateCoSimulation", "fmi3FreeInstance",
            "fmi3EnterInitializationMode", "fmi3ExitInitializationMode", "fmi3Terminate", "fmi3Reset",
            "fmi3GetFloat64", "fmi3SetFloat64", "fmi3DoStep"}
    stubs = "".join(f"int {n}(void) {{ return 3; }}\n" for n in sorted(dir(_FMU3)) if n.startswith("fmi3")
                    and n not in done)
    src = work / "their_pantograph3.c"
    src.write_text(_C3 + "\n/* not implemented: fmi3Error */\n" + stubs)
    lib = work / "binaries" / "x86_64-linux" / "their_pantograph3.so"
    subprocess.run([*host_compiler(), "-shared", "-fPIC", "-O2", "-std=c99", "-o", str(lib), str(src), "-lm"], check=True)
    fmu = out / "their_pantograph3.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", _XML3)
        z.write(lib, "binaries/x86_64-linux/their_pantograph3.so")
        z.write(src, "sources/their_pantograph3.c")
    return fmu
