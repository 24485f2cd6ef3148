"""Modular subpolicies over a continuous action (Andreas, Klein & Levine 2017, arXiv 1611.01796,
§3 and the cliff world of §4.2; SPEC §5-6).

In a continuous world ``A+ = A x {go, STOP}`` is two action entries (see
:class:`~torchrl_sketch.sketch_continuous.ContinuousSketchEnv`): ``"action"`` (the torques,
``[-1, 1]^d``) and ``"stop"`` (0/1). Each symbol ``b`` owns a subpolicy ``pi_b`` made of

- a bounded Gaussian over the torques: ``a = clip(mu_b(s) + sigma_b * eps, -1, 1)``, the
  *clipped Normal*: a density inside ``(-1, 1)`` plus point masses at the bounds
  (``Phi((-1 - mu) / sigma)`` and ``1 - Phi((1 - mu) / sigma)``), so the stored action is the
  one the world runs and its log-probability is exact; ``sigma_b`` is a learned,
  state-independent scale per symbol;
- a 2-way STOP head (logits ``[go, stop]``; the STOP logit's bias is -3 at init by default,
  as in the authors' discrete agent; ``recipe=cliff`` sets -7 for its 500-step subtasks).

The joint log-probability, used by the policy gradient and PPO's ratio, is

    log pi_b(stop, a | s) = log p_b(stop | s) + (1 - stop) * log p_b(a | s)

(the torques of a STOP step are not run, so they carry no likelihood). All subpolicies are
stacked weights, applied by symbol with one matrix product per symbol present (as
:class:`~torchrl_sketch.policy.SubpolicyStack`), never a loop over samples.

Pieces: :class:`RunningNorm` (observation standardization, shared by actor and critic),
:class:`ContinuousSubpolicyStack`, :class:`ContinuousSketchPolicy` (the symbol-named
TensorDictModule: save / load / freeze by name), :class:`ClippedNormalStop` (the joint
distribution), :class:`ContinuousSketchActor` (writes ``action``, ``stop`` and
``action_log_prob``), :class:`TaskMLPCritic`, :class:`ContinuousSketchLoss` (the decoupled
actor-critic / PPO loss over the joint action) and :func:`make_continuous_agent` (all of it
from a trainer config).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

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

from torchrl_sketch.config import cfg_get as _cfg
from torchrl_sketch.critic import critic_steps, make_critic, value_group
from torchrl_sketch.loss import SketchActorCriticLoss
from torchrl_sketch.policy import _grouped
from torchrl_sketch.sparse import nonzero_features

__all__ = [
    "RunningNorm",
    "ContinuousSubpolicyStack",
    "ContinuousSketchPolicy",
    "ClippedNormalStop",
    "ContinuousSketchActor",
    "TaskMLPCritic",
    "ContinuousSketchLoss",
    "make_continuous_agent",
    "make_mlp_critic",
]

_ACTIVATIONS = {"tanh": torch.tanh, "relu": torch.relu}
_HALF_LOG_2PI_E = 0.5 * math.log(2 * math.pi * math.e)
_HALF_LOG_2PI = 0.5 * math.log(2 * math.pi)
NORM_KEY = "__obs_norm__"  # where save_subpolicies keeps the observation statistics


# ---------------------------------------------------------------------- observation statistics
class RunningNorm(nn.Module):
    """Per-feature running mean and variance of observations, ``(x - mean) / std`` clipped.

    Starts as the identity (no samples); :meth:`update` merges a batch (Chan et al.'s
    parallel update; a no-op with ``enabled=False``, which keeps the identity). Only buffers: it is saved with the modules that hold it
    and never trained by the optimizer.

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


