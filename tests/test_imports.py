"""The package's import graph (read from the source with `ast`, nothing imported): no
circles, and `experiments/` holds entry points that nothing imports."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for top in ("irm_nav", "experiments") for p in (ROOT / top).rglob("*.py")}


def imports(path: Path, known: set[str]) -> set[str]:
    """Project modules `path` imports anywhere in its body (module level or inside functions)."""
    this = module_name(path)
    package = this if path.name == "__init__.py" else this.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1] + ([base] if base else []))
            for alias in node.names:
                found.add(f"{base}.{alias.name}" if f"{base}.{alias.name}" in known else base)
    return {name for name in found if name in known and name != this}


def graph() -> dict[str, set[str]]:
    table = modules()
    return {name: imports(path, set(table)) for name, path in table.items()}


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in edges:
        if v not in index:
            visit(v)
    return out


def test_the_cycle_finder_finds_a_planted_circle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_graph_sees_imports_inside_functions_and_relative_ones():
    edges = graph()
    assert "irm_nav.envs" in edges["irm_nav.training.trainer"]
    assert "irm_nav.envs.nav_env" in edges["irm_nav.envs"]


def test_no_import_circles():
    assert cycles(graph()) == []


def test_nothing_imports_experiments():
    edges = graph()
    importers = {name: sorted(d for d in deps if d.startswith("experiments")) for name, deps in edges.items()}
    assert {name: deps for name, deps in importers.items() if deps} == {}
    # and every entry point is thin: it imports one tool from irm_nav and runs it
    for name, path in modules().items():
        if name.startswith("experiments.") and path.suffix == ".py":
            assert len(path.read_text().splitlines()) <= 12, name
