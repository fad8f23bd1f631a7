"""The C compiler of every catenary-hil build, found one way.

`host_compiler()` is the command that compiles for this machine: $CC when it is set (split as a
shell would: `CC="ccache gcc"`), else gcc, else cc, else zig's cc from the ziglang package (a
dependency) for this machine. The FE window's ctypes core, the rt-bench runner, the C test hosts
and a native build with `use_system_compiler` use it.

`zig_compiler(target)` is zig's cc for one zig target (`x86_64-linux-gnu.2.17`,
`x86_64-windows-gnu`, `x86_64-macos`), None without the ziglang package. The shipped binaries need
it: the pythonfmu guard and the native FMUs' linux64 binary against glibc 2.17 (RHEL 7 and later,
which no host gcc can target), and the win64 and darwin64 cross builds. `shipped_compiler(target)`
is that one, or the host compiler without zig (the binary then needs this machine's glibc); $CC does
not change a shipped binary, so that a CC set for other work cannot raise the glibc it needs.
"""

from __future__ import annotations

import os
import platform
import shlex
import shutil
import sys
from importlib.util import find_spec

HOST_COMPILERS = ("gcc", "cc")
# The oldest glibc the shipped linux64 binaries (the guard, the native FMUs) need: RHEL 7, Ubuntu 14.04
GLIBC_TARGET = "x86_64-linux-gnu.2.17"


class CompilerError(RuntimeError):
    """No C compiler for a build; the message says what was looked for and what to install or set."""


def zig_compiler(target: str | None = None) -> list[str] | None:
    """zig's cc for `target` (None: this machine), or None when the ziglang package is missing."""
    if find_spec("ziglang") is None:
        return None
    if target is None and sys.platform.startswith("linux"):
        target = f"{platform.machine()}-linux-gnu"
    return [sys.executable, "-m", "ziglang", "cc"] + (["-target", target] if target else [])


def host_compiler() -> list[str]:
    """The C compiler command for binaries that run on this machine (module docstring)."""
    cc = os.environ.get("CC", "").strip()
    if cc:
        cmd = shlex.split(cc)
        if shutil.which(cmd[0]) is None:
            raise CompilerError(f"CC = {cc!r}: {cmd[0]!r} is not a command on PATH (unset CC to use gcc, cc or zig)")
        return cmd
    for name in HOST_COMPILERS:
        path = shutil.which(name)
        if path:
            return [path]
    zig = zig_compiler()
    if zig is None:
        raise CompilerError("no C compiler: CC is not set, gcc and cc are not on PATH and the ziglang package "
                            "is not installed (pip install ziglang)")
    return zig


def shipped_compiler(target: str) -> list[str]:
    """zig's cc for `target`, else the host compiler (module docstring)."""
    return zig_compiler(target) or host_compiler()
