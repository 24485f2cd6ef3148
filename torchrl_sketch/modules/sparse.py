"""First layers computed from the non-zero features a world emits.

The crafting world's 1024 features hold about 30 non-zeros per row. With ``emit_index`` the
world writes them itself, as ``"observation_index"`` (integer ``(N, W)``, int16 from the
crafting world: the columns of a row's non-zeros, ascending, then padding with column 0) and
``"observation_value"`` (float ``(N, W)``: their values, 0 for padding). A linear layer over
the dense row is then a sum of ``W`` weight rows, each scaled by its value: the same function
at a fraction of the cost, and padding adds exactly zero.

:func:`embedding_sum` computes it with two compiled kernels (numba) that skip the padding: the
forward pass sums each row's weight rows (rows split over the torch threads), the backward pass
adds each entry's scaled output gradient into its weight row, on one thread.
``embedding_bag``'s own backward sorts every entry
first and costs about three times more. Without numba, or where the values need a gradient,
``embedding_bag`` does the work.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from torchrl_sketch.perf import run_split

try:  # numba is a dependency; embedding_bag covers its absence
    import numba

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised only where numba is missing
    numba = None
    HAVE_NUMBA = False

__all__ = ["FEATURE_KEYS", "feature_keys", "embedding_sum", "sparse_dot", "HAVE_NUMBA"]

FEATURE_KEYS = {
    "dense": ("observation",),
    "sparse": ("observation_index", "observation_value"),
}

# index dtypes the kernels read as they are (int16: the crafting world's)
_INDEX_DTYPES = (torch.int16, torch.int32, torch.int64)

# below this many rows a chunk of the forward pass costs more to hand out than it saves
_MIN_ROWS = 512


def feature_keys(sparse: bool) -> tuple[str, ...]:
    """The observation keys a module reads: the dense row, or the world's non-zeros."""
    return FEATURE_KEYS["sparse" if sparse else "dense"]


