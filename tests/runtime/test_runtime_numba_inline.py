"""numba's inliner without its copies of a call site's own IR: the same code, and numba left alone where it is not the checked one."""

import copy

import numba
import pytest
from hypothesis import given
from hypothesis import strategies as st
from numba.core import inline_closurecall

from runtime.jit import COMPILED
from runtime.numba_inline import _SiteCopy, inliner_checked, skip_site_copies


@numba.njit(inline="always")
def _clipped(x: float, k: float) -> float:
    y = x * k
    if y > 10.0:
        y = 10.0
    return y


@numba.njit(inline="always")
def _nested(x: float) -> float:
    return _clipped(_clipped(x, 1.5), 0.5) - x  # the same callee twice inside a callee itself inlined twice


@numba.njit
def _many_sites(a: float, b: float) -> float:
    return _clipped(a, 2.0) + _clipped(b, 3.0) + _nested(a) + _nested(b)


@pytest.mark.skipif(not COMPILED, reason="the models import runtime.jit's numba only compiled")
def test_the_models_import_skips_the_copies_of_the_checked_inliner_and_leaves_any_other() -> None:
    worker = inline_closurecall.InlineWorker
    if getattr(worker, "_site_copies_skipped", False):  # it was the checked source when runtime.jit was imported
        assert isinstance(inline_closurecall.copy, _SiteCopy)
        assert skip_site_copies()  # again: nothing more to do
    else:
        assert not inliner_checked(worker) and not skip_site_copies()
        assert not isinstance(inline_closurecall.copy, _SiteCopy)


def test_an_inliner_of_other_source_is_not_taken_for_the_checked_one() -> None:
    class OtherWorker:
        def inline_ir(self) -> None:
            """Not numba's."""

        def inline_function(self) -> None:
            """Not numba's."""

    assert not inliner_checked(OtherWorker)
    assert not inliner_checked(type("Bare", (), {}))  # no such methods at all


def test_the_site_copy_is_a_deep_copy_except_while_the_ir_is_the_sites_own() -> None:
    site, value = _SiteCopy(), {"block": [1, 2]}
    copied = site.deepcopy(value)
    assert copied == value and copied is not value and copied["block"] is not value["block"]
    site.own = True
    assert site.deepcopy(value) is value
    assert site.copy is copy.copy  # the rest of the module as it is


@pytest.mark.skipif(not COMPILED, reason="inlining is numba's")
@given(st.floats(-20.0, 20.0), st.floats(-20.0, 20.0))
def test_a_callee_inlined_at_many_sites_computes_at_each_what_it_computes_alone(a: float, b: float) -> None:
    assert _many_sites(a, b) == _many_sites.py_func(a, b)
