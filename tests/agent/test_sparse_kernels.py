"""The compiled sparse first layer against ``embedding_bag``: values, gradients, padding, threads."""

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from torch import nn

from torchrl_sketch.modules import sparse
from torchrl_sketch.modules.sparse import HAVE_NUMBA, embedding_sum

pytestmark = pytest.mark.skipif(not HAVE_NUMBA, reason="the compiled kernels need numba")


def _batch(n=700, w=20, d=50, s=3, h=16, seed=0):
    g = torch.Generator().manual_seed(seed)
    nnz = torch.randint(0, w + 1, (n, 1), generator=g)  # some rows all padding, some full
    value = torch.where(torch.arange(w) < nnz, torch.rand(n, w, generator=g) + 0.5, 0.0)
    index = torch.where(value != 0, torch.randint(0, d, (n, w), generator=g), 0)
    sym = torch.randint(0, s, (n,), generator=g)
    table = torch.randn(s * d, h, generator=g, requires_grad=True)
    bias = torch.randn(s, h, generator=g, requires_grad=True)
    return index, value, sym, table, bias, torch.randn(n, h, generator=g)


@pytest.mark.parametrize("threads", [1, 2])
def test_kernels_equal_embedding_bag_forward_and_backward(threads):
    index, value, sym, table, bias, grad = _batch()
    d = table.shape[0] // bias.shape[0]
    old = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        out = embedding_sum(index, value, table, sym * d, bias, sym)
        out.backward(grad)
    finally:
        torch.set_num_threads(old)
    t2, b2 = table.detach().clone().requires_grad_(), bias.detach().clone().requires_grad_()
    ref = nn.functional.embedding_bag(index + (sym * d)[:, None], t2, mode="sum",
                                      per_sample_weights=value) + b2[sym]  # fmt: skip
    ref.backward(grad)
    assert torch.allclose(out, ref, atol=1e-5)
    assert torch.allclose(table.grad, t2.grad, atol=1e-4)
    assert torch.allclose(bias.grad, b2.grad, atol=1e-4)
    # a zero value adds exactly nothing, wherever it stands: padding is free
    wide = (
        torch.cat([index, torch.zeros_like(index)], 1),
        torch.cat([value, torch.zeros_like(value)], 1),
    )
    with torch.no_grad():
        assert torch.equal(embedding_sum(*wide, table, sym * d, bias, sym), out.detach())


@pytest.mark.parametrize("threads", [1, 2])
def test_a_row_is_the_same_alone_as_in_a_batch_of_mixed_symbols(threads):
    # each row's sum is computed as it would be alone: batching, the split over threads and
    # the bounds check inside the kernel change no bit
    index, value, sym, table, bias, _ = _batch(n=1200)
    d = table.shape[0] // bias.shape[0]
    old = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        with torch.no_grad():
            out = embedding_sum(index, value, table, sym * d, bias, sym)
            alone = torch.cat([embedding_sum(index[r : r + 1], value[r : r + 1], table,
                                             sym[r : r + 1] * d, bias, sym[r : r + 1])
                               for r in range(index.shape[0])])  # fmt: skip
    finally:
        torch.set_num_threads(old)
    assert torch.equal(out, alone)


def test_without_offset_or_bias_and_the_fallback_agree(monkeypatch):
    index, value, _, table, _, grad = _batch(s=1)
    out = embedding_sum(index, value, table, None)
    out.backward(grad)
    fast_grad = table.grad.clone()
    table.grad = None
    monkeypatch.setattr(sparse, "HAVE_NUMBA", False)  # embedding_bag does the work
    slow = embedding_sum(index, value, table, None)
    slow.backward(grad)
    assert torch.allclose(out, slow, atol=1e-5)
    assert torch.allclose(fast_grad, table.grad, atol=1e-4)


def test_values_that_need_a_gradient_take_embedding_bag():
    index, value, sym, table, bias, grad = _batch()
    value.requires_grad_(True)
    out = embedding_sum(index, value, table, sym * 50, bias, sym)
    out.backward(grad)
    assert value.grad is not None and value.grad.abs().sum() > 0


