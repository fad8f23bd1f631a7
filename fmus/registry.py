"""The models of catenary-hil: one entry per FMU, the one place a model's identity is written.

A `Model` is its scenario word (`[catenary] model = ...`, `[[pantograph]] model = ...`), its FMU
name (the .fmu file name, fmus.build), its role (catenary, pantograph, rig: the shared ports of
fmus/common/ports.py it declares), its builder (a pythonfmu FMU from fmus/<folder>/fmu.py, or a
native C FMU from `<module>.build(out_dir, preset=None, overrides=None, ...)`), the build options a
scenario gives it (a native build fixes its preset, line and parameters), whether its line is
periodic (a run may go on past the tension section), whether it takes a route (and if not, why),
whether it takes the scenario's preset, and the word of its native counterpart. fmus.build, the scenario, the run, the command line, the
studies, the SSP export and the master read it; adding a model is its folder plus one entry here.

This module imports no model and nothing heavy: the scenario reads it before any FMU is built.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import platform
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from .common.fmu_build import COMMON_DIR, BuildError, build_fmu, source_hash

FMUS_DIR = Path(__file__).resolve().parent
HOST_PLATFORM = {"Linux": "linux64", "Windows": "win64", "Darwin": "darwin64"}.get(platform.system(), "linux64")
ROLES = ("catenary", "pantograph", "rig")


def _shown(path: Path) -> str:
    try:
        return str(path.relative_to(FMUS_DIR.parent))
    except ValueError:
        return str(path)


@dataclass(frozen=True)
class PythonFmu:
    """A pythonfmu FMU built from fmus/<folder>/<module>.py."""

    folder: str
    class_name: str | None = None  # None: the one PortSlave subclass in the module
    module: str = "fmu"
    exclude: tuple[str, ...] = ()  # entries of the folder that are not part of this FMU
    uses: tuple[str, ...] = ()  # other model folders under fmus/ whose modules this one imports

    def missing(self) -> str | None:
        src = FMUS_DIR / self.folder / f"{self.module}.py"
        return None if src.is_file() else f"{_shown(src)} does not exist yet"

    OPTIONS = ()  # a pythonfmu FMU takes no build options

    def digest(self, options: dict) -> str:
        return source_hash(FMUS_DIR / self.folder, COMMON_DIR, self.exclude, self.uses)

    def build(self, name: str, out: Path, options: dict) -> Path:
        return build_fmu(FMUS_DIR / self.folder, self.class_name, out, fmu_name=name, module=self.module,
                         exclude=self.exclude, uses=self.uses)


@dataclass(frozen=True)
class NativeFmu:
    """A native FMU whose builder is `<module>.build(out_dir, preset=None, overrides=None) -> Path`."""

    module: str
    sources: tuple[str, ...] = field(default=("catenary_modal",))  # folders under fmus/ it is made from

    def _module_file(self) -> Path:
        return FMUS_DIR.parent / (self.module.replace(".", "/") + ".py")

    def missing(self) -> str | None:
        f = self._module_file()
        return None if f.is_file() else f"{_shown(f)} does not exist yet"

    OPTIONS = ("preset", "overrides", "platforms", "embedded", "fmi_version")

    def digest(self, options: dict) -> str:
        h = hashlib.sha256()
        for folder in self.sources:
            h.update(source_hash(FMUS_DIR / folder, COMMON_DIR).encode())
        h.update(json.dumps({"preset": options.get("preset"), "overrides": options.get("overrides") or {}},
                            sort_keys=True).encode())
        if options.get("platforms"):
            h.update(json.dumps(options["platforms"]).encode())
        if options.get("embedded"):
            h.update(b"embedded")
        if options.get("fmi_version", 2) != 2:
            h.update(f"fmi{options['fmi_version']}".encode())
        return h.hexdigest()

    def build(self, name: str, out: Path, options: dict) -> Path:
        builder = importlib.import_module(self.module)
        extra = {"platforms": tuple(options.get("platforms") or (HOST_PLATFORM,))}
        if options.get("embedded"):
            extra["embedded"] = True
        if options.get("fmi_version", 2) != 2:
            extra["fmi_version"] = options["fmi_version"]
        path = Path(builder.build(out, preset=options.get("preset"), overrides=options.get("overrides") or None,
                                  **extra))
        if not path.is_file():
            raise BuildError(f"{self.module}.build returned {path}, which does not exist")
        return path


# --- the build options a scenario gives a native build (sc: orchestrator.scenario.Scenario) ----

def _modal_native_options(sc, p: int | None = None) -> dict:
    """The modal window's preset, the line and the catenary parameters."""
    return {"preset": sc.catenary_preset, "overrides": {"line": sc.line_parameter(), **sc.catenary_parameters}}


