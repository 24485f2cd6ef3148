"""Differential test: the batched MazeEnv against the scalar reference (torchrl_sketch.envs.reference.maze).

Both step identical boards with identical actions; observations, rewards and done flags must be
equal at every step, through locked and open doors, key pick-ups, goals, time limits, auto-resets
and partial resets (with generated boards and with explicit layouts). Boards come from the
batched generator (decoded with ``env.layout()``) and from the scalar generator, roughened with
extra doors anywhere on the walls, keys anywhere in the rooms and random agent cells.
"""

from __future__ import annotations

import random

import pytest
import torch
from tensordict import TensorDict
from torchrl_sketch.envs import MazeEnv
from torchrl_sketch.envs.reference.maze import ROOM, ScalarMaze

B = 32
STEPS_PER_SEED = 100
SEEDS = range(8)  # 8 seeds x 100 steps x 32 envs = 25,600 compared steps
MAX_DOORS = 14
ATOL = 1e-5  # float32 sums against Python floats; a wrong reading is off by >= 0.01


def roughen(ref: ScalarMaze, rng: random.Random) -> ScalarMaze:
    """More doors anywhere on the inner walls, more locked ones, keys anywhere, agent anywhere."""
    rx, ry = ref.rooms
    walls = [
        (x, y)
        for x in range(1, ROOM * rx)
        for y in range(1, ROOM * ry)
        if (x % ROOM == 0) != (y % ROOM == 0)
    ]
    doors = set(ref.doors)
    for cell in rng.sample(walls, min(len(walls), rng.randint(0, 5))):
        if len(doors) < MAX_DOORS:
            doors.add(cell)
    floor = [(x, y) for x in range(ROOM * rx) for y in range(ROOM * ry) if x % ROOM and y % ROOM]
    keys = dict(ref.keys)
    for door in doors:
        if door not in keys.values() and rng.random() < 0.4:
            free = [c for c in floor if c not in keys]
            keys[rng.choice(free)] = door
    locked = set(keys.values())
    agent_cells = [c for c in floor if c not in keys] + [d for d in doors if d not in locked]
    agent = rng.choice(agent_cells) if rng.random() < 0.7 else ref.agent
    goal = (rng.randrange(rx), rng.randrange(ry)) if rng.random() < 0.5 else ref.goal_room
    return ScalarMaze(ref.rooms, agent, goal, doors, keys, max_steps=ref.max_steps)


def layout_arrays(refs: list[ScalarMaze]) -> TensorDict:
    def row(ref):
        doors = sorted(ref.doors)
        key_of = {d: k for k, d in ref.keys.items()}
        pad = [(-1, -1)] * (MAX_DOORS - len(doors))
        return {
            "rooms": torch.tensor(ref.rooms),
            "agent_pos": torch.tensor(ref.agent),
            "goal_room": torch.tensor(ref.goal_room),
            "doors": torch.tensor(doors + pad),
            "keys": torch.tensor([key_of.get(d, (-1, -1)) for d in doors] + pad),
        }

    rows = [row(r) for r in refs]
    return TensorDict(
        {k: torch.stack([r[k] for r in rows]) for k in rows[0]}, batch_size=[len(rows)]
    )


def scalar_from(env: MazeEnv, row: int, layout: TensorDict | None = None) -> ScalarMaze:
    lay = (env.layout() if layout is None else layout)[row]
    doors, keys = [], {}
    for door, key in zip(lay["doors"].tolist(), lay["keys"].tolist()):
        if door[0] >= 0:
            doors.append(tuple(door))
            if key[0] >= 0:
                keys[tuple(key)] = tuple(door)
    return ScalarMaze(
        lay["rooms"].tolist(),
        lay["agent_pos"].tolist(),
        lay["goal_room"].tolist(),
        doors,
        keys,
        max_steps=env.max_steps,
    )


def same_board(a: ScalarMaze, b: ScalarMaze) -> bool:
    return (a.rooms, a.agent, a.goal_room, a.doors, a.keys) == (
        b.rooms,
        b.agent,
        b.goal_room,
        b.doors,
        b.keys,
    )


def assert_obs(env_obs: torch.Tensor, ref: ScalarMaze, where: str) -> None:
    ref_obs = torch.tensor(ref.observation(), dtype=torch.float64)
    if not torch.allclose(env_obs.double(), ref_obs, atol=ATOL, rtol=0):
        raise AssertionError(
            f"{where}: observations differ\n env {env_obs.tolist()}\n ref {ref_obs.tolist()}"
        )


