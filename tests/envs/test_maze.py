"""MazeEnv: specs, board generator, seeding, partial resets, text maps, rendering, bad input."""

from __future__ import annotations

import copy
import math

import pytest
import torch
import yaml
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs
from torchrl_sketch.envs import MazeEnv, load_maze_rules, parse_maze_map
from torchrl_sketch.envs.rules import default_rules_path

from torchrl_sketch import SketchEnv

DOWN, UP, LEFT, RIGHT, USE = range(5)

# two rooms side by side: the agent at (3, 3), a locked door A between the rooms, its key at
# (5, 2), the goal marker in the right room
TWO_ROOMS = """
#############
#.....#.....#
#.....#.....#
#..@..A..*..#
#....a#.....#
#.....#.....#
#############
"""


def put(text: str, x: int, y: int, glyph: str) -> str:
    lines = text.strip("\n").split("\n")
    row = len(lines) - 1 - y
    lines[row] = lines[row][:x] + glyph + lines[row][x + 1 :]
    return "\n".join(lines)


def s(d: float) -> float:
    return max(0.0, 10 - d) / 10


def from_map(text: str, b: int = 1, task: int = 0, **kw) -> tuple[MazeEnv, TensorDict]:
    env = MazeEnv(batch_size=[b], **kw)
    td = env.reset(
        TensorDict(
            {"layout": env.layouts_from_maps(text), "task": torch.full((b,), task)},
            batch_size=[b],
        )
    )
    return env, td


def step(env: MazeEnv, a: int) -> TensorDict:
    td = TensorDict({"action": torch.full(env.batch_size, a)}, batch_size=env.batch_size)
    return env.step(td)["next"]


def pos(env: MazeEnv, i: int = 0) -> list[int]:
    return env.layout()["agent_pos"][i].tolist()


# ---------------------------------------------------------------------- specs and API
@pytest.mark.parametrize("b", [1, 7, 1024])
def test_check_env_specs(b):
    check_env_specs(SketchEnv(MazeEnv(batch_size=[b], seed=b)))
    check_env_specs(MazeEnv(batch_size=[b]))


def test_defaults_look_like_the_crafting_world():
    env = MazeEnv(batch_size=[3])
    assert env.observation_spec["observation"].shape == (3, 12)
    assert env.action_spec.n == 5 and env.obs_dim == 12
    names = ["LL", "LD", "RD", "UL", "UR", "URU", "DRU", "LLD", "RDD", "LUR"]
    assert env.task_names == names and env.rules.task_names == names
    assert env.symbols == ["left", "right", "up", "down"] == list(env.rules.symbols)
    assert env.rules.sketches["LL"] == ["left", "left"]
    assert env.rules.sketches["DRU"] == ["down", "right", "up"]
    assert env.max_rooms == (5, 5) and env.max_doors == 7
    senv = SketchEnv(env)
    assert senv.symbols == env.symbols and senv.n_actions == 6
    assert senv.reset()["sketch"].shape == (3, 3)


def test_constructor_takes_the_trainer_keywords():
    env = MazeEnv(batch_size=[2], rules=None, seed=3, obs_dtype=torch.float32)
    assert env.reset()["observation"].dtype == torch.float32


# ---------------------------------------------------------------------- dynamics
def test_sensors_by_hand():
    env, td = from_map(TWO_ROOMS)
    obs = td["observation"][0].tolist()
    door, key = s(3.0), s(math.sqrt(5))  # door (6, 3), key (5, 2), agent (3, 3)
    expected = [0, door, door, door] + [0] * 4 + [0, key, key, 0]
    assert obs == pytest.approx(expected, abs=1e-6)


def test_locked_door_key_and_goal_from_a_text_map():
    env, td = from_map(TWO_ROOMS)
    assert env.layout()["goal_room"][0].tolist() == [1, 0]
    step(env, RIGHT)
    nxt = step(env, RIGHT)
    assert pos(env) == [5, 3]
    nxt = step(env, RIGHT)  # the locked door blocks
    assert pos(env) == [5, 3] and not bool(nxt["done"])
    step(env, DOWN)
    nxt = step(env, USE)  # pick up the key at (5, 2): the door opens
    assert env.layout()["keys"][0, 0].tolist() == [-1, -1]
    obs = nxt["observation"][0]
    assert obs[:4].abs().sum() == 0 and obs[8:].abs().sum() == 0  # no locked door, no key
    assert obs[4:8].tolist() == pytest.approx([0, s(math.sqrt(2)), 0, s(math.sqrt(2))], abs=1e-6)
    step(env, UP)
    nxt = step(env, RIGHT)  # onto the door cell (6, 3): it belongs to the right room, the goal
    assert pos(env) == [6, 3]
    assert bool(nxt["terminated"]) and float(nxt["reward"]) == 1.0
    assert env.render_text(0).split("\n")[-1].startswith("task LL")


