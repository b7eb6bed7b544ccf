"""The editable TOML writer reads back exactly what it was given."""

import copy
import math
import tomllib

from hypothesis import given
from hypothesis import strategies as st

from skelarm.tomlio import copy_data, dumps

keys = st.text(min_size=1, max_size=8)
scalars = st.one_of(
    st.booleans(),
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.floats(allow_nan=False),
    st.text(max_size=12),
)
values = st.recursive(
    scalars,
    lambda inner: st.lists(inner, max_size=6) | st.dictionaries(keys, inner, max_size=4),
    max_leaves=20,
)
documents = st.dictionaries(keys, values, max_size=6)


@given(documents)
def test_round_trip_through_tomllib(document: dict) -> None:
    assert tomllib.loads(dumps(document)) == document


def test_number_arrays_stay_on_one_line() -> None:
    text = dumps({"initial": {"q": [34.4, 57.3]}})
    assert "q = [34.4, 57.3]" in text


def test_long_arrays_wrap_and_read_back() -> None:
    samples = [i * 0.001 for i in range(500)]
    text = dumps({"task": {"reference": {"time": samples}}})
    assert max(len(line) for line in text.splitlines()) <= 100
    assert tomllib.loads(text)["task"]["reference"]["time"] == samples


def test_array_of_tables_and_non_finite_floats() -> None:
    document = {
        "skeleton": {"link": [{"length": 1.0}, {"length": 0.8, "com": [0.4, 0.0]}]},
        "x": {"nan": math.inf},
    }
    text = dumps(document)
    assert "[[skeleton.link]]" in text
    assert tomllib.loads(text) == document


def _cells(value: object) -> list[object]:
    """Every list and dict inside ``value`` (the mutable containers)."""
    if isinstance(value, dict):
        return [value, *(c for v in value.values() for c in _cells(v))]
    if isinstance(value, list):
        return [value, *(c for v in value for c in _cells(v))]
    return []


@given(documents)
def test_copy_data_is_a_deep_copy_sharing_no_container(document: dict) -> None:
    copied = copy_data(document)
    assert copied == document == copy.deepcopy(document)
    originals = {id(c) for c in _cells(document)}
    assert not originals & {id(c) for c in _cells(copied)}


def test_copy_data_deep_copies_what_is_not_toml_data() -> None:
    inner = [1.0, 2.0]
    value = {"obj": {1, 2}, "tuple": (inner,), "rows": [[0.5, 1.5], [2.5, 3.5]]}
    copied = copy_data(value)
    assert copied == value
    assert copied["obj"] is not value["obj"]
    assert copied["tuple"][0] is not inner
    copied["rows"][0][0] = 9.0
    assert value["rows"][0][0] == 0.5
