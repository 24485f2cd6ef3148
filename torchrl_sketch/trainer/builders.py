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

from torchrl_sketch.agents import carried_state, reads_dense, reads_index, sketch_table
from torchrl_sketch.curriculum import CurriculumSampler
from torchrl_sketch.envs import CliffEnv, CliffReward, CraftEnv, MazeEnv, TaskWorld
from torchrl_sketch.optim import TFRMSprop
from torchrl_sketch.sketch import ContinuousSketchEnv, SketchEnv
from torchrl_sketch.trainer.config import Config, make_config
from torchrl_sketch.trainer.episodes import EpisodeCollector
from torchrl_sketch.trainer.overlap import OverlapCollector
from torchrl_sketch.trainer.steps import StepCollector

__all__ = [
    "ENVS",
    "HOLDOUT_SPLITS",
    "holdout_tasks",
    "split_tasks",
    "OPTIMIZERS",
    "as_config",
    "make_world",
    "make_sketch_env",
    "make_optimizer",
    "make_curriculum",
    "make_collector",
    "unread_entries",
    "LinearDecay",
]

ENVS: dict[str, Callable[..., TaskWorld]] = {"craft": CraftEnv, "maze": MazeEnv, "cliff": CliffEnv}
OPTIMIZERS = ("rmsprop", "tf_rmsprop", "adam")
_CLIFF_OPTIONS = ("n_threads", "frame_skip", "fall_height", "upright_min", "start_yaw",
                  "start_offset", "start_speed", "start_tail")  # fmt: skip


def as_config(cfg: Mapping | DictConfig) -> DictConfig:
    """``cfg`` as the typed config (unchanged if it already is one)."""
    if isinstance(cfg, DictConfig) and OmegaConf.get_type(cfg) is Config:
        return cfg
    return make_config(cfg)


# the cliff's spread start states: a training aid; evaluation starts where the paper does
TRAINING_STARTS = ("start_yaw", "start_offset", "start_speed", "start_tail")


def _world_options(env_cfg, evaluation: bool = False) -> dict[str, Any]:
    if env_cfg.name == "craft":
        return {"backend": env_cfg.backend, "n_threads": env_cfg.n_threads}
    if env_cfg.name == "cliff":
        reward = CliffReward(**OmegaConf.to_container(env_cfg.reward))
        options = {**{k: env_cfg[k] for k in _CLIFF_OPTIONS}, "reward": reward}
        if evaluation:
            options.update(dict.fromkeys(TRAINING_STARTS, 0))
        return options
    return {}


def make_world(
    cfg: Mapping | DictConfig,
    batch: int,
    seed: int,
    emit_index: bool | None = None,
    evaluation: bool = False,
) -> TaskWorld:
    """The world ``cfg.env.name`` with ``batch`` rows and seed ``seed``.

    ``emit_index``: whether the world also emits its non-zero features (a world that can:
    the crafting world); ``None``: exactly when the agent ``cfg.agent`` reads them, and then
    without the dense ``"observation"`` where the agent reads nothing else.
    ``evaluation``: the world for measuring completion, whose episodes start as the paper's
    (the cliff's spread start states, ``env.start_*``, are for training only).
    """
    cfg = as_config(cfg)
    e = cfg.env
    world = ENVS[e.name](batch_size=[batch], rules=e.rules, seed=seed, device=cfg.device,
                         obs_dtype=getattr(torch, e.obs_dtype),
                         **_world_options(e, evaluation))  # fmt: skip
    obs_dim = world.observation_spec["observation"].shape[-1]
    auto = emit_index is None
    if auto:
        emit_index = hasattr(world, "set_emit_index") and reads_index(cfg, obs_dim)
    if emit_index:
        world.set_emit_index(True)
    if auto and emit_index and hasattr(world, "set_dense") and not reads_dense(cfg, obs_dim):
        world.set_dense(False)  # the agent reads the non-zeros alone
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


# Named held-out splits (``env.holdout=<name>``): the paper's (§4.5) holds out the two
# length-4 crafting tasks.
HOLDOUT_SPLITS: dict[str, dict[str, list[str]]] = {"craft": {"paper": ["make bed", "make axe"]}}


def holdout_tasks(env_cfg, sketches: Mapping[str, Sequence[str]]) -> list[str]:
    """The held-out task names of ``env_cfg.holdout`` (a list, one name or a named split),
    checked against the world's ``sketches``; ``[]`` when nothing is held out."""
    h = env_cfg.holdout
    if h is None:
        return []
    splits = HOLDOUT_SPLITS.get(env_cfg.name, {})
    if isinstance(h, str):
        h = splits.get(h, [h])
    names = list(h)
    unknown = [t for t in names if t not in sketches]
    if unknown:
        raise ValueError(
            f"env.holdout: unknown task(s) {unknown}; this world's tasks: {list(sketches)}"
            + (f"; named splits: {sorted(splits)}" if splits else "")
        )
    return names


