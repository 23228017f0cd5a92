from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from runtime.pages import HAS_HUGE_PAGES, fresh_rows


def _vm_flags_at(address: int) -> list[str]:
    """The VmFlags of this process's mapping that holds ``address``."""
    holds = False
    for line in Path("/proc/self/smaps").read_text().splitlines():
        head = line.split(maxsplit=1)[0]
        if "-" in head and not head.endswith(":"):  # a mapping's first line: its address range
            lo, hi = (int(x, 16) for x in head.split("-"))
            holds = lo <= address < hi
        elif holds and line.startswith("VmFlags:"):
            return line.split()[1:]
    raise AssertionError(f"no mapping holds {address:#x}")


def test_fresh_rows_are_what_np_empty_gives_and_hold_what_is_written() -> None:
    rows = fresh_rows((3, 500, 7))
    rows[:] = np.arange(7.0)
    assert rows.shape == (3, 500, 7) and rows.dtype == np.float64 and rows.flags.c_contiguous and rows.flags.writeable
    assert np.array_equal(rows[2, 499], np.arange(7.0))
    assert fresh_rows((0, 35)).shape == (0, 35)


@pytest.mark.skipif(not HAS_HUGE_PAGES, reason="this kernel has no transparent huge pages")
def test_large_fresh_rows_are_advised_never_to_take_huge_pages() -> None:
    rows = fresh_rows((40, 2400, 35))  # 27 MB, above the 4 MiB from which numpy advises huge pages
    rows[:] = 1.0
    assert "nh" in _vm_flags_at(rows.ctypes.data + rows.nbytes // 2)
