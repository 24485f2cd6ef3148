"""Discrete subpolicies routed by sketch symbol (Andreas, Klein & Levine 2017, arXiv 1611.01796, §3).

:class:`SketchPolicy` holds one MLP per symbol (in -> 128 ReLU -> |A|+1 logits over ``A+``, the
STOP logit last with its bias at -3 as in the authors' code) as stacked weights and routes every
sample to its symbol's MLP (:mod:`torchrl_sketch.modules.routed`). A sparse first layer is
offered for the crafting world's mostly one-hot features: it sums the weight rows of the active
features (``embedding_bag``), which is exactly the dense product at a fraction of the cost.
"""

from __future__ import annotations

from collections.abc import Sequence
from copy import deepcopy

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule
from torch import nn
from torch.distributions import Categorical
from torchrl.envs.utils import ExplorationType, exploration_type
from torchrl.modules import ProbabilisticActor

from torchrl_sketch.modules.routed import RoutedStack, SymbolRouted, grouped
from torchrl_sketch.modules.sparse import embedding_sum, feature_keys

__all__ = ["SubpolicyStack", "SketchPolicy", "CategoricalActor", "make_actor"]


class SubpolicyStack(RoutedStack):
    """``n_symbols`` two-layer MLPs with stacked weights, applied by symbol.

    Args:
        n_symbols: number of subpolicies.
        in_dim: observation features.
        n_actions: outputs per subpolicy (``|A| + 1`` with STOP last).
        hidden: hidden units (128 in the paper).
        stop_bias: initial bias of the last output (STOP), -3 in the authors' code; None: the
            last output is initialised as the others (heads without a STOP).
        first_layer: ``"dense"`` or ``"sparse"`` (the same function, computed from the
            non-zero features the world emits: see :mod:`torchrl_sketch.modules.sparse`).
    """

    def __init__(
        self,
        n_symbols: int,
        in_dim: int,
        n_actions: int,
        hidden: int = 128,
        stop_bias: float | None = -3.0,
        first_layer: str = "dense",
    ) -> None:
        super().__init__(n_symbols)
        if first_layer not in ("dense", "sparse"):
            raise ValueError(f"first_layer={first_layer!r} unknown; expected 'dense' or 'sparse'")
        if min(n_symbols, in_dim, n_actions, hidden) < 1:
            raise ValueError(
                f"n_symbols={n_symbols}, in_dim={in_dim}, n_actions={n_actions}, hidden={hidden} "
                "must all be positive"
            )
        self.n_symbols, self.in_dim, self.n_actions, self.hidden = (
            n_symbols,
            in_dim,
            n_actions,
            hidden,
        )
        self.first_layer = first_layer
        # the same initialisation as nn.Linear, one per symbol
        k1, k2 = in_dim**-0.5, hidden**-0.5
        self.w1 = nn.Parameter(torch.empty(n_symbols, in_dim, hidden).uniform_(-k1, k1))
        self.b1 = nn.Parameter(torch.empty(n_symbols, hidden).uniform_(-k1, k1))
        self.w2 = nn.Parameter(torch.empty(n_symbols, hidden, n_actions).uniform_(-k2, k2))
        b2 = torch.empty(n_symbols, n_actions).uniform_(-k2, k2)
        if stop_bias is not None:  # None: the last output is not a STOP (plain MLP heads)
            b2[:, -1] = stop_bias
        self.b2 = nn.Parameter(b2)
        self._watch_frozen()

    def stop_head(self) -> list[tuple[nn.Parameter, slice]]:
        """The parameters of every subpolicy's STOP logit: ``(parameter, columns)`` pairs,
        the columns along the parameter's last dimension."""
        return [(self.w2, slice(-1, None)), (self.b2, slice(-1, None))]

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        """Logits ``(..., n_actions)`` from ``(observation, symbol)`` (dense first layer) or
        ``(observation_index, observation_value, symbol)`` (sparse: the world's non-zeros)."""
        *features, symbol = inputs
        if len(features) != (2 if self.first_layer == "sparse" else 1):
            raise ValueError(
                f"a {self.first_layer} first layer reads {feature_keys(self.first_layer == 'sparse')} "
                f"and the symbol, got {len(inputs)} inputs"
            )
        batch = features[0].shape[:-1]
        n = features[0].reshape(-1, features[0].shape[-1]).shape[0] if features[0].ndim else 0
        sym = self.check_symbols(symbol, n, batch)
        if n == 0:
            return self.b2.new_zeros(*batch, self.n_actions)
        if self.first_layer == "sparse":
            logits = self.sparse_logits(*features, sym)
        else:
            x = features[0].reshape(-1, self.in_dim).float()
            logits = grouped(x, sym, self.n_symbols, self.dense_mlp)
        return logits.view(*batch, self.n_actions)

    def dense_mlp(self, x: torch.Tensor, s: int) -> torch.Tensor:
        """Symbol ``s``'s MLP on dense rows ``x`` ``(N, in_dim)``, unchecked: logits ``(N,
        n_actions)``."""
        h = torch.relu(torch.addmm(self.b1[s], x, self.w1[s]))
        return torch.addmm(self.b2[s], h, self.w2[s])

    def dense_routed(self, x: torch.Tensor, sym: torch.Tensor | None = None,
                     blocks: int = 1) -> torch.Tensor:  # fmt: skip
        """Each dense row of ``x`` ``(N, in_dim)`` through its symbol ``sym`` (long ``(N,)``;
        None: a one-symbol block's only MLP), unchecked: logits ``(N, n_actions)``.

        With ``blocks`` R (a fused stack of R runs, trainer/fused.py), the rows come in R
        equal blocks and block r's symbols are ``r * S/R ... (r + 1) * S/R - 1``. Each block's
        symbols run on every row of the block, in one (batched) matmul per layer, and each
        row's own hidden units and logits are picked by one row index: a fixed handful of calls
        whatever the symbols present, where :func:`grouped` makes three per symbol (a
        collection step has few rows, so the calls, not the products, set its cost; whole
        rows by ``index_select``, as ``gather`` is slow on CPU)."""
        n, h, a = x.shape[0], self.hidden, self.n_actions
        per, m = self.n_symbols // blocks, n // blocks
        if per * blocks != self.n_symbols or m * blocks != n:
            raise ValueError(
                f"{blocks} blocks of a {self.n_symbols}-symbol stack over {n} rows: expected "
                "equal blocks of symbols and of rows"
            )
        w1 = self.w1.view(blocks, per, self.in_dim, h).permute(0, 2, 1, 3)
        w1 = w1.reshape(blocks, self.in_dim, per * h)
        w2 = self.w2.view(blocks, per, h, a).permute(0, 2, 1, 3).reshape(blocks, h, per * a)
        b1, b2 = self.b1.view(blocks, 1, per * h), self.b2.view(blocks, 1, per * a)

        def layer(bias, inp, w):  # one product over every block's symbols
            if blocks == 1:
                return torch.addmm(bias[0], inp, w[0])
            return torch.baddbmm(bias, inp.view(blocks, m, -1), w).view(n, -1)

        pre = layer(b1, x, w1)
        if per == 1:
            return layer(b2, torch.relu(pre), w2)
        i = torch.arange(n, device=x.device)  # each row's own symbol within its block
        rows = i * per + sym - i.div(m, rounding_mode="floor") * per
        out = layer(b2, torch.relu(pre.view(n * per, h).index_select(0, rows)), w2)
        return out.view(n * per, a).index_select(0, rows)

    def sparse_logits(
        self,
        index: torch.Tensor,
        value: torch.Tensor,
        sym: torch.Tensor | None,
        extra: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Logits ``(N, n_actions)`` of a sparse first layer, the inputs unchecked (the
        kernel still refuses a row that would read outside the weights): each row through
        its symbol ``sym`` (long ``(N,)``), or with ``sym=None`` through a one-symbol stack's
        only MLP; ``extra`` (``(N, hidden)``, or None) is added to the first layer's sum
        before the ReLU, as its last term."""
        if sym is None:
            pre = embedding_sum(index, value, self.w1[0], None, self.b1, None)
        else:
            w1 = self.w1.view(-1, self.hidden)
            pre = embedding_sum(index, value, w1, sym * self.in_dim, self.b1, sym)
        h = torch.relu(pre if extra is None else pre + extra)
        if sym is None:
            return torch.addmm(self.b2[0], h, self.w2[0])
        return self._all_heads(h, sym)

    def _all_heads(self, h: torch.Tensor, sym: torch.Tensor) -> torch.Tensor:
        """Every symbol's output layer on every row (one matmul), then each row's own: cheaper
        than a product per symbol present and its sort, in both directions (the rows of
        other symbols get no gradient from the gather)."""
        n, s, a = h.shape[0], self.n_symbols, self.n_actions
        w2 = self.w2.permute(1, 0, 2).reshape(self.hidden, s * a)
        every = torch.addmm(self.b2.reshape(s * a), h, w2).view(n, s, a)
        return every.gather(1, sym.view(n, 1, 1).expand(n, 1, a)).view(n, a)


class SketchPolicy(SymbolRouted, TensorDictModule):
    """One subpolicy per sketch symbol, routed by the ``symbol`` key (paper §3).

    Reads ``observation`` (or, with the sparse first layer, the world's ``observation_index``
    and ``observation_value``) and ``symbol``; writes ``logits`` over ``A+`` (STOP last). Use
    it inside :class:`~torchrl.modules.ProbabilisticActor` (see :func:`make_actor`).

    Args:
        symbols: symbol names (index order, as ``SketchEnv.symbols``).
        in_dim: observation features.
        n_actions: ``|A| + 1``.
        hidden, stop_bias, first_layer: see :class:`SubpolicyStack`.
        in_keys: the feature keys, then the symbol key (default: by ``first_layer``);
            out_keys: ``[logits key]``.

    Examples:
        >>> from torchrl_sketch import SketchEnv
        >>> from torchrl_sketch.envs import CraftEnv
        >>> env = SketchEnv(CraftEnv(batch_size=[4]))
        >>> policy = SketchPolicy(env.symbols, 1024, env.n_actions)
        >>> td = policy(env.reset())
        >>> td["logits"].shape
        torch.Size([4, 6])
    """

    def __init__(
        self,
        symbols: Sequence[str],
        in_dim: int,
        n_actions: int,
        hidden: int = 128,
        stop_bias: float = -3.0,
        first_layer: str = "dense",
        in_keys: Sequence[str] | None = None,
        out_keys: Sequence[str] = ("logits",),
    ) -> None:
        symbols = self._check_symbols(symbols)
        stack = SubpolicyStack(len(symbols), in_dim, n_actions, hidden, stop_bias, first_layer)
        if in_keys is None:
            in_keys = (*feature_keys(first_layer == "sparse"), "symbol")
        super().__init__(stack, in_keys=list(in_keys), out_keys=list(out_keys))
        self.symbols = symbols

    @property
    def stack(self) -> SubpolicyStack:
        return self.module


def draw_categorical(logp: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
    """Actions (long ``(...)``) drawn from the log-probabilities ``logp`` ``(..., A)``: one
    uniform number per row against the cumulative probabilities (inverse CDF), the
    distribution of ``Categorical(logits=logp).sample()`` without the object, its checks and
    ``multinomial`` (other random numbers than ``multinomial``'s)."""
    u = torch.rand(logp.shape[:-1] + (1,), device=logp.device, dtype=logp.dtype,
                   generator=generator)  # fmt: skip
    return (logp.exp().cumsum(-1) < u).sum(-1).clamp_max_(logp.shape[-1] - 1)


class CategoricalActor(ProbabilisticActor):
    """A :class:`~torchrl.modules.ProbabilisticActor` over ``policy``'s categorical ``logits``,
    writing ``action_key`` and ``<action_key>_log_prob``, that samples without building the
    distribution object where actions are drawn (``RANDOM`` exploration): one uniform number
    per row against the cumulative softmax (inverse CDF), and the log-probability gathered
    from the log-softmax. The same distribution and the same entries as the parent's
    ``Categorical``; other exploration types and ``get_dist`` (the losses) go through the
    parent."""

    def __init__(self, policy: TensorDictModule, action_key: str = "action") -> None:
        super().__init__(policy, in_keys=["logits"], out_keys=[action_key],
                         distribution_class=Categorical, return_log_prob=True)  # fmt: skip
        self._action_key, self._log_prob_key = action_key, f"{action_key}_log_prob"
        self.generator: torch.Generator | None = None  # None: torch's global one
        self.always_sample = False  # True: sample whatever the (process-wide) exploration type

    def sampling_copy(self, seed: int) -> CategoricalActor:
        """A copy with its own parameters that always samples, from its own generator seeded
        with ``seed``: an actor for another thread, which neither races for torch's global
        generator nor follows the exploration type another thread sets (tensordict's is
        process-wide)."""
        copy = deepcopy(self)
        copy.requires_grad_(False)
        copy.generator = torch.Generator(device=self._device_of()).manual_seed(int(seed))
        copy.always_sample = True
        return copy

    def _device_of(self) -> torch.device:
        p = next(self.parameters(), None)
        return torch.device("cpu") if p is None else p.device

    def forward(self, tensordict: TensorDictBase = None, tensordict_out=None, **kwargs):
        sample = self.always_sample or exploration_type() == ExplorationType.RANDOM
        if tensordict_out is not None or kwargs or not sample:
            return super().forward(tensordict, tensordict_out, **kwargs)
        td = self.module[0](tensordict)
        logp = td.get("logits").log_softmax(-1)
        action = draw_categorical(logp, self.generator)
        td.set(self._action_key, action)
        td.set(self._log_prob_key, logp.gather(-1, action.unsqueeze(-1)).squeeze(-1))
        return td


def make_actor(policy: TensorDictModule, action_key: str = "action") -> ProbabilisticActor:
    """A categorical actor over ``policy``'s logits that also writes ``action_log_prob``
    (:class:`CategoricalActor`)."""
    return CategoricalActor(policy, action_key)
