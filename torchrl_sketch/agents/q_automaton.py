"""The Q automaton baseline (arXiv 1611.01796, §4.3 (b)): Q-learning over ``S x B``.

One network maps the state and the current symbol (and the count of symbols left) to Q values
over ``A+`` (:mod:`torchrl_sketch.modules.qnet`); STOP moves to the next symbol and bootstraps
from its Q values (:class:`~torchrl_sketch.objectives.QAutomatonLoss`). It is trained
off-policy from a TorchRL replay buffer with a target network and epsilon-greedy exploration
(:class:`~torchrl_sketch.trainer.replay.ReplayLearner`). Defined for the discrete worlds.
"""

from __future__ import annotations

from tensordict.nn import TensorDictSequential

from torchrl_sketch.agents import Agent, feature_dim, register_agent
from torchrl_sketch.agents.modular import first_layer_for, require_index
from torchrl_sketch.modules.qnet import make_egreedy, make_q_network
from torchrl_sketch.objectives.q_automaton import QAutomatonLoss

__all__ = ["build_q_automaton", "reads_index"]

WORLDS = ("craft", "maze")


def reads_index(cfg, obs_dim: int) -> bool:
    return first_layer_for(cfg.agent.first_layer, obs_dim) == "sparse"


@register_agent("q_automaton", reads_index=reads_index, worlds=WORLDS)
def build_q_automaton(cfg, env) -> Agent:
    """The Q automaton for ``env`` from ``cfg.agent`` and ``cfg.loss.gamma``."""
    from torchrl_sketch.trainer.replay import ReplayLearner  # the trainer imports the agents

    a = cfg.agent
    obs_dim = feature_dim(env)
    layer = first_layer_for(a.first_layer, obs_dim)
    require_index(cfg, env, layer == "sparse")
    q = make_q_network(len(env.symbols), int(env.max_sketch_len), obs_dim, env.n_actions,
                       hidden=a.hidden, first_layer=layer)  # fmt: skip
    explore = make_egreedy(env.n_actions, a.eps_init)
    greedy_eval = make_egreedy(env.n_actions, a.eval_eps)
    loss = QAutomatonLoss(q, gamma=cfg.loss.gamma, loss_function=a.loss_function,
                          double_dqn=a.double_dqn)  # fmt: skip
    learner = ReplayLearner(
        loss, explore, q.in_keys, stop_action=env.n_actions - 1, buffer_size=a.buffer_size,
        batch_size=a.batch_size, replay_ratio=a.replay_ratio, target_every=a.target_every,
        learn_starts=a.learn_starts, eps_init=a.eps_init, eps_end=a.eps_end,
        eps_frames=a.eps_frames,
    )  # fmt: skip
    return Agent(
        policy=q, actor=TensorDictSequential(q, explore), critic=None, loss=loss,
        learner=learner, eval_actor=TensorDictSequential(q, greedy_eval),
    )  # fmt: skip
