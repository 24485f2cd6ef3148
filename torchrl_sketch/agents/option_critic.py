"""The option-critic baseline (arXiv 1611.01796, §4.3 (a); Bacon, Harb & Precup 2017).

``K`` options (default: as many as the symbols of the tasks' sketches) with learned
terminations, and option values given the task identity (:mod:`torchrl_sketch.modules.options`);
trained by :class:`~torchrl_sketch.objectives.OptionCriticLoss`. It never sees a sketch: its
sketch layer runs one task-unique symbol per task and one subtask per episode (as the
Independent baseline's), so the only STOP is never taken (the options' actions are the world's)
and the layer only carries the option in force from step to step; its reward is the task's, at
the goal (``env.reward_on="goal"``, every recipe's for it). The paper trains it with
the length-weighted curriculum and every task active from the start: ``curriculum=no_length``.

Adaptation (paper §4.5): with ``agent.source`` (an option-critic run's checkpoint) the options
are the source's, frozen unless ``agent.train_options``, and only new option values (the
policy over options, for this run's tasks) learn.
"""

from __future__ import annotations

from torchrl_sketch.agents import Agent, feature_dim, read_source, register_agent
from torchrl_sketch.agents.independent import independent_sketches
from torchrl_sketch.agents.modular import first_layer_for, require_index
from torchrl_sketch.modules.norm import RunningNorm
from torchrl_sketch.modules.options import OptionCriticActor, OptionPolicy, OptionValues
from torchrl_sketch.objectives.option_critic import OptionCriticLoss

__all__ = ["build_option_critic", "n_options"]


def reads_index(cfg, obs_dim: int) -> bool:
    return first_layer_for(cfg.agent.first_layer, obs_dim) == "sparse"


def _source_state(cfg) -> dict | None:
    """The policy state of ``agent.source`` (adaptation), checked to be an option-critic run
    of this world; None without a source."""
    a = cfg.agent
    if not a.source:
        return None
    state = read_source(cfg)
    if "intra.log_std" not in state["policy"] and "intra.b2" not in state["policy"]:
        raise ValueError(f"agent.source={a.source!r} is not an option-critic run")
    return state["policy"]


def n_options(cfg, env, source: dict | None = None) -> int:
    """``agent.n_options``, the source run's (adaptation), or (0) the number of symbols in the
    run's tasks' own sketches."""
    if cfg.agent.n_options < 0:
        raise ValueError(f"agent.n_options={cfg.agent.n_options}: expected 0 (auto) or more")
    if source is not None:
        k = int((source.get("intra.b2", source.get("intra.log_std"))).shape[0])
        if cfg.agent.n_options not in (0, k):
            raise ValueError(f"agent.n_options={cfg.agent.n_options}: agent.source has {k} options")
        return k
    if cfg.agent.n_options:
        return int(cfg.agent.n_options)
    own = env.world.rules.sketches
    return len({s for t in env.task_names for s in own[t]})


@register_agent("option_critic", reads_index=reads_index, sketches=independent_sketches,
                carry={"option": -1})  # fmt: skip
def build_option_critic(cfg, env) -> Agent:
    """The option-critic agent for ``env`` from ``cfg.agent`` and ``cfg.loss``."""
    a, c = cfg.agent, cfg.loss
    if env.reward_on != "goal":  # the last STOP never comes, so neither would a reward
        raise ValueError(
            f"env.reward_on={env.reward_on!r}: the option-critic's options never STOP, so its "
            "episodes never reach the sketch's end; expected env.reward_on='goal' (the task's "
            "reward at the goal)"
        )
    obs_dim = feature_dim(env)
    source = _source_state(cfg)
    k, n_tasks = n_options(cfg, env, source), len(env.task_names)
    if "stop" in env.full_action_spec.keys():  # continuous torques
        spec = env.full_action_spec["action"]
        low, high = float(spec.space.low.min()), float(spec.space.high.max())
        hidden = [a.hidden] if isinstance(a.hidden, int) else list(a.hidden)
        norm = RunningNorm(obs_dim, enabled=a.obs_norm)
        policy = OptionPolicy(
            k, obs_dim, None, hidden=hidden, termination_hidden=a.termination_hidden,
            action_dim=spec.shape[-1], low=low, high=high, log_std_init=a.log_std_init,
            min_std=a.min_std, activation=a.activation, norm=norm,
        )  # fmt: skip
        values = OptionValues(k, n_tasks, obs_dim, hidden=hidden[0], norm=norm)
    else:
        layer = first_layer_for(a.first_layer, obs_dim)
        require_index(cfg, env, layer == "sparse")
        if not isinstance(a.hidden, int):
            raise ValueError(f"agent.hidden={a.hidden!r}: the discrete options take an int")
        policy = OptionPolicy(k, obs_dim, env.n_actions - 1, hidden=a.hidden,
                              termination_hidden=a.termination_hidden, first_layer=layer)  # fmt: skip
        values = OptionValues(k, n_tasks, obs_dim, hidden=a.hidden, first_layer=layer)
    if source is not None:  # adaptation: the source's options, new option values
        try:
            policy.load_state_dict(source)
        except RuntimeError as err:
            raise ValueError(
                f"agent.source={a.source!r}: its options do not fit this agent (agent.hidden, "
                f"agent.termination_hidden, agent.first_layer must match): {err}"
            ) from err
        if not a.train_options:
            policy.requires_grad_(False)
    actor = OptionCriticActor(policy, values, eps=a.eps)
    loss = OptionCriticLoss(
        actor, values, gamma=c.gamma, termination_reg=a.termination_reg,
        entropy_coef=c.entropy_coef, critic_coef=c.critic_coef,
        normalize_advantage=c.normalize_advantage,
        clip_epsilon=_clip_of(cfg) if a.clip else None,
    )  # fmt: skip
    return Agent(policy=policy, actor=actor, critic=values, loss=loss)


def _clip_of(cfg) -> float:
    """``loss.clip_epsilon`` for ``agent.clip=true`` (named if it is unset)."""
    if cfg.loss.clip_epsilon is None:
        raise ValueError(
            "agent.clip=true clips the intra-option ratio at loss.clip_epsilon, which is None: "
            "set loss.clip_epsilon (e.g. 0.2, as loss=ppo)"
        )
    return float(cfg.loss.clip_epsilon)
