"""Builder of `catenary_fe_window_native.fmu`: the FE moving-window catenary as a Python-free FMI 2.0
co-simulation FMU (C99, libc and libm only) on the generic native layer (fmus/common/native/).

The Python assembly (`fmus/catenary_fe_window/assembly.py`) stays the only code that turns
parameters into matrices: `model()` assembles the window for a line preset and overrides and
writes, as step data, the banded mass and wire-stiffness matrices (each distinct span once,
assembly.SpanBlocks), the factor of K_eff from both ends
(assembly.TwistedFactor) and the dropper influence (Z, G) of every end configuration the window reaches, the dropper
law, and the whole section's static design (profile, dropper tensions, elongations, law
segments). The C model (`src/fewin_model.c` over the step core `src/fewin.c`, a port of the numba
kernels) only steps: banded products and the two-chain triangular solves, the slack-dropper active set, the
shift (the state's pointers moved one span, the entering span at rest).

Parameters fixed by the build: the line and its overrides, n_spans, window_spans, spans_ahead,
element_length and newmark_gamma shape the matrices, so they are constants of the build
(causality="local" variability="constant", the pythonfmu FMU's names, the build's values; the
value itself is accepted on set, any other refused with the rebuild command). The internal step
is factorised into the matrices too: it stays the `step` parameter the layer needs, with the
range [step, step]. Runtime parameters: n_contacts, contact[k].offset, x_start. The window is
sized for the contact points the build is given (n_contacts and contact[k].offset set at build
time, their start values then): spread wider than the chosen window holds, it grows behind as the
numba window grows for them (parameters.holding), and the FMU holds any spread up to that.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from ...common.line import LineError, presets as line_presets
from ...common.native import codegen
from ...common.native.codegen import PLATFORMS, NativeBuildError
from ...common.native.spec import NativeSpec
from ...common.fe.parameters import FEParameterError, FEParameters
from ...common.ports import LINE_OVERRIDES, MAX_CONTACTS, Port, catenary_ports, catenary_route_ports
from ...common.route import load as load_route
from ..assembly import NDOF_NODE, WindowAssemblyError, assemble_window
from ..fmu import CatenaryFEWindow
from ..model import TRAILING_MARGIN_SPANS, FEWindowError
from ..parameters import WindowParameterError, WindowParameters, check_size, holding, preset as window_preset
from ..route_model import section_window_system

HERE = Path(__file__).resolve().parent
SPEC = NativeSpec(identifier="catenary_fe_window_native", folder=HERE, sources=("fewin.c", "fewin_route.c", "fewin_model.c", "fewin.h",
                                                                           "fewin_route.h"),
                  stepdata_file="catenary_fe_window.bin", prefix="catfew_",
                  runtime=("n_contacts", "x_start", "step") + tuple(f"contact[{k}].offset"
                                                                    for k in range(1, MAX_CONTACTS + 1)),
                  experiment=codegen.experiment_of(CatenaryFEWindow))
SRC_DIR = HERE / "src"
MODEL_SOURCES = tuple(f for f in SPEC.sources if f.endswith(".c"))
MODEL_HEADERS = tuple(f for f in SPEC.sources if f.endswith(".h"))
MODEL_IDENTIFIER = SPEC.identifier
STEPDATA_FILE = SPEC.stepdata_file
PREFIX = SPEC.prefix
REBUILD_HINT = SPEC.rebuild_hint
RUNTIME = SPEC.runtime
EXPERIMENT = SPEC.experiment
POSITION_MAX = 1e7  # m
# the banded products vectorise at -O3 (0.11 -> 0.075 ms per step, native/README.md)
EXTRA_CFLAGS = ("-O3",)


def window_ports() -> list[Port]:
    """The pythonfmu FMU's ports (catenary_ports() and the window's parameters), value-reference order."""
    from ..fmu import WINDOW_PORTS

    return catenary_ports() + list(WINDOW_PORTS) + catenary_route_ports()


# --- parameters ------------------------------------------------------------------------------


def _fe_settings(value: dict, overrides: dict) -> dict:
    """The FE parameters a build sets: its step, and the element length and Newmark gamma (beta from
    it, for the least dissipation at that gamma) where the overrides give them."""
    out = {"step": float(value["step"])}
    if "element_length" in overrides:
        out["element_length"] = float(overrides["element_length"])
    if "newmark_gamma" in overrides:
        g = float(overrides["newmark_gamma"])
        out["newmark_gamma"], out["newmark_beta"] = g, 0.25 * (g + 0.5) ** 2
    return out


def parameters(overrides: dict | None = None, port_list: list[Port] | None = None):
    """(line, fe, window, runtime values) of a build, read as the pythonfmu FMU reads its parameters
    (fmu.py: CatenaryFEWindow.build_model); an override counts as set. Raises NativeBuildError
    naming the parameter, value and rule."""
    port_list = port_list if port_list is not None else window_ports()
    overrides = dict(overrides or {})
    value = codegen.parameter_values(port_list, overrides, "FE window catenary")
    try:
        line, fe, window = window_preset(str(value["line"]))
    except ValueError as e:
        raise NativeBuildError(f"line = {value['line']!r}: {e}") from None
    over = {n: float(overrides[n]) for n, *_ in LINE_OVERRIDES if n in overrides}
    if "n_spans" in overrides:
        over["n_spans"] = int(overrides["n_spans"])
    try:
        line = line.with_overrides(**over) if over else line
        fe = replace(fe, **_fe_settings(value, overrides))
        win = {k: int(overrides[k]) for k in ("window_spans", "spans_ahead") if k in overrides}
        window = replace(window, **win) if win else window
    except (LineError, ValueError, TypeError, WindowParameterError) as e:
        raise NativeBuildError(f"overrides {overrides}: {e}") from None
    return line, fe, window, value


def fixed_value(name: str, line, fe, window):
    """The build's value of parameter port `name` (a constant of the build)."""
    if name == "route":  # a line build's; a route build sets its own (model())
        return ""
    if name == "line":  # a preset by its name, any other line by its TOML text (what the scenario sets)
        return line.name if line.name in line_presets() else line.to_toml()
    if name in {n for n, *_ in LINE_OVERRIDES}:
        obj = line
        for part in name.split("."):
            obj = getattr(obj, part)
        if obj is None or isinstance(obj, tuple):
            # a line with one stiffness per dropper or an axial stiffness EA has no single value of
            # this port: it keeps its declared start, what the pythonfmu FMU reports while unset
            return next(start for n, _, start, _ in LINE_OVERRIDES if n == name)
        return float(obj)
    if name == "n_spans":
        return int(line.n_spans)
    if name == "window_spans":  # the chosen window; the spans grown behind for the contact points are the build's
        return int(window.chosen_spans)
    if name == "spans_ahead":
        return int(window.spans_ahead)
    if name in ("element_length", "newmark_gamma"):
        return float(getattr(fe, name))
    raise NativeBuildError(f"parameter port {name!r}: the native build does not know which model parameter it is; "
                           f"add it to fmus/catenary_fe_window/native/build.py:fixed_value")


