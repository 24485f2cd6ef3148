"""The adaptation learner's loss (arXiv 1611.01796, §4.5): the actor-critic of paper eq. 2-3,
for a high-level policy over subpolicies, trained with the task's reward only.

The critic ``c_tau(s)`` and the returns (GAE over the low-level steps, TorchRL's estimator;
lambda = 1 gives the discounted return) are those of the modular agent; the policy term counts
only the steps where the high-level policy chose (``decided``), with its choice's
log-probability. With ``train_subpolicies`` the chosen subpolicies' actions get the same
policy-gradient term (forced STOPs and the STOPs after ``END`` left out); by default they stay
frozen.
"""

from __future__ import annotations

from dataclasses import dataclass

from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule
from tensordict.utils import NestedKey
from torch.distributions import Categorical
from torchrl.objectives import LossModule
from torchrl.objectives.value import GAE

from torchrl_sketch.modules.adapt import AdaptationActor

__all__ = ["HighLevelLoss"]


class HighLevelLoss(LossModule):
    """Policy gradient for the high-level choices, a squared-error critic.

    Args:
        actor_network: the :class:`~torchrl_sketch.modules.adapt.AdaptationActor`.
        critic_network: a critic writing ``state_value`` (e.g. ``make_critic``).
        gamma, lmbda: the value estimator's (0.9 and 1: the discounted return).
        entropy_coef, critic_coef, normalize_advantage: as the modular agent's loss.
        train_subpolicies: also train the chosen subpolicies.
    """

    @dataclass
    class _AcceptedKeys:
        """Keys read by the loss; change them with :meth:`set_keys`."""

        advantage: NestedKey = "advantage"
        value_target: NestedKey = "value_target"
        value: NestedKey = "state_value"
        action: NestedKey = "action"
        sample_log_prob: NestedKey = "high_log_prob"
        force_stop: NestedKey = "force_stop"
        choice: NestedKey = "choice"
        decided: NestedKey = "decided"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys

    def __init__(
        self,
        actor_network: AdaptationActor,
        critic_network: TensorDictModule,
        gamma: float = 0.9,
        lmbda: float = 1.0,
        entropy_coef: float = 0.001,
        critic_coef: float = 1.0,
        normalize_advantage: bool = False,
        train_subpolicies: bool = False,
    ) -> None:
        super().__init__()
        self.actor_network, self.critic_network = actor_network, critic_network
        self.gamma, self.lmbda = float(gamma), float(lmbda)
        self.entropy_coef, self.critic_coef = float(entropy_coef), float(critic_coef)
        self.normalize_advantage = bool(normalize_advantage)
        self.train_subpolicies = bool(train_subpolicies)

    @property
    def minibatch_keys(self) -> list[NestedKey]:
        return [self.tensor_keys.choice, self.tensor_keys.decided]

    def make_value_estimator(self, value_type=None, **hyperparams) -> None:
        if value_type is not None:
            raise ValueError(f"the adaptation loss uses GAE, got {value_type}")
        # plain calls over (state, next state), not torch.vmap: the sparse layers have no
        # batching rule
        hp = {"deactivate_vmap": True, "num_chunks": 1, **hyperparams}
        self._value_estimator = GAE(gamma=self.gamma, lmbda=self.lmbda,
                                    value_network=self.critic_network, **hp)  # fmt: skip

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        keys, actor = self.tensor_keys, self.actor_network
        td = tensordict.reshape(-1)
        adv = td.get(keys.advantage).reshape(-1)
        decided = td.get(keys.decided).reshape(-1)
        if self.normalize_advantage and adv.numel() > 1:
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        choice = td.get(keys.choice).reshape(-1).long()
        high = Categorical(logits=actor.high.logits(td))
        d = decided.float()
        n_dec = d.sum().clamp_min(1)
        loss_actor = -(high.log_prob(choice) * adv.detach() * d).sum() / n_dec
        entropy = (high.entropy() * d).sum() / n_dec
        if self.train_subpolicies:
            low = Categorical(logits=actor.low_logits(td, choice))
            w = ((choice != actor.end) & ~td.get(keys.force_stop).reshape(-1)).float()
            lp = low.log_prob(td.get(keys.action).reshape(-1))
            loss_actor = loss_actor - (lp * adv.detach() * w).sum() / w.sum().clamp_min(1)
        value = self.critic_network(td.select(*self.critic_network.in_keys))
        value = value.get(keys.value).reshape(-1)
        target = td.get(keys.value_target).reshape(-1)
        loss_critic = self.critic_coef * (target - value).pow(2).mean()
        return TensorDict(
            loss_actor=loss_actor,
            loss_critic=loss_critic,
            loss_entropy=-self.entropy_coef * entropy,
            entropy=entropy.detach(),
            choices=d.sum(),
        )
