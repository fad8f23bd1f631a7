"""Function lengths, read from the syntax trees (ast) of every Python file of the tree (fmus,
orchestrator, tests, benchmarks), nothing imported: no function is over 100 lines, and one over 80
lines says why beside it, in a comment on the line above it (above its decorators):

    # long function: a numba kernel, the hot loop whose stages share its locals

Such a comment is a declaration of what the function is (a table, a kernel, a sequence of panels);
one above a function of 80 lines or fewer is stale and is refused too. A function's length runs
from its `def` line to its last line, docstring and comments included.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = ("fmus", "orchestrator", "tests", "benchmarks")
MAX_LINES = 100  # no function longer
EXPLAINED_LINES = 80  # a function longer says why
MARKER = "# long function:"


def python_files() -> list[Path]:
    return sorted(f for folder in FOLDERS for f in (ROOT / folder).rglob("*.py") if "__pycache__" not in f.parts)


def functions(source: str, name: str = "<source>") -> list[tuple[str, int, int, str | None]]:
    """(qualified name, def line, length in lines, the reason of its marker or None) of every
    function of `source`, methods and nested functions included."""
    lines = source.splitlines()
    out = []

    def visit(node, prefix):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                first = min([child.lineno] + [d.lineno for d in child.decorator_list])
                above = lines[first - 2].strip() if first >= 2 else ""
                reason = above[len(MARKER):].strip() if above.startswith(MARKER) else None
                out.append((prefix + child.name, child.lineno, child.end_lineno - child.lineno + 1, reason))
                visit(child, prefix + child.name + ".")
            elif isinstance(child, ast.ClassDef):
                visit(child, prefix + child.name + ".")
            else:
                visit(child, prefix)

    visit(ast.parse(source, name), "")
    return out


def problems(source: str, name: str = "<source>") -> list[str]:
    """What breaks the rule in `source`: each function too long, unexplained or marked without need."""
    out = []
    for fn, line, n, reason in functions(source, name):
        where = f"{name}:{line} {fn} ({n} lines)"
        if n > MAX_LINES:
            out.append(f"{where}: over {MAX_LINES} lines; split it")
        elif n > EXPLAINED_LINES and not reason:
            out.append(f"{where}: over {EXPLAINED_LINES} lines without '{MARKER} <why>' on the line above it")
        elif n <= EXPLAINED_LINES and reason is not None:
            out.append(f"{where}: '{MARKER}' above a function of at most {EXPLAINED_LINES} lines")
    return out


def _body(n: int, indent: int = 4) -> str:
    """The n - 1 lines after a def line, so that the function is n lines long."""
    return "".join(f"{' ' * indent}x{i} = {i}\n" for i in range(n - 1))


def test_the_reader_counts_lines_and_finds_the_marker_above_decorators():
    """The check itself on crafted sources: lengths from def to the last line, a method and a nested
    function found, a marker above a decorator read, each breach named."""
    src = ("import functools\n\n"
           f"def short():\n{_body(80)}\n"
           f"# long function: a table written out\n@functools.cache\ndef explained():\n{_body(81)}\n"
           f"def unexplained():\n{_body(81)}\n"
           f"# long function: no need\ndef needless():\n{_body(3)}\n"
           f"class K:\n    def method(self):\n        def inner():\n            pass\n{_body(101, 8)}\n")
    found = {fn: (n, reason) for fn, _, n, reason in functions(src)}
    assert found["short"] == (80, None)
    assert found["explained"] == (81, "a table written out")
    assert found["unexplained"] == (81, None) and found["needless"] == (3, "no need")
    assert found["K.method.inner"][0] == 2 and found["K.method"][0] == 103
    named = problems(src)
    assert len(named) == 3
    assert any("unexplained (81 lines)" in p and MARKER in p for p in named)
    assert any("needless (3 lines)" in p for p in named)
    assert any("K.method (103 lines): over 100" in p for p in named)


FILES = python_files()
# parser() of orchestrator/cli.py is 114 lines; strict, so the mark fails once it is 100 or fewer
_KNOWN: dict = {}  # path -> a pytest mark, for a file whose rule is known to fail


@pytest.mark.parametrize("path", [pytest.param(f, id=str(f.relative_to(ROOT)),
                                               marks=_KNOWN.get(str(f.relative_to(ROOT)), ()))
                                  for f in FILES])
def test_functions_are_short_or_say_why(path):
    found = problems(path.read_text(), str(path.relative_to(ROOT)))
    assert not found, "\n".join(found)


def test_every_folder_is_read():
    """The parametrisation covers the four folders (an empty glob would pass every check)."""
    seen = {f.relative_to(ROOT).parts[0] for f in FILES}
    assert seen == set(FOLDERS)
    assert ROOT / "tests" / "fmi_fuzz_driver.py" in FILES