def test_walls_block_and_use_elsewhere_does_nothing():
    env, td = from_map(TWO_ROOMS)
    for _ in range(4):
        step(env, UP)
    assert pos(env) == [3, 5]  # the wall at y = 6 stops the agent
    before = env.layout().clone()
    step(env, USE)  # no key here
    after = env.layout()
    assert all(torch.equal(before[k], after[k]) for k in before.keys())


def test_goal_room_from_the_task_without_a_marker():
    text = put(TWO_ROOMS, 9, 3, ".")
    text = "\n".join(["#" * 19] + [ln + ".....#" for ln in text.split("\n")[1:-1]] + ["#" * 19])
    text = put(text, 12, 3, "/")
    assert parse_maze_map(text)["goal_room"].tolist() == [-1, -1]
    rules = load_maze_rules({"symbols": ["l", "r", "u", "d"], "tasks": ["RR"],
                             "moves": {"L": "l", "R": "r", "U": "u", "D": "d"}})  # fmt: skip
    env, _ = from_map(text, rules=rules)
    assert env.layout()["goal_room"][0].tolist() == [2, 0]
    assert parse_maze_map(text, rules, task="RR")["goal_room"].tolist() == [2, 0]
    with pytest.raises(ValueError, match="route 'LL' of task 'LL' leads .* off the"):
        from_map(text)


def test_agent_on_a_key_glyph():
    text = put(put(TWO_ROOMS, 3, 3, "."), 5, 2, "&")
    m = parse_maze_map(text)
    assert m["agent_pos"].tolist() == [5, 2] and m["keys"].tolist() == [[5, 2]]
    env, _ = from_map(text)
    assert env.render_text().split("\n")[4] == "#....&#.....#"
    step(env, USE)
    assert env.layout()["keys"][0, 0].tolist() == [-1, -1]


# ---------------------------------------------------------------------- the generator
def generated(task: int, n: int = 1024, seed: int = 0) -> tuple[MazeEnv, TensorDict]:
    env = MazeEnv(batch_size=[n], seed=seed)
    env.reset(TensorDict({"task": torch.full((n,), task)}, batch_size=[n]))
    return env, env.layout()


@pytest.mark.parametrize("task", range(10))
def test_generator_follows_spec(task):
    env, lay = generated(task)
    route = env.rules.tasks[task]
    rooms = route.rooms
    bx = max(r[0] for r in rooms) - min(r[0] for r in rooms) + 1
    by = max(r[1] for r in rooms) - min(r[1] for r in rooms) + 1
    size = lay["rooms"]
    # the board is the bounding box widened by 0 or 1 room on each side
    assert ((size[:, 0] >= bx) & (size[:, 0] <= bx + 2)).all()
    assert ((size[:, 1] >= by) & (size[:, 1] <= by + 2)).all()
    assert set(size[:, 0].tolist()) == {bx, bx + 1, bx + 2}
    start = lay["agent_pos"] // 6
    assert (lay["agent_pos"] % 6 == 3).all()  # the centre of the start room
    # the start room sits 0 or 1 room from the box's left/lower side: both seen
    low_x = start[:, 0] - (-min(r[0] for r in rooms))
    assert set(low_x.tolist()) == {0, 1}
    goal = start + torch.tensor(rooms[-1])
    assert torch.equal(lay["goal_room"], goal)
    doors, keys = lay["doors"], lay["keys"]
    n_locked = 0
    for i, (a, b) in enumerate(zip(rooms, rooms[1:])):
        ca = (start + torch.tensor(a)) * 6 + 3
        door = ca + 3 * torch.tensor([b[0] - a[0], b[1] - a[1]])
        # every door of the route is open or locked, at the midpoint of the wall
        assert torch.equal(doors[:, i], door)
        locked = keys[:, i, 0] >= 0
        n_locked += int(locked.sum())
        # its key lies in the room before it, at the centre plus an offset in -1..2
        off = keys[locked, i] - ca[locked]
        assert ((off >= -1) & (off <= 2)).all()
        assert set(off[:, 0].tolist()) == {-1, 0, 1, 2}
    frac = n_locked / (1024 * len(route.route))
    assert 0.4 < frac < 0.55  # 0.5, less the keys replaced by a later key on the same cell
    # extra doors: between a room and its right or lower neighbour, never twice the same door
    extra = doors[:, len(route.route) :]
    present = extra[..., 0] >= 0
    on_vertical = extra[..., 0] % 6 == 0
    assert ((extra[..., 1] % 6 == 3) | ~on_vertical | ~present).all()
    assert ((extra[..., 0] % 6 == 3) | on_vertical | ~present).all()
    tries = torch.minimum(size[:, 0], size[:, 1])
    tries = torch.where((size > 1).all(1), tries, 0)
    assert (present.sum(1) <= tries).all() and present.any()
    key_room = keys[..., 0] >= 0
    assert (keys[key_room] % 6 != 0).all()  # keys inside rooms


