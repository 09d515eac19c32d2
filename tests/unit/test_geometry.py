"""Plane geometry: the circular mean of headings."""

from __future__ import annotations

import math
import random
import statistics

import pytest

from alligatr.geometry import circular_mean


def test_the_mean_of_headings_either_side_of_west_is_west_not_east():
    found = circular_mean([math.pi - 0.1, -math.pi + 0.1, math.pi - 0.05, -math.pi + 0.05])

    assert found is not None
    mean, spread = found
    assert abs(math.remainder(mean - math.pi, 2 * math.pi)) < 1e-12
    assert spread == pytest.approx(0.079, abs=0.001)


def test_the_spread_of_headings_close_together_is_their_standard_deviation():
    rng = random.Random(4)
    headings = [1.2 + rng.gauss(0.0, 0.03) for _ in range(2000)]

    found = circular_mean(headings)

    assert found is not None
    assert found[0] == pytest.approx(statistics.fmean(headings), abs=1e-5)
    assert found[1] == pytest.approx(statistics.pstdev(headings), rel=1e-3)


def test_one_heading_is_its_own_mean_with_no_spread_and_opposite_ones_spread_without_end():
    assert circular_mean([0.4]) == pytest.approx((0.4, 0.0))
    assert circular_mean([0.0, math.pi]) == (0.0, math.inf)  # no direction to speak of
    assert circular_mean([1.0, 1.0 + 2 * math.pi / 3, 1.0 - 2 * math.pi / 3]) == (0.0, math.inf)


def test_no_heading_or_none_that_is_finite_gives_none_and_the_others_are_kept():
    assert circular_mean([]) is None
    assert circular_mean([math.nan, math.inf]) is None
    assert circular_mean([math.nan, 0.5]) == pytest.approx((0.5, 0.0))
