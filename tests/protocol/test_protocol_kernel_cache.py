"""numba's cache of a kernel group is dropped when any of the group's sources changes, kept otherwise."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

import pytest

from protocol import kernel_cache

CALLEE, CALLER, DRIVER = "kpkg.callee", "kpkg.caller", "kdrv.driver"
GROUP = (CALLEE, CALLER)
ALL = (CALLEE, CALLER, DRIVER)


@pytest.fixture()
def tree(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Two importable packages of kernel modules, with fake numba cache files beside them."""
    for module in ALL:
        rel = Path(*module.split(".")).with_suffix(".py")
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(f"# {module}\n")
        (tmp_path / rel.parent / "__init__.py").touch()
        cache = tmp_path / rel.parent / "__pycache__"
        cache.mkdir(exist_ok=True)
        (cache / f"{rel.stem}.step-10.py311.nbi").write_text("index")
        (cache / f"{rel.stem}.step-10.py311.1.nbc").write_text("code")
    (tmp_path / "kpkg" / "__pycache__" / "other.cpython-311.pyc").write_text("bytecode")
    monkeypatch.syspath_prepend(str(tmp_path))
    for name in [n for n in sys.modules if n.split(".")[0] in {"kpkg", "kdrv"}]:
        monkeypatch.delitem(sys.modules, name)  # each test's own tree, not an earlier one's
    importlib.invalidate_caches()
    return tmp_path


def _numba_files(root: Path) -> list[Path]:
    return sorted(root.rglob("*.nb[ic]"))


def test_unknown_cache_files_are_dropped_once_and_then_kept(tree: Path) -> None:
    assert kernel_cache.refresh_kernel_caches(GROUP) is True
    assert [f.parent.parent.name for f in _numba_files(tree)] == ["kdrv", "kdrv"]  # not of the group: kept
    assert (tree / "kpkg" / "__pycache__" / "other.cpython-311.pyc").exists()
    fresh = tree / "kpkg" / "__pycache__" / "caller.plant_step-1.py311.nbi"
    fresh.write_text("index")
    assert kernel_cache.refresh_kernel_caches(GROUP) is False
    assert fresh.exists()


def test_a_change_to_a_callee_drops_its_callers_cache_too(tree: Path) -> None:
    kernel_cache.refresh_kernel_caches(GROUP)
    caller = tree / "kpkg" / "__pycache__" / "caller.plant_step-1.py311.nbi"
    caller.write_text("index")
    callee = tree / "kpkg" / "callee.py"
    callee.write_text(callee.read_text() + "# changed\n")
    assert kernel_cache.refresh_kernel_caches(GROUP) is True
    assert not caller.exists()


def test_two_groups_sharing_a_directory_keep_their_own_stamps(tree: Path) -> None:
    kernel_cache.refresh_kernel_caches(GROUP)
    kernel_cache.refresh_kernel_caches(ALL)
    kept = tree / "kpkg" / "__pycache__" / "caller.plant_step-1.py311.nbi"
    kept.write_text("index")
    for _ in range(2):  # alternating groups do not drop each other's fresh caches
        assert kernel_cache.refresh_kernel_caches(GROUP) is False
        assert kernel_cache.refresh_kernel_caches(ALL) is False
    assert kept.exists()


def test_an_entry_counts_as_cached_only_once_its_compiled_code_is_beside_it(tree: Path) -> None:
    assert kernel_cache.kernels_cached(ALL, DRIVER) is False  # the fake files were dropped as unknown
    (tree / "kdrv" / "__pycache__" / "driver._run_ships-200.py311.nbi").write_text("index")
    assert kernel_cache.kernels_cached(ALL, DRIVER) is True


def test_an_unknown_module_is_named() -> None:
    with pytest.raises(ImportError, match="no_such_kernel"):
        kernel_cache.refresh_kernel_caches(("no_such_kernel",))
