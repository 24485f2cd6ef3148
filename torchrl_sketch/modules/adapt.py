"""Adaptation to a task without a sketch (arXiv 1611.01796, §4.5): a high-level policy over
learned subpolicies.

The high-level policy picks which subpolicy runs next, or to end the episode (``END``, the
last of its ``n_symbols + 1`` actions), from the state and the task; the chosen subpolicy then
acts until it STOPs (or the subtask cap forces a STOP), and the high-level policy picks again.
The sketch layer runs each task over a row of free slots (each STOP moves to the next one), so
its ``sketch_step`` tells the actor where a subtask ended; the choice in force is agent state
that the layer carries (``carry={"choice": -1, "choice_step": -1}``). After ``END`` the actor
STOPs at every step, passing the remaining slots, which ends the episode.

- :class:`HighLevelPolicy`: logits over the subpolicies and ``END`` (a TensorDictModule over
  the symbol action space, trainable by any TorchRL pipeline);
- :class:`AdaptationActor`: both levels, step by step.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import (
    InteractionType,
    TensorDictModule,
    TensorDictModuleBase,
    interaction_type,
)
from torch.distributions import Categorical

from torchrl_sketch.modules.joint import JointNet
from torchrl_sketch.modules.options import TaskEncoding
from torchrl_sketch.modules.policy import SketchPolicy, SubpolicyStack
from torchrl_sketch.modules.sparse import feature_keys

__all__ = ["HighLevelPolicy", "AdaptationActor"]


class HighLevelPolicy(TensorDictModule):
    """Logits over ``n_symbols`` subpolicies and ``END`` from the features and the task.

    Args:
        n_symbols, n_tasks, in_dim: subpolicies, tasks and state features.
        hidden: hidden units (the subpolicies' architecture: in -> hidden ReLU -> out).
        first_layer: ``"dense"`` or ``"sparse"`` (the world's non-zero features).
        end_bias: initial bias of the ``END`` logit.

    Examples:
        >>> from torchrl_sketch import SketchEnv
        >>> from torchrl_sketch.envs import CraftEnv
        >>> env = SketchEnv(CraftEnv(batch_size=[4]))
        >>> high = HighLevelPolicy(env.n_symbols, len(env.task_names), 1024)
        >>> high(env.reset())["high_logits"].shape
        torch.Size([4, 9])
    """

    def __init__(
        self,
        n_symbols: int,
        n_tasks: int,
        in_dim: int,
        hidden: int = 128,
        first_layer: str = "dense",
        end_bias: float = -3.0,
    ) -> None:
        enc = TaskEncoding(n_tasks)
        stack = SubpolicyStack(1, in_dim + enc.dim, n_symbols + 1, hidden, end_bias, first_layer)
        sparse = first_layer == "sparse"
        net = JointNet(stack, enc, in_dim, sparse=sparse)
        super().__init__(net, in_keys=[*feature_keys(sparse), "task"], out_keys=["high_logits"])
        self.n_symbols = int(n_symbols)

    @property
    def stack(self) -> SubpolicyStack:
        return self.module.stack

    def logits(self, td: TensorDictBase) -> torch.Tensor:
        """``td``'s high-level logits, flattened to ``(N, n_symbols + 1)``."""
        return self.module(*(td.get(k) for k in self.in_keys)).reshape(-1, self.n_symbols + 1)


class AdaptationActor(TensorDictModuleBase):
    """A high-level policy choosing among a :class:`~torchrl_sketch.modules.SketchPolicy`'s
    subpolicies at each STOP, the chosen subpolicy acting in between.

    Reads the features, ``task``, ``sketch_step`` and the carried ``choice`` (-1: none yet)
    and ``choice_step`` (the ``sketch_step`` at which it was made); writes ``choice``,
    ``choice_step``, ``decided`` (a new choice was made at this step), ``action`` (the
    subpolicy's, or STOP after ``END``), ``high_log_prob`` and ``action_log_prob``. Under a
    deterministic exploration type both levels take their likeliest action.

    Args:
        high: the :class:`HighLevelPolicy`.
        low: the subpolicies (a :class:`SketchPolicy`; the world's symbols, STOP last).
    """

    def __init__(self, high: HighLevelPolicy, low: SketchPolicy) -> None:
        super().__init__()
        if high.n_symbols != low.stack.n_symbols:
            raise ValueError(
                f"the high-level policy picks among {high.n_symbols} subpolicies, the "
                f"subpolicy stack has {low.stack.n_symbols}"
            )
        self.high, self.low = high, low
        self.feature_keys = [k for k in low.in_keys if k != "symbol"]
        self.in_keys = list(dict.fromkeys([*self.feature_keys, *high.in_keys, "sketch_step",
                                           "choice", "choice_step"]))  # fmt: skip
        self.out_keys = ["choice", "choice_step", "decided", "action", "high_log_prob",
                         "action_log_prob"]  # fmt: skip

    @property
    def end(self) -> int:
        """The ``END`` action's index."""
        return self.high.n_symbols

    def low_logits(self, td: TensorDictBase, choice: torch.Tensor) -> torch.Tensor:
        """The subpolicy logits of ``choice`` per row (a choice of ``END`` reads subpolicy 0;
        its rows STOP whatever these say)."""
        feats = [td.get(k).reshape(-1, td.get(k).shape[-1]) for k in self.feature_keys]
        return self.low.stack(*feats, choice.reshape(-1).clamp_max(self.end - 1))

    @torch.no_grad()
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        batch = tensordict.get("choice").shape
        prev = tensordict.get("choice").reshape(-1).long()
        prev_step = tensordict.get("choice_step").reshape(-1).long()
        step = tensordict.get("sketch_step").reshape(-1).long()
        decide = (prev < 0) | (step != prev_step)
        greedy = interaction_type() not in (None, InteractionType.RANDOM)
        high = Categorical(logits=self.high.logits(tensordict))
        pick = high.probs.argmax(-1) if greedy else high.sample()
        choice = torch.where(decide, pick, prev)
        low = Categorical(logits=self.low_logits(tensordict, choice))
        action = low.probs.argmax(-1) if greedy else low.sample()
        stop = low.logits.shape[-1] - 1
        ended = choice == self.end
        action = torch.where(ended, torch.full_like(action, stop), action)
        tensordict.set("choice", choice.reshape(batch))
        tensordict.set("choice_step", torch.where(decide, step, prev_step).reshape(batch))
        tensordict.set("decided", decide.reshape(batch))
        tensordict.set("action", action.reshape(batch))
        high_lp = torch.where(
            decide, high.log_prob(choice), torch.zeros_like(prev, dtype=torch.float)
        )
        tensordict.set("high_log_prob", high_lp.reshape(batch))
        low_lp = torch.where(ended, torch.zeros_like(high_lp), low.log_prob(action))
        tensordict.set("action_log_prob", low_lp.reshape(batch))
        return tensordict
