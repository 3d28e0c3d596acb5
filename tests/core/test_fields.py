"""Typed fields and the JSON reader: what JSON and Python let through is refused, naming the field."""

from __future__ import annotations

import math

import numpy as np
import pytest

from strata.core import fields
from strata.core.errors import InputError
from strata.core.jsonio import read_json


@pytest.mark.parametrize(("check", "value", "message"), [
    (fields.number, True, "expected a number, got true"),
    (fields.number, "1.5", "expected a number, got '1.5'"),
    (fields.number, math.nan, "expected a finite number, got NaN"),
    (fields.number, -math.inf, "expected a finite number, got -Infinity"),
    (fields.number, 10**400, "at most 1e308"),
    (fields.number, None, "expected a number, got null"),
    (fields.number, fields.MISSING, "missing (expected a number)"),
    (fields.integer, 3.5, "expected a whole number, got 3.5"),
    (fields.integer, False, "expected a number, got false"),
    (fields.string, 5, "expected a non-empty string, got 5"),
    (fields.string, "", "expected a non-empty string, got ''"),
    (fields.json_list, 5, "expected a list, got 5"),
    (fields.json_object, [], "expected an object, got []"),
    (fields.vector, [1, 2], "expected a list of 3 numbers, got a list of 2"),
    (fields.vector, ["1", 2, 3], "got '1' at [0]"),
    (fields.vector, [1, math.nan, 3], "contains a non-finite number (NaN at [1])"),
    (fields.vector, [1, 10**400, 3], "contains a non-finite number"),
    (fields.vector, fields.MISSING, "missing (expected a list of 3 numbers)"),
])
def test_wrong_values_are_refused_with_the_field(check, value, message):
    with pytest.raises(InputError) as err:
        check(value, "f.json", "a.b")
    assert (err.value.source, err.value.field) == ("f.json", "a.b")
    assert message in err.value.message


def test_typed_values_and_bounds():
    assert fields.integer(3.0, "s", "n") == 3 and isinstance(fields.integer(3.0, "s", "n"), int)
    assert fields.number(2, "s", "x", positive=True) == 2.0
    for kwargs in ({"positive": True}, {"minimum": 1}):
        with pytest.raises(InputError, match="must be"):
            fields.number(0, "s", "x", **kwargs)
    with pytest.raises(InputError, match="must be ≤ 4"):
        fields.integer(5, "s", "n", maximum=4)
    np.testing.assert_array_equal(fields.matrix([[1, 2], [3, 4]], "s", "m", (2, 2)), [[1, 2], [3, 4]])
    rows = fields.numbers([[1, None], [2, 3]], "s", "x", (None, None), nullable=True)
    assert rows.shape == (2, 2) and np.isnan(rows[0, 1])
    with pytest.raises(InputError, match=r"expected a list of N × N numbers or null, got a list of 1 at \[1\]"):
        fields.numbers([[1, 2], [3]], "s", "x", (None, None), nullable=True)


def test_one_rule_for_integers_with_whole_floats_as_the_format_says():
    assert fields.integer(512.0, "s", "n") == 512
    with pytest.raises(InputError, match="expected an integer, written without a fraction") as err:
        fields.integer(512.0, "f.glb", "count", whole_floats=False)
    assert err.value.field == "count"
    with pytest.raises(InputError, match=r"must be in 0\.\.9 \(an index into images\), got 10"):
        fields.integer(10, "s", "i", minimum=0, maximum=9, whole_floats=False, note=" (an index into images)")
    with pytest.raises(InputError, match=r"must be in 0\.\.1, got an integer of 401 digits"):
        fields.number(10**400, "s", "x", minimum=0, maximum=1)  # compared exactly, before any conversion


def test_a_bad_value_is_shown_as_json_spells_it_and_cut_short():
    deep = [1]
    for _ in range(900):
        deep = [deep]
    assert [fields.shown(v) for v in (True, None, [False, math.inf], {"a": 1}, list(range(50)), deep, 10**400)] == [
        "true", "null", "[false, Infinity]", "{'a': 1}", "a list of 50", "a list of 1", "an integer of 401 digits"]
    with pytest.raises(InputError, match="expected one of 'a', 'b', got 'c'"):
        fields.string("c", "s", "k", choices=("a", "b"))
    with pytest.raises(InputError, match="expected true or false, got 1"):
        fields.boolean(1, "s", "k")


def test_read_json_refuses_deep_nesting_and_names_the_file(tmp_path):
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(InputError, match="nested too deeply") as err:
        read_json(deep)
    assert err.value.source == str(deep)
    (tmp_path / "bad.json").write_bytes(b"\xff\xfe[]")
    with pytest.raises(InputError, match="not UTF-8"):
        read_json(tmp_path / "bad.json")
    with pytest.raises(InputError, match="unreadable"):
        read_json(tmp_path)
