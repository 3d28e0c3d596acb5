"""Arguments as users type them: vectors with a leading minus sign (issue 13: `--light -0.35,0.9,-0.2` was
taken by argparse for an option)."""

from __future__ import annotations

import numpy as np

from strata.cli import build_parser, joined_negative_values


def test_a_vector_with_a_leading_minus_is_the_options_value():
    argv = ["render", "m.glb", "-o", "out", "--light", "-0.35,0.9,-0.2", "--size", "64x48"]
    args = build_parser().parse_args(joined_negative_values(argv))
    np.testing.assert_allclose(args.light, np.array([-0.35, 0.9, -0.2]) / np.linalg.norm([-0.35, 0.9, -0.2]))
    assert args.size == (64, 48)


def test_other_words_are_left_alone():
    argv = ["render", "m.glb", "-o", "out", "--index", "-1", "--light=-1,0,0", "-v", "--aov", "depth,mask"]
    assert joined_negative_values(argv) == argv
    assert joined_negative_values(["-1,2,3"]) == ["-1,2,3"]  # no option before it: argparse's to judge
