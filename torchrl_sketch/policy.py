"""Modular subpolicies routed by sketch symbol (Andreas, Klein & Levine 2017, arXiv 1611.01796, §3).

:class:`SketchPolicy` holds one MLP per symbol (in -> 128 ReLU -> |A|+1 logits, STOP bias -3)
as stacked weights and routes every sample to its symbol's MLP. Samples are grouped by symbol
(one matrix product per symbol present, never a loop over samples). A sparse first layer is
offered for the crafting world's mostly one-hot features: it sums the weight rows of the active
features (``embedding_bag``), which is exactly the dense product at a fraction of the cost.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torch.distributions import Categorical
from torchrl.modules import ProbabilisticActor

from torchrl_sketch.sparse import nonzero_features

__all__ = ["SubpolicyStack", "SketchPolicy", "make_actor"]


def _grouped(x: torch.Tensor, symbol: torch.Tensor, n: int, fn) -> torch.Tensor:
    """Applies ``fn(x_group, s)`` to the samples of each symbol ``s`` and reassembles them."""
    order = torch.argsort(symbol, stable=True)
    counts = torch.bincount(symbol, minlength=n).tolist()
    xs = x.index_select(0, order)
    outs = []
    start = 0
    for s, c in enumerate(counts):
        if c:
            outs.append(fn(xs[start : start + c], s))
            start += c
    out = torch.cat(outs, 0)
    return torch.empty_like(out).index_copy_(0, order, out)


class SubpolicyStack(nn.Module):
    """``n_symbols`` two-layer MLPs with stacked weights, applied by symbol.

    Args:
        n_symbols: number of subpolicies.
        in_dim: observation features.
        n_actions: outputs per subpolicy (``|A| + 1`` with STOP last).
        hidden: hidden units (128 in the paper).
        stop_bias: initial bias of the last output (STOP), -3 in the authors' code.
        first_layer: ``"dense"`` or ``"sparse"`` (same function, computed from the non-zero
            features only).
    """

    def __init__(
        self,
        n_symbols: int,
        in_dim: int,
        n_actions: int,
        hidden: int = 128,
        stop_bias: float = -3.0,
        first_layer: str = "dense",
    ) -> None:
        super().__init__()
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
        b2[:, -1] = stop_bias
        self.b2 = nn.Parameter(b2)
        self.register_buffer("frozen", torch.zeros(n_symbols, dtype=torch.bool))
        for p in (self.w1, self.b1, self.w2, self.b2):
            p.register_hook(self._mask_frozen)

    def _mask_frozen(self, grad: torch.Tensor) -> torch.Tensor:
        if not self.frozen.any():
            return grad
        keep = (~self.frozen).to(grad.dtype).view(-1, *([1] * (grad.ndim - 1)))
        return grad * keep

    def stop_head(self) -> list[tuple[nn.Parameter, slice]]:
        """The parameters of every subpolicy's STOP logit: ``(parameter, columns)`` pairs,
        the columns along the parameter's last dimension."""
        return [(self.w2, slice(-1, None)), (self.b2, slice(-1, None))]

    def forward(self, observation: torch.Tensor, symbol: torch.Tensor) -> torch.Tensor:
        batch = observation.shape[:-1]
        x = observation if observation.ndim == 2 else observation.reshape(-1, self.in_dim)
        if self.first_layer == "dense":
            x = x.float()
        sym = symbol.reshape(-1).long()
        if x.shape[0] != sym.shape[0]:
            raise ValueError(
                f"observation batch {tuple(batch)} and symbol batch {tuple(symbol.shape)} differ"
            )
        if sym.numel() and (sym.min() < 0 or sym.max() >= self.n_symbols):
            bad = sym[(sym < 0) | (sym >= self.n_symbols)][0].item()
            raise ValueError(f"symbol {bad} outside 0..{self.n_symbols - 1}")
        if x.shape[0] == 0:
            return self.b2.new_zeros(*batch, self.n_actions)
        if self.first_layer == "sparse":
            f = nonzero_features(x)
            pre = nn.functional.embedding_bag(
                (sym[f.rows] * self.in_dim + f.cols).contiguous(),
                self.w1.view(-1, self.hidden),
                f.offsets,
                mode="sum",
                per_sample_weights=f.values,
            )
            h = torch.relu(pre + self.b1[sym])
            logits = _grouped(
                h, sym, self.n_symbols, lambda hs, s: torch.addmm(self.b2[s], hs, self.w2[s])
            )
        else:

            def mlp(xs: torch.Tensor, s: int) -> torch.Tensor:
                h = torch.relu(torch.addmm(self.b1[s], xs, self.w1[s]))
                return torch.addmm(self.b2[s], h, self.w2[s])

            logits = _grouped(x, sym, self.n_symbols, mlp)
        return logits.view(*batch, self.n_actions)


