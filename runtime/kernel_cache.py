"""Keep numba's on-disk cache of compiled kernels consistent with their sources.

numba's ``cache=True`` keys a cached function on its own file only. A kernel's machine code
also holds what it took from other files when it was compiled: the callees it inlined or
linked (``client_plant.kernel.plant_step`` calls the prime-mover kernel, the offline driver
calls both sides) and the module constants it froze in. A change there leaves the cached code
running the old callee or the old constant.

So each kernel module gets a stamp of its own beside numba's cache files: a hash of its source
and of the sources of every module it imports, directly or not, from the packages of the group
its caller names (``client_plant.kernel.KERNEL_MODULES``, ``server_controller.kernel.KERNEL_MODULES``,
``offline.compiled.KERNEL_MODULES``) and from the two they all share, this one and ``protocol``. When the hash differs
from the stamp, that module's cache files are dropped before any is loaded (numba loads them
at a kernel's first call), and numba compiles it afresh.

The stamp depends on the module alone, not on the group that looked: the plant's modules
import nothing of the controller's or the offline driver's, so the plant's group and the
offline driver's, which both name them, compute the same hash and never drop each other's
files.

Here, with the process infrastructure both sides share (as ``runtime.pacing``): it imports none
of the kernel modules, and knows them only by the names its callers pass; it reads their
imports from their source text, without running them.
"""

from __future__ import annotations

import ast
import contextlib
import hashlib
import logging
import os
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from typing import TypeVar
from importlib.util import find_spec
from pathlib import Path

import numpy as np

from runtime import jit
from runtime.role_log import COMPILED, COMPILING, COMPILING_PROGRESS

__all__ = [
    "compiled_with_notice",
    "compiles_first",
    "kernel_sources",
    "kernels_cached",
    "refresh_kernel_caches",
    "stored_array",
]

_Made = TypeVar("_Made")
_STAMP_SUFFIX = ".kernel-sources.sha256"
_OLD_GROUP_STAMPS = "kernels-*.sha256"  # one stamp per group, before the stamps were per module
_SHARED_PACKAGES = frozenset({__name__.split(".")[0], "protocol"})  # what every side may import
_PROGRESS_S = 5.0  # ours: a compile's progress line every 5 s, often enough to see it move, rarely enough to read


def _source(module: str) -> Path:
    spec = find_spec(module)
    if spec is None or spec.origin is None:
        raise ImportError(f"kernel module {module} not found")
    return Path(spec.origin)


def _cache_dir(source: Path) -> Path:
    """Where numba keeps the cache of ``source``'s kernels: beside it, or under ``NUMBA_CACHE_DIR`` when that is set.

    The second is numba's own naming (``numba.core.caching.UserProvidedCacheLocator``): the
    source directory's name and the SHA-1 of its absolute path.
    """
    root = os.environ.get("NUMBA_CACHE_DIR")
    if not root:
        return source.parent / "__pycache__"
    directory = os.path.dirname(os.path.abspath(source))
    return Path(root) / f"{os.path.basename(directory)}_{hashlib.sha1(directory.encode()).hexdigest()}"


def _module_level_imports(tree: ast.Module) -> Iterator[ast.Import | ast.ImportFrom]:
    """The imports a module runs when it is loaded: its globals, which numba freezes; not those inside functions."""
    pending: list[ast.AST] = list(tree.body)
    while pending:
        node = pending.pop()
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        elif not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            pending.extend(ast.iter_child_nodes(node))


def _package_of(module: str, is_package: bool, level: int, name: str | None) -> str:
    """The absolute name of ``from <level dots><name> import ...`` written in ``module``."""
    if level == 0:
        return name or ""
    parts = module.split(".")
    base = parts[: len(parts) - level + is_package]
    return ".".join([*base, name] if name else base)


def _is_submodule(parent: str, name: str, packages: frozenset[str]) -> bool:
    """Whether ``from parent import name`` names a module of a package rather than a name in a module.

    Looked up in the parent package's directory, so that no module is imported to find out.
    """
    if parent.split(".")[0] not in packages:
        return False
    init = _source(parent)
    if init.name != "__init__.py":
        return False
    return (init.parent / f"{name}.py").is_file() or (init.parent / name / "__init__.py").is_file()