def _fe_window_native_options(sc, p: int | None = None) -> dict:
    """The line (or the route), the window's parameters and the step (no model preset), and the
    contact points where there are several: the build sizes its window for their spread."""
    from .common.ports import contact

    where = {"route": sc.route_parameter()} if sc.route is not None else {"line": sc.line_parameter()}
    contacts = sc.contacts()
    held = {"n_contacts": len(contacts), **{contact(k, "offset"): float(off)
                                            for k, (_, _, off) in enumerate(contacts, 1)}} if len(contacts) > 1 else {}
    return {"overrides": {**where, "step": float(sc.step_s), **held, **sc.catenary_parameters}}


def _pantograph_native_options(sc, p: int | None = 1) -> dict:
    """Pantograph p's preset and parameters; the default preset without parameters is the default
    build (the one `catenary-hil build` makes)."""
    from .pantograph_lumped.parameters import DEFAULT_PRESET
    pan = sc.pantographs[(p or 1) - 1]
    if pan.preset == DEFAULT_PRESET and not pan.parameters:
        return {}
    return {"preset": pan.preset, "overrides": dict(pan.parameters)}


def _rig_native_options(sc, rig: dict | None = None) -> dict:
    """The rig's parameters as the run sets them (orchestrator.cosim.hil_coupling.rig_settings): the
    native rig's build fixes every one but n_strips."""
    return {"overrides": dict(rig or {})}


@dataclass(frozen=True)
class Model:
    """One FMU of catenary-hil and what a scenario needs to know of it (see the module docstring)."""

    word: str | None  # the scenario's word for it ([rig] model for a rig); None: no scenario names it
    fmu: str  # FMU name: the .fmu file name and the key of fmus.build.REGISTRY
    role: str  # catenary | pantograph | rig
    builder: PythonFmu | NativeFmu
    summary: str  # one line for the command line's help and the README's model table
    periodic: bool = False  # its line repeats span by span: a run may go past the tension section
    # takes a route ([catenary] route: it declares ports.catenary_route_ports); a catenary that does
    # not says why in no_route (the scenario's error line)
    routes: bool = False
    no_route: str = ""
    preset: bool = False  # takes the scenario's [catenary] preset (a pantograph's preset always)
    native: str | None = None  # the word of its native (Python-free) counterpart; a native model: itself
    # (scenario, pantograph p; for the rig: its parameter table) -> its build options; None: it takes none
    options: Callable | None = None
    cli_options: bool = False  # a full `catenary-hil build` gives it --preset/--set

    @property
    def is_native(self) -> bool:
        return isinstance(self.builder, NativeFmu)

    def build_options(self, sc, p: int | None = None) -> dict:
        """The build options scenario `sc` (pantograph p) gives this model: {} for a pythonfmu FMU."""
        return self.options(sc, p) if self.options is not None else {}


# why a catenary refuses a route (Model.no_route)
_PERIODIC = "it is periodic by construction: one modal basis of identical spans shifted span by span, so it cannot hold a route's sections, overlaps and varying spans"