def contact_spread(value: dict) -> float:
    """m, first to last of the build's contact points (n_contacts and contact[k].offset as set at build
    time, else their starts): the spread the build's window holds."""
    n = int(value["n_contacts"])
    if not 1 <= n <= MAX_CONTACTS:
        raise NativeBuildError(f"n_contacts = {value['n_contacts']!r}: a whole number of active contact points, "
                               f"1..{MAX_CONTACTS}")
    off = [float(value[f"contact[{k}].offset"]) for k in range(1, n + 1)]
    if not all(np.isfinite(off)):
        raise NativeBuildError(f"contact offsets {off} m must be finite")
    return max(off) - min(off)


def sized(line, fe, window, spread: float, where: str):
    """The window holding contact points `spread` m apart on `line` (parameters.holding), its size checked
    (parameters.check_size); NativeBuildError naming `where` and the rule."""
    grown = holding(window, spread, float(line.span_length), int(line.n_spans))
    try:
        check_size(line, fe, grown)
    except FEParameterError as e:
        raise NativeBuildError(f"{where}, contact points {spread:g} m apart: {e}") from None
    return grown


# --- step data and limits --------------------------------------------------------------------

def step_data(line, fe, window, system=None) -> tuple[dict, dict]:
    """(arrays the C model reads, {port: (min, max, rule)}), from the Python assembly (or the assembled
    window `system`: a route's section window)."""
    try:
        sysw = assemble_window(line, fe, window) if system is None else system
    except (WindowAssemblyError, ValueError) as e:
        raise NativeBuildError(f"line {line.name!r}, window {window.window_spans} spans: {e}") from None
    L = float(line.span_length)
    law, st = sysw.dropper_law, sysw.statics
    n, nn = sysw.n, sysw.mesh.n_nodes
    nd = window.window_spans * sysw.droppers_per_span
    i64 = np.int64
    f64 = np.ascontiguousarray
    out = {
        "is_route": i64(0), "n": i64(n), "nn": i64(nn), "nd": i64(nd), "nps": i64(sysw.nodes_per_span),
        "ndps": i64(sysw.droppers_per_span), "n_spans": i64(line.n_spans), "spans_behind": i64(window.spans_behind),
        "max_start_span": i64(sysw.max_start_span), "max_it": i64(fe.max_slack_iterations),
        "nseg": i64(law.eb.size), "pinned_ends": i64(window.window_ends == "pinned"),
        "span": np.float64(L), "alpha": np.float64(line.damping_alpha), "wave_speed": np.float64(line.wave_speed()),
        "x_max": np.float64((line.n_spans - 1) * L), "step": np.float64(fe.step),
        # FEWindowCatenary: every trailing contact point keeps TRAILING_MARGIN_SPANS of window behind it
        "room": np.float64((window.spans_behind - TRAILING_MARGIN_SPANS) * L),
        "x_start_default": np.float64(2.0 * L),
        "xn": f64(sysw.mesh.x, dtype=float), "drop_c": f64(sysw.drop_c, dtype=i64),
        "drop_m": f64(sysw.drop_m, dtype=i64), "kj": f64(sysw.dropper_k, dtype=float),
        "eb": f64(law.eb, dtype=float), "Fb": f64(law.Fb, dtype=float), "ks": f64(law.ks, dtype=float),
        "zs_w_full": f64(st.contact[:, 0], dtype=float), "zs_t_full": f64(st.contact[:, 1], dtype=float),
        "T0_full": f64(st.dropper_tension, dtype=float), "e0_full": f64(sysw.dropper_e0, dtype=float),
        "seg0_full": f64(sysw.dropper_seg0, dtype=i64),
    }
    has = np.zeros(4, dtype=i64)
    a = None
    for (left, right), cfg in sysw.configs.items():
        c, ig = 2 * int(left) + int(right), cfg.integ
        has[c] = 1
        a = np.asarray(ig.a, dtype=float)
        out[f"c{c}:tw_m"] = i64(cfg.twisted.m)
        out[f"c{c}:rb_n"] = i64(cfg.blocks.c.size)
        if sysw.dofs_per_node != NDOF_NODE:  # stitch wires: the droppers' upper dofs, then the dummy dofs
            out[f"c{c}:stitch"] = np.concatenate([cfg.drop_m, cfg.dead]).astype(i64)
        rb = cfg.blocks
        for name, arr, t in (("rb_M", rb.M, float), ("rb_K", rb.K, float), ("rb_c", rb.c, float),
                             ("rb_span", rb.span_of, i64), ("tw_L", cfg.twisted.L, float),
                             ("tw_iface", cfg.twisted.iface.ravel(), float), ("Z", ig.Z, float), ("G", ig.G, float),
                             ("z_lo", ig.z_lo, i64), ("z_hi", ig.z_hi, i64), ("dw", cfg.dw, i64),
                             ("dt", cfg.dt, i64)):
            out[f"c{c}:{name}"] = f64(arr, dtype=t)
    out["configs"] = has
    out["newmark_a"] = a
    c = line.wave_speed()
    where = f"a line position within {POSITION_MAX:g} m; a negative x_start means two spans into the line"
    limits = {
        "n_contacts": (1, MAX_CONTACTS, f"a whole number of active contact points, 1..{MAX_CONTACTS}"),
        "step": (fe.step, fe.step, f"the step the build factorised the Newmark matrices for ({fe.step:g} s); another "
                                   f"step needs a rebuild: {REBUILD_HINT} step=VALUE"),
        "speed": (0.0, float(np.nextafter(c, 0.0)),
                  f"finite, >= 0 (the window moves forward only) and below the contact wire's wave speed {c:.4g} m/s "
                  f"(sqrt(T / rho A))"),
        "x_start": (-POSITION_MAX, POSITION_MAX, where),
        **{f"contact[{k}].offset": (-POSITION_MAX, POSITION_MAX, where) for k in range(1, MAX_CONTACTS + 1)},
    }
    return out, limits