# ---------------------------------------------------------------------- the subpolicies
class ContinuousSubpolicyStack(nn.Module):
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
        super().__init__()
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
        self.register_buffer("frozen", torch.zeros(n_symbols, dtype=torch.bool))
        for p in self.parameters():
            p.register_hook(self._mask_frozen)

    def _mask_frozen(self, grad: torch.Tensor) -> torch.Tensor:
        if not self.frozen.any():
            return grad
        keep = (~self.frozen).to(grad.dtype).view(-1, *([1] * (grad.ndim - 1)))
        return grad * keep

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
        sym = symbol.reshape(-1).long()
        if x.shape[0] != sym.shape[0]:
            raise ValueError(
                f"observation batch {tuple(batch)} and symbol batch {tuple(symbol.shape)} differ"
            )
        if sym.numel() and (sym.min() < 0 or sym.max() >= self.n_symbols):
            bad = sym[(sym < 0) | (sym >= self.n_symbols)][0].item()
            raise ValueError(f"symbol {bad} outside 0..{self.n_symbols - 1}")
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
            out = _grouped(x, sym, self.n_symbols, mlp)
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


class ContinuousSketchPolicy(TensorDictModule):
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
        >>> from torchrl_sketch.sketch_continuous import ContinuousSketchEnv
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
        symbols = list(symbols)
        if len(set(symbols)) != len(symbols) or not symbols:
            raise ValueError(f"symbols must be distinct and non-empty, got {symbols}")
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

    def _index(self, name: str) -> int:
        if name not in self.symbols:
            raise ValueError(f"unknown symbol {name!r}; this policy's symbols: {self.symbols}")
        return self.symbols.index(name)

    def subpolicy_state(self, name: str) -> dict[str, torch.Tensor]:
        """The weights of the subpolicy of ``name`` (copies; keys as the stack's parameters)."""
        i = self._index(name)
        return {k: p[i].detach().clone() for k, p in self.stack.named_parameters()}

    def load_subpolicy(self, name: str, state: Mapping[str, torch.Tensor]) -> None:
        """Overwrites the subpolicy of ``name`` with ``state`` (from :meth:`subpolicy_state`)."""
        i = self._index(name)
        params = dict(self.stack.named_parameters())
        for k, p in params.items():
            if k not in state or state[k].shape != p[i].shape:
                got = None if k not in state else tuple(state[k].shape)
                raise ValueError(
                    f"subpolicy state for {name!r}: {k} has shape {got}, expected {tuple(p[i].shape)}"
                )
        with torch.no_grad():
            for k, p in params.items():
                p[i].copy_(state[k])

    def freeze(self, *names: str, frozen: bool = True) -> None:
        """Stops (or, with ``frozen=False``, restarts) gradient flow into the named subpolicies."""
        for name in names:
            self.stack.frozen[self._index(name)] = frozen

    def save_subpolicies(self, path: str, names: Sequence[str] | None = None) -> None:
        """Saves the named subpolicies (default: all) and the observation statistics to ``path``."""
        names = self.symbols if names is None else list(names)
        for n in names:
            self._index(n)
        state: dict[str, Any] = {n: self.subpolicy_state(n) for n in names}
        state[NORM_KEY] = {k: v.clone() for k, v in self.norm.state_dict().items()}
        torch.save(state, path)

    def load_subpolicies(
        self, path: str, names: Sequence[str] | None = None, load_norm: bool = True
    ) -> list[str]:
        """Loads subpolicies saved by :meth:`save_subpolicies` (``weights_only``).

        With ``load_norm`` the saved observation statistics replace this policy's (the
        subpolicies were trained on inputs standardized by them). Returns the names loaded.
        """
        saved = torch.load(path, weights_only=True)
        norm = saved.pop(NORM_KEY, None)
        names = list(saved) if names is None else list(names)
        missing = [n for n in names if n not in saved]
        if missing:
            raise ValueError(f"{path} holds no subpolicy for {missing}; it has {sorted(saved)}")
        for n in names:
            self.load_subpolicy(n, saved[n])
        if load_norm and norm is not None:
            self.norm.load_state_dict(norm)
        return names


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
        >>> from torchrl_sketch.sketch_continuous import ContinuousSketchEnv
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
        obs, sym = (tensordict.get(k) for k in self.policy.in_keys)
        loc, scale, logits = self.policy.module(obs, sym)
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


