"""Differential test: the batched CraftEnv against the scalar reference (torchrl_sketch.envs.reference.craft).

Both backends of the batched world (tensor code and compiled kernels) are checked. Both step
the same layouts with the same random actions; observations, rewards and done flags
must be equal at every step, through crafting, bridges, axes, auto-resets and partial resets.
"""

from __future__ import annotations

import random

import pytest
import torch
from tensordict import TensorDict
from torchrl_sketch.envs import CraftEnv
from torchrl_sketch.envs.reference.craft import KINDS, ScalarCraft

B = 24
STEPS_PER_SEED = 120
SEEDS = range(8)  # 8 seeds x 120 steps x 24 envs = 23,040 compared steps


def random_layout(rng: random.Random, n_kinds: int) -> dict[str, torch.Tensor]:
    """A random layout: boundary border, a dense random interior, a random inventory."""
    grid = torch.full((10, 10), -1, dtype=torch.long)
    grid[[0, -1], :] = 0
    grid[:, [0, -1]] = 0
    interior = [(x, y) for x in range(1, 9) for y in range(1, 9)]
    fill = rng.uniform(0.1, 0.6)
    # favour workshops, water, stone and raw materials so that every rule fires often
    weights = [0.2] + [3, 3, 3, 2, 2, 3, 3, 3, 1, 1] + [0.5] * (n_kinds - 11)
    for x, y in interior:
        if rng.random() < fill:
            grid[x, y] = rng.choices(range(n_kinds), weights)[0]
    empty = [c for c in interior if grid[c] == -1] or [(4, 4)]
    ax, ay = rng.choice(empty)
    grid[ax, ay] = -1
    inv = torch.tensor([rng.choice([0, 0, 0, 1, 2]) for _ in range(n_kinds)], dtype=torch.float32)
    inv[0] = 0
    return {
        "grid": grid,
        "agent_pos": torch.tensor([ax, ay]),
        "agent_dir": torch.tensor(rng.randrange(4)),
        "inventory": inv,
    }


def scalar_from(env: CraftEnv, row: int) -> ScalarCraft:
    lay = env.layout()[row]
    grid = [[None if v < 0 else int(v) for v in col] for col in lay["grid"].tolist()]
    goal = env.rules.tasks[int(env.task[row])].goal
    return ScalarCraft(
        grid,
        tuple(lay["agent_pos"].tolist()),
        int(lay["agent_dir"]),
        [int(v) for v in lay["inventory"].tolist()],
        goal=goal,
        max_steps=env.max_steps,
    )


def assert_row(env_obs: torch.Tensor, ref: ScalarCraft, where: str) -> None:
    ref_obs = torch.tensor(ref.observation())
    if not torch.equal(env_obs, ref_obs):
        diff = (env_obs != ref_obs).nonzero().flatten().tolist()
        raise AssertionError(f"{where}: observations differ at features {diff[:10]}")


def test_kind_order_matches_reference():
    assert list(CraftEnv(batch_size=[1]).rules.kinds) == KINDS


@pytest.mark.parametrize("backend", ["torch", "numba"])
@pytest.mark.parametrize("seed", SEEDS)
def test_batched_matches_scalar(seed: int, backend: str):
    rng = random.Random(seed)
    torch.manual_seed(seed)
    env = CraftEnv(batch_size=[B], seed=seed, max_steps=40, backend=backend)
    assert env.backend == backend
    n_kinds = env.n_kinds
    # half the seeds start from the generator, half from dense random layouts
    if seed % 2:
        lays = [random_layout(rng, n_kinds) for _ in range(B)]
        layout = TensorDict(
            {k: torch.stack([lay[k] for lay in lays]) for k in lays[0]}, batch_size=[B]
        )
        td = env.reset(TensorDict({"layout": layout}, batch_size=[B]))
    else:
        td = env.reset()
    refs = [scalar_from(env, i) for i in range(B)]
    for i in range(B):
        assert_row(td["observation"][i], refs[i], f"seed {seed} reset row {i}")
    events = {"craft": 0, "bridge": 0, "axe": 0, "grab": 0, "reset": 0, "partial": 0}
    for t in range(STEPS_PER_SEED):
        # bias towards USE so that crafting, bridges and axes happen
        action = torch.tensor([rng.choice([0, 1, 2, 3, 4, 4, 4]) for _ in range(B)])
        td["action"] = action
        out = env.step(td)
        nxt = out["next"]
        for i in range(B):
            inv_before = list(refs[i].inventory)
            grid_before = [col[:] for col in refs[i].grid]
            obs, reward, terminated, truncated = refs[i].step(int(action[i]))
            where = f"seed {seed} step {t} row {i} action {int(action[i])}"
            assert_row(nxt["observation"][i], refs[i], where)
            assert float(nxt["reward"][i]) == reward, where
            assert bool(nxt["terminated"][i]) == terminated, where
            assert bool(nxt["truncated"][i]) == (truncated and not terminated), where
            assert bool(nxt["done"][i]) == (terminated or truncated), where
            if int(action[i]) == 4:
                changed = [
                    (x, y)
                    for x in range(10)
                    for y in range(10)
                    if grid_before[x][y] != refs[i].grid[x][y]
                ]
                for x, y in changed:
                    kind = KINDS[grid_before[x][y]]
                    events[
                        "bridge" if kind == "water" else "axe" if kind == "stone" else "grab"
                    ] += 1
                if not changed and refs[i].inventory != inv_before:
                    events["craft"] += 1
        td = env.step_mdp(out)
        done = td["done"].squeeze(-1)
        if t % 17 == 5:  # a partial reset of random rows, on top of the done ones
            extra = torch.rand(B, generator=torch.Generator().manual_seed(seed * 1000 + t)) < 0.3
            done = done | extra
            events["partial"] += int(extra.sum())
        if done.any():
            keep = td.exclude("_reset").clone()
            td.set("_reset", done.unsqueeze(-1))
            td = env.reset(td)
            events["reset"] += int(done.sum())
            for i in range(B):
                if done[i]:
                    refs[i] = scalar_from(env, i)
                    assert_row(td["observation"][i], refs[i], f"seed {seed} reset at {t} row {i}")
                else:  # rows not reset are untouched
                    assert torch.equal(td["observation"][i], keep["observation"][i])
                    assert int(td["task"][i]) == int(keep["task"][i])
    assert events["reset"] > 0 and events["partial"] > 0 and events["grab"] > 0, events
    if seed % 2:  # dense layouts with inventories: every rule must have fired
        assert events["craft"] > 0 and events["bridge"] > 0 and events["axe"] > 0, events
