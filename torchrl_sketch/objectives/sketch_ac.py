"""Decoupled actor-critic loss of the modular agent (Andreas, Klein & Levine 2017, eq. 2-3).

For a batch of transitions ``i`` of tasks ``tau_i`` run by subpolicies ``b_i``:

    actor  (eq. 2):  - mean_i  log pi_{b_i}(a_i | s_i) * (q_i - c_{tau_i}(s_i))
    critic (eq. 3):    mean_i  (q_i - c_{tau_i}(s_i))^2
    entropy bonus:   - 0.001 * mean_i  H(pi_{b_i}(. | s_i))

``q_i`` is the discounted return from step ``i`` (GAE with lambda = 1, gamma = 0.9 by default,
through TorchRL's value estimators, so any of them can be swapped in). Transitions whose action
the environment replaced by a forced STOP (``force_stop``) are left out of every term.

With ``clip_epsilon`` set the actor term becomes PPO's clipped surrogate (importance ratio
against the behaviour ``action_log_prob``), for the multi-epoch "improved" recipe.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import ProbabilisticTensorDictSequential, TensorDictModule
from tensordict.utils import NestedKey
from torchrl.objectives import LossModule
from torchrl.objectives.utils import ValueEstimators, default_value_kwargs
from torchrl.objectives.value import GAE, TD0Estimator, TD1Estimator, TDLambdaEstimator

from torchrl_sketch.objectives.returns import MonteCarloAdvantage

__all__ = ["SketchActorCriticLoss"]

_ESTIMATORS = {
    ValueEstimators.GAE: GAE,
    ValueEstimators.TD1: TD1Estimator,
    ValueEstimators.TD0: TD0Estimator,
    ValueEstimators.TDLambda: TDLambdaEstimator,
}


class SketchActorCriticLoss(LossModule):
    """Policy-gradient loss with task-conditioned critics (paper eq. 2-3).

    Args:
        actor_network: a probabilistic actor (e.g. :func:`torchrl_sketch.modules.make_actor`).
        critic_network: a critic writing ``state_value`` (e.g. :func:`torchrl_sketch.modules.make_critic`).
        entropy_coef: weight of the entropy bonus (0.001 in the authors' code).
        critic_coef: weight of the squared critic error.
        clip_epsilon: ``None`` for the plain policy gradient (the paper); a float for PPO's
            clipped surrogate.
        gamma, lmbda: defaults of the value estimator (0.9 and 1.0: the discounted return).
        normalize_advantage: standardize the advantages of each batch the loss sees (over the
            samples it trains on) before the policy term; off in the paper's recipe.

    Returns (forward): a TensorDict with ``loss_actor``, ``loss_critic``, ``loss_entropy`` and
    diagnostics (``entropy``, ``advantage_mean``, ``n_trained``).

    Examples:
        >>> from torchrl_sketch import SketchEnv
        >>> from torchrl_sketch.envs import CraftEnv
        >>> from torchrl_sketch.modules import SketchPolicy, make_actor
        >>> from torchrl_sketch.modules import make_critic
        >>> env = SketchEnv(CraftEnv(batch_size=[4]))
        >>> actor = make_actor(SketchPolicy(env.symbols, 1024, env.n_actions))
        >>> loss = SketchActorCriticLoss(actor, make_critic("task+state", 1024, 10))
        >>> data = env.rollout(10, actor, break_when_any_done=False)
        >>> out = loss(data)
        >>> sorted(k for k in out.keys() if k.startswith("loss_"))
        ['loss_actor', 'loss_critic', 'loss_entropy']
    """

    @dataclass
    class _AcceptedKeys:
        """Keys read by the loss; change them with :meth:`set_keys`."""

        advantage: NestedKey = "advantage"
        value_target: NestedKey = "value_target"
        value: NestedKey = "state_value"
        action: NestedKey = "action"
        sample_log_prob: NestedKey = "action_log_prob"
        force_stop: NestedKey = "force_stop"
        reward: NestedKey = "reward"
        done: NestedKey = "done"
        terminated: NestedKey = "terminated"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    default_value_estimator = ValueEstimators.GAE
    out_keys = ["loss_actor", "loss_critic", "loss_entropy"]

    def __init__(
        self,
        actor_network: ProbabilisticTensorDictSequential,
        critic_network: TensorDictModule,
        *,
        entropy_coef: float = 0.001,
        critic_coef: float = 1.0,
        clip_epsilon: float | None = None,
        gamma: float = 0.9,
        lmbda: float = 1.0,
        normalize_advantage: bool = False,
    ) -> None:
        super().__init__()
        self._in_keys = None
        self.normalize_advantage = bool(normalize_advantage)
        self.actor_network = actor_network
        self.critic_network = critic_network
        self.entropy_coef = float(entropy_coef)
        self.critic_coef = float(critic_coef)
        if clip_epsilon is not None and not 0 < clip_epsilon < 1:
            raise ValueError(f"clip_epsilon={clip_epsilon} must be in (0, 1) or None")
        self.clip_epsilon = clip_epsilon
        self._gamma, self._lmbda = float(gamma), float(lmbda)

    # ------------------------------------------------------------------ keys & estimator
    def _forward_value_estimator_keys(self, **kwargs) -> None:
        for est in (self._value_estimator, getattr(self, "given_values_estimator", None)):
            if est is None:
                continue
            est.set_keys(
                advantage=self.tensor_keys.advantage,
                value_target=self.tensor_keys.value_target,
                value=self.tensor_keys.value,
                reward=self.tensor_keys.reward,
                done=self.tensor_keys.done,
                terminated=self.tensor_keys.terminated,
            )
        self._in_keys = None

    @property
    def in_keys(self):
        if self._in_keys is None:
            keys = [
                self.tensor_keys.action,
                self.tensor_keys.force_stop,
                ("next", self.tensor_keys.reward),
                ("next", self.tensor_keys.done),
                ("next", self.tensor_keys.terminated),
                *self.actor_network.in_keys,
                *self.critic_network.in_keys,
                *[("next", k) for k in self.critic_network.in_keys],
            ]
            self._in_keys = list(dict.fromkeys(keys))
        return self._in_keys

    @in_keys.setter
    def in_keys(self, value):
        self._in_keys = value

    def make_value_estimator(self, value_type: ValueEstimators | None = None, **hyperparams):
        """Builds the advantage estimator (default: GAE with the loss's gamma and lambda;
        ``"mc"``: :class:`~torchrl_sketch.objectives.returns.MonteCarloAdvantage`, the return
        already in the batch, as :class:`~torchrl_sketch.trainer.episodes.EpisodeCollector`
        writes it)."""
        if value_type == "mc" or value_type is MonteCarloAdvantage:
            hp = {"deactivate_vmap": True, "num_chunks": 1, **hyperparams}
            hp.pop("differentiable", None)
            self._value_estimator = MonteCarloAdvantage(value_network=self.critic_network, **hp)
            self.given_values_estimator = None
            self.value_type = MonteCarloAdvantage
            self._forward_value_estimator_keys()
            return self
        value_type = self.default_value_estimator if value_type is None else value_type
        if value_type not in _ESTIMATORS:
            raise ValueError(
                f"value estimator {value_type} unsupported; expected one of {list(_ESTIMATORS)}"
            )
        hp = dict(default_value_kwargs(value_type))
        hp["gamma"] = self._gamma
        if "lmbda" in hp:
            hp["lmbda"] = self._lmbda
        # plain calls, not torch.vmap, over (state, next state): the sparse layers' embedding
        # sums have no batching rule; one chunk: the critic reads the batch's own tensors
        hp["deactivate_vmap"] = True
        hp["num_chunks"] = 1
        hp.update(hyperparams)
        hp.pop("differentiable", None)
        self._value_estimator = _ESTIMATORS[value_type](value_network=self.critic_network, **hp)
        # the same estimator over values already in the batch (see Trainer's shared values)
        self.given_values_estimator = _ESTIMATORS[value_type](value_network=None, **hp)
        self.value_type = value_type
        self._forward_value_estimator_keys()
        return self

    # ------------------------------------------------------------------ loss
    def _log_prob_and_entropy(
        self, tensordict: TensorDictBase
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``log pi(a_i | s_i)`` of the taken actions and the policy entropy, per sample.

        Subclasses with other action layouts override this (e.g. the continuous actor's joint
        ``(action, stop)`` in :class:`torchrl_sketch.objectives.ContinuousSketchLoss`).
        """
        dist = self.actor_network.get_dist(tensordict)
        return dist.log_prob(tensordict.get(self.tensor_keys.action)), dist.entropy()

    def _mask(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        """The trained samples (all but forced STOPs) and their number (at least 1)."""
        advantage = tensordict.get(self.tensor_keys.advantage)
        force = tensordict.get(self.tensor_keys.force_stop, None)
        mask = torch.ones(advantage.shape[:-1], dtype=torch.bool, device=advantage.device)
        if force is not None:
            mask = ~force.reshape(mask.shape)
        return mask, mask.sum().clamp_min(1)

    @staticmethod
    def _masked_mean(x: torch.Tensor, mask: torch.Tensor, n: torch.Tensor) -> torch.Tensor:
        """The mean of ``x`` over the trained samples of :meth:`_mask`."""
        return (x.reshape(mask.shape) * mask).sum() / n

    def actor_terms(self, tensordict: TensorDictBase) -> dict[str, torch.Tensor]:
        """The policy's terms (eq. 2 and the entropy bonus) and their diagnostics, from a
        batch that holds its advantages. Reads only the actor's parameters, so its backward
        can run beside :meth:`critic_terms`' (the trainer's ``loss.critic_thread``)."""
        keys = self.tensor_keys
        mask, n = self._mask(tensordict)

        def mean(x: torch.Tensor) -> torch.Tensor:
            return self._masked_mean(x, mask, n)

        log_prob, entropy = self._log_prob_and_entropy(tensordict)
        adv = tensordict.get(keys.advantage).detach().reshape(log_prob.shape)
        if self.normalize_advantage and n > 1:  # standardized over the trained samples
            m = mean(adv)
            std = mean((adv - m).pow(2)).sqrt()
            adv = (adv - m) / (std + 1e-8)
        if self.clip_epsilon is None:
            loss_actor = -mean(log_prob * adv)  # eq. 2
        else:
            ratio = (log_prob - tensordict.get(keys.sample_log_prob).reshape(log_prob.shape)).exp()
            clipped = ratio.clamp(1 - self.clip_epsilon, 1 + self.clip_epsilon)
            loss_actor = -mean(torch.minimum(ratio * adv, clipped * adv))
        entropy = mean(entropy)
        return {
            "loss_actor": loss_actor,
            "loss_entropy": -self.entropy_coef * entropy,
            "entropy": entropy.detach(),
            "advantage_mean": mean(adv).detach(),
            "n_trained": n.detach().float(),
        }

    def critic_terms(self, tensordict: TensorDictBase) -> dict[str, torch.Tensor]:
        """The critic's term (eq. 3), from a batch that holds its value targets; reads only
        the critic's parameters."""
        keys = self.tensor_keys
        mask, n = self._mask(tensordict)
        value = self.critic_network(tensordict.select(*self.critic_network.in_keys)).get(keys.value)
        err = (value - tensordict.get(keys.value_target).detach()).pow(2)
        return {"loss_critic": self.critic_coef * self._masked_mean(err, mask, n)}  # eq. 3

    @staticmethod
    def merge_terms(actor: dict, critic: dict) -> TensorDict:
        """:meth:`forward`'s output from the two parts (its keys in its order)."""
        return TensorDict(
            {"loss_actor": actor["loss_actor"], "loss_critic": critic["loss_critic"],
             **{k: v for k, v in actor.items() if k != "loss_actor"}},
            batch_size=[],
        )  # fmt: skip

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        if tensordict.get(self.tensor_keys.advantage, None) is None:
            with torch.no_grad():
                self.value_estimator(tensordict)
        return self.merge_terms(self.actor_terms(tensordict), self.critic_terms(tensordict))
