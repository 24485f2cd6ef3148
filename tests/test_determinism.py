"""What the README promises about reproducibility: on the CPU, the same seed gives the same
tensors bit for bit; the worlds' results do not depend on the thread count; training in general
does (float sums split over the threads), so it is reproducible at a fixed thread count; the
improved recipe on the crafting world does not (its ``threads: 1`` default is for speed only)."""

from __future__ import annotations

import behaviour_lock as lock
import torch
from torchrl_sketch.envs import CliffEnv, CraftEnv, MazeEnv

from torchrl_sketch import ContinuousSketchEnv, SketchEnv
from torchrl_sketch.trainer import Trainer


def with_threads(n: int, fn):
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        return fn()
    finally:
        torch.set_num_threads(before)


def test_the_worlds_give_the_same_tensors_with_one_or_two_threads():
    def craft():  # 600 rows: the compiled kernels split them into one chunk per thread
        return lock._discrete_rollout(SketchEnv(CraftEnv(batch_size=[600], seed=2)), 30, 0)

    def maze():
        return lock._discrete_rollout(SketchEnv(MazeEnv(batch_size=[600], seed=2)), 30, 0)

    for fn in (craft, maze):
        assert lock.digest(with_threads(1, fn)) == lock.digest(with_threads(2, fn))
    cliff = [
        lock._continuous_rollout(
            ContinuousSketchEnv(CliffEnv(batch_size=[6], seed=1, n_threads=n)), 15, 0, True
        )
        for n in (1, 2)
    ]
    assert lock.digest(cliff[0]) == lock.digest(cliff[1])


def test_training_twice_with_the_same_seed_and_threads_gives_the_same_parameters():
    cfg = {"seed": 11, "threads": 1, "env": {"n_envs": 16},
           "collector": {"frames_per_batch": 160, "max_updates": 5},
           "eval": {"every": 0}, "logger": {"backend": "none"}}  # fmt: skip
    runs = []
    for _ in range(2):
        t = Trainer(cfg)
        t.train()
        runs.append(lock.digest({"policy": t.policy.state_dict(), "critic": t.critic.state_dict()}))
    assert runs[0] == runs[1]


def test_the_improved_recipe_on_crafting_trains_alike_on_one_and_two_threads():
    # at its full shapes (1024 worlds, 16-step slices, minibatches of 4096): if this fails,
    # the recipe's threads=1 default changes what it learns, not only its speed
    base = ["recipe=fast", "collector.max_updates=4", "logger=none", "checkpoint.every=0",
            "eval.every=0", "collector.max_minutes=null"]  # fmt: skip
    runs = [lock.digest(lock._train([*base, f"threads={n}"])) for n in (1, 2)]
    assert runs[0] == runs[1]
