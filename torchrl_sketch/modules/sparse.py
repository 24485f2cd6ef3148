"""First layers computed from the non-zero features a world emits.

The crafting world's 1024 features hold about 30 non-zeros per row. With ``emit_index`` the
world writes them itself, as ``"observation_index"`` (long ``(N, W)``: the columns of a row's
non-zeros, ascending, then padding with column 0) and ``"observation_value"`` (float ``(N,
W)``: their values, 0 for padding). A linear layer over the dense row is then a sum of ``W``
weight rows, each scaled by its value (``embedding_bag``): the same function at a fraction of
the cost, and padding adds exactly zero. Without gradients (collection, value targets) the
padded rows go to ``embedding_bag`` as they are; with gradients the padding is dropped first,
since the backward pass sorts every entry it is given (about four times fewer here).
"""

from __future__ import annotations

import torch
from torch import nn

__all__ = ["FEATURE_KEYS", "feature_keys", "embedding_sum", "sparse_dot"]

FEATURE_KEYS = {
    "dense": ("observation",),
    "sparse": ("observation_index", "observation_value"),
}


def feature_keys(sparse: bool) -> tuple[str, ...]:
    """The observation keys a module reads: the dense row, or the world's non-zeros."""
    return FEATURE_KEYS["sparse" if sparse else "dense"]


def _rows(index: torch.Tensor, value: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    if index.shape != value.shape:
        raise ValueError(
            f"observation_index {tuple(index.shape)} and observation_value "
            f"{tuple(value.shape)} must have the same shape"
        )
    w = index.shape[-1]
    return index.reshape(-1, w).long(), value.reshape(-1, w).float()


def embedding_sum(
    index: torch.Tensor, value: torch.Tensor, table: torch.Tensor, offset: torch.Tensor | None
) -> torch.Tensor:
    """``out[n] = sum_w value[n, w] * table[offset[n] + index[n, w]]``, ``(N, table width)``.

    ``offset`` (long ``(N,)``, or None for 0) selects each row's block of ``table``: a routed
    stack passes ``symbol * in_dim`` to read its symbol's weights.
    """
    index, value = _rows(index, value)
    if offset is not None:
        index = index + offset.reshape(-1, 1)
    if not (torch.is_grad_enabled() and table.requires_grad):
        return nn.functional.embedding_bag(index, table, mode="sum", per_sample_weights=value)
    flat, flat_value, offsets = _drop_padding(index, value)
    return nn.functional.embedding_bag(
        flat, table, offsets, mode="sum", per_sample_weights=flat_value
    )


def _drop_padding(
    index: torch.Tensor, value: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The entries of non-zero value, row by row in their order, and each row's first entry."""
    keep = value != 0
    counts = keep.sum(1)
    offsets = torch.cumsum(counts, 0) - counts
    return index[keep], value[keep], offsets


class _SparseDot(torch.autograd.Function):
    """``out[r] = sum_e weight[index[e]] * values[e]`` over the entries ``e`` of row ``r``.

    Both directions are one ``index_add_`` over the entries (``embedding_bag``'s backward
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


def sparse_dot(
    index: torch.Tensor, value: torch.Tensor, weight: torch.Tensor, offset: torch.Tensor
) -> torch.Tensor:
    """``out[n] = sum_w value[n, w] * weight[offset[n] + index[n, w]]`` for a 1-D ``weight``
    (a linear critic's stacked rows), ``(N,)``."""
    index, value = _rows(index, value)
    n, w = index.shape
    index = index + offset.reshape(-1, 1)
    rows = torch.arange(n, device=index.device)[:, None].expand(n, w)
    if torch.is_grad_enabled() and weight.requires_grad:
        keep = value != 0
        return _SparseDot.apply(weight, index[keep], rows[keep], value[keep], n)
    return _SparseDot.apply(weight, index.reshape(-1), rows.reshape(-1), value.reshape(-1), n)
