"""Properties of the cliff world under hypothesis-drawn starts, torques and STOPs.

Starts: a task, segment lengths and the ant's ``qpos``/``qvel`` (over its path, over the void,
or already below the fall height). Torques are drawn in ``[-3, 3]`` (past the motors' bounds
too), STOPs at random through :class:`ContinuousSketchEnv`. The physics is the slow part, so the
examples are few and short (batch 4, up to 15 steps, one physics thread).
"""

from __future__ import annotations

import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from strategies import assert_rows_equal, assert_same_data, masks, per_row_state
from tensordict import TensorDict
from torchrl_sketch.envs import CliffEnv, load_cliff_rules

from torchrl_sketch.sketch import ContinuousSketchEnv

B = 4
RULES = load_cliff_rules()
L = RULES.max_sketch_len
LO, HI = RULES.segment_length
# a third of the profile's budget: 8 examples under "ci", 666 under "long"
few = settings(max_examples=max(1, settings.default.max_examples // 3))
_WORLD = CliffEnv(batch_size=[1], n_threads=1)
QPOS0, NV = torch.from_numpy(_WORLD.model.qpos0.copy()), _WORLD.nv


def make(seed: int = 0, max_steps: int = 1000, max_subtask_steps: int = 500):
    world = CliffEnv(batch_size=[B], seed=seed, n_threads=1, max_steps=max_steps)
    return ContinuousSketchEnv(
        world, max_steps=max_steps, max_subtask_steps=max_subtask_steps
    ), world


@st.composite
def start(draw) -> dict[str, torch.Tensor]:
    """One row's start: task, segment lengths, qpos (torso xy in -2.5..2.5 tiles, height over
    the tiles or below the fall height, joints bent) and qvel."""
    qpos = QPOS0.clone()
    unit = st.floats(-1, 1)
    x, y = (draw(st.floats(-2.5, 2.5)) * RULES.tile_size for _ in range(2))
    z = draw(st.one_of(st.floats(0.3, 1.0), st.floats(-2.0, -0.3)))
    qpos[:3] = torch.tensor([x, y, z], dtype=torch.float64)
    qpos[3:7] += 0.2 * torch.tensor([draw(unit) for _ in range(4)], dtype=torch.float64)
    qpos[7:] += 0.5 * torch.tensor([draw(unit) for _ in range(8)], dtype=torch.float64)
    qvel = torch.tensor([draw(unit) for _ in range(NV)], dtype=torch.float64)
    return {
        "task": torch.tensor(draw(st.integers(0, len(RULES.tasks) - 1))),
        "segment_lengths": torch.tensor([draw(st.integers(LO, HI)) for _ in range(L)]),
        "qpos": qpos,
        "qvel": qvel,
    }


def reset_input(rows: list[dict]) -> TensorDict:
    stack = {k: torch.stack([r[k] for r in rows]) for k in rows[0]}
    layout = TensorDict({k: stack[k] for k in ("segment_lengths", "qpos", "qvel")}, [B])
    return TensorDict({"task": stack["task"], "layout": layout}, [B])


starts = st.lists(start(), min_size=B, max_size=B).map(reset_input)
torques = st.lists(st.floats(-3, 3, width=32), min_size=8 * B, max_size=8 * B).map(
    lambda v: torch.tensor(v).view(B, 8)
)
stops = st.lists(st.sampled_from([0, 0, 0, 1]), min_size=B, max_size=B).map(torch.tensor)
controls = st.lists(st.tuples(torques, stops), min_size=1, max_size=15)


def act(td: TensorDict, control: tuple[torch.Tensor, torch.Tensor]) -> TensorDict:
    td["action"], td["stop"] = control
    return td


@few
@given(
    reset=starts,
    controls=controls,
    cap=st.integers(1, 6),
    max_steps=st.integers(2, 15),
)
def test_observations_and_rewards_stay_finite(reset, controls, cap, max_steps):
    env, _ = make(max_steps=max_steps, max_subtask_steps=cap)
    td = env.reset(reset)
    assert td["observation"].isfinite().all()
    for t, c in enumerate(controls):
        out, td = env.step_and_maybe_reset(act(td, c))
        nxt = out["next"]
        assert nxt["observation"].isfinite().all(), f"step {t}: non-finite observation"
        assert nxt["reward"].isfinite().all(), f"step {t}: non-finite reward"
        assert td["observation"].isfinite().all(), f"step {t}: non-finite after a reset"


@few
@given(reset=starts, controls=controls)
def test_a_fall_terminates(reset, controls):
    """Stand-alone and under the sketch layer: every row that ``failed()`` after a step is
    ``terminated`` in that step, not truncated."""
    env, world = make()
    solo = CliffEnv(batch_size=[B], seed=0, n_threads=1)
    td, solo_td = env.reset(reset), solo.reset(reset.clone())
    for t, c in enumerate(controls):
        out = env.step(act(td, c))
        failed = world.failed()
        nxt = out["next"]
        assert nxt["terminated"].squeeze(-1)[failed].all(), f"step {t}: a fall did not end"
        assert not nxt["truncated"].squeeze(-1)[failed].any()
        solo_td["action"] = c[0]
        solo_out = solo.step(solo_td)
        solo_failed = solo.failed()
        assert solo_out["next", "terminated"].squeeze(-1)[solo_failed].all(), f"step {t} (world)"
        td, solo_td = env.step_mdp(out), solo.step_mdp(solo_out)


@few
@given(
    reset=starts,
    controls=controls,
    cap=st.integers(1, 6),
    max_steps=st.integers(2, 8),
)
def test_the_tiles_of_a_row_never_move_during_an_episode(reset, controls, cap, max_steps):
    """Between a row's resets its tiles (the path and the mocap bodies MuJoCo steps with) stay
    where they are; the mocap bodies always sit on the path's tiles."""
    env, world = make(max_steps=max_steps, max_subtask_steps=cap)
    td = env.reset(reset)
    for t, c in enumerate(controls):
        tiles, mocap = world.tiles.clone(), world.tile_positions().copy()
        out, td = env.step_and_maybe_reset(act(td, c))
        keep = ~out["next", "done"].squeeze(-1)
        assert torch.equal(world.tiles[keep], tiles[keep]), f"step {t}: tiles moved"
        now = world.tile_positions()
        assert (now[keep.numpy()] == mocap[keep.numpy()]).all(), f"step {t}: mocap tiles moved"
        for i in range(B):
            n = int(world.n_tiles[i])
            xy = torch.from_numpy(now[i, :n, :2])
            assert torch.equal(xy, world.tiles[i, :n].double() * world.tile_size), (t, i)


@few
@given(
    reset=starts,
    controls=controls,
    mask=masks(B),
    new_start=st.one_of(st.none(), starts),
)
def test_a_partial_reset_leaves_the_other_rows_physics_untouched(reset, controls, mask, new_start):
    env, world = make()
    td = env.reset(reset)
    for c in controls:
        _, td = env.step_and_maybe_reset(act(td, c))
    before, mocap = per_row_state(env.runtime_state()), world.tile_positions().copy()
    obs = td.clone()
    reset_in = td.clone().set("_reset", mask[:, None])
    if new_start is not None:  # the input's "task" is also the merged output's, as in TorchRL
        new_start["task"] = torch.where(mask, new_start["task"], td["task"])
        reset_in.update(new_start)
    after = env.reset(reset_in)
    keep = (~mask).nonzero().squeeze(-1)
    assert_rows_equal(before, per_row_state(env.runtime_state()), keep, "runtime state")
    assert (world.tile_positions()[keep.numpy()] == mocap[keep.numpy()]).all()
    assert_rows_equal(obs.select("observation", "sketch_step", "task"), after, keep, "obs")


@few
@given(seed=st.integers(0, 2**31 - 1), controls=controls, max_steps=st.integers(2, 8))
def test_the_same_seed_gives_the_same_data(seed, controls, max_steps):
    """Drawn paths and initial noise, STOPs and automatic resets: two runs, equal bit for bit."""

    def run() -> list[TensorDict]:
        env, _ = make(seed, max_steps=max_steps, max_subtask_steps=3)
        td, outs = env.reset(), []
        for c in controls:
            out, td = env.step_and_maybe_reset(act(td, c))
            outs.append(out.clone())
        outs.append(TensorDict(per_row_state(env.runtime_state()), []))
        return outs

    for t, (x, y) in enumerate(zip(run(), run())):
        assert_same_data(x, y, f"step {t}")
