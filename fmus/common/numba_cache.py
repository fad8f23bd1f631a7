"""Load a model's numba kernels so that `@njit(cache=True)` hits across FMU instantiations.

An FMU's resources are unpacked afresh (new folder, new file times) every time an importer loads
it, and numba keys its on-disk cache on the source file's path and modification time: kernels
imported from the unpacked folder would recompile in every new process. `load_kernels(path)`
copies the kernels file once to a stable per-user place keyed by its content,

    $CATENARY_HIL_CACHE/kernels/<sha256[:16]>/<name>.py   (default ~/.cache/catenary-hil)

and imports it from there under a unique module name (`cathil_kernels_<name>_<hash>`), so the
path, the file time and therefore numba's index stay the same for the same source, and two FMUs
(or two versions of one) never share a module. numba writes its cache next to that copy
(`__pycache__`, its in-tree locator), and when numba is not imported yet and NUMBA_CACHE_DIR is
unset, NUMBA_CACHE_DIR is pointed at `<cache>/numba` as well, so nothing lands elsewhere.

Usage (in fmus/<model>/model.py)::

    from ..common.numba_cache import KernelsFile

    kernels = KernelsFile(__file__)   # fmus/<model>/kernels.py: kernels() loads it once per process

The handle copies the file when the model module is imported: an importer may remove an FMU's
unpacked folder while the process goes on, and the one interpreter keeps the module imported from
the first folder (pythonfmu), so a kernels file first needed later is read from the copy.

A kernels.py must be self-contained: it imports only numpy, numba and math (no relative
imports), because it is loaded outside its package.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
import tempfile
from pathlib import Path
from types import ModuleType


def cache_root() -> Path:
    """Per-user cache folder: $CATENARY_HIL_CACHE, else $XDG_CACHE_HOME/catenary-hil, else ~/.cache/catenary-hil."""
    env = os.environ.get("CATENARY_HIL_CACHE")
    if env:
        return Path(env).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "catenary-hil"


def stable_copy(path: Path) -> tuple[Path, str]:
    """The stable per-user copy of `path` (created once, atomically) and its content hash."""
    src = Path(path)
    data = src.read_bytes()
    digest = hashlib.sha256(data).hexdigest()[:16]
    folder = cache_root() / "kernels" / digest
    dest = folder / src.name
    if not dest.exists():
        folder.mkdir(parents=True, exist_ok=True)
        # write then link: concurrent processes never see a half-written file, and the first
        # complete copy keeps its mtime (numba's cache stamp) for good
        fd, tmp = tempfile.mkstemp(dir=folder, suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        try:
            os.link(tmp, dest)  # atomic and never replaces: a concurrent first copy wins, intact
        except FileExistsError:
            pass
        except OSError:  # a filesystem without hard links
            if not dest.exists():
                os.replace(tmp, dest)
        finally:
            Path(tmp).unlink(missing_ok=True)
    return dest, digest


def load_kernels(path) -> ModuleType:
    """Import the kernels file `path` from its stable per-user copy (see the module docstring)."""
    src = Path(path)
    if not src.is_file():
        raise FileNotFoundError(f"kernels file {src} does not exist")
    return _import_copy(src.stem, *stable_copy(src))


def _import_copy(stem: str, dest: Path, digest: str) -> ModuleType:
    """Import the stable copy `dest` of kernels file `stem` (content hash `digest`), once per process."""
    name = f"cathil_kernels_{stem}_{digest}"
    if name in sys.modules:
        return sys.modules[name]
    if "numba" not in sys.modules and not os.environ.get("NUMBA_CACHE_DIR"):
        os.environ["NUMBA_CACHE_DIR"] = str(cache_root() / "numba")
    spec = importlib.util.spec_from_file_location(name, dest)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise
    return module


class KernelsFile:
    """The kernels file `name` beside `module_file`, copied to its stable place now (stable_copy);
    calling the handle imports it from there once per process (load_kernels), even after the
    folder it came from is gone."""

    def __init__(self, module_file: str, name: str = "kernels.py"):
        self.source = Path(module_file).with_name(name)
        self._copy = stable_copy(self.source) if self.source.is_file() else None
        self._module: ModuleType | None = None

    def __call__(self) -> ModuleType:
        if self._module is None:
            if self._copy is None:
                raise FileNotFoundError(f"kernels file {self.source} does not exist")
            self._module = _import_copy(self.source.stem, *self._copy)
        return self._module
