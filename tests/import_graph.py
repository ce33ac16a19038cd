"""The import graph of one of the repository's packages, read from its source
with ``ast`` (imports inside functions included: a deferred import still ties
two modules together), for the structure tests of sweep/, runners/ and
analysis/ (tests/test_*_imports.py).

    python tests/import_graph.py sweep|runners|analysis   # the graph, the circles, the private names
"""
from __future__ import annotations

import ast
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@dataclass
class Graph:
    edges: dict[str, set[str]] = field(default_factory=dict)
    """Module -> the package's modules it imports (its own package __init__ excluded)."""
    private: list[str] = field(default_factory=list)
    """Every use of another module's private name, as 'module: where.name'."""
    external: list[tuple[str, str, int]] = field(default_factory=list)
    """(module, imported module outside the package, line) for every other import."""


def modules(package: Path) -> dict[str, Path]:
    """Dotted name -> file for every module of ``package`` (a directory)."""
    out = {}
    for path in sorted(package.rglob("*.py")):
        parts = list(path.relative_to(package.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def _is_private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def imports(name: str, path: Path, mods: dict[str, Path], graph: Graph) -> None:
    """Add module ``name``'s edges, private-name uses and external imports to ``graph``."""
    top = name.split(".")[0]
    tree = ast.parse(path.read_text(), str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    targets = graph.edges.setdefault(name, set())
    aliases: dict[str, str] = {}  # local name -> the package module it is bound to

    def add(module: str) -> None:
        # importing a.b.c runs a/__init__ and a/b/__init__ first (a module's own package is no edge)
        parts = module.split(".")
        for i in range(2, len(parts) + 1):
            dotted = ".".join(parts[:i])
            if dotted in mods and dotted != name and not (name + ".").startswith(dotted + "."):
                targets.add(dotted)

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] != top:
                    graph.external.append((name, a.name, node.lineno))
                    continue
                add(a.name)
                if a.asname:
                    aliases[a.asname] = a.name
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1] + ([base] if base else []))
            if base.split(".")[0] != top:
                graph.external.append((name, base, node.lineno))
                continue
            for a in node.names:
                sub = f"{base}.{a.name}"
                if sub in mods:  # from pkg import module: the module itself
                    add(sub)
                    aliases[a.asname or a.name] = sub
                else:
                    add(base)
                    if _is_private(a.name) and base != name:
                        graph.private.append(f"{name}: from {base} import {a.name}")
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases
                and _is_private(node.attr)):
            graph.private.append(f"{name}: {aliases[node.value.id]}.{node.attr}")


def graph(package: str | Path) -> Graph:
    """The graph of ``package``: a directory, or a top-level package name of the repository."""
    package = ROOT / package if isinstance(package, str) else package
    mods = modules(package)
    g = Graph()
    for name, path in mods.items():
        imports(name, path, mods, g)
    return g


def circles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each sorted."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(edges.get(v, ())):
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

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


if __name__ == "__main__":
    import sys

    g = graph(sys.argv[1] if len(sys.argv) > 1 else "sweep")
    for mod in sorted(g.edges):
        print(f"{mod} -> {', '.join(sorted(g.edges[mod])) or '-'}")
    print("circles:", circles(g.edges) or "none")
    print("private names across modules:", g.private or "none")