def test_keys_on_one_cell_leave_the_earlier_door_open():
    env, lay = generated(8, n=4096, seed=1)
    keys = lay["keys"]
    has = keys[..., 0] >= 0
    same = (keys[:, :, None] == keys[:, None, :]).all(-1) & has[:, :, None] & has[:, None, :]
    assert same.sum() == has.sum()  # every key alone on its cell


def test_seeding_same_seed_same_episodes():
    def run(seed):
        env = MazeEnv(batch_size=[16], seed=seed)
        td = env.reset()
        obs = [td["observation"]]
        g = torch.Generator().manual_seed(0)
        for _ in range(150):
            td["action"] = torch.randint(0, 5, (16,), generator=g)
            _, td = env.step_and_maybe_reset(td)
            obs.append(td["observation"])
        return torch.stack(obs)

    assert torch.equal(run(5), run(5))
    assert not torch.equal(run(5), run(6))
    env = MazeEnv(batch_size=[4])
    env.set_seed(11)
    env.reset()
    a = env.layout().clone()
    env.set_seed(11)
    env.reset()
    b = env.layout()
    assert all(torch.equal(a[k], b[k]) for k in a.keys())


def test_partial_reset_touches_only_reset_rows():
    env = MazeEnv(batch_size=[8], seed=0)
    td = env.reset()
    before = env.layout().clone()
    mask = torch.tensor([1, 0, 0, 1, 0, 0, 0, 1], dtype=torch.bool)
    td.set("_reset", mask.unsqueeze(-1))
    out = env.reset(td)
    after = env.layout()
    for i in range(8):
        same = all(torch.equal(before[k][i], after[k][i]) for k in before.keys())
        assert same != bool(mask[i]), i
    assert torch.equal(out["observation"][~mask], td["observation"][~mask])
    # a partial reset from explicit layouts loads only the reset rows
    lay = env.layouts_from_maps(TWO_ROOMS)
    td.set("_reset", mask.unsqueeze(-1))
    env.reset(td.set("layout", lay))
    now = env.layout()
    assert (now["rooms"][mask] == torch.tensor([2, 1])).all()
    assert torch.equal(now["rooms"][~mask], after["rooms"][~mask])


def test_runtime_state_and_layout_round_trips():
    env = MazeEnv(batch_size=[6], seed=2)
    td = env.reset()
    state = env.runtime_state()
    a = [env.step(td.set("action", torch.full((6,), k)))["next", "observation"] for k in range(5)]
    env.load_runtime_state(state)
    b = [env.step(td.set("action", torch.full((6,), k)))["next", "observation"] for k in range(5)]
    assert all(torch.equal(x, y) for x, y in zip(a, b))
    other = MazeEnv(batch_size=[6])
    lay = env.layout()
    out = other.reset(TensorDict({"layout": lay, "task": env.task.clone()}, batch_size=[6]))
    assert torch.equal(out["observation"], env._observe()["observation"])
    # the text view parses back into the same board
    for i in range(6):
        text = env.render_text(i)
        m = parse_maze_map("\n".join(text.split("\n")[:-1]))
        assert m["rooms"].tolist() == lay["rooms"][i].tolist()
        assert m["agent_pos"].tolist() == lay["agent_pos"][i].tolist()
        assert m["goal_room"].tolist() == lay["goal_room"][i].tolist()
        pairs = {tuple(d): tuple(k) for d, k in zip(m["doors"].tolist(), m["keys"].tolist())}
        mine = {
            tuple(d): tuple(k)
            for d, k in zip(lay["doors"][i].tolist(), lay["keys"][i].tolist())
            if d[0] >= 0
        }
        assert pairs == mine


def test_obs_dtypes_hold_the_same_values():
    a = MazeEnv(batch_size=[32], seed=2).reset()["observation"]
    b = MazeEnv(batch_size=[32], seed=2, obs_dtype=torch.float64).reset()["observation"]
    c = MazeEnv(batch_size=[32], seed=2, obs_dtype=torch.bfloat16)
    assert b.dtype == torch.float64 and torch.allclose(a.double(), b, atol=1e-6)
    assert torch.allclose(c.reset()["observation"].float(), a, atol=1e-2)
    check_env_specs(c)


