"""The package's import graph: no module imports itself round a cycle, and layers point down
(docs/design.md §1).  Read from the source with :mod:`ast`, so imports inside functions count."""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "rollrl"

#: The layer of each subpackage (docs/design.md §1): a module may import its own layer or lower.
LAYER = {
    "rollrl": 0, "errors": 0, "_validation": 0,  # the root only registers envs by name
    "geometry": 1,
    "kinematics": 2, "polyhedra": 2,
    "sensing": 3, "reconstruction": 3,
    "dynamics": 4,
    "planning": 5,
    "envs": 6, "viz": 6,  # recordings of env rollouts, used by evaluation
    "training": 7, "evaluation": 7,
    "demo": 8,
}  # fmt: skip


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _import_graph() -> dict[str, set[str]]:
    """Module -> the rollrl modules it imports anywhere in its body (package or submodule)."""
    paths = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph = {}
    for name, path in paths.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        deps = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                deps.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[: len(package.split(".")) - node.level + 1]
                    module = ".".join(base + ([node.module] if node.module else []))
                else:
                    module = node.module or ""
                for a in node.names:  # `from pkg import submodule` imports the submodule
                    deps.add(f"{module}.{a.name}" if f"{module}.{a.name}" in paths else module)
        graph[name] = {d for d in deps if d in paths and d != name}
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    index, low, stack, on_stack, out = {}, {}, [], set(), []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def test_cycle_finder_finds_a_cycle():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert _cycles(graph) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycles():
    assert _cycles(_import_graph()) == []


def test_layers_point_down():
    def layer(module: str) -> int:
        parts = module.split(".")
        return LAYER[parts[1] if len(parts) > 1 else "rollrl"]

    upward = sorted(
        f"{m} -> {d}" for m, deps in _import_graph().items() for d in deps if layer(d) > layer(m)
    )
    assert upward == []


@pytest.mark.parametrize("module", ["rollrl.geometry.charts"])
def test_charts_stand_on_nothing_else_in_geometry(module):
    assert not {d for d in _import_graph()[module] if d.startswith("rollrl.geometry")}