class SketchPolicy(TensorDictModule):
    """One subpolicy per sketch symbol, routed by the ``symbol`` key (paper §3).

    Reads ``observation`` and ``symbol``, writes ``logits`` over ``A+`` (STOP last). Use it
    inside :class:`~torchrl.modules.ProbabilisticActor` (see :func:`make_actor`).

    Args:
        symbols: symbol names (index order, as ``SketchEnv.symbols``).
        in_dim: observation features.
        n_actions: ``|A| + 1``.
        hidden, stop_bias, first_layer: see :class:`SubpolicyStack`.
        in_keys: ``[observation key, symbol key]``; out_keys: ``[logits key]``.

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
        in_keys: Sequence[str] = ("observation", "symbol"),
        out_keys: Sequence[str] = ("logits",),
    ) -> None:
        symbols = list(symbols)
        if len(set(symbols)) != len(symbols) or not symbols:
            raise ValueError(f"symbols must be distinct and non-empty, got {symbols}")
        stack = SubpolicyStack(len(symbols), in_dim, n_actions, hidden, stop_bias, first_layer)
        super().__init__(stack, in_keys=list(in_keys), out_keys=list(out_keys))
        self.symbols = symbols

    @property
    def stack(self) -> SubpolicyStack:
        return self.module

    def _index(self, name: str) -> int:
        if name not in self.symbols:
            raise ValueError(f"unknown symbol {name!r}; this policy's symbols: {self.symbols}")
        return self.symbols.index(name)

    def subpolicy_state(self, name: str) -> dict[str, torch.Tensor]:
        """The weights of the subpolicy of ``name`` (copies)."""
        i, m = self._index(name), self.stack
        return {k: getattr(m, k)[i].detach().clone() for k in ("w1", "b1", "w2", "b2")}

    def load_subpolicy(self, name: str, state: dict[str, torch.Tensor]) -> None:
        """Overwrites the subpolicy of ``name`` with ``state`` (from :meth:`subpolicy_state`)."""
        i, m = self._index(name), self.stack
        with torch.no_grad():
            for k in ("w1", "b1", "w2", "b2"):
                p = getattr(m, k)
                if k not in state or state[k].shape != p[i].shape:
                    raise ValueError(
                        f"subpolicy state for {name!r}: {k} has shape "
                        f"{None if k not in state else tuple(state[k].shape)}, expected {tuple(p[i].shape)}"
                    )
                p[i].copy_(state[k])

    def freeze(self, *names: str, frozen: bool = True) -> None:
        """Stops (or, with ``frozen=False``, restarts) gradient flow into the named subpolicies."""
        for name in names:
            self.stack.frozen[self._index(name)] = frozen

    def save_subpolicies(self, path: str, names: Sequence[str] | None = None) -> None:
        """Saves the named subpolicies (default: all) to ``path`` as ``{name: state}``."""
        names = self.symbols if names is None else list(names)
        torch.save({n: self.subpolicy_state(n) for n in names}, path)

    def load_subpolicies(self, path: str, names: Sequence[str] | None = None) -> list[str]:
        """Loads subpolicies saved by :meth:`save_subpolicies` (``weights_only``); returns the names."""
        saved = torch.load(path, weights_only=True)
        names = list(saved) if names is None else list(names)
        missing = [n for n in names if n not in saved]
        if missing:
            raise ValueError(f"{path} holds no subpolicy for {missing}; it has {sorted(saved)}")
        for n in names:
            self.load_subpolicy(n, saved[n])
        return names


def make_actor(policy: TensorDictModule, action_key: str = "action") -> ProbabilisticActor:
    """A categorical actor over ``policy``'s logits that also writes ``sample_log_prob``."""
    return ProbabilisticActor(
        policy,
        in_keys=["logits"],
        out_keys=[action_key],
        distribution_class=Categorical,
        return_log_prob=True,
    )
