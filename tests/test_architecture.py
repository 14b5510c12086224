"""The layout reads as the data flow: no import cycles between modules, nor between the
top-level stages (sub-packages and modules of ``sinsnav``), imports inside functions included."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "sinsnav"


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def import_graph() -> dict[str, set[str]]:
    """Module -> the sinsnav modules it imports (at module level or inside functions)."""
    files = {_module_name(p): p for p in PKG.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in files.items():
        package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        deps: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[: len(package.split(".")) - node.level + 1]
                    mod = ".".join(base + ([node.module] if node.module else []))
                else:
                    mod = node.module or ""
                for alias in node.names:
                    sub = f"{mod}.{alias.name}"
                    deps.add(sub if sub in files else mod)
            elif isinstance(node, ast.Import):
                deps.update(a.name for a in node.names)
        graph[name] = {d for d in deps if d in files and d != name}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of the graph as a path, or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> list[str] | None:
        state[n] = 1
        stack.append(n)
        for m in sorted(graph.get(n, ())):
            if state.get(m) == 1:
                return [*stack[stack.index(m) :], m]
            if m not in state and (c := visit(m)):
                return c
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state and (c := visit(n)):
            return c
    return None


def stage_graph(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    """The same graph between top-level stages (``sinsnav.nav``, ``sinsnav.pipeline``, ...);
    the package's own ``__init__`` (version only) is left out."""

    def stage(m: str) -> str:
        return ".".join(m.split(".")[:2])

    out: dict[str, set[str]] = {}
    for m, deps in graph.items():
        if m == "sinsnav":
            continue
        out.setdefault(stage(m), set()).update(stage(d) for d in deps if d != "sinsnav")
    return {k: v - {k} for k, v in out.items()}


def test_cycle_finder_finds_a_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_graph_sees_relative_and_function_level_imports():
    g = import_graph()
    assert "sinsnav.errors" in g["sinsnav.types"]
    assert g["sinsnav.readers"], "the registry imports its helpers"


@pytest.mark.parametrize("level", ["modules", "stages"])
def test_no_import_cycle(level):
    g = import_graph()
    if level == "stages":
        g = stage_graph(g)
    cycle = find_cycle(g)
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


# --------------------------------------------------------------------------------------------
# Function length

MAX_FUNCTION_LINES = 100
NUMBA_DECORATORS = {"njit", "jit", "vectorize", "guvectorize"}


def _decorator_name(d: ast.expr) -> str:
    """``njit`` for ``@njit``, ``@numba.njit``, ``@njit(cache=True)``, ..."""
    if isinstance(d, ast.Call):
        d = d.func
    if isinstance(d, ast.Attribute):
        return d.attr
    return d.id if isinstance(d, ast.Name) else ""


def function_lengths(source: str, module: str) -> dict[str, int]:
    """Qualified name -> lines (``def`` to the last line, docstring included, decorators not)
    of every function and method in the source, nested ones on their own, numba kernels
    (decorated with njit, jit, vectorize or guvectorize) left out."""
    out: dict[str, int] = {}

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                name = f"{prefix}.{child.name}"
                if not {_decorator_name(d) for d in child.decorator_list} & NUMBA_DECORATORS:
                    assert child.end_lineno is not None
                    out[name] = child.end_lineno - child.lineno + 1
                visit(child, name)
            elif isinstance(child, ast.ClassDef):
                visit(child, f"{prefix}.{child.name}")
            else:
                visit(child, prefix)

    visit(ast.parse(source), module)
    return out


def long_functions() -> dict[str, int]:
    """The functions of sinsnav/ and cli/ over MAX_FUNCTION_LINES that are not numba kernels."""
    out: dict[str, int] = {}
    for top in ("sinsnav", "cli"):
        for path in sorted((ROOT / top).rglob("*.py")):
            lengths = function_lengths(path.read_text(), _module_name(path))
            out.update({k: n for k, n in lengths.items() if n > MAX_FUNCTION_LINES})
    return out


def test_function_lengths_counts_and_exempts():
    body = "\n".join(f"    x{i} = {i}" for i in range(120))
    src = (
        f"import numba\nfrom numba import njit\n\n@njit(cache=True)\ndef kernel():\n{body}\n\n"
        f"@numba.jit\ndef kernel2():\n{body}\n\n"
        f"class A:\n    def method(self):\n        def inner():\n            return 1\n"
        f"        return inner\n\n@staticmethod\ndef plain():\n{body}\n"
    )
    got = function_lengths(src, "m")
    assert got == {"m.A.method": 4, "m.A.method.inner": 2, "m.plain": 121}


def test_no_function_over_100_lines():
    long = long_functions()
    assert not long, f"functions over {MAX_FUNCTION_LINES} lines (not numba kernels): {long}"


def test_no_issue_numbers_in_code():
    """Comments and docstrings say why, not which issue asked: no "issue N" in the code."""
    import re

    pat = re.compile(r"\bissues? \d+", re.IGNORECASE)
    hits = [
        f"{p.relative_to(ROOT)}:{i}"
        for top in ("sinsnav", "cli")
        for p in sorted((ROOT / top).rglob("*.py"))
        for i, line in enumerate(p.read_text().splitlines(), 1)
        if pat.search(line)
    ]
    assert not hits, hits
