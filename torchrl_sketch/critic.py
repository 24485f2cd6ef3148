"""Task-conditioned critics (paper §3 "decoupled actor-critic", §4.4 ablation).

A critic reads ``observation`` and ``task`` from the tensordict and writes ``state_value``, so
TorchRL's value estimators (GAE, TD(lambda)) use it unchanged, ``next`` states included.

Variants:
    ``task+state``: one linear function of the state features per task (default);
    ``state``: one linear function of the state shared by all tasks;
    ``task``: one scalar per task;
    ``none``: a single scalar.

``n_steps > 1`` (beyond the paper) gives each of those functions one copy per sketch position:
the critic also reads ``sketch_step``, so a task's value can differ between subtasks. The
crafting world's inventory hints at the position; the maze's 12 sensors do not.
"""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule
from torch import nn

from torchrl_sketch.config import cfg_get
from torchrl_sketch.sparse import nonzero_features

__all__ = ["CRITICS", "TaskCritic", "critic_steps", "make_critic", "value_group"]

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


def value_group(
    task: torch.Tensor, sketch_step: torch.Tensor | None, per_task: bool, n_steps: int
) -> torch.Tensor:
    """Index of each sample's own value function, ``(N,)`` long: its task (or 0 for a critic
    shared by all tasks), then its sketch position when there are ``n_steps > 1`` copies
    (positions at or past ``n_steps`` share the last one)."""
    t = task.reshape(-1).long()
    g = t if per_task else torch.zeros_like(t)
    if n_steps > 1:
        if sketch_step is None:
            raise ValueError(f"a critic with n_steps={n_steps} needs the sketch_step")
        g = g * n_steps + sketch_step.reshape(-1).long().clamp_max(n_steps - 1)
    return g


class TaskCritic(nn.Module):
    """Value ``c_tau(s)`` of the chosen variant, ``(N, 1)`` from ``(N, in_dim)`` and ``(N,)``.

    ``sparse=True`` computes the same linear function from the non-zero features only (an
    ``embedding_bag``), which is much cheaper on the crafting world's mostly-zero features.
    ``n_steps > 1``: one function per (task, sketch position); ``forward`` then takes the
    ``sketch_step`` too (positions at or past ``n_steps`` share the last copy).
    """

    def __init__(
        self, variant: str, in_dim: int, n_tasks: int, sparse: bool = False, n_steps: int = 1
    ) -> None:
        super().__init__()
        if variant not in CRITICS:
            raise ValueError(f"critic variant {variant!r} unknown; expected one of {list(CRITICS)}")
        if int(n_steps) < 1:
            raise ValueError(f"critic n_steps={n_steps}: expected >= 1 (1: not per sketch step)")
        self.variant, self.in_dim, self.n_tasks = variant, in_dim, n_tasks
        self.sparse, self.n_steps = bool(sparse), int(n_steps)
        self.per_task = variant in ("task+state", "task")
        self.reads_state = variant in ("task+state", "state")
        rows = (n_tasks if self.per_task else 1) * self.n_steps
        self.weight = nn.Parameter(torch.zeros(rows, in_dim if self.reads_state else 0))
        self.bias = nn.Parameter(torch.zeros(rows))

    def value_rows(self) -> list[str]:
        """Names of the parameters with one row per value function (:func:`value_group`)."""
        return ["weight", "bias"]

    def forward(
        self, observation: torch.Tensor, task: torch.Tensor, sketch_step: torch.Tensor | None = None
    ) -> torch.Tensor:
        batch = observation.shape[:-1]
        x = observation if observation.ndim == 2 else observation.reshape(-1, observation.shape[-1])
        g = value_group(task, sketch_step, self.per_task, self.n_steps)
        if not self.reads_state:
            return self.bias[g].reshape(*batch, 1)
        if self.sparse and x.shape[0]:
            # the same linear function from the non-zero features only (they are few)
            f = nonzero_features(x)
            w = g[f.rows] * self.in_dim + f.cols
            values = _SparseDot.apply(self.weight.view(-1), w, f.rows, f.values, x.shape[0])
            return (values + self.bias[g]).reshape(*batch, 1)
        x = x.float()
        if self.weight.shape[0] == 1:
            values = x @ self.weight[0] + self.bias[0]
        else:  # every function at once (one matmul), then the row's own
            values = torch.addmm(self.bias, x, self.weight.t()).gather(1, g[:, None]).squeeze(1)
        return values.reshape(*batch, 1)


def make_critic(
    variant: str,
    in_dim: int,
    n_tasks: int,
    in_keys: tuple[str, ...] = ("observation", "task"),
    out_key: str = "state_value",
    sparse: bool = False,
    n_steps: int = 1,
) -> TensorDictModule:
    """The task critic as a TensorDictModule reading ``in_keys`` and writing ``out_key``.

    With ``n_steps > 1`` (a function per sketch position) it reads ``"sketch_step"`` as well,
    unless ``in_keys`` already names three keys.

    Examples:
        >>> critic = make_critic("task+state", in_dim=1024, n_tasks=10)
        >>> critic.in_keys, critic.out_keys
        (['observation', 'task'], ['state_value'])
    """
    keys = list(in_keys)
    if n_steps > 1 and len(keys) == 2:
        keys.append("sketch_step")
    return TensorDictModule(
        TaskCritic(variant, in_dim, n_tasks, sparse=sparse, n_steps=n_steps),
        in_keys=keys,
        out_keys=[out_key],
    )


def critic_steps(cfg, env) -> int:
    """Copies per task that the config's critic keeps: ``env.max_sketch_len`` when
    ``agent.critic_per_step`` is true (one value function per sketch position), else 1."""
    per_step = cfg_get(cfg, "agent.critic_per_step", False)
    if not isinstance(per_step, bool):
        raise ValueError(f"agent.critic_per_step={per_step!r}: expected true or false")
    return int(env.max_sketch_len) if per_step else 1
