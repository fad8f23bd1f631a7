"""The shape of the code, read from its syntax trees (ast), nothing imported: no import cycle
between the modules of fmus/ and orchestrator/ (imports inside functions count: a lazy import
hides a cycle, it does not remove it), the shared floor fmus/common imports nothing of fmus/
outside itself (no arrow up into a model package or the registry), the orchestrator's layers
import one way, and no function is over 100 lines."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("fmus", "orchestrator")
MAX_FUNCTION_LINES = 100


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for f in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(f.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = f
    return out


MODULES = _modules()


def _known(name: str) -> str | None:
    """The module of ours that `import name` loads last (a package's module, or the package)."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def imports(module: str) -> dict[str, int]:
    """{module of ours it imports: line of the first such import}, at any depth of the file."""
    path = MODULES[module]
    here = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    found: dict[str, int] = {}
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        targets = []
        if isinstance(node, ast.Import):
            targets = [_known(a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = ".".join(here[:len(here) - node.level + 1] + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else _known(base) for a in node.names]
        for t in targets:
            # a module's own package (loaded before it anyway) is no arrow
            if t is not None and t != module and not module.startswith(t + "."):
                found.setdefault(t, node.lineno)
    return found


GRAPH = {m: imports(m) for m in MODULES}


def cycles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, on, stack, out = {}, {}, set(), [], []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_the_reader_sees_a_cycle_and_an_arrow_up():
    """The check itself: a crafted graph with a lazy import back is one cycle of its two modules."""
    g = {"fmus.common.line": {"fmus.common.fe.static": 428}, "fmus.common.fe.static": {"fmus.common.line": 20},
         "fmus.catenary_fe.fmu": {"fmus.common.fe.static": 1}}
    assert cycles(g) == [["fmus.common.fe.static", "fmus.common.line"]]
    # imports inside a function are read, relative ones resolved against the package
    assert "fmus.common.fe.static" in GRAPH["fmus.catenary_modal.assembly"]
    assert "fmus.common.line" in GRAPH["fmus.common.fe.static"]


def test_no_import_cycle():
    found = cycles(GRAPH)
    assert not found, "import cycles: " + "; ".join(" <-> ".join(c) for c in found)


def test_the_shared_floor_imports_nothing_above_it():
    up = [f"{m} -> {t} (line {line})" for m, ts in GRAPH.items() if m.startswith("fmus.common")
          for t, line in ts.items() if not t.startswith("fmus.common")]
    assert not up, "fmus/common imports from above it: " + "; ".join(up)


# The orchestrator's layers (orchestrator/<layer>/) and the layers and top-level modules each may
# import: results and statistics know nothing of a run, the co-simulation nothing of studies or
# reports, reports read results only.
LAYERS = {
    "analysis": set(),
    "cosim": {"analysis", "scenario"},
    "reports": {"analysis", "scenario"},
    "exports": {"analysis", "cosim", "scenario", "run"},
    "study": {"analysis", "cosim", "reports", "scenario", "run"},
}


def layer(module: str) -> str | None:
    """The layer of an orchestrator module (its folder under orchestrator/), or its own name for a
    top-level one (scenario, run, cli); None outside the orchestrator."""
    parts = module.split(".")
    if parts[0] != "orchestrator" or len(parts) < 2:
        return None
    return parts[1]


def layer_breaches(graph: dict[str, dict[str, int]]) -> list[str]:
    out = []
    for m, ts in graph.items():
        own = layer(m)
        if own not in LAYERS:
            continue
        for t, line in ts.items():
            other = layer(t)
            if other is not None and other != own and other not in LAYERS[own]:
                out.append(f"{m} -> {t} (line {line}): {own} may import only {sorted(LAYERS[own]) or 'itself'}")
    return out


def test_the_layers_import_one_way():
    crafted = {"orchestrator.analysis.stats": {"orchestrator.cosim.master": 3},
               "orchestrator.reports.plots": {"orchestrator.analysis.stats": 5}}
    assert layer_breaches(crafted) == ["orchestrator.analysis.stats -> orchestrator.cosim.master (line 3): "
                                       "analysis may import only itself"]
    found = layer_breaches(GRAPH)
    assert not found, "imports against the layers: " + "; ".join(found)


@pytest.mark.parametrize("package", PACKAGES)
def test_no_function_over_100_lines(package):
    long = []
    for m, path in MODULES.items():
        if m.split(".")[0] != package:
            continue
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION_LINES:
                    long.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name} ({n} lines)")
    assert not long, "functions over 100 lines: " + "; ".join(long)
