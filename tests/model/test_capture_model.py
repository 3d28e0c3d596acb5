"""The capture chain's defaults: a basis that fits the number of views."""

from __future__ import annotations

import pytest

from strata.model.capture_model import LARGEST_BASIS, basis_for


@pytest.mark.parametrize("views", range(1, 41))
def test_the_default_basis_never_asks_for_more_images_than_the_views_span(views):
    y, u, v = basis_for(views)
    assert max(y, u, v) <= max(views - 1, 0)  # m photos minus their mean span at most m − 1 directions
    assert u == v and u <= y and (u >= 1 or y == 0)  # chroma gets at least one image once luma has any
    assert 4 * u >= y > 4 * (u - 1) or u == LARGEST_BASIS[1]  # the 4 : 1 split of 4/1/1, 8/2/2, 16/4/4
    if views > LARGEST_BASIS[0]:
        assert (y, u, v) == LARGEST_BASIS
    else:
        assert y == views - 1  # with few views every direction they span is kept


def test_the_default_sizes_are_fixed_points():
    for basis in ((4, 1, 1), (8, 2, 2), (16, 4, 4)):
        assert basis_for(basis[0] + 1, basis) == basis
        assert basis_for(100, basis) == basis
