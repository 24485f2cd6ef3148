"""CraftEnv: specs, scenario generator, seeding, layouts, rules files and bad input."""

from __future__ import annotations

import copy

import pytest
import torch
import torchrl_sketch.envs as envs
import yaml
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs
from torchrl_sketch.envs import CraftEnv, load_craft_rules, parse_craft_map
from torchrl_sketch.envs.rules import default_rules_path

from torchrl_sketch import SketchEnv

EMPTY_MAP = "\n".join(["#" * 10] + ["#" + "." * 8 + "#"] * 8 + ["#" * 10])


def put(text: str, x: int, y: int, glyph: str) -> str:
    lines = text.split("\n")
    row = 9 - y
    lines[row] = lines[row][:x] + glyph + lines[row][x + 1 :]
    return "\n".join(lines)


def count(grid: torch.Tensor, kind: int) -> torch.Tensor:
    return (grid == kind).flatten(1).sum(1)


@pytest.mark.parametrize("b", [1, 7, 1024])
def test_check_env_specs(b):
    check_env_specs(envs.CraftEnv(batch_size=[b]))
    check_env_specs(SketchEnv(envs.CraftEnv(batch_size=[b], seed=1)))


def test_defaults():
    env = envs.CraftEnv(batch_size=[3])
    assert env.batch_size == torch.Size([3])
    assert env.observation_spec["observation"].shape == (3, 1024)
    assert env.action_spec.n == 5
    assert len(env.task_names) == 10


def test_generator_follows_the_scenario():
    env = CraftEnv(batch_size=[512], seed=0)
    r = env.rules
    for task in range(10):
        td = env.reset(TensorDict({"task": torch.full((512,), task)}, batch_size=[512]))
        lay = env.layout()
        grid = lay["grid"]
        goal = r.tasks[task].goal
        assert (count(grid, r.kind("boundary")) == 36).all()
        for kind, n in (
            ("iron", 4),
            ("grass", 4),
            ("wood", 4),
            ("toolshed", 1),
            ("workbench", 1),
            ("factory", 1),
        ):
            assert (count(grid, r.kind(kind)) == n).all(), kind
        gold, gem, water, stone = (r.kind(k) for k in ("gold", "gem", "water", "stone"))
        if goal in ("gold", "gem"):
            g, w = (gold, water) if goal == "gold" else (gem, stone)
            assert (count(grid, g) == 1).all()
            assert (grid[:, :, 1] == g).any(1).all()  # at (gx, 1)
            gx = (grid[:, :, 1] == g).float().argmax(1)
            assert ((gx >= 1) & (gx <= 8)).all()
            assert len(set(gx.tolist())) == 8  # uniform over 1..8: every column seen
            # every cell of the 3x3 block around the goal holds the guard (or border/goal)
            expected = torch.where((gx >= 2) & (gx <= 7), 5, 3)  # interior cells of the block
            assert torch.equal(count(grid, w), expected)
            for i in range(0, 512, 37):
                x0 = int(gx[i])
                block = grid[i, x0 - 1 : x0 + 2, 0:3].flatten()
                assert set(block.tolist()) <= {g, w, r.kind("boundary")}
        else:
            assert (count(grid, gold) == 0).all() and (count(grid, gem) == 0).all()
            assert (count(grid, water) == 0).all() and (count(grid, stone) == 0).all()
        assert (lay["agent_dir"] == 0).all()
        assert (lay["inventory"] == 0).all()
        assert (grid[torch.arange(512), lay["agent_pos"][:, 0], lay["agent_pos"][:, 1]] == -1).all()
        assert (td["task"] == task).all()


def test_placement_is_uniform_over_empty_cells():
    env = CraftEnv(batch_size=[4096], seed=3)
    env.reset(TensorDict({"task": torch.zeros(4096, dtype=torch.long)}, batch_size=[4096]))
    pos = env.layout()["agent_pos"]
    cells = torch.bincount(pos[:, 0] * 10 + pos[:, 1], minlength=100).reshape(10, 10)[1:9, 1:9]
    expected = 4096 / 64
    assert cells.min() > expected * 0.5 and cells.max() < expected * 1.6


def test_seeding_same_seed_same_episodes():
    def run(seed):
        env = CraftEnv(batch_size=[16], seed=seed)
        td = env.reset()
        obs = [td["observation"]]
        g = torch.Generator().manual_seed(0)
        for _ in range(60):
            td["action"] = torch.randint(0, 5, (16,), generator=g)
            _, td = env.step_and_maybe_reset(td)
            obs.append(td["observation"])
        return torch.stack(obs)

    assert torch.equal(run(5), run(5))
    assert not torch.equal(run(5), run(6))
    env = CraftEnv(batch_size=[4])
    env.set_seed(11)
    a = env.reset()["observation"]
    env.set_seed(11)
    assert torch.equal(a, env.reset()["observation"])


