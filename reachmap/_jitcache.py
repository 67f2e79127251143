"""Numba's on-disk cache, and kernels that compile in kernels of other modules.

numba invalidates a cached kernel when its own source file changes, not when a kernel it
calls (and compiles into itself) changes in another file: after an edit of
``constraints/occlusion.py`` alone, the cached view solver of ``ik/_view.py`` would go on
running the old occlusion test. :func:`reachmap.runtime.configure` calls :func:`refresh`,
which compares one hash of all the kernel source files with the one stored beside each
cache folder and, where it differs, removes the package's numba cache files there, so that
every kernel is compiled again.

The kernel modules are found, not listed (:func:`kernel_modules`): every module with a
numba decorator that caches, every module that builds cached dispatchers by calling numba
(a decorator factory) and every module decorated by such a factory. The cache
folders are the ones numba writes to (:mod:`numba.core.caching`'s locators): the folder of
``NUMBA_CACHE_DIR`` when it is set, otherwise the ``__pycache__`` beside the module and,
used by numba when that one is not writable, the user-wide cache folder.

Nothing here imports numba, and nothing runs on import.
"""

from __future__ import annotations

import hashlib
import os
import re
import sys
from collections.abc import Mapping
from pathlib import Path

# a numba decorator or call that caches: njit, nb.njit, numba.jit, vectorize ... with
# cache=True among arguments that may hold one level of parentheses (a signature "f8(f8)",
# a tuple) and span lines
_CACHING = (r"(?:\w+\.)*(?:njit|jit|vectorize|guvectorize|cfunc|stencil)\s*\("
            r"(?:[^()]|\([^()]*\))*?\bcache\s*=\s*True")
_CACHED_KERNEL = re.compile(r"^[ \t]*@" + _CACHING, re.MULTILINE)  # as a decorator
_CACHING_CALL = re.compile(r"(?<![@\w.])" + _CACHING)  # as a call: a decorator factory
_COMMENT_LINE = re.compile(r"^[ \t]*#[^\n]*$", re.MULTILINE)
_CACHE_TRUE = re.compile(r"cache\s*=\s*True")  # a module without it caches nothing
_TOP_NAME = re.compile(r"^(?:def|class)\s+(\w+)", re.MULTILINE)

STAMP = "reachmap-kernels.sha256"


def kernel_modules(pkg_dir: Path) -> tuple[str, ...]:
    """Every module of the package that defines cached numba kernels, as paths relative to
    ``pkg_dir``, sorted. Found, not listed by hand:

    * a module with a caching numba decorator at the start of a line (njit, nb.jit,
      numba.vectorize ... with the argument cache=True);
    * a module that calls one on a function: a decorator factory, which decides how the
      kernels compile (reachmap has none now; the planner's ``twin`` was one);
    * a module with a decorator named after a top-level function or class of such a
      factory module (e.g. ``@factory(256)``).

    Comment lines are ignored; a docstring that shows such a call counts (harmless: the
    module's edits then also refresh the caches).
    """
    raw = {}
    for p in sorted(pkg_dir.rglob("*.py")):
        try:
            raw[p.relative_to(pkg_dir).as_posix()] = p.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError):
            continue
    # cheap tests first (this runs at every start): the patterns are tried, on the code
    # without its comment lines, only where their plain text occurs at all
    caching = {m: _COMMENT_LINE.sub("", t) for m, t in raw.items()
               if "cache" in t and _CACHE_TRUE.search(t)}
    found = {m for m, code in caching.items() if _CACHED_KERNEL.search(code)}
    factories = {m for m, code in caching.items() if _CACHING_CALL.search(code)}
    names = {n for m in factories for n in _TOP_NAME.findall(caching[m])}
    if names:
        deco = re.compile(r"^[ \t]*@(?:\w+\.)*(?:" + "|".join(sorted(names)) + r")\b",
                          re.MULTILINE)
        found |= {m for m, t in raw.items() if any(n in t for n in names)
                  and deco.search(_COMMENT_LINE.sub("", t))}
    return tuple(sorted(found | factories))


