"""Properties of the crafting world under hypothesis-drawn layouts, tasks, actions and resets.

Both backends (tensor code and compiled kernels). Each property is its own test: partial and
automatic resets leave the other rows alone; inventories never go negative and change only by
the rules (recipe deltas at a workshop, +1 of a grabbed kind, -1 of a consumed tool); the agent
never stands on an object; the same seed gives the same data; every row equals the scalar
reference world (the helpers of ``test_craft_diff``).
"""

from __future__ import annotations

import itertools

import torch
from hypothesis import given
from hypothesis import strategies as st
from strategies import (
    action_sequences,
    assert_rows_equal,
    assert_same_data,
    craft_layouts,
    masks,
    per_row_state,
)
from tensordict import TensorDict
from test_craft_diff import assert_row, scalar_from
from torchrl_sketch.envs import CraftEnv
from torchrl_sketch.envs.craft.rules import SIZE, USE, load_craft_rules

B = 4
RULES = load_craft_rules()
N_TASKS = len(RULES.tasks)
# the backend is drawn with the example: both run under every property
backends = st.sampled_from(["torch", "numba"])
# USE more often than each move, so that grabbing, crafting and clearing happen
ACTIONS = [USE, 0, 1, 2, 3, USE, USE]
MOVES = [(0, -1), (0, 1), (-1, 0), (1, 0)]  # down, up, left, right


def make(backend: str, seed: int = 0, max_steps: int = 100) -> CraftEnv:
    return CraftEnv(batch_size=[B], seed=seed, backend=backend, max_steps=max_steps)


tasks = st.lists(st.integers(0, N_TASKS - 1), min_size=B, max_size=B).map(torch.tensor)


def reset_with(env: CraftEnv, layout: TensorDict, task: torch.Tensor) -> TensorDict:
    return env.reset(TensorDict({"layout": layout, "task": task}, batch_size=[B]))


def step(env: CraftEnv, td: TensorDict, action: list[int]) -> tuple[TensorDict, TensorDict]:
    td["action"] = torch.tensor(action)
    out = env.step(td)
    return out, env.step_mdp(out)


def recipe_deltas(workshop: str) -> list[torch.Tensor]:
    deltas = []
    for ws, out, inputs in RULES.recipes:
        if ws == workshop:
            d = torch.zeros(RULES.n_kinds)
            for i in inputs:
                d[RULES.kind(i)] -= 1
            d[RULES.kind(out)] += 1
            deltas.append(d)
    return deltas


# every sum of a subset of each workshop's recipe deltas (each recipe fires at most once a USE)
RECIPE_SUMS = {
    ws: [
        sum(c, torch.zeros(RULES.n_kinds))
        for r in range(len(recipe_deltas(ws)) + 1)
        for c in itertools.combinations(recipe_deltas(ws), r)
    ]
    for ws in RULES.workshops
}


@given(
    backend=backends,
    layout=craft_layouts(RULES, B),
    task=tasks,
    actions=action_sequences(B, ACTIONS, max_len=12),
    mask=masks(B),
    new_layout=st.one_of(st.none(), craft_layouts(RULES, B)),
)
def test_a_partial_reset_leaves_the_other_rows_untouched(
    backend, layout, task, actions, mask, new_layout
):
    env = make(backend)
    td = reset_with(env, layout, task)
    for a in actions:
        _, td = step(env, td, a)
    before, obs = per_row_state(env.runtime_state()), td.clone()
    reset_in = td.clone().set("_reset", mask[:, None])
    if new_layout is not None:  # the reset rows start from explicit layouts, else generated
        reset_in["layout"] = new_layout
    after = env.reset(reset_in)
    keep = (~mask).nonzero().squeeze(-1)
    assert_rows_equal(before, per_row_state(env.runtime_state()), keep, "runtime state")
    assert_rows_equal(obs.select("observation", "task"), after, keep, "observation")
    assert (env.steps[mask] == 0).all()


