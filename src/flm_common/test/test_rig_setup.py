"""The rig's set-up file (flm_common.rig_setup): what a person writes by hand is read, checked
key by key with one line per mistake, and written back canonically."""

from __future__ import annotations

import pytest

from flm_common.rig_setup import RigSetup, SetupError, load_setup, parse_setup


def test_a_hand_written_file_is_read_and_written_back_the_same(tmp_path):
    path = tmp_path / "setup.yaml"
    path.write_text("# bench, 15 Dec\ncable_pairs: 2\npayload_kg: 0.12\n"
                    "second_pair_x_m: 0.3   # measured\npretension_n: 12\nnote: new cables\n")
    setup = load_setup(path)
    assert setup == RigSetup(2, 0.12, second_pair_x_m=0.3, pretension_n=12.0, note="new cables")
    again = tmp_path / "again.yaml"
    again.write_text(setup.to_yaml())
    assert load_setup(again) == setup
    assert setup.describe() == ("2 cable pair(s), payload 0.12 kg, second pair at 0.3 m, "
                                "pretension 12 N, preset nominal (new cables)")


@pytest.mark.parametrize(("text", "message"), [
    ("payload_kg: 0.1\n", r"says nothing of \['cable_pairs'\]"),
    ("cable_pairs: 1\n", r"says nothing of \['payload_kg'\]"),
    ("cable_pairs: 3\npayload_kg: 0.1\n", "cable_pairs must be 0, 1 or 2"),
    ("cable_pairs: 1\npayload_kg: -1\n", r"payload_kg must lie in \[0, 10\]"),
    ("cable_pairs: 1\npayload_kg: heavy\n", "payload_kg must be a number"),
    ("cable_pairs: 1\npayload_kg: .nan\n", "payload_kg must lie in"),
    ("cable_pairs: 1\npayload_kg: 0.1\npairs: 1\n", r"unknown key\(s\) \['pairs'\]"),
    ("cable_pairs: 2\npayload_kg: 0.1\n", "say where the second is"),
    ("- cable_pairs: 1\n", "a set-up is a mapping"),
    ("cable_pairs: [1\n", "not YAML"),
])
def test_each_mistake_is_one_line_naming_the_file_and_the_key(tmp_path, text, message):
    path = tmp_path / "setup.yaml"
    path.write_text(text)
    with pytest.raises(SetupError, match=message) as caught:
        load_setup(path)
    assert str(path) in str(caught.value) and "\n" not in str(caught.value)


def test_a_missing_file_is_one_line(tmp_path):
    with pytest.raises(SetupError, match="No such file"):
        load_setup(tmp_path / "nowhere.yaml")


def test_booleans_are_not_numbers():
    with pytest.raises(SetupError, match="cable_pairs must be a number"):
        parse_setup({"cable_pairs": True, "payload_kg": 0.1}, "here")
