"""``device=``: worlds, agent and learner on one torch device (every device this machine has;
CUDA where present), and a clear error for a device it lacks."""

from __future__ import annotations

import pytest
import torch

from torchrl_sketch.trainer import Trainer
from torchrl_sketch.trainer.config import ConfigError

DEVICES = ["cpu"] + [f"cuda:{i}" for i in range(torch.cuda.device_count())][:1]


def cfg(device, agent="modular", **over):
    out = {"device": device, "seed": 2, "agent": {"name": agent}, "env": {"n_envs": 8},
           "collector": {"frames_per_batch": 80, "max_updates": 2},
           "eval": {"every": 2, "episodes_per_task": 2, "n_envs": 20},
           "logger": {"backend": "none"}, "checkpoint": {"every": 2}}  # fmt: skip
    out.update(over)
    return out


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("agent", ["modular", "joint", "option_critic"])
def test_training_runs_on_every_device_here(device, agent, tmp_path):
    t = Trainer(cfg(device, agent), run_dir=tmp_path)
    dev = torch.device(device)
    assert t.env.device == dev and t.env.world.device == dev
    assert all(p.device == dev for p in t.params)
    summary = t.train()
    assert summary["updates"] == 2 and 0.0 <= summary["completion"] <= 1.0
    batch = next(iter(t.collector))
    assert "action" in batch.keys() and all(v.device == dev for v in batch.values(True, True))
    resumed = Trainer(cfg(device, agent, checkpoint={"resume": str(tmp_path / "checkpoint.pt")}))
    assert resumed.updates == 2
    for a, b in zip(t.params, resumed.params):
        assert b.device == dev and torch.equal(a.detach().cpu(), b.detach().cpu())


def test_a_device_this_machine_lacks_is_refused():
    with pytest.raises(ConfigError, match="device='potato' is not a torch device"):
        Trainer(cfg("potato"))
    n = torch.cuda.device_count() if torch.cuda.is_available() else 0
    with pytest.raises(ConfigError, match=f"device='cuda:{n}': this machine has {n} CUDA"):
        Trainer(cfg(f"cuda:{n}"))
