"""Arguments as users type them: vectors with a leading minus sign (issue 13: `--light -0.35,0.9,-0.2` was
taken by argparse for an option); a named command parsed by its own module alone (issue 19: a fast start)."""

from __future__ import annotations

import argparse

import numpy as np

from strata.cli import COMMANDS, build_parser, joined_negative_values


def test_a_vector_with_a_leading_minus_is_the_options_value():
    argv = ["render", "m.glb", "-o", "out", "--light", "-0.35,0.9,-0.2", "--size", "64x48"]
    args = build_parser().parse_args(joined_negative_values(argv))
    np.testing.assert_allclose(args.light, np.array([-0.35, 0.9, -0.2]) / np.linalg.norm([-0.35, 0.9, -0.2]))
    assert args.size == (64, 48)


def test_other_words_are_left_alone():
    argv = ["render", "m.glb", "-o", "out", "--index", "-1", "--light=-1,0,0", "-v", "--aov", "depth,mask"]
    assert joined_negative_values(argv) == argv
    assert joined_negative_values(["-1,2,3"]) == ["-1,2,3"]  # no option before it: argparse's to judge


def test_a_named_command_parses_without_the_others_registered():
    parser = build_parser(["hull", "capture", "-o", "out.ply"])
    choices = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices
    assert set(choices) == {"hull"}
    assert parser.parse_args(["hull", "capture", "-o", "out.ply"]).func.__module__ == "strata.cli.hull"


def test_every_command_is_listed_without_one_named():
    choices = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)).choices
    assert set(choices) == set(COMMANDS)
