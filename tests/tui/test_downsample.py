"""Downsampling for the charts: bounded points, extremes kept, order kept."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from app.tui.downsample import envelope, means

values = st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=0, max_size=3000)


@given(values, st.integers(1, 300))
def test_envelope_keeps_the_extremes_in_at_most_two_points_per_bucket(ys, buckets):
    xs = list(range(len(ys)))
    out_x, out_y = envelope(xs, ys, buckets)
    assert len(out_x) == len(out_y) <= max(len(ys), 2 * buckets)
    assert out_x == sorted(out_x)
    if ys:
        assert min(out_y) == min(ys) and max(out_y) == max(ys)
        assert min(xs) <= out_x[0] and out_x[-1] <= max(xs)


@given(values, st.integers(1, 300))
def test_means_stay_within_the_data(ys, buckets):
    xs = [float(i) for i in range(len(ys))]
    out_x, out_y = means(xs, ys, buckets)
    assert len(out_x) <= max(buckets, 0) or len(out_x) == len(ys)
    assert len(out_x) <= len(ys)
    if ys:
        assert min(ys) - 1e-6 <= min(out_y) and max(out_y) <= max(ys) + 1e-6
        assert out_x == sorted(out_x)


def test_a_long_run_reduces_to_two_points_a_bucket():
    ys = [float(i % 977) for i in range(1_000_000)]
    xs = list(range(len(ys)))
    out_x, out_y = envelope(xs, ys, 150)
    assert len(out_x) == 300 and out_x == sorted(out_x)
    assert set(out_y) == {0.0, 976.0}  # each bucket of 6,667 points holds a whole period of 977
