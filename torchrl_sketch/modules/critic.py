"""Task-conditioned critics (arXiv 1611.01796, §3 "decoupled actor-critic", §4.4 ablation).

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

:class:`TaskMLPCritic` is the same family with a hidden layer (beyond the paper): the ant's
value is far from linear in its state, and an MLP per (task, sketch position) is the stronger
critic of the improved recipe on the discrete worlds too.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict.nn import TensorDictModule
from torch import nn

from torchrl_sketch.modules.fastops import Tanh
from torchrl_sketch.modules.norm import RunningNorm
from torchrl_sketch.modules.sparse import embedding_sum, feature_keys, sparse_dot

__all__ = [
    "CRITICS",
    "TaskCritic",
    "TaskMLPCritic",
    "make_critic",
    "make_mlp_critic",
    "value_group",
]

CRITICS = ("task+state", "state", "task", "none")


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

    ``sparse=True`` computes the same linear function from the non-zero features the world
    emits (``forward(observation_index, observation_value, task[, sketch_step])``), which is
    much cheaper on the crafting world's mostly-zero features.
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

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        features, (task, *step) = _split(inputs, self.sparse)
        sketch_step = step[0] if step else None
        batch = features[0].shape[:-1]
        g = value_group(task, sketch_step, self.per_task, self.n_steps)
        if not self.reads_state:
            return self.bias[g].reshape(*batch, 1)
        if self.sparse:
            index, value = features
            values = sparse_dot(index, value, self.weight.view(-1), g * self.in_dim)
            return (values + self.bias[g]).reshape(*batch, 1)
        x = features[0].reshape(-1, features[0].shape[-1]).float()
        if self.weight.shape[0] == 1:
            values = x @ self.weight[0] + self.bias[0]
        else:  # every function at once (one matmul), then the row's own
            values = torch.addmm(self.bias, x, self.weight.t()).gather(1, g[:, None]).squeeze(1)
        return values.reshape(*batch, 1)


def _split(inputs: tuple, sparse: bool) -> tuple[tuple, tuple]:
    """The feature inputs (the observation, or its index and value) and the rest."""
    k = 2 if sparse else 1
    if len(inputs) < k + 1:
        raise ValueError(
            f"a {'sparse' if sparse else 'dense'} critic reads {feature_keys(sparse)} and the "
            f"task, got {len(inputs)} inputs"
        )
    return inputs[:k], inputs[k:]


def make_critic(
    variant: str,
    in_dim: int,
    n_tasks: int,
    in_keys: Sequence[str] | None = None,
    out_key: str = "state_value",
    sparse: bool = False,
    n_steps: int = 1,
) -> TensorDictModule:
    """The task critic as a TensorDictModule reading ``in_keys`` and writing ``out_key``.

    ``in_keys`` defaults to the feature keys (``observation``, or with ``sparse`` the world's
    ``observation_index`` and ``observation_value``), ``task`` and, with ``n_steps > 1`` (a
    function per sketch position), ``sketch_step``.

    Examples:
        >>> critic = make_critic("task+state", in_dim=1024, n_tasks=10)
        >>> critic.in_keys, critic.out_keys
        (['observation', 'task'], ['state_value'])
    """
    keys = list(in_keys) if in_keys is not None else _critic_keys(sparse, n_steps)
    return TensorDictModule(
        TaskCritic(variant, in_dim, n_tasks, sparse=sparse, n_steps=n_steps),
        in_keys=keys,
        out_keys=[out_key],
    )


def _critic_keys(sparse: bool, n_steps: int) -> list[str]:
    return [*feature_keys(sparse), "task"] + (["sketch_step"] if n_steps > 1 else [])


class TaskMLPCritic(nn.Module):
    """``c_tau(s)``: an MLP over the (standardized) state with one output per task (paper §3's
    task-conditioned critic, with a hidden layer: the ant's value is far from linear).

    ``variant="state"`` has one output shared by every task. ``n_steps > 1``: one output per
    (task, sketch position), and ``forward`` takes the ``sketch_step`` too. ``(N, 1)`` from
    ``(N, in_dim)`` and ``(N,)``. ``sparse=True`` computes the first layer from the non-zero
    features the world emits (an ``embedding_bag``, as the subpolicies' sparse first layer: the
    crafting world's wide one-hot features); it takes no observation standardization.
    """

    def __init__(
        self,
        in_dim: int,
        n_tasks: int,
        hidden: int | Sequence[int] = (64, 64),
        variant: str = "task+state",
        norm: RunningNorm | None = None,
        n_steps: int = 1,
        sparse: bool = False,
    ) -> None:
        super().__init__()
        if variant not in ("task+state", "state"):
            raise ValueError(
                f"MLP critic variant {variant!r} unknown; expected 'task+state' or 'state' "
                "(the 'task' and 'none' critics ignore the state: use the linear critic)"
            )
        hidden = [int(hidden)] if isinstance(hidden, int) else [int(h) for h in hidden]
        if int(n_steps) < 1:
            raise ValueError(f"critic n_steps={n_steps}: expected >= 1 (1: not per sketch step)")
        self.variant, self.n_tasks, self.n_steps = variant, n_tasks, int(n_steps)
        self.norm = RunningNorm(in_dim) if norm is None else norm
        layers: list[nn.Module] = []
        for a, b in zip([in_dim, *hidden[:-1]], hidden):
            layers += [nn.Linear(a, b), Tanh()]  # faster than nn.Tanh on the CPU (fastops)
        outputs = (n_tasks if variant == "task+state" else 1) * self.n_steps
        layers.append(nn.Linear(hidden[-1], outputs))
        self.sparse = bool(sparse)
        if self.sparse:  # the first Linear as a (features, hidden) table for embedding_bag
            if self.norm.enabled:
                raise ValueError("a sparse MLP critic reads the raw features: pass a disabled norm")
            first = layers.pop(0)
            self.first_weight = nn.Parameter(first.weight.detach().t().contiguous())
            self.first_bias = nn.Parameter(first.bias.detach().clone())
        self.net = nn.Sequential(*layers)
        self.per_task = variant == "task+state"

    def value_rows(self) -> list[str]:
        """Names of the parameters with one row per value function (the output layer's)."""
        last = len(self.net) - 1
        return [f"net.{last}.weight", f"net.{last}.bias"]

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        features, (task, *step) = _split(inputs, self.sparse)
        sketch_step = step[0] if step else None
        batch = features[0].shape[:-1]
        if self.sparse:
            pre = embedding_sum(*features, self.first_weight, None)
            out = self.net(pre + self.first_bias)
        else:
            out = self.net(self.norm(features[0].reshape(-1, features[0].shape[-1])))
        g = value_group(task, sketch_step, self.per_task, self.n_steps)
        if out.shape[1] > 1:
            out = out.gather(1, g[:, None])
        return out.reshape(*batch, 1)


def make_mlp_critic(
    in_dim: int,
    n_tasks: int,
    hidden: int | Sequence[int],
    variant: str = "task+state",
    norm: RunningNorm | None = None,
    n_steps: int = 1,
    sparse: bool = False,
) -> TensorDictModule:
    """:class:`TaskMLPCritic` as a TensorDictModule reading the feature keys (as
    :func:`make_critic`), ``task`` (and ``sketch_step`` when ``n_steps > 1``) and writing
    ``state_value``."""
    return TensorDictModule(
        TaskMLPCritic(in_dim, n_tasks, hidden, variant, norm, n_steps, sparse=sparse),
        in_keys=_critic_keys(sparse, n_steps),
        out_keys=["state_value"],
    )
