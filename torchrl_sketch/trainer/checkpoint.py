"""Checkpoints: an exact resume, or a warm start from another run's weights.

A checkpoint holds everything a resume needs (parameters, optimizer, curriculum, RNG states,
the running worlds, counters, history) and is written atomically. It also names the world, the
symbols and the tasks it was trained on; a checkpoint that does not fit the run is refused with
the reason.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from omegaconf import OmegaConf
from torch import nn

from torchrl_sketch.modules.critic import value_group
from torchrl_sketch.trainer.distributed import DistributedCollector
from torchrl_sketch.trainer.overlap import OverlapCollector

__all__ = [
    "FORMAT_VERSION",
    "CheckpointError",
    "identity",
    "trainer_state",
    "previous_path",
    "check_same_config",
    "config_differences",
    "shown_differences",
    "save_checkpoint",
    "read_checkpoint",
    "load_into",
    "warm_start",
    "transfer_critic",
]

FORMAT_VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint that cannot be loaded into this run (and why)."""


def identity(trainer) -> dict[str, Any]:
    """What a checkpoint must agree on with the run that loads it."""
    return {
        "format_version": FORMAT_VERSION,
        "world": trainer.cfg.env.name,
        "symbols": list(trainer.env.symbols),
        "task_names": list(trainer.env.task_names),
        "holdout": list(trainer.holdout),
    }


def holds_state(collector) -> bool:
    """Whether ``collector`` holds state of its own that a checkpoint stores (a batch collected
    ahead, or the worlds of its workers) beside the learner's env."""
    return isinstance(collector, (OverlapCollector, DistributedCollector))


def trainer_state(trainer) -> dict[str, Any]:
    """The trainer's whole state (what a checkpoint file holds)."""
    # first: an overlapping collector waits for its batch in flight, which steps the worlds;
    # a distributed one holds its worlds on the workers
    collector = trainer.collector.state_dict() if holds_state(trainer.collector) else None
    return {
        **identity(trainer),
        "collector": collector,
        # copies: a population's runs hold their weights as views of one storage, which
        # torch.save would write whole (trainer/population.py)
        "policy": {k: v.clone() for k, v in trainer.policy.state_dict().items()},
        "critic": {} if trainer.critic is None else trainer.critic.state_dict(),
        "learner": None if trainer.learner is None else trainer.learner.state_dict(),
        "optim": trainer.optim.state_dict(),
        "curriculum": trainer.curriculum.state_dict(),
        "torch_rng": torch.get_rng_state(),
        "env": trainer.env.runtime_state(),
        "counters": {
            "updates": trainer.updates,
            "frames": trainer.frames,
            "episodes": trainer.episodes,
            "elapsed": trainer.elapsed,
            "calls": trainer.calls,
        },  # fmt: skip
        "history": trainer.history,
        "warm_start": trainer.warm_start_info,
        # the run's whole config, so a checkpoint evaluates without its run folder
        "config": OmegaConf.to_container(trainer.cfg, resolve=True),
    }


# config entries a resumed run may change between calls: its budget (a longer run continues a
# shorter one), the thread counts (the cliff's physics is a pure function of state and action
# whatever its threads; the crafting kernels split rows), how often it saves, how often it evaluates (an evaluation runs on
# its own worlds under a forked RNG: training is the same without it), logging, the final
# evaluation's size, the Ray cluster's address, the critic's thread (the same gradients)
RESUMABLE_CHANGES = ("checkpoint.resume", "checkpoint.every", "collector.max_minutes",
                     "collector.max_updates", "collector.max_frames", "collector.max_episodes",
                     "threads", "env.n_threads", "logger", "eval.every", "eval.final_minutes",
                     "eval.final_episodes_per_task", "collector.ray_address",
                     "loss.critic_thread")  # fmt: skip


def config_differences(old_config: Mapping[str, Any], cfg) -> list[str]:
    """The entries where ``old_config`` (a run's saved config) and ``cfg`` differ beyond
    :data:`RESUMABLE_CHANGES`, as ``"key: old -> new"``. An option ``old_config`` does not
    have yet (added since) counts at its default."""
    from torchrl_sketch.trainer.config import make_config
    from torchrl_sketch.trainer.logging import flat_config

    old, new = flat_config(old_config), flat_config(cfg)
    # an option added since the run was trained is no change at its default (the run was
    # trained with what the default does)
    default = flat_config(make_config({"env": {"name": cfg.env.name},
                                       "agent": {"name": cfg.agent.name}}))  # fmt: skip

    def kept(key: str) -> bool:
        return not any(key == k or key.startswith(k + ".") for k in RESUMABLE_CHANGES)

    def differs(key: str) -> bool:
        if key not in old and key in default:
            return new.get(key) != default[key]
        return old.get(key) != new.get(key)

    return [f"{k}: {old.get(k)!r} -> {new.get(k)!r}"
            for k in sorted(old.keys() | new.keys()) if kept(k) and differs(k)]  # fmt: skip