def _imported(module: str, source: Path, packages: frozenset[str]) -> set[str]:
    """The modules of ``packages`` that ``module`` imports at its top level, submodules named in a from-import included."""
    found: set[str] = set()
    for node in _module_level_imports(ast.parse(source.read_bytes(), filename=str(source))):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        else:
            parent = _package_of(module, source.name == "__init__.py", node.level, node.module)
            names = [parent]
            names += [f"{parent}.{alias.name}" for alias in node.names if _is_submodule(parent, alias.name, packages)]
        found.update(n for n in names if n and n.split(".")[0] in packages)
    return found


def kernel_sources(module: str, packages: frozenset[str]) -> dict[str, Path]:
    """``module`` and every module it imports, directly or not, from ``packages``: name to source file."""
    return _closure(module, packages, {})


def _closure(module: str, packages: frozenset[str], imports: dict[str, set[str]]) -> dict[str, Path]:
    """As ``kernel_sources``, each module's own imports read once into ``imports`` for a whole group."""
    sources: dict[str, Path] = {}
    pending = [module]
    while pending:
        name = pending.pop()
        if name in sources:
            continue
        sources[name] = _source(name)
        if name not in imports:
            imports[name] = _imported(name, sources[name], packages) if sources[name].suffix == ".py" else set()
        pending.extend(imports[name] - sources.keys())
    return sources


def _digest(sources: dict[str, Path]) -> str:
    h = hashlib.sha256()
    for name in sorted(sources):
        h.update(name.encode() + b"\0")
        h.update(sources[name].read_bytes())
    return h.hexdigest()


def _refresh_module(module: str, packages: frozenset[str], imports: dict[str, set[str]]) -> bool:
    """Drop ``module``'s numba cache files if its stamp does not match its sources; True where it dropped some."""
    sources = _closure(module, packages, imports)
    source, digest = sources[module], _digest(sources)
    cache = _cache_dir(source)
    stamp = cache / f"{source.stem}{_STAMP_SUFFIX}"
    dropped = False
    try:
        if stamp.is_file() and stamp.read_text().strip() == digest:
            return False
        for f in cache.glob(f"{source.stem}.*.nb[ic]"):
            f.unlink()
            dropped = True
        for old in cache.glob(_OLD_GROUP_STAMPS):
            old.unlink()
        cache.mkdir(parents=True, exist_ok=True)
        stamp.write_text(digest + "\n")
    except OSError:
        pass  # a cache directory that cannot be written: numba keeps its cache elsewhere, or compiles in memory
    return dropped


def refresh_kernel_caches(modules: Sequence[str]) -> bool:
    """Drop the numba cache files of each of ``modules`` whose sources, or those of a module it imports, changed.

    Returns:
        True where cache files were dropped. A cache directory that cannot be written is left
        alone (numba then keeps its cache elsewhere, or compiles in memory).
    """
    packages = frozenset({m.split(".")[0] for m in modules}) | _SHARED_PACKAGES
    imports: dict[str, set[str]] = {}
    dropped = [_refresh_module(m, packages, imports) for m in modules]
    return any(dropped)


def _derived_cache_file(module: str, name: str) -> tuple[Path, list[Path]]:
    """Where to keep a value derived from ``module``'s sources alone, beside numba's cache of it; and the stale copies.

    The file is ``<stem>.<digest>.<name>``, the digest that of ``module``'s source and of every
    module it imports from its own package and the shared ones: a change in any of them names
    another file, and the files of older digests with the same ``name`` are the stale ones.
    """
    packages = frozenset({module.split(".")[0]}) | _SHARED_PACKAGES
    sources = kernel_sources(module, packages)
    source = sources[module]
    cache, digest = _cache_dir(source), _digest(sources)[:16]
    here = cache / f"{source.stem}.{digest}.{name}"
    return here, [f for f in cache.glob(f"{source.stem}.*.{name}") if f != here]