# ---------------------------------------------------------------------- critic and loss
class TaskMLPCritic(nn.Module):
    """``c_tau(s)``: an MLP over the (standardized) state with one output per task (paper §3's
    task-conditioned critic, with a hidden layer: the ant's value is far from linear).

    ``variant="state"`` has one output shared by every task. ``n_steps > 1``: one output per
    (task, sketch position), and ``forward`` takes the ``sketch_step`` too. ``(N, 1)`` from
    ``(N, in_dim)`` and ``(N,)``. ``sparse=True`` computes the first layer from the non-zero
    features only (an ``embedding_bag``, as the subpolicies' sparse first layer: the crafting
    world's wide one-hot features); it takes no observation standardization.
    """

    def __init__(
        self,
        in_dim: int,
        n_tasks: int,
        hidden: int | Sequence[int] = (64, 64),
        variant: str = "task+state",
        norm: RunningNorm | None = None,
        n_steps: int = 1,
        sparse: bool = False,
    ) -> None:
        super().__init__()
        if variant not in ("task+state", "state"):
            raise ValueError(
                f"MLP critic variant {variant!r} unknown; expected 'task+state' or 'state' "
                "(the 'task' and 'none' critics ignore the state: use the linear critic)"
            )
        hidden = [int(hidden)] if isinstance(hidden, int) else [int(h) for h in hidden]
        if int(n_steps) < 1:
            raise ValueError(f"critic n_steps={n_steps}: expected >= 1 (1: not per sketch step)")
        self.variant, self.n_tasks, self.n_steps = variant, n_tasks, int(n_steps)
        self.norm = RunningNorm(in_dim) if norm is None else norm
        layers: list[nn.Module] = []
        for a, b in zip([in_dim, *hidden[:-1]], hidden):
            layers += [nn.Linear(a, b), nn.Tanh()]
        outputs = (n_tasks if variant == "task+state" else 1) * self.n_steps
        layers.append(nn.Linear(hidden[-1], outputs))
        self.sparse = bool(sparse)
        if self.sparse:  # the first Linear as a (features, hidden) table for embedding_bag
            if self.norm.enabled:
                raise ValueError("a sparse MLP critic reads the raw features: pass a disabled norm")
            first = layers.pop(0)
            self.first_weight = nn.Parameter(first.weight.detach().t().contiguous())
            self.first_bias = nn.Parameter(first.bias.detach().clone())
        self.net = nn.Sequential(*layers)
        self.per_task = variant == "task+state"

    def value_rows(self) -> list[str]:
        """Names of the parameters with one row per value function (the output layer's)."""
        last = len(self.net) - 1
        return [f"net.{last}.weight", f"net.{last}.bias"]

    def forward(
        self, observation: torch.Tensor, task: torch.Tensor, sketch_step: torch.Tensor | None = None
    ) -> torch.Tensor:
        batch = observation.shape[:-1]
        x = observation.reshape(-1, observation.shape[-1])
        if self.sparse:
            f = nonzero_features(x)
            pre = nn.functional.embedding_bag(
                f.cols, self.first_weight, f.offsets, mode="sum", per_sample_weights=f.values
            )
            out = self.net(pre + self.first_bias)
        else:
            out = self.net(self.norm(x))
        g = value_group(task, sketch_step, self.per_task, self.n_steps)
        if out.shape[1] > 1:
            out = out.gather(1, g[:, None])
        return out.reshape(*batch, 1)


def make_mlp_critic(
    in_dim: int,
    n_tasks: int,
    hidden: int | Sequence[int],
    variant: str = "task+state",
    norm: RunningNorm | None = None,
    n_steps: int = 1,
    sparse: bool = False,
) -> TensorDictModule:
    """:class:`TaskMLPCritic` as a TensorDictModule reading ``observation``, ``task`` (and
    ``sketch_step`` when ``n_steps > 1``) and writing ``state_value``."""
    return TensorDictModule(
        TaskMLPCritic(in_dim, n_tasks, hidden, variant, norm, n_steps, sparse=sparse),
        in_keys=["observation", "task"] + (["sketch_step"] if n_steps > 1 else []),
        out_keys=["state_value"],
    )


