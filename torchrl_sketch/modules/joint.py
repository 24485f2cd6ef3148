"""The Joint baseline's policy (arXiv 1611.01796, §4.3 (d)): one network for every task.

Its input is the state features plus an encoding of the whole sketch and of the position in it
(:class:`SketchEncoding`: a one-hot symbol per sketch position, padded positions all zero, and
a one-hot position), so the policy knows the task's plan and how far along it is, but there is
no routing: every sample runs the same weights, whatever its ``symbol``. The network is the
modular agent's subpolicy (a one-symbol stack) over the wider input, so the discrete and the
continuous worlds, the sparse first layer and the STOP head all carry over.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict.nn import TensorDictModule
from torch import nn

from torchrl_sketch.modules.gaussian import ContinuousSubpolicyStack
from torchrl_sketch.modules.norm import RunningNorm
from torchrl_sketch.modules.policy import SubpolicyStack
from torchrl_sketch.modules.routed import RoutedStack
from torchrl_sketch.modules.sparse import feature_keys

__all__ = ["SketchEncoding", "SymbolEncoding", "JointNet", "JointPolicy", "ContinuousJointPolicy"]


class SketchEncoding(nn.Module):
    """A sketch and a position as a 0/1 vector of ``max_len * n_symbols + max_len`` features.

    Column ``p * n_symbols + b`` is 1 where the sketch's position ``p`` holds symbol ``b``
    (padded positions, symbol ``n_symbols``, have no 1); column ``max_len * n_symbols + p`` is
    1 at the current position ``p`` (clamped to the last one).

    Examples:
        >>> enc = SketchEncoding(n_symbols=3, max_len=2)
        >>> enc.dense(torch.tensor([[2, 3]]), torch.tensor([1])).tolist()
        [[0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]]
    """

    n_inputs = 2  # reads (sketch, sketch_step)

    def __init__(self, n_symbols: int, max_len: int) -> None:
        super().__init__()
        if n_symbols < 1 or max_len < 1:
            raise ValueError(f"n_symbols={n_symbols}, max_len={max_len}: both must be positive")
        self.n_symbols, self.max_len = int(n_symbols), int(max_len)
        self.dim = self.max_len * self.n_symbols + self.max_len

    def _check(self, sketch: torch.Tensor, step: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        if sketch.shape[-1] != self.max_len:
            raise ValueError(
                f"sketch of length {sketch.shape[-1]}: this encoding takes {self.max_len} positions"
            )
        sketch, step = sketch.reshape(-1, self.max_len).long(), step.reshape(-1).long()
        if sketch.shape[0] != step.shape[0]:
            raise ValueError(f"{sketch.shape[0]} sketches and {step.shape[0]} sketch steps")
        if sketch.numel() and (sketch.min() < 0 or sketch.max() > self.n_symbols):
            raise ValueError(f"sketch symbols must lie in 0..{self.n_symbols} (padding)")
        return sketch, step

    def index(self, sketch: torch.Tensor, step: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The encoding's non-zeros: columns ``(N, max_len + 1)`` and values (0 for padding,
        whose column is then 0)."""
        sketch, step = self._check(sketch, step)
        real = sketch < self.n_symbols
        pos = torch.arange(self.max_len, device=sketch.device) * self.n_symbols
        cols = torch.where(real, pos + sketch, torch.zeros_like(sketch))
        at = self.max_len * self.n_symbols + step.clamp(0, self.max_len - 1)
        index = torch.cat([cols, at[:, None]], 1)
        value = torch.cat([real.float(), torch.ones_like(at, dtype=torch.float)[:, None]], 1)
        return index, value

    def dense(self, *inputs: torch.Tensor) -> torch.Tensor:
        """The encoding of the ``n_inputs`` entries as float rows ``(N, dim)``."""
        index, value = self.index(*inputs)
        return value.new_zeros(index.shape[0], self.dim).scatter_add_(1, index, value)


