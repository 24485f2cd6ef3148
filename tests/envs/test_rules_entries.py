"""Malformed entries of the worlds' data files that used to escape the loaders' checks (found
by fuzzing the data files, tests/envs/test_fuzz_inputs.py): each is now a ValueError naming
the source and the entry."""

from __future__ import annotations

import pytest
from torchrl_sketch.envs import load_cliff_rules

STEP = {"north": [0, 1], "east": [1, 0], "south": [0, -1], "west": [-1, 0]}


def test_a_cliff_sketch_entry_that_is_not_a_name_is_named():
    """A list in a sketch was a bare ``TypeError: unhashable type: 'list'``."""
    rules = {"directions": STEP, "tasks": [{"name": "a", "sketch": ["east", ["north"]]}]}
    with pytest.raises(ValueError, match=r"<dict>: unknown direction \['north'\] in the sketch"):
        load_cliff_rules(rules)
