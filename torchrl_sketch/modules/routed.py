"""Symbol routing: one set of weights per sketch symbol, applied by the ``symbol`` key.

The modular agent owns one subpolicy ``pi_b`` per symbol ``b`` (arXiv 1611.01796, §3). Here the
subpolicies of a world are one module whose parameters are stacked along a leading symbol
dimension (:class:`RoutedStack`); :func:`grouped` runs each symbol's samples through its own
weights with one matrix product per symbol present, never a loop over samples.

:class:`SymbolRouted` is the API by symbol *name* shared by the discrete and the continuous
policies: take a subpolicy out, load it, freeze it, save and load several to a file.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import torch
from torch import nn

__all__ = ["grouped", "RoutedStack", "SymbolRouted", "NORM_KEY"]

NORM_KEY = "__obs_norm__"  # where save_subpolicies keeps a policy's observation statistics


def grouped(
    x: torch.Tensor, symbol: torch.Tensor, n: int, fn: Callable[[torch.Tensor, int], torch.Tensor]
) -> torch.Tensor:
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


class RoutedStack(nn.Module):
    """Base of the per-symbol stacks: every parameter's first dimension indexes the symbol.

    Subclasses create their parameters, then call :meth:`_watch_frozen`; a symbol marked in
    the ``frozen`` buffer then receives no gradient (its rows of every gradient are zeroed).
    """

    def __init__(self, n_symbols: int) -> None:
        super().__init__()
        self.n_symbols = int(n_symbols)
        self.register_buffer("frozen", torch.zeros(self.n_symbols, dtype=torch.bool))

    def _watch_frozen(self) -> None:
        for p in self.parameters():
            p.register_hook(self._mask_frozen)

    def _mask_frozen(self, grad: torch.Tensor) -> torch.Tensor:
        if not self.frozen.any():
            return grad
        keep = (~self.frozen).to(grad.dtype).view(-1, *([1] * (grad.ndim - 1)))
        return grad * keep

    def check_symbols(self, symbol: torch.Tensor, rows: int, batch: Sequence[int]) -> torch.Tensor:
        """``symbol`` as long ``(rows,)``, raising where it does not fit the inputs or the stack."""
        sym = symbol.reshape(-1).long()
        if rows != sym.shape[0]:
            raise ValueError(
                f"observation batch {tuple(batch)} and symbol batch {tuple(symbol.shape)} differ"
            )
        if sym.numel() and (sym.min() < 0 or sym.max() >= self.n_symbols):
            bad = sym[(sym < 0) | (sym >= self.n_symbols)][0].item()
            raise ValueError(f"symbol {bad} outside 0..{self.n_symbols - 1}")
        return sym


class SymbolRouted:
    """Subpolicies by symbol name, for a TensorDictModule whose ``stack`` is a :class:`RoutedStack`.

    The class using it sets ``self.symbols`` (names in index order) and has a ``stack``
    property; a policy with observation statistics also has a ``norm`` (saved beside the
    subpolicies under :data:`NORM_KEY`, as the subpolicies were trained on inputs standardized
    by them).
    """

    symbols: list[str]
    stack: RoutedStack

    @staticmethod
    def _check_symbols(symbols: Sequence[str]) -> list[str]:
        symbols = list(symbols)
        if len(set(symbols)) != len(symbols) or not symbols:
            raise ValueError(f"symbols must be distinct and non-empty, got {symbols}")
        return symbols

    def _index(self, name: str) -> int:
        if name not in self.symbols:
            raise ValueError(f"unknown symbol {name!r}; this policy's symbols: {self.symbols}")
        return self.symbols.index(name)

    def _norm(self) -> nn.Module | None:
        return getattr(self, "norm", None)

    def subpolicy_state(self, name: str) -> dict[str, torch.Tensor]:
        """The weights of the subpolicy of ``name`` (copies; keys as the stack's parameters)."""
        i = self._index(name)
        return {k: p[i].detach().clone() for k, p in self.stack.named_parameters()}

    def load_subpolicy(self, name: str, state: Mapping[str, torch.Tensor]) -> None:
        """Overwrites the subpolicy of ``name`` with ``state`` (from :meth:`subpolicy_state`)."""
        i = self._index(name)
        params = dict(self.stack.named_parameters())
        for k, p in params.items():
            if k not in state or state[k].shape != p[i].shape:
                got = None if k not in state else tuple(state[k].shape)
                raise ValueError(
                    f"subpolicy state for {name!r}: {k} has shape {got}, expected {tuple(p[i].shape)}"
                )
        with torch.no_grad():
            for k, p in params.items():
                p[i].copy_(state[k])

    def freeze(self, *names: str, frozen: bool = True) -> None:
        """Stops (or, with ``frozen=False``, restarts) gradient flow into the named subpolicies."""
        for name in names:
            self.stack.frozen[self._index(name)] = frozen

    def save_subpolicies(self, path: str, names: Sequence[str] | None = None) -> None:
        """Saves the named subpolicies (default: all), and the observation statistics if the
        policy has them, to ``path`` as ``{name: state}``."""
        names = self.symbols if names is None else list(names)
        for n in names:
            self._index(n)
        state: dict[str, Any] = {n: self.subpolicy_state(n) for n in names}
        norm = self._norm()
        if norm is not None:
            state[NORM_KEY] = {k: v.clone() for k, v in norm.state_dict().items()}
        torch.save(state, path)

    def load_subpolicies(
        self, path: str, names: Sequence[str] | None = None, load_norm: bool = True
    ) -> list[str]:
        """Loads subpolicies saved by :meth:`save_subpolicies` (``weights_only``); with
        ``load_norm`` the saved observation statistics replace this policy's. Returns the names
        loaded."""
        saved = torch.load(path, weights_only=True)
        norm_state = saved.pop(NORM_KEY, None)
        names = list(saved) if names is None else list(names)
        missing = [n for n in names if n not in saved]
        if missing:
            raise ValueError(f"{path} holds no subpolicy for {missing}; it has {sorted(saved)}")
        for n in names:
            self.load_subpolicy(n, saved[n])
        norm = self._norm()
        if load_norm and norm is not None and norm_state is not None:
            norm.load_state_dict(norm_state)
        return names