def check_same_config(path: str | Path, cfg) -> None:
    """Refuses to resume the checkpoint at ``path`` under a config that differs from the one it
    was trained with (beyond :data:`RESUMABLE_CHANGES`), naming every differing entry
    (:func:`config_differences`)."""
    state = torch.load(path, weights_only=True, map_location="cpu")
    if state.get("config") is None:
        return  # an older checkpoint: nothing to compare
    diff = config_differences(state["config"], cfg)
    if diff:
        raise CheckpointError(
            f"checkpoint {str(path)!r} was trained with another config ({shown_differences(diff)}"
            "); resume it with its own config, or give this run another folder"
        )


def shown_differences(diff: list[str], most: int = 8) -> str:
    """The first ``most`` of :func:`config_differences`' entries, and how many more."""
    more = f", and {len(diff) - most} more" if len(diff) > most else ""
    return ", ".join(diff[:most]) + more


def previous_path(path: str | Path) -> Path:
    """Where :func:`save_checkpoint` keeps the checkpoint before ``path``'s latest one."""
    path = Path(path)
    return path.with_name(f"{path.stem}.prev{path.suffix}")


def save_checkpoint(state: Mapping[str, Any], path: str | Path) -> Path:
    """Writes ``state`` atomically (a temporary file, then a rename), keeping the checkpoint
    it replaces as :func:`previous_path` (so a damaged latest file never leaves a run without
    a good one)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(dict(state), tmp)
    if path.is_file():  # the current one becomes the previous one; ``path`` never goes missing
        link = path.with_suffix(path.suffix + ".link")
        link.unlink(missing_ok=True)
        try:
            os.link(path, link)
        except OSError:  # a file system without hard links: a copy
            shutil.copy2(path, link)
        os.replace(link, previous_path(path))
    os.replace(tmp, path)
    return path


def read_checkpoint(path: str | Path, mine: Mapping[str, Any], keys: tuple[str, ...]) -> dict:
    """The checkpoint at ``path``, checked to agree with ``mine`` (an :func:`identity`) on
    ``keys``; raises :class:`CheckpointError` naming what differs."""
    path = Path(path)
    prev = previous_path(path)
    hint = f"; the previous checkpoint is {str(prev)!r}" if prev.is_file() else ""
    if not path.is_file():
        raise CheckpointError(f"checkpoint {str(path)!r} does not exist{hint}")
    try:
        state = torch.load(path, weights_only=True, map_location="cpu")
    except Exception as err:  # truncated or not a checkpoint at all
        raise CheckpointError(
            f"checkpoint {str(path)!r} cannot be read: it is damaged (truncated?) or not a "
            f"checkpoint ({type(err).__name__}: {err}){hint}"
        ) from err
    if not isinstance(state, dict) or "format_version" not in state:
        raise CheckpointError(f"{str(path)!r} is not a torchrl-sketch checkpoint{hint}")
    for key in keys:
        if state.get(key) != mine[key]:
            raise CheckpointError(
                f"checkpoint {str(path)!r} has {key}={state.get(key)!r}, this run has {mine[key]!r}"
            )
    return state


def load_into(trainer, path: str | Path) -> None:
    """Resumes ``trainer`` exactly from the checkpoint at ``path``."""
    path = Path(path)
    state = read_checkpoint(
        path, identity(trainer), ("format_version", "world", "symbols", "task_names")
    )
    saved_envs = int(state["env"]["task"].shape[0])
    if saved_envs != trainer.env.num_envs:
        raise CheckpointError(
            f"checkpoint {str(path)!r} was written by a run with env.n_envs={saved_envs}, this "
            f"run has env.n_envs={trainer.env.num_envs}: an exact resume needs the same"
        )
    for name, module in (("policy", trainer.policy), ("critic", trainer.critic)):
        if module is None:
            continue
        try:
            module.load_state_dict(state[name])
        except RuntimeError as err:
            raise CheckpointError(
                f"checkpoint {str(path)!r}: its {name} does not fit this run's agent "
                f"(agent.hidden, agent.critic, agent.critic_hidden, agent.critic_per_step, "
                f"agent.first_layer ... must be the same): {err}"
            ) from err
    if (state.get("learner") is None) != (trainer.learner is None):
        raise CheckpointError(
            f"checkpoint {str(path)!r} and this run's agent {trainer.cfg.agent.name!r} differ "
            "in their learner (a replay buffer or none): an agent resumes its own runs"
        )
    if trainer.learner is not None:
        trainer.learner.load_state_dict(state["learner"])
    trainer.optim.load_state_dict(state["optim"])
    trainer.curriculum.load_state_dict(state["curriculum"])
    torch.set_rng_state(state["torch_rng"])
    trainer.collector.reset(restore=state["env"])
    if state.get("collector") is not None and holds_state(trainer.collector):
        trainer.collector.load_state_dict(state["collector"])  # a batch ahead, workers' worlds
    c = state["counters"]
    trainer.updates, trainer.frames = c["updates"], c["frames"]
    trainer.episodes, trainer.elapsed = c["episodes"], c["elapsed"]
    trainer.calls = c.get("calls", 1)
    trainer.history = list(state.get("history", []))
    trainer.warm_start_info = state.get("warm_start")
    trainer.last_good = path


def warm_start(trainer, path: str | Path, fresh_stop: bool = False) -> dict[str, Any]:
    """Starts ``trainer`` from another run's weights (``checkpoint.init``).

    Takes the policy (every subpolicy and the observation statistics) and, for each task both
    runs name, its critic's value functions; the other tasks' value functions, the optimizer,
    the curriculum and the counters start fresh. The checkpoint must be of the same world, with
    the same symbols and agent architecture; its tasks may differ (a curriculum stage on some
    of the paths, then all of them). With ``fresh_stop`` every subpolicy keeps this run's
    initial STOP head: a stage whose tasks all end at their goal never rewards a STOP, and the
    next stage's corners need STOPs explored again.

    Returns:
        What was taken, and the source's env steps, episodes and minutes (also kept in the
        run's summary and checkpoints, summed over a chain of warm starts).
    """
    path = Path(path)
    state = read_checkpoint(path, identity(trainer), ("format_version", "world", "symbols"))
    if trainer.critic is None or trainer.learner is not None:
        raise CheckpointError(
            f"checkpoint.init: a warm start takes an actor-critic agent's policy and critic; "
            f"agent {trainer.cfg.agent.name!r} has none (resume its runs with checkpoint.resume)"
        )
    head = trainer.policy.stack.stop_head() if fresh_stop else []
    initial = [p.detach()[..., cols].clone() for p, cols in head]
    try:
        trainer.policy.load_state_dict(state["policy"])
    except RuntimeError as err:
        raise CheckpointError(
            f"checkpoint {str(path)!r}: its policy does not fit this run's agent "
            f"(agent.hidden, agent.activation, ... must be the same): {err}"
        ) from err
    with torch.no_grad():
        for (p, cols), value in zip(head, initial):
            p[..., cols] = value
    shared = transfer_critic(
        trainer.critic.module, state["critic"], list(state["task_names"]),
        list(trainer.env.task_names),
    )  # fmt: skip
    c = state["counters"]
    before = state.get("warm_start") or {"frames": 0, "episodes": 0, "minutes": 0.0}
    return {
        "path": str(path),
        "tasks": shared,
        "frames": int(c["frames"]) + int(before["frames"]),
        "episodes": int(c["episodes"]) + int(before["episodes"]),
        "minutes": c["elapsed"] / 60 + float(before["minutes"]),
        "fresh_stop": bool(fresh_stop),
    }


def transfer_critic(
    critic: nn.Module, state: Mapping[str, torch.Tensor], src_tasks: list[str], dst_tasks: list[str]
) -> list[str]:
    """Loads a critic's ``state`` (a ``TensorDictModule``'s, keys ``module.*``, trained on
    ``src_tasks``) into ``critic`` (a :class:`TaskCritic` or :class:`TaskMLPCritic` for
    ``dst_tasks``): the shared parameters as they are, and the value functions (the rows of its
    :meth:`value_rows` parameters) of each task both lists name. Sketch positions the source
    had no copy for take its last one (the copy those positions used there). Returns the tasks
    taken; raises :class:`CheckpointError` on a mismatch of the shared parts."""
    src = {k.removeprefix("module."): v for k, v in state.items()}
    mine = critic.state_dict()
    rows = set(critic.value_rows())
    if set(src) != set(mine):
        raise CheckpointError(
            f"critic parameters {sorted(src)} do not match this run's {sorted(mine)} "
            "(agent.critic, agent.critic_hidden must be the same)"
        )
    for k, v in mine.items():
        if k not in rows and src[k].shape != v.shape:
            raise CheckpointError(
                f"critic parameter {k} has shape {tuple(src[k].shape)}, this run's "
                f"{tuple(v.shape)} (agent.critic_hidden must be the same)"
            )
    per_task = critic.per_task
    groups_src = len(src_tasks) if per_task else 1
    n_dst = critic.n_steps
    row_key = critic.value_rows()[-1]
    if src[row_key].shape[0] % groups_src:
        raise CheckpointError(
            f"critic {row_key} has {src[row_key].shape[0]} rows: not a multiple of the "
            f"checkpoint's {groups_src} task value functions"
        )
    n_src = src[row_key].shape[0] // groups_src
    if per_task:
        pairs = [(src_tasks.index(t), j) for j, t in enumerate(dst_tasks) if t in src_tasks]
    else:
        pairs = [(0, 0)]
    # each shared task's value functions, one per sketch position of this run, indexed as the
    # critics index them (value_group: positions past a critic's copies use its last one)
    i, j = torch.tensor(pairs, dtype=torch.long).reshape(-1, 2).repeat_interleave(n_dst, 0).T
    step = torch.arange(n_dst).repeat(len(pairs))
    src_rows = value_group(i, step, per_task, n_src)
    dst_rows = value_group(j, step, per_task, n_dst)
    with torch.no_grad():
        for k, v in mine.items():
            if k in rows:
                v[dst_rows] = src[k][src_rows]
            else:
                v.copy_(src[k])
    return [dst_tasks[j] for _, j in pairs] if per_task else list(dst_tasks)