def test_rows_outside_the_table_are_refused():
    index, value, sym, table, bias, _ = _batch()
    bad = index.clone()
    bad[0, 0], value[0, 0] = 50, 1.0  # past the 50 columns of symbol 2's block for row 0
    sym[0] = 2
    with pytest.raises(ValueError, match="rows .* of a table of 150 rows"):
        embedding_sum(bad, value, table, sym * 50, bias, sym)
    with pytest.raises(ValueError, match="bias_index 3 outside 0..2"):
        embedding_sum(index, value, table, sym * 50, bias, sym + 1)
    # padding past a row's last non-zero is never read, whatever index it holds
    pad = index.clone()
    value[0, 0] = 1.0
    value[0, -1], pad[0, -1] = 0.0, 10_000
    embedding_sum(pad, value, table, sym * 50, bias, sym)


def test_narrow_indices_give_the_same_rows_and_other_dtypes_are_refused():
    index, value, sym, table, bias, grad = _batch()
    out = embedding_sum(index, value, table, sym * 50, bias, sym)
    out.backward(grad)
    wide = table.grad.clone()
    table.grad = None
    for dtype in (torch.int16, torch.int32):  # the crafting world emits int16
        narrow = embedding_sum(index.to(dtype), value, table, sym * 50, bias, sym)
        narrow.backward(grad)
        assert torch.equal(narrow, out) and torch.equal(table.grad, wide)
        table.grad = None
    with pytest.raises(ValueError, match="dtype torch.float32: expected one of"):
        embedding_sum(index.float(), value, table, sym * 50, bias, sym)


def _torch_sparse_dot(index, value, weight, offset):
    # the index_add_ form the compiled sparse_dot replaced: the sums it must equal, bit for bit
    n, w = index.shape
    index = index.long() + offset.reshape(-1, 1)
    rows = torch.arange(n)[:, None].expand(n, w)
    keep = value != 0
    return sparse._SparseDot.apply(weight, index[keep], rows[keep], value[keep], n)


def test_sparse_dot_equals_index_add_bit_for_bit():
    index, value, sym, table, _, grad = _batch(n=900, d=64)
    weight = table.detach()[:, 0].contiguous().requires_grad_()  # one value function per symbol
    w2 = weight.detach().clone().requires_grad_()
    for narrow in (index, index.to(torch.int16)):
        out = sparse.sparse_dot(narrow, value, weight, sym * 64)
        ref = _torch_sparse_dot(index, value, w2, sym * 64)
        assert torch.equal(out, ref)
        (g1,) = torch.autograd.grad(out, weight, grad[:, 0])
        (g2,) = torch.autograd.grad(ref, w2, grad[:, 0])
        assert torch.equal(g1, g2)
    with torch.no_grad():  # the no-grad path reads the padding too: it adds exactly nothing
        assert torch.equal(sparse.sparse_dot(index, value, weight, sym * 64), ref.detach())


def test_sparse_dot_refuses_entries_outside_the_weight():
    index, value, sym, table, _, _ = _batch(n=50, d=64)
    weight = table.detach()[:, 0].contiguous()
    row = int((value != 0).any(1).nonzero()[0, 0])
    offset = sym * 64
    offset[row] = weight.shape[0]  # every entry of this row past the end
    with pytest.raises(IndexError, match=rf"row {row}: observation_index \+ offset reads"):
        sparse.sparse_dot(index, value, weight, offset)


def test_the_graph_free_path_gives_the_same_bits_and_the_same_refusals():
    # without a graph to record (no_grad, or tables that need no gradient) the kernel runs
    # without the autograd Function: the same sums, nothing recorded, the same checks
    index, value, sym, table, bias, _ = _batch()
    with_graph = embedding_sum(index, value, table, sym * 50, bias, sym)
    assert with_graph.requires_grad
    with torch.no_grad():
        free = embedding_sum(index, value, table, sym * 50, bias, sym)
    frozen = embedding_sum(index, value, table.detach(), sym * 50, bias.detach(), sym)
    assert not free.requires_grad and not frozen.requires_grad
    assert torch.equal(free, with_graph.detach()) and torch.equal(frozen, free)
    with torch.no_grad(), pytest.raises(ValueError, match="bias_index 3 outside 0..2"):
        embedding_sum(index, value, table, sym * 50, bias, sym + 1)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.sampled_from([0.0, -0.0, 1.0, -2.5, float("nan"), 1e-30]), min_size=1,
                max_size=40))  # fmt: skip
def test_a_rows_width_ends_at_its_last_non_zero(entries):
    # the kernels sum the entries up to a row's last non-zero (zeros inside included)
    value = np.array([entries, entries[::-1]], dtype=np.float32)
    for r in range(2):
        row = value[r]
        want = max((k + 1 for k in range(len(row)) if row[k] != 0.0), default=0)
        assert sparse._width(value, r) == want, row
