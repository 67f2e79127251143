"""Stale numba caches across modules: reachmap._jitcache."""

from __future__ import annotations

import ast
from pathlib import Path

import reachmap
from reachmap import _jitcache

PKG = Path(reachmap.__file__).resolve().parent
NAMES = ("kinematics.py", "constraints/nsv.py", "ik/_view.py")


_CACHING = {"njit", "jit", "vectorize", "guvectorize", "cfunc", "stencil"}


def _name(f: ast.expr) -> str | None:
    return f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else None


def _caches(node: ast.expr) -> bool:
    return isinstance(node, ast.Call) and _name(node.func) in _CACHING and any(
        k.arg == "cache" and isinstance(k.value, ast.Constant) and k.value.value is True
        for k in node.keywords)


def _ast_kernel_modules(pkg: Path) -> set[str]:
    """An independent search on the syntax trees: caching numba decorators, modules that
    call numba with cache=True outside a decorator (factories), modules decorated by a
    top-level name of a factory module."""
    trees = {p.relative_to(pkg).as_posix(): ast.parse(p.read_text()) for p in pkg.rglob("*.py")}
    found, names = set(), set()
    for rel, tree in trees.items():
        decos = {id(d) for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.ClassDef))
                 for d in n.decorator_list}
        if any(_caches(d) for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)
               for d in n.decorator_list):
            found.add(rel)
        if any(_caches(n) and id(n) not in decos for n in ast.walk(tree)):
            found.add(rel)
            names |= {n.name for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
    for rel, tree in trees.items():
        for n in ast.walk(tree):
            if isinstance(n, ast.FunctionDef):
                for d in n.decorator_list:
                    if _name(d.func if isinstance(d, ast.Call) else d) in names:
                        found.add(rel)
    return found


def test_every_kernel_module_is_found():
    # a kernel module left out would keep serving stale code to the kernels that call it
    found = set(_jitcache.kernel_modules(PKG))
    assert found == _ast_kernel_modules(PKG)
    assert {"ik/_view.py", "model/kinematics.py", "planning/_search.py"} <= found


def test_a_factory_and_the_modules_it_decorates_are_found(tmp_path):
    """A decorator that builds cached dispatchers (as the planner's former ``twin``) makes its
    module and every module it decorates kernel modules, even without numba imported."""
    (tmp_path / "_jit.py").write_text(
        "from numba import njit\n\ndef twin(n):\n    def deco(f):\n"
        "        return njit(cache=True, parallel=True)(f), njit(cache=True)(f)\n"
        "    return deco\n")
    (tmp_path / "kern.py").write_text("from ._jit import twin\n\n@twin(8)\ndef k(x):\n"
                                      "    return x\n")
    (tmp_path / "user.py").write_text("from .kern import k\n\ndef run():\n    return k\n")
    assert _jitcache.kernel_modules(tmp_path) == ("_jit.py", "kern.py")
    assert _ast_kernel_modules(tmp_path) == {"_jit.py", "kern.py"}


def _fake_package(tmp_path: Path) -> Path:
    for name in NAMES:
        f = tmp_path / name
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(f"# {name}\n@nb.njit(cache=True, parallel=True)\ndef k(): pass\n")
        cache = f.parent / "__pycache__"
        cache.mkdir(exist_ok=True)
        (cache / f"{f.stem}.k-1.py311.nbi").write_bytes(b"index")
        (cache / f"{f.stem}.k-1.py311.1.nbc").write_bytes(b"code")
        (cache / f"{f.stem}.cpython-311.pyc").write_bytes(b"pyc")
    (tmp_path / "plain.py").write_text("x = 'cache=True'\n")  # no kernel: not hashed
    return tmp_path


def _numba_files(pkg: Path) -> list[Path]:
    return sorted([*pkg.rglob("*.nbi"), *pkg.rglob("*.nbc")])


def test_the_fake_package_has_the_kernel_modules_it_was_given(tmp_path):
    assert _jitcache.kernel_modules(_fake_package(tmp_path)) == tuple(sorted(NAMES))


def test_caches_of_changed_kernels_are_removed(tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)  # the caches beside the modules
    pkg = _fake_package(tmp_path)
    assert _jitcache.refresh(pkg)  # no stamp yet: unknown sources
    assert _numba_files(pkg) == []
    assert len(list(pkg.rglob("*.pyc"))) == len(NAMES)  # others stay
    (pkg / "ik" / "__pycache__" / "_view.k-1.py311.nbi").write_bytes(b"index")
    assert not _jitcache.refresh(pkg)  # same sources: the new cache is kept
    assert len(_numba_files(pkg)) == 1
    # an edit of one module (here nsv.py) invalidates the caches of all of them
    (pkg / "constraints" / "nsv.py").write_text("# changed\n@njit(cache=True)\ndef k(): pass\n")
    assert _jitcache.refresh(pkg)
    assert _numba_files(pkg) == []


def test_a_new_kernel_module_invalidates_the_caches(tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    pkg = _fake_package(tmp_path)
    _jitcache.refresh(pkg)
    (pkg / "ik" / "__pycache__" / "_view.k-1.py311.nbi").write_bytes(b"index")
    (pkg / "plain.py").write_text("@numba.njit(cache=True)\ndef k(): pass\n")
    assert _jitcache.refresh(pkg)
    assert _numba_files(pkg) == []


def test_decorators_are_recognised_in_code_only(tmp_path):
    cases = {
        "plain.py": ("@njit(cache=True)\ndef k(): pass\n", True),
        "multi.py": ('@nb.njit("f8(f8)", parallel=True,\n          cache=True)\ndef k(x): pass\n',
                     True),
        "vec.py": ('@numba.vectorize(["f8(f8)"], cache=True)\ndef k(x): pass\n', True),
        "indented.py": ("class A:\n    @jit(nopython=True, cache=True)\n    def k(): pass\n",
                        True),
        "comment.py": ("# @njit(cache=True) is how a kernel is cached\n", False),
        "string.py": ('DOC = """\n@njit(cache=True)"""\n', True),  # a line of its own counts
        "nocache.py": ("@njit(cache=False)\ndef k(): pass\n@njit\ndef j(): pass\n", False),
        "inline.py": ('x = "@njit(cache=True)"\n', False),
    }
    for name, (text, _) in cases.items():
        (tmp_path / name).write_text(text)
    assert _jitcache.kernel_modules(tmp_path) == tuple(sorted(n for n, (_, k) in cases.items()
                                                             if k))


def test_cache_folders_follow_numba(tmp_path):
    """NUMBA_CACHE_DIR alone when set (numba's UserProvidedCacheLocator), else __pycache__
    and the user-wide folder (InTree, then UserWide)."""
    import hashlib
    import sys

    pkg = _fake_package(tmp_path / "pkg")
    mods = _jitcache.kernel_modules(pkg)
    src = (pkg / "ik").resolve()
    sub = f"ik_{hashlib.sha1(str(src).encode()).hexdigest()}"
    env = {"NUMBA_CACHE_DIR": str(tmp_path / "nb")}
    dirs = _jitcache.cache_dirs(pkg, mods, env)
    assert (tmp_path / "nb" / sub, True) in dirs and len(dirs) == 3
    env = {"HOME": str(tmp_path / "home"), "XDG_CACHE_HOME": str(tmp_path / "xdg")}
    dirs = dict(_jitcache.cache_dirs(pkg, mods, env))
    assert dirs[pkg / "ik" / "__pycache__"] is True
    if sys.platform.startswith("linux"):
        assert dirs[tmp_path / "xdg" / "numba" / sub] is False


def test_refresh_clears_numba_cache_dir_and_an_existing_user_folder(tmp_path):
    pkg = _fake_package(tmp_path / "pkg")
    mods = _jitcache.kernel_modules(pkg)
    env = {"NUMBA_CACHE_DIR": str(tmp_path / "nb")}
    nb = [d for d, _ in _jitcache.cache_dirs(pkg, mods, env)]
    for d in nb:
        d.mkdir(parents=True)
        (d / "k-1.py311.nbi").write_bytes(b"index")
    assert _jitcache.refresh(pkg, env)
    assert not any(list(d.glob("*.nbi")) for d in nb)
    assert all((d / _jitcache.STAMP).exists() for d in nb)
    # without NUMBA_CACHE_DIR: a user-wide folder is cleared when it exists, not created
    env = {"HOME": str(tmp_path / "home"), "XDG_CACHE_HOME": str(tmp_path / "xdg")}
    user = [d for d, create in _jitcache.cache_dirs(pkg, mods, env) if not create]
    if user:
        user[0].mkdir(parents=True)
        (user[0] / "k-1.py311.nbi").write_bytes(b"index")
        _jitcache.refresh(pkg, env)
        assert not list(user[0].glob("*.nbi"))
        assert all(not d.exists() for d in user[1:])


def test_is_cached_looks_for_the_kernels_index_where_numba_keeps_it(tmp_path):
    env = {"NUMBA_CACHE_DIR": str(tmp_path / "cache"), "HOME": str(tmp_path)}
    assert not _jitcache.is_cached(PKG, "ik/_view.py", "_nsv_batch", env)
    (folder,) = [d for d, _ in _jitcache.cache_dirs(PKG, ("ik/_view.py",), env)]
    folder.mkdir(parents=True)
    (folder / "_view._nsv_batch_other-12.py311.nbi").write_bytes(b"")  # another kernel
    (folder / "_view._nsv_batch-1328.py311.1.nbc").write_bytes(b"")  # data, no index
    assert not _jitcache.is_cached(PKG, "ik/_view.py", "_nsv_batch", env)
    (folder / "_view._nsv_batch-1328.py311.nbi").write_bytes(b"")
    assert _jitcache.is_cached(PKG, "ik/_view.py", "_nsv_batch", env)
    assert not _jitcache.is_cached(PKG, "ik/_view.py", "_epmc_batch", env)


def test_the_second_compile_process_starts_only_when_it_helps(tmp_path, monkeypatch):
    """No second process when the R_o kernels are cached or REACHMAP_PRECOMPILE=0; the
    progress weights then count the compile times of the uncached families only."""
    from reachmap.builder import _warmup

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "empty"))
    monkeypatch.setenv(_warmup.ENV, "0")
    w = _warmup.start_warmup()
    assert w.proc is None and all(w.cold.values())
    assert w.compile_seconds() == _warmup.COMPILE_SECONDS  # the build compiles them all
    assert not w.wait()
    started = []
    monkeypatch.setenv(_warmup.ENV, "1")
    monkeypatch.setattr(_warmup, "allowed", lambda env=None: True)
    monkeypatch.setattr(_warmup.subprocess, "Popen",
                        lambda argv, **kw: started.append(argv) or _FakeProc())
    w = _warmup.start_warmup()
    assert started and started[0][-1] == "reachmap.builder._warmup"
    assert w.compile_seconds()["observation"] == 0.0  # compiled beside the build
    assert w.compile_seconds()["manipulation"] == _warmup.COMPILE_SECONDS["manipulation"]
    assert w.wait() and w.proc is None
    monkeypatch.setattr(_warmup, "uncached", lambda env=None: dict.fromkeys(
        _warmup.COMPILE_SECONDS, False))
    started.clear()
    w = _warmup.start_warmup()  # everything cached: nothing to start, nothing to weigh
    assert not started and w.proc is None and not any(w.compile_seconds().values())


class _FakeProc:
    def poll(self):
        return 0

    def wait(self, timeout=None):
        return 0

    def kill(self):
        raise AssertionError("a finished process is not killed")