# --- a route's step data ----------------------------------------------------------------------

def route_windows(route, fe, window, spread: float = 0.0):
    """(window systems, each section's index into them): the distinct section windows of `route`
    (route_model.section_window_system: the line's window matrices, the section's own static design),
    each assembled once and grown behind for contact points `spread` m apart as FERouteWindowCatenary
    grows them; sections equal but for their name and position share one."""
    systems, keys, index = [], [], []
    for sec in route.sections:
        key = replace(sec, name="", position=0.0)
        if key not in keys:
            keys.append(key)
            try:
                grown = sized(sec.line.with_overrides(n_spans=sec.n_spans), fe, window, spread,
                              f"route {route.name!r}, section {sec.name!r}")
                systems.append(section_window_system(sec, fe, grown))
            except (FEWindowError, WindowAssemblyError) as e:
                raise NativeBuildError(f"route {route.name!r}: {e}") from None
        index.append(keys.index(key))
    return systems, np.asarray(index, dtype=np.int64)


def route_parameters(overrides: dict, port_list: list[Port]):
    """(route, fe, window, runtime values) of a route build (`route` set), as FESlave.route_and_fe reads
    them: the route's sections carry their lines, so line overrides and n_spans are refused; step,
    element_length and newmark_gamma apply to every section."""
    value = codegen.parameter_values(port_list, overrides, "FE window catenary")
    lined = [n for n, *_ in LINE_OVERRIDES if n in overrides] + [n for n in ("line", "n_spans") if n in overrides]
    shown = str(value["route"])[:60]
    if lined:
        raise NativeBuildError(f"route = {shown!r} with {', '.join(lined)} set: a route's sections carry their own "
                               "lines and spans (the route file); these parameters apply to `line` only")
    try:
        route = load_route(str(value["route"]))
    except ValueError as e:
        raise NativeBuildError(f"route = {shown!r}: {e}") from None
    try:
        fe = replace(FEParameters(), **_fe_settings(value, overrides))
        window = WindowParameters(**{k: int(overrides[k]) for k in ("window_spans", "spans_ahead") if k in overrides})
    except (ValueError, TypeError, WindowParameterError) as e:
        raise NativeBuildError(f"overrides {overrides}: {e}") from None
    return route, fe, window, value