class ContinuousSketchLoss(SketchActorCriticLoss):
    """:class:`~torchrl_sketch.loss.SketchActorCriticLoss` over the joint ``(action, stop)``.

    The same terms (eq. 2-3, PPO's clipped surrogate with ``clip_epsilon``, forced STOPs left
    out, advantage standardization, any TorchRL value estimator); ``log pi(a_i | s_i)`` is the
    joint ``log p(stop) + (1 - stop) log p(a)`` of :class:`ClippedNormalStop` and the entropy
    bonus its :meth:`~ClippedNormalStop.entropy`. The actor must have ``get_dist`` returning a
    :class:`ClippedNormalStop` (:class:`ContinuousSketchActor`).
    """

    @dataclass
    class _AcceptedKeys(SketchActorCriticLoss._AcceptedKeys):
        """Keys read by the loss (the discrete loss's, plus ``stop``); see :meth:`set_keys`."""

        stop: NestedKey = "stop"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys

    @property
    def in_keys(self):
        if self._in_keys is None:
            keys = [*SketchActorCriticLoss.in_keys.fget(self), self.tensor_keys.stop]
            self._in_keys = list(dict.fromkeys(keys))
        return self._in_keys

    @in_keys.setter
    def in_keys(self, value):
        self._in_keys = value

    def _log_prob_and_entropy(
        self, tensordict: TensorDictBase
    ) -> tuple[torch.Tensor, torch.Tensor]:
        dist = self.actor_network.get_dist(tensordict)
        keys = self.tensor_keys
        log_prob = dist.log_prob(tensordict.get(keys.action), tensordict.get(keys.stop))
        return log_prob, dist.entropy()


# ---------------------------------------------------------------------- from a config


def make_continuous_agent(
    cfg: Mapping, env: Any
) -> tuple[ContinuousSketchPolicy, ContinuousSketchActor, TensorDictModule]:
    """Policy, actor and critic for a continuous sketch env from the trainer config ``cfg``.

    Reads ``agent.hidden`` (an int or a list: the subpolicy MLP), ``agent.stop_bias``,
    ``agent.log_std_init``, ``agent.min_std``, ``agent.activation``, ``agent.obs_norm`` (standardize observations
    with running statistics, shared by actor and critic), ``agent.critic`` and
    ``agent.critic_hidden`` (a list: an MLP critic, :class:`TaskMLPCritic`; empty or null: the
    paper's linear critic of :func:`~torchrl_sketch.critic.make_critic`) and
    ``agent.critic_per_step`` (one value function per sketch position).
    """

    obs_dim = env.observation_spec["observation"].shape[-1]
    spec = env.full_action_spec["action"]
    action_dim = spec.shape[-1]
    low, high = float(spec.space.low.min()), float(spec.space.high.max())
    norm = RunningNorm(obs_dim, enabled=bool(_cfg(cfg, "agent.obs_norm", True)))
    policy = ContinuousSketchPolicy(
        env.symbols,
        obs_dim,
        action_dim,
        hidden=_cfg(cfg, "agent.hidden", (64, 64)),
        stop_bias=float(_cfg(cfg, "agent.stop_bias", -3.0)),
        log_std_init=float(_cfg(cfg, "agent.log_std_init", -0.5)),
        min_std=float(_cfg(cfg, "agent.min_std", 0.0)),
        activation=_cfg(cfg, "agent.activation", "tanh"),
        norm=norm,
    )
    actor = ContinuousSketchActor(policy, low, high)
    variant = _cfg(cfg, "agent.critic", "task+state")
    critic_hidden = _cfg(cfg, "agent.critic_hidden")
    n_steps = critic_steps(cfg, env)
    if critic_hidden:
        critic = make_mlp_critic(
            obs_dim, len(env.task_names), critic_hidden, variant, policy.norm, n_steps
        )
    else:
        critic = make_critic(variant, obs_dim, len(env.task_names), n_steps=n_steps)
    return policy, actor, critic
