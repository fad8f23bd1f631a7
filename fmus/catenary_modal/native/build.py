"""Builder of `catenary_modal_native.fmu`: the real-time modal catenary as a Python-free FMI 2.0
co-simulation FMU (C99, libc and libm only), for HIL tools that load native code.

One truth for the model. The Python assembly (`fmus/catenary_modal/assembly.py`, paper sec. 3.2,
eq. 1-8) stays the only code that turns parameters into matrices, and Python computes every
limit and start value: `model()` instantiates the assembly for a preset (or a `Line`) and
overrides and returns a `codegen.NativeModel`: the step data (matrices, the constant shift-forward
projection, the wave speed, the room for the contact points, the default start position), the
ranges of the runtime parameters and inputs with the rule each stands for (the stability bound
of the step, the wave speed), the values the build fixes and the port table
(`parameters.modal_catenary_ports()`). The generic layer (fmus/common/native/) makes the FMU; the
model's C code (`src/`) only steps: `catenary_modal_step.c` is a port, in the same operation
order, of the numba kernel (`kernels.py`, whose docstring is the specification; shift_scheme
'classic' and 'absorbing'), so the two agree to rounding.

Parameters fixed by the build. Everything that shapes the matrices (the line and its overrides,
the modal preset, n_spans, Nc, Nm, the shift position and scheme) is a constant of the build:
causality="local" variability="constant" (FMI 2.0 forbids a constant parameter), with the
pythonfmu FMU's name, type, unit and the build's value. Setting one to that value (for a String,
any spelling the pythonfmu FMU reads as that value, e.g. a preset alias) is accepted, so an
importer that writes every start value works; any other value is refused with fmi2Error and a
message naming the value reference, the value, the build value and the rebuild command. Runtime
parameters (n_contacts, contact[k].offset, x_start, step) stay settable before the end of
initialisation, within the ranges written into the step data.

`build(out_dir, preset, overrides, embedded=False)`: the step data go into `resources/`, or with
embedded=True into the C sources as a constant array (no file reading; every buffer allocated at
fmi2Instantiate through the importer's callbacks).
"""

from __future__ import annotations

from dataclasses import fields, replace
from pathlib import Path

import numpy as np

from ...common.line import Line, LineError, preset as line_preset, presets as line_presets
from ...common.native import codegen
from ...common.native.codegen import (CFLAGS, FMI_HEADERS, LAYER_HEADERS, LAYER_SOURCES, PLATFORMS,  # noqa: F401
                                      NativeBuildError, fmi_headers_dir)
from ...common.native.spec import NativeSpec
from ...common.ports import LINE_OVERRIDES, MAX_CONTACTS, Port
from ..assembly import absorbing_layers, assemble, stability_bound
from ..fmu import CatenaryModal
from ..parameters import ALIASES, DEFAULT_PRESET, ModalParameterError, ModalParameters, modal_catenary_ports

HERE = Path(__file__).resolve().parent
SPEC = NativeSpec(identifier="catenary_modal_native", folder=HERE,
                  sources=("catenary_modal.c", "catenary_modal_step.c", "catenary_modal.h"),
                  stepdata_file="catenary_modal.bin", prefix="catmod_",
                  runtime=("n_contacts", "x_start", "step") + tuple(f"contact[{k}].offset"
                                                                    for k in range(1, MAX_CONTACTS + 1)),
                  experiment=codegen.experiment_of(CatenaryModal))
SRC_DIR = HERE / "src"
MODEL_SOURCES = tuple(f for f in SPEC.sources if f.endswith(".c"))
MODEL_HEADERS = tuple(f for f in SPEC.sources if f.endswith(".h"))
C_SOURCES = LAYER_SOURCES + MODEL_SOURCES
C_HEADERS = LAYER_HEADERS + MODEL_HEADERS
MODEL_IDENTIFIER = SPEC.identifier
STEPDATA_FILE = SPEC.stepdata_file
PREFIX = SPEC.prefix
REBUILD_HINT = SPEC.rebuild_hint
RUNTIME = SPEC.runtime
EXPERIMENT = SPEC.experiment
STEP_MIN = 1e-6  # s: one 0.5 ms communication step (the paper's 2 kHz) takes at most 500 internal steps
POSITION_MAX = 1e7  # m: 10 000 km of line; positions keep a resolution of 2 nm (1 ulp)
PORTED_SHIFTS = ("tum", "tms")  # what the C step implements: the paper's shift forward of one window
PORTED_SHIFT_SCHEMES = ("classic", "absorbing")


# --- parameters ------------------------------------------------------------------------------

