"""A rules file that is not UTF-8 text is a ValueError naming the file and the byte (it used to
escape as a bare UnicodeDecodeError, "'utf-8' codec can't decode byte 0x80 in position 0",
which named neither; found by tests/envs/test_fuzz_inputs.py)."""

from __future__ import annotations

import re

import pytest
from torchrl_sketch.envs import load_cliff_rules, load_craft_rules, load_maze_rules
from torchrl_sketch.envs.rules import default_rules_path


@pytest.mark.parametrize(
    "name, load",
    [("craft", load_craft_rules), ("maze", load_maze_rules), ("cliff", load_cliff_rules)],
)
def test_a_file_that_is_not_utf8_is_named(name, load, tmp_path):
    path = tmp_path / f"{name}.yaml"
    path.write_bytes(b"\x80" + default_rules_path(name).read_bytes())
    with pytest.raises(ValueError, match=re.escape(f"{path}: byte 0: ") + ".*not UTF-8 text"):
        load(path)