class SymbolEncoding(SketchEncoding):
    """The current symbol and the symbols left after it, as ``n_symbols + max_len`` 0/1
    features: column ``b`` for symbol ``b``, column ``n_symbols + k`` for ``k`` symbols left
    (clamped to ``0..max_len - 1``). The Q automaton's finite-state memory: with it the
    value of a state can tell how much of the task remains.

    Examples:
        >>> enc = SymbolEncoding(n_symbols=3, max_len=2)
        >>> enc.dense(torch.tensor([1]), torch.tensor([[1, 2]]), torch.tensor([0])).tolist()
        [[0.0, 1.0, 0.0, 0.0, 1.0]]
    """

    n_inputs = 3  # reads (symbol, sketch, sketch_step)

    def __init__(self, n_symbols: int, max_len: int) -> None:
        super().__init__(n_symbols, max_len)
        self.dim = self.n_symbols + self.max_len

    def index(
        self, symbol: torch.Tensor, sketch: torch.Tensor, step: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        sketch, step = self._check(sketch, step)
        symbol = symbol.reshape(-1).long()
        if symbol.numel() and (symbol.min() < 0 or symbol.max() >= self.n_symbols):
            raise ValueError(f"symbols must lie in 0..{self.n_symbols - 1}")
        left = (sketch < self.n_symbols).sum(1) - step - 1
        left = self.n_symbols + left.clamp(0, self.max_len - 1)
        index = torch.stack([symbol, left], 1)
        return index, torch.ones(index.shape, device=index.device)


class JointNet(nn.Module):
    """A one-symbol stack over ``[features, encoding]``: ``forward(*features, *encoded)`` runs
    ``stack(*wide features, symbol 0)``, where ``encoded`` are the ``encoding.n_inputs``
    entries the encoding reads (``sketch, sketch_step`` for :class:`SketchEncoding`).

    Args:
        stack: a :class:`~torchrl_sketch.modules.routed.RoutedStack` of one symbol whose input
            width is ``in_dim + encoding.dim``.
        encoding: a :class:`SketchEncoding` or :class:`SymbolEncoding`.
        in_dim: state features.
        sparse: the features come as the world's non-zeros (index, value); the encoding's are
            appended to them.
        norm: running statistics standardizing the (dense) state features first, or None.
    """

    def __init__(
        self,
        stack: RoutedStack,
        encoding: SketchEncoding,
        in_dim: int,
        sparse: bool = False,
        norm: RunningNorm | None = None,
    ) -> None:
        super().__init__()
        if stack.n_symbols != 1:
            raise ValueError(f"the joint network is one stack entry, got {stack.n_symbols}")
        self.stack, self.encoding, self.norm = stack, encoding, norm
        self.in_dim, self.sparse = int(in_dim), bool(sparse)

    @staticmethod
    def _append(index, value, extra_index, extra_value) -> tuple[torch.Tensor, torch.Tensor]:
        """The rows' entries with ``extra`` placed right after each row's last non-zero and
        the padding after them. The sparse kernels stop at a row's last non-zero, so they read
        about 35 entries of a crafting row instead of all 120; the sum runs in the same order
        as with ``extra`` appended after the padding (which adds exact zeros)."""
        n, w = index.shape
        k = extra_index.shape[1]
        cols = torch.arange(1, w + 1, device=index.device)
        end = torch.where(value != 0, cols, torch.zeros_like(cols)).amax(1, keepdim=True)
        wide_index = torch.cat([index.long(), index.new_zeros(n, k, dtype=torch.long)], 1)
        wide_value = torch.cat([value.float(), value.new_zeros(n, k, dtype=torch.float)], 1)
        at = end + torch.arange(k, device=index.device)
        return wide_index.scatter_(1, at, extra_index), wide_value.scatter_(1, at, extra_value)

    def forward(self, *inputs: torch.Tensor):
        k = self.encoding.n_inputs
        features, encoded = inputs[:-k], inputs[-k:]
        if len(features) != (2 if self.sparse else 1):
            raise ValueError(
                f"the network reads {feature_keys(self.sparse)} and the {k} inputs of its "
                f"{type(self.encoding).__name__}, got {len(inputs)} inputs"
            )
        batch = features[0].shape[:-1]
        enc_index, enc_value = self.encoding.index(*encoded)
        n = enc_index.shape[0]
        if self.sparse:
            index, value = (f.reshape(n, f.shape[-1]) for f in features)
            wide = self._append(index, value, enc_index + self.in_dim, enc_value)
        else:
            x = features[0].reshape(n, self.in_dim).float()
            if self.norm is not None:
                x = self.norm(x)
            dense = x.new_zeros(n, self.encoding.dim).scatter_add_(1, enc_index, enc_value)
            wide = (torch.cat([x, dense], 1),)
        out = self.stack(*wide, torch.zeros(n, dtype=torch.long, device=enc_index.device))
        if isinstance(out, tuple):
            return tuple(o.reshape(*batch, *o.shape[1:]) for o in out)
        return out.reshape(*batch, *out.shape[1:])


class _JointModule(TensorDictModule):
    @property
    def stack(self) -> RoutedStack:
        return self.module.stack

    @property
    def encoding(self) -> SketchEncoding:
        return self.module.encoding


class JointPolicy(_JointModule):
    """The Joint baseline over a discrete world: logits over ``A+`` from the state features,
    the ``sketch`` and the ``sketch_step`` (never the ``symbol``).

    Args:
        n_symbols: the sketch vocabulary's size (``SketchEnv.n_symbols``).
        max_sketch_len: the padded sketch length (``SketchEnv.max_sketch_len``).
        in_dim, n_actions, hidden, stop_bias, first_layer: as
            :class:`~torchrl_sketch.modules.policy.SketchPolicy`.

    Examples:
        >>> from torchrl_sketch import SketchEnv
        >>> from torchrl_sketch.envs import CraftEnv
        >>> env = SketchEnv(CraftEnv(batch_size=[4]))
        >>> policy = JointPolicy(len(env.symbols), env.max_sketch_len, 1024, env.n_actions)
        >>> policy(env.reset())["logits"].shape
        torch.Size([4, 6])
    """

    def __init__(
        self,
        n_symbols: int,
        max_sketch_len: int,
        in_dim: int,
        n_actions: int,
        hidden: int = 128,
        stop_bias: float = -3.0,
        first_layer: str = "dense",
        out_keys: Sequence[str] = ("logits",),
    ) -> None:
        encoding = SketchEncoding(n_symbols, max_sketch_len)
        stack = SubpolicyStack(1, in_dim + encoding.dim, n_actions, hidden, stop_bias, first_layer)
        sparse = first_layer == "sparse"
        net = JointNet(stack, encoding, in_dim, sparse=sparse)
        in_keys = [*feature_keys(sparse), "sketch", "sketch_step"]
        super().__init__(net, in_keys=in_keys, out_keys=list(out_keys))


class ContinuousJointPolicy(_JointModule):
    """The Joint baseline over a continuous world: ``(loc, scale, stop logits)`` from the
    standardized observation, the ``sketch`` and the ``sketch_step``; use it in
    :class:`~torchrl_sketch.modules.gaussian.ContinuousSketchActor`.

    Args:
        n_symbols, max_sketch_len: as :class:`JointPolicy`.
        in_dim, action_dim, hidden, stop_bias, log_std_init, min_std, activation: as
            :class:`~torchrl_sketch.modules.gaussian.ContinuousSubpolicyStack`.
        norm: running observation statistics (``in_dim`` wide) or None.
    """

    def __init__(
        self,
        n_symbols: int,
        max_sketch_len: int,
        in_dim: int,
        action_dim: int,
        hidden: int | Sequence[int] = (64, 64),
        stop_bias: float = -3.0,
        log_std_init: float = -0.5,
        min_std: float = 0.0,
        activation: str = "tanh",
        norm: RunningNorm | None = None,
    ) -> None:
        encoding = SketchEncoding(n_symbols, max_sketch_len)
        stack = ContinuousSubpolicyStack(
            1, in_dim + encoding.dim, action_dim, hidden=hidden, stop_bias=stop_bias,
            log_std_init=log_std_init, activation=activation, min_std=min_std,
        )  # fmt: skip
        norm = RunningNorm(in_dim) if norm is None else norm
        net = JointNet(stack, encoding, in_dim, sparse=False, norm=norm)
        super().__init__(net, in_keys=["observation", "sketch", "sketch_step"],
                         out_keys=["loc", "scale", "stop_logits"])  # fmt: skip

    @property
    def norm(self) -> RunningNorm:
        return self.module.norm
