"""The package's layers (docs/api.md): basic tools -> model -> synthesis -> implement ->
analysis -> workflow -> command line.  A module imports only from its own layer or
lower ones, and no two modules import each other (directly or around a loop).  The
imports are read from the source (every ``import`` statement, also inside functions)."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "lpv_hinf"

#: Layer of each top-level part of the package (basic LTI and I/O tools at the bottom).
LAYERS = {
    "_exports": 0,
    "errors": 0,
    "tomlfile": 0,
    "jsonfile": 0,
    "textfile": 0,
    "lti": 0,
    "roots": 0,
    "model": 1,
    "synthesis": 2,
    "implement": 3,
    "analysis": 4,
    "workflow": 5,
    "examples": 5,
    "cli": 6,
}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports() -> dict[str, set[str]]:
    """``{module: {imported lpv_hinf modules}}`` (``from pkg import mod`` counts as ``pkg.mod``)."""
    out: dict[str, set[str]] = {}
    for path in PACKAGE.rglob("*.py"):
        name = _module_name(path)
        pkg = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        deps: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            targets: list[str] = []
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                    mod = ".".join(base + ([node.module] if node.module else []))
                else:
                    mod = node.module or ""
                for alias in node.names:
                    sub = f"{mod}.{alias.name}"
                    is_module = (PACKAGE.parent / (sub.replace(".", "/") + ".py")).exists() or (
                        PACKAGE.parent / sub.replace(".", "/") / "__init__.py"
                    ).exists()
                    targets.append(sub if is_module else mod)
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            deps |= {t for t in targets if t.startswith("lpv_hinf.")}
        out[name] = deps - {name}
    return out


def _layer(module: str) -> int:
    part = module.split(".")[1]
    assert part in LAYERS, f"{module}: add its part {part!r} to LAYERS"
    return LAYERS[part]


def _is_package(module: str) -> bool:
    return (PACKAGE.parent / module.replace(".", "/") / "__init__.py").exists()


def test_no_module_imports_from_a_higher_layer() -> None:
    back = sorted(
        (a, b)
        for a, deps in _imports().items()
        if "." in a and not _is_package(a)
        for b in deps
        if not _is_package(b) and _layer(b) > _layer(a)
    )
    assert not back, "imports from a higher layer:\n" + "\n".join(f"  {a} -> {b}" for a, b in back)


def test_no_import_cycles() -> None:
    graph = {
        a: {b for b in deps if not _is_package(b)} for a, deps in _imports().items() if not _is_package(a)
    }
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    cycles: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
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
                cycles.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    assert not cycles, f"import cycles: {cycles}"


def test_the_graph_is_read() -> None:
    """The reader sees the imports it should (a guard against a test that cannot fail)."""
    g = _imports()
    assert "lpv_hinf.synthesis.lmi" in g["lpv_hinf.synthesis.hinf"]
    assert "lpv_hinf.workflow.family" in g["lpv_hinf.workflow.schedule_command"]
    assert {"lpv_hinf.synthesis.genplant", "lpv_hinf.errors", "lpv_hinf.roots"} <= g[
        "lpv_hinf.synthesis.weights"
    ]
