"""Running observation statistics, shared by a policy and its critic.

The ant's 56 features span very different scales (joint angles, velocities, the 0/1 tile
window); standardizing them with running statistics is the usual continuous-control practice
(beyond the paper, which uses linear critics on 0/1 features).
"""

from __future__ import annotations

import torch
from torch import nn

__all__ = ["RunningNorm"]


class RunningNorm(nn.Module):
    """Per-feature running mean and variance of observations, ``(x - mean) / std`` clipped.

    Starts as the identity (no samples); :meth:`update` merges a batch (Chan et al.'s
    parallel update; a no-op with ``enabled=False``, which keeps the identity). Only buffers:
    it is saved with the modules that hold it and never trained by the optimizer.

    Examples:
        >>> norm = RunningNorm(2)
        >>> norm.update(torch.tensor([[1.0, 10.0], [3.0, 30.0]]))
        >>> norm(torch.tensor([[2.0, 20.0]])).tolist()
        [[0.0, 0.0]]
    """

    def __init__(
        self, dim: int, clip: float = 10.0, eps: float = 1e-8, enabled: bool = True
    ) -> None:
        super().__init__()
        if dim < 1:
            raise ValueError(f"RunningNorm dim={dim} must be positive")
        self.clip, self.eps, self.enabled = float(clip), float(eps), bool(enabled)
        self.register_buffer("mean", torch.zeros(dim, dtype=torch.float64))
        self.register_buffer("var", torch.ones(dim, dtype=torch.float64))
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.count == 0:
            return x.float()
        mean, std = self.mean.float(), (self.var.float() + self.eps).sqrt()
        return ((x.float() - mean) / std).clamp(-self.clip, self.clip)

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        if not self.enabled:
            return
        x = x.detach().reshape(-1, self.mean.numel()).double().to(self.mean.device)
        n = x.shape[0]
        if n == 0:
            return
        b_mean, b_var = x.mean(0), x.var(0, unbiased=False)
        total = self.count + n
        delta = b_mean - self.mean
        m2 = self.var * self.count + b_var * n + delta.pow(2) * self.count * n / total
        self.mean += delta * n / total
        self.var.copy_(m2 / total)
        self.count.fill_(total)
