"""Agents by name: each builds its TorchRL modules (policy, actor, critic, loss) for a sketch env.

``agent=<name>`` on the command line picks one; :func:`register_agent` adds one. The trainer,
collector, curriculum, evaluation and checkpoints are the same for every agent.

Examples:
    >>> from torchrl_sketch.trainer import make_config, make_sketch_env
    >>> cfg = make_config({"env": {"n_envs": 4}})
    >>> agent = build_agent(cfg, make_sketch_env(cfg, 4, seed=0))
    >>> type(agent.loss).__name__
    'SketchActorCriticLoss'
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from tensordict.nn import TensorDictModule, TensorDictModuleBase
from torch import nn
from torchrl.objectives import LossModule

__all__ = [
    "Agent",
    "AGENTS",
    "AgentEntry",
    "SketchTable",
    "build_agent",
    "carried_state",
    "paper_sketches",
    "read_source",
    "reads_index",
    "register_agent",
    "sketch_table",
]


@dataclass
class Agent:
    """The modules of one agent.

    Attributes:
        policy: the learned policy module (for the modular agent, the routed subpolicies).
        actor: what the collector runs: reads observations, writes the action entries (and,
            for an actor-critic agent, ``action_log_prob``).
        critic: a TensorDictModule writing ``state_value``; None for an agent without one
            (the Q automaton: its values are the policy).
        loss: the LossModule the trainer minimises (its value estimator not yet made).
        learner: None: the trainer's on-policy update (advantages over each batch, then
            epochs of minibatches); else an object with ``update(trainer, batch) -> stats``,
            ``state_dict()`` and ``load_state_dict()`` that does the update (the replay
            learner of :mod:`torchrl_sketch.trainer.replay`).
        eval_actor: what the evaluation runs (None: ``actor``), e.g. the Q automaton's
            policy with its evaluation epsilon.
    """

    policy: nn.Module
    actor: TensorDictModuleBase
    critic: TensorDictModule | None
    loss: LossModule
    learner: Any = None
    eval_actor: TensorDictModuleBase | None = None


@dataclass(frozen=True)
class SketchTable:
    """What the sketch layer runs for an agent: task name -> sketch, the symbol vocabulary
    (``None``: the world's) and the subtask cap."""

    sketches: dict[str, list[str]]
    symbols: list[str] | None
    max_subtask_steps: int


def paper_sketches(cfg, sketches: dict[str, list[str]]) -> SketchTable:
    """The tasks' own sketches and the configured subtask cap."""
    return SketchTable(dict(sketches), None, cfg.env.max_subtask_steps)


AgentBuilder = Callable[..., Agent]


def _reads_nothing(cfg, obs_dim: int) -> bool:
    return False


def _reads_everything(cfg, obs_dim: int) -> bool:
    return True


def feature_dim(env) -> int:
    """Features per observation of ``env``: the dense ``"observation"``'s width, or where the
    world emits only its non-zeros, the number of columns their index addresses."""
    spec = env.observation_spec
    if "observation" in spec.keys():
        return int(spec["observation"].shape[-1])
    return int(spec["observation_index"].space.high.max()) + 1


@dataclass(frozen=True)
class AgentEntry:
    """A registered agent: its builder, whether it reads the world's non-zero feature index
    (``(cfg, obs_dim) -> bool``), the sketch table its layer runs and the worlds it is
    defined for (None: every world)."""

    build: AgentBuilder
    reads_index: Callable[..., bool] = _reads_nothing
    sketches: Callable[..., SketchTable] = paper_sketches
    worlds: tuple[str, ...] | None = None
    carry: dict[str, int] | None = None
    reads_dense: Callable[..., bool] = _reads_everything


AGENTS: dict[str, AgentEntry] = {}


def register_agent(
    name: str,
    reads_index: Callable[..., bool] = _reads_nothing,
    sketches: Callable[..., SketchTable] = paper_sketches,
    worlds: tuple[str, ...] | None = None,
    carry: dict[str, int] | None = None,
    reads_dense: Callable[..., bool] = _reads_everything,
) -> Callable[[AgentBuilder], AgentBuilder]:
    """Decorator: ``builder(cfg, env) -> Agent`` becomes the agent called ``name``.

    Args:
        name: the agent's name (``agent=<name>``).
        reads_index: ``(cfg, obs_dim) -> bool``: whether the agent reads the non-zero features
            a world can emit (``observation_index``/``observation_value``) for observations of
            ``obs_dim`` features; the builders then ask the world for them.
        sketches: ``(cfg, task sketches) -> SketchTable``: the sketch table the agent's sketch
            layer runs (default: the tasks' own).
        worlds: the worlds (``env.name``) the agent is defined for; None: every world.
        carry: state the agent's actor keeps from step to step, which the sketch layer then
            carries (name -> start value; see :class:`~torchrl_sketch.sketch.SketchEnv`).
        reads_dense: ``(cfg, obs_dim) -> bool``: whether the agent reads the dense
            ``"observation"`` (default: yes); where it reads the non-zeros and nothing else,
            a world that can leaves the dense features out.
    """

    def add(builder: AgentBuilder) -> AgentBuilder:
        if name in AGENTS:
            raise ValueError(f"agent {name!r} is registered twice")
        AGENTS[name] = AgentEntry(builder, reads_index, sketches, worlds, carry, reads_dense)
        return builder

    return add


def _entry(cfg) -> AgentEntry:
    name = cfg.agent.name
    if name not in AGENTS:
        raise ValueError(f"unknown agent {name!r}; valid agents: {sorted(AGENTS)}")
    entry = AGENTS[name]
    world = cfg.env.name
    if entry.worlds is not None and world not in entry.worlds:
        raise ValueError(
            f"agent {name!r} is defined for the worlds {list(entry.worlds)}, not for {world!r}"
        )
    return entry


def sketch_table(cfg, sketches: dict[str, list[str]]) -> SketchTable:
    """The sketch table of the agent ``cfg.agent.name`` for the tasks' ``sketches``."""
    return _entry(cfg).sketches(cfg, sketches)


def read_source(cfg) -> dict:
    """The checkpoint ``agent.source`` names (an adapting agent's trained run), checked to be a
    torchrl-sketch checkpoint of this run's world."""
    source = cfg.agent.source
    path = Path(source)
    if not path.is_file():
        raise ValueError(f"agent.source={source!r}: no such checkpoint")
    state = torch.load(path, weights_only=True, map_location="cpu")
    if not isinstance(state, dict) or "policy" not in state:
        raise ValueError(f"agent.source={source!r} is not a torchrl-sketch checkpoint")
    if state.get("world") != cfg.env.name:
        raise ValueError(
            f"agent.source={source!r} was trained on the {state.get('world')!r} world, this "
            f"run is on {cfg.env.name!r}"
        )
    return state


def carried_state(cfg) -> dict[str, int]:
    """The state the agent ``cfg.agent.name`` has its sketch layer carry between steps."""
    return dict(_entry(cfg).carry or {})


def reads_index(cfg, obs_dim: int) -> bool:
    """Whether the agent ``cfg.agent.name`` reads the world's non-zero feature index."""
    return _entry(cfg).reads_index(cfg, obs_dim)


def reads_dense(cfg, obs_dim: int) -> bool:
    """Whether the agent ``cfg.agent.name`` reads the world's dense ``"observation"``."""
    return _entry(cfg).reads_dense(cfg, obs_dim)


def build_agent(cfg, env) -> Agent:
    """The agent ``cfg.agent.name`` for ``env`` (a sketch env), built from the typed ``cfg``."""
    return _entry(cfg).build(cfg, env)


from torchrl_sketch.agents import (  # noqa: E402,F401  (registers them)
    adapt,
    independent,
    joint,
    modular,
    option_critic,
    q_automaton,
)
