"""The non-zero features of a batch of observations, computed once per tensor.

The crafting world's 1024 features hold about 30 non-zeros per row. The sparse first layer of
the subpolicies and the sparse critic both read them; within one loss call they receive the
same observation tensor, so :func:`nonzero_features` remembers the last tensor it saw (by
identity, through a weak reference, and by its version counter, so an in-place change or a
new tensor with recycled memory is never served stale indices).
"""

from __future__ import annotations

import weakref
from typing import NamedTuple

import torch

__all__ = ["SparseFeatures", "nonzero_features"]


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