def _rows(index: torch.Tensor, value: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    if index.shape != value.shape:
        raise ValueError(
            f"observation_index {tuple(index.shape)} and observation_value "
            f"{tuple(value.shape)} must have the same shape"
        )
    if index.dtype not in _INDEX_DTYPES:
        raise ValueError(
            f"observation_index has dtype {index.dtype}: expected one of "
            f"{[str(d) for d in _INDEX_DTYPES]}"
        )
    w = index.shape[-1]
    return index.reshape(-1, w), value.reshape(-1, w).float()


if HAVE_NUMBA:

    @numba.njit(nogil=True, cache=True, boundscheck=False)
    def _width(value, r):
        # entries up to the row's last non-zero (the padding after it is skipped): a pass over
        # the whole row without an early exit, which vectorizes (scanning back from the end
        # over the padding cost 0.31 µs a row, 25 times more)
        # float32 values (``_rows``) read as their bits: +-0 is zero, a NaN is not, whatever
        # the calling kernel's fastmath flags assume (a float ``!=`` inlined there lost NaNs)
        bits = value[r, :].view(np.uint32)
        m = 0
        for k in range(bits.shape[0]):
            if bits[k] & 0x7FFFFFFF:
                m = k + 1
        return m

    # the inner loops run over 1-D slices from 0, the form numba vectorizes (an indexed
    # ``out[i, c]`` or a ``range(c0, c1)`` loop runs about four times slower). Contraction
    # into fused multiply-adds but no reassociation: each output is summed in entry order,
    # whether its entries come four to a pass over the row or one
    @numba.njit(nogil=True, cache=True, boundscheck=False,
                fastmath={"contract", "nsz", "arcp", "ninf", "nnan"})  # fmt: skip
    def _sum_rows(lo, hi, index, value, offset, table, bias, bias_index, out, bad):
        # out[r] = bias[bias_index[r]] + sum_w value[r, w] * table[offset[r] + index[r, w]];
        # a row that would read outside table or bias is flagged in bad[r] and left unwritten
        # (checked here, on entries already in cache: a separate pass cost 5-17% more)
        h, rows, bias_rows = table.shape[1], table.shape[0], bias.shape[0]
        for r in range(lo, hi):
            b = bias_index[r]
            base = offset[r]
            m = _width(value, r)
            ok = 0 <= b < bias_rows
            for k in range(m):
                j = base + index[r, k]
                ok &= (j >= 0) & (j < rows)
            if not ok:
                bad[r] = 1
                continue
            o, ob = out[r, :], bias[b, :]
            for c in range(h):  # not ``o[:] = ob``: numba's copy between two views is generic
                o[c] = ob[c]
            k = 0  # a zero inside adds 0 (a branch on it measured 2.5 times slower)
            while k + 4 <= m:  # four entries per pass: a quarter of the loads and stores of o
                v0, v1, v2, v3 = value[r, k], value[r, k + 1], value[r, k + 2], value[r, k + 3]
                t0 = table[base + index[r, k], :]
                t1 = table[base + index[r, k + 1], :]
                t2 = table[base + index[r, k + 2], :]
                t3 = table[base + index[r, k + 3], :]
                for c in range(h):
                    x = o[c] + v0 * t0[c]
                    x = x + v1 * t1[c]
                    x = x + v2 * t2[c]
                    o[c] = x + v3 * t3[c]
                k += 4
            while k < m:
                v = value[r, k]
                t = table[base + index[r, k], :]
                for c in range(h):
                    o[c] += v * t[c]
                k += 1

    @numba.njit(nogil=True, cache=True, boundscheck=False, fastmath=True)
    def _scatter_rows(index, value, offset, grad, bias_index, out, out_bias):
        # out[offset[r] + index[r, w]] += value[r, w] * grad[r]; out_bias[bias_index[r]] += grad[r]
        h = grad.shape[1]
        for r in range(index.shape[0]):
            g = grad[r, :]
            ob = out_bias[bias_index[r], :]
            for c in range(h):
                ob[c] += g[c]
            base = offset[r]
            for k in range(_width(value, r)):
                v = value[r, k]
                o = out[base + index[r, k], :]
                for c in range(h):
                    o[c] += v * g[c]


def _sum_forward(table, bias, index, value, offset, bias_index) -> torch.Tensor:
    """The forward kernel over all rows (split over the torch threads), raising for a row
    that would read outside ``table`` or ``bias``."""
    n = index.shape[0]
    out = table.new_empty(n, table.shape[1])
    t, b = table.detach().contiguous(), bias.detach().contiguous()
    bad = torch.zeros(n, dtype=torch.uint8)
    run_split(_sum_rows, n, _MIN_ROWS, index.numpy(), value.numpy(),
              offset.numpy(), t.numpy(), b.numpy(), bias_index.numpy(), out.numpy(),
              bad.numpy())  # fmt: skip
    if bool(bad.any()):
        _raise_bad_row(int(bad.nonzero()[0, 0]), index, value, offset, table.shape[0],
                       bias_index, bias.shape[0])  # fmt: skip
    return out


class _EmbeddingSum(torch.autograd.Function):
    """``out[n] = bias[bias_index[n]] + sum_w value[n, w] * table[offset[n] + index[n, w]]``;
    gradients for ``table`` and ``bias``."""

    @staticmethod
    def forward(ctx, table, bias, index, value, offset, bias_index):
        out = _sum_forward(table, bias, index, value, offset, bias_index)
        ctx.save_for_backward(index, value, offset, bias_index)
        ctx.rows, ctx.bias_rows = table.shape[0], bias.shape[0]
        return out

    @staticmethod
    def backward(ctx, grad):
        index, value, offset, bias_index = ctx.saved_tensors
        grad = grad.contiguous()
        out = grad.new_zeros(ctx.rows, grad.shape[1])
        out_bias = grad.new_zeros(ctx.bias_rows, grad.shape[1])
        # one thread: splitting the columns (or the rows) over two threads measured slower
        # or barely faster on two cores (docs/experiments.md)
        _scatter_rows(index.numpy(), value.numpy(), offset.numpy(), grad.numpy(),
                      bias_index.numpy(), out.numpy(), out_bias.numpy())  # fmt: skip
        return out, out_bias, None, None, None, None


def _raise_bad_row(r, index, value, offset, rows, bias_index, bias_rows) -> None:
    """Raises for row ``r``, which would read a row of ``table`` or ``bias`` outside them."""
    b = int(bias_index[r])
    if b < 0 or b >= bias_rows:
        raise ValueError(f"row {r}: bias_index {b} outside 0..{bias_rows - 1}")
    width = int((value[r] != 0).nonzero().max()) + 1  # the entries the kernels read
    read = (index[r, :width] + offset[r]).tolist()
    raise ValueError(
        f"row {r}: observation_index + offset reads rows {read} of a table of {rows} rows"
    )


def embedding_sum(
    index: torch.Tensor,
    value: torch.Tensor,
    table: torch.Tensor,
    offset: torch.Tensor | None,
    bias: torch.Tensor | None = None,
    bias_index: torch.Tensor | None = None,
) -> torch.Tensor:
    """``out[n] = bias[bias_index[n]] + sum_w value[n, w] * table[offset[n] + index[n, w]]``,
    ``(N, table width)``.

    ``offset`` (long ``(N,)``, or None for 0) selects each row's block of ``table``: a routed
    stack passes ``symbol * in_dim`` to read its symbol's weights. ``bias`` (``(B, width)``,
    or None for none) is added by row ``bias_index`` (long ``(N,)``, or None for 0): a routed
    stack passes its stacked biases and the symbols.
    """
    index, value = _rows(index, value)
    n = index.shape[0]
    fast = (
        HAVE_NUMBA
        and table.device.type == "cpu"
        and table.dtype == torch.float32
        and not value.requires_grad
        and (bias is None or bias.dtype == torch.float32)
    )
    if fast:
        off = torch.zeros(n, dtype=torch.long) if offset is None else offset.reshape(-1).long()
        b = table.new_zeros(1, table.shape[1]) if bias is None else bias.reshape(-1, table.shape[1])
        bi = (
            torch.zeros(n, dtype=torch.long)
            if bias_index is None
            else bias_index.reshape(-1).long()
        )
        # off and bi are contiguous already (torch.zeros, or a reshape(-1))
        index, value = index.contiguous(), value.contiguous()
        if not (torch.is_grad_enabled() and (table.requires_grad or b.requires_grad)):
            # no graph to record (collection, evaluation): the kernel without the autograd
            # Function's own cost, about half of a 100-row call
            return _sum_forward(table, b, index, value, off, bi)
        return _EmbeddingSum.apply(table, b, index, value, off, bi)
    index = index.long()  # embedding_bag reads int32 or int64 only
    if offset is not None:
        index = index + offset.reshape(-1, 1)
    if not (torch.is_grad_enabled() and table.requires_grad):
        out = nn.functional.embedding_bag(index, table, mode="sum", per_sample_weights=value)
    else:  # embedding_bag's backward sorts every entry it is given: drop the padding
        keep = value != 0
        counts = keep.sum(1)
        out = nn.functional.embedding_bag(index[keep], table, torch.cumsum(counts, 0) - counts,
                                          mode="sum", per_sample_weights=value[keep])  # fmt: skip
    if bias is None:
        return out
    bias = bias.reshape(-1, table.shape[1])
    return out + (bias[0] if bias_index is None else bias[bias_index.reshape(-1).long()])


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


if HAVE_NUMBA:
    # no fastmath: the sums of index_add_ over the entries in row order, bit for bit

    @numba.njit(nogil=True, cache=True, boundscheck=False)
    def _dot_rows(index, value, offset, weight, out):
        # out[r] = sum_w value[r, w] * weight[offset[r] + index[r, w]]; returns the first row
        # that would read outside weight (-1: none), leaving it and the rows after unwritten
        size = weight.shape[0]
        for r in range(index.shape[0]):
            base = offset[r]
            m = _width(value, r)
            for k in range(m):
                j = base + index[r, k]
                if j < 0 or j >= size:
                    return r
            acc = out.dtype.type(0.0)
            for k in range(m):
                acc += weight[base + index[r, k]] * value[r, k]
            out[r] = acc
        return -1

    @numba.njit(nogil=True, cache=True, boundscheck=False)
    def _dot_scatter(index, value, offset, grad, out):
        # out[offset[r] + index[r, w]] += grad[r] * value[r, w], entries in row order
        for r in range(index.shape[0]):
            base, g = offset[r], grad[r]
            for k in range(_width(value, r)):
                out[base + index[r, k]] += g * value[r, k]


class _SparseDotRows(torch.autograd.Function):
    """:class:`_SparseDot` over the ``(N, W)`` entries with two compiled loops (no mask, no
    gathered copies): the same sums, a fifth of the time on a 2,000-row batch."""

    @staticmethod
    def forward(ctx, weight, index, value, offset):
        out = weight.new_empty(index.shape[0])
        bad = _dot_rows(index.numpy(), value.numpy(), offset.numpy(),
                        weight.detach().numpy(), out.numpy())  # fmt: skip
        if bad >= 0:
            read = (index[bad][value[bad] != 0] + offset[bad]).tolist()
            raise IndexError(
                f"row {bad}: observation_index + offset reads entries {read} of a weight of "
                f"{weight.shape[0]}"
            )
        ctx.save_for_backward(index, value, offset)
        ctx.size = weight.shape[0]
        return out

    @staticmethod
    def backward(ctx, grad):
        index, value, offset = ctx.saved_tensors
        out = grad.new_zeros(ctx.size)
        _dot_scatter(index.numpy(), value.numpy(), offset.numpy(), grad.contiguous().numpy(),
                     out.numpy())  # fmt: skip
        return out, None, None, None


def sparse_dot(
    index: torch.Tensor, value: torch.Tensor, weight: torch.Tensor, offset: torch.Tensor
) -> torch.Tensor:
    """``out[n] = sum_w value[n, w] * weight[offset[n] + index[n, w]]`` for a 1-D ``weight``
    (a linear critic's stacked rows), ``(N,)``."""
    index, value = _rows(index, value)
    n, w = index.shape
    if (HAVE_NUMBA and weight.device.type == "cpu" and weight.dtype == torch.float32
            and weight.is_contiguous() and not value.requires_grad):  # fmt: skip
        off = offset.reshape(-1).long().contiguous()
        return _SparseDotRows.apply(weight, index.contiguous(), value.contiguous(), off)
    index = index + offset.reshape(-1, 1)
    rows = torch.arange(n, device=index.device)[:, None].expand(n, w)
    if torch.is_grad_enabled() and weight.requires_grad:
        keep = value != 0
        return _SparseDot.apply(weight, index[keep], rows[keep], value[keep], n)
    return _SparseDot.apply(weight, index.reshape(-1), rows.reshape(-1), value.reshape(-1), n)