def stored_array(module: str, name: str, build: Callable[[], np.ndarray], shape: tuple[int, ...]) -> np.ndarray:
    """``build()``, from the file an earlier process left beside ``module``'s numba cache, else built and left there.

    The file is ``_derived_cache_file(module, name)``: a change in the sources it is derived
    from names another, so an old file is never read (and goes once the new one is written).
    A file of another ``shape``, cut short or holding a non-finite number is built again; a
    cache that cannot be read or written is no error, the array is then built each time.
    """
    path, stale = _derived_cache_file(module, name)
    try:
        stored = np.load(path, allow_pickle=False)
        if stored.shape == shape and np.all(np.isfinite(stored)):
            return stored  # type: ignore[no-any-return]
    except (OSError, ValueError):
        pass
    built = build()
    partial = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with partial.open("wb") as f:
            np.save(f, built, allow_pickle=False)
        os.replace(partial, path)  # whole or not at all, whichever process writes it
        for old in stale:
            old.unlink(missing_ok=True)
    except OSError:
        with contextlib.suppress(OSError):  # where the directory cannot be, neither can the partial file
            partial.unlink(missing_ok=True)
    return built


def kernels_cached(modules: Sequence[str], entry: str | None = None) -> bool:
    """Whether the compiled code of ``entry`` (one of ``modules``; None: each of them) is in numba's cache beside it, stale caches dropped first.

    False means the next call compiles first (seconds to tens of seconds, once), or that the
    cache lives where numba keeps it when the package cannot be written.
    """
    refresh_kernel_caches(modules)
    sources = [_source(m) for m in (modules if entry is None else (entry,))]
    return all(any(_cache_dir(s).glob(f"{s.stem}.*.nbi")) for s in sources)


def compiles_first(model: str, modules: Sequence[str], entry: str) -> bool:
    """Whether ``model``'s code of ``entry``, one of the kernel modules ``modules``, compiles first (seconds, once: not in numba's cache)."""
    return model == "compiled" and jit.COMPILED and not kernels_cached(modules, entry)


def compiled_with_notice(
    log: logging.Logger, role: str, about_s: int, make: Callable[[], _Made], *, progress_s: float = _PROGRESS_S
) -> _Made:
    """``make()``, which compiles ``role``'s kernels first, said on ``log``: before (how long, Ctrl-C stops), every ``progress_s`` meanwhile (how many functions so far) and after (how long it took).

    The lines are ``runtime.role_log``'s COMPILING, COMPILING_PROGRESS and COMPILED, which the
    panel of ``up`` reads back from the role's log file to show the start.
    """
    log.info(COMPILING.format(role=role, about_s=about_s))
    started = time.monotonic()
    compiled = _CompileCounter()
    done = threading.Event()

    def report() -> None:
        while not done.wait(progress_s):
            log.info(COMPILING_PROGRESS.format(role=role, functions=compiled.count, elapsed_s=time.monotonic() - started))

    reporter = threading.Thread(target=report, name=f"{role}-compile-progress", daemon=True)
    with compiled:
        reporter.start()
        try:
            made = make()
        finally:
            done.set()
            reporter.join()
    log.info(COMPILED.format(role=role, elapsed_s=time.monotonic() - started))
    return made


class _CompileCounter:
    """Counts the functions numba compiles while it is entered (numba's ``numba:compile`` events); 0 without numba."""

    def __init__(self) -> None:
        self.count = 0
        self._listener: object | None = None

    def __enter__(self) -> _CompileCounter:
        try:
            from numba.core import event
        except ImportError:  # the models run uncompiled: nothing to count
            return self
        counter = self

        class _Listener(event.Listener):  # type: ignore[misc]
            def on_start(self, _event: object) -> None:
                pass

            def on_end(self, _event: object) -> None:
                counter.count += 1

        self._listener = _Listener()
        event.register("numba:compile", self._listener)
        return self

    def __exit__(self, *_exc: object) -> None:
        if self._listener is not None:
            from numba.core import event

            event.unregister("numba:compile", self._listener)
            self._listener = None
