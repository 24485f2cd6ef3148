"""The non-zero features of a batch of observations, computed once per tensor.

The crafting world's 1024 features hold about 30 non-zeros per row. The sparse first layer of
the subpolicies and the sparse critic both read them; within one loss call they receive the
same observation tensor, so :func:`nonzero_features` remembers the last few tensors it saw
(by the identity of the tensor owning the memory, through a weak reference, the view's
pointer, shape and strides, and the version counter, so an in-place change or a new tensor
with recycled memory is never served stale indices).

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


_CACHE_SIZE = 3  # a batch's observations, its next observations, one minibatch
_cache: list[tuple[weakref.ref, tuple, SparseFeatures]] = []


def _key(x: torch.Tensor) -> tuple[torch.Tensor, tuple]:
    """The tensor owning ``x``'s memory and what identifies ``x`` as a view of it: views of one
    base (a reshape of the same rows, as a value estimator and a trainer make) share entries;
    the shared version counter catches in-place changes through any of them."""
    base = x if x._base is None else x._base
    return base, (x.data_ptr(), tuple(x.shape), x.stride(), x.dtype, x._version)


def _lookup(x: torch.Tensor) -> SparseFeatures | None:
    base, key = _key(x)
    for i, (ref, k, feats) in enumerate(_cache):
        if ref() is base and k == key:
            _cache.append(_cache.pop(i))  # most recently used last
            return feats
    return None


def _store(x: torch.Tensor, feats: SparseFeatures) -> None:
    base, key = _key(x)
    _cache[:] = [e for e in _cache if e[0]() is not None][-(_CACHE_SIZE - 1) :]
    _cache.append((weakref.ref(base), key, feats))


def nonzero_features(x: torch.Tensor) -> SparseFeatures:
    """The non-zero entries of a 2-D ``x``, row by row (cached for the last tensors seen)."""
    if x.ndim != 2:
        raise ValueError(f"expected a 2-D (rows, features) tensor, got shape {tuple(x.shape)}")
    feats = _lookup(x)
    if feats is not None:
        return feats
    rows, cols = x.nonzero(as_tuple=True)
    offsets = torch.searchsorted(rows, torch.arange(x.shape[0], device=x.device))
    feats = SparseFeatures(rows, cols, x[rows, cols].float(), offsets)
    if not x.requires_grad:  # only plain data is cached
        _store(x, feats)
    return feats


def remember(x: torch.Tensor, feats: SparseFeatures) -> None:
    """Makes ``feats`` the cached non-zeros of ``x`` (they must be ``x``'s: see select_rows)."""
    if x.ndim != 2 or feats.offsets.numel() != x.shape[0]:
        raise ValueError(
            f"features of {feats.offsets.numel()} rows do not describe a tensor of shape {tuple(x.shape)}"
        )
    _store(x, feats)


def select_rows(feats: SparseFeatures, index: torch.Tensor) -> SparseFeatures:
    """The non-zeros of ``x[index]`` from those of ``x`` (no pass over the dense rows)."""
    n_nz = feats.rows.numel()
    ends = torch.cat([feats.offsets[1:], feats.offsets.new_tensor([n_nz])])
    counts = (ends - feats.offsets).index_select(0, index)
    starts = torch.cumsum(counts, 0) - counts  # where each selected row's run begins
    total = int(counts.sum())
    rows = torch.repeat_interleave(torch.arange(index.numel(), device=index.device), counts,
                                   output_size=total)  # fmt: skip
    shift = feats.offsets.index_select(0, index) - starts  # old entry - new entry, per row
    entry = shift.index_select(0, rows).add_(torch.arange(total, device=index.device))
    return SparseFeatures(
        rows, feats.cols.index_select(0, entry), feats.values.index_select(0, entry), starts
    )