@given(
    backend=backends,
    layout=craft_layouts(RULES, B),
    task=tasks,
    actions=action_sequences(B, ACTIONS, max_len=12),
    max_steps=st.integers(1, 5),
    seed=st.integers(0, 2**16),
)
def test_automatic_resets_leave_the_running_rows_untouched(
    backend, layout, task, actions, max_steps, seed
):
    """``step_and_maybe_reset`` against a twin that only steps: the rows that are not done
    hold the twin's state and observation."""
    env, twin = make(backend, seed, max_steps), make(backend, seed, max_steps)
    td = reset_with(env, layout, task)
    reset_with(twin, layout, task)
    for t, a in enumerate(actions):
        td["action"] = torch.tensor(a)
        twin_out = twin.step(td.clone())
        out, td = env.step_and_maybe_reset(td)
        done = out["next", "done"].squeeze(-1)
        assert_same_data(out["next"], twin_out["next"], f"step {t}")
        keep = (~done).nonzero().squeeze(-1)
        assert_rows_equal(
            per_row_state(twin.runtime_state()), per_row_state(env.runtime_state()), keep,
            f"step {t} state",
        )  # fmt: skip
        assert_rows_equal(twin_out["next"].select("observation", "task"), td, keep, f"step {t}")
        assert (env.steps[done] == 0).all()
        twin.load_runtime_state(env.runtime_state())


@given(
    backend=backends,
    layout=craft_layouts(RULES, B),
    task=tasks,
    actions=action_sequences(B, ACTIONS, max_len=30),
)
def test_inventories_stay_non_negative_and_change_only_by_the_rules(backend, layout, task, actions):
    """A move never changes the inventory or the grid. A USE at a workshop changes the
    inventory by a sum of that workshop's recipe deltas (each recipe once at most) and leaves
    the grid; elsewhere it gives +1 of the faced kind (the cell emptied), takes -1 of a
    consumed tool (the obstacle cleared), clears an obstacle with a kept tool, or does
    nothing."""
    env = make(backend)
    td = reset_with(env, layout, task)
    K = RULES.n_kinds
    for t, a in enumerate(actions):
        lay = env.layout()
        _, td = step(env, td, a)
        new = env.layout()
        for i in range(B):
            inv0, inv1 = lay["inventory"][i], new["inventory"][i]
            where = f"step {t} row {i} action {a[i]}"
            assert (inv1 >= 0).all(), f"{where}: negative inventory {inv1.tolist()}"
            delta = inv1 - inv0
            if a[i] != USE:
                assert (delta == 0).all(), f"{where}: a move changed the inventory"
                assert torch.equal(lay["grid"][i], new["grid"][i]), f"{where}: grid changed"
                continue
            assert torch.equal(lay["agent_pos"][i], new["agent_pos"][i]), where
            dx, dy = MOVES[int(lay["agent_dir"][i])]
            fx, fy = int(lay["agent_pos"][i, 0]) + dx, int(lay["agent_pos"][i, 1]) + dy
            faced = int(lay["grid"][i, fx, fy])
            changed = (lay["grid"][i] != new["grid"][i]).nonzero().tolist()
            assert changed in ([], [[fx, fy]]), f"{where}: cells {changed} changed"
            if changed:
                assert int(new["grid"][i, fx, fy]) == -1, f"{where}: a cell turned into a kind"
            name = RULES.kinds[faced] if faced >= 0 else None
            if name in RULES.workshops:
                assert not changed, f"{where}: the workshop {name} left the grid"
                assert any(torch.equal(delta, s) for s in RECIPE_SUMS[name]), (
                    f"{where}: USE at {name} changed the inventory by {delta.tolist()}, "
                    "not a sum of its recipes"
                )
                continue
            grabbed = torch.zeros(K)
            if faced >= 0:
                grabbed[faced] = 1
            tool, consumed = RULES.obstacles.get(name, (None, False))
            used = torch.zeros(K)
            if tool is not None:
                used[RULES.kind(tool)] = 1
            if not changed:
                ok = (delta == 0).all()
            elif torch.equal(delta, grabbed):
                ok = True
            elif tool is not None and inv0[RULES.kind(tool)] > 0:
                ok = torch.equal(delta, -used if consumed else 0 * used)
            else:
                ok = False
            assert ok, f"{where}: USE on {name} changed the inventory by {delta.tolist()}"


