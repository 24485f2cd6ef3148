"""The modular agent (arXiv 1611.01796, §3): one subpolicy per sketch symbol, routed by the
``symbol`` key, task-conditioned critics, the decoupled actor-critic loss (eq. 2-3).

Discrete worlds get :class:`~torchrl_sketch.modules.policy.SketchPolicy` (logits over ``A+``);
continuous ones :class:`~torchrl_sketch.modules.gaussian.ContinuousSketchPolicy` (clipped
Gaussian torques and a STOP head).
"""

from __future__ import annotations

from typing import Any

from tensordict.nn import TensorDictModule

from torchrl_sketch.agents import Agent, feature_dim, register_agent
from torchrl_sketch.modules.critic import make_critic, make_mlp_critic
from torchrl_sketch.modules.gaussian import ContinuousSketchActor, ContinuousSketchPolicy
from torchrl_sketch.modules.norm import RunningNorm
from torchrl_sketch.modules.policy import SketchPolicy, make_actor
from torchrl_sketch.objectives import ContinuousSketchLoss, SketchActorCriticLoss

__all__ = [
    "build_modular",
    "critic_steps",
    "discrete_critic",
    "first_layer_for",
    "reads_dense",
    "reads_index",
    "require_index",
    "sparse_critic_for",
]


def critic_steps(agent_cfg, env) -> int:
    """Value functions per task: ``env.max_sketch_len`` with ``critic_per_step``, else 1."""
    return int(env.max_sketch_len) if agent_cfg.critic_per_step else 1


def first_layer_for(choice: str, obs_dim: int) -> str:
    """``auto``: the sparse first layer on wide (mostly-zero) features, dense on narrow ones."""
    if choice == "auto":
        return "sparse" if obs_dim > 64 else "dense"
    return choice


def sparse_critic_for(choice: Any, first_layer: str) -> bool:
    """``auto``: the sparse critic exactly when the subpolicies read sparse features."""
    if choice == "auto":
        return first_layer == "sparse"
    if not isinstance(choice, bool):
        raise ValueError(f"agent.sparse_critic={choice!r}: expected true, false or auto")
    return choice


def reads_index(cfg, obs_dim: int) -> bool:
    """Whether the subpolicies or the critic read the world's non-zero features."""
    a = cfg.agent
    layer = first_layer_for(a.first_layer, obs_dim)
    if a.critic_hidden:
        return layer == "sparse"
    return layer == "sparse" or sparse_critic_for(a.sparse_critic, layer)


def reads_dense(cfg, obs_dim: int) -> bool:
    """Whether the subpolicies or the critic read the dense features (not both sparse)."""
    layer = first_layer_for(cfg.agent.first_layer, obs_dim)
    return layer != "sparse" or not critic_reads_index(cfg.agent, layer)


def critic_reads_index(a, layer: str) -> bool:
    """Whether the discrete critic reads the non-zero features: the MLP one as the policy's
    first ``layer`` does, the paper's linear one as ``agent.sparse_critic`` says."""
    return layer == "sparse" if a.critic_hidden else sparse_critic_for(a.sparse_critic, layer)


def require_index(cfg, env, needed: bool) -> None:
    """Raises where the agent reads the world's non-zero features (``needed``) and ``env``'s
    world does not emit them."""
    if needed and "observation_index" not in env.observation_spec.keys():
        a = cfg.agent
        critic = f" / agent.sparse_critic={a.sparse_critic!r}" if "sparse_critic" in a else ""
        raise ValueError(
            f"agent.first_layer={a.first_layer!r}{critic} read the non-zero features a world "
            f"emits (observation_index), and the {type(env.world).__name__} does not emit "
            "them: use first_layer=dense"
        )


def discrete_critic(a, env, obs_dim: int, layer: str) -> TensorDictModule:
    """The task critic of a discrete world's actor-critic agent: the MLP one reads the
    features as the policy does, the paper's linear one as ``agent.sparse_critic`` says."""
    norm = RunningNorm(obs_dim, enabled=False) if a.critic_hidden else None
    return _critic(a, env, obs_dim, norm, critic_reads_index(a, layer))


def _critic(a, env, obs_dim: int, norm: RunningNorm, sparse: bool) -> TensorDictModule:
    n_steps, n_tasks = critic_steps(a, env), len(env.task_names)
    if a.critic_hidden:  # beyond the paper: an MLP critic
        return make_mlp_critic(obs_dim, n_tasks, list(a.critic_hidden), a.critic, norm, n_steps,
                               sparse=sparse)  # fmt: skip
    return make_critic(a.critic, obs_dim, n_tasks, sparse=sparse, n_steps=n_steps)


def _loss(cls, actor, critic, cfg) -> SketchActorCriticLoss:
    c = cfg.loss
    return cls(
        actor, critic, entropy_coef=c.entropy_coef, critic_coef=c.critic_coef,
        clip_epsilon=c.clip_epsilon, gamma=c.gamma, lmbda=c.lmbda,
        normalize_advantage=c.normalize_advantage,
    )  # fmt: skip


def continuous_agent(cfg, env, policy_class, *leading) -> Agent:
    """An actor-critic agent over a continuous world (torques and a STOP flag):
    ``policy_class(*leading, obs_dim, action_dim, ...)`` from ``cfg.agent`` (hidden sizes,
    STOP bias, action noise, activation, observation statistics) in a
    :class:`~torchrl_sketch.modules.gaussian.ContinuousSketchActor` within the action
    bounds, the critic over the same statistics, and the continuous sketch loss."""
    a = cfg.agent
    obs_dim = feature_dim(env)
    spec = env.full_action_spec["action"]
    low, high = float(spec.space.low.min()), float(spec.space.high.max())
    hidden = [a.hidden] if isinstance(a.hidden, int) else list(a.hidden)
    policy = policy_class(
        *leading, obs_dim, spec.shape[-1], hidden=hidden, stop_bias=a.stop_bias,
        log_std_init=a.log_std_init, min_std=a.min_std, activation=a.activation,
        norm=RunningNorm(obs_dim, enabled=a.obs_norm),
    )  # fmt: skip
    actor = ContinuousSketchActor(policy, low, high)
    critic = _critic(a, env, obs_dim, policy.norm, sparse=False)
    return Agent(policy, actor, critic, _loss(ContinuousSketchLoss, actor, critic, cfg))


@register_agent("modular", reads_index=reads_index, reads_dense=reads_dense)
def build_modular(cfg, env) -> Agent:
    """The modular agent for ``env`` from ``cfg.agent`` and ``cfg.loss``."""
    a = cfg.agent
    obs_dim = feature_dim(env)
    require_index(cfg, env, reads_index(cfg, obs_dim))
    if "stop" in env.full_action_spec.keys():  # continuous torques and a STOP flag
        return continuous_agent(cfg, env, ContinuousSketchPolicy, env.symbols)
    if not isinstance(a.hidden, int):
        raise ValueError(f"agent.hidden={a.hidden!r}: the discrete subpolicies take an int")
    layer = first_layer_for(a.first_layer, obs_dim)
    policy = SketchPolicy(env.symbols, obs_dim, env.n_actions, hidden=a.hidden,
                          stop_bias=a.stop_bias, first_layer=layer)  # fmt: skip
    actor = make_actor(policy)
    critic = discrete_critic(a, env, obs_dim, layer)
    return Agent(policy, actor, critic, _loss(SketchActorCriticLoss, actor, critic, cfg))
