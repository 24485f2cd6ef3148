"""The non-zero features of a batch of observations, computed once per tensor.

The crafting world's 1024 features hold about 30 non-zeros per row. The sparse first layer of
the subpolicies and the sparse critic both read them; within one loss call they receive the
same observation tensor, so :func:`nonzero_features` remembers the last tensor it saw (by
identity, through a weak reference, and by its version counter, so an in-place change or a
new tensor with recycled memory is never served stale indices).

A trainer that cuts one batch into minibatches computes the non-zeros of the whole batch once
and hands each minibatch its rows with :func:`select_rows` and :func:`remember`.
"""

from __future__ import annotations

import weakref
from typing import NamedTuple

import torch

__all__ = ["SparseFeatures", "nonzero_features", "remember", "select_rows"]


class SparseFeatures(NamedTuple):
    rows: torch.Tensor  # (nnz,) row of each non-zero, ascending
    cols: torch.Tensor  # (nnz,) its feature index
    values: torch.Tensor  # (nnz,) float32 value
    offsets: torch.Tensor  # (n,) start of each row's run in the three above


_last: tuple[weakref.ref, int, SparseFeatures] | None = None


def nonzero_features(x: torch.Tensor) -> SparseFeatures:
    """The non-zero entries of a 2-D ``x``, row by row (cached for the last tensor seen)."""
    global _last
    if x.ndim != 2:
        raise ValueError(f"expected a 2-D (rows, features) tensor, got shape {tuple(x.shape)}")
    if _last is not None and _last[0]() is x and _last[1] == x._version:
        return _last[2]
    rows, cols = x.nonzero(as_tuple=True)
    offsets = torch.searchsorted(rows, torch.arange(x.shape[0], device=x.device))
    feats = SparseFeatures(rows, cols, x[rows, cols].float(), offsets)
    if not x.requires_grad:  # only plain data is cached
        _last = (weakref.ref(x), x._version, feats)
    return feats


def remember(x: torch.Tensor, feats: SparseFeatures) -> None:
    """Makes ``feats`` the cached non-zeros of ``x`` (they must be ``x``'s: see select_rows)."""
    global _last
    if x.ndim != 2 or feats.offsets.numel() != x.shape[0]:
        raise ValueError(
            f"features of {feats.offsets.numel()} rows do not describe a tensor of shape {tuple(x.shape)}"
        )
    _last = (weakref.ref(x), x._version, feats)


def select_rows(feats: SparseFeatures, index: torch.Tensor) -> SparseFeatures:
    """The non-zeros of ``x[index]`` from those of ``x`` (no pass over the dense rows)."""
    n_nz = feats.rows.numel()
    ends = torch.cat([feats.offsets[1:], feats.offsets.new_tensor([n_nz])])
    counts = (ends - feats.offsets)[index]
    starts = torch.cumsum(counts, 0) - counts  # where each selected row's run begins
    total = int(counts.sum())
    rows = torch.repeat_interleave(torch.arange(index.numel(), device=index.device), counts,
                                   output_size=total)  # fmt: skip
    entry = feats.offsets[index][rows] + (torch.arange(total, device=index.device) - starts[rows])
    return SparseFeatures(rows, feats.cols[entry], feats.values[entry], starts)
