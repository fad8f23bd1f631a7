"""Test doubles with the catenary-hil ports, for the master's tests (built with the project's own
FMU builder, so they are FMUs like the real ones):

- `rigid_wire`: a catenary that is a rigid, fixed contact wire at height `z_level` (outputs the
  catenary ports; contact force has no effect). A pantograph pressed against it must settle at its
  static force.
- `spring_pantograph`: a one-mass pantograph (constant uplift, damper to ground, penalty contact),
  starting at its static equilibrium against the wire; preset must be 'test' (anything else is an
  fmi2Error at initialisation, like an unknown preset of the real FMU).
- `spring_wire`: a catenary that is one mass on a spring per contact point, the spring varying
  along the span as k0 (1 + a cos(2 pi x / L)) (the span-passing excitation), starting at its
  static deflection under `preload`; to check the coupling schemes against each other.
- `pass_rig`: a rig with inputs z_in, vz_in, force_in whose outputs z_out, vz_out, force_out take
  the inputs' values at each doStep; inserted between catenary and pantograph by the plan.

This file also checks the doubles themselves (fmpy validate clean).
"""

import functools
import tempfile
import textwrap
from pathlib import Path

from fmpy.validation import validate_fmu

# pythonfmu 0.7's findClass drops a borrowed reference to the slave module's dict at every
# instantiation (the second instance in a process fails); hold one per instance, as
# fmus/catenary_modal/fmu.py does.
_HOLD = '''
import sys
from pathlib import Path

_REFS = []


def _hold(resources):
    try:
        name = (Path(resources) / "slavemodule.txt").read_text().splitlines()[0].strip()
    except (OSError, IndexError, TypeError):
        return
    if name in sys.modules:
        _REFS.append(sys.modules[name].__dict__)
'''

