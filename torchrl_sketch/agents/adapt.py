"""Adaptation (arXiv 1611.01796, §4.5, Table 1's last column): tasks without a sketch, learned
by a high-level policy over the subpolicies of a trained modular run (``agent.source``).

The sketch layer runs each task over ``agent.max_options`` free slots (every STOP moves to the
next, passing the last ends the episode), so the only reward is the task's; the high-level
policy (:mod:`torchrl_sketch.modules.adapt`) picks the subpolicy of each slot, or ends the
episode. The subpolicies stay frozen unless ``agent.train_subpolicies``. The critic and the
loss are the modular agent's actor-critic (:class:`~torchrl_sketch.objectives.adapt.HighLevelLoss`).
"""

from __future__ import annotations

from torchrl_sketch.agents import Agent, SketchTable, feature_dim, read_source, register_agent
from torchrl_sketch.agents.modular import discrete_critic, first_layer_for, reads_index
from torchrl_sketch.modules.adapt import AdaptationActor, HighLevelPolicy
from torchrl_sketch.modules.policy import SketchPolicy
from torchrl_sketch.objectives.adapt import HighLevelLoss

__all__ = ["build_adapt", "free_slots"]


def free_slots(cfg, sketches: dict[str, list[str]]) -> SketchTable:
    """Every task over ``agent.max_options`` slots of one placeholder symbol (the actor routes
    by its own choice, not by the layer's ``symbol``)."""
    if cfg.agent.max_options < 1:
        raise ValueError(f"agent.max_options={cfg.agent.max_options}: expected at least 1")
    placeholder = next(iter(sketches.values()))[0]
    return SketchTable({t: [placeholder] * cfg.agent.max_options for t in sketches}, None,
                       cfg.env.max_subtask_steps)  # fmt: skip


def _source_policy(cfg, env, obs_dim: int, layer: str) -> SketchPolicy:
    a = cfg.agent
    if not a.source:
        raise ValueError("agent=adapt needs agent.source=<checkpoint.pt of a trained modular run>")
    state = read_source(cfg)
    if list(state.get("symbols", [])) != list(env.symbols):
        raise ValueError(
            f"agent.source={a.source!r} has the symbols {state.get('symbols')}, this world "
            f"{env.symbols}: adaptation takes the subpolicies of a modular run"
        )
    low = SketchPolicy(env.symbols, obs_dim, env.n_actions, hidden=a.hidden,
                       stop_bias=a.stop_bias, first_layer=layer)  # fmt: skip
    try:
        low.load_state_dict(state["policy"])
    except RuntimeError as err:
        raise ValueError(
            f"agent.source={a.source!r}: its policy is not a modular agent's of this shape "
            f"(agent.hidden, agent.first_layer must match): {err}"
        ) from err
    return low


@register_agent("adapt", reads_index=reads_index, sketches=free_slots, worlds=("craft", "maze"),
                carry={"choice": -1, "choice_step": -1})  # fmt: skip
def build_adapt(cfg, env) -> Agent:
    """The adaptation learner for ``env``'s tasks over ``agent.source``'s subpolicies."""
    a, c = cfg.agent, cfg.loss
    obs_dim = feature_dim(env)
    layer = first_layer_for(a.first_layer, obs_dim)
    low = _source_policy(cfg, env, obs_dim, layer)
    if not a.train_subpolicies:
        low.requires_grad_(False)
    high = HighLevelPolicy(len(env.symbols), len(env.task_names), obs_dim, hidden=a.hidden,
                           first_layer=layer, end_bias=a.stop_bias)  # fmt: skip
    actor = AdaptationActor(high, low)
    critic = discrete_critic(a, env, obs_dim, layer)
    loss = HighLevelLoss(
        actor, critic, gamma=c.gamma, lmbda=c.lmbda, entropy_coef=c.entropy_coef,
        critic_coef=c.critic_coef, normalize_advantage=c.normalize_advantage,
        train_subpolicies=a.train_subpolicies,
    )  # fmt: skip
    return Agent(policy=actor, actor=actor, critic=critic, loss=loss)
