"""The decoupled actor-critic loss over a continuous ``A+ = A x {go, STOP}`` (arXiv 1611.01796,
§3, eq. 2-3, for the cliff world of §4.2).

The terms are those of :class:`~torchrl_sketch.objectives.SketchActorCriticLoss`; only the
likelihood of an action differs: the joint ``log p(stop) + (1 - stop) log p(a)`` of
:class:`~torchrl_sketch.modules.gaussian.ClippedNormalStop`.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey

from torchrl_sketch.objectives.sketch_ac import SketchActorCriticLoss

__all__ = ["ContinuousSketchLoss"]


class ContinuousSketchLoss(SketchActorCriticLoss):
    """:class:`~torchrl_sketch.objectives.SketchActorCriticLoss` over the joint ``(action, stop)``.

    The same terms (eq. 2-3, PPO's clipped surrogate with ``clip_epsilon``, forced STOPs left
    out, advantage standardization, any TorchRL value estimator); ``log pi(a_i | s_i)`` is the
    joint ``log p(stop) + (1 - stop) log p(a)`` of :class:`ClippedNormalStop` and the entropy
    bonus its :meth:`~ClippedNormalStop.entropy`. The actor must have ``get_dist`` returning a
    :class:`ClippedNormalStop` (:class:`ContinuousSketchActor`).
    """

    @dataclass
    class _AcceptedKeys(SketchActorCriticLoss._AcceptedKeys):
        """Keys read by the loss (the discrete loss's, plus ``stop``); see :meth:`set_keys`."""

        stop: NestedKey = "stop"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys

    @property
    def minibatch_keys(self) -> list[NestedKey]:
        """Entries beyond the modules' inputs that each minibatch needs: the STOP flag."""
        return [self.tensor_keys.stop]

    @property
    def in_keys(self):
        if self._in_keys is None:
            keys = [*SketchActorCriticLoss.in_keys.fget(self), self.tensor_keys.stop]
            self._in_keys = list(dict.fromkeys(keys))
        return self._in_keys

    @in_keys.setter
    def in_keys(self, value):
        self._in_keys = value

    def _log_prob_and_entropy(
        self, tensordict: TensorDictBase
    ) -> tuple[torch.Tensor, torch.Tensor]:
        dist = self.actor_network.get_dist(tensordict)
        keys = self.tensor_keys
        log_prob = dist.log_prob(tensordict.get(keys.action), tensordict.get(keys.stop))
        return log_prob, dist.entropy()