def route_step_data(route, fe, window, spread: float = 0.0) -> tuple[dict, dict]:
    """(arrays the C route model reads, limits): every distinct section window's step data under
    `w<i>:` (step_data's names; each window grown for contact points `spread` m apart), each section's
    span along the route and its window."""
    systems, index = route_windows(route, fe, window, spread)
    out = {"is_route": np.int64(1), "n_sections": np.int64(len(route.sections)), "n_windows": np.int64(len(systems)),
           "sec_start": np.array([s.start for s in route.sections]), "sec_end": np.array([s.end for s in route.sections]),
           "sec_window": index}
    for i, sysw in enumerate(systems):
        arrays, _ = step_data(sysw.line, fe, sysw.window, system=sysw)
        out.update({f"w{i}:{k}": a for k, a in arrays.items() if k not in ("is_route", "room", "x_start_default")})
    first = route.sections[0]
    c = min(s.line.wave_speed() for s in route.sections)
    # route_model.FERouteWindowCatenary: where contact points may be, their spread, the default start
    out.update({"x_min": np.float64(route.start), "x_max": np.float64(route.end - route.sections[-1].spans[-1]),
                # the spread every section's window holds
                "room": np.float64(min(max((systems[i].window.spans_behind - TRAILING_MARGIN_SPANS) * min(s.spans), 0.0)
                                       for s, i in zip(route.sections, index))),
                "x_start_default": np.float64(route.start + sum(first.spans[:2])), "wave_speed": np.float64(c)})
    _, limits = step_data(systems[0].line, fe, systems[0].window, system=systems[0])
    limits["speed"] = (0.0, float(np.nextafter(c, 0.0)),
                       f"finite, >= 0 (the window moves forward only) and below the lowest contact-wire wave speed of "
                       f"the route's sections {c:.4g} m/s (sqrt(T / rho A))")
    return out, limits


