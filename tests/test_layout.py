"""The house rules of the source tree (DESIGN.md §2): who may import whom, and no import circles.

Read statically from the source (every ``import`` and ``from … import``, including those inside
functions), so a lazy import that closes a circle is caught as well as a top-level one.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("protocol", "world", "seeker", "supporter", "tools")


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for p in (ROOT / pkg).rglob("*.py"):
            name = ".".join(p.relative_to(ROOT).with_suffix("").parts)
            out[name.removesuffix(".__init__")] = p
    return out


def _imports(name: str, path: Path, known: dict[str, Path]) -> set[str]:
    """The modules of ours (and the top-level names of third-party ones) ``name`` imports."""
    pkg = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = pkg.split(".")[: len(pkg.split(".")) - (node.level - 1)]
                base = ".".join([*parts, base] if base else parts)
            cands = [base, *(f"{base}.{a.name}" for a in node.names)]
        elif isinstance(node, ast.Import):
            cands = [a.name for a in node.names]
        else:
            continue
        for c in cands:
            if c in known:
                found.add(c)
            elif c and c.split(".")[0] not in PACKAGES:
                found.add(c.split(".")[0])
    found.discard(name)
    return found


MODULES = _modules()
GRAPH = {m: _imports(m, p, MODULES) for m, p in MODULES.items()}


def _top(m: str) -> str:
    return m.split(".")[0]


def test_no_import_circles() -> None:
    """Tarjan's strongly connected components over our modules: every one is a single module."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    circles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in GRAPH[v] & MODULES.keys():
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                circles.append(sorted(comp))

    for v in sorted(MODULES):
        if v not in index:
            visit(v)
    assert circles == []


def test_dependency_rules() -> None:
    """seeker and supporter share only protocol; protocol and the robots never import tools."""
    allowed = {
        "protocol": {"protocol"},
        "seeker": {"protocol", "seeker"},
        "supporter": {"protocol", "supporter"},
        "world": {"protocol", "world"},
    }
    broken = [
        (m, d)
        for m, deps in GRAPH.items()
        for d in deps
        if _top(m) in allowed and _top(d) in PACKAGES and _top(d) not in allowed[_top(m)]
    ]
    assert broken == []


def test_protocol_uses_only_its_libraries() -> None:
    """The contract both robots share needs nothing but numerics (and their compiler), msgpack and
    the stdlib."""
    third = {"numpy", "scipy", "clarabel", "daqp", "numba", "msgpack"}  # numba: compiled kernels
    std = set(sys.stdlib_module_names)
    odd = {
        (m, d)
        for m, deps in GRAPH.items()
        if _top(m) == "protocol"
        for d in deps
        if _top(d) != "protocol" and d not in third | std
    }
    assert odd == set()


def test_the_graph_sees_lazy_imports() -> None:
    """The checks above would pass vacuously if function-level imports were not read."""
    assert "world.rosmap" in GRAPH["world.maps"]  # imported inside load_ros_map / read_map
    assert "tools.recording.evidence" in GRAPH["tools.recording.doctor"]  # in commap_problems
