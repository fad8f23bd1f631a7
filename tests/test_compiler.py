"""The one C compiler discovery of every build (fmus/common/compiler.py): $CC, else gcc, else cc,
else zig for this machine; the shipped binaries with zig for their target whatever CC says. Each
choice is checked by compiling and running a small program, and no other module finds a compiler
of its own."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

from fmus.common import compiler
from fmus.common.compiler import CompilerError, host_compiler, shipped_compiler, zig_compiler
from fmus.common.fmu_build import GUARD_TARGET

ROOT = Path(__file__).resolve().parents[1]
PROGRAM = '#include <stdio.h>\nint main(void) { printf("%d\\n", ANSWER); return 0; }\n'


def _answer(cmd: list[str], tmp_path: Path, answer: int | None = None) -> str:
    """What a program built by `cmd` prints: ANSWER, defined here or by the command's own flags."""
    src, exe = tmp_path / "answer.c", tmp_path / "answer"
    src.write_text(PROGRAM)
    define = [] if answer is None else [f"-DANSWER={answer}"]
    subprocess.run(cmd + define + [str(src), "-o", str(exe)], check=True, capture_output=True)
    return subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.strip()


def test_cc_with_its_flags_is_the_host_compiler(monkeypatch, tmp_path):
    gcc = shutil.which("gcc") or shutil.which("cc")
    if gcc is None:
        pytest.skip("no gcc or cc on PATH")
    monkeypatch.setenv("CC", f"{gcc}  -DANSWER=7")  # split as a shell would: its flags reach the call
    cmd = host_compiler()
    assert cmd == [gcc, "-DANSWER=7"]
    assert _answer(cmd, tmp_path) == "7"


def test_a_cc_that_is_no_command_is_refused_naming_it(monkeypatch):
    monkeypatch.setenv("CC", "no-such-compiler-xyz -O2")
    with pytest.raises(CompilerError, match=r"CC = 'no-such-compiler-xyz -O2': 'no-such-compiler-xyz' is not a"):
        host_compiler()


def test_without_cc_gcc_comes_first_then_cc_then_zig(monkeypatch, tmp_path):
    monkeypatch.delenv("CC", raising=False)
    found = {"gcc": "/opt/x/gcc", "cc": "/opt/x/cc"}
    monkeypatch.setattr(compiler.shutil, "which", lambda name: found.get(name))
    assert host_compiler() == ["/opt/x/gcc"]
    del found["gcc"]
    assert host_compiler() == ["/opt/x/cc"]
    del found["cc"]
    zig = zig_compiler()
    if zig is None:
        with pytest.raises(CompilerError, match="no C compiler"):
            host_compiler()
        return
    assert host_compiler() == zig
    monkeypatch.undo()
    assert _answer(zig, tmp_path, 5) == "5"  # zig's cc for this machine builds a program that runs here


def test_a_shipped_binary_is_built_with_zig_for_its_target_whatever_cc_says(monkeypatch, tmp_path):
    monkeypatch.setenv("CC", "no-such-compiler-xyz")
    zig = zig_compiler(GUARD_TARGET)
    if zig is None:
        pytest.skip("the ziglang package is not installed")
    assert shipped_compiler(GUARD_TARGET) == zig and zig[-2:] == ["-target", GUARD_TARGET]
    assert _answer(zig, tmp_path, 3) == "3"  # glibc 2.17 is older than this machine's: it runs here


def test_no_other_module_finds_a_compiler_of_its_own():
    """The compiler commands appear in fmus/common/compiler.py only: no `which("gcc")`, no `ziglang cc`."""
    pattern = re.compile(r"""which\(\s*["'](gcc|cc|clang)["']|["']ziglang["']\s*,\s*["']cc["']|\[\s*["']gcc["']""")
    own = ROOT / "fmus" / "common" / "compiler.py"
    found = [f"{f.relative_to(ROOT)}:{n}" for folder in ("fmus", "orchestrator", "tests", "benchmarks")
             for f in sorted((ROOT / folder).rglob("*.py")) if f != own and f.name != Path(__file__).name
             for n, line in enumerate(f.read_text().splitlines(), 1) if pattern.search(line)]
    assert not found, "compiler discovery outside fmus/common/compiler.py: " + ", ".join(found)
