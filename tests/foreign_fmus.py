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