def parameters(preset: str | None = None, overrides: dict | None = None, port_list: list[Port] | None = None,
               line: Line | None = None) -> ModalParameters:
    """ModalParameters of a build: modal `preset` (default the modal FMU's default), `line` (a Line;
    default the `line` port's value, a line preset) and `overrides` {port name: value} of any
    parameter port (line overrides, modal ones, the runtime ones' start values). Raises
    NativeBuildError naming the parameter, value and rule."""
    port_list = port_list if port_list is not None else modal_catenary_ports()
    overrides = dict(overrides or {})
    value = codegen.parameter_values(port_list, overrides, "modal catenary")
    if preset is None:
        preset = value.get("preset", DEFAULT_PRESET)
    elif "preset" in overrides and overrides["preset"] != preset:
        raise NativeBuildError(f"preset = {preset!r} and override preset = {overrides['preset']!r} disagree")
    if line is not None and "line" in overrides:
        raise NativeBuildError(f"line {line.name!r} and override line = {overrides['line']!r}: give one of them")
    line_overrides = {n: float(overrides[n]) for n, *_ in LINE_OVERRIDES if n in overrides}
    try:
        line = (line if line is not None else line_preset(str(value["line"]))).with_overrides(**line_overrides)
    except LineError as e:
        raise NativeBuildError(str(e)) from None
    modal = {name: overrides[name] for name in ModalParameters.__dataclass_fields__
             if name in overrides and name not in ("line", "offsets", "n_contacts", "x_start", "step", "name")}
    if "window_spans" in overrides:  # the port's name of ModalParameters.n_spans
        modal["n_spans"] = overrides["window_spans"]
    offsets = tuple(float(value.get(f"contact[{k}].offset", 0.0)) for k in range(1, MAX_CONTACTS + 1))
    try:
        return ModalParameters.preset(str(preset), line=line, n_contacts=int(value.get("n_contacts", 1)),
                                      offsets=offsets, x_start=float(value.get("x_start", -1.0)),
                                      step=float(value.get("step", 0.5e-3)), **modal)
    except (ModalParameterError, LineError, TypeError) as e:
        raise NativeBuildError(f"preset {preset!r} with overrides {overrides}: {e}") from None


def fixed_value(p: ModalParameters, name: str):
    """The build's value of parameter port `name` (a constant of the build)."""
    if name == "line":  # a preset by its name, any other line by its TOML text (what the scenario sets)
        return p.line.name if p.line.name in line_presets() else p.line.to_toml()
    if name == "preset":
        return p.name
    if name == "window_spans":
        return p.n_spans
    if name in {n for n, *_ in LINE_OVERRIDES}:
        obj = p.line
        for part in name.split("."):
            obj = getattr(obj, part)
        if obj is None or isinstance(obj, tuple):
            # a line with one stiffness per dropper or an axial stiffness EA has no single value of
            # this port: it keeps its declared start, what the pythonfmu FMU reports while unset
            return next(start for n, _, start, _ in LINE_OVERRIDES if n == name)
        return float(obj)
    if name in ModalParameters.__dataclass_fields__ and name not in ("line", "offsets"):
        return getattr(p, name)
    raise NativeBuildError(f"parameter port {name!r}: the native build does not know which model parameter it is; "
                           f"add it to fmus/catenary_modal/native/build.py:fixed_value")


def accepted_spellings(name: str, value: str) -> tuple[list[str], bool]:
    """(spellings, case-insensitive) that name the build's value of String parameter `name`, as
    the pythonfmu FMU reads them: a modal preset by any of its names (ModalParameters.preset
    lower-cases and resolves ALIASES), anything else exactly."""
    if name == "preset":
        return [value] + sorted(a for a, target in ALIASES.items() if target == value), True
    return [value], False


def runtime_start(p: ModalParameters, name: str):
    if name == "n_contacts":
        return int(p.n_contacts)
    if name == "x_start":
        return float(p.x_start)
    if name == "step":
        return float(p.step)
    k = int(name[len("contact["):name.index("]")])
    return float(p.offsets[k - 1]) if k <= len(p.offsets) else 0.0


# --- step data and limits --------------------------------------------------------------------

