"""Builders: the only code that reads a config; everything they build takes plain arguments.

Each takes the typed config of :func:`~torchrl_sketch.trainer.config.make_config` (or a plain
mapping, made into one) and returns a world, a sketch env, an optimizer, a curriculum or a
collector.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf
from torchrl.collectors import Collector

from torchrl_sketch.agents import carried_state, reads_index, sketch_table
from torchrl_sketch.curriculum import CurriculumSampler
from torchrl_sketch.envs import CliffEnv, CliffReward, CraftEnv, MazeEnv, TaskWorld
from torchrl_sketch.sketch import ContinuousSketchEnv, SketchEnv
from torchrl_sketch.trainer.config import Config, make_config

__all__ = [
    "ENVS",
    "OPTIMIZERS",
    "as_config",
    "make_world",
    "make_sketch_env",
    "make_optimizer",
    "make_curriculum",
    "make_collector",
    "LinearDecay",
]

ENVS: dict[str, Callable[..., TaskWorld]] = {"craft": CraftEnv, "maze": MazeEnv, "cliff": CliffEnv}
OPTIMIZERS = ("rmsprop", "adam")
_CLIFF_OPTIONS = ("n_threads", "frame_skip", "fall_height", "upright_min")


def as_config(cfg: Mapping | DictConfig) -> DictConfig:
    """``cfg`` as the typed config (unchanged if it already is one)."""
    if isinstance(cfg, DictConfig) and OmegaConf.get_type(cfg) is Config:
        return cfg
    return make_config(cfg)


def _world_options(env_cfg) -> dict[str, Any]:
    if env_cfg.name == "craft":
        return {"backend": env_cfg.backend}
    if env_cfg.name == "cliff":
        reward = CliffReward(**OmegaConf.to_container(env_cfg.reward))
        return {**{k: env_cfg[k] for k in _CLIFF_OPTIONS}, "reward": reward}
    return {}


def make_world(
    cfg: Mapping | DictConfig, batch: int, seed: int, emit_index: bool | None = None
) -> TaskWorld:
    """The world ``cfg.env.name`` with ``batch`` rows and seed ``seed``.

    ``emit_index``: whether the world also emits its non-zero features (a world that can:
    the crafting world); ``None``: exactly when the agent ``cfg.agent`` reads them.
    """
    cfg = as_config(cfg)
    e = cfg.env
    world = ENVS[e.name](batch_size=[batch], rules=e.rules, seed=seed,
                         obs_dtype=getattr(torch, e.obs_dtype), **_world_options(e))  # fmt: skip
    if emit_index is None:
        obs_dim = world.observation_spec["observation"].shape[-1]
        emit_index = hasattr(world, "set_emit_index") and reads_index(cfg, obs_dim)
    if emit_index:
        world.set_emit_index(True)
    return world


def task_subset(tasks: Any, sketches: Mapping[str, Sequence[str]]) -> dict[str, list[str]]:
    """The sketch table restricted to ``tasks`` (a list of names, one name, or None: all)."""
    if tasks is None:
        return dict(sketches)
    if isinstance(tasks, str):  # env.tasks=get_wood: one task, not its letters
        tasks = [tasks]
    unknown = [t for t in tasks if t not in sketches]
    if unknown:
        raise ValueError(f"unknown task(s) {unknown}; this world's tasks: {list(sketches)}")
    return {t: sketches[t] for t in tasks}


def make_sketch_env(cfg: Mapping | DictConfig, batch: int, seed: int) -> SketchEnv:
    """The world of ``cfg.env`` behind its sketch layer (a continuous world gets the layer with
    a separate ``"stop"`` entry)."""
    cfg = as_config(cfg)
    e = cfg.env
    world = make_world(cfg, batch, seed)
    table = sketch_table(cfg, task_subset(e.tasks, world.rules.sketches))
    common = {"max_steps": e.max_steps, "max_subtask_steps": table.max_subtask_steps,
              "reward_on": e.reward_on, "carry": carried_state(cfg)}  # fmt: skip
    if world.action_spec.dtype.is_floating_point:
        return ContinuousSketchEnv(
            world, table.sketches, table.symbols, quit_is_failure=e.quit_is_failure,
            quit_penalty=e.quit_penalty, **common,
        )  # fmt: skip
    return SketchEnv(world, table.sketches, table.symbols, **common)


def make_optimizer(optim_cfg, params: Sequence[torch.nn.Parameter]) -> torch.optim.Optimizer:
    """RMSProp (the paper) or Adam over ``params``."""
    o = optim_cfg
    if o.name == "rmsprop":
        return torch.optim.RMSprop(params, lr=o.lr, alpha=o.alpha)
    if o.name == "adam":
        return torch.optim.Adam(params, lr=o.lr, fused=True)
    raise ValueError(f"unknown optimizer {o.name!r}; valid: {list(OPTIMIZERS)}")


class LinearDecay:
    """The learning rate at a number of env steps: ``lr``, decayed linearly to ``lr_final``
    over ``anneal_frames`` (constant when both are None)."""

    def __init__(self, lr: float, lr_final: float | None, anneal_frames: int | None) -> None:
        if (lr_final is None) != (anneal_frames is None) or (
            anneal_frames is not None and int(anneal_frames) < 1
        ):
            raise ValueError(
                f"optim.lr_final={lr_final!r} and optim.anneal_frames={anneal_frames!r}: "
                "give both (a linear decay over a positive number of env steps) or neither"
            )
        self.lr, self.lr_final, self.anneal_frames = float(lr), lr_final, anneal_frames

    def __call__(self, frames: int) -> float:
        if self.anneal_frames is None:
            return self.lr
        done = min(frames / float(self.anneal_frames), 1.0)
        return self.lr + (float(self.lr_final) - self.lr) * done


def make_curriculum(curriculum_cfg, env: SketchEnv) -> CurriculumSampler:
    """Algorithm 2 over ``env``'s tasks, ordered by the length of their own sketches (also
    for an agent whose sketch layer runs another table, as the Independent baseline's)."""
    c = curriculum_cfg
    lengths = [len(env.world.rules.sketches[t]) for t in env.task_names]
    return CurriculumSampler(
        lengths, r_good=c.r_good, window=c.window, min_episodes=c.min_episodes,
        length_bound=c.length_bound, weighting=c.weighting, task_names=env.task_names,
    )  # fmt: skip


def make_collector(env: SketchEnv, actor, frames_per_batch: int) -> Collector:
    """TorchRL's single-process collector over ``env``, endless (the trainer stops it)."""
    return Collector(
        env, actor, frames_per_batch=frames_per_batch, total_frames=-1,
        auto_register_policy_transforms=False,
    )  # fmt: skip
