"""The import graph of the project's parts (docs/architecture.md): every part imports only parts on lower floors,
and no two modules import each other, directly or round a circle. Read from the source with ``ast``, so imports
inside functions count as well."""

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

# part -> floor; a part may import only parts on lower floors (and itself). Same table as docs/architecture.md.
FLOORS = {
    "keys": 0,
    "seeds": 0,
    "agents": 1,
    "dataset": 1,
    "grasp": 1,
    "tactile": 2,
    "objects": 2,
    "doctor": 3,
    "envs": 3,
    "grasp_selection": 2,
    "collect": 4,
    "check": 5,
    "lightning_module": 5,
}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path, name: str) -> set[str]:
    """In-tree modules imported by the module ``name`` at ``path`` (relative imports resolved)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*up, base] if base else up)
            # "from pkg import mod" needs pkg.mod ("pkg" itself when the name is not a module of ours)
            out |= {f"{base}.{a.name}" for a in node.names}
    return {m for m in out if m.split(".")[0] in ("maniskill_tactile", "lightning_module")}


def _graph() -> dict[str, set[str]]:
    files = [p for d in ("maniskill_tactile", "lightning_module") for p in sorted((REPO / d).rglob("*.py"))]
    modules = {_module_name(p): p for p in files}
    graph = {}
    for name, path in modules.items():
        # "pkg.module.attr" -> the longest prefix that is a module of ours
        deps = set()
        for m in _imports(path, name):
            while m and m not in modules:
                m = m.rpartition(".")[0]
            if m and m != name:
                deps.add(m)
        graph[name] = deps
    return graph


def _part(module: str) -> str | None:
    if module.startswith("lightning_module"):
        return "lightning_module"
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None  # None: the package root (registration by import)


def test_every_part_has_a_floor():
    parts = {_part(m) for m in _graph()} - {None}
    assert parts == set(FLOORS), f"parts without a floor: {parts - set(FLOORS)}; floors without a part: {set(FLOORS) - parts}"


def test_no_import_runs_up_a_floor():
    up = []
    for m, deps in _graph().items():
        src = _part(m)
        for d in deps:
            dst = _part(d)
            if src is None or dst is None or dst == src:
                continue
            if FLOORS[dst] >= FLOORS[src]:
                up.append(f"{m} (floor {FLOORS[src]}) imports {d} (floor {FLOORS[dst]})")
    assert not up, "\n".join(up)


def test_no_import_circle_between_modules():
    graph = _graph()
    # the package roots only register (maniskill_tactile/__init__ imports agents and envs); a module importing
    # a sibling "from maniskill_tactile import keys" is not a dependency on that registration
    graph = {m: {d for d in deps if _part(d) is not None} for m, deps in graph.items()}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for d in sorted(graph.get(m, ())):
            if state.get(d) == 1:
                pytest.fail("import circle: " + " -> ".join(stack[stack.index(d):] + [d]))
            if d not in state:
                visit(d)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)


def test_training_reads_the_dataset_package_never_the_collector():
    bad = [f"{m} imports {d}" for m, deps in _graph().items() if _part(m) == "lightning_module"
           for d in deps if _part(d) == "collect"]  # fmt: skip
    assert not bad, bad
