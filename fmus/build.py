"""`catenary-hil build`: the registry of catenary-hil FMUs and their incremental build.

REGISTRY maps an FMU name (the .fmu file name) to its builder:
- 'catenary_modal'        pythonfmu, fmus/catenary_modal/fmu.py, class CatenaryModal (without native/)
- 'catenary_fe'           pythonfmu, fmus/catenary_fe/fmu.py (its one PortSlave subclass)
- 'catenary_fe_window'    pythonfmu, fmus/catenary_fe_window/fmu.py (the FE library is fmus/common/fe)
- 'pantograph_lumped'     pythonfmu, fmus/pantograph_lumped/fmu.py, class PantographLumped (without native/)
- 'hil_rig'               pythonfmu, fmus/hil_rig/fmu.py, class HilRigFmu
- 'catenary_modal_native' native C, `fmus.catenary_modal.native.build.build(out_dir, preset=None,
                          overrides=None[, embedded=True][, platforms=...]) -> Path` (imported only
                          when that FMU is built; embedded: the step data compiled into the sources,
                          no resources/; fmi_version=3: the FMI 3.0 build, `<name>_fmi3.fmu`)
- 'catenary_fe_window_native' native C, `fmus.catenary_fe_window.native.build.build` (same signature;
                          the line and the window's parameters as overrides)
- 'pantograph_lumped_native' native C, `fmus.pantograph_lumped.native.build.build` (same signature;
                          the pantograph preset, its body, uplift and hw.* parameters as overrides)

`ensure(names, out, options)` returns {name: path}. The build options (a native build's preset,
overrides and platforms) are the only truth of which FMU a caller gets: the FMU of the default
options is `out/<name>.fmu`; that of other options `out/variants/<name>-<digest>/<name>.fmu`, the
digest being that of the options (`options_digest`). So builds for two presets never overwrite
each other, and a caller never reads another's model. An FMU is rebuilt only when its sources or
options changed: the SHA-256 of its sources (fmus/common plus its folder) and options is stored
next to it as `<name>.fmu.sha256`. A lock file per FMU file serialises concurrent builds of it
(two test processes, a master and a user). `build_all(out, only)` builds unconditionally. An FMU
whose folder does not exist yet is reported (`MissingFmu`), never a crash.

A native FMU is built for the host platform (HOST_PLATFORM) unless its options name others
(`platforms`, `catenary-hil build --platforms all`): the cross-compiles for win64 and darwin64
take most of a full build and are needed only to ship the FMU to another machine.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import platform
import sys
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from .common.fmu_build import COMMON_DIR, BuildError, build_fmu, source_hash

try:
    import fcntl
except ImportError:  # not POSIX: builds are not serialised between processes
    fcntl = None

FMUS_DIR = Path(__file__).resolve().parent
DEFAULT_OUT = "build/fmus"
STAMP_VERSION = "1"  # bump when the build procedure changes what an FMU contains
# the FMI 2.0 platform folders a native FMU can carry binaries for
ALL_PLATFORMS = ("darwin64", "linux64", "win64")
HOST_PLATFORM = {"Linux": "linux64", "Windows": "win64", "Darwin": "darwin64"}.get(platform.system(), "linux64")


class MissingFmu(BuildError):
    """A registered FMU whose sources are not there (yet)."""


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


REGISTRY: dict[str, PythonFmu | NativeFmu] = {
    # native/: the C build
    "catenary_modal": PythonFmu("catenary_modal", "CatenaryModal", exclude=("native",)),
    "catenary_fe": PythonFmu("catenary_fe"),
    "catenary_fe_window": PythonFmu("catenary_fe_window", exclude=("native",)),
    "pantograph_lumped": PythonFmu("pantograph_lumped", "PantographLumped", exclude=("native",)),
    "catenary_modal_native": NativeFmu("fmus.catenary_modal.native.build"),
    "hil_rig": PythonFmu("hil_rig", "HilRigFmu"),
    # --preset names its line preset; --preset/--set reach it only when it is named with --only
    "catenary_fe_window_native": NativeFmu("fmus.catenary_fe_window.native.build",
                                           sources=("catenary_fe_window",)),
    # --preset names the pantograph preset; --set fixes its body, uplift and hw.* parameters
    "pantograph_lumped_native": NativeFmu("fmus.pantograph_lumped.native.build", sources=("pantograph_lumped",)),
}


def _entry(name: str):
    try:
        return REGISTRY[name]
    except KeyError:
        raise BuildError(f"unknown FMU {name!r}; known: {', '.join(REGISTRY)}") from None


def available() -> list[str]:
    """Registered FMUs whose sources exist."""
    return [n for n, e in REGISTRY.items() if e.missing() is None]


def options(preset: str | None = None, overrides: dict | None = None, platforms=None, embedded: bool = False,
            fmi_version: int = 2) -> dict:
    """The build options in their one spelling: only what differs from the default (no preset, no
    overrides, the host platform only, step data in resources/, FMI 2.0), overrides sorted by name."""
    if fmi_version not in (2, 3):
        raise BuildError(f"fmi_version = {fmi_version!r}: the native FMUs are built for FMI 2 or 3")
    unknown = sorted(set(platforms or ()) - set(ALL_PLATFORMS))
    if unknown:
        raise BuildError(f"platforms {unknown}: the native FMUs are built for {', '.join(ALL_PLATFORMS)}")
    if platforms and sorted(set(platforms)) == [HOST_PLATFORM]:
        platforms = None  # the default
    out = {}
    if preset is not None:
        out["preset"] = str(preset)
    if overrides:
        out["overrides"] = {k: overrides[k] for k in sorted(overrides)}
    if platforms:
        out["platforms"] = sorted(set(platforms))
    if embedded:
        out["embedded"] = True
    if fmi_version != 2:
        out["fmi_version"] = int(fmi_version)
    return out


def options_digest(opts: dict | None) -> str:
    """'' for the default options, else 16 hex digits of the SHA-256 of their one spelling."""
    o = options(**(opts or {}))
    return hashlib.sha256(json.dumps(o, sort_keys=True).encode()).hexdigest()[:16] if o else ""


def fmu_path(name: str, out=DEFAULT_OUT, opts: dict | None = None) -> Path:
    """Where the FMU `name` built with options `opts` lives (see the module docstring; an FMI 3.0
    build is `<name>_fmi3.fmu` in its variant folder)."""
    d = options_digest(opts)
    file = f"{name}_fmi3.fmu" if (opts or {}).get("fmi_version", 2) == 3 else f"{name}.fmu"
    return Path(out) / file if not d else Path(out) / "variants" / f"{name}-{d}" / file


@contextmanager
def _locked(folder: Path, name: str):
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / f".{name}.lock", "w") as lock:
        if fcntl is not None:
            fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            if fcntl is not None:
                fcntl.flock(lock, fcntl.LOCK_UN)


def ensure(names, out=DEFAULT_OUT, opts: dict | None = None, *, force: bool = False) -> dict[str, Path]:
    """{name: .fmu path} of `names` built with options `opts` (build options of a native FMU:
    preset, overrides, platforms), each rebuilt only when its sources or options changed since its
    build (always when force)."""
    if isinstance(names, str):
        names = [names]
    opts = options(**(opts or {}))
    return {n: _ensure_one(n, Path(out), opts, force) for n in names}


def _ensure_one(name: str, out: Path, opts: dict, force: bool) -> Path:
    entry = _entry(name)
    why = entry.missing()
    if why:
        raise MissingFmu(f"cannot build {name}.fmu: {why}")
    unknown = sorted(set(opts) - set(entry.OPTIONS))
    if unknown:
        raise BuildError(f"{name}.fmu takes no build option(s) {unknown}"
                         + (f"; its options: {', '.join(entry.OPTIONS)}" if entry.OPTIONS else ""))
    fmu = fmu_path(name, out, opts)
    stamp = fmu.with_name(fmu.name + ".sha256")
    digest = f"{STAMP_VERSION}:{entry.digest(opts)}"
    with _locked(fmu.parent, name):
        if not force and fmu.is_file() and stamp.is_file() and stamp.read_text().strip() == digest:
            return fmu
        built = entry.build(name, fmu.parent, opts)
        if built.resolve() != fmu.resolve():
            raise BuildError(f"the builder of {name} wrote {built}, not {fmu}")
        stamp.write_text(digest + "\n")
    return fmu


def build_one(name: str, out=DEFAULT_OUT, *, force: bool = True, preset: str | None = None,
              overrides: dict | None = None, embedded: bool = False, fmi_version: int = 2) -> Path:
    """Build FMU `name` into `out` for these options (only if its sources changed when force is False)."""
    return ensure([name], out, options(preset, overrides, embedded=embedded, fmi_version=fmi_version),
                  force=force)[name]


def build_all(out=DEFAULT_OUT, only=None, *, preset=None, overrides=None, embedded=False, fmi_version=2,
              platforms=None, report=print, progress: bool = False) -> dict[str, Path]:
    """Build `only` (default: every registered FMU whose sources exist); {name: path} of those built.
    Missing sources are reported (and raise MissingFmu only when asked for by name). platforms: of
    the native FMUs (default the host's). progress: a progress bar over the FMUs (tqdm, on stderr)."""
    names = list(only) if only else list(REGISTRY)
    built, failed = {}, []
    bar = None
    if progress:
        from tqdm import tqdm
        bar = names = tqdm(names, desc="build", unit="FMU", file=sys.stderr)
        if report is print:  # a line per FMU above the bar, not through it
            report = bar.write
    for n in names:
        if bar is not None:
            bar.set_postfix_str(n)
        entry = _entry(n)
        why = entry.missing()
        if why:
            if only:
                raise MissingFmu(f"cannot build {n}.fmu: {why}")
            report(f"skipped {n}.fmu: {why}")
            continue
        native = isinstance(entry, NativeFmu) and (n == "catenary_modal_native" or bool(only))
        try:
            built[n] = ensure([n], out, options(preset if native else None, overrides if native else None,
                                                platforms if isinstance(entry, NativeFmu) else None,
                                                embedded=embedded and native,
                                                fmi_version=fmi_version if native else 2), force=True)[n]
            report(f"built {built[n]}")
        except BuildError as e:
            failed.append(f"{n}: {e}")
            report(f"FAILED {n}.fmu: {e}")
    if failed:
        raise BuildError("some FMUs failed to build:\n" + "\n".join(failed))
    return built


def _parse_overrides(items) -> dict:
    out = {}
    for item in items or []:
        if "=" not in item:
            raise BuildError(f"--set {item!r}: expected NAME=VALUE")
        k, v = item.split("=", 1)
        try:
            out[k.strip()] = int(v) if v.strip().lstrip("+-").isdigit() else float(v)
        except ValueError:
            out[k.strip()] = v.strip()
    return out


def main(args) -> int:
    """`catenary-hil build [--out DIR] [--only NAME ...] [--preset P] [--set NAME=VALUE ...] [--line FILE] [--embedded] [--fmi3]`."""
    try:
        overrides = _parse_overrides(getattr(args, "set", None))
        if getattr(args, "line", None):
            from .common.line import LineError, load, presets
            try:
                line = load(args.line)
            except LineError as e:
                raise BuildError(f"--line {args.line!r}: {e}") from None
            overrides["line"] = line.name if args.line in presets() else line.to_toml()
        preset = getattr(args, "preset", None)
        only = getattr(args, "only", None) or None
        embedded = bool(getattr(args, "embedded", False))
        fmi_version = 3 if getattr(args, "fmi3", False) else 2
        platforms = getattr(args, "platforms", None) or None
        if platforms and "all" in platforms:
            platforms = list(ALL_PLATFORMS)
        if (preset or overrides or embedded or fmi_version != 2) and only and not any(
                isinstance(_entry(n), NativeFmu) for n in only):
            print("note: --preset/--set/--embedded/--fmi3 apply to the native FMUs only", file=sys.stderr)
        build_all(getattr(args, "out", DEFAULT_OUT), only, preset=preset, overrides=overrides, embedded=embedded,
                  fmi_version=fmi_version, **({"platforms": platforms} if platforms else {}),
                  **({"progress": True} if sys.stderr.isatty() else {}))
    except BuildError as e:
        print(f"catenary-hil build: {e}", file=sys.stderr)
        return 1
    return 0
