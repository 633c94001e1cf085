"""Dependency policy (docs/reproducibility.md): every requirement in pyproject.toml carries a
lower bound and an upper bound below the next major release, and every third-party package the
code imports is declared, so a fresh install gets versions the code was written for."""
from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest
from packaging.requirements import Requirement

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
PROJECT = PYPROJECT["project"]

# import name -> distribution, for the packages whose names differ (and for the optional ones
# that a test environment may not have installed, so importlib.metadata cannot tell)
IMPORT_TO_DIST = {"cv2": "opencv-python-headless", "skimage": "scikit-image",
                  "open3d": "open3d-cpu", "onnxruntime": "onnxruntime", "torch": "torch",
                  "transformers": "transformers", "tokenizers": "tokenizers",
                  "onnxscript": "onnxscript", "libusb_package": "libusb-package",
                  "tomli": "tomli", "jinja2": "jinja2", "yaml": "pyyaml"}


def _requirements() -> list[tuple[str, Requirement]]:
    out = [("dependencies", Requirement(r)) for r in PROJECT["dependencies"]]
    for extra, reqs in PROJECT.get("optional-dependencies", {}).items():
        out += [(f"[{extra}]", Requirement(r)) for r in reqs]
    return out


def _normal(name: str) -> str:
    return name.lower().replace("_", "-")


@pytest.mark.parametrize("where, req", _requirements(), ids=lambda x: str(x))
def test_every_requirement_has_lower_and_upper_bounds(where, req):
    ops = {s.operator for s in req.specifier}
    assert ops & {">=", "==", "~="}, f"{where} {req}: no lower bound"
    assert ops & {"<", "==", "~="}, (f"{where} {req}: no upper bound (bound it below the next "
                                     "major, docs/reproducibility.md)")
    for spec in req.specifier:
        if spec.operator == "<":
            # below a major release: '<N' (or '<N.0'); '<1' for a package still at 0.x
            assert all(p == "0" for p in spec.version.split(".")[1:]), \
                f"{where} {req}: upper bound {spec} is not a major release"


def _imported_top_level_names() -> set[str]:
    names = set()
    for path in (ROOT / "vlrc_eval").rglob("*.py"):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    return names - set(sys.stdlib_module_names) - {"vlrc_eval", "__future__"}


def test_every_imported_package_is_declared():
    declared = {_normal(req.name) for _, req in _requirements()}
    missing = []
    for name in sorted(_imported_top_level_names()):
        dist = IMPORT_TO_DIST.get(name, name)
        if _normal(dist) not in declared and not (name == "open3d" and "open3d" in declared):
            missing.append(f"{name} (distribution {dist})")
    assert not missing, ("vlrc_eval imports packages pyproject.toml does not declare: "
                         + ", ".join(missing))
