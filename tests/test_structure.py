"""The shape of ``fds_core``'s code: its modules import one another without a cycle, it imports nothing of
the visualiser, and the kernel's modules stay small.

Imports are read from the source (``ast``), wherever they stand: at module level, inside a function, or
under ``if TYPE_CHECKING`` -- a cycle hidden in any of them is still a cycle.  ``from . import x`` counts as
importing ``x`` when ``x`` is a module, else the package.  The kernel package's table of names it answers
lazily (``fds_core/kernel/__init__.py``'s ``_MOVED``) counts as its imports of those modules.
"""

from __future__ import annotations

import ast
from pathlib import Path

CORE = Path(__file__).resolve().parent.parent / "fds_core"


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(CORE.rglob("*.py")):
        parts = ["fds_core", *path.relative_to(CORE).with_suffix("").parts]
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def _imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The modules ``name`` (at ``path``) imports, by full name (those outside fds_core included)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")
                anchor = anchor[: len(anchor) - (node.level - 1)]
                base = ".".join([*anchor, base] if base else anchor)
            for a in node.names:
                sub = f"{base}.{a.name}"
                found.add(sub if sub in known else base)
        elif isinstance(node, ast.Assign) and name == "fds_core.kernel":
            if any(isinstance(t, ast.Name) and t.id == "_MOVED" for t in node.targets):
                table = ast.literal_eval(node.value)
                found.update(f"fds_core.kernel.{m}" for m in table.values())
    return found


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    known = set(mods)
    return {m: _imports(m, p, known) for m, p in mods.items()}


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle among the graph's nodes (edges to other nodes only), or ``None``."""
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for n in sorted(graph[m] & graph.keys()):
            if state.get(n) == 1:
                return [*stack[stack.index(n) :], n]
            if n not in state and (found := visit(n)) is not None:
                return found
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state and (found := visit(m)) is not None:
            return found
    return None


def test_the_reader_finds_the_imports_it_should() -> None:
    graph = _graph()
    assert "fds_core.energy" in graph["fds_core.search"]  # module level
    assert "fds_core.kernel.runner" in graph["fds_core.search"]  # inside a function
    assert "fds_core.kernel.warm" in graph["fds_core.engines"]  # inside a function, from a package
    assert "fds_core.kernel.sweep" in graph["fds_core.kernel.warm"]  # relative, a module by name
    assert "fds_core.kernel.runner" in graph["fds_core.kernel"]  # the package's lazy table
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b", "numpy"}, "b": set()}) is None


def test_fds_core_has_no_import_cycle() -> None:
    cycle = _cycle(_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def test_the_core_imports_nothing_of_the_app() -> None:
    bad = {
        f"{m} imports {n}" for m, deps in _graph().items() for n in deps if n.split(".")[0] in ("app", "fds_planner")
    }
    assert not bad, sorted(bad)


def test_no_module_over_600_lines_and_no_function_over_80() -> None:
    """The house's sizes, for the library and the visualiser alike: a module one concept, a function one step."""
    big = []
    for root in (CORE, CORE.parent / "app"):
        for path in sorted(root.rglob("*.py")):
            text = path.read_text(encoding="utf-8")
            name = path.relative_to(CORE.parent)
            if len(text.splitlines()) > 600:
                big.append(f"{name}: {len(text.splitlines())} lines")
            for node in ast.walk(ast.parse(text)):
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    length = (node.end_lineno or node.lineno) - node.lineno + 1
                    if length > 80:
                        big.append(f"{name}: {node.name} is {length} lines")
    assert not big, big
