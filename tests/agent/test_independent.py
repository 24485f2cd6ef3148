"""The Independent baseline (paper §4.3 (c)): one policy per task, no parameter shared."""

from __future__ import annotations

import pytest
import torch

from tests.helpers import assert_resume_exact
from torchrl_sketch.trainer import Trainer

TASKS = ["make plank", "make stick", "make cloth"]


def cfg(**over):
    base = {"seed": 2, "threads": 1, "agent": {"name": "independent"},
            "env": {"n_envs": 8, "tasks": TASKS},
            "collector": {"frames_per_batch": 80, "max_updates": 2},
            "eval": {"every": 0}, "logger": {"backend": "none"}, "checkpoint": {"every": 0}}  # fmt: skip
    for k, v in over.items():
        base[k] = {**base.get(k, {}), **v} if isinstance(v, dict) else v
    return base


def test_each_task_is_one_symbol_and_the_episode_one_subtask():
    t = Trainer(cfg())
    env = t.env
    assert env.symbols == TASKS and env.sketches == {n: [n] for n in TASKS}
    assert env.max_subtask_steps == env.max_steps == 100
    # the curriculum still orders the tasks by their real sketches' lengths
    assert t.curriculum.lengths.tolist() == [2, 2, 2]
    assert Trainer(cfg(env={"tasks": ["make plank", "make bridge"]})).curriculum.l_max == 2


@pytest.mark.parametrize("critic", [{}, {"critic_hidden": [8]}])
def test_a_gradient_step_on_one_task_leaves_every_other_tasks_parameters(critic):
    t = Trainer(cfg(agent={"name": "independent", **critic}))
    with torch.no_grad():  # values away from the (zero) returns, so the critic has an error
        for p in t.critic.parameters():
            p.normal_()
    batch = next(iter(t.collector))
    t.loss.value_estimator(batch)
    flat = batch.reshape(-1)
    only = flat[flat["task"] == 0]  # the batch's make-plank transitions
    assert only.numel() and (flat["task"] != 0).any()
    t.optim.zero_grad()
    out = t.loss(only)
    (out["loss_actor"] + out["loss_critic"] + out["loss_entropy"]).backward()
    stack = t.policy.stack
    for p in stack.parameters():
        assert p.grad[0].abs().sum() > 0  # the task's own subpolicy learns
        assert p.grad[1:].abs().sum() == 0  # the other tasks' do not
    if not critic:  # the linear critic: one row of weights per task
        grad = t.critic.module.weight.grad
        assert grad[0].abs().sum() > 0 and grad[1:].abs().sum() == 0


def test_resume_is_exact(tmp_path):
    assert_resume_exact(cfg, tmp_path)
