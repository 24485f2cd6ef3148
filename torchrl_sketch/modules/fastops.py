"""The hyperbolic tangent of the MLP critics, in a form that runs faster on the CPU.

:func:`tanh` (and the :class:`Tanh` module) computes it with numpy's SIMD ``tanh`` on CPU
float tensors, its gradient ``grad * (1 - y**2)`` as torch's own. torch's CPU ``tanh`` is
computed to about half an ulp and runs many times slower; numpy's is within about 1.5 ulp (a
test bounds it against float64), so the values differ from torch's in the last bit or so.
Other devices, dtypes and traced, compiled or vmapped tensors go to ``torch.tanh``.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

__all__ = ["tanh", "Tanh"]

_NUMPY_DTYPES = (torch.float32, torch.float64)


def _plain_cpu(x: torch.Tensor) -> bool:
    """A CPU tensor of torch's own (no subclass, no functorch wrapper, not being compiled)."""
    return (
        x.device.type == "cpu"
        and type(x) is torch.Tensor
        and not torch._C._functorch.is_functorch_wrapped_tensor(x)
        and not torch.compiler.is_compiling()
    )


def _numpy_tanh(x: torch.Tensor) -> torch.Tensor:
    return torch.from_numpy(np.tanh(x.detach().numpy()))


class _NumpyTanh(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x: torch.Tensor) -> torch.Tensor:
        y = _numpy_tanh(x)
        ctx.save_for_backward(y)
        return y

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> torch.Tensor:
        (y,) = ctx.saved_tensors
        return torch.ops.aten.tanh_backward(grad, y)


def tanh(x: torch.Tensor) -> torch.Tensor:
    """``tanh(x)``, through numpy on CPU float32/float64 tensors (see the module's docs)."""
    if x.dtype not in _NUMPY_DTYPES or not _plain_cpu(x):
        return torch.tanh(x)
    if torch.is_grad_enabled() and x.requires_grad:
        return _NumpyTanh.apply(x)
    return _numpy_tanh(x)


class Tanh(nn.Module):
    """:class:`torch.nn.Tanh` through :func:`tanh` (no parameters: a drop-in replacement whose
    state dict is the same)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return tanh(x)