SOURCES = {
    "rigid_wire": ("RigidWire", '''
        """Test catenary: a rigid, fixed contact wire at height z_level."""
        from ..common.fmi import PortSlave
        from ..common.ports import MAX_CONTACTS, Port, catenary_ports


        class RigidWire(PortSlave):
            PORTS = catenary_ports() + [Port("z_level", "parameter", "Real", "m", 0.0, "height of the rigid wire")]
            description = "rigid fixed wire (test double with the catenary ports)"

            def __init__(self, **kw):
                super().__init__(**kw)
                _hold(kw.get("resources"))

            def setup(self):
                self.x = self.values["x_start"]
                self._write()

            def _write(self):
                v = self.values
                v["x_train"] = self.x
                for k in range(1, MAX_CONTACTS + 1):
                    v[f"contact[{k}].x"] = self.x + v[f"contact[{k}].offset"]
                    v[f"contact[{k}].z"] = v["z_level"]
                    v[f"contact[{k}].vz"] = 0.0
                v["x_support"] = 57.0 * round(self.x / 57.0)
                v["uplift_support"] = 0.0

            def step(self, t, dt, n_sub):
                self.x += self.values["speed"] * dt
                self._write()

            def get_model_state(self):
                return {"x": self.x}

            def set_model_state(self, s):
                self.x = s["x"]
        '''),
    "spring_wire": ("SpringWire", '''
        """Test catenary: one mass m on a spring k(x) (and damper c) under each contact point."""
        import math

        from pythonfmu.enums import Fmi2Status

        from ..common.fmi import PortSlave
        from ..common.ports import MAX_CONTACTS, Port, catenary_ports


        class SpringWire(PortSlave):
            PORTS = catenary_ports() + [
                Port("wire_mass", "parameter", "Real", "kg", 5.0, "mass under each contact point"),
                Port("wire_stiffness", "parameter", "Real", "N/m", 4000.0, "spring under each contact point"),
                Port("wire_damping", "parameter", "Real", "N.s/m", 10.0, "damper under each contact point"),
                Port("stiffness_variation", "parameter", "Real", "", 0.0, "a in k0 (1 + a cos(2 pi x / span))"),
                Port("span", "parameter", "Real", "m", 57.0, "period of the stiffness variation"),
                Port("preload", "parameter", "Real", "N", 0.0, "force under which the wire starts in static equilibrium"),
                Port("fail_at", "parameter", "Real", "s", -1.0, "raise an error in the step reaching this time (< 0: never)"),
                Port("nan_at", "parameter", "Real", "s", -1.0, "output NaN from the step reaching this time (< 0: never)"),
                Port("warn_at", "parameter", "Real", "s", -1.0, "log a warning in the step reaching this time (< 0: never)"),
            ]
            description = "mass-spring wire (test double with the catenary ports)"

            def __init__(self, **kw):
                super().__init__(**kw)
                _hold(kw.get("resources"))

            def setup(self):
                v = self.values
                self.x = v["x_start"]
                self.z = [v["preload"] / self._k(k) for k in range(1, MAX_CONTACTS + 1)]
                self.vz = [0.0] * MAX_CONTACTS
                self._write()

            def _k(self, k):
                v = self.values
                xk = self.x + v[f"contact[{k}].offset"]
                return v["wire_stiffness"] * (1 + v["stiffness_variation"] * math.cos(2 * math.pi * xk / v["span"]))

            def _write(self):
                v = self.values
                v["x_train"] = self.x
                for k in range(1, MAX_CONTACTS + 1):
                    v[f"contact[{k}].x"] = self.x + v[f"contact[{k}].offset"]
                    v[f"contact[{k}].z"] = self.z[k - 1]
                    v[f"contact[{k}].vz"] = self.vz[k - 1]
                v["x_support"] = 0.0
                v["uplift_support"] = self.z[0]

            def step(self, t, dt, n_sub):
                v = self.values
                if 0 <= v["warn_at"] <= t + dt and not getattr(self, "_warned", False):
                    self._warned = True
                    self.log(f"warn_at = {v['warn_at']} s reached", Fmi2Status.warning)
                if 0 <= v["fail_at"] <= t + dt:
                    raise ValueError(f"fail_at = {v['fail_at']} s reached (an injected model failure)")
                m, c = v["wire_mass"], v["wire_damping"]
                h = dt / n_sub
                for _ in range(n_sub):
                    for i in range(MAX_CONTACTS):
                        f, k = v[f"contact[{i + 1}].force"], self._k(i + 1)
                        self.vz[i] += h * (f - k * self.z[i] - c * self.vz[i]) / m
                        self.z[i] += h * self.vz[i]
                    self.x += v["speed"] * h
                if 0 <= v["nan_at"] <= t + dt:
                    self.z[0] = float("nan")  # an injected numerical blow-up
                self._write()

            def get_model_state(self):
                return {"x": self.x, "z": list(self.z), "vz": list(self.vz)}

            def set_model_state(self, s):
                self.x, self.z, self.vz = s["x"], list(s["z"]), list(s["vz"])
        '''),
    "spring_pantograph": ("SpringPantograph", '''
        """Test pantograph: one mass pushed up by a constant force, damped to ground, penalty contact."""
        from ..common.fmi import PortSlave
        from ..common.ports import MAX_STRIPS, Port, pantograph_ports


        class SpringPantograph(PortSlave):
            PORTS = pantograph_ports() + [
                Port("mass", "parameter", "Real", "kg", 10.0, "head mass"),
                Port("static_force", "parameter", "Real", "N", 120.0, "constant uplift"),
                Port("damping", "parameter", "Real", "N.s/m", 50.0, "damper to ground"),
                Port("k_contact", "parameter", "Real", "N/m", 5.0e4, "contact stiffness"),
            ]
            description = "one-mass test pantograph"

            def __init__(self, **kw):
                super().__init__(**kw)
                _hold(kw.get("resources"))

            def setup(self):
                v = self.values
                if v["preset"] != "test":
                    raise ValueError(f"preset = {v['preset']!r} is not a preset of this pantograph; known: test")
                n = v["n_strips"]
                zw = sum(v[f"strip[{s}].z_wire"] for s in range(1, n + 1)) / n
                self.z = zw + v["static_force"] / (n * v["k_contact"])
                self.vz = 0.0
                self._write()

            def _forces(self):
                v = self.values
                return [max(v["k_contact"] * (self.z - v[f"strip[{s}].z_wire"]), 0.0)
                        for s in range(1, v["n_strips"] + 1)]

            def _write(self):
                v = self.values
                for s, f in enumerate(self._forces(), 1):
                    v[f"strip[{s}].force"] = f
                    v[f"strip[{s}].in_contact"] = f > 0
                    v[f"strip[{s}].z"] = self.z
                v["z_head"] = self.z

            def step(self, t, dt, n_sub):
                v = self.values
                h = dt / n_sub
                for _ in range(n_sub):
                    f = sum(self._forces())
                    self.vz += h * (v["static_force"] - v["damping"] * self.vz - f) / v["mass"]
                    self.z += h * self.vz
                self._write()

            def get_model_state(self):
                return {"z": self.z, "vz": self.vz}

            def set_model_state(self, s):
                self.z, self.vz = s["z"], s["vz"]
        '''),
    "pass_rig": ("PassRig", '''
        """Test rig between catenary and pantograph: each step passes its inputs to its outputs."""
        from ..common.fmi import PortSlave
        from ..common.ports import Port

        _SIGNALS = ("z", "vz", "force")


        class PassRig(PortSlave):
            PORTS = ([Port(f"{s}_in", "input", "Real", "", 0.0, f"{s} into the rig") for s in _SIGNALS]
                     + [Port(f"{s}_out", "output", "Real", "", 0.0, f"{s} out of the rig, a step later")
                        for s in _SIGNALS])
            description = "pass-through rig (test double)"

            def __init__(self, **kw):
                super().__init__(**kw)
                _hold(kw.get("resources"))

            def setup(self):
                self._write()

            def _write(self):
                for s in _SIGNALS:
                    self.values[f"{s}_out"] = self.values[f"{s}_in"]

            def step(self, t, dt, n_sub):
                self._write()
        '''),
}


@functools.lru_cache(maxsize=None)
def build(name: str) -> Path:
    """Build test double `name` (once per test process) and return its .fmu path."""
    from fmus.common.fmu_build import build_fmu
    cls, src = SOURCES[name]
    root = Path(tempfile.mkdtemp(prefix="cathil-doubles-"))
    model = root / name
    model.mkdir()
    (model / "fmu.py").write_text(_HOLD + textwrap.dedent(src).lstrip())
    return build_fmu(model, cls, root / "out")


def test_doubles_are_valid_fmus():
    for name in SOURCES:
        problems = validate_fmu(str(build(name)))
        assert problems == [], (name, problems)


def long_scenario(tmp_path) -> Path:
    """A scenario of the doubles of 60 s (120,000 steps, 833 m on c270): long enough that a signal or
    a full disk arrives while it steps."""
    toml = tmp_path / "long.toml"
    toml.write_text(f"""
name = "long"
[catenary]
model = "modal"
fmu = "{build('spring_wire')}"
[[pantograph]]
preset = "test"
fmu = "{build('spring_pantograph')}"
[run]
speed_kmh = 50.0
x_start_m = 100.0
duration_s = 60.0
""")
    return toml
