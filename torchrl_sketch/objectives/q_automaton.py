"""The Q automaton's loss (arXiv 1611.01796, §4.3 (b)): one-step Q-learning over ``A+``.

TorchRL's :class:`~torchrl.objectives.DQNLoss` with a target network: the target of a
transition is ``r + gamma * (1 - terminated) * max_a Q_target(s', b', a)``, where the ``"next"``
state carries the next symbol ``b'``. So a STOP transition (the pointer moved to the next
symbol, the world unchanged) bootstraps from the next symbol's Q values, and the STOP that
passes the last symbol ends the episode (``terminated``) and gets the terminal value 0.
"""

from __future__ import annotations

from torchrl.objectives import DQNLoss
from torchrl.objectives.utils import ValueEstimators

__all__ = ["QAutomatonLoss"]


class QAutomatonLoss(DQNLoss):
    """:class:`~torchrl.objectives.DQNLoss` whose value estimator (TD(0)) defaults to this
    loss's ``gamma`` (0.9 in the paper) rather than TorchRL's 0.99.

    Args:
        value_network: the Q network (:func:`~torchrl_sketch.modules.qnet.make_q_network`).
        gamma: the discount.
        loss_function: ``"l2"``, ``"smooth_l1"`` (Huber) or ``"l1"``.
        double_dqn: pick the next action with the online network (van Hasselt et al. 2016).
    """

    def __init__(
        self,
        value_network,
        gamma: float = 0.9,
        loss_function: str = "smooth_l1",
        double_dqn: bool = False,
    ) -> None:
        super().__init__(value_network, loss_function=loss_function, delay_value=True,
                         double_dqn=double_dqn, action_space="categorical")  # fmt: skip
        self.discount = float(gamma)

    def make_value_estimator(self, value_type: ValueEstimators = None, **hyperparams):
        return super().make_value_estimator(value_type, **{"gamma": self.discount, **hyperparams})
