"""Imports go one way: cli -> protocols -> {io, models, synth} -> metrics -> geometry -> leaf.
geometry/ and metrics/ use numpy only; heavy libraries are imported inside functions."""
import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "vlrc_eval"
RANK = {"leaf": 0, "geometry": 1, "metrics": 2, "io": 3, "models": 3, "synth": 3,
        "protocols": 4, "cli": 5}
HEAVY = {"open3d", "onnxruntime", "skimage", "matplotlib", "cv2", "onnx", "tokenizers",
         "scipy", "evo"}


def layer_of(module: str) -> str:
    parts = module.split(".")
    if len(parts) > 1 and parts[1].removesuffix(".py") in ("__main__", "api"):
        return "cli"  # entry points beside the CLI
    if len(parts) > 1 and parts[1] in RANK:
        return parts[1]
    return "leaf"


def imports(path: Path):
    tree = ast.parse(path.read_text())
    module = "vlrc_eval." + ".".join(path.relative_to(PKG).with_suffix("").parts)
    module = module.removesuffix(".__init__")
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
            yield name, id(node) in top_level, node.lineno


FILES = sorted(p for p in PKG.rglob("*.py") if "__pycache__" not in p.parts)


@pytest.mark.parametrize("path", FILES, ids=lambda p: str(p.relative_to(PKG)))
def test_import_direction(path):
    own = layer_of("vlrc_eval." + ".".join(path.relative_to(PKG).parts))
    for name, top, lineno in imports(path):
        root = name.split(".")[0]
        if root == "vlrc_eval":
            other = layer_of(name)
            if own == "leaf" and path.name != "__init__.py" and other != "leaf":
                pytest.fail(f"{path}:{lineno} leaf module imports {name}")
            if own != "leaf":
                assert RANK[other] <= RANK[own], f"{path}:{lineno}: {own} imports {name}"
        if own in ("geometry", "metrics"):
            assert root in {"numpy", "vlrc_eval", "__future__", "math", "dataclasses",
                            "typing", "functools", "itertools", "collections", "enum"}, \
                f"{path}:{lineno}: {own} must stay numpy-only, imports {name}"
        if top and root in HEAVY:
            pytest.fail(f"{path}:{lineno}: heavy import {name} at module level; import it "
                        "inside the function that needs it")