# ---------------------------------------------------------------------- rendering
def test_rgb_and_ansi_rendering():
    env = MazeEnv(batch_size=[3], seed=0)
    env.reset()
    frames = env.render_rgb()
    assert frames.dtype == torch.uint8 and frames.shape == (3, 31 * 12, 31 * 12, 3)
    assert not torch.equal(frames[0], frames[1])
    assert env.render("rgb_array", 2).shape == (31 * 12, 31 * 12, 3)
    assert "\x1b[" in env.render("ansi")
    text = env.render_text(1)
    rx, ry = env.layout()["rooms"][1].tolist()
    lines = text.split("\n")
    assert len(lines) == 6 * ry + 2 and {len(ln) for ln in lines[:-1]} == {6 * rx + 1}
    with pytest.raises(ValueError, match="human"):
        env.render("human")


# ---------------------------------------------------------------------- bad input
def rules_dict():
    with open(default_rules_path("maze")) as f:
        return yaml.safe_load(f)


@pytest.mark.parametrize(
    "mutate, match",
    [
        (lambda d: d["tasks"].append("LXR"), r"route 'LXR' has 'X' at position 2; expected only"),
        (lambda d: d["tasks"].append("l"), r"route 'l' has 'l' at position 1"),
        (lambda d: d["tasks"].append("LUR D"), r"has ' ' at position 4"),
        (lambda d: d["tasks"].append("LR"), r"route 'LR' revisits room \(0, 0\) .* at move 2"),
        (lambda d: d["tasks"].append("URDL"), r"route 'URDL' revisits room \(0, 0\)"),
        (lambda d: d["tasks"].append(""), "must be a non-empty string"),
        (lambda d: d["moves"].update(U="jump"), "unknown symbol 'jump' for the move 'U'"),
        (
            lambda d: d["tasks"].append({"name": "x", "route": "L", "sketch": ["fly"]}),
            "unknown symbol 'fly' in the sketch of task 'x'",
        ),
        (lambda d: d["moves"].update(X="left"), "moves has the letter 'X'"),
        (lambda d: d["moves"].pop("D"), r"moves lacks the letter\(s\) \['D'\]"),
        (lambda d: d["tasks"].append("LL"), r"distinct task names.*repeated: \['LL'\]"),
        (lambda d: d.pop("symbols"), "missing field"),
        (lambda d: d.update(p_locked=1.5), "p_locked=1.5"),
        (lambda d: d.update(key_offset=[-1, 3]), r"key_offset=\[-1, 3\]"),
        (lambda d: d.update(widen=-1), "widen=-1"),
    ],
)
def test_bad_rules(mutate, match):
    data = copy.deepcopy(rules_dict())
    mutate(data)
    with pytest.raises(ValueError, match=match):
        load_maze_rules(data)


def test_rules_file_and_missing_file(tmp_path):
    data = rules_dict()
    data["tasks"] = ["RR", {"name": "far", "route": "RRUU"}]
    path = tmp_path / "two.yaml"
    path.write_text(yaml.safe_dump(data))
    env = MazeEnv(batch_size=[4], rules=str(path))
    assert env.task_names == ["RR", "far"] and env.max_rooms == (5, 5)
    assert env.rules.sketches["far"] == ["right", "right", "up", "up"]
    check_env_specs(SketchEnv(env))
    with pytest.raises(FileNotFoundError, match="nope.yaml"):
        load_maze_rules("nope.yaml")


