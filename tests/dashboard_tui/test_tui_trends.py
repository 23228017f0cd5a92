"""Trend buffers (min/max/last per time bucket, folded into plot columns) and the braille plot."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal

from dashboard_tui.plot import BRAILLE_BASE, PlotLine, braille_cells, dot_spans, nice_range, render_plot
from dashboard_tui.trends import CHARTS, TrendSeries, TrendSet, TrendWindow
from protocol.tag_table import default_catalogue


def _reference_window(
    samples: list[tuple[float, float]], bucket_s: float, now: float, n_buckets: int, columns: int
) -> tuple[list[float], list[float], list[float]]:
    """Per column: min, max and last (in arrival order) of the samples whose bucket falls in it."""
    first = int(now // bucket_s) - n_buckets + 1
    edges = [(c * n_buckets) // columns for c in range(columns)] + [n_buckets]
    lo, hi, last = [], [], []
    for c in range(columns):
        start, stop = first + edges[c], first + edges[c + 1]
        inside = [(int(t // bucket_s), v) for t, v in samples if start <= int(t // bucket_s) < stop]
        if not inside:
            lo.append(math.nan), hi.append(math.nan), last.append(math.nan)
            continue
        values = [v for _, v in inside]
        newest = max(b for b, _ in inside)
        lo.append(min(values)), hi.append(max(values)), last.append([v for b, v in inside if b == newest][-1])
    return lo, hi, last


def test_a_window_folds_buckets_into_columns_with_their_min_max_and_last() -> None:
    series = TrendSeries(bucket_s=1.0, capacity=100)
    for t, v in [(10.2, 3.0), (10.7, -1.0), (11.5, 5.0), (12.1, 2.0), (13.9, 4.0)]:
        series.add(t, v)
    window = series.window(now=13.5, span_s=4.0, columns=2)  # buckets 10, 11 | 12, 13
    assert_allclose(window.lo, [-1.0, 2.0])
    assert_allclose(window.hi, [5.0, 4.0])
    assert_allclose(window.last, [5.0, 4.0])


def test_columns_without_samples_are_nan() -> None:
    series = TrendSeries(bucket_s=1.0, capacity=100)
    series.add(5.0, 1.0)
    window = series.window(now=9.0, span_s=5.0, columns=5)  # buckets 5..9, only 5 holds a value
    assert_allclose(window.lo, [1.0, np.nan, np.nan, np.nan, np.nan])
    assert np.isnan(window.last[1:]).all()


def test_a_sample_older_than_the_ring_is_not_kept_and_stale_slots_read_as_empty() -> None:
    series = TrendSeries(bucket_s=1.0, capacity=10)
    assert series.add(3.0, 1.0)
    assert series.add(25.0, 2.0)  # bucket 25 takes slot 5; bucket 3's slot 3 is now stale
    assert not series.add(15.0, 9.0)  # 25 - 15 >= capacity: would overwrite a newer slot
    window = series.window(now=25.0, span_s=30.0, columns=10)  # only the last 10 buckets exist
    assert np.nanmax(window.hi) == 2.0
    assert np.count_nonzero(~np.isnan(window.lo)) == 1


def test_non_finite_or_negative_times_and_values_are_refused() -> None:
    series = TrendSeries()
    assert not series.add(math.nan, 1.0)
    assert not series.add(1.0, math.inf)
    assert not series.add(-1.0, 1.0)
    assert math.isnan(series.latest())


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.tuples(st.floats(0.0, 50.0), st.floats(-1e3, 1e3)), min_size=1, max_size=80),
    st.integers(1, 12),
    st.floats(5.0, 60.0),
)
def test_the_window_equals_a_brute_force_fold_of_the_samples(
    samples: list[tuple[float, float]], columns: int, span: float
) -> None:
    bucket_s, capacity = 0.5, 200  # the ring holds 100 s: every sample of 0-50 s is kept
    series = TrendSeries(bucket_s, capacity)
    for t, v in samples:
        series.add(t, v)
    now = 50.0
    window = series.window(now, span, columns)
    n_buckets = max(min(int(round(span / bucket_s)), capacity), columns)
    lo, hi, last = _reference_window(samples, bucket_s, now, n_buckets, columns)
    assert_allclose(window.lo, lo)
    assert_allclose(window.hi, hi)
    assert_allclose(window.last, last)


def test_a_trend_set_keeps_only_numeric_samples_of_its_tags() -> None:
    trends = TrendSet(("a", "b"))
    assert trends.add("a", 1.0, 2.5)
    assert trends.add("a", 1.5, 3)
    assert not trends.add("a", 2.0, True)  # a boolean is not a trend value
    assert not trends.add("c", 1.0, 1.0)
    assert trends.series("a").latest() == 3.0


def test_every_chart_draws_catalogue_tags_in_the_charts_unit() -> None:
    catalogue = default_catalogue()
    for chart in CHARTS:
        for spec in chart.series:
            assert spec.path in catalogue, spec.path
            assert catalogue[spec.path].unit == chart.unit, (chart.title, spec.path)


# --------------------------------------------------------------------------- plot


def test_a_full_left_column_raises_dots_1_2_3_and_7() -> None:
    top = np.array([0, -1], dtype=np.int64)
    bottom = np.array([3, -1], dtype=np.int64)
    assert_array_equal(braille_cells(top, bottom, height=1), [[0x01 | 0x02 | 0x04 | 0x40]])


def test_a_value_at_the_top_edge_raises_the_top_dot_row_and_at_the_bottom_the_last() -> None:
    window = TrendWindow(lo=np.array([10.0, 0.0]), hi=np.array([10.0, 0.0]), last=np.array([10.0, 0.0]))
    top, bottom = dot_spans(window, 0.0, 10.0, rows=8)
    assert top[0] == bottom[0] == 0
    assert bottom[1] == 7 and top[1] == 0  # the second column joins the previous value: a stroke


def test_a_plot_has_the_asked_height_and_width_and_braille_cells_only_in_the_plot_area() -> None:
    t = np.linspace(0.0, 60.0, 241)
    series = TrendSeries()
    for ti, vi in zip(t, np.sin(t / 5.0), strict=True):
        series.add(float(ti), float(vi))
    width, height = 40, 5
    lines = render_plot([PlotLine(series.window(60.0, 60.0, 2 * width), "red")], width, height, span_s=60.0)
    assert len(lines) == height + 1  # plus the time axis
    for line in lines[:-1]:
        assert line.cell_len == 7 + 1 + width
        assert all(BRAILLE_BASE <= ord(ch) <= BRAILLE_BASE + 0xFF for ch in line.plain[8:])
    assert "now" in lines[-1].plain


@given(st.floats(-1e6, 1e6), st.floats(-1e6, 1e6), st.floats(0.0, 1e3))
def test_a_nice_range_holds_the_data_and_at_least_the_minimum_span(a: float, b: float, min_span: float) -> None:
    lo, hi = nice_range(a, b, min_span)
    assert lo <= min(a, b) and hi >= max(a, b)
    assert hi - lo >= min_span * (1 - 1e-9)
    assert hi > lo


def test_without_data_the_range_is_the_minimum_span_about_zero() -> None:
    assert nice_range(math.nan, math.nan) == (0.0, 1.0)
    lo, hi = nice_range(0.0, 0.0, 10.0)
    assert lo <= -5.0 and hi >= 5.0


@pytest.mark.parametrize("min_span", [0.1, 50.0])
def test_a_flat_line_is_drawn_in_the_middle_not_magnified(min_span: float) -> None:
    series = TrendSeries()
    for i in range(100):
        series.add(i * 0.25, 100.0 + (1e-4 if i % 2 else 0.0))  # jitter far below the minimum span
    lines = render_plot([PlotLine(series.window(25.0, 25.0, 40), "red")], 20, 4, min_span=min_span)
    raised = [i for i, line in enumerate(lines) if any(ord(ch) > BRAILLE_BASE for ch in line.plain[8:])]
    assert raised and max(raised) - min(raised) <= 1  # one line, not a band across the plot
