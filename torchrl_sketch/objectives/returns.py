"""Advantages from precomputed Monte Carlo returns (arXiv 1611.01796, eq. 2-3, as in the
authors' code).

The authors' actor-critic regresses each task's critic on the discounted return-to-go of whole
episodes and weights the policy gradient by ``q_i - c_{tau_i}(s_i)``, with no bootstrap from
the critic anywhere. The returns are computed where the episodes are whole, by the collector
(:class:`~torchrl_sketch.trainer.episodes.EpisodeCollector` writes them to ``"value_target"``);
:class:`MonteCarloAdvantage` only subtracts the critic's value, so it works on any flat batch.
"""

from __future__ import annotations

from contextlib import nullcontext

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule
from torchrl.objectives.value import ValueEstimatorBase

__all__ = ["MonteCarloAdvantage", "estimate_with_shared_values"]


class MonteCarloAdvantage(ValueEstimatorBase):
    """``advantage = value_target - V(s)``, the return being already in the batch.

    Reads the return from the ``value_target`` key (left unchanged: it is also the critic's
    regression target) and the critic's inputs; writes ``state_value`` and ``advantage``. It
    reads no ``"next"`` entry and no done flag, so batches of any shape work, transitions of
    different episodes mixed included.

    Args:
        value_network: the critic, writing the ``value`` key (``"state_value"``).
        differentiable: keep the graph through the critic (off: values under ``no_grad``).
        **kwargs: the other keyword arguments of TorchRL's ``ValueEstimatorBase``
            (``deactivate_vmap``, ``value_chunk_size``, ``num_chunks`` ... ; chunking splits
            the critic's calls along ``value_chunk_dim``).

    Examples:
        >>> from tensordict import TensorDict
        >>> from torchrl_sketch.modules import make_critic
        >>> critic = make_critic("task", in_dim=3, n_tasks=2)
        >>> critic.module.bias.data = torch.tensor([0.5, -1.0])
        >>> td = TensorDict({"observation": torch.zeros(2, 3), "task": torch.tensor([0, 1]),
        ...                  "value_target": torch.tensor([[1.0], [1.0]])}, batch_size=[2])
        >>> MonteCarloAdvantage(value_network=critic)(td)["advantage"].squeeze(-1).tolist()
        [0.5, 2.0]
    """

    def __init__(
        self, *, value_network: TensorDictModule, differentiable: bool = False, **kwargs
    ) -> None:
        for name in ("gamma", "lmbda"):
            if name in kwargs:
                raise TypeError(
                    f"MonteCarloAdvantage takes no {name}: the return is computed by the "
                    "collector (EpisodeCollector(gamma=...)) and read from value_target"
                )
        super().__init__(value_network=value_network, differentiable=differentiable, **kwargs)

    @property
    def in_keys(self):
        keys = list(getattr(self.value_network, "in_keys", []))
        return list(dict.fromkeys([*keys, self.tensor_keys.value_target]))

    @property
    def out_keys(self):
        return [self.tensor_keys.advantage, self.tensor_keys.value]

    def value_estimate(self, tensordict: TensorDictBase, *args, **kwargs) -> torch.Tensor:
        """The return itself (the ``value_target`` entry)."""
        return self._returns(tensordict)

    def _returns(self, tensordict: TensorDictBase) -> torch.Tensor:
        key = self.tensor_keys.value_target
        ret = tensordict.get(key, None)
        if ret is None:
            raise KeyError(
                f"MonteCarloAdvantage reads the precomputed return from {key!r}, which the batch "
                f"lacks (EpisodeCollector writes it; its keys: {sorted(map(str, tensordict.keys()))})"
            )
        return ret

    def forward(
        self,
        tensordict: TensorDictBase,
        *,
        params: TensorDictBase | None = None,
        target_params: TensorDictBase | None = None,
    ) -> TensorDictBase:
        keys = self.tensor_keys
        ret = self._returns(tensordict)
        net_keys = list(getattr(self.value_network, "in_keys", tensordict.keys()))
        grad = nullcontext() if self.differentiable else torch.no_grad()
        weights = nullcontext() if params is None else params.to_module(self.value_network)
        with grad, weights:
            chunks = self._split_value_net_input(tensordict.select(*net_keys))
            values = [self.value_network(c).get(keys.value) for c in chunks]
        dim = self._resolve_value_chunk_dim(tensordict.ndim)
        value = values[0] if len(values) == 1 else torch.cat(values, dim)
        if value.shape != ret.shape:
            raise ValueError(
                f"the critic's {keys.value!r} has shape {tuple(value.shape)} and the return "
                f"{keys.value_target!r} {tuple(ret.shape)}: expected the same (e.g. (N, 1))"
            )
        tensordict.set(keys.value, value)
        tensordict.set(keys.advantage, ret - value)
        return tensordict


def estimate_with_shared_values(
    estimator: ValueEstimatorBase,
    critic: TensorDictModule,
    batch: TensorDictBase,
    value_key="state_value",
) -> TensorDictBase:
    """Runs ``estimator`` (built without a value network) over a ``(worlds, time)`` batch of
    running worlds with one critic call per state: where a world went on, a step's next state
    is the next step's root state, so its value is taken from there; the critic reads the next
    states only where an episode ended or the batch ends. Writes both values and the
    estimator's outputs into ``batch``."""
    keys = critic.in_keys
    n, t = batch.shape
    value = critic(batch.select(*keys).reshape(-1)).get(value_key).reshape(n, t, -1)
    nxt = batch.get("next")
    cut = nxt.get("done").reshape(n, t).clone()
    cut[:, -1] = True
    next_value = torch.empty_like(value)
    next_value[:, :-1] = value[:, 1:]
    next_value[cut] = critic(nxt.select(*keys)[cut]).get(value_key)
    batch.set(value_key, value)
    nxt.set(value_key, next_value)
    return estimator(batch)
