"""The critics' tanh through numpy: its values and gradient against torch's, its fallbacks."""

from __future__ import annotations

import numpy as np
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from torchrl_sketch.modules import fastops
from torchrl_sketch.modules.critic import TaskMLPCritic
from torchrl_sketch.modules.fastops import Tanh, tanh


def _ulps(got: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """|got - tanh(x)| in units of the last place of the float32 result (float64 reference)."""
    ref = torch.tanh(x.double())
    spacing = torch.from_numpy(np.spacing(ref.abs().float().numpy())).double()
    return (got.double() - ref).abs() / spacing


@settings(max_examples=60, deadline=None)
@given(
    rows=st.integers(0, 40),
    cols=st.integers(1, 70),
    scale=st.sampled_from([1e-6, 1e-2, 1.0, 3.0, 30.0]),
    seed=st.integers(0, 2**31 - 1),
)
def test_tanh_is_within_two_ulps_of_float64_and_its_gradient_is_torchs(rows, cols, scale, seed):
    g = torch.Generator().manual_seed(seed)
    x = (torch.randn(rows, cols, generator=g) * scale).requires_grad_()
    y = tanh(x)
    assert y.shape == x.shape and y.dtype == torch.float32 and y.grad_fn is not None
    if y.numel():
        assert float(_ulps(y.detach(), x.detach()).max()) <= 2.0
    w = torch.randn(rows, cols, generator=g)
    (y * w).sum().backward()
    # torch's gradient formula, grad * (1 - y^2), on the float64 derivative's scale
    want = w.double() * (1 - torch.tanh(x.detach().double()) ** 2)
    assert torch.allclose(x.grad.double(), want, rtol=1e-5, atol=1e-6)


def test_tanh_differs_from_torch_only_in_the_last_bits_over_a_wide_range():
    x = torch.cat([torch.linspace(-12, 12, 200_001), torch.randn(100_000) * 1e-3])
    got, want = tanh(x), torch.tanh(x)
    assert float(_ulps(got, x).max()) <= 2.0
    assert float((got - want).abs().max()) <= 2e-7
    assert torch.equal(tanh(torch.tensor([0.0, -0.0, float("inf"), -float("inf")])),
                       torch.tensor([0.0, -0.0, 1.0, -1.0]))  # fmt: skip
    assert torch.isnan(tanh(torch.tensor([float("nan")]))).all()


def test_tanh_keeps_float64_strided_and_no_grad_inputs():
    x = torch.randn(30, 8, dtype=torch.float64)
    assert tanh(x).dtype == torch.float64
    assert torch.allclose(tanh(x), torch.tanh(x), rtol=0, atol=1e-15)
    strided = torch.randn(8, 30).t()  # not contiguous
    assert torch.equal(tanh(strided), tanh(strided.contiguous()))
    with torch.no_grad():
        assert tanh(torch.randn(5, requires_grad=True)).grad_fn is None
    with torch.inference_mode():
        assert tanh(torch.randn(4, 3)).shape == (4, 3)


def test_tanh_falls_back_to_torch_where_numpy_cannot_take_the_tensor(monkeypatch):
    calls = []
    real = torch.tanh
    monkeypatch.setattr(fastops.torch, "tanh", lambda t: calls.append(t.dtype) or real(t))
    tanh(torch.randn(3, dtype=torch.bfloat16))
    tanh(torch.randn(3, dtype=torch.float16))
    assert calls == [torch.bfloat16, torch.float16]
    x = torch.randn(4, 3)
    batched = torch.vmap(tanh)(x)  # a functorch-wrapped tensor inside
    assert len(calls) == 3 and torch.equal(batched, real(x))
    tanh(torch.randn(3))  # a plain float32 CPU tensor: numpy, not torch
    assert len(calls) == 3


def test_the_mlp_critic_uses_it_and_keeps_nn_tanhs_state_dict():
    critic = TaskMLPCritic(6, 3, hidden=(5, 4))
    assert [type(m) for m in critic.net] == [torch.nn.Linear, Tanh, torch.nn.Linear, Tanh,
                                             torch.nn.Linear]  # fmt: skip
    reference = torch.nn.Sequential(torch.nn.Linear(6, 5), torch.nn.Tanh(), torch.nn.Linear(5, 4),
                                    torch.nn.Tanh(), torch.nn.Linear(4, 3))  # fmt: skip
    reference.load_state_dict(critic.net.state_dict())  # the same keys: checkpoints load
    x = torch.randn(20, 6)
    assert torch.allclose(critic.net(x), reference(x), atol=1e-6)