def choose(ref: ScalarMaze, rng: random.Random) -> int:
    """Random actions, half the time heading for a key of the room (then USE) or for a door."""
    if rng.random() < 0.5:
        return rng.randrange(5)
    ax, ay = ref.agent
    room = (ax // ROOM, ay // ROOM)
    keys = [k for k in ref.keys if (k[0] // ROOM, k[1] // ROOM) == room]
    targets = keys or sorted(ref.doors)
    tx, ty = min(targets, key=lambda c: abs(c[0] - ax) + abs(c[1] - ay))
    if (tx, ty) == (ax, ay):
        return 4
    if tx != ax and (ty == ay or rng.random() < 0.5):
        return 3 if tx > ax else 2
    return 1 if ty > ay else 0


def random_refs(env: MazeEnv, rng: random.Random, n: int) -> list[ScalarMaze]:
    routes = [t.route for t in env.rules.tasks]
    return [
        roughen(ScalarMaze.generate(rng.choice(routes), rng, max_steps=env.max_steps), rng)
        for _ in range(n)
    ]


@pytest.mark.parametrize("seed", SEEDS)
def test_batched_matches_scalar(seed: int):
    rng = random.Random(seed)
    env = MazeEnv(batch_size=[B], seed=seed, max_steps=40, max_doors=MAX_DOORS)
    if seed % 2:  # explicit layouts, fed to both
        refs = random_refs(env, rng, B)
        td = env.reset(TensorDict({"layout": layout_arrays(refs)}, batch_size=[B]))
        lay = env.layout()
        for i in range(B):
            assert same_board(scalar_from(env, i, lay), refs[i]), f"seed {seed} row {i}"
    else:  # the batched generator's boards
        td = env.reset()
        lay = env.layout()
        refs = [scalar_from(env, i, lay) for i in range(B)]
    for i in range(B):
        assert_obs(td["observation"][i], refs[i], f"seed {seed} reset row {i}")
    events = dict.fromkeys(
        ["pickup", "locked_bump", "door_pass", "goal", "truncated", "reset", "partial"], 0
    )
    for t in range(STEPS_PER_SEED):
        actions = [choose(refs[i], rng) for i in range(B)]
        td["action"] = torch.tensor(actions)
        out = env.step(td)
        nxt = out["next"]
        for i in range(B):
            ref, a = refs[i], actions[i]
            n_keys, before = len(ref.keys), ref.agent
            if a < 4:
                dx, dy = [(0, -1), (0, 1), (-1, 0), (1, 0)][a]
                if ref.locked((before[0] + dx, before[1] + dy)):
                    events["locked_bump"] += 1
            _, reward, terminated, truncated = ref.step(a)
            events["pickup"] += len(ref.keys) < n_keys
            events["door_pass"] += ref.agent in ref.doors
            where = f"seed {seed} step {t} row {i} action {a}"
            assert_obs(nxt["observation"][i], ref, where)
            assert float(nxt["reward"][i]) == reward, where
            assert bool(nxt["terminated"][i]) == terminated, where
            assert bool(nxt["truncated"][i]) == (truncated and not terminated), where
            assert bool(nxt["done"][i]) == (terminated or truncated), where
            events["goal"] += terminated
            events["truncated"] += truncated and not terminated
        td = env.step_mdp(out)
        done = td["done"].squeeze(-1)
        if t % 13 == 6:  # a partial reset of random rows, on top of the done ones
            extra = torch.rand(B, generator=torch.Generator().manual_seed(seed * 1000 + t)) < 0.3
            done = done | extra
            events["partial"] += int(extra.sum())
        if done.any():
            keep = td.clone()
            reset_in = td.exclude("layout")
            reset_in.set("_reset", done.unsqueeze(-1))
            explicit = t % 2 == 1
            if explicit:  # the reset rows start from explicit layouts
                new = random_refs(env, rng, B)
                reset_in.set("layout", layout_arrays(new))
            td = env.reset(reset_in)
            events["reset"] += int(done.sum())
            lay = env.layout()
            for i in range(B):
                if done[i]:
                    refs[i] = scalar_from(env, i, lay)
                    if explicit:
                        assert same_board(refs[i], new[i]), f"seed {seed} reset at {t} row {i}"
                    assert_obs(td["observation"][i], refs[i], f"seed {seed} reset at {t} row {i}")
                else:  # rows not reset are untouched
                    assert torch.equal(td["observation"][i], keep["observation"][i])
                    assert int(td["task"][i]) == int(keep["task"][i])
                    assert same_board(scalar_from(env, i, lay), refs[i])
    print(f"seed {seed}: {events}")
    for name, count in events.items():
        assert count > 0, (name, events)


def test_scalar_and_batched_generators_agree_in_distribution():
    """Same generator, two implementations: board sizes, door and key counts match."""
    env = MazeEnv(batch_size=[4096], seed=0)
    rng = random.Random(0)
    stats = {"env": [], "ref": []}
    for task in range(len(env.task_names)):
        env.reset(TensorDict({"task": torch.full((4096,), task)}, batch_size=[4096]))
        lay = env.layout()
        refs = [scalar_from(env, i, lay) for i in range(0, 4096, 8)]
        route = env.rules.tasks[task].route
        own = [ScalarMaze.generate(route, rng) for _ in range(len(refs))]
        for name, boards in (("env", refs), ("ref", own)):
            stats[name].append(
                torch.tensor(
                    [[*b.rooms, len(b.doors), len(b.keys), *b.goal_room] for b in boards],
                    dtype=torch.float64,
                ).mean(0)
            )
    env_m, ref_m = torch.stack(stats["env"]), torch.stack(stats["ref"])
    # 512 boards per task: standard errors of these means are below 0.05
    assert torch.allclose(env_m, ref_m, atol=0.2), (env_m - ref_m).abs().max()