def step_data(p: ModalParameters) -> tuple[dict, dict]:
    """(arrays the C model reads, {port: (min, max, rule)}), from the Python assembly."""
    scheme = p.shift_scheme
    if p.shift not in PORTED_SHIFTS or scheme not in PORTED_SHIFT_SCHEMES:
        raise NativeBuildError(f"shift = {p.shift!r}, shift_scheme = {scheme!r}: the native build ports the real-time "
                               f"configurations only (shift {' or '.join(PORTED_SHIFTS)}, scheme "
                               f"{' or '.join(PORTED_SHIFT_SCHEMES)}); use the pythonfmu catenary_modal.fmu for the others")
    d = assemble(p)
    h_max, omega_max = stability_bound(d, p.line.damping_alpha, p.line.damping_beta)
    if p.step > h_max:
        raise NativeBuildError(f"step = {p.step:g} s: beyond the stability bound {h_max:.6g} s of semi-implicit Euler "
                               f"for the highest mode (omega_max = {omega_max:.6g} rad/s); use step <= {h_max:.6g} s "
                               f"or fewer modes")
    out: dict = {}
    for name in (f.name for f in fields(d)):
        value = getattr(d, name)
        if name in ("shift_c", "shift_m"):
            # the kernel's layout: P^T, C-contiguous (kernels.py, step 8), the same numbers
            out[name + "t"] = np.ascontiguousarray(getattr(d, name + "t"), dtype=float)
        elif isinstance(value, np.ndarray):
            out[name] = np.ascontiguousarray(value, dtype=float)
        elif isinstance(value, (bool, np.bool_, int, np.integer)):
            out[name] = np.int64(value)
        else:
            out[name] = np.float64(value)
    wave_speed = p.line.wave_speed()
    out.update(h_max=np.float64(h_max), omega_max=np.float64(omega_max), wave_speed=np.float64(wave_speed),
               # ModalParameters.validate: the leading contact at s_shift - L just after a shift, every contact
               # half a span from the rear end
               offset_spread_max=np.float64(p.lead_limit - 1.5 * p.span),
               x_start_default=np.float64(replace(p, x_start=-1.0).x_start_resolved))
    step_max = h_max
    step_rule = (f"at most the stability bound {h_max:.6g} s of semi-implicit Euler for the highest mode (omega_max = "
                 f"{omega_max:.6g} rad/s; fewer modes allow more: n_modes_contact = {p.n_modes_contact}, "
                 f"n_modes_messenger = {p.n_modes_messenger}, fixed by the build)")
    if scheme == "absorbing":
        lay = absorbing_layers(d, p.line)
        rate = lay.damping_rate_max(d)
        out.update(absorbing=np.int64(1), layer_rate_max=np.float64(rate),
                   la_c=lay.rows_c, ca_c=lay.coef_c, la_m=lay.rows_m, ca_m=lay.coef_m)
        if rate > 0 and np.nextafter(1.0 / rate, 0.0) < step_max:
            step_max = float(np.nextafter(1.0 / rate, 0.0))
            step_rule = (f"below {1.0 / rate:.4g} s: the absorbing end layers (shift_scheme 'absorbing') damp their "
                         f"fastest motion at {rate:.4g} 1/s and their explicit update needs step * rate < 1 (fewer "
                         f"modes or shift_scheme 'classic'); the stability bound is {h_max:.6g} s")
    else:
        out.update(absorbing=np.int64(0), layer_rate_max=np.float64(0.0), la_c=np.zeros((0, d.nc)), ca_c=np.zeros(0),
                   la_m=np.zeros((0, d.nm)), ca_m=np.zeros(0))
    where = (f"a line position within {POSITION_MAX:g} m (positions keep a resolution of 2 nm); a negative x_start "
             f"means two spans into the line")
    limits = {
        "n_contacts": (1, MAX_CONTACTS, f"a whole number of active contact points, 1..{MAX_CONTACTS}"),
        "step": (STEP_MIN, step_max, f"{step_rule}; at least {STEP_MIN:g} s (a 0.5 ms communication step takes at "
                                     f"most {0.5e-3 / STEP_MIN:.0f} internal steps)"),
        "speed": (0.0, float(np.nextafter(wave_speed, 0.0)),
                  f"finite, >= 0 (the window only shifts forward) and below the contact-wire wave speed "
                  f"{wave_speed:.4g} m/s (sqrt(T / rho A)); at or above it the wire cannot respond ahead of the "
                  f"pantograph"),
        "x_start": (-POSITION_MAX, POSITION_MAX, where),
        **{f"contact[{k}].offset": (-POSITION_MAX, POSITION_MAX, where) for k in range(1, MAX_CONTACTS + 1)},
    }
    return out, limits


# --- the FMU ---------------------------------------------------------------------------------

def model(preset: str | None = None, overrides: dict | None = None, line: Line | None = None) -> codegen.NativeModel:
    """The native model of a build (see the module docstring)."""
    port_list = modal_catenary_ports()
    p = parameters(preset, overrides, port_list, line=line)
    arrays, limits = step_data(p)
    constants, starts = SPEC.split(port_list, lambda port: fixed_value(p, port.name),
                                   lambda port: runtime_start(p, port.name))
    accept = {name: accepted_spellings(name, str(value)) for name, value in constants.items()
              if next(port for port in port_list if port.name == name).type == "String"}
    description = (f"Real-time modal catenary (Facchinetti et al. 2013, sec. 3.2), native C build: {p.name} on line "
                   f"{p.line.name}, Nc = {p.n_modes_contact}, Nm = {p.n_modes_messenger}, {p.n_spans} spans")
    return SPEC.model(description=description, ports=port_list, constants=constants, starts=starts, arrays=arrays,
                      accept=accept, limits=limits)


def build(out_dir, preset: str | None = None, overrides: dict | None = None, *, line: Line | None = None,
          platforms=tuple(PLATFORMS), use_system_compiler: bool = False, fmu_name: str | None = None,
          embedded: bool = False, fmi_version: int = 2) -> Path:
    """Build `<out_dir>/catenary_modal_native.fmu` (FMI 3.0: `catenary_modal_native_fmi3.fmu`) for
    modal `preset`, `line` and `overrides` {parameter port name: value}; returns its path (see the
    module docstring)."""
    return SPEC.build(model(preset, overrides, line), out_dir, platforms=platforms,
                      use_system_compiler=use_system_compiler, fmu_name=fmu_name, embedded=embedded,
                      fmi_version=fmi_version)
