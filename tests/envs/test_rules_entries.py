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


@pytest.mark.parametrize(
    "loader, field, value, match",
    [
        ("maze", "p_locked", True, r"p_locked=True must be a probability"),
        ("maze", "key_offset", [False, True], r"key_offset=\[False, True\] must be"),
        ("maze", "widen", 9, r"widen=9 must be a number of rooms in 0\.\.4"),
        ("cliff", "tile_size", True, r"tile_size=True must be a number of metres"),
        ("cliff", "tile_size", 1e-300, r"tile_size=1e-300 must be a number of metres in 0\.5"),
        ("cliff", "tile_size", float("inf"), r"tile_size=inf must be"),
        ("cliff", "segment_length", [True, 2], r"segment_length=\[True, 2\]"),
    ],
)
def test_booleans_and_unusable_sizes_are_refused(loader, field, value, match):
    import yaml
    from torchrl_sketch.envs import load_cliff_rules, load_maze_rules
    from torchrl_sketch.envs.rules import default_rules_path

    data = yaml.safe_load(default_rules_path(loader).read_text())
    data[field] = value
    load = {"maze": load_maze_rules, "cliff": load_cliff_rules}[loader]
    with pytest.raises(ValueError, match=match):
        load(data)


def test_a_direction_step_of_booleans_and_a_string_consumed_flag_are_refused():
    import yaml
    from torchrl_sketch.envs import load_cliff_rules, load_craft_rules
    from torchrl_sketch.envs.rules import default_rules_path

    cliff = yaml.safe_load(default_rules_path("cliff").read_text())
    cliff["directions"]["north"] = [False, True]
    with pytest.raises(ValueError, match=r"direction 'north' has step \[False, True\]"):
        load_cliff_rules(cliff)
    craft = yaml.safe_load(default_rules_path("craft").read_text())
    craft["obstacles"]["water"]["consumed"] = "false"
    with pytest.raises(ValueError, match=r"obstacle 'water': expected \{tool: kind, consumed"):
        load_craft_rules(craft)
