"""Malformed entries of the worlds' data files that used to escape the loaders' checks (found
by fuzzing the data files, tests/envs/test_fuzz_inputs.py): each is now a ValueError naming
the source and the entry."""

from __future__ import annotations

import re

import pytest
import yaml
from torchrl_sketch.envs import load_cliff_rules, load_craft_rules
from torchrl_sketch.envs.rules import default_rules_path

STEP = {"north": [0, 1], "east": [1, 0], "south": [0, -1], "west": [-1, 0]}


def test_a_cliff_sketch_entry_that_is_not_a_name_is_named():
    """A list in a sketch was a bare ``TypeError: unhashable type: 'list'``."""
    rules = {"directions": STEP, "tasks": [{"name": "a", "sketch": ["east", ["north"]]}]}
    with pytest.raises(ValueError, match=r"<dict>: unknown direction \['north'\] in the sketch"):
        load_cliff_rules(rules)


@pytest.mark.parametrize("field", ["obstacles", "guarded", "glyphs"])
@pytest.mark.parametrize("value", [True, [1], "water"])
def test_a_craft_table_that_is_not_a_mapping_is_named(field, value):
    """``obstacles``, ``guarded`` or ``glyphs`` given as a bool, list or string was a bare
    ``AttributeError: ... has no attribute 'items'``."""
    data = yaml.safe_load(default_rules_path("craft").read_text())
    data[field] = value
    with pytest.raises(
        ValueError, match=re.escape(f"<dict>: {field} must be a mapping, got {value!r}")
    ):
        load_craft_rules(data)
