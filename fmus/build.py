"""`catenary-hil build`: the registry of catenary-hil FMUs and their incremental build.

REGISTRY maps an FMU name (the .fmu file name) to its builder, from the model table of
fmus/registry.py (`catenary-hil build --help` lists them): a pythonfmu FMU is built from
fmus/<model>/fmu.py (without its native/ folder); a native C FMU by
`<module>.build(out_dir, preset=None, overrides=None[, embedded=True][, platforms=...]) -> Path`
(imported only when that FMU is built; embedded: the step data compiled into the sources, no
resources/; fmi_version=3: the FMI 3.0 build, `<name>_fmi3.fmu`).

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
import json
import os
import sys
from contextlib import contextmanager
from pathlib import Path

from .common.fmu_build import BuildError
from .registry import FMUS_DIR, HOST_PLATFORM, MODELS, NativeFmu, PythonFmu  # noqa: F401  (re-exported)

try:
    import fcntl
except ImportError:  # not POSIX: builds are not serialised between processes
    fcntl = None

DEFAULT_OUT = "build/fmus"


def fmu_dir() -> Path:
    """Where a run builds and finds its FMUs: $CATENARY_HIL_FMUS, else DEFAULT_OUT (relative to the
    current folder)."""
    return Path(os.environ.get("CATENARY_HIL_FMUS", DEFAULT_OUT))
STAMP_VERSION = "1"  # bump when the build procedure changes what an FMU contains
# the FMI 2.0 platform folders a native FMU can carry binaries for
ALL_PLATFORMS = ("darwin64", "linux64", "win64")


class MissingFmu(BuildError):
    """A registered FMU whose sources are not there (yet)."""


REGISTRY: dict[str, PythonFmu | NativeFmu] = {m.fmu: m.builder for m in MODELS}
# the native FMUs a full `catenary-hil build` gives the --preset/--set of the command line
DEFAULT_OPTIONED = tuple(m.fmu for m in MODELS if m.cli_options)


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
        native = isinstance(entry, NativeFmu) and (n in DEFAULT_OPTIONED or bool(only))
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
        if v.strip().lower() in ("true", "false"):  # a Boolean parameter, as TOML writes it
            out[k.strip()] = v.strip().lower() == "true"
            continue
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
