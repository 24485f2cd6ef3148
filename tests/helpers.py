"""Helpers shared by the test folders."""

from __future__ import annotations

import torch
from tensordict import TensorDict


def with_nonzeros(td: TensorDict, width: int | None = None) -> TensorDict:
    """Adds ``observation_index``/``observation_value`` as a world with ``emit_index`` writes
    them: each row's non-zero columns in ascending order, then padding (column 0, value 0)."""
    x = td["observation"]
    d = x.shape[-1]
    width = width or max(1, int((x != 0).sum(-1).max()))
    cols = torch.arange(d).expand_as(x)
    key = torch.where(x != 0, cols, d + cols).sort(-1).values[..., :width]
    pad = key >= d
    index = torch.where(pad, 0, key)
    value = torch.where(pad, 0.0, x.gather(-1, index).float())
    return td.set("observation_index", index).set("observation_value", value)


def cliff_cfg(**over):
    """A small cliff-world training config (two paths, 4 ants, 2 updates), overridden by group."""
    cfg = {
        "seed": 0,
        "threads": 1,
        "env": {"name": "cliff", "n_envs": 4, "n_threads": 1, "max_steps": 1000,
                "max_subtask_steps": 500, "tasks": ["path 0", "path 4"], "reward": {"progress": 0.2}},
        "agent": {"hidden": [16], "critic_hidden": [16]},
        "loss": {"clip_epsilon": 0.2, "lmbda": 0.95, "gamma": 0.99, "epochs": 2, "minibatches": 2,
                 "normalize_advantage": True},
        "optim": {"name": "adam", "lr": 3e-4},
        "collector": {"frames_per_batch": 32, "max_updates": 2},
        "eval": {"every": 2, "episodes_per_task": 1, "n_envs": 2},
        "logger": {"backend": "none"},
        "checkpoint": {"every": 0},
    }  # fmt: skip
    for k, v in over.items():
        cfg[k] = {**cfg.get(k, {}), **v}
    return cfg


def assert_resume_exact(cfg, tmp_path, params=lambda t: list(t.policy.parameters())):
    """4 updates in one run equal 2 updates, a checkpoint, and 2 more resumed from it.

    ``cfg(**groups)`` builds a training config (each keyword updates its group); ``params``
    picks the tensors compared from a trainer.
    """
    from torchrl_sketch.trainer import Trainer

    full = Trainer(cfg(collector={"max_updates": 4}), run_dir=tmp_path / "full")
    full.train()
    part = Trainer(cfg(checkpoint={"every": 2}), run_dir=tmp_path / "part")
    part.train()
    resumed = Trainer(cfg(collector={"max_updates": 4},
                          checkpoint={"resume": str(tmp_path / "part" / "checkpoint.pt")}))  # fmt: skip
    resumed.train()
    for a, b in zip(params(resumed), params(full)):
        assert torch.equal(a, b)
