"""A kernel module's numba cache is dropped when its source or a source it imports changes, kept otherwise; arrays derived from sources are kept beside it."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

import numpy as np
import pytest

from runtime import kernel_cache

CALLEE, CALLER, DRIVER = "kpkg.callee", "kpkg.caller", "kdrv.driver"
GROUP = (CALLEE, CALLER)
ALL = (CALLEE, CALLER, DRIVER)
SOURCES = {
    "kpkg.callee": "import math\n",
    "kpkg.constants": "GRAVITY = 9.81\n",
    "kpkg.caller": "from kpkg import callee\nfrom kpkg.constants import GRAVITY\nimport kother.helper\n",
    "kdrv.driver": "from kpkg import caller\n\ndef later():\n    import kdrv.lazy\n",
    "kdrv.lazy": "",
    "kother.helper": "",
}


@pytest.fixture()
def tree(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Three importable packages of kernel modules, with fake numba cache files beside them."""
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)  # beside them, whatever the developer's numba is told
    for module, text in SOURCES.items():
        rel = Path(*module.split(".")).with_suffix(".py")
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
        (tmp_path / rel.parent / "__init__.py").touch()
        cache = tmp_path / rel.parent / "__pycache__"
        cache.mkdir(exist_ok=True)
        (cache / f"{rel.stem}.step-10.py311.nbi").write_text("index")
        (cache / f"{rel.stem}.step-10.py311.1.nbc").write_text("code")
    (tmp_path / "kpkg" / "__pycache__" / "other.cpython-311.pyc").write_text("bytecode")
    monkeypatch.syspath_prepend(str(tmp_path))
    for name in [n for n in sys.modules if n.split(".")[0] in {"kpkg", "kdrv", "kother"}]:
        monkeypatch.delitem(sys.modules, name)  # each test's own tree, not an earlier one's
    importlib.invalidate_caches()
    return tmp_path


def _cached(tree: Path, module: str) -> Path:
    """A fresh cache file of ``module``, as numba writes after compiling it."""
    package, stem = module.split(".")
    path = tree / package / "__pycache__" / f"{stem}.plant_step-1.py311.nbi"
    path.write_text("index")
    return path


def _change(tree: Path, module: str) -> None:
    path = tree / Path(*module.split(".")).with_suffix(".py")
    path.write_text(path.read_text() + "# changed\n")


def test_cache_files_without_a_stamp_are_dropped_once_and_then_kept(tree: Path) -> None:
    assert kernel_cache.refresh_kernel_caches(GROUP) is True
    left = sorted(f.relative_to(tree).as_posix() for f in tree.rglob("*.nb[ic]"))
    assert all(not f.startswith("kpkg/__pycache__/call") for f in left)  # the group's: dropped
    assert "kpkg/__pycache__/constants.step-10.py311.nbi" in left  # imported, but not a kernel the group names
    assert "kdrv/__pycache__/driver.step-10.py311.nbi" in left  # not of the group
    assert (tree / "kpkg" / "__pycache__" / "other.cpython-311.pyc").exists()
    fresh = _cached(tree, CALLER)
    assert kernel_cache.refresh_kernel_caches(GROUP) is False
    assert fresh.exists()


def test_a_change_to_a_callee_drops_its_callers_cache_too(tree: Path) -> None:
    kernel_cache.refresh_kernel_caches(GROUP)
    caller = _cached(tree, CALLER)
    _change(tree, CALLEE)
    assert kernel_cache.refresh_kernel_caches(GROUP) is True
    assert not caller.exists()


def test_a_change_to_a_module_of_constants_the_kernel_imports_drops_its_cache(tree: Path) -> None:
    kernel_cache.refresh_kernel_caches(GROUP)
    caller, callee = _cached(tree, CALLER), _cached(tree, CALLEE)
    _change(tree, "kpkg.constants")  # numba froze GRAVITY into the caller's machine code
    assert kernel_cache.refresh_kernel_caches(GROUP) is True
    assert not caller.exists()
    assert callee.exists()  # does not import it


def test_a_change_to_a_caller_keeps_its_callees_cache(tree: Path) -> None:
    kernel_cache.refresh_kernel_caches(ALL)
    callee, caller = _cached(tree, CALLEE), _cached(tree, CALLER)
    _change(tree, DRIVER)
    kernel_cache.refresh_kernel_caches(ALL)
    assert callee.exists() and caller.exists()


def test_two_groups_naming_the_same_modules_never_drop_each_others_fresh_caches(tree: Path) -> None:
    kernel_cache.refresh_kernel_caches(GROUP)
    kernel_cache.refresh_kernel_caches(ALL)
    callee, caller, driver = _cached(tree, CALLEE), _cached(tree, CALLER), _cached(tree, DRIVER)
    for _ in range(2):
        assert kernel_cache.refresh_kernel_caches(GROUP) is False
        assert kernel_cache.refresh_kernel_caches(ALL) is False
    _change(tree, DRIVER)  # only the larger group's own module
    assert kernel_cache.refresh_kernel_caches(ALL) is True
    assert kernel_cache.refresh_kernel_caches(GROUP) is False
    assert callee.exists() and caller.exists() and not driver.exists()


