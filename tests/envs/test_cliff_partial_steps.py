"""The cliff world's sketch layer under TorchRL's partial steps (``"_step"``): the rows left
out stand, and an evaluation leaves its finished ants standing."""

from __future__ import annotations

import pytest
import torch
from cliff_helpers import step
from torchrl_sketch.envs import CliffEnv

from torchrl_sketch.sketch import ContinuousSketchEnv


def test_partial_steps_leave_the_rows_left_out_as_they_were():
    """TorchRL's ``"_step"`` mask: the rows in it step as in a full step (their physics is
    per row), the others keep their physics, counters and sketch pointer, and report no
    reward and no done, even when their action is STOP."""
    env, ref = (ContinuousSketchEnv(CliffEnv(batch_size=[4], seed=0, n_threads=1))
                for _ in range(2))  # fmt: skip
    td, td_ref = env.reset(), ref.reset()
    live = torch.tensor([True, False, True, False])
    g = torch.Generator().manual_seed(0)
    for k in range(6):
        torques = torch.rand(4, 8, generator=g) * 2 - 1
        stop = 1 if k == 3 else 0  # a STOP of every row once
        before = {"qpos": env.world.physics_state()["qpos"].clone(),
                  **{n: getattr(env, n).clone() for n in ("steps", "subtask_steps", "sketch_step")}}  # fmt: skip
        td["_step"] = live.clone()
        out, td = step(env, td, torques, stop)
        ref_out, td_ref = step(ref, td_ref, torques, stop)
        nxt, ref_nxt = out["next"], ref_out["next"]
        for key in ("observation", "reward", "done", "sketch_step", "success"):
            assert torch.equal(nxt[key][live], ref_nxt[key][live]), key
        assert torch.equal(env.world.physics_state()["qpos"][~live], before["qpos"][~live])
        for n in ("steps", "subtask_steps", "sketch_step"):
            assert torch.equal(getattr(env, n)[~live], before[n][~live]), n
        assert (nxt["reward"][~live] == 0).all() and not nxt["done"][~live].any()
    assert (env.sketch_step[live] == 1).all() and (env.sketch_step[~live] == 0).all()
    assert (env.steps[live] == 6).all() and (env.steps[~live] == 0).all()
    td["_step"] = torch.ones(4)
    with pytest.raises(ValueError, match=r"_step of shape \(4,\) and dtype torch.float32"):
        step(env, td)


def test_evaluation_leaves_the_finished_ants_standing_and_counts_the_same_episodes():
    """An evaluation round steps no ant after its episode ended, and counts what a round
    that steps every ant counts (one round here: the later rounds' draws differ)."""
    from torchrl_sketch.trainer import evaluate

    def run(partial: bool):
        world = CliffEnv(batch_size=[8], seed=3, n_threads=1)
        sketches = {t: world.rules.sketches[t] for t in ("path 0", "path 4")}
        env = ContinuousSketchEnv(world, sketches, max_steps=60, max_subtask_steps=12)
        env.supports_partial_steps = partial
        advanced, real = [], world.advance

        def advance(action, active=None):
            advanced.append(active.clone())
            real(action, active)

        world.advance = advance
        g = torch.Generator().manual_seed(0)

        def actor(td):  # stands, and STOPs now and then
            td["action"] = torch.zeros(8, 8)
            td["stop"] = (torch.rand(8, generator=g) < 0.15).long()
            return td

        counts = torch.zeros(len(env.task_names))
        wins = evaluate(env, actor, 1, counts=counts)
        return wins, counts, torch.stack(advanced)

    wins, counts, moved = run(True)
    full_wins, full_counts, full_moved = run(False)
    assert torch.equal(counts, full_counts) and torch.equal(wins, full_wins)
    assert counts.sum() == 8  # the test's premise: one round of the 8 ants
    # the same steps of the round; an ant moves only where it moved in the full round, and
    # the finished ones stood
    assert moved.shape == full_moved.shape and not (moved & ~full_moved).any()
    assert moved.sum() < full_moved.sum()
