"""Fuzzing the data files of the three worlds: mutated and broken rules are refused with a
``ValueError``/``FileNotFoundError`` naming the file (or ``<dict>``) and the bad part, or load
into rules whose world resets and steps. ``pytest -s`` prints the inputs tried.
"""

from __future__ import annotations

import collections
import copy
import re
import tempfile
from pathlib import Path

import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st
from torchrl_sketch.envs import (
    CliffEnv,
    CraftEnv,
    MazeEnv,
    load_cliff_rules,
    load_craft_rules,
    load_maze_rules,
)
from torchrl_sketch.envs.rules import default_rules_path

B = 3
TRIED: collections.Counter = collections.Counter()


@pytest.fixture(scope="module", autouse=True)
def report_counts():
    yield
    print("\nfuzz inputs tried:", dict(sorted(TRIED.items())))


# ---------------------------------------------------------------------------- data files
LOADERS = {"craft": load_craft_rules, "maze": load_maze_rules, "cliff": load_cliff_rules}
TEXTS = {name: default_rules_path(name).read_text() for name in LOADERS}
DATA = {name: yaml.safe_load(text) for name, text in TEXTS.items()}
scalars = st.one_of(
    st.none(), st.booleans(), st.integers(), st.floats(), st.text(max_size=6),
    st.sampled_from(["wood", "north", "L", "LL", "plank", "left", "boundary", "get_wood"]),
)  # fmt: skip
values = st.recursive(
    scalars, lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=5), c, max_size=3),
    max_leaves=6,
)  # fmt: skip


@st.composite
def mutated(draw, data):
    """``data`` with 1-3 edits at random depths: an entry dropped, a key renamed, a value
    replaced by a random one (any type), an entry added."""
    data = copy.deepcopy(data)
    for _ in range(draw(st.integers(1, 3))):
        node = data
        while draw(st.booleans()):
            keys = list(node) if isinstance(node, dict) else list(range(len(node)))
            children = [k for k in keys if isinstance(node[k], (dict, list)) and node[k]]
            if not children:
                break
            node = node[draw(st.sampled_from(children))]
        keys = list(node) if isinstance(node, dict) else list(range(len(node)))
        op = draw(st.sampled_from(["drop", "rename", "replace", "replace", "add"]))
        if not keys or op == "add":
            if isinstance(node, dict):
                node[draw(st.text(max_size=6))] = draw(values)
            else:
                node.append(draw(values))
            continue
        key = draw(st.sampled_from(keys))
        if op == "drop":
            del node[key]
        elif op == "rename" and isinstance(node, dict):
            new = draw(st.one_of(st.text(max_size=6), st.just(f"{key}s"), st.just(str(key)[:-1])))
            node[new] = node.pop(key)
        else:
            node[key] = draw(values)
    return data


def broken(text: str) -> st.SearchStrategy[bytes]:
    """``text`` with 1-4 edits: YAML punctuation, any character or any byte inserted, a
    slice deleted."""
    punct = st.sampled_from(list(":-[]{}#&*!|>'\"%@`,?\t\n ") + ["\n  - ", ": [", "!!python/"])

    @st.composite
    def edit(draw):
        raw = text.encode()
        for _ in range(draw(st.integers(1, 4))):
            i = draw(st.integers(0, len(raw)))
            op = draw(st.sampled_from(["punct", "char", "byte", "delete"]))
            if op == "punct":
                raw = raw[:i] + draw(punct).encode() + raw[i:]
            elif op == "char":
                raw = raw[:i] + draw(st.characters(exclude_categories=["Cs"])).encode() + raw[i:]
            elif op == "byte":
                raw = raw[:i] + draw(st.binary(min_size=1, max_size=2)) + raw[i:]
            else:
                raw = raw[:i] + raw[i + draw(st.integers(1, 40)) :]
        return raw

    return edit()


def usable(name: str, rules) -> None:
    """A world built from accepted rules resets and steps (where its size stays small)."""
    if name == "craft":
        env = CraftEnv(batch_size=[2], rules=rules, seed=0)
    elif name == "maze":
        if max(rules.board_rooms()) > 7:  # huge boards build huge tables: not stepped here
            TRIED["data/maze: large boards, not built"] += 1
            return
        env = MazeEnv(batch_size=[2], rules=rules, seed=0)
    else:
        if rules.max_tiles > 40 or not 0.1 <= rules.tile_size <= 100:
            TRIED["data/cliff: extreme paths or tiles, not built"] += 1
            return
        env = CliffEnv(batch_size=[2], rules=rules, seed=0, n_threads=1)
    td = env.reset()
    td.update(env.full_action_spec.zero())
    env.step(td)
    TRIED[f"data/{name}: accepted and stepped"] += 1


def check_load(name: str, source, label: str) -> None:
    try:
        rules = LOADERS[name](source)
    except (ValueError, TypeError, FileNotFoundError) as e:
        assert label in str(e), f"{type(e).__name__} {str(e)!r} does not name {label!r}"
        return
    usable(name, rules)


@pytest.mark.parametrize("name", list(LOADERS))
@given(data=st.data())
def test_fuzzed_rule_mappings(name, data):
    """Mutated data passed as a mapping: errors name ``<dict>``."""
    mapping = data.draw(st.one_of(mutated(DATA[name]), values))
    TRIED[f"data/{name}: mapping"] += 1
    if isinstance(mapping, dict) or mapping is None:
        check_load(name, mapping, "<dict>")
    elif isinstance(mapping, str):  # a path: no such file (or not a rules file)
        check_load(name, mapping, repr(str(Path(mapping))))
    else:  # neither a mapping nor a path: a TypeError naming the type
        check_load(name, mapping, type(mapping).__name__)


@pytest.mark.parametrize("name", list(LOADERS))
@given(data=st.data())
def test_fuzzed_rule_files(name, data):
    """Mutated data written as YAML, and broken YAML text or bytes: errors name the file."""
    raw = data.draw(
        st.one_of(
            mutated(DATA[name]).map(lambda d: yaml.safe_dump(d).encode()), broken(TEXTS[name])
        )
    )
    TRIED[f"data/{name}: file"] += 1
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{name}.yaml"
        path.write_bytes(raw)
        check_load(name, path, str(path))


@pytest.mark.parametrize("name", list(LOADERS))
def test_a_missing_rules_file_is_named(name, tmp_path):
    path = tmp_path / "nowhere" / f"{name}.yaml"
    with pytest.raises(FileNotFoundError, match=re.escape(str(path))):
        LOADERS[name](path)
