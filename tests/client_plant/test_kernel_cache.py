"""numba's cache of the kernels is dropped when any kernel source changes, kept otherwise."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import pytest

from client_plant import _kernel_cache

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture()
def tree(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A copy of the kernel sources, importable, with fake cache files beside them."""
    for module in _kernel_cache.KERNEL_MODULES:
        rel = Path(*module.split(".")).with_suffix(".py")
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(ROOT / rel, tmp_path / rel)
        (tmp_path / rel.parent / "__init__.py").touch()
        cache = tmp_path / rel.parent / "__pycache__"
        cache.mkdir(exist_ok=True)
        (cache / f"{rel.stem}.step-10.py311.nbi").write_text("index")
        (cache / f"{rel.stem}.step-10.py311.1.nbc").write_text("code")
    (tmp_path / "client_plant" / "__pycache__" / "plant.cpython-311.pyc").write_text("bytecode")
    monkeypatch.syspath_prepend(str(tmp_path))
    for name in list(sys.modules):
        if name.split(".")[0] in {"client_plant", "server_controller", "offline"}:
            monkeypatch.delitem(sys.modules, name)
    return tmp_path


def _numba_files(root: Path) -> list[Path]:
    return sorted(root.rglob("*.nb[ic]"))


def test_unknown_cache_files_are_dropped_once_and_then_kept(tree: Path) -> None:
    assert len(_numba_files(tree)) == 2 * len(_kernel_cache.KERNEL_MODULES)
    assert _kernel_cache.refresh_kernel_caches() is True
    assert _numba_files(tree) == []
    assert (tree / "client_plant" / "__pycache__" / "plant.cpython-311.pyc").exists()
    fresh = tree / "client_plant" / "__pycache__" / "kernel.plant_step-1.py311.nbi"
    fresh.write_text("index")
    assert _kernel_cache.refresh_kernel_caches() is False
    assert fresh.exists()


def test_a_change_to_a_callee_drops_its_callers_cache_too(tree: Path) -> None:
    _kernel_cache.refresh_kernel_caches()
    caller = tree / "client_plant" / "__pycache__" / "kernel.plant_step-1.py311.nbi"
    driver = tree / "offline" / "__pycache__" / "compiled._cycle_serial-1.py311.nbi"
    caller.write_text("index")
    driver.write_text("index")
    callee = tree / "client_plant" / "_kernel_prime_mover.py"
    callee.write_text(callee.read_text() + "\n# changed\n")
    assert _kernel_cache.refresh_kernel_caches() is True
    assert not caller.exists() and not driver.exists()


def test_the_driver_counts_as_cached_only_once_its_compiled_code_is_beside_it(tree: Path) -> None:
    assert _kernel_cache.kernels_cached() is False  # the fake files were dropped as unknown
    (tree / "offline" / "__pycache__" / "compiled._run_ships-200.py311.nbi").write_text("index")
    assert _kernel_cache.kernels_cached() is True
