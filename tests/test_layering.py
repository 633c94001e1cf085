"""Imports go one way, with no cycles (docs/design.md section 8):

    cli, api -> protocols -> synth -> datasets -> {io, vis, models, kernels} -> metrics
        -> geometry -> leaf  (a module may skip floors)

``cli`` (the click commands, ``__main__``) and ``api`` (the Python functions) are the two
front ends: both build a protocol's Job and call its ``run``; neither imports the other.
geometry/ and metrics/ use numpy only; heavy libraries are imported inside functions. Every
import counts, function-local ones included: a cycle hidden inside a function is a cycle.
"""
import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "vlrc_eval"
RANK = {"leaf": 0, "geometry": 1, "metrics": 2, "kernels": 3, "io": 3, "datasets": 3.5, "vis": 3,
        "models": 3,
        # synth writes the KITTI layout through datasets/ (it never reads a dataset back)
        "synth": 3.75, "protocols": 4, "export": 4, "cli": 5, "api": 5}
FRONT_ENDS = {"cli", "api"}
HEAVY = {"open3d", "onnxruntime", "skimage", "matplotlib", "cv2", "onnx", "tokenizers",
         "scipy", "evo", "torch", "transformers", "onnxscript", "numba"}
FILES = sorted(p for p in PKG.rglob("*.py") if "__pycache__" not in p.parts)


def module_name(path: Path) -> str:
    name = "vlrc_eval." + ".".join(path.relative_to(PKG).with_suffix("").parts)
    return name.removesuffix(".__init__")


MODULES = {module_name(p): p for p in FILES}


def layer_of(module: str) -> str:
    parts = module.split(".")
    if len(parts) > 1 and parts[1] == "__main__":
        return "cli"  # `python -m vlrc_eval` is the CLI
    if len(parts) > 1 and parts[1] in RANK:
        return parts[1]
    return "leaf"


def imports(path: Path):
    """(imported name, at module level?, line) for every import statement of ``path``; a
    ``from X import y`` names ``X.y`` when that is a module of the package, else ``X``."""
    tree = ast.parse(path.read_text())
    module = module_name(path)
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    top_level = {id(n) for n in tree.body}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, id(node) in top_level, node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            subs = [f"{name}.{a.name}" for a in node.names if f"{name}.{a.name}" in MODULES]
            if len(subs) < len(node.names) or not subs:
                yield name, id(node) in top_level, node.lineno
            for sub in subs:
                yield sub, id(node) in top_level, node.lineno


def import_graph() -> dict[str, dict[str, int]]:
    """module -> {imported module of the package: line}."""
    graph: dict[str, dict[str, int]] = {}
    for module, path in MODULES.items():
        edges = graph.setdefault(module, {})
        for name, _, lineno in imports(path):
            if name in MODULES and name != module:
                edges.setdefault(name, lineno)
    return graph


def strongly_connected(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """Tarjan's algorithm (iterative): the components of more than one module, or of one
    module that imports itself."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    counter = 0
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(graph[root]))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(graph[child])))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1 or node in graph[node]:
                    found.append(sorted(component))
    return found


@pytest.mark.parametrize("path", FILES, ids=lambda p: str(p.relative_to(PKG)))
def test_import_direction(path):
    own = layer_of(module_name(path))
    for name, top, lineno in imports(path):
        root = name.split(".")[0]
        if root == "vlrc_eval":
            other = layer_of(name)
            if own == "leaf" and path.name != "__init__.py" and other != "leaf":
                pytest.fail(f"{path}:{lineno} leaf module imports {name}")
            if own != "leaf":
                assert RANK[other] <= RANK[own], f"{path}:{lineno}: {own} imports {name}"
            if own in FRONT_ENDS and other in FRONT_ENDS:
                assert other == own, (f"{path}:{lineno}: {own} imports {name}; the CLI and "
                                      "the API both build Jobs and call protocols directly")
        if own in ("geometry", "metrics"):
            assert root in {"numpy", "vlrc_eval", "__future__", "math", "dataclasses",
                            "typing", "functools", "itertools", "collections", "enum"}, \
                f"{path}:{lineno}: {own} must stay numpy-only, imports {name}"
        if top and root in HEAVY:
            pytest.fail(f"{path}:{lineno}: heavy import {name} at module level; import it "
                        "inside the function that needs it")


def test_no_import_cycles():
    graph = import_graph()
    cycles = strongly_connected(graph)
    lines = []
    for component in cycles:
        members = set(component)
        edges = [f"{m} -> {o} ({MODULES[m].relative_to(PKG)}:{line})"
                 for m in component for o, line in sorted(graph[m].items()) if o in members]
        lines.append("; ".join(edges))
    assert not cycles, "import cycles (function-local imports count):\n" + "\n".join(lines)


def test_cycle_finder_finds_cycles():
    """The finder itself: a hidden three-module loop and a self-import are found, a diamond
    is not."""
    loop = {"a": {"b": 1}, "b": {"c": 1}, "c": {"a": 1}, "d": {"a": 1}}
    assert strongly_connected(loop) == [["a", "b", "c"]]
    assert strongly_connected({"s": {"s": 1}}) == [["s"]]
    diamond = {"top": {"l": 1, "r": 1}, "l": {"bottom": 1}, "r": {"bottom": 1}, "bottom": {}}
    assert strongly_connected(diamond) == []


def test_graph_sees_function_local_imports():
    """The io cycle of issue 14 hid behind imports inside functions: those are edges too."""
    graph = import_graph()
    local = [(m, name) for m, path in MODULES.items() for name, top, _ in imports(path)
             if not top and name in MODULES]
    assert local, "no function-local import of a package module found"
    assert all(name in graph[m] for m, name in local if name != m)


def test_io_draws_no_picture_and_vis_reads_no_dataset():
    """Pictures live in vis/ (io/ keeps file formats: no matplotlib there); vis/ reads arrays
    and results, never a dataset's own readers."""
    for name, path in MODULES.items():
        layer = layer_of(name)
        for imported, _, lineno in imports(path):
            if layer == "io":
                assert imported.split(".")[0] != "matplotlib", \
                    f"{path}:{lineno}: an io module imports matplotlib (pictures go to vis/)"
            if layer == "vis":
                assert not any(imported.startswith(f"vlrc_eval.io.{m}") for m in (
                    "kitti", "semantic_kitti", "evalset", "labels", "scannet_scene")), \
                    f"{path}:{lineno}: a vis module reads a dataset ({imported})"
                assert not (imported == "vlrc_eval.datasets"
                            or imported.startswith("vlrc_eval.datasets.")), \
                    f"{path}:{lineno}: a vis module reads a dataset layout ({imported})"
