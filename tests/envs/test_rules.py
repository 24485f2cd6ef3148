"""The one rules loader (envs/rules.py): bad data files fail early, naming what is wrong."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from torchrl_sketch.envs import load_cliff_rules, load_craft_rules, load_maze_rules
from torchrl_sketch.envs.rules import default_rules_path

LOADERS = {"craft": load_craft_rules, "maze": load_maze_rules, "cliff": load_cliff_rules}


@pytest.mark.parametrize("world", sorted(LOADERS))
def test_the_packaged_default_is_the_data_file(world: str):
    path = default_rules_path(world)
    assert path.name == f"{world}.yaml" and path.is_file()
    assert LOADERS[world](None) == LOADERS[world](path)


@pytest.mark.parametrize(
    "world, bad_key", [("craft", "recipies"), ("maze", "p_lock"), ("cliff", "tile_sizes")]
)
def test_an_unknown_top_level_key_is_refused_naming_it_and_the_known_ones(world, bad_key):
    data = yaml.safe_load(default_rules_path(world).read_text())
    known = list(data)
    data[bad_key] = 1
    with pytest.raises(ValueError, match=rf"unknown field\(s\) \['{bad_key}'\]") as err:
        LOADERS[world](data)
    for key in known:  # every field of the world's format is named as known
        assert repr(key) in str(err.value)


@pytest.mark.parametrize("world", sorted(LOADERS))
def test_a_yaml_syntax_error_names_the_file_and_line(world: str, tmp_path: Path):
    lines = default_rules_path(world).read_text().splitlines()
    at = next(i for i, ln in enumerate(lines) if ln.startswith("tasks:"))
    lines.insert(at + 1, "  - [unclosed, list")
    path = tmp_path / f"{world}.yaml"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError, match="invalid YAML") as err:
        LOADERS[world](path)
    message = str(err.value)
    assert message.startswith(f"{path}: line ")
    line = int(message.split("line ")[1].split(",")[0])
    assert at + 1 <= line <= len(lines) + 1  # at or after the broken line (or the end)


def test_a_missing_file_and_a_non_mapping_are_refused(tmp_path: Path):
    with pytest.raises(FileNotFoundError, match="maze rules file .*nope.yaml"):
        load_maze_rules(tmp_path / "nope.yaml")
    path = tmp_path / "list.yaml"
    path.write_text("- just\n- a list\n")
    with pytest.raises(ValueError, match="expected a mapping at the top level, got list"):
        load_cliff_rules(path)


def test_a_count_that_is_not_a_number_names_the_entry():
    import yaml
    from torchrl_sketch.envs import load_craft_rules
    from torchrl_sketch.envs.rules import default_rules_path

    data = yaml.safe_load(default_rules_path("craft").read_text())
    for bad in (["iron", "four"], ["iron", -1], ["iron", True], ["iron"]):
        data["place"][0] = bad
        with pytest.raises(
            ValueError, match=r"<dict>: place entry .*: expected \[kind, count >= 0\]"
        ):
            load_craft_rules(data)