def kernel_digest(pkg_dir: Path, modules: tuple[str, ...] | None = None) -> str | None:
    """SHA-256 of the kernel modules' sources (in name order), or None if one cannot be
    read."""
    h = hashlib.sha256()
    for name in kernel_modules(pkg_dir) if modules is None else modules:
        try:
            h.update((pkg_dir / name).read_bytes())
        except OSError:
            return None
    return h.hexdigest()


def _numba_subpath(source_dir: Path) -> str:
    """numba's folder name for the caches of the modules in ``source_dir`` under a cache
    root (``_CacheLocator.get_suitable_cache_subpath``: parent name and SHA-1 of the path)."""
    d = os.path.abspath(source_dir)
    return f"{os.path.basename(d)}_{hashlib.sha1(d.encode()).hexdigest()}"


def _user_cache_root(env: Mapping[str, str]) -> Path | None:
    """numba's user-wide cache folder (``appdirs.user_cache_dir('numba')``) on Linux and
    macOS; None elsewhere."""
    home = Path(env.get("HOME", "~")).expanduser()
    if sys.platform == "darwin":
        return home / "Library" / "Caches" / "numba"
    if sys.platform.startswith("linux"):
        return Path(env.get("XDG_CACHE_HOME") or home / ".cache") / "numba"
    return None


def cache_dirs(pkg_dir: Path, modules: tuple[str, ...],
               env: Mapping[str, str] | None = None) -> list[tuple[Path, bool]]:
    """The folders where numba may keep the caches of ``modules``, each with whether
    :func:`refresh` may create it (numba would create it too).

    With ``NUMBA_CACHE_DIR`` set, numba uses only ``NUMBA_CACHE_DIR/<name>_<sha1>``;
    otherwise the module's ``__pycache__`` and, when that is not writable, the user-wide
    cache folder (checked only if it exists).
    """
    env = os.environ if env is None else env
    sources = sorted({(pkg_dir / m).parent for m in modules})
    root = env.get("NUMBA_CACHE_DIR")
    if root:
        return [(Path(root) / _numba_subpath(s), True) for s in sources]
    user = _user_cache_root(env)
    out = [(s / "__pycache__", True) for s in sources]
    if user is not None:
        out += [(user / _numba_subpath(s), False) for s in sources]
    return out


def refresh(pkg_dir: Path, env: Mapping[str, str] | None = None) -> bool:
    """Remove numba's cache files of the package's kernels wherever they were not made
    from the current kernel sources; returns whether any were removed.

    Args:
        pkg_dir: the package folder (``reachmap/``).
        env: the environment numba reads (default ``os.environ``): ``NUMBA_CACHE_DIR``,
            ``XDG_CACHE_HOME``, ``HOME``.

    Never raises: a folder that cannot be read or written is left alone (numba cannot
    write its caches there either).
    """
    modules = kernel_modules(pkg_dir)
    digest = kernel_digest(pkg_dir, modules)
    if digest is None:
        return False
    removed = False
    for cache, create in cache_dirs(pkg_dir, modules, env):
        stamp = cache / STAMP
        try:
            if stamp.read_text() == digest:
                continue
        except OSError:
            pass
        try:
            if not cache.is_dir():
                if not create:
                    continue
                cache.mkdir(parents=True, exist_ok=True)
            for f in [*cache.glob("*.nbi"), *cache.glob("*.nbc")]:
                f.unlink(missing_ok=True)
                removed = True
            stamp.write_text(digest)
        except OSError:
            pass
    return removed


def is_cached(pkg_dir: Path, module: str, kernel: str,
              env: Mapping[str, str] | None = None) -> bool:
    """Whether numba's cache holds an index for ``kernel`` (a top-level function name) of
    ``module`` (a path relative to ``pkg_dir``, e.g. ``"ik/_view.py"``) in any of the
    folders numba reads (:func:`cache_dirs`): numba names it
    ``<module stem>.<kernel>-<line>.py<version>.nbi``."""
    stem = Path(module).stem
    for cache, _ in cache_dirs(pkg_dir, (module,), env):
        try:
            if any(cache.glob(f"{stem}.{kernel}-*.nbi")):
                return True
        except OSError:
            continue
    return False
