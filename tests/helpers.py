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
