"""Continuous subpolicies routed by sketch symbol (arXiv 1611.01796, §3, for the cliff world of
§4.2).

In a continuous world ``A+ = A x {go, STOP}`` is two action entries (see
:class:`~torchrl_sketch.sketch.ContinuousSketchEnv`): ``"action"`` (the torques,
``[-1, 1]^d``) and ``"stop"`` (0/1). Each symbol ``b`` owns a subpolicy ``pi_b`` made of

- a bounded Gaussian over the torques: ``a = clip(mu_b(s) + sigma_b * eps, -1, 1)``, the
  *clipped Normal*: a density inside ``(-1, 1)`` plus point masses at the bounds
  (``Phi((-1 - mu) / sigma)`` and ``1 - Phi((1 - mu) / sigma)``), so the stored action is the
  one the world runs and its log-probability is exact; ``sigma_b`` is a learned,
  state-independent scale per symbol;
- a 2-way STOP head (logits ``[go, stop]``; the STOP logit's bias starts at ``stop_bias``, -3
  by default as in the authors' discrete agent).

The joint log-probability, used by the policy gradient and PPO's ratio, is

    log pi_b(stop, a | s) = log p_b(stop | s) + (1 - stop) * log p_b(a | s)

(the torques of a STOP step are not run, so they carry no likelihood). All subpolicies are
stacked weights applied by symbol (:mod:`torchrl_sketch.modules.routed`).

Pieces: :class:`ContinuousSubpolicyStack`, :class:`ContinuousSketchPolicy` (the symbol-named
TensorDictModule: save / load / freeze by name), :class:`ClippedNormalStop` (the joint
distribution) and :class:`ContinuousSketchActor` (writes ``action``, ``stop`` and
``action_log_prob``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from tensordict import TensorDictBase
from tensordict.nn import (
    InteractionType,
    TensorDictModule,
    TensorDictModuleBase,
    interaction_type,
)
from tensordict.utils import NestedKey
from torch import nn

from torchrl_sketch.modules.norm import RunningNorm
from torchrl_sketch.modules.routed import RoutedStack, SymbolRouted, grouped

__all__ = [
    "ContinuousSubpolicyStack",
    "ContinuousSketchPolicy",
    "ClippedNormalStop",
    "ContinuousSketchActor",
]

_ACTIVATIONS = {"tanh": torch.tanh, "relu": torch.relu}
_HALF_LOG_2PI_E = 0.5 * math.log(2 * math.pi * math.e)
_HALF_LOG_2PI = 0.5 * math.log(2 * math.pi)


# ---------------------------------------------------------------------- the subpolicies
class ContinuousSubpolicyStack(RoutedStack):
    """``n_symbols`` MLPs with stacked weights: observation -> (loc, scale, STOP logits).

    Args:
        n_symbols: number of subpolicies.
        in_dim: observation features.
        action_dim: torques (8 for the ant).
        hidden: hidden layer sizes (an int for one layer).
        stop_bias: initial bias of the STOP logit (the go logit's is 0): -3 as in the paper's
            discrete agent.
        log_std_init: initial ``log sigma`` of every torque.
        min_std: a floor under every ``sigma``: ``sigma = min_std + exp(log_std)`` (the
            parameter is initialised so that ``sigma`` starts at ``exp(log_std_init)``), so
            the torque noise cannot collapse while gradients still reach ``log_std``. 0: off.
        activation: ``"tanh"`` or ``"relu"``.
        out_scale: scale of the last layer's initial weights (small: near-zero initial means
            and a STOP probability near ``sigmoid(stop_bias)`` everywhere).
    """

    def __init__(
        self,
        n_symbols: int,
        in_dim: int,
        action_dim: int,
        hidden: int | Sequence[int] = (64, 64),
        stop_bias: float = -3.0,
        log_std_init: float = -0.5,
        activation: str = "tanh",
        out_scale: float = 0.01,
        min_std: float = 0.0,
    ) -> None:
        super().__init__(n_symbols)
        hidden = [int(hidden)] if isinstance(hidden, int) else [int(h) for h in hidden]
        if activation not in _ACTIVATIONS:
            raise ValueError(
                f"activation={activation!r} unknown; expected one of {list(_ACTIVATIONS)}"
            )
        if min(n_symbols, in_dim, action_dim, *hidden) < 1:
            raise ValueError(
                f"n_symbols={n_symbols}, in_dim={in_dim}, action_dim={action_dim}, "
                f"hidden={hidden} must all be positive"
            )
        self.n_symbols, self.in_dim, self.action_dim = n_symbols, in_dim, action_dim
        self.hidden, self.activation = hidden, activation
        sizes = [in_dim, *hidden, action_dim + 2]
        self.weights, self.biases = nn.ParameterList(), nn.ParameterList()
        for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
            k = a**-0.5  # nn.Linear's initialisation, one per symbol
            w = torch.empty(n_symbols, a, b).uniform_(-k, k)
            bias = torch.empty(n_symbols, b).uniform_(-k, k)
            if i == len(sizes) - 2:
                w *= out_scale
                bias.zero_()
                bias[:, action_dim + 1] = stop_bias
            self.weights.append(nn.Parameter(w))
            self.biases.append(nn.Parameter(bias))
        self.min_std = float(min_std)
        if not 0.0 <= self.min_std < math.exp(float(log_std_init)):
            raise ValueError(
                f"min_std={min_std} must be in [0, exp(log_std_init)) = [0, {math.exp(log_std_init):.4g})"
            )
        init = math.log(math.exp(float(log_std_init)) - self.min_std)
        self.log_std = nn.Parameter(torch.full((n_symbols, action_dim), init))
        self._watch_frozen()

    def stop_head(self) -> list[tuple[nn.Parameter, slice]]:
        """The parameters of every subpolicy's STOP head (its ``[go, stop]`` logits):
        ``(parameter, columns)`` pairs, the columns along the parameter's last dimension."""
        cols = slice(self.action_dim, self.action_dim + 2)
        return [(self.weights[-1], cols), (self.biases[-1], cols)]

    def forward(
        self, observation: torch.Tensor, symbol: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        batch = observation.shape[:-1]
        x = observation.reshape(-1, self.in_dim).float()
        sym = self.check_symbols(symbol, x.shape[0], batch)
        act = _ACTIVATIONS[self.activation]
        last = len(self.weights) - 1

        def mlp(h: torch.Tensor, s: int) -> torch.Tensor:
            for i, (w, b) in enumerate(zip(self.weights, self.biases)):
                h = torch.addmm(b[s], h, w[s])
                if i < last:
                    h = act(h)
            return h

        if x.shape[0] == 0:
            out = x.new_zeros(0, self.action_dim + 2)
        else:
            out = grouped(x, sym, self.n_symbols, mlp)
        loc, logits = out[:, : self.action_dim], out[:, self.action_dim :]
        scale = self.log_std[sym].exp() + self.min_std if sym.numel() else loc.new_ones(loc.shape)
        d = self.action_dim
        return loc.view(*batch, d), scale.view(*batch, d), logits.view(*batch, 2)


class _Normalized(nn.Module):
    """``stack(norm(observation), symbol)``."""

    def __init__(self, norm: RunningNorm, stack: ContinuousSubpolicyStack) -> None:
        super().__init__()
        self.norm, self.stack = norm, stack

    def forward(self, observation: torch.Tensor, symbol: torch.Tensor):
        return self.stack(self.norm(observation), symbol)


class ContinuousSketchPolicy(SymbolRouted, TensorDictModule):
    """One continuous subpolicy per sketch symbol, routed by the ``symbol`` key (paper §3).

    Reads ``observation`` and ``symbol``; writes ``loc``, ``scale`` (the Gaussian over the
    torques, before clipping) and ``stop_logits`` (``[go, stop]``). Wrap it in
    :class:`ContinuousSketchActor` to sample.

    Args:
        symbols: symbol names (index order, as ``ContinuousSketchEnv.symbols``).
        in_dim: observation features.
        action_dim: torques per action.
        hidden, stop_bias, log_std_init, activation, min_std: see
            :class:`ContinuousSubpolicyStack`.
        norm: the observation statistics (shared with a critic); ``None``: a new one.
        in_keys: ``[observation key, symbol key]``; out_keys: ``[loc, scale, stop logits]``.

    Examples:
        >>> from torchrl_sketch.envs import CliffEnv
        >>> from torchrl_sketch.sketch import ContinuousSketchEnv
        >>> env = ContinuousSketchEnv(CliffEnv(batch_size=[4], seed=0))
        >>> policy = ContinuousSketchPolicy(env.symbols, 56, 8)
        >>> td = policy(env.reset())
        >>> td["loc"].shape, td["stop_logits"].shape
        (torch.Size([4, 8]), torch.Size([4, 2]))
    """

    def __init__(
        self,
        symbols: Sequence[str],
        in_dim: int,
        action_dim: int,
        hidden: int | Sequence[int] = (64, 64),
        stop_bias: float = -3.0,
        log_std_init: float = -0.5,
        activation: str = "tanh",
        norm: RunningNorm | None = None,
        min_std: float = 0.0,
        in_keys: Sequence[NestedKey] = ("observation", "symbol"),
        out_keys: Sequence[NestedKey] = ("loc", "scale", "stop_logits"),
    ) -> None:
        symbols = self._check_symbols(symbols)
        stack = ContinuousSubpolicyStack(
            len(symbols), in_dim, action_dim, hidden, stop_bias, log_std_init, activation,
            min_std=min_std,
        )  # fmt: skip
        norm = RunningNorm(in_dim) if norm is None else norm
        super().__init__(_Normalized(norm, stack), in_keys=list(in_keys), out_keys=list(out_keys))
        self.symbols = symbols

    @property
    def stack(self) -> ContinuousSubpolicyStack:
        return self.module.stack

    @property
    def norm(self) -> RunningNorm:
        return self.module.norm


# ---------------------------------------------------------------------- the joint distribution
class ClippedNormalStop:
    """The distribution of one sample of ``A+ = A x {go, STOP}``: (clipped Normal, STOP flag).

    ``a = clip(loc + scale * eps, low, high)`` per torque (independent), ``stop ~
    Categorical(stop_logits)`` with ``stop_logits = [go, stop]``.

    Args:
        loc, scale: ``(..., d)`` mean and standard deviation before clipping.
        stop_logits: ``(..., 2)``.
        low, high: the torque bounds.
    """

    def __init__(
        self,
        loc: torch.Tensor,
        scale: torch.Tensor,
        stop_logits: torch.Tensor,
        low: float = -1.0,
        high: float = 1.0,
    ) -> None:
        self.loc, self.scale, self.low, self.high = loc, scale, float(low), float(high)
        self.stop_log_probs = torch.log_softmax(stop_logits, -1)

    @property
    def stop_prob(self) -> torch.Tensor:
        return self.stop_log_probs[..., 1].exp()

    def sample(self) -> tuple[torch.Tensor, torch.Tensor]:
        """``(action, stop)``: torques in ``[low, high]`` and a long 0/1 flag."""
        with torch.no_grad():
            a = torch.normal(self.loc, self.scale).clamp(self.low, self.high)
            stop = torch.multinomial(self.stop_log_probs.exp().reshape(-1, 2), 1)
            return a, stop.reshape(self.loc.shape[:-1])

    @property
    def mode(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The most likely STOP flag and the clipped mean torques."""
        return self.loc.clamp(self.low, self.high), self.stop_log_probs.argmax(-1)

    def action_log_prob(self, action: torch.Tensor) -> torch.Tensor:
        """``log p(a)`` summed over torques: density inside the bounds, tail mass at them."""
        a = action.to(self.loc.dtype)
        z = (a - self.loc) / self.scale
        inside = -0.5 * z.pow(2) - self.scale.log() - _HALF_LOG_2PI
        below = torch.special.log_ndtr((self.low - self.loc) / self.scale)
        above = torch.special.log_ndtr((self.loc - self.high) / self.scale)
        lp = torch.where(a <= self.low, below, torch.where(a >= self.high, above, inside))
        return lp.sum(-1)

    def log_prob(self, action: torch.Tensor, stop: torch.Tensor) -> torch.Tensor:
        """``log p(stop) + (1 - stop) * log p(a)`` (paper §3 over ``A+``; see the module doc)."""
        stop = stop.reshape(self.loc.shape[:-1]).long()
        lp_stop = self.stop_log_probs.gather(-1, stop.unsqueeze(-1)).squeeze(-1)
        go = (1 - stop).to(lp_stop.dtype)
        lp_a = self.action_log_prob(action.reshape(self.loc.shape))
        return lp_stop + go * torch.where(stop == 0, lp_a, torch.zeros_like(lp_a))

    def entropy(self) -> torch.Tensor:
        """``H(stop) + p(go) * H(N(loc, scale))`` (the Gaussian's entropy, before clipping)."""
        p = self.stop_log_probs.exp()
        h_stop = -(p * self.stop_log_probs).sum(-1)
        h_gauss = (self.scale.log() + _HALF_LOG_2PI_E).sum(-1)
        return h_stop + p[..., 0] * h_gauss


class ContinuousSketchActor(TensorDictModuleBase):
    """Samples ``A+`` from a :class:`ContinuousSketchPolicy` and writes its joint log-prob.

    Writes ``action`` (torques in the bounds), ``stop`` (long 0/1) and ``action_log_prob``
    (``log p(stop) + (1 - stop) log p(a)``, the behaviour log-prob PPO's ratio needs). Under
    ``set_exploration_type(DETERMINISTIC | MODE | MEAN | MEDIAN)`` it takes the mode (clipped
    mean torques, the likelier STOP flag); otherwise (also with no exploration type set) it
    samples. :meth:`get_dist` gives the :class:`ClippedNormalStop` of a tensordict.

    Examples:
        >>> from torchrl_sketch.envs import CliffEnv
        >>> from torchrl_sketch.sketch import ContinuousSketchEnv
        >>> env = ContinuousSketchEnv(CliffEnv(batch_size=[2], seed=0))
        >>> actor = ContinuousSketchActor(ContinuousSketchPolicy(env.symbols, 56, 8))
        >>> td = env.rollout(3, actor, break_when_any_done=False)
        >>> td["action"].shape, td["stop"].shape, td["action_log_prob"].shape
        (torch.Size([2, 3, 8]), torch.Size([2, 3]), torch.Size([2, 3]))
    """

    def __init__(
        self,
        policy: ContinuousSketchPolicy,
        low: float = -1.0,
        high: float = 1.0,
        action_key: NestedKey = "action",
        stop_key: NestedKey = "stop",
        log_prob_key: NestedKey = "action_log_prob",
    ) -> None:
        super().__init__()
        if not low < high:
            raise ValueError(f"action bounds low={low}, high={high}: expected low < high")
        self.policy, self.low, self.high = policy, float(low), float(high)
        self.action_key, self.stop_key, self.log_prob_key = action_key, stop_key, log_prob_key
        self.in_keys = list(policy.in_keys)
        self.out_keys = [action_key, stop_key, log_prob_key]

    def get_dist(self, tensordict: TensorDictBase) -> ClippedNormalStop:
        loc, scale, logits = self.policy.module(*(tensordict.get(k) for k in self.policy.in_keys))
        return ClippedNormalStop(loc, scale, logits, self.low, self.high)

    def log_prob(self, tensordict: TensorDictBase) -> torch.Tensor:
        """Joint log-prob of the ``action`` and ``stop`` entries of ``tensordict``."""
        dist = self.get_dist(tensordict)
        return dist.log_prob(tensordict.get(self.action_key), tensordict.get(self.stop_key))

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        dist = self.get_dist(tensordict)
        mode = interaction_type() not in (None, InteractionType.RANDOM)
        action, stop = dist.mode if mode else dist.sample()
        tensordict.set(self.action_key, action.detach())
        tensordict.set(self.stop_key, stop.detach())
        tensordict.set(self.log_prob_key, dist.log_prob(action, stop).detach())
        return tensordict
