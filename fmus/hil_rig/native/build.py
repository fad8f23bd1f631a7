"""Builder of `hil_rig_native.fmu`: the virtual HIL rig (converters, servo actuators, load cells,
stagger slider, safety chain, compensation, stability observer) as a Python-free FMI 2.0 / 3.0
co-simulation FMU (C99, libc and libm only), on the generic native layer (fmus/common/native/).

One truth for the model. `parameters()` reads the build's parameters as the pythonfmu FMU reads
the ones an importer set (`fmu.HilRigFmu.parameters`: RigParameters and its rules, `line` giving
the span length); `step_data()` builds the Python rig (`model.HilRig`) and writes what it holds:
the exact one-step maps of the actual and the nominal actuators (scipy's matrix exponential),
their delay lines' lengths, the compensation's gains and roll-off (`compensation_gains`,
`biquad_lowpass`), the shoe and cell constants, the converters, the limits, the observer's window
and constants, and with `identify` the servo the identification found (`identify_servo` runs
here, at build time; the compensation uses its result). The C code (`src/`) only steps: a port of
`HilRig.sample` and `kernels.servo_advance` in the same operation order.

Parameters fixed by the build: every rig parameter but `n_strips` (causality="local"
variability="constant", the pythonfmu FMU's names, the build's values: a nominal_* left unset
holds the actual value it defaults to, start_force and velocity_trip unset hold 0). Runtime:
`n_strips`; the internal step is the sample period. `force_noise` > 0 is refused (the native
build carries no copy of numpy's normal generator): use the pythonfmu rig for noise studies.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ...common.line import LineError, preset as line_preset
from ...common.native import codegen
from ...common.native.codegen import PLATFORMS, NativeBuildError
from ...common.native.spec import NativeSpec, port_ranges
from ...common.ports import MAX_STRIPS, Port
from ..fmu import OVERRIDES, HilRigFmu
from ..parameters import RigParameterError, RigParameters

HERE = Path(__file__).resolve().parent
SPEC = NativeSpec(identifier="hil_rig_native", folder=HERE, sources=("hil_rig.c", "hil_rig_step.c", "hil_rig.h"),
                  stepdata_file="hil_rig.bin", prefix="hilrig_", runtime=("n_strips",),
                  experiment=codegen.experiment_of(HilRigFmu))
MODEL_IDENTIFIER = SPEC.identifier
MODEL_SOURCES = tuple(f for f in SPEC.sources if f.endswith(".c"))
IDENTIFIED = ("frequency", "frequency_std", "damping", "damping_std", "delay", "delay_std")


def rig_ports() -> list[Port]:
    """The pythonfmu FMU's ports, in value-reference order."""
    return list(HilRigFmu.PORTS)


def parameters(overrides: dict | None = None, port_list: list[Port] | None = None) -> RigParameters:
    """The RigParameters of a build with `overrides` {parameter port: value}, read as the pythonfmu
    FMU reads the parameters an importer set. NativeBuildError naming the parameter, value and rule."""
    port_list = port_list if port_list is not None else rig_ports()
    overrides = dict(overrides or {})
    value = codegen.parameter_values(port_list, overrides, "HIL rig")
    over = {k: v for k, v in overrides.items() if k in OVERRIDES and k != "n_strips"}
    line = str(value["line"] or "")
    try:
        if line and "span_length" not in over:
            over["span_length"] = line_preset(line).span_length
        p = RigParameters(n_strips=int(value["n_strips"]), **over)
    except (RigParameterError, LineError, TypeError) as e:
        raise NativeBuildError(f"HIL rig with overrides {overrides}: {e}") from None
    if p.force_noise > 0:
        raise NativeBuildError(f"force_noise = {p.force_noise!r} N: the native rig has no noise generator (numpy's "
                               f"PCG64 normal is not ported); set force_noise = 0 or use the pythonfmu hil_rig")
    return p


def fixed_value(p: RigParameters, overrides: dict, port: Port):
    """The build's value of parameter port `port`: what the pythonfmu FMU reads for it."""
    name = port.name
    if name == "line":
        return str(overrides.get("line", port.start))
    if name.startswith("nominal_"):
        return p.nominal(name[len("nominal_"):])
    value = getattr(p, name)
    if value is None:  # start_force, velocity_trip unset: the declared start (0, "none")
        return port.start
    return type(port.start)(value) if port.type != "Real" else float(value)