def test_partial_reset_touches_only_reset_rows():
    env = CraftEnv(batch_size=[8], seed=0)
    td = env.reset()
    before = env.layout().clone()
    mask = torch.tensor([1, 0, 0, 1, 0, 0, 0, 1], dtype=torch.bool)
    td.set("_reset", mask.unsqueeze(-1))
    env.reset(td)
    after = env.layout()
    for i in range(8):
        same = all(torch.equal(before[i][k], after[i][k]) for k in before.keys())
        assert same != bool(mask[i]), i


def test_dynamics_from_a_text_map():
    text = put(put(put(EMPTY_MAP, 2, 2, "v"), 2, 1, "."), 2, 3, "w")  # agent at (2,2), wood above
    text = put(text, 3, 2, "T")  # toolshed to the right
    env = CraftEnv(batch_size=[1])
    env.reset(
        TensorDict(
            {"layout": env.layouts_from_maps(text), "task": torch.tensor([0])}, batch_size=[1]
        )
    )
    r = env.rules

    def step(a):
        td = env.step(TensorDict({"action": torch.tensor([a])}, batch_size=[1]))
        return td["next"]

    step(1)  # up: blocked by the wood, turns up
    assert env.layout()["agent_pos"][0].tolist() == [2, 2] and int(env.dir[0]) == 1
    step(4)  # use: grab the wood
    assert env.layout()["inventory"][0, r.kind("wood")] == 1
    assert env.layout()["grid"][0, 2, 3] == -1
    nxt = step(3)  # right: blocked by the toolshed
    assert nxt["observation"][0, 1020 + 3] == 1
    nxt = step(4)  # use the toolshed: plank <- wood
    inv = env.layout()["inventory"][0]
    assert inv[r.kind("plank")] == 1 and inv[r.kind("wood")] == 0
    assert bool(nxt["terminated"]) and float(nxt["reward"]) == 1.0  # make plank done
    step(2)  # left: moves
    assert env.layout()["agent_pos"][0].tolist() == [1, 2]


def test_explicit_arrays_and_text_view_roundtrip():
    env = CraftEnv(batch_size=[2], seed=0)
    env.reset()
    lay = env.layout()
    text = env.render_text(1)
    parsed = parse_craft_map("\n".join(text.split("\n")[:10]))
    assert torch.equal(parsed["grid"], lay["grid"][1])
    assert parsed["agent_pos"].tolist() == lay["agent_pos"][1].tolist()
    other = CraftEnv(batch_size=[2])
    other.reset(TensorDict({"layout": lay}, batch_size=[2]))
    assert torch.equal(other.layout()["grid"], lay["grid"])
    assert torch.equal(
        other.reset(TensorDict({"layout": lay}, batch_size=[2]))["observation"],
        env._observe()["observation"],
    )


def test_rgb_and_ansi_rendering():
    env = CraftEnv(batch_size=[3], seed=0)
    env.reset()
    frames = env.render_rgb()
    assert (
        frames.dtype == torch.uint8
        and frames.ndim == 4
        and frames.shape[0] == 3
        and frames.shape[-1] == 3
    )
    assert not torch.equal(frames[0], frames[1])
    assert env.render("rgb_array", 2).shape == frames.shape[1:]
    assert "\x1b[" in env.render("ansi")
    with pytest.raises(ValueError, match="human"):
        env.render("human")


def test_obs_dtype_option_holds_the_same_values():
    a = CraftEnv(batch_size=[32], seed=2)
    b = CraftEnv(batch_size=[32], seed=2, obs_dtype=torch.uint8)
    assert torch.equal(a.reset()["observation"], b.reset()["observation"].float())
    check_env_specs(b)


def test_device_follows_the_argument():
    env = CraftEnv(batch_size=[4], device="cpu")
    td = env.rollout(3)
    assert td.device == torch.device("cpu") and td["observation"].device.type == "cpu"


# ---------------------------------------------------------------------- bad input
def rules_dict():
    with open(default_rules_path("craft")) as f:
        return yaml.safe_load(f)


def test_custom_rules_file(tmp_path):
    data = rules_dict()
    data["tasks"] = data["tasks"][:2]
    path = tmp_path / "two.yaml"
    path.write_text(yaml.safe_dump(data))
    env = CraftEnv(batch_size=[2], rules=str(path))
    assert env.task_names == ["make plank", "make stick"]


