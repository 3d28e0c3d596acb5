"""Held-out-view evaluation: which dynamic-texture sizes a fold can fit."""

from __future__ import annotations

import pytest

from strata.eval.views import AUTO, DEFAULT_BASES, fitting_bases
from strata.model.capture_model import basis_for


@pytest.mark.parametrize("views", range(2, 30))
def test_every_size_fits_the_training_views_and_the_last_is_the_capture_default(views):
    sizes = fitting_bases(DEFAULT_BASES, views)
    fixed = [b for b in sizes if b != AUTO]
    assert all(max(b) < views for b in fixed) and len(set(sizes)) == len(sizes)
    assert sizes[-1] == AUTO  # what `strata capture` would build from these views
    assert [b for b in DEFAULT_BASES if b != AUTO and max(b) < views] == [b for b in fixed if b in DEFAULT_BASES]
    assert fitting_bases(((16, 8, 8),), views) == [(16, 8, 8) if views > 16 else basis_for(views)]


@pytest.mark.parametrize("views", [5, 12, 40])
def test_a_sizes_chroma_factor_is_kept_when_it_is_shrunk(views):
    sizes = fitting_bases(((16, 4, 4, 2), (4, 2, 2, 1)), views)
    assert sizes[0][3] == 2 and max(sizes[0][:3]) < views
    assert sizes[0][:3] == ((16, 4, 4) if views > 16 else basis_for(views, (16, 4, 4)))
    assert sizes[1] == (4, 2, 2, 1)
