"""The import structure of runners/: no circles, no private names across modules,
and nothing of the sweep, the analysis or Hydra (STYLE.md: runners takes a plain spec).

An AST walk over every import statement, the ones inside functions included
(a deferred import still ties two modules together)."""
from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "runners"


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for p in sorted((ROOT / PACKAGE).rglob("*.py"))}


def is_package(name: str) -> bool:
    return MODULES[name].name == "__init__.py"


def absolute(name: str, node: ast.ImportFrom) -> str:
    """The absolute module of ``from <node.module> import ...`` inside module ``name``."""
    if not node.level:
        return node.module or ""
    base = name.split(".") if is_package(name) else name.split(".")[:-1]
    base = base[:len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def imports(name: str):
    """(imported module, names taken from it, line) for every import statement of module ``name``."""
    tree = ast.parse(MODULES[name].read_text(), filename=str(MODULES[name]))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, [], node.lineno
        elif isinstance(node, ast.ImportFrom):
            source = absolute(name, node)
            plain = []
            for alias in node.names:
                sub = f"{source}.{alias.name}"
                if sub in MODULES:  # "from . import tasks": the submodule itself
                    yield sub, [], node.lineno
                else:
                    plain.append(alias.name)
            if plain:
                yield source, plain, node.lineno


def graph() -> dict[str, set[str]]:
    """Module -> the runners modules it imports (a package's own __init__ excluded:
    importing runners.x runs runners/__init__.py by Python's rules, not by design)."""
    return {name: {mod for mod, _, _ in imports(name) if mod in MODULES and mod != name and not is_package(mod)}
            for name in MODULES}


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(edges[v]):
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


def private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def test_the_walk_sees_the_package():
    edges = graph()
    assert {"runners.run", "runners.ppo", "runners.tasks", "runners.envs.cartpole"} <= set(edges)
    assert "runners.tasks" in edges["runners.run"] and "runners.rng" in edges["runners.envs.cartpole"]


def test_no_import_circles():
    assert cycles(graph()) == []


def test_cycle_finder_finds_one():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_private_name_crosses_a_module():
    bad = []
    for name, path in MODULES.items():
        imported_modules = set()
        for mod, names, line in imports(name):
            if mod.startswith(PACKAGE) and mod != name:
                bad += [f"{path.name}:{line} imports {mod}.{n}" for n in names if private(n)]
                imported_modules.add(mod.rsplit(".", 1)[-1])
        # module._name through an imported runners module
        for node in ast.walk(ast.parse(path.read_text())):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                    and node.value.id in imported_modules and private(node.attr)):
                bad.append(f"{path.name}:{node.lineno} uses {node.value.id}.{node.attr}")
    assert bad == []


def test_runners_imports_no_sweep_analysis_or_hydra():
    bad = [f"{MODULES[name].name}:{line} imports {mod}" for name in MODULES for mod, _, line in imports(name)
           if mod.split(".")[0] in ("sweep", "analysis", "hydra", "omegaconf", "bench")]
    assert bad == []
