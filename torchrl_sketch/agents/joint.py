"""The Joint baseline (arXiv 1611.01796, §4.3 (d)): one policy for all tasks.

The policy reads the state features plus an encoding of the whole sketch and of the position
in it (:mod:`torchrl_sketch.modules.joint`), never the ``symbol`` key: no routing, one set of
weights. Its actions are ``A+``: STOP is kept, as in the authors' Joint run (their modular
actor-critic with ``featurize_plan``), and moves the sketch pointer that the position encoding
shows, but switches no network. Critic, loss and curriculum are the modular agent's.
"""

from __future__ import annotations

from torchrl_sketch.agents import Agent, feature_dim, register_agent
from torchrl_sketch.agents.modular import (
    _loss,
    continuous_agent,
    discrete_critic,
    first_layer_for,
    reads_index,
    require_index,
)
from torchrl_sketch.modules.joint import ContinuousJointPolicy, JointPolicy
from torchrl_sketch.modules.policy import make_actor
from torchrl_sketch.objectives import SketchActorCriticLoss

__all__ = ["build_joint"]


@register_agent("joint", reads_index=reads_index)
def build_joint(cfg, env) -> Agent:
    """The Joint agent for ``env`` from ``cfg.agent`` (the modular agent's options) and ``cfg.loss``."""
    a = cfg.agent
    obs_dim = feature_dim(env)
    n_symbols, max_len = len(env.symbols), int(env.max_sketch_len)
    require_index(cfg, env, reads_index(cfg, obs_dim))
    if "stop" in env.full_action_spec.keys():  # continuous torques and a STOP flag
        return continuous_agent(cfg, env, ContinuousJointPolicy, n_symbols, max_len)
    if not isinstance(a.hidden, int):
        raise ValueError(f"agent.hidden={a.hidden!r}: the discrete joint policy takes an int")
    layer = first_layer_for(a.first_layer, obs_dim)
    policy = JointPolicy(n_symbols, max_len, obs_dim, env.n_actions, hidden=a.hidden,
                         stop_bias=a.stop_bias, first_layer=layer)  # fmt: skip
    actor = make_actor(policy)
    critic = discrete_critic(a, env, obs_dim, layer)
    return Agent(policy, actor, critic, _loss(SketchActorCriticLoss, actor, critic, cfg))
