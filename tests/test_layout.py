"""The package tree is the architecture: every subpackage is installed, re-exports its
public names with ``__all__``, and dependencies point one way (the CLI on top)."""

from __future__ import annotations

import ast
import importlib
import sys
from pathlib import Path

import pytest

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

REPO = Path(__file__).resolve().parents[1]
PKG = REPO / "reachmap"
SUBPACKAGES = sorted(p.parent.relative_to(REPO).as_posix().replace("/", ".")
                     for p in PKG.rglob("__init__.py") if "__pycache__" not in p.parts)


def test_pyproject_installs_every_subpackage():
    listed = set(tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"][
        "packages"])
    assert set(SUBPACKAGES) <= listed, sorted(set(SUBPACKAGES) - listed)
    assert listed - set(SUBPACKAGES) == {"reachmap.robot_data"}


@pytest.mark.parametrize("name", [s for s in SUBPACKAGES if s != "reachmap"])
def test_subpackage_exports_what_all_names(name):
    mod = importlib.import_module(name)
    names = getattr(mod, "__all__", None)
    if name == "reachmap.viz":  # figures: imported from reachmap.viz.plots (matplotlib)
        assert names is None
        return
    assert names, f"{name} has no __all__"
    for n in names:
        assert hasattr(mod, n), f"{name}.__all__ names {n}, which it does not define"
        assert not n.startswith("_") or n == "__version__", (name, n)


def _imports(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return out


# who may import whom: a layer imports only layers listed for it (and itself)
LAYERS = {
    "model": {"config", "errors", "io", "runtime", "maps"},
    "constraints": {"config", "errors", "runtime"},
    "ik": {"model", "constraints", "config", "errors", "runtime"},
    "builder": {"model", "constraints", "ik", "config", "errors", "maps", "runtime", "io"},
    "io": {"maps", "errors", "config"},
    "analysis": {"model", "constraints", "ik", "io", "maps", "config", "errors", "runtime"},
    "planning": {"maps", "errors", "config", "runtime", "analysis", "io", "model", "ik"},
    "sweep": {"model", "builder", "analysis", "planning", "io", "maps", "config", "errors",
              "runtime"},
    "field": {"maps", "errors", "config", "planning", "io", "model", "runtime", "analysis"},
}


@pytest.mark.parametrize("layer", sorted(LAYERS))
def test_dependencies_point_one_way(layer):
    allowed = LAYERS[layer] | {layer}
    for path in (PKG / layer).rglob("*.py"):
        for mod in _imports(path):
            parts = mod.split(".")
            if parts[0] != "reachmap" or len(parts) < 2 or mod == "reachmap":
                continue
            assert parts[1] in allowed | {"_jitcache", "_arraycopy", "_rows"}, (
                f"{path.relative_to(REPO)} imports {mod}")


def _targets(node: ast.AST) -> list[ast.expr]:
    """The assigned expressions of an assignment (tuple targets unpacked)."""
    if isinstance(node, ast.Assign):
        out: list[ast.expr] = []
        for t in node.targets:
            out.extend(t.elts if isinstance(t, ast.Tuple) else [t])
        return out
    if isinstance(node, ast.AugAssign):
        return [node.target]
    return []


def _array_slice_assignments(source: str) -> list[str]:
    """Slice assignments ``x[..., :] = <not a number>`` (also augmented, also in a tuple
    of targets) inside numba-decorated functions of ``source``, as ``"LINE: statement"``.
    A row assignment ``x[i] = row`` compiles the same error path but cannot be told from a
    scalar one without types: not found here."""
    out = []
    for fn in ast.walk(ast.parse(source)):
        if not isinstance(fn, ast.FunctionDef) or not any(
                "jit" in ast.unparse(d) for d in fn.decorator_list):
            continue
        for node in ast.walk(fn):
            sliced = [t for t in _targets(node) if isinstance(t, ast.Subscript)
                      and any(isinstance(x, ast.Slice) for x in ast.walk(t.slice))]
            if not sliced:
                continue
            v = node.value.operand if isinstance(node.value, ast.UnaryOp) else node.value
            values = v.elts if isinstance(v, ast.Tuple) else [v]
            if not all(isinstance(x, ast.Constant) or ast.unparse(x) in ("np.nan", "np.inf")
                       for x in values):
                out.append(f"{node.lineno}: {ast.unparse(node)}")
    return out


def test_kernels_copy_vectors_without_slice_assignment():
    """numba compiles a string-formatting error path for every slice assignment from an
    array (about 4 s per process on first use, reachmap._arraycopy): kernels use
    copy_into (or loops) instead."""
    found = [f"{p.relative_to(REPO)}:{hit}" for p in sorted(PKG.rglob("*.py"))
             for hit in _array_slice_assignments(p.read_text())]
    assert not found, found


def test_slice_assignment_scan_can_fail():
    src = ("import numba\n@numba.njit(cache=True)\ndef f(a, b):\n    a[:] = b\n"
           "    a[1:] = 0.0\n    a[:2] = -np.inf\n    a[0] = b[0]\n    a[:] += b\n"
           "    a[:1], b[0] = b, 1.0\n\ndef g(a, b):\n    a[:] = b\n")
    assert _array_slice_assignments(src) == ["4: a[:] = b", "8: a[:] += b",
                                             "9: a[:1], b[0] = (b, 1.0)"]


def _parallel_kernels(source: str) -> list[str]:
    """numba ``parallel=True`` decorators and ``prange`` loops in ``source``."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.keyword) and node.arg == "parallel" and \
                isinstance(node.value, ast.Constant) and node.value.value is True:
            out.append(f"{node.value.lineno}: parallel=True")
        elif isinstance(node, ast.Call) and ast.unparse(node.func).endswith("prange"):
            out.append(f"{node.lineno}: {ast.unparse(node)}")
    return out


def test_no_kernel_uses_numbas_parallel_threading_layer():
    """Batch kernels are serial and nogil, run by reachmap._rows.run_rows: a prange kernel
    compiles twice (about 30 s more on first use) and needs a threading layer."""
    found = [f"{p.relative_to(REPO)}:{hit}" for p in sorted(PKG.rglob("*.py"))
             for hit in _parallel_kernels(p.read_text())]
    assert not found, found
    assert sorted(_parallel_kernels("@nb.njit(parallel=True)\ndef f(n):\n    for i in "
                                    "nb.prange(n):\n        pass\n")) == [
        "1: parallel=True", "3: nb.prange(n)"]