@pytest.mark.parametrize(
    "text, match",
    [
        (put(TWO_ROOMS, 2, 2, "/"), r"door '/' at \(2, 2\) .* is not on a wall line"),
        (put(TWO_ROOMS, 2, 2, "B"), r"door 'B' at \(2, 2\) .* is not on a wall line"),
        (put(TWO_ROOMS, 2, 2, "#"), r"wall '#' at \(2, 2\) .* is not on a wall line"),
        (put(TWO_ROOMS, 6, 4, "b"), r"key 'b' at \(6, 4\) .* is outside the rooms"),
        (put(TWO_ROOMS, 6, 5, "."), r"floor '.' at \(6, 5\) .* is outside the rooms"),
        (put(TWO_ROOMS, 6, 0, "/"), r"door at \(6, 0\) is on a wall corner"),
        (put(TWO_ROOMS, 0, 3, "/"), r"door at \(0, 3\) is on the board's outer wall"),
        ("\n".join(TWO_ROOMS.strip().split("\n")[:-1]), "6 ry \\+ 1 lines of 6 rx \\+ 1 glyphs"),
        (TWO_ROOMS.replace("#.....#.....#", "#.....#......#", 1), r"lengths \[13, 14, 13"),
        ("#######\n#.....#\n#.@...#\n#######", "got 4 lines"),
        (put(TWO_ROOMS, 4, 4, "?"), r"unknown glyph '\?' at \(4, 4\) \(line 3, column 5\)"),
        (put(TWO_ROOMS, 3, 3, "."), r"exactly one agent .* found 0"),
        (put(TWO_ROOMS, 8, 4, "@"), r"one agent .* found 2 at \[\(8, 4\), \(3, 3\)\]"),
        (put(TWO_ROOMS, 5, 2, "."), "locked door 'A' has no key 'a'"),
        (put(TWO_ROOMS, 8, 2, "b"), r"key 'b' at \(8, 2\) has no locked door 'B'"),
        (put(TWO_ROOMS, 8, 2, "a"), "key 'a' appears twice"),
        (put(put(TWO_ROOMS, 3, 3, "."), 1, 1, "&"), "exactly one locked door without a key"),
        (put(TWO_ROOMS, 2, 2, "*"), "2 goal markers"),
    ],
)
def test_bad_text_maps(text, match):
    with pytest.raises(ValueError, match=match):
        parse_maze_map(text)


def test_bad_layouts_and_arguments():
    env = MazeEnv(batch_size=[1])
    big = "\n".join(["#" * 37] + ["#" + ".....#" * 6] * 5 + ["#" * 37]).replace("#.", "#@", 1)
    with pytest.raises(ValueError, match=r"board of \[6, 1\] rooms does not fit.*max_rooms"):
        env.reset(TensorDict({"layout": env.layouts_from_maps(big)}, batch_size=[1]))
    wide = MazeEnv(batch_size=[1], max_rooms=(6, 5))
    wide.reset(TensorDict({"layout": wide.layouts_from_maps(put(big, 9, 3, "*"))}, batch_size=[1]))
    assert wide.layout()["goal_room"][0].tolist() == [1, 0]
    lay = parse_maze_map(TWO_ROOMS)
    lay["doors"] = torch.tensor([[6, y] for y in range(1, 6)] * 2)  # 10 door slots
    lay["keys"] = torch.full((10, 2), -1)

    def reset_with(lay):
        td = TensorDict({k: v[None] for k, v in lay.items()}, batch_size=[1])
        env.reset(TensorDict({"layout": td}, batch_size=[1]))

    with pytest.raises(ValueError, match="more than max_doors=7"):
        reset_with(lay)
    lay["doors"], lay["keys"] = lay["doors"][:7].clone(), lay["keys"][:7].clone()
    lay["doors"][5:] = -1
    lay["doors"][4] = torch.tensor([6, 2])
    with pytest.raises(ValueError, match=r"layout 0: two doors at \(6, 2\)"):
        reset_with(lay)
    lay["doors"][4] = torch.tensor([-1, -1])
    lay["keys"][0] = torch.tensor([6, 4])
    with pytest.raises(ValueError, match=r"key at \(6, 4\) is outside the rooms"):
        reset_with(lay)
    lay["keys"][0] = torch.tensor([-1, -1])
    lay["agent_pos"] = torch.tensor([6, 1])  # an open door: fine
    reset_with(lay)
    assert pos(env) == [6, 1]
    lay["agent_pos"] = torch.tensor([0, 1])
    with pytest.raises(ValueError, match=r"agent at \(0, 1\) is not inside the board"):
        reset_with(lay)
    lay["agent_pos"] = torch.tensor([6, 5])
    with pytest.raises(ValueError, match=r"agent at \(6, 5\) stands in a wall"):
        reset_with(lay)
    with pytest.raises(ValueError, match="action 5 is outside"):
        env.reset()
        env.step(TensorDict({"action": torch.tensor([5])}, batch_size=[1]))
    with pytest.raises(ValueError, match="obs_dtype"):
        MazeEnv(batch_size=[1], obs_dtype=torch.uint8)
    with pytest.raises(ValueError, match=r"max_rooms=\(3, 3\) is too small"):
        MazeEnv(batch_size=[1], max_rooms=(3, 3))
    with pytest.raises(ValueError, match="max_doors=3 is too small"):
        MazeEnv(batch_size=[1], max_doors=3)
    with pytest.raises(ValueError, match=r"batch_size=\[0\]"):
        MazeEnv(batch_size=[0])