@given(
    backend=backends,
    layout=craft_layouts(RULES, B),
    task=tasks,
    actions=action_sequences(B, [0, 1, 2, 3, USE], max_len=30),
)
def test_the_agent_never_stands_on_an_object(backend, layout, task, actions):
    """After every step the agent's cell is empty; a move goes one cell the way it faces, and
    only onto an empty cell."""
    env = make(backend)
    td = reset_with(env, layout, task)
    rows = torch.arange(B)
    for t, a in enumerate(actions):
        lay = env.layout()
        _, td = step(env, td, a)
        new = env.layout()
        x, y = new["agent_pos"][:, 0], new["agent_pos"][:, 1]
        assert (new["grid"][rows, x, y] == -1).all(), f"step {t}: the agent stands on an object"
        assert ((x >= 1) & (x <= SIZE - 2) & (y >= 1) & (y <= SIZE - 2)).all()
        for i in range(B):
            p0, p1 = lay["agent_pos"][i].tolist(), new["agent_pos"][i].tolist()
            where = f"step {t} row {i} action {a[i]}: {p0} -> {p1}"
            if a[i] == USE:
                assert p0 == p1, f"{where}: USE moved the agent"
                continue
            dx, dy = MOVES[a[i]]
            target = [p0[0] + dx, p0[1] + dy]
            free = int(lay["grid"][i, target[0], target[1]]) == -1
            assert p1 == (target if free else p0), where


@given(
    backend=backends,
    seed=st.integers(0, 2**31 - 1),
    actions=action_sequences(B, ACTIONS, max_len=25),
    max_steps=st.integers(1, 10),
)
def test_the_same_seed_gives_the_same_data(backend, seed, actions, max_steps):
    """Generated scenarios, automatic resets (the time limit): two runs, equal bit for bit."""

    def run() -> list[TensorDict]:
        env = make(backend, seed, max_steps)
        td, outs = env.reset(), []
        for a in actions:
            td["action"] = torch.tensor(a)
            out, td = env.step_and_maybe_reset(td)
            outs.append(out.clone())
        outs.append(TensorDict(per_row_state(env.runtime_state()), []))
        return outs

    for t, (x, y) in enumerate(zip(run(), run())):
        assert_same_data(x, y, f"step {t}")


@given(
    backend=backends,
    layout=craft_layouts(RULES, B),
    task=tasks,
    actions=action_sequences(B, ACTIONS, max_len=25),
    max_steps=st.integers(1, 25),
)
def test_every_row_equals_the_scalar_reference(backend, layout, task, actions, max_steps):
    """Rows step as :class:`ScalarCraft` does, through automatic resets (generated scenarios)."""
    env = make(backend, 0, max_steps)
    td = reset_with(env, layout, task)
    refs = [scalar_from(env, i) for i in range(B)]
    for i in range(B):
        assert_row(td["observation"][i], refs[i], f"reset row {i}")
    for t, a in enumerate(actions):
        td["action"] = torch.tensor(a)
        out, td = env.step_and_maybe_reset(td)
        nxt = out["next"]
        for i in range(B):
            _, reward, terminated, truncated = refs[i].step(a[i])
            where = f"step {t} row {i} action {a[i]}"
            assert_row(nxt["observation"][i], refs[i], where)
            assert float(nxt["reward"][i]) == reward, where
            assert bool(nxt["terminated"][i]) == terminated, where
            assert bool(nxt["truncated"][i]) == (truncated and not terminated), where
            if terminated or truncated:
                refs[i] = scalar_from(env, i)
                assert_row(td["observation"][i], refs[i], f"{where}: reset")
