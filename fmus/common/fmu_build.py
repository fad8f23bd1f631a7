"""Generic pythonfmu build of a catenary-hil FMU (one model folder + fmus/common).

`build_fmu(model_dir, class_name, out, fmu_name=None, exclude=())`:
1. stages ``fmus/common`` and ``model_dir`` (minus `exclude`, __pycache__, build outputs) into a
   temporary folder as ONE package named ``cathil_<model>_<hash>`` (hash of the sources), so the
   relative imports inside fmus/* resolve there, the FMU runs where catenary-hil is not installed,
   and no two FMUs (or two builds of one FMU) share a module name in the one interpreter
   pythonfmu gives every FMU of a process;
2. writes the top-level slave script ``cathil_<model>_<hash>_slave.py`` that imports the class
   (SLAVE_SCRIPT: it also works around pythonfmu 0.7.0's reference bug in its class lookup);
3. runs pythonfmu's ``FmuBuilder.build_FMU`` in a child process (its imports must not leak into
   the caller, e.g. a master that then loads the FMU) with ``fmus``/``orchestrator`` imports
   blocked, so an absolute import that would break outside the repo fails at build time;
4. puts the guard layer (fmi2_guard.c) in front of pythonfmu's linux64 binary, so a failed
   Python call reaches the importer as fmi2Error, errors are logged even with logging off,
   pythonfmu's exit-time use of freed memory cannot abort the importer, instantiate's arguments
   are checked (this build's GUID, its resources), and a host without Python gets the build's
   libpython (guard_config.h: the GUID, the slave module and `python_facts()`)
   (compiler: fmus.common.compiler.shipped_compiler, zig targeting glibc 2.17, else the host's
   compiler; with none, a warning and the bare pythonfmu binary); the model's README.md goes in
   ``documentation/``;
5. moves the FMU into place atomically (a reader never sees half an FMU).

`class_name=None` takes the one PortSlave subclass of the module. Returns the .fmu path.
`source_hash(model_dir, exclude=())` is the content hash used for the package name and by
fmus/build.py to rebuild only when sources change. Nothing here imports the model.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

from .compiler import GLIBC_TARGET, CompilerError, shipped_compiler

COMMON_DIR = Path(__file__).resolve().parent
GUARD_SOURCE = COMMON_DIR / "fmi2_guard.c"
INNER_LIB = "pythonfmu-export.so"  # name the guard loads from its own folder (see fmi2_guard.c)
_SKIP_DIRS = {"__pycache__", ".pytest_cache", "build", "out"}
_SKIP_SUFFIXES = {".pyc", ".pyo", ".so", ".o", ".fmu"}

DEFAULT_OPTIONS = {
    "canGetAndSetFMUstate": True,  # PortSlave saves the model's arrays in the state
    "canSerializeFMUstate": True,
}


class BuildError(RuntimeError):
    """An FMU could not be built; the message says which and why."""


def _source_files(folder: Path, exclude=()):
    for p in sorted(folder.rglob("*")):
        rel = p.relative_to(folder)
        if any(part in _SKIP_DIRS or part.startswith(".") for part in rel.parts) or rel.parts[0] in exclude:
            continue
        if p.is_file() and p.suffix not in _SKIP_SUFFIXES:
            yield p, rel


def source_hash(model_dir: Path, common_dir: Path = COMMON_DIR, exclude=(), uses=()) -> str:
    """SHA-256 over the file names and contents of common_dir and model_dir (the FMU's sources),
    without the entries of model_dir named in `exclude` (e.g. a sub-package another FMU uses), and
    of the sibling model folders named in `uses` (models whose modules this one imports)."""
    h = hashlib.sha256()
    used = tuple((f"uses/{u}", Path(model_dir).parent / u, ()) for u in uses)
    for tag, folder, skip in (("common", Path(common_dir), ()), ("model", Path(model_dir), tuple(exclude)), *used):
        for p, rel in _source_files(folder, skip):
            h.update(f"{tag}/{rel.as_posix()}\0".encode())
            h.update(p.read_bytes())
            h.update(b"\0")
    return h.hexdigest()


def _stage(model_dir: Path, common_dir: Path, package: str, stage: Path, exclude=(), uses=()) -> None:
    pkg = stage / package
    pkg.mkdir()
    (pkg / "__init__.py").write_text(f'"""catenary-hil FMU package {package} (staged copy of fmus/)."""\n')
    used = tuple((u, model_dir.parent / u, ()) for u in uses)
    for name, folder, skip in (("common", common_dir, ()), (model_dir.name, model_dir, tuple(exclude)), *used):
        dest = pkg / name
        for p, rel in _source_files(folder, skip):
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(p, dest / rel)
        if not (dest / "__init__.py").exists():
            (dest / "__init__.py").write_text("")


_WORKER = r"""
import json, sys
args = json.loads(sys.argv[1])

class _BlockRepoImports:
    # FMU code must reach fmus/common through relative imports; fail here, not in the field
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("fmus", "orchestrator"):
            raise ImportError(f"FMU sources import {name!r} absolutely; inside fmus/* use relative imports "
                              f"(from ..common import ...) so the FMU runs without catenary-hil installed")
        return None

sys.meta_path.insert(0, _BlockRepoImports())
sys.path.insert(0, args["stage"])
from pythonfmu import FmuBuilder
FmuBuilder.build_FMU(args["script"], dest=args["dest"], project_files=[args["package_dir"]], **args["options"])
"""


# The top-level module pythonfmu loads. pythonfmu 0.7.0 (PySlaveInstance findClass) re-executes
# this file on every fmi2Instantiate and then releases a reference to the module's globals that it
# never took (Py_DECREF of PyModule_GetDict's borrowed result); with nothing else holding the dict
# the second instantiation in a process crashes. Each execution therefore keeps one reference for it.
# Every module of the staged package is imported when the FMU loads: an importer may delete the
# unpacked folder of one instance while another instance of the same build (the same package
# name) runs on, and a module imported later, from inside a function, would then not be found.
# The numba kernels files are loaded through fmus/common/numba_cache.py, and the native builders
# are not part of the FMU's model.
SLAVE_SCRIPT = '''"""pythonfmu entry point of {model} (generated by fmus/common/fmu_build.py)."""
globals().setdefault("_refs_for_pythonfmu", []).append(globals())  # see fmus/common/fmu_build.py
import importlib as _importlib
import pkgutil as _pkgutil

import {package} as _package

for _m in _pkgutil.walk_packages(_package.__path__, "{package}."):
    if not (_m.name.endswith(".kernels") or ".native" in _m.name):
        _importlib.import_module(_m.name)
from {package}.{model}.{module} import {cls}
'''


# The guard is built against glibc 2.17, so it adds nothing newer to what an FMU needs; zig (the
# ziglang package) can target a glibc version, a system gcc cannot.
GUARD_TARGET = GLIBC_TARGET


def _compiler() -> list[str] | None:
    """The C compiler for the guard: zig targeting glibc 2.17 (GUARD_TARGET), else the host's (the
    guard then needs the build machine's glibc); None when there is none."""
    try:
        return shipped_compiler(GUARD_TARGET)
    except CompilerError:
        return None


def elf_version_needs(path) -> dict[str, set[str]]:
    """{library: symbol versions} a 64-bit little-endian ELF file needs (its .gnu.version_r
    section), e.g. {"libc.so.6": {"GLIBC_2.2.5", "GLIBC_2.14"}}."""
    import struct

    data = Path(path).read_bytes()
    if data[:4] != b"\x7fELF" or data[4] != 2 or data[5] != 1:
        raise BuildError(f"{path} is not a 64-bit little-endian ELF file")
    shoff, = struct.unpack_from("<Q", data, 0x28)
    shentsize, shnum = struct.unpack_from("<HH", data, 0x3A)
    sections = [struct.unpack_from("<IIQQQQIIQQ", data, shoff + i * shentsize) for i in range(shnum)]
    needs: dict[str, set[str]] = {}
    for sec in sections:
        if sec[1] != 0x6FFFFFFE:  # SHT_GNU_verneed
            continue
        strtab = sections[sec[6]]  # sh_link: the string table
        def name(off, base=strtab[4]):
            end = data.index(b"\0", base + off)
            return data[base + off:end].decode()
        pos = sec[4]
        for _ in range(sec[7] or 1 << 16):  # sh_info: number of entries
            _, cnt, file_off, aux, nxt = struct.unpack_from("<HHIII", data, pos)
            versions = needs.setdefault(name(file_off), set())
            a = pos + aux
            for _ in range(cnt):
                _, _, _, vname, anext = struct.unpack_from("<IHHII", data, a)
                versions.add(name(vname))
                if not anext:
                    break
                a += anext
            if not nxt:
                break
            pos += nxt
    return needs


def c_string(text: str) -> str:
    """`text` as a C string literal (UTF-8, anything but printable ASCII as octal escapes)."""
    out = []
    for b in text.encode():
        ch = chr(b)
        out.append(ch if 32 <= b < 127 and ch not in '"\\?' else f"\\{b:03o}")
    return '"' + "".join(out) + '"'


def python_facts() -> dict[str, str]:
    """What a host without Python needs to run this build's pythonfmu FMUs (fmi2_guard.c): the
    libpython this interpreter uses (its path and soname), its version, its home (sys.base_prefix)
    and the site-packages folders (':'-separated) the FMU's imports come from."""
    import site
    import sysconfig

    soname = sysconfig.get_config_var("INSTSONAME") or sysconfig.get_config_var("LDLIBRARY") or ""
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    path = str(Path(libdir) / soname) if soname and (Path(libdir) / soname).exists() else soname
    paths = [p for p in site.getsitepackages() + [site.getusersitepackages()] if Path(p).is_dir()]
    return {"LIBPYTHON": path, "LIBPYTHON_SONAME": soname, "PYTHON_VERSION": sysconfig.get_python_version(),
            "PYTHONHOME": sys.base_prefix, "PYTHONPATH": os.pathsep.join(dict.fromkeys(paths))}


def guard_config(guid: str, slave_module: str) -> str:
    """guard_config.h of one FMU's guard: its GUID and slave module, and python_facts()."""
    facts = {"GUID": guid, "SLAVE_MODULE": slave_module, **python_facts()}
    lines = ["/* Generated by fmus/common/fmu_build.py: the build facts fmi2_guard.c checks and loads. */"]
    lines += [f"#define GUARD_{k} {c_string(v)}" for k, v in facts.items()]
    return "\n".join(lines) + "\n"


def _fmu_identity(fmu: Path) -> tuple[str, str]:
    """(GUID, slave module) of a pythonfmu FMU: modelDescription.xml and resources/slavemodule.txt."""
    import xml.etree.ElementTree as ET

    with zipfile.ZipFile(fmu) as z:
        guid = ET.fromstring(z.read("modelDescription.xml")).get("guid") or ""
        module = z.read("resources/slavemodule.txt").decode().strip()
    if not guid or not module:
        raise BuildError(f"{fmu.name}: pythonfmu wrote no GUID or no slave module")
    return guid, module


def compile_guard(out: Path, guid: str, slave_module: str) -> Path | None:
    """Compile fmi2_guard.c for the FMU of `guid` and `slave_module` into the shared library `out`;
    None when no C compiler is available."""
    cc = _compiler()
    if cc is None or sys.platform != "linux":
        return None
    import fmpy

    include = Path(fmpy.__file__).parent / "c-code"
    (out.parent / "guard_config.h").write_text(guard_config(guid, slave_module))
    cmd = cc + ["-shared", "-fPIC", "-O2", "-Wall", "-Wextra", "-Werror", f"-I{include}", f"-I{out.parent}",
                str(GUARD_SOURCE), "-o", str(out), "-ldl"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise BuildError(f"compiling {GUARD_SOURCE.name} failed ({' '.join(cmd)}):\n{res.stderr}")
    return out


def _postprocess(fmu: Path, model_dir: Path, work: Path) -> bool:
    """Insert the guard in front of pythonfmu's linux64 binary and add documentation; True if guarded."""
    guard = compile_guard(work / "guard.so", *_fmu_identity(fmu))
    if guard is None:
        import warnings

        warnings.warn(f"{fmu.name}: no C compiler for the FMI guard layer (CC, gcc, cc or the ziglang "
                      f"package); the FMU reports model errors only in its log and as fmi2Discard from doStep")
    readme = model_dir / "README.md"
    tmp = fmu.with_suffix(".fmu.tmp")
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            parts = item.filename.split("/")
            if guard and len(parts) == 3 and parts[0] == "binaries" and parts[1] == "linux64" and parts[2].endswith(".so"):
                zout.writestr(f"binaries/linux64/{INNER_LIB}", data)
                zout.write(guard, item.filename)
            else:
                zout.writestr(item, data)
        if readme.exists():
            zout.write(readme, "documentation/README.md")
    os.replace(tmp, fmu)
    return guard is not None


def find_slave_class(source: Path) -> str:
    """Name of the one class in `source` deriving (directly) from PortSlave or Fmi2Slave."""
    import ast

    tree = ast.parse(Path(source).read_text(), filename=str(source))
    found = []
    for node in tree.body:
        if isinstance(node, ast.ClassDef):
            bases = {b.attr if isinstance(b, ast.Attribute) else getattr(b, "id", "") for b in node.bases}
            if bases & {"PortSlave", "Fmi2Slave"}:
                found.append(node.name)
    if len(found) != 1:
        raise BuildError(f"{source} must define exactly one slave class deriving from PortSlave; found {found or 'none'}")
    return found[0]


def build_fmu(model_dir, class_name: str | None, out_dir, *, fmu_name: str | None = None, module: str = "fmu",
              common_dir=COMMON_DIR, options: dict | None = None, exclude=(), uses=()) -> Path:
    """Build `<out_dir>/<fmu_name or model folder name>.fmu` from class `class_name` (None: the one
    PortSlave subclass) in `<model_dir>/<module>.py`; see the module docstring. Returns the FMU path.
    `exclude`: entries of model_dir left out of the FMU (e.g. 'native', the C build's sources).
    `uses`: sibling model folders staged beside it (a model that imports another model's modules).
    The file appears atomically (built elsewhere, then renamed), so a reader never sees half an FMU."""
    model_dir, common_dir, out_dir = Path(model_dir).resolve(), Path(common_dir).resolve(), Path(out_dir)
    if not (model_dir / f"{module}.py").is_file():
        raise BuildError(f"cannot build {model_dir.name}: {model_dir / (module + '.py')} does not exist")
    if class_name is None:
        class_name = find_slave_class(model_dir / f"{module}.py")
    model = model_dir.name
    if not model.isidentifier():
        raise BuildError(f"model folder name {model!r} must be a Python identifier")
    digest = source_hash(model_dir, common_dir, exclude, uses)
    package = f"cathil_{model}_{digest[:10]}"
    out_dir.mkdir(parents=True, exist_ok=True)
    dest = (out_dir / f"{fmu_name or model}.fmu").resolve()
    with tempfile.TemporaryDirectory(prefix=f"cathil_build_{model}_") as tmp:
        work = Path(tmp)
        stage = work / "stage"
        stage.mkdir()
        _stage(model_dir, common_dir, package, stage, exclude, uses)
        script = stage / f"{package}_slave.py"
        script.write_text(SLAVE_SCRIPT.format(model=model, package=package, module=module, cls=class_name))
        built = work / dest.name
        args = {"stage": str(stage), "script": str(script), "dest": str(built), "package_dir": str(stage / package),
                "options": {**DEFAULT_OPTIONS, **(options or {})}}
        env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
        res = subprocess.run([sys.executable, "-c", _WORKER, json.dumps(args)], cwd=stage, env=env,
                             capture_output=True, text=True)
        if res.returncode != 0:
            raise BuildError(f"pythonfmu could not build {dest.name} from {model_dir}/{module}.py "
                             f"class {class_name}:\n{res.stderr.strip()[-4000:]}")
        _postprocess(built, model_dir, work)
        tmp = dest.with_name(f".{dest.name}.{os.getpid()}.tmp")
        shutil.copyfile(built, tmp)
        os.replace(tmp, dest)
    return dest