def step_data(p: RigParameters) -> dict:
    """The arrays the C model reads, from the Python rig of `p` (see the module docstring)."""
    from ..model import HilRig, StabilityObserver

    rig = HilRig(p, [0.0] * p.n_strips, [0.0] * p.n_strips, [0.0] * p.n_strips)
    q = rig.p  # with identify: the compensation's model is what the identification found
    out: dict = {}
    for tag, a in (("act", rig.act), ("nom", rig.nom)):
        out[f"{tag}_map"] = np.array([a.p00, a.p01, a.p10, a.p11, a.g0, a.g1], dtype=float)
        out[f"{tag}_nd"] = np.int64(a.nd)
    if rig.lp is not None:
        b, a = rig.lp
        lp = np.concatenate([b, a]).astype(float)
    else:
        lp = np.zeros(6)
    ide = rig.identified.as_dict() if rig.identified is not None else {}
    obs = StabilityObserver
    if obs.GROW_WINDOWS + 1 > 4 or obs.LOSS_WINDOWS > 4:
        raise NativeBuildError("the stability observer keeps more windows than hil_rig.h RG_WIN_ROWS (4)")
    out.update(
        sample_period=np.float64(rig.T), servo_step=np.float64(q.servo_step), velocity_limit=np.float64(rig.act.v_max),
        servo_substeps=np.int64(q.servo_substeps), computation_delay=np.int64(q.computation_delay),
        a1=np.float64(rig.a1), a2=np.float64(rig.a2), has_rolloff=np.int64(rig.lp is not None), rolloff=lp,
        m_nom=np.float64(rig.m_nom), m_est=np.float64(q.nominal("shoe_mass")), shoe_mass=np.float64(q.shoe_mass),
        load_cell_stiffness=np.float64(q.load_cell_stiffness), contact_stiffness=np.float64(q.contact_stiffness),
        inertia_from_model=np.int64(q.inertia_from_model),
        force_bits=np.int64(q.force_bits), stroke_bits=np.int64(q.stroke_bits),
        force_full_scale=np.float64(q.force_full_scale), stroke_full_scale=np.float64(q.stroke_full_scale),
        ramp_time=np.float64(q.ramp_time), stagger_amplitude=np.float64(q.stagger_amplitude),
        span_length=np.float64(q.span_length), stagger_x0=np.float64(q.stagger_x0),
        stroke_limit=np.float64(q.stroke_limit), velocity_trip=np.float64(q.velocity_trip or 0.0),
        saturation_time=np.float64(q.saturation_time), force_limit=np.float64(q.force_limit),
        tracking_limit=np.float64(q.tracking_limit), stability_stop=np.int64(q.stability_stop),
        has_start_force=np.int64(q.start_force is not None), start_force=np.float64(q.start_force or 0.0),
        observer_samples=np.int64(rig.obs.n_win), grow_windows=np.int64(obs.GROW_WINDOWS),
        loss_windows=np.int64(obs.LOSS_WINDOWS), growth=np.float64(obs.GROWTH),
        active_share=np.float64(obs.ACTIVE_SHARE), loss_share=np.float64(obs.LOSS_SHARE),
        identified=np.array([float(ide.get(k, 0.0)) for k in IDENTIFIED]))
    return out


def model(preset: str | None = None, overrides: dict | None = None) -> codegen.NativeModel:
    """The native model of a build (see the module docstring); the rig has no preset."""
    if preset is not None:
        raise NativeBuildError(f"preset = {preset!r}: the HIL rig has no presets; give its parameters as overrides")
    port_list = rig_ports()
    over = dict(overrides or {})
    p = parameters(over, port_list)
    constants, starts = SPEC.split(port_list, lambda port: fixed_value(p, over, port),
                                   lambda port: int(p.n_strips))
    limits = port_ranges(port_list)
    limits["n_strips"] = (1, MAX_STRIPS, f"a whole number of active actuators, 1..{MAX_STRIPS}")
    comp = ", ".join(n for n in ("predictor", "inverse", "inertia_compensation") if getattr(p, n)) or "none"
    description = (f"Virtual HIL rig, native C build: {p.sample_rate:g} Hz board, servo {p.actuator_frequency:g} Hz / "
                   f"{p.actuator_damping:g}, delay {p.transport_delay * 1e3:g} ms + {p.computation_delay} sample(s), "
                   f"compensation {comp}")
    return SPEC.model(description=description, ports=port_list, constants=constants, starts=starts,
                      arrays=step_data(p), limits=limits, step_var="1 / sample_rate", fixed_step=p.sample_period)


def build(out_dir, preset: str | None = None, overrides: dict | None = None, *, platforms=tuple(PLATFORMS),
          use_system_compiler: bool = False, fmu_name: str | None = None, embedded: bool = False,
          fmi_version: int = 2) -> Path:
    """Build `<out_dir>/hil_rig_native.fmu` (FMI 3.0: `hil_rig_native_fmi3.fmu`) for `overrides`
    {parameter port name: value}; returns its path."""
    return SPEC.build(model(preset, overrides), out_dir, platforms=platforms, use_system_compiler=use_system_compiler,
                      fmu_name=fmu_name, embedded=embedded, fmi_version=fmi_version)


__all__ = ["build", "model", "parameters"]
