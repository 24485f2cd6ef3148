"""The option-critic loss (Bacon, Harb & Precup 2017, AAAI; the baseline of arXiv 1611.01796,
§4.3 (a)), in the batched advantage actor-critic form of Harb et al. 2018.

For a transition ``t`` of task ``tau`` run by option ``w_t`` (``w_{t-1}`` the option in force
before it):

- returns: ``G_t = r_t + gamma * (1 - terminated_t) * G_{t+1}``, bootstrapped at the end of
  the batch's time slice and at a time limit with the value on arrival
  ``U(s', w) = (1 - beta_w(s')) Q_Omega(s', w) + beta_w(s') max_w' Q_Omega(s', w')``;
- critic: ``mean (G_t - Q_Omega(s_t, w_t))^2``;
- intra-option policy gradient: ``- mean log pi_{w_t}(a_t | s_t) (G_t - Q_Omega(s_t, w_t))``,
  plus an entropy bonus;
- termination gradient: ``mean beta_{w_{t-1}}(s_t) (Q_Omega(s_t, w_{t-1}) - V_Omega(s_t) + xi)``
  with ``V_Omega = max_w Q_Omega`` and ``xi`` the termination regularizer (the deliberation
  cost of Harb et al.): an option whose value falls short of the best by more than ``xi``
  learns to end there. (The termination of ``w_t`` at ``s_{t+1}`` is the same pair as the next
  row's; reading it at ``s_t`` for ``w_{t-1}`` keeps every term within one row.)

Transitions whose action the sketch layer replaced by a forced STOP are left out of the policy
and critic terms, as in :class:`~torchrl_sketch.objectives.SketchActorCriticLoss`.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.utils import NestedKey
from torchrl.objectives import LossModule

from torchrl_sketch.modules.options import OptionCriticActor, OptionValues

__all__ = ["OptionCriticLoss"]


class _OptionReturns:
    """Writes ``value_target`` (``G_t``) and ``advantage`` (``G_t - Q_Omega(s_t, w_t)``) into
    a ``[envs, time]`` batch."""

    def __init__(self, loss: OptionCriticLoss) -> None:
        self.loss = loss

    @torch.no_grad()
    def __call__(self, batch: TensorDictBase) -> TensorDictBase:
        loss, keys = self.loss, self.loss.tensor_keys
        if batch.ndim != 2:
            raise ValueError(f"option returns need an [envs, time] batch, got {tuple(batch.shape)}")
        envs, steps = batch.shape
        option = batch.get(keys.option).reshape(-1, 1).long()
        nxt = batch.get("next")
        actor = loss.actor_network
        if actor.values is loss.critic_network:  # the actor's lean paths: the same bits
            beta_all, q_next = actor.step_parts(nxt)
            q_now_all = actor.step_parts(batch, terminations=False)[1]
        else:
            q_next = loss.critic_network.values(nxt)
            beta_all = actor.policy.termination_probs(actor.policy.features(nxt))
            q_now_all = loss.critic_network.values(batch)
        beta = beta_all.gather(1, option).squeeze(1)
        arrive = (1 - beta) * q_next.gather(1, option).squeeze(1) + beta * q_next.max(-1).values
        arrive = arrive.reshape(envs, steps)
        reward = nxt.get(keys.reward).reshape(envs, steps).float()
        terminated = nxt.get(keys.terminated).reshape(envs, steps)
        done = nxt.get(keys.done).reshape(envs, steps)
        returns = torch.empty_like(reward)
        after = arrive[:, -1]
        for t in range(steps - 1, -1, -1):
            ahead = torch.where(done[:, t], arrive[:, t], after) if t < steps - 1 else after
            after = returns[:, t] = reward[:, t] + loss.gamma * (~terminated[:, t]) * ahead
        q_now = q_now_all.gather(1, option).squeeze(1)
        batch.set(keys.value_target, returns)
        batch.set(keys.advantage, returns - q_now.reshape(envs, steps))
        return batch


class OptionCriticLoss(LossModule):
    """Option-critic loss over the modules of :mod:`torchrl_sketch.modules.options`.

    Args:
        actor_network: the :class:`OptionCriticActor`.
        critic_network: the :class:`OptionValues` (``Q_Omega``).
        gamma: the discount (0.9 as the paper's agents).
        termination_reg: ``xi``, added to the termination advantage (0.01 in Bacon et al.).
        entropy_coef, critic_coef: weights of the entropy bonus and of the critic term.
        normalize_advantage: standardize the advantages of the rows trained on.
        clip_epsilon: None (default) for the plain intra-option policy gradient; else PPO's
            clipped ratio to the log-probability at collection (``action_log_prob``), as in
            PPOC (Klissarov et al. 2017, option-critic for continuous control), so that several
            epochs over one batch stay near the policy that collected it. The termination
            and critic terms are unchanged.

    Returns (forward): ``loss_actor``, ``loss_critic``, ``loss_entropy``,
    ``loss_termination`` and diagnostics (``entropy``, ``termination``, ``n_trained``).
    """

    @dataclass
    class _AcceptedKeys:
        """Keys read by the loss; change them with :meth:`set_keys`."""

        advantage: NestedKey = "advantage"
        value_target: NestedKey = "value_target"
        action: NestedKey = "action"
        sample_log_prob: NestedKey = "action_log_prob"
        force_stop: NestedKey = "force_stop"
        option: NestedKey = "option"
        option_prev: NestedKey = "option_prev"
        stop: NestedKey = "stop"
        reward: NestedKey = "reward"
        done: NestedKey = "done"
        terminated: NestedKey = "terminated"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys

    def __init__(
        self,
        actor_network: OptionCriticActor,
        critic_network: OptionValues,
        gamma: float = 0.9,
        termination_reg: float = 0.01,
        entropy_coef: float = 0.001,
        critic_coef: float = 1.0,
        normalize_advantage: bool = False,
        clip_epsilon: float | None = None,
    ) -> None:
        super().__init__()
        if clip_epsilon is not None and not 0 < float(clip_epsilon) < 1:
            raise ValueError(f"clip_epsilon={clip_epsilon!r}: expected None or a number in (0, 1)")
        self.actor_network, self.critic_network = actor_network, critic_network
        self.gamma, self.termination_reg = float(gamma), float(termination_reg)
        self.entropy_coef, self.critic_coef = float(entropy_coef), float(critic_coef)
        self.normalize_advantage = bool(normalize_advantage)
        self.clip_epsilon = None if clip_epsilon is None else float(clip_epsilon)

    @property
    def minibatch_keys(self) -> list[NestedKey]:
        """Entries beyond the modules' inputs that each minibatch needs."""
        keys = [self.tensor_keys.option, self.tensor_keys.option_prev]
        if self.clip_epsilon is not None:
            keys.append(self.tensor_keys.sample_log_prob)
        return keys + ([self.tensor_keys.stop] if self.actor_network.policy.continuous else [])

    def make_value_estimator(self, value_type=None, **hyperparams) -> None:
        if value_type is not None:
            raise ValueError(f"the option-critic loss computes its own returns, got {value_type}")
        self._value_estimator = _OptionReturns(self)

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        keys = self.tensor_keys
        td = tensordict.reshape(-1)
        policy = self.actor_network.policy
        feats = policy.features(td)
        valid = ~td.get(keys.force_stop).reshape(-1)
        n = valid.sum().clamp_min(1)
        option = td.get(keys.option).reshape(-1, 1).long()
        q = self.critic_network.values(td)
        q_taken = q.gather(1, option).squeeze(1)
        target = td.get(keys.value_target).reshape(-1)
        adv = td.get(keys.advantage).reshape(-1)
        if self.normalize_advantage and valid.sum() > 1:
            a = adv[valid]
            adv = (adv - a.mean()) / (a.std() + 1e-8)
        dist = policy.dist(feats, option)
        action = td.get(keys.action)
        if policy.continuous:
            log_prob = dist.log_prob(action.reshape(dist.loc.shape), td.get(keys.stop))
        else:
            log_prob = dist.log_prob(action.reshape(-1))
        entropy = dist.entropy()
        w = valid.float()
        if self.clip_epsilon is None:
            loss_actor = -(log_prob * adv.detach() * w).sum() / n
        else:  # PPOC: PPO's clipped surrogate on the intra-option policy
            old = td.get(keys.sample_log_prob).reshape(-1)
            ratio = (log_prob - old).exp()
            e, a = self.clip_epsilon, adv.detach()
            surrogate = torch.minimum(ratio * a, ratio.clamp(1 - e, 1 + e) * a)
            loss_actor = -(surrogate * w).sum() / n
        loss_critic = self.critic_coef * ((target - q_taken).pow(2) * w).sum() / n
        loss_entropy = -self.entropy_coef * (entropy * w).sum() / n
        prev = td.get(keys.option_prev).reshape(-1, 1).long()
        held = (prev >= 0).reshape(-1)
        beta = policy.termination_probs(feats).gather(1, prev.clamp_min(0)).squeeze(1)
        qd = q.detach()
        term_adv = qd.gather(1, prev.clamp_min(0)).squeeze(1) - qd.max(-1).values
        m = held.float()
        loss_term = (beta * (term_adv + self.termination_reg) * m).sum() / m.sum().clamp_min(1)
        return TensorDict(
            loss_actor=loss_actor,
            loss_critic=loss_critic,
            loss_entropy=loss_entropy,
            loss_termination=loss_term,
            entropy=(entropy.detach() * w).sum() / n,
            termination=(beta.detach() * m).sum() / m.sum().clamp_min(1),
            n_trained=valid.sum().float(),
        )
