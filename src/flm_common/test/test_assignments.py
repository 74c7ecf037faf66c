"""KEY=VALUE items as the command lines give them (argparse hands them over whole)."""

import pytest

from flm_common.assignments import assignments, split_assignment


@pytest.mark.parametrize("item, pair", [
    ("cables.pretension=2", ("cables.pretension", "2")),
    (" twin.cable_pairs = 2 ", ("twin.cable_pairs", "2")),
    ("overrides=a=b", ("overrides", "a=b")),  # a value may hold '='
    ("bag=", ("bag", "")),  # and may be empty
    ("nonsense", None),
    ("=2", None),
])
def test_split_assignment(item, pair):
    assert split_assignment(item) == pair


def test_assignments_keep_the_last_and_name_a_bad_item():
    assert assignments(["a=1", "b=2", "a=3"], "--set") == {"a": "3", "b": "2"}
    with pytest.raises(KeyError, match="--param takes NAME=VALUE, got 'x'"):
        assignments(["a=1", "x"], "--param", KeyError, "NAME=VALUE")