# --- the FMU ---------------------------------------------------------------------------------

def model(preset: str | None = None, overrides: dict | None = None) -> codegen.NativeModel:
    """The native model of a build (see the module docstring); `preset` names the line preset."""
    overrides = dict(overrides or {})
    if preset is not None:
        if "line" in overrides and overrides["line"] != preset:
            raise NativeBuildError(f"preset = {preset!r} and override line = {overrides['line']!r} disagree")
        overrides["line"] = preset
    port_list = window_ports()
    if overrides.get("route"):
        return route_model(overrides, port_list)
    line, fe, window, value = parameters(overrides, port_list)
    window = sized(line, fe, window, contact_spread(value), f"line {line.name!r}")
    arrays, limits = step_data(line, fe, window)
    constants, starts = SPEC.split(port_list, lambda port: fixed_value(port.name, line, fe, window),
                                   lambda port: float(fe.step) if port.name == "step" else value[port.name])
    description = (f"FE moving-window catenary, native C build: line {line.name} ({line.n_spans}-span section), window "
                   f"of {window.window_spans} spans ({window.spans_ahead} ahead), elements <= {fe.element_length:g} m, "
                   f"{int(arrays['n'])} dofs, step {fe.step:g} s")
    return SPEC.model(description=description, ports=port_list, constants=constants, starts=starts, arrays=arrays,
                      limits=limits, cflags=EXTRA_CFLAGS)


def route_model(overrides: dict, port_list: list[Port]) -> codegen.NativeModel:
    """The native model of a route build: the route and the window's parameters fixed, a line's
    parameters at their declared starts (a route's sections carry their own)."""
    route, fe, window, value = route_parameters(overrides, port_list)
    arrays, limits = route_step_data(route, fe, window, contact_spread(value))
    fixed = {"route": str(value["route"]), "window_spans": int(window.window_spans),
             "spans_ahead": int(window.spans_ahead), "element_length": float(fe.element_length),
             "newmark_gamma": float(fe.newmark_gamma)}
    constants, starts = SPEC.split(port_list, lambda port: fixed.get(port.name, port.start),
                                   lambda port: float(fe.step) if port.name == "step" else value[port.name])
    description = (f"FE moving-window catenary, native C build: route {route.name} ({len(route.sections)} sections, "
                   f"{int(arrays['n_windows'])} distinct section windows), a window of {window.window_spans} spans "
                   f"({window.spans_ahead} ahead) per section under the pantograph, elements <= {fe.element_length:g} m, "
                   f"step {fe.step:g} s")
    return SPEC.model(description=description, ports=port_list, constants=constants, starts=starts, arrays=arrays,
                      limits=limits, cflags=EXTRA_CFLAGS)


def build(out_dir, preset: str | None = None, overrides: dict | None = None, *, platforms=tuple(PLATFORMS),
          use_system_compiler: bool = False, fmu_name: str | None = None, embedded: bool = False,
          fmi_version: int = 2) -> Path:
    """Build `<out_dir>/catenary_fe_window_native.fmu` (FMI 3.0: `catenary_fe_window_native_fmi3.fmu`) for
    line `preset` (default the port's, c270) and `overrides` {parameter port name: value}; returns its path."""
    return SPEC.build(model(preset, overrides), out_dir, platforms=platforms, use_system_compiler=use_system_compiler,
                      fmu_name=fmu_name, embedded=embedded, fmi_version=fmi_version)
