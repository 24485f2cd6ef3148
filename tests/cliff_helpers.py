"""Helpers of the cliff-world tests: zero torques, a step, a reset to one task, a teleport."""

from __future__ import annotations

import torch
from tensordict import TensorDict


def zeros(env):
    return torch.zeros(env.num_envs, 8)


def step(env, td, action=None, stop=None):
    td["action"] = zeros(env) if action is None else action
    if stop is not None:
        td["stop"] = torch.full((env.num_envs,), stop, dtype=torch.long)
    out = env.step(td)
    return out, env.step_mdp(out)


def reset_task(env, task, lengths=None):
    """Resets every row to ``task`` (world task index), optionally with fixed segment lengths."""
    B = env.batch_size[0]
    td = TensorDict({"task": torch.full((B,), task)}, batch_size=[B])
    if lengths is not None:
        L = len(lengths)
        td["layout"] = TensorDict(
            {"segment_lengths": torch.tensor(lengths).expand(B, L)}, batch_size=[B]
        )
    return env.reset(td)


def teleport(world, xy, z=0.6, row=0):
    q = world.physics_state()["qpos"][row : row + 1].clone()
    q[0, 0], q[0, 1], q[0, 2] = xy[0], xy[1], z
    world.set_physics_state(q, torch.zeros(1, world.nv), rows=[row])