MODELS: tuple[Model, ...] = (
    Model("modal", "catenary_modal", "catenary",
          PythonFmu("catenary_modal", "CatenaryModal", exclude=("native",)),
          "modal window over identical spans (pythonfmu, numba)", periodic=True, preset=True, native="native",
          no_route=_PERIODIC),
    Model("fe", "catenary_fe", "catenary", PythonFmu("catenary_fe"),
          "FE of the whole tension section, or of a whole route (pythonfmu, numba)", routes=True),
    # on a route it takes each section's FE static design from catenary_fe/route.py
    Model("fe-window", "catenary_fe_window", "catenary",
          PythonFmu("catenary_fe_window", exclude=("native",), uses=("catenary_fe",)),
          "FE moving window, on a line or a route (pythonfmu, numba)", native="fe-window-native", routes=True),
    # the build fixes its preset, line and line/model parameters (--preset/--set of `catenary-hil build`)
    Model("native", "catenary_modal_native", "catenary", NativeFmu("fmus.catenary_modal.native.build"),
          "the modal window in C (Python-free)", periodic=True, preset=True, native="native",
          options=_modal_native_options, cli_options=True, no_route=_PERIODIC),
    # the build fixes its line, window and step; --preset/--set reach it only when it is named with --only
    Model("fe-window-native", "catenary_fe_window_native", "catenary",
          NativeFmu("fmus.catenary_fe_window.native.build", sources=("catenary_fe_window",)),
          "the FE moving window in C (Python-free), on a line or a route", native="fe-window-native",
          options=_fe_window_native_options, routes=True),
    Model("lumped", "pantograph_lumped", "pantograph",
          PythonFmu("pantograph_lumped", "PantographLumped", exclude=("native",)),
          "lumped-mass pantograph (pythonfmu)", preset=True, native="native"),
    # the build fixes the pantograph preset, its body, uplift and hw.* parameters
    Model("native", "pantograph_lumped_native", "pantograph",
          NativeFmu("fmus.pantograph_lumped.native.build", sources=("pantograph_lumped",)),
          "the lumped-mass pantograph in C (Python-free)", preset=True, native="native",
          options=_pantograph_native_options),
    # `[rig] model = ...` picks one; the run inserts it between the catenary and pantograph 1
    Model("python", "hil_rig", "rig", PythonFmu("hil_rig", "HilRigFmu", exclude=("native",)),
          "virtual HIL rig (pythonfmu)", native="native"),
    # the build fixes every rig parameter but n_strips (built per [rig] table, cached by its options)
    Model("native", "hil_rig_native", "rig", NativeFmu("fmus.hil_rig.native.build", sources=("hil_rig",)),
          "the virtual HIL rig in C (Python-free)", native="native", options=_rig_native_options),
)


def models(role: str | None = None) -> list[Model]:
    """The models of `role` (every model when None), in registry order."""
    return [m for m in MODELS if role is None or m.role == role]


def words(role: str) -> list[str]:
    """The scenario words of the models of `role`."""
    return [m.word for m in models(role) if m.word is not None]


def model(role: str, word: str) -> Model:
    """The model of `role` a scenario names `word`; KeyError when there is none."""
    for m in models(role):
        if m.word == word:
            return m
    raise KeyError(f"{role} model {word!r}; known: {', '.join(words(role))}")


def by_fmu(name: str) -> Model:
    """The model whose FMU is `name`; KeyError when none is."""
    for m in MODELS:
        if m.fmu == name:
            return m
    raise KeyError(f"FMU {name!r}; known: {', '.join(m.fmu for m in MODELS)}")


def fmu_name(role: str, word: str) -> str:
    return model(role, word).fmu


# the model a scenario takes when it names none
DEFAULT_CATENARY = "modal"
DEFAULT_PANTOGRAPH = "lumped"
DEFAULT_RIG = "python"