def test_modules_of_other_packages_and_imports_inside_functions_do_not_count(tree: Path) -> None:
    kernel_cache.refresh_kernel_caches(ALL)
    caller, driver = _cached(tree, CALLER), _cached(tree, DRIVER)
    _change(tree, "kother.helper")  # a package no module of the group belongs to
    _change(tree, "kdrv.lazy")  # imported when a function runs, not when numba reads the globals
    assert kernel_cache.refresh_kernel_caches(ALL) is False
    assert caller.exists() and driver.exists()


def test_a_kernels_sources_are_itself_and_what_it_imports_from_the_packages(tree: Path) -> None:
    packages = frozenset({"kpkg", "kdrv"})
    assert set(kernel_cache.kernel_sources(DRIVER, packages)) == {
        "kdrv.driver", "kpkg", "kpkg.caller", "kpkg.callee", "kpkg.constants",
    }
    assert set(kernel_cache.kernel_sources(CALLEE, packages)) == {"kpkg.callee"}


def test_relative_imports_resolve_to_the_modules_they_name(tree: Path) -> None:
    (tree / "kpkg" / "caller.py").write_text("from . import callee\nfrom .constants import GRAVITY\n")
    (tree / "kpkg" / "__init__.py").write_text("from .callee import *\n")
    assert set(kernel_cache.kernel_sources(CALLER, frozenset({"kpkg"}))) == {
        "kpkg", "kpkg.caller", "kpkg.callee", "kpkg.constants",
    }


def test_the_stamps_of_a_group_from_before_are_removed(tree: Path) -> None:
    old = tree / "kpkg" / "__pycache__" / "kernels-0123456789ab.sha256"
    old.write_text("digest\n")
    kernel_cache.refresh_kernel_caches(GROUP)
    assert not old.exists()


def test_an_entry_counts_as_cached_only_once_its_compiled_code_is_beside_it(tree: Path) -> None:
    assert kernel_cache.kernels_cached(ALL, DRIVER) is False  # the fake files were dropped as unknown
    _cached(tree, DRIVER)
    assert kernel_cache.kernels_cached(ALL, DRIVER) is True


def test_an_unknown_module_is_named() -> None:
    with pytest.raises(ImportError, match="no_such_kernel"):
        kernel_cache.refresh_kernel_caches(("no_such_kernel",))


def test_under_numba_cache_dir_the_cache_refreshed_is_the_one_numba_keeps_there(
    tree: Path, tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch
) -> None:
    from numba.core.caching import UserProvidedCacheLocator

    root = tmp_path_factory.mktemp("numba-cache")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(root))
    source = tree / "kpkg" / "caller.py"
    cache = root / UserProvidedCacheLocator.get_suitable_cache_subpath(str(source))  # numba's own naming
    cache.mkdir()
    stale = cache / "caller.plant_step-1.py311.nbi"
    stale.write_text("index")
    beside = tree / "kpkg" / "__pycache__" / "caller.step-10.py311.nbi"
    assert kernel_cache.kernels_cached(GROUP, CALLER) is False
    assert not stale.exists() and beside.exists()  # the cache numba reads is the one refreshed
    fresh = cache / "caller.plant_step-1.py311.nbi"
    fresh.write_text("index")
    assert kernel_cache.kernels_cached(GROUP, CALLER) is True


# ------------------------------------------------------- arrays derived from sources, kept on disk


def _stored(shape: tuple[int, ...] = (2, 3), fill: float = 1.5) -> tuple[np.ndarray, list[int]]:
    """``stored_array`` of ``kpkg.constants`` with a builder that counts its calls."""
    calls: list[int] = []

    def build() -> np.ndarray:
        calls.append(1)
        return np.full(shape, fill)

    return kernel_cache.stored_array("kpkg.constants", "table.npy", build, shape), calls


def _stored_files(tree: Path) -> list[Path]:
    return sorted((tree / "kpkg" / "__pycache__").glob("constants.*.table.npy"))


def test_an_array_left_on_disk_by_one_process_is_loaded_by_the_next_not_built(tree: Path) -> None:
    first, built = _stored()
    again, rebuilt = _stored(fill=9.0)  # a builder that would give another array: not called
    assert built == [1] and rebuilt == [] and np.array_equal(again, first)
    assert len(_stored_files(tree)) == 1


def test_a_damaged_or_misshapen_array_on_disk_is_built_again_and_replaced(tree: Path) -> None:
    _stored()
    (stored,) = _stored_files(tree)
    stored.write_bytes(stored.read_bytes()[:40])  # a copy cut short
    again, calls = _stored()
    assert calls == [1] and np.array_equal(np.load(stored), again)
    wider, calls = _stored(shape=(2, 4))
    assert calls == [1] and np.load(stored).shape == (2, 4) == wider.shape


def test_a_change_of_the_sources_names_another_file_and_the_old_one_goes(tree: Path) -> None:
    _stored()
    (old,) = _stored_files(tree)
    _change(tree, "kpkg.constants")
    _, calls = _stored()
    (new,) = _stored_files(tree)
    assert calls == [1] and new != old and not old.exists()


def test_an_unwritable_cache_is_no_error_the_array_is_built(tree: Path) -> None:
    cache = tree / "kpkg" / "__pycache__"
    for f in cache.iterdir():
        f.unlink()
    cache.rmdir()
    cache.write_text("a file where the cache directory would be")
    first, calls = _stored()
    second, calls_again = _stored()
    assert calls == calls_again == [1] and np.array_equal(first, second)
