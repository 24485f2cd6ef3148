"""Task-conditioned critics (paper §3 "decoupled actor-critic", §4.4 ablation).

A critic reads ``observation`` and ``task`` from the tensordict and writes ``state_value``, so
TorchRL's value estimators (GAE, TD(lambda)) use it unchanged, ``next`` states included.

Variants:
    ``task+state``: one linear function of the state features per task (default);
    ``state``: one linear function of the state shared by all tasks;
    ``task``: one scalar per task;
    ``none``: a single scalar.
"""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule
from torch import nn

from torchrl_sketch.sparse import nonzero_features

__all__ = ["CRITICS", "TaskCritic", "make_critic"]

CRITICS = ("task+state", "state", "task", "none")


class _SparseDot(torch.autograd.Function):
    """``out[r] = sum_e weight[index[e]] * values[e]`` over the entries ``e`` of row ``r``.

    Both directions are one ``index_add_`` over the non-zeros (``embedding_bag``'s backward
    sorts them, which costs ten times more for a one-column weight).
    """

    @staticmethod
    def forward(ctx, weight, index, rows, values, n):
        ctx.save_for_backward(index, rows, values)
        ctx.size = weight.shape[0]
        return weight.new_zeros(n).index_add_(0, rows, weight.index_select(0, index) * values)

    @staticmethod
    def backward(ctx, grad):
        index, rows, values = ctx.saved_tensors
        grad_weight = grad.new_zeros(ctx.size).index_add_(
            0, index, grad.index_select(0, rows) * values
        )
        return grad_weight, None, None, None, None


class TaskCritic(nn.Module):
    """Value ``c_tau(s)`` of the chosen variant, ``(N, 1)`` from ``(N, in_dim)`` and ``(N,)``.

    ``sparse=True`` computes the same linear function from the non-zero features only (an
    ``embedding_bag``), which is much cheaper on the crafting world's mostly-zero features.
    """

    def __init__(self, variant: str, in_dim: int, n_tasks: int, sparse: bool = False) -> None:
        super().__init__()
        if variant not in CRITICS:
            raise ValueError(f"critic variant {variant!r} unknown; expected one of {list(CRITICS)}")
        self.variant, self.in_dim, self.n_tasks = variant, in_dim, n_tasks
        self.sparse = bool(sparse)
        rows = n_tasks if variant in ("task+state", "task") else 1
        cols = in_dim if variant in ("task+state", "state") else 0
        self.weight = nn.Parameter(torch.zeros(rows, cols))
        self.bias = nn.Parameter(torch.zeros(rows))

    def forward(self, observation: torch.Tensor, task: torch.Tensor) -> torch.Tensor:
        batch = observation.shape[:-1]
        x = observation if observation.ndim == 2 else observation.reshape(-1, observation.shape[-1])
        t = task.reshape(-1).long()
        if self.sparse and self.variant in ("task+state", "state") and x.shape[0]:
            # the same linear function from the non-zero features only (they are few)
            f = nonzero_features(x)
            w = t[f.rows] * self.in_dim + f.cols if self.variant == "task+state" else f.cols
            values = _SparseDot.apply(self.weight.view(-1), w, f.rows, f.values, x.shape[0])
            values = values + self.bias[t if self.variant == "task+state" else 0]
            return values.reshape(*batch, 1)
        x = x.float()
        if self.variant == "task+state":  # all tasks at once (one matmul), then the row's own
            values = torch.addmm(self.bias, x, self.weight.t()).gather(1, t[:, None]).squeeze(1)
        elif self.variant == "state":
            values = x @ self.weight[0] + self.bias[0]
        elif self.variant == "task":
            values = self.bias[t]
        else:
            values = self.bias[0].expand(x.shape[0])
        return values.reshape(*batch, 1)


def make_critic(
    variant: str,
    in_dim: int,
    n_tasks: int,
    in_keys: tuple[str, str] = ("observation", "task"),
    out_key: str = "state_value",
    sparse: bool = False,
) -> TensorDictModule:
    """The task critic as a TensorDictModule reading ``in_keys`` and writing ``out_key``.

    Examples:
        >>> critic = make_critic("task+state", in_dim=1024, n_tasks=10)
        >>> critic.in_keys, critic.out_keys
        (['observation', 'task'], ['state_value'])
    """
    return TensorDictModule(
        TaskCritic(variant, in_dim, n_tasks, sparse=sparse),
        in_keys=list(in_keys),
        out_keys=[out_key],
    )