@pytest.mark.parametrize(
    "mutate, match",
    [
        (lambda d: d["place"].append(["unobtanium", 1]), "unknown kind 'unobtanium'"),
        (lambda d: d["tasks"][0]["sketch"].append("get_magic"), "unknown symbol 'get_magic'"),
        (
            lambda d: d["recipes"].update({"iron": [["plank", ["wood"]]]}),
            "recipe at 'iron', which is not a workshop",
        ),
        (
            lambda d: (
                d["tasks"].append({"name": "make x", "goal": "ladder", "sketch": ["get_wood"]})
                or d["recipes"]["factory"].pop()
            ),
            "cannot be made",
        ),
        (
            lambda d: d["tasks"].append(
                {"name": "make plank", "goal": "plank", "sketch": ["get_wood"]}
            ),
            "distinct task names",
        ),
        (lambda d: d.pop("symbols"), "missing field"),
    ],
)
def test_bad_rules_files(mutate, match):
    data = copy.deepcopy(rules_dict())
    mutate(data)
    with pytest.raises(ValueError, match=match):
        load_craft_rules(data)


def test_missing_rules_file():
    with pytest.raises(FileNotFoundError, match="nope.yaml"):
        load_craft_rules("nope.yaml")


@pytest.mark.parametrize(
    "text, match",
    [
        ("\n".join(EMPTY_MAP.split("\n")[:9]), "10 lines of 10 glyphs"),
        (put(put(EMPTY_MAP, 3, 3, "v"), 4, 4, "Q"), "unknown glyph 'Q'"),
        (EMPTY_MAP, "exactly one agent"),
        (put(put(EMPTY_MAP, 3, 3, "v"), 4, 4, "^"), "exactly one agent"),
        (put(put(EMPTY_MAP, 3, 3, "v"), 0, 4, "."), "border ring"),
    ],
)
def test_bad_text_maps(text, match):
    with pytest.raises(ValueError, match=match):
        parse_craft_map(text)


def test_bad_actions_and_batch_sizes():
    env = CraftEnv(batch_size=[2])
    env.reset()
    with pytest.raises(ValueError, match="action 5 is outside"):
        env.step(TensorDict({"action": torch.tensor([0, 5])}, batch_size=[2]))
    with pytest.raises(ValueError, match="action -1 is outside"):
        env.step(TensorDict({"action": torch.tensor([-1, 0])}, batch_size=[2]))
    senv = SketchEnv(CraftEnv(batch_size=[2]))
    senv.reset()
    with pytest.raises(ValueError, match="action 6 is outside the action space: expected 0..5"):
        senv.step(TensorDict({"action": torch.tensor([6, 0])}, batch_size=[2]))
    with pytest.raises(ValueError, match=r"batch_size=\[0\]"):
        CraftEnv(batch_size=[0])
    with pytest.raises(ValueError, match=r"batch_size=\[2, 2\]"):
        CraftEnv(batch_size=[2, 2])
    with pytest.raises(ValueError, match="obs_dtype"):
        CraftEnv(batch_size=[1], obs_dtype=torch.int64)


@pytest.mark.parametrize("backend", ["numba", "torch"])
def test_use_picks_up_any_item_that_is_not_part_of_the_environment(backend):
    """As in the authors' code: USE takes crafted items too (a user's map may place them),
    never the boundary, a workshop, water or stone; the reference world agrees."""
    from torchrl_sketch.envs.reference.craft import K, ScalarCraft

    text = put(put(put(EMPTY_MAP, 2, 2, "^"), 2, 3, "p"), 1, 2, "~")  # plank above, water left
    env = CraftEnv(batch_size=[1], backend=backend)
    env.reset(TensorDict({"layout": env.layouts_from_maps(text)}, batch_size=[1]))
    lay = env.layout()[0]
    grid = [[None if int(g) < 0 else int(g) for g in col] for col in lay["grid"]]
    ref = ScalarCraft(grid, lay["agent_pos"].tolist(), facing=1)
    r = env.rules
    for action in (4, 2, 4):  # USE on the plank; turn left to the water; USE without a bridge
        env.step(TensorDict({"action": torch.tensor([action])}, batch_size=[1]))
        ref.step(action)
        inv = env.layout()["inventory"][0]
        assert inv.tolist() == [float(c) for c in ref.inventory]
    assert inv[r.kind("plank")] == 1 and ref.inventory[K["plank"]] == 1
    assert env.layout()["grid"][0, 2, 3] == -1 and ref.grid[2][3] is None  # the plank is gone
    assert env.layout()["grid"][0, 1, 2] == r.kind("water")  # the water stays
    assert set(r.grabbable) == set(r.kinds) - {"boundary", "toolshed", "workbench", "factory",
                                               "water", "stone"}  # fmt: skip
