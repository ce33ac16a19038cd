"""The shape of sweep/: no import circles between its modules, and no module
using another's private names (``from sweep.x import _y``, ``x._y``). Read
from the source with ``ast``, lazy imports inside functions included, so a
circle held together by a function-level import fails too.

    python -m pytest tests/test_sweep_imports.py -q
    python tests/test_sweep_imports.py [PATH/TO/sweep]   # the graph, the circles, the private names
"""
from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "sweep"


def _modules(package: Path = PACKAGE) -> dict[str, Path]:
    """Dotted name -> file, for every module of the sweep package (conf/ holds YAML only)."""
    out = {}
    for path in sorted(package.rglob("*.py")):
        parts = list(path.relative_to(package.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def _imports(name: str, path: Path, modules: dict[str, Path]) -> tuple[set[str], list[str]]:
    """(the sweep modules ``name`` imports, its uses of other modules' private names)."""
    tree = ast.parse(path.read_text(), str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    targets: set[str] = set()
    private: list[str] = []
    aliases: dict[str, str] = {}  # local name -> the sweep module it is bound to

    def add(module: str) -> None:
        # importing a.b.c runs a/__init__ and a/b/__init__ first (but a module's own package is not an edge)
        parts = module.split(".")
        for i in range(2, len(parts) + 1):
            dotted = ".".join(parts[:i])
            if dotted in modules and dotted != name and not (name + ".").startswith(dotted + "."):
                targets.add(dotted)

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == "sweep":
                    add(a.name)
                    if a.asname:
                        aliases[a.asname] = a.name
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1] + ([base] if base else []))
            if base.split(".")[0] != "sweep":
                continue
            for a in node.names:
                sub = f"{base}.{a.name}"
                if sub in modules:  # from sweep import session: the module itself
                    add(sub)
                    aliases[a.asname or a.name] = sub
                else:
                    add(base)
                    if a.name.startswith("_") and not a.name.startswith("__"):
                        private.append(f"{name}: from {base} import {a.name}")
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases
                and node.attr.startswith("_") and not node.attr.startswith("__")):
            private.append(f"{name}: {aliases[node.value.id]}.{node.attr}")
    return targets, private


def graph(package: Path = PACKAGE) -> tuple[dict[str, set[str]], list[str]]:
    """(module -> the sweep modules it imports, every private name used across modules)."""
    modules = _modules(package)
    edges, private = {}, []
    for name, path in modules.items():
        edges[name], p = _imports(name, path, modules)
        private += p
    return edges, private


def circles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each sorted."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in edges.get(v, ()):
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


def test_no_import_circles_in_sweep():
    edges, _ = graph()
    assert "sweep.dispatch" in edges and edges["sweep.grid"]  # the walk found the package
    assert circles(edges) == []


LAYERS = [
    ("sweep.__main__",),
    ("sweep.grid", "sweep.search"),                    # the modes
    ("sweep.session", "sweep.dispatch"),
    ("sweep.executors", "sweep.ledger", "sweep.snapshot"),
    ("sweep.plan", "sweep.worker", "sweep.lock"),
    ("sweep.config",),
    ("sweep.outcome", "sweep.progress", "sweep.provenance", "sweep"),
]
"""Top to bottom: a module imports only from its own layer or those below
(modes -> session/dispatch -> executors/ledger -> plan/worker -> config;
sweep.executors stands for its submodules too)."""


def _layer(module: str) -> int:
    for i, names in enumerate(LAYERS):
        if module in names or any(module.startswith(n + ".") for n in names if n != "sweep"):
            return i
    raise KeyError(f"{module}: in no layer of LAYERS; add it where it belongs")


def test_imports_run_one_way():
    edges, _ = graph()
    upward = [f"{a} -> {b}" for a in sorted(edges) for b in sorted(edges[a]) if _layer(b) < _layer(a)]
    assert upward == []


def test_no_private_names_across_sweep_modules():
    _, private = graph()
    assert private == []


def test_the_checks_see_a_circle_and_a_private_name(tmp_path):
    """The checks themselves, on a made-up graph and a made-up module."""
    assert circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    modules = {"sweep.x": tmp_path / "x.py", "sweep.y": tmp_path / "y.py"}
    modules["sweep.x"].write_text("from sweep.y import _hidden\nfrom sweep import y\ny._other()\n")
    targets, private = _imports("sweep.x", modules["sweep.x"], modules)
    assert targets == {"sweep.y"}
    assert private == ["sweep.x: from sweep.y import _hidden", "sweep.x: sweep.y._other"]


if __name__ == "__main__":  # python tests/test_sweep_imports.py [PATH/TO/sweep]: the graph, readable
    import sys

    e, p = graph(Path(sys.argv[1]).resolve() if len(sys.argv) > 1 else PACKAGE)
    for mod in sorted(e):
        print(f"{mod} -> {', '.join(sorted(e[mod])) or '-'}")
    print("circles:", circles(e) or "none")
    print("private names across modules:", p or "none")
