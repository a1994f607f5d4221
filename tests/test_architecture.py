"""The package layering of docs/architecture.md, checked on the imports of src/.

Each subpackage may import only the ones below it in the data flow (and the shared base
modules); ``import safetouch`` stays light (no numba, MuJoCo or matplotlib at import).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "safetouch"

# Lowest first. A package may import itself, the base modules and anything earlier.
LAYERS = ["model", "skin", "control", "hardware", "sim", "ros", "report", "sweep", "live", "cli"]
BASE = {"errors", "fields", "jit", "__init__", "py"}


def _package(path: Path) -> str:
    rel = path.relative_to(SRC)
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


def _imports(path: Path) -> set[str]:
    """The safetouch subpackages a module imports, at any depth (lazy imports too)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out: set[str] = set()
    for node in ast.walk(tree):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module]
        for n in names:
            parts = n.split(".")
            if parts[0] == "safetouch" and len(parts) > 1:
                out.add(parts[1])
    return out


def _violations() -> list[str]:
    bad = []
    for path in sorted(SRC.rglob("*.py")):
        pkg = _package(path)
        if pkg not in LAYERS:
            continue
        rank = LAYERS.index(pkg)
        for dep in _imports(path):
            if dep in BASE or dep == pkg or dep not in LAYERS:
                continue
            if LAYERS.index(dep) > rank:
                bad.append(f"{path.relative_to(SRC)} imports safetouch.{dep} (above {pkg})")
    return bad


#: The largest a module of src/ may grow (lines): one concept per file (issue 10).
MAX_MODULE_LINES = 600


def test_no_module_is_larger_than_the_limit() -> None:
    sizes = {p.relative_to(SRC): len(p.read_text().splitlines()) for p in SRC.rglob("*.py")}
    assert len(sizes) > 100  # the tree was found
    too_large = {str(p): n for p, n in sizes.items() if n > MAX_MODULE_LINES}
    assert not too_large, f"modules over {MAX_MODULE_LINES} lines (split them): {too_large}"


def test_no_package_imports_a_layer_above_it() -> None:
    assert _violations() == []


def test_every_subpackage_has_a_layer() -> None:
    packages = {p.name for p in SRC.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    assert packages - {"robots"} <= set(LAYERS)


def test_the_checker_sees_a_violation(tmp_path: Path) -> None:
    """The import scan finds lazy imports inside functions (so the layering test can fail)."""
    mod = tmp_path / "m.py"
    mod.write_text(
        "def f():\n    from safetouch.report import plots\n    import safetouch.sim.runner\n"
    )
    assert _imports(mod) == {"report", "sim"}


@pytest.mark.parametrize("heavy", ["numba", "mujoco", "matplotlib", "pinocchio"])
def test_import_safetouch_is_light(heavy: str) -> None:
    code = f"import sys, safetouch; print({heavy!r} in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
