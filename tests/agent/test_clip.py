"""The trainer's gradient clipping: torch's, bit for bit, without the pass that multiplies by 1."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from torchrl_sketch.optim import clip_grad_norm_


@pytest.mark.parametrize("scale", [1e-3, 0.3, 1.0, 3.0, 1e3])
def test_same_gradients_and_norm_as_torch(scale):
    g = torch.Generator().manual_seed(0)
    ours = [nn.Parameter(torch.zeros(s)) for s in [(7, 5), (5,), (3, 2)]]
    theirs = [nn.Parameter(torch.zeros(s)) for s in [(7, 5), (5,), (3, 2)]]
    for a, b in zip(ours, theirs):
        a.grad = torch.randn(a.shape, generator=g) * scale
        b.grad = a.grad.clone()
    ours[2].grad = theirs[2].grad = None  # a parameter without a gradient
    before = [a.grad.clone() for a in ours[:2]]
    n_ours = clip_grad_norm_(ours, 1.0)
    n_theirs = nn.utils.clip_grad_norm_(theirs, 1.0)
    assert torch.equal(n_ours, n_theirs)
    for a, b in zip(ours[:2], theirs[:2]):
        assert torch.equal(a.grad, b.grad)
    if float(n_theirs) < 1.0:  # left as they were
        assert all(torch.equal(a.grad, b) for a, b in zip(ours[:2], before))
    else:  # clipped to the bound
        total = torch.cat([p.grad.flatten() for p in ours[:2]]).norm()
        assert float(total) == pytest.approx(1.0, rel=1e-5)
