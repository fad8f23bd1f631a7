"""Builder of `pantograph_lumped_native.fmu`: the lumped pantograph (2 or 3 bodies, and the
hardware-like `3mass-hw`) as a Python-free FMI 2.0 / 3.0 co-simulation FMU (C99, libc and libm
only), on the generic native layer (fmus/common/native/).

One truth for the model. The parameter tables (`fmus/pantograph_lumped/parameters.py`) and the
assembly (`assembly.py`) stay the only code that turns a preset into numbers: `model()` takes the
preset and overrides as the pythonfmu FMU does (`PantographLumped.parameters`), builds the Python
models (`model.LumpedPantograph`, `model.HardwarePantograph`) for every strip count, and writes
what they hold as step data: the chain matrices and 1 / mass, the hardware-like option's frame
and per-strip constants, the stability bound per strip count. The C code (`src/`) only steps: a
port of the numba kernels (`kernels.py`: advance, advance_hardware) in the same operation order.

Parameters fixed by the build: `preset` and every parameter that shapes the matrices
(static_force, aero_coefficient, contact_stiffness, body[i].mass/stiffness/damping, hw.*) are
constants (causality="local" variability="constant", the pythonfmu FMU's names, the build's
values; a body a 2-body preset lacks keeps its declared start). Runtime parameters: n_strips,
step, extrapolate_wire; inputs: speed, strip[s].z_wire, vz_wire, y_wire.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from ...common.native import codegen
from ...common.native.codegen import PLATFORMS, NativeBuildError
from ...common.native.spec import NativeSpec, port_ranges
from ...common.ports import MAX_STRIPS, MIN_STEP, Port
from ..fmu import PantographLumped
from ..parameters import DEFAULT_PRESET, PRESETS, PantographParameterError, PantographParameters, preset as make_preset

HERE = Path(__file__).resolve().parent
SPEC = NativeSpec(identifier="pantograph_lumped_native", folder=HERE,
                  sources=("pantograph_lumped.c", "pantograph_lumped_step.c", "pantograph_lumped.h"),
                  stepdata_file="pantograph_lumped.bin", prefix="panlum_",
                  runtime=("n_strips", "step", "extrapolate_wire"),
                  experiment=codegen.experiment_of(PantographLumped))
MODEL_IDENTIFIER = SPEC.identifier
MODEL_SOURCES = tuple(f for f in SPEC.sources if f.endswith(".c"))
RUNTIME = SPEC.runtime
EXPERIMENT = SPEC.experiment


def pantograph_ports() -> list[Port]:
    """The pythonfmu FMU's ports, in value-reference order."""
    return list(PantographLumped.PORTS)


def parameters(preset: str | None = None, overrides: dict | None = None,
               port_list: list[Port] | None = None) -> PantographParameters:
    """The parameter set of a build: `preset` (default the `preset` port's start, 3mass-hs) and
    `overrides` {parameter port: value}, read as the pythonfmu FMU reads the parameters an importer
    set (PantographLumped.parameters). NativeBuildError naming the parameter, value and rule."""
    port_list = port_list if port_list is not None else pantograph_ports()
    overrides = dict(overrides or {})
    value = codegen.parameter_values(port_list, overrides, "lumped pantograph")
    if preset is None:
        preset = value["preset"] or DEFAULT_PRESET
    elif "preset" in overrides and overrides["preset"] != preset:
        raise NativeBuildError(f"preset = {preset!r} and override preset = {overrides['preset']!r} disagree")
    own = {k: v for k, v in overrides.items() if k not in RUNTIME and k != "preset"}
    plain = {k: v for k, v in own.items() if not k.startswith("hw.")}
    hw = {k: v for k, v in own.items() if k.startswith("hw.")}
    try:
        p = make_preset(str(preset), n_strips=int(value["n_strips"]), step=float(value["step"]), **plain)
        if hw and p.hardware is None:
            raise PantographParameterError(f"{', '.join(sorted(hw))}: preset {preset!r} has no hardware-like option "
                                           f"(use 3mass-hw)")
        return p.with_overrides(**hw) if hw else p
    except PantographParameterError as e:
        raise NativeBuildError(f"pantograph preset {preset!r} with overrides {overrides}: {e}") from None


def fixed_value(p: PantographParameters, port: Port):
    """The build's value of parameter port `port` (a constant of the build)."""
    name = port.name
    if name == "preset":
        return p.name
    if name in ("static_force", "aero_coefficient", "contact_stiffness"):
        return float(getattr(p, name))
    if name.startswith("body["):
        i, attr = int(name[5:name.index("]")]), name[name.index("].") + 2:]
        # a body a 2-body preset lacks keeps its declared start, what the pythonfmu FMU reports
        return float(getattr(p, attr)[i - 1]) if i <= p.n_bodies else port.start
    if name.startswith("hw."):
        if p.hardware is None:
            return port.start  # a plain preset: the hardware-like option's defaults, as declared
        attr = name[3:]
        if attr.startswith("joint_friction["):
            return float(p.hardware.joint_friction[int(attr[15:-1]) - 1])
        return float(getattr(p.hardware, attr))
    raise NativeBuildError(f"parameter port {name!r}: the native build does not know which model parameter it is; "
                           f"add it to fmus/pantograph_lumped/native/build.py:fixed_value")


