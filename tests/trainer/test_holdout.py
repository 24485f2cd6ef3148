"""Held-out tasks (paper §4.5): never trained on, evaluated zero-shot from their sketches."""

from __future__ import annotations

import pytest
import torch

from torchrl_sketch.trainer import NoZeroShot, Trainer, make_sketch_env, zero_shot


def cfg(**over):
    base = {"seed": 6, "threads": 1, "env": {"n_envs": 32, "holdout": "paper"},
            "collector": {"frames_per_batch": 640, "max_updates": 3},
            "eval": {"every": 0}, "logger": {"backend": "none"}, "checkpoint": {"every": 0}}  # fmt: skip
    for k, v in over.items():
        base[k] = {**base.get(k, {}), **v} if isinstance(v, dict) else v
    return base


def test_a_held_out_task_is_never_drawn_in_training():
    t = Trainer(cfg(curriculum={"length_bound": False}))  # every training task active at once
    assert t.holdout == ["make bed", "make axe"]
    assert not set(t.holdout) & set(t.env.task_names) and len(t.env.task_names) == 8
    seen = set()
    for _, batch in zip(range(3), t.collector):
        names = {t.env.task_names[i] for i in batch["task"].unique().tolist()}
        world_tasks = {t.env.world.task_names[i] for i in
                       t.env.world_task[batch["task"].unique()].tolist()}  # fmt: skip
        assert names == world_tasks
        seen |= names
    assert len(seen) >= 6 and not seen & set(t.holdout)
    held = make_sketch_env(t.cfg, 4, seed=0, held_out=True)
    assert held.task_names == t.holdout and held.max_sketch_len == t.env.max_sketch_len == 5


@pytest.mark.parametrize("agent", ["modular", "joint"])
def test_zero_shot_changes_no_parameter_and_covers_the_held_out_tasks(agent, tmp_path):
    t = Trainer(cfg(agent={"name": agent}, checkpoint={"every": 3}), run_dir=tmp_path)
    t.train()
    before = [p.detach().clone() for p in (*t.policy.parameters(), *t.critic.parameters())]
    rng = torch.get_rng_state()
    per_task = zero_shot(t, episodes_per_task=3, n_envs=16)
    assert list(per_task) == ["make bed", "make axe"] and all(
        0 <= v <= 1 for v in per_task.values()
    )
    after = [*t.policy.parameters(), *t.critic.parameters()]
    assert all(torch.equal(a, b) for a, b in zip(before, after))
    assert torch.equal(torch.get_rng_state(), rng)  # training's random stream is untouched
    assert torch.load(tmp_path / "checkpoint.pt", weights_only=True)["holdout"] == t.holdout


@pytest.mark.parametrize("agent", ["independent", "option_critic"])
def test_agents_with_a_policy_per_task_have_no_zero_shot_cell(agent):
    with pytest.raises(NoZeroShot, match=rf"agent '{agent}' has no zero-shot cell"):
        zero_shot(Trainer(cfg(agent={"name": agent})), episodes_per_task=1)


def test_bad_splits_are_refused_naming_what_is_wrong():
    with pytest.raises(ValueError, match=r"env.holdout: unknown task\(s\) \['make boat'\].*"
                                         r"named splits: \['paper'\]"):  # fmt: skip
        Trainer(cfg(env={"holdout": ["make boat"]}))
    with pytest.raises(ValueError, match=r"the sketch of 'make plank' uses \['get_wood', "
                                         r"'use_toolshed'\], which no training task"):  # fmt: skip
        Trainer(cfg(env={"tasks": ["make plank", "make cloth"], "holdout": ["make plank"]}))
    with pytest.raises(ValueError, match="zero-shot needs env.holdout"):
        zero_shot(Trainer(cfg(env={"holdout": None})))


def test_a_user_defined_task_from_existing_symbols_runs_zero_shot(tmp_path):
    from importlib.resources import files

    text = (files("torchrl_sketch.envs") / "data" / "craft.yaml").read_text()
    ladder = ("  - {name: make ladder, goal: ladder, "
              "sketch: [get_wood, use_toolshed, get_wood, use_workbench, use_factory]}\n")  # fmt: skip
    rules = tmp_path / "my_craft.yaml"
    rules.write_text(text.rstrip("\n") + "\n" + ladder)
    t = Trainer(cfg(env={"rules": str(rules), "holdout": "make ladder"}))
    assert "make ladder" not in t.env.task_names and len(t.env.task_names) == 10
    t.train()
    per_task = zero_shot(t, episodes_per_task=2, n_envs=8)
    assert list(per_task) == ["make ladder"] and 0 <= per_task["make ladder"] <= 1
