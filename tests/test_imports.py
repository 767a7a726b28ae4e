"""The package's import graph (read from the source with `ast`, nothing imported): no
circles, no import that points upward through the layers of `LAYERS`, and `experiments/`
holds the commands, which nothing in the package imports."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# The package's layers, lowest first: a module imports only from its own layer's package
# or from the layers below it (docs/DESIGN.md). Utilities, the simulator, the test protocol,
# the agents, training, deployment on a robot, the sweep, the command-line parser, the `make train` command.
LAYERS = (
    ("irm_nav.typed_config", "irm_nav.records"),
    ("irm_nav.envs",),
    ("irm_nav.evaluation",),
    ("irm_nav.agents",),
    ("irm_nav.training",),
    ("irm_nav.deploy",),
    ("irm_nav.sweep",),
    ("irm_nav.cli",),
    ("irm_nav.train", "irm_nav"),
)


def layer(module: str) -> tuple[int, str]:
    """(layer index, the package of that layer) of a module of irm_nav."""
    for i, packages in enumerate(LAYERS):
        for package in packages:
            if module == package or module.startswith(package + "."):
                return i, package
    raise AssertionError(f"{module} is in no layer of LAYERS")


def upward(edges: dict[str, set[str]]) -> list[tuple[str, str]]:
    """(importer, imported) pairs that point to a higher layer, or sideways to another
    package of the same layer."""
    out = []
    for name, deps in edges.items():
        if not name.startswith("irm_nav"):
            continue
        mine, my_package = layer(name)
        for dep in deps:
            theirs, their_package = layer(dep)
            if theirs > mine or (theirs == mine and their_package != my_package):
                out.append((name, dep))
    return sorted(out)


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


def test_no_import_points_upward():
    assert upward(graph()) == []


def test_the_layer_check_finds_a_planted_upward_import():
    planted = {"irm_nav.envs.robot": {"irm_nav.training.config"}, "irm_nav.training.config": {"irm_nav.envs.robot"},
               "irm_nav.agents.td3": {"irm_nav.evaluation.protocol"}, "irm_nav.typed_config": {"irm_nav.records"}}
    assert upward(planted) == [("irm_nav.envs.robot", "irm_nav.training.config"), ("irm_nav.typed_config", "irm_nav.records")]


def test_nothing_in_the_package_imports_experiments():
    edges = graph()
    importers = {name: sorted(d for d in deps if d.startswith("experiments")) for name, deps in edges.items() if name.startswith("irm_nav")}
    assert {name: deps for name, deps in importers.items() if deps} == {}