def split_tasks(cfg: Mapping | DictConfig, sketches: Mapping[str, Sequence[str]]):
    """``(training tables, held-out tables)``: the tasks of ``env.tasks`` minus those of
    ``env.holdout``, and the held-out ones. Every symbol of a held-out sketch must be in a
    training sketch (else its subpolicy is never trained and zero-shot means nothing)."""
    cfg = as_config(cfg)
    chosen = task_subset(cfg.env.tasks, sketches)
    held = holdout_tasks(cfg.env, sketches)
    train = {t: sk for t, sk in chosen.items() if t not in held}
    if not train:
        raise ValueError(f"env.holdout={held} leaves no task to train on")
    trained = {s for sk in train.values() for s in sk}
    for t in held:
        missing = [s for s in sketches[t] if s not in trained]
        if missing:
            raise ValueError(
                f"env.holdout: the sketch of {t!r} uses {missing}, which no training task's "
                f"sketch has: its subpolicy would never be trained"
            )
    return train, {t: list(sketches[t]) for t in held}


def make_sketch_env(
    cfg: Mapping | DictConfig,
    batch: int,
    seed: int,
    held_out: bool = False,
    evaluation: bool = False,
) -> SketchEnv:
    """The world of ``cfg.env`` behind its sketch layer (a continuous world gets the layer with
    a separate ``"stop"`` entry): the training tasks, or with ``held_out`` the tasks of
    ``env.holdout``. Both share the padded sketch length, so a policy reading the sketch
    reads either. ``evaluation``: episodes start as the paper's (see :func:`make_world`)."""
    cfg = as_config(cfg)
    e = cfg.env
    world = make_world(cfg, batch, seed, evaluation=evaluation)
    train, held = split_tasks(cfg, world.rules.sketches)
    if held_out and not held:
        raise ValueError("held_out=True needs env.holdout (the tasks held out of training)")
    table = sketch_table(cfg, held if held_out else train)
    longest = max(len(sk) for sk in (*train.values(), *held.values()))
    common = {"max_steps": e.max_steps, "max_subtask_steps": table.max_subtask_steps,
              "reward_on": e.reward_on, "carry": carried_state(cfg)}  # fmt: skip
    if held:  # one padded length for the training and the held-out tasks
        common["max_sketch_len"] = longest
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
    if o.name == "tf_rmsprop":
        return TFRMSprop(params, lr=o.lr, decay=o.alpha)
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
        period=c.period,
    )  # fmt: skip


def unread_entries(env: SketchEnv, agent) -> tuple[str, ...]:
    """The dense ``observation``, where no module of an on-policy ``agent`` reads it (the
    sparse layers read the world's non-zeros): the collector need not store it. A replay
    learner keeps what it is given, a norm reads the observation, and a loss without
    ``in_keys`` may read it: then nothing is left out."""
    loss = agent.loss
    if (agent.learner is not None or getattr(agent.policy, "norm", None) is not None
            or not hasattr(loss, "in_keys")):  # fmt: skip
        return ()
    reads = {*agent.actor.in_keys, *loss.in_keys, *getattr(loss, "minibatch_keys", ())}
    if agent.critic is not None:
        reads |= set(agent.critic.in_keys)
    dense = "observation" in env.observation_spec.keys()
    unread = dense and not reads & {"observation", ("next", "observation")}
    return ("observation",) if unread else ()


def make_collector(env: SketchEnv, actor, frames_per_batch: int, cfg=None, exclude=()):
    """The collector of ``cfg.collector.mode``, endless (the trainer stops it): ``steps``
    (default) slices of the running worlds into a reused buffer, without the entries in
    ``exclude`` (:class:`~torchrl_sketch.trainer.steps.StepCollector`; with
    ``collector.overlap``, in a thread beside the learner:
    :class:`~torchrl_sketch.trainer.overlap.OverlapCollector`); ``torchrl`` the same
    slices through TorchRL's single-process ``Collector``; ``episodes`` the whole-episode
    collector of the authors' trainer; ``distributed`` the slices on Ray workers
    (:class:`~torchrl_sketch.trainer.distributed.DistributedCollector`)."""
    mode = "steps" if cfg is None else cfg.collector.mode
    if mode == "episodes":
        return EpisodeCollector(env, actor, frames_per_batch, gamma=cfg.loss.gamma,
                                max_steps=cfg.env.max_steps,
                                reset_finished=cfg.collector.reset_finished,
                                exclude=exclude)  # fmt: skip
    if mode == "steps" and cfg is not None and cfg.collector.overlap:
        steps = StepCollector(env, actor, frames_per_batch, exclude=exclude, buffers=2)
        return OverlapCollector(steps, actor, seed=cfg.seed + 104_729)
    if mode == "steps":
        return StepCollector(env, actor, frames_per_batch, exclude=exclude)
    if mode == "distributed":
        from torchrl_sketch.trainer.distributed import DistributedCollector  # Ray: optional

        return DistributedCollector(env, actor, frames_per_batch, cfg, exclude=exclude)
    return Collector(
        env, actor, frames_per_batch=frames_per_batch, total_frames=-1,
        auto_register_policy_transforms=False,
    )  # fmt: skip