def step_data(p: PantographParameters) -> dict:
    """The arrays the C model reads, from the Python models of `p` for 1..MAX_STRIPS strips."""
    from ..model import HardwarePantograph, LumpedPantograph

    models = []
    for ns in range(1, MAX_STRIPS + 1):
        q = replace(p, n_strips=ns, step=MIN_STEP)  # the bound does not depend on the step
        models.append((HardwarePantograph if p.hardware is not None else LumpedPantograph)(q))
    out: dict = {"name": p.name + "\0", "n_bodies": np.int64(p.n_bodies), "hardware": np.int64(p.hardware is not None),
                 "static_force": np.float64(p.static_force), "aero_coefficient": np.float64(p.aero_coefficient),
                 "contact_stiffness": np.float64(p.contact_stiffness),
                 "step_bound": np.array([m.step_bound for m in models], dtype=float)}
    if p.hardware is None:
        m = models[0]
        out.update(minv=np.ascontiguousarray(m.minv, dtype=float), K=np.ascontiguousarray(m.K, dtype=float),
                   C=np.ascontiguousarray(m.C, dtype=float))
        return out
    hw, m = p.hardware, models[0]
    n = p.n_bodies  # the chain's arrays are unused by the hardware-like step; kept for the reader's shapes
    out.update(minv=np.zeros(n), K=np.zeros((n, n)), C=np.zeros((n, n)),
               hw_mf=m.mf.astype(float), hw_kf=m.kf.astype(float), hw_cf=m.cf.astype(float), hw_muf=m.muf.astype(float),
               hw_ms=np.array([x.ms for x in models]), hw_js=np.array([x.js for x in models]),
               hw_ke=np.array([x.ke for x in models]), hw_ce=np.array([x.ce for x in models]),
               hw_link_half_span=np.float64(hw.link_half_span), hw_backlash=np.float64(hw.backlash),
               hw_bump_clearance=np.float64(hw.bump_clearance), hw_bump_stiffness=np.float64(hw.bump_stiffness),
               hw_pneumatic_tau=np.float64(hw.pneumatic_tau), hw_air_stiffness=np.float64(hw.air_stiffness),
               hw_friction_velocity=np.float64(hw.friction_velocity))
    return out


def limits(p: PantographParameters, arrays: dict, port_list: list[Port]) -> dict:
    """{port: (min, max, rule)}: the ports' declared ranges, n_strips, and the step's stability bound."""
    out = port_ranges(port_list, skip=("step",))
    bounds = arrays["step_bound"]
    kind = "hardware-like model" if p.hardware is not None else "semi-implicit Euler"
    per = ", ".join(f"{b:.4g} s with {ns} strip(s) on two wires each" for ns, b in enumerate(bounds, 1))
    out["step"] = (MIN_STEP, float(bounds[0]), f"at least {MIN_STEP:g} s and at most the stability bound of the {kind} "
                                               f"for preset {p.name!r} ({per}; checked for n_strips at initialisation)")
    out["n_strips"] = (1, MAX_STRIPS, f"a whole number of active collector strips, 1..{MAX_STRIPS}")
    return out


def model(preset: str | None = None, overrides: dict | None = None) -> codegen.NativeModel:
    """The native model of a build (see the module docstring)."""
    port_list = pantograph_ports()
    p = parameters(preset, overrides, port_list)
    arrays = step_data(p)
    over = overrides or {}
    runtime = {"n_strips": int(p.n_strips), "step": float(p.step)}
    constants, starts = SPEC.split(port_list, lambda port: fixed_value(p, port),
                                   lambda port: runtime.get(port.name, over.get(port.name, port.start)))
    # the preset by its name; the default preset's build also by "" (the pythonfmu FMU reads "" as it)
    accept = {"preset": ([p.name] + ([""] if p.name == DEFAULT_PRESET else []), False)}
    kind = "hardware-like (friction, backlash, bump stops, rolling strips, pneumatic uplift)" if p.hardware else "lumped"
    description = (f"Lumped-mass pantograph, native C build: preset {p.name} ({p.n_bodies} bodies, {kind}), static and "
                   f"aerodynamic uplift, a penalty contact spring per collector strip")
    return SPEC.model(description=description, ports=port_list, constants=constants, starts=starts, arrays=arrays,
                      accept=accept, limits=limits(p, arrays, port_list))


def build(out_dir, preset: str | None = None, overrides: dict | None = None, *, platforms=tuple(PLATFORMS),
          use_system_compiler: bool = False, fmu_name: str | None = None, embedded: bool = False,
          fmi_version: int = 2) -> Path:
    """Build `<out_dir>/pantograph_lumped_native.fmu` (FMI 3.0: `pantograph_lumped_native_fmi3.fmu`)
    for `preset` and `overrides` {parameter port name: value}; returns its path."""
    return SPEC.build(model(preset, overrides), out_dir, platforms=platforms, use_system_compiler=use_system_compiler,
                      fmu_name=fmu_name, embedded=embedded, fmi_version=fmi_version)


__all__ = ["PRESETS", "build", "model", "parameters"]
