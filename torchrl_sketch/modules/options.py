"""The option-critic baseline's modules (Bacon, Harb & Precup 2017; arXiv 1611.01796, §4.3 (a)).

``K`` options, each an intra-option policy ``pi_w(a | s)`` and a termination function
``beta_w(s)``, and option values ``Q_Omega(s, w | task)`` behind an epsilon-greedy policy over
options. The options read the state only; the option values also read the task identity, never
the sketch. The option in force is agent state: the actor reads it as ``"option"`` (-1 at an
episode's start), and writes the option it runs (``"option"``), the one before
(``"option_prev"``) and whether a termination fired (``"option_terminated"``); the sketch layer
carries ``"option"`` to the next step (``SketchEnv(carry={"option": -1})``).

- :class:`TaskEncoding`: the task as a one-hot, for the option values;
- :class:`OptionValues`: the critic, writes ``option_values`` ``(..., K)``;
- :class:`OptionPolicy`: the intra-option policies (discrete logits over the world's actions,
  or clipped Gaussian torques) and the terminations;
- :class:`OptionCriticActor`: runs them step by step (terminate, pick, act).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDictBase
from tensordict.nn import (
    InteractionType,
    TensorDictModule,
    TensorDictModuleBase,
    interaction_type,
)
from torch import nn
from torch.distributions import Categorical

from torchrl_sketch.modules.gaussian import ClippedNormalStop, ContinuousSubpolicyStack
from torchrl_sketch.modules.joint import JointNet
from torchrl_sketch.modules.norm import RunningNorm
from torchrl_sketch.modules.policy import SubpolicyStack, draw_categorical
from torchrl_sketch.modules.sparse import feature_keys

__all__ = ["TaskEncoding", "OptionValues", "OptionPolicy", "OptionCriticActor"]

_NEVER_STOP = -30.0  # the continuous policies' STOP logit: options end by termination only


class TaskEncoding(nn.Module):
    """The task index as a one-hot of ``n_tasks`` features (the encoding of a
    :class:`~torchrl_sketch.modules.joint.JointNet`)."""

    n_inputs = 1

    def __init__(self, n_tasks: int) -> None:
        super().__init__()
        if n_tasks < 1:
            raise ValueError(f"n_tasks={n_tasks}: expected at least one task")
        self.n_tasks = self.dim = int(n_tasks)

    def index(self, task: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        task = task.reshape(-1, 1).long()
        if task.numel() and (task.min() < 0 or task.max() >= self.n_tasks):
            raise ValueError(f"task indices must lie in 0..{self.n_tasks - 1}")
        return task, torch.ones(task.shape, device=task.device)


class OptionValues(TensorDictModule):
    """``Q_Omega(s, . | task)``: one value per option, from the features and the task.

    Args:
        n_options, n_tasks, in_dim: options, tasks and state features.
        hidden: hidden units.
        first_layer: ``"dense"`` or ``"sparse"`` (the world's non-zero features).
        norm: running statistics standardizing dense features first (continuous worlds).
    """

    def __init__(
        self,
        n_options: int,
        n_tasks: int,
        in_dim: int,
        hidden: int = 128,
        first_layer: str = "dense",
        norm: RunningNorm | None = None,
    ) -> None:
        enc = TaskEncoding(n_tasks)
        stack = SubpolicyStack(1, in_dim + enc.dim, n_options, hidden, None, first_layer)
        sparse = first_layer == "sparse"
        net = JointNet(stack, enc, in_dim, sparse=sparse, norm=norm)
        super().__init__(net, in_keys=[*feature_keys(sparse), "task"], out_keys=["option_values"])
        self.n_options = int(n_options)

    def values(self, td: TensorDictBase) -> torch.Tensor:
        """The option values of ``td``'s rows, flattened to ``(N, K)``."""
        return self.module(*(td.get(k) for k in self.in_keys)).reshape(-1, self.n_options)


class OptionPolicy(nn.Module):
    """The ``K`` intra-option policies and termination functions.

    Args:
        n_options: ``K``.
        in_dim: state features.
        n_actions: the world's discrete actions (no STOP), or ``None`` for a continuous world
            (then ``action_dim`` torques in ``[low, high]``).
        hidden: hidden units of the intra-option policies (an int; a list for continuous).
        termination_hidden: hidden units of the termination network.
        first_layer: ``"dense"`` or ``"sparse"`` (discrete worlds).
        action_dim, low, high, log_std_init, min_std, activation, norm: the continuous
            policies (as :class:`~torchrl_sketch.modules.gaussian.ContinuousSubpolicyStack`).
    """

    def __init__(
        self,
        n_options: int,
        in_dim: int,
        n_actions: int | None,
        hidden: int | Sequence[int] = 128,
        termination_hidden: int = 64,
        first_layer: str = "dense",
        action_dim: int | None = None,
        low: float = -1.0,
        high: float = 1.0,
        log_std_init: float = -0.5,
        min_std: float = 0.0,
        activation: str = "tanh",
        norm: RunningNorm | None = None,
    ) -> None:
        super().__init__()
        if n_options < 1:
            raise ValueError(f"n_options={n_options}: expected at least one option")
        self.n_options, self.in_dim = int(n_options), int(in_dim)
        self.continuous = n_actions is None
        self.sparse = first_layer == "sparse"
        if self.continuous:
            if action_dim is None or self.sparse:
                raise ValueError("continuous options need action_dim and a dense first layer")
            self.intra = ContinuousSubpolicyStack(
                n_options, in_dim, action_dim, hidden=hidden, stop_bias=_NEVER_STOP,
                log_std_init=log_std_init, activation=activation, min_std=min_std,
            )  # fmt: skip
            self.norm = RunningNorm(in_dim) if norm is None else norm
        else:
            if not isinstance(hidden, int):
                raise ValueError(f"hidden={hidden!r}: the discrete options take an int")
            self.intra = SubpolicyStack(n_options, in_dim, n_actions, hidden, None, first_layer)
            self.norm = None
        self.termination = SubpolicyStack(1, in_dim, n_options, termination_hidden, None,
                                          first_layer)  # fmt: skip
        self.low, self.high = float(low), float(high)
        self.feature_keys = list(feature_keys(self.sparse))

    def features(self, td: TensorDictBase) -> tuple[torch.Tensor, ...]:
        """``td``'s features, flattened to rows (standardized for a continuous world)."""
        feats = [td.get(k) for k in self.feature_keys]
        feats = [f.reshape(-1, f.shape[-1]) for f in feats]
        if self.norm is not None:
            feats = [self.norm(feats[0].float())]
        return tuple(feats)

    def termination_probs(self, feats: tuple[torch.Tensor, ...]) -> torch.Tensor:
        """``beta_w(s)`` for every option, ``(N, K)``."""
        zeros = torch.zeros(feats[0].shape[0], dtype=torch.long, device=feats[0].device)
        return torch.sigmoid(self.termination(*feats, zeros))

    def dist(self, feats: tuple[torch.Tensor, ...], option: torch.Tensor):
        """The action distribution of each row's ``option``: a Categorical over the world's
        actions, or a :class:`ClippedNormalStop` whose STOP is never taken."""
        option = option.reshape(-1).long()
        if not self.continuous:
            return Categorical(logits=self.intra(*feats, option))
        loc, scale, _ = self.intra(feats[0], option)
        never = torch.tensor([0.0, _NEVER_STOP], device=loc.device).expand(loc.shape[0], 2)
        return ClippedNormalStop(loc, scale, never, self.low, self.high)


class OptionCriticActor(TensorDictModuleBase):
    """One step of the option-critic agent: where the option in force terminates (or none is),
    pick one epsilon-greedily from ``Q_Omega``; then act with its intra-option policy.

    Writes ``option``, ``option_prev``, ``option_terminated``, ``action`` (and ``stop`` = 0
    in a continuous world) and ``action_log_prob``. Under a deterministic exploration type
    it terminates where ``beta > 0.5``, picks the best option and takes the likeliest action.

    Args:
        policy: the :class:`OptionPolicy`.
        values: the :class:`OptionValues` (held, not owned: the trainer trains it as the
            critic).
        eps: the policy over options' exploration rate.
    """

    def __init__(self, policy: OptionPolicy, values: OptionValues, eps: float = 0.1) -> None:
        super().__init__()
        if not 0.0 <= eps <= 1.0:
            raise ValueError(f"eps={eps}: the option exploration rate must lie in [0, 1]")
        self.policy, self.eps = policy, float(eps)
        self._values = (values,)  # not a submodule: its parameters are the critic's
        # several runs' actors in one (trainer/population.py): equal blocks of rows, block r
        # through run r's networks (the stacks' symbol r, or r * n_options + option)
        self.runs = 1
        self.in_keys = list(dict.fromkeys([*policy.feature_keys, *values.in_keys, "option"]))
        self.out_keys = ["option", "option_prev", "option_terminated", "action",
                         "action_log_prob"] + (["stop"] if policy.continuous else [])  # fmt: skip

    @property
    def values(self) -> OptionValues:
        return self._values[0]

    def _lean(self) -> bool:
        """Whether :meth:`_lean_parts` applies: discrete options and option values over the
        world's non-zero features, with the task as the values' encoding."""
        net = self.values.module
        return (not self.policy.continuous and self.policy.sparse and net.sparse
                and isinstance(net.encoding, TaskEncoding))  # fmt: skip

    def _lean_parts(self, feats, task: torch.Tensor, run: torch.Tensor | None = None,
                    terminations: bool = True):  # fmt: skip
        """``beta_w(s)`` of every option and ``Q_Omega(s, . | task)``, ``(N, K)`` each, as
        :meth:`OptionPolicy.termination_probs` and :meth:`OptionValues.values` compute them,
        bit for bit, without the general modules' checks and reshapes (a collection step of
        100 worlds is mostly per-call overhead). The task's one-hot entry, which the general
        path appends after each row's last non-zero, is the last term of the same sum: its
        weight row added after the kernel's sum of the features. ``run``: each row's run in
        a fused actor (:attr:`runs` > 1), else None; without ``terminations``, ``beta`` is
        None (not computed)."""
        net = self.values.module
        beta = (torch.sigmoid(self.policy.termination.sparse_logits(*feats, run))
                if terminations else None)  # fmt: skip
        task = task.reshape(-1).long()
        if task.numel() and (task.min() < 0 or task.max() >= net.encoding.n_tasks):
            raise ValueError(f"task indices must lie in 0..{net.encoding.n_tasks - 1}")
        w1 = net.stack.w1
        extra = w1[0][net.in_dim + task] if run is None else w1[run, net.in_dim + task]
        q = net.stack.sparse_logits(*feats, run, extra=extra)
        return beta, q

    def _dense_lean(self) -> bool:
        """Whether :meth:`_dense_parts` applies: discrete options and option values over dense
        features (no running statistics), with the task as the values' encoding."""
        net = self.values.module
        return (not self.policy.continuous and not self.policy.sparse and not net.sparse
                and net.norm is None and isinstance(net.encoding, TaskEncoding))  # fmt: skip

    def _dense_parts(self, x: torch.Tensor, task: torch.Tensor, terminations: bool = True,
                     blocks: int = 1):  # fmt: skip
        """:meth:`_lean_parts` for dense features ``x`` ``(N, in_dim)``: the one-symbol
        stacks' MLPs called straight, the same products on the same rows as the general
        modules' (their checks and their grouping of rows by symbol left out); with
        ``blocks`` R > 1 (a fused actor), block r of the rows through run r's stacks."""
        net, term = self.values.module, self.policy.termination
        index, value = net.encoding.index(task)
        one_hot = x.new_zeros(x.shape[0], net.encoding.dim).scatter_add_(1, index, value)
        xv = torch.cat([x, one_hot], 1)
        if blocks == 1:
            beta = torch.sigmoid(term.dense_mlp(x, 0)) if terminations else None
            return beta, net.stack.dense_mlp(xv, 0)
        beta = torch.sigmoid(term.dense_routed(x, None, blocks)) if terminations else None
        return beta, net.stack.dense_routed(xv, None, blocks)

    def step_parts(self, td: TensorDictBase, terminations: bool = True):
        """``beta_w(s)`` of every option (None without ``terminations``) and ``Q_Omega(s, . |
        task)`` of ``td``'s rows, ``(N, K)`` each: through the lean paths where they apply
        (the same bits as the general modules), else the general modules."""
        policy = self.policy
        feats = policy.features(td)
        if self._lean():
            return self._lean_parts(feats, td.get("task"), terminations=terminations)
        if self._dense_lean():
            return self._dense_parts(feats[0].float(), td.get("task"), terminations)
        beta = policy.termination_probs(feats) if terminations else None
        return beta, self.values.values(td)

    def _run_of_rows(self, n: int) -> torch.Tensor | None:
        if self.runs == 1:
            return None
        if n % self.runs:
            raise ValueError(
                f"a fused actor of {self.runs} runs got {n} rows: expected equal blocks, one "
                "per run"
            )
        return torch.arange(n, device=self.policy.termination.w1.device) // (n // self.runs)

    def get_dist(self, tensordict: TensorDictBase):
        """The action distribution of the rows' ``option`` entries (the options they ran)."""
        return self.policy.dist(self.policy.features(tensordict), tensordict.get("option"))

    @torch.no_grad()
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        policy = self.policy
        feats = policy.features(tensordict)
        batch = tensordict.get("option").shape
        prev = tensordict.get("option").reshape(-1).long()
        n, k = prev.shape[0], policy.n_options
        lean = self._lean()
        dense = not lean and self._dense_lean()
        run = self._run_of_rows(n)
        if run is not None and not (lean or dense):
            raise ValueError(
                "a fused option-critic actor needs a lean path (discrete options, option values "
                "given the task)"
            )
        if lean:
            beta_all, q = self._lean_parts(feats, tensordict.get("task"), run)
        elif dense:
            x = feats[0].float()
            beta_all, q = self._dense_parts(x, tensordict.get("task"), blocks=self.runs)
        else:
            beta_all, q = policy.termination_probs(feats), None
        beta = beta_all.gather(1, prev.clamp_min(0)[:, None]).squeeze(1)
        greedy = interaction_type() not in (None, InteractionType.RANDOM)
        fire = beta > 0.5 if greedy else torch.rand(n, device=beta.device) < beta
        terminate = (prev < 0) | fire
        best = (self.values.values(tensordict) if q is None else q).argmax(-1)
        if not greedy and self.eps > 0:
            explore = torch.rand(n, device=best.device) < self.eps
            best = torch.where(explore, torch.randint(k, (n,), device=best.device), best)
        option = torch.where(terminate, best, prev)
        if policy.continuous:
            dist = policy.dist(feats, option)
            action, _ = dist.mode if greedy else dist.sample()
            stop = torch.zeros(n, dtype=torch.long, device=action.device)
            tensordict.set("stop", stop.reshape(batch))
            log_prob = dist.log_prob(action, stop)
            action = action.reshape(*batch, -1)
        else:  # the likeliest action, or one drawn by inverse CDF (draw_categorical)
            sym = option if run is None else option + run * k
            if lean:  # the routed intra-option policy without its module's checks
                logits = policy.intra.sparse_logits(*feats, sym)
            elif dense:  # every option of the row's run in one product, then the row's own
                logits = policy.intra.dense_routed(x, sym, self.runs)
            else:
                logits = policy.intra(*feats, option)
            logp = logits.log_softmax(-1)
            action = logp.argmax(-1) if greedy else draw_categorical(logp)
            log_prob = logp.gather(1, action[:, None]).squeeze(1)
            action = action.reshape(batch)
        tensordict.set("option_prev", prev.reshape(batch))
        tensordict.set("option", option.reshape(batch))
        tensordict.set("option_terminated", terminate.reshape(batch))
        tensordict.set("action", action)
        tensordict.set("action_log_prob", log_prob.reshape(batch))
        return tensordict
