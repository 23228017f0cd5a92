"""What the cluster tests share: the study they run, and results compared bit for bit."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from numpy.testing import assert_equal

from offline.study import CRASH_STOP_STUDY, StudyRun

VALUES = (110.0, 120.0)  # n_th (rpm): with the standard scheme, three variants
DURATION_S = 40.0  # (s) short runs: the crash stops end by their duration, the wall time stays modest
SHIPS = 3  # sampled ships of the Monte Carlo
SPEC = CRASH_STOP_STUDY


def plain(value: Any) -> Any:
    """Dataclasses, NamedTuples, tuples and dicts as nested lists and dicts (arrays kept), for ``assert_equal``."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, tuple | list):
        return [plain(v) for v in value]
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    return value


def assert_same_results(a: StudyRun, b: StudyRun) -> None:
    """Every run of two studies equal, bit for bit (NaN equal to NaN): series, KPIs, ends, the Monte Carlo."""
    assert a.monte_carlo is not None and b.monte_carlo is not None
    assert_equal(plain(a.results), plain(b.results))
    assert_equal(plain(a.rows), plain(b.rows))
    assert_equal(plain(a.monte_carlo.kpis), plain(b.monte_carlo.kpis))  # of each sampled ship, from its record where it ran
    assert a.monte_carlo.ends_on_limit == b.monte_carlo.ends_on_limit
    for x, y in zip(a.results, b.results, strict=True):
        assert np.array_equal(x.series.plant.nu, y.series.plant.nu)  # exact, not within a tolerance
