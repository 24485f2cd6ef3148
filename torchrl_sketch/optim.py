"""The authors' optimisation details (arXiv 1611.01796, released code ``models/modular_ac.py``,
``models/net.py``), in PyTorch.

- :class:`TFRMSprop`: TensorFlow 1's ``tf.train.RMSPropOptimizer``, whose mean-square
  accumulator starts at ones and whose epsilon sits inside the square root. PyTorch's
  ``RMSprop`` starts at zeros and adds epsilon outside: its first step is
  ``lr * sign(g) / sqrt(1 - decay)`` (about ``3.2 lr`` whatever the gradient), TF1's
  ``lr * g / sqrt(decay + (1 - decay) g^2)``.
- :func:`rescale_by_squared_norm_`: every gradient times ``min(1, 1 / sum ||g||^2)``: the
  *squared* global norm, as the authors' update computes it.
- :func:`uniform_unit_scaling_` and :func:`init_unit_scaling_`: TensorFlow 1's
  ``uniform_unit_scaling_initializer(factor=1.43)`` for every weight matrix, biases at zero.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

import numpy as np
import torch
from torch import nn

from torchrl_sketch.modules.critic import TaskCritic, TaskMLPCritic
from torchrl_sketch.modules.gaussian import ContinuousSubpolicyStack
from torchrl_sketch.modules.policy import SubpolicyStack
from torchrl_sketch.modules.sparse import HAVE_NUMBA, numba

__all__ = [
    "TFRMSprop",
    "clip_grad_norm_",
    "rescale_by_squared_norm_",
    "uniform_unit_scaling_",
    "init_unit_scaling_",
]

UNIT_SCALING_FACTOR = 1.43  # ``RELU_SCALE`` in the authors' models/net.py


class TFRMSprop(torch.optim.Optimizer):
    """RMSProp with TensorFlow 1 semantics (``tf.train.RMSPropOptimizer``'s dense update).

    Per parameter, with ``ms`` starting at ``initial_accumulator`` (TF1's ``"rms"`` slot is
    initialised to ones) and ``mom`` at zeros::

        ms  <- ms + (g * g - ms) * (1 - decay)        # = decay * ms + (1 - decay) * g^2
        mom <- momentum * mom + lr * g / sqrt(ms + epsilon)
        param <- param - mom

    (TF1's kernel ``ApplyRMSProp``; with ``momentum=0`` the update is
    ``lr * g / sqrt(ms + epsilon)``.) Defaults are TF1's: the authors call
    ``tf.train.RMSPropOptimizer(0.001)``.

    Args:
        params: parameters or parameter groups.
        lr: learning rate.
        decay: discount of the mean square (TF's ``decay``, PyTorch's ``alpha``).
        momentum: TF's momentum (0 in the authors' code).
        epsilon: added to the mean square under the square root.
        initial_accumulator: the mean square's initial value (TF1: 1.0).

    Examples:
        >>> p = nn.Parameter(torch.zeros(2))
        >>> opt = TFRMSprop([p], lr=0.1)
        >>> p.grad = torch.tensor([1.0, -2.0])
        >>> opt.step()  # ms = [1.0, 1.3]: steps of 0.1 / sqrt(ms)
        >>> [round(v, 4) for v in p.tolist()]
        [-0.1, 0.1754]
    """

    def __init__(
        self,
        params: Iterable[torch.Tensor] | Iterable[dict],
        lr: float = 1e-3,
        decay: float = 0.9,
        momentum: float = 0.0,
        epsilon: float = 1e-10,
        initial_accumulator: float = 1.0,
    ) -> None:
        if not lr >= 0.0:
            raise ValueError(f"lr={lr}: expected a learning rate >= 0")
        if not 0.0 <= decay < 1.0:
            raise ValueError(f"decay={decay}: expected a discount in [0, 1)")
        if not momentum >= 0.0:
            raise ValueError(f"momentum={momentum}: expected >= 0")
        if not epsilon >= 0.0 or not initial_accumulator >= 0.0:
            raise ValueError(
                f"epsilon={epsilon} and initial_accumulator={initial_accumulator}: expected >= 0"
            )
        defaults = dict(lr=lr, decay=decay, momentum=momentum, epsilon=epsilon,
                        initial_accumulator=initial_accumulator)  # fmt: skip
        super().__init__(params, defaults)

    @torch.no_grad()
    def step(self, closure: Callable[[], torch.Tensor] | None = None) -> torch.Tensor | None:
        loss = None
        if closure is not None:
            with torch.enable_grad():
                loss = closure()
        for group in self.param_groups:
            lr, decay, momentum = group["lr"], group["decay"], group["momentum"]
            for p in group["params"]:
                if p.grad is None:
                    continue
                g = _dense_grad(p)
                state = self.state[p]
                if not state:
                    state["step"] = 0
                    state["ms"] = torch.full_like(p, group["initial_accumulator"])
                ms = state["ms"]
                state["step"] += 1
                if _fusable(g, ms):  # one pass, the same float32 operations in the same order
                    _decay_mean_square(g.view(-1).numpy(), ms.view(-1).numpy(),
                                       np.float32(1.0 - decay))  # fmt: skip
                else:
                    ms.add_((g * g - ms) * (1.0 - decay))
                # torch's own sqrt: its vectorised float32 sqrt is not correctly rounded (up to
                # 0.75 ulp on AVX2), so a compiled one would change the result
                denom = (ms + group["epsilon"]).sqrt()
                if momentum == 0.0 and "mom" not in state:
                    p.addcdiv_(g, denom, value=-lr)
                    continue
                mom = state.setdefault("mom", torch.zeros_like(p))
                mom.mul_(momentum).addcdiv_(g, denom, value=lr)
                p.sub_(mom)
        return loss


def _fusable(g: torch.Tensor, ms: torch.Tensor) -> bool:
    return (HAVE_NUMBA and g.device.type == "cpu" and g.dtype == ms.dtype == torch.float32
            and g.is_contiguous() and ms.is_contiguous() and not g.requires_grad)  # fmt: skip


if HAVE_NUMBA:

    @numba.njit(nogil=True, cache=True, boundscheck=False)  # no fastmath: torch's rounding
    def _decay_mean_square(g, ms, c):
        # ms <- ms + (g * g - ms) * c, as ``ms.add_((g * g - ms) * c)`` rounds it in float32,
        # in one pass instead of four (and three temporaries: a 4 MB table's took 21 ms, this 2)
        for i in range(ms.shape[0]):
            gi = g[i]
            ms[i] = ms[i] + (gi * gi - ms[i]) * c


def _dense_grad(p: torch.Tensor) -> torch.Tensor:
    if p.grad.is_sparse:
        raise ValueError(
            f"a sparse gradient for a parameter of shape {tuple(p.shape)}: TF1's dense update "
            "(every accumulator decays at every step) needs a dense gradient"
        )
    return p.grad


def clip_grad_norm_(parameters: list[torch.Tensor], max_norm: float) -> torch.Tensor:
    """``torch.nn.utils.clip_grad_norm_``, bit for bit, without its multiplication by 1 where
    the norm is below ``max_norm``: torch multiplies every gradient by the clamped factor to
    spare an accelerator a synchronisation, which on the CPU is a pass over every parameter
    for nothing (a tenth of the update's time with large sparse tables)."""
    grads = [p.grad for p in parameters if p.grad is not None]
    if any(g.device.type != "cpu" for g in grads):
        return nn.utils.clip_grad_norm_(parameters, max_norm)
    total = nn.utils.get_total_norm(grads)
    if max_norm / (float(total) + 1e-6) < 1.0:  # torch's factor, clamped at 1
        nn.utils.clip_grads_with_norm_(parameters, max_norm, total)
    return total


def rescale_by_squared_norm_(parameters: Iterable[torch.Tensor] | torch.Tensor) -> torch.Tensor:
    """Multiplies every gradient by ``min(1, 1 / sq)``, ``sq = sum_p sum(grad_p ** 2)``.

    The authors' update (``models/modular_ac.py``: ``rescale = min(1., 1. / global_norm)``
    where ``global_norm`` sums the squared entries): the *squared* global norm, so a norm of 2
    scales by 1/4, where ``clip_grad_norm_(max_norm=1)`` would scale by 1/2. No host sync.

    Args:
        parameters: parameters (or one tensor) whose ``.grad`` is rescaled in place; those
            without a gradient are skipped.

    Returns:
        ``sq`` before the rescaling (a 0-d float tensor; 0 when no parameter has a gradient).

    Examples:
        >>> p = nn.Parameter(torch.zeros(2))
        >>> p.grad = torch.tensor([2.0, 0.0])
        >>> rescale_by_squared_norm_([p]).item(), p.grad.tolist()
        (4.0, [0.5, 0.0])
    """
    if isinstance(parameters, torch.Tensor):
        parameters = [parameters]
    params = [p for p in parameters if p.grad is not None]
    if not params:
        return torch.zeros(())
    grads = [_dense_grad(p) for p in params]
    device = grads[0].device
    sq = torch.stack([g.float().pow(2).sum().to(device) for g in grads]).sum()
    scale = sq.reciprocal().clamp(max=1.0)  # sq = 0: inf, clamped to 1
    for g in grads:
        g.mul_(scale.to(g.device, g.dtype))
    return sq


def uniform_unit_scaling_(
    weight: torch.Tensor,
    factor: float = UNIT_SCALING_FACTOR,
    fan_in: int | None = None,
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """Fills ``weight`` uniformly in ``[-limit, limit]``, ``limit = factor * sqrt(3 / fan_in)``.

    TF1's ``uniform_unit_scaling_initializer`` (``fan_in`` = the product of every dimension but
    the last of TF's ``(in, out)`` matrix); its standard deviation is ``factor / sqrt(fan_in)``.

    Args:
        weight: the tensor to fill in place (at least 2-D).
        factor: the scale (1.43 in the authors' code).
        fan_in: the input dimension; ``None``: ``weight.shape[1]``, which is the input
            dimension of ``nn.Linear``'s ``(out, in)`` weight, of a routed stack's
            ``(symbol, in, out)`` weights and of a linear critic's ``(function, in)`` rows.
        generator: the random generator (``None``: PyTorch's global one).

    Returns:
        ``weight``.

    Examples:
        >>> w = uniform_unit_scaling_(torch.empty(300, 400))
        >>> bool(w.abs().max() <= 1.43 * (3 / 400) ** 0.5)
        True
    """
    if fan_in is None:
        if weight.ndim < 2:
            raise ValueError(
                f"a weight of shape {tuple(weight.shape)}: pass fan_in= for a tensor under 2-D"
            )
        fan_in = weight.shape[1]
    limit = float(factor) * (3.0 / max(int(fan_in), 1)) ** 0.5
    with torch.no_grad():
        return weight.uniform_(-limit, limit, generator=generator)


def init_unit_scaling_(
    module: nn.Module,
    factor: float = UNIT_SCALING_FACTOR,
    generator: torch.Generator | None = None,
    strict: bool = False,
) -> list[str]:
    """The authors' initialisation for every weight of ``module``: unit scaling, biases at 0.

    Weights and their ``fan_in`` (TF's ``(in, out)`` matrix of each):

    - ``nn.Linear``: ``weight`` ``(out, in)``, fan_in ``shape[1]``;
    - the routed subpolicy stacks (:class:`~torchrl_sketch.modules.policy.SubpolicyStack`'s
      ``w1``/``w2``, :class:`~torchrl_sketch.modules.gaussian.ContinuousSubpolicyStack`'s
      ``weights``): ``(symbol, in, out)``, fan_in ``shape[1]``, each symbol's matrix on its own
      (the STOP-head columns of the last bias keep their value: -3 as the authors set it after
      initialising; a continuous stack's ``log_std`` is left alone);
    - :class:`~torchrl_sketch.modules.critic.TaskCritic`: ``weight`` ``(function, in)``, one
      ``(in, 1)`` matrix per row, fan_in ``shape[1]``;
    - :class:`~torchrl_sketch.modules.critic.TaskMLPCritic`'s sparse first layer
      ``first_weight`` ``(in, hidden)``: fan_in ``shape[0]``.

    Args:
        module: the module (a policy, a critic, a whole agent).
        factor: the scale (1.43 in the authors' code).
        generator: the random generator (``None``: PyTorch's global one).
        strict: raise where a parameter is none of the above (else it is left as it is).

    Returns:
        The qualified names of the parameters set (weights and biases).

    Examples:
        >>> from torchrl_sketch.modules import SketchPolicy
        >>> names = init_unit_scaling_(SketchPolicy(["a", "b"], 8, 5, hidden=4))
        >>> sorted(names)
        ['module.b1', 'module.b2', 'module.w1', 'module.w2']
    """
    done: list[str] = []
    seen: set[int] = set()
    for prefix, mod in module.named_modules():
        weights, biases, keep = _unit_scaling_layout(mod)
        for name, fan_dim in weights.items():
            w = mod.get_parameter(name)
            uniform_unit_scaling_(w, factor, w.shape[fan_dim], generator)
        with torch.no_grad():
            for name in biases:
                b = mod.get_parameter(name)
                kept = [(cols, b[..., cols].clone()) for p, cols in keep if p is b]
                b.zero_()
                for cols, value in kept:
                    b[..., cols] = value
        done += [f"{prefix}.{n}" if prefix else n for n in (*weights, *biases)]
        names = (*weights, *biases, *_left_alone(mod))
        seen.update(id(mod.get_parameter(n)) for n in names)
    unknown = [n for n, p in module.named_parameters() if id(p) not in seen]
    if strict and unknown:
        raise ValueError(f"init_unit_scaling_: no rule for the parameters {unknown}")
    return done


def _unit_scaling_layout(mod: nn.Module) -> tuple[dict[str, int], list[str], list]:
    """``(weight name -> fan_in dimension, bias names, STOP-head columns to keep)`` of the
    parameters ``mod`` owns itself."""
    if isinstance(mod, nn.Linear):
        return {"weight": 1}, (["bias"] if mod.bias is not None else []), []
    if isinstance(mod, SubpolicyStack):
        return {"w1": 1, "w2": 1}, ["b1", "b2"], mod.stop_head()
    if isinstance(mod, ContinuousSubpolicyStack):
        n = len(mod.weights)
        return ({f"weights.{i}": 1 for i in range(n)}, [f"biases.{i}" for i in range(n)],
                mod.stop_head())  # fmt: skip
    if isinstance(mod, TaskCritic):
        return ({"weight": 1} if mod.weight.shape[1] else {}), ["bias"], []
    if isinstance(mod, TaskMLPCritic) and mod.sparse:
        return {"first_weight": 0}, ["first_bias"], []
    return {}, [], []


def _left_alone(mod: nn.Module) -> set[str]:
    """Parameters with no weight-matrix rule that are meant to keep their value."""
    if isinstance(mod, ContinuousSubpolicyStack):
        return {"log_std"}
    if isinstance(mod, TaskCritic) and not mod.weight.shape[1]:
        return {"weight"}  # a critic that reads no state: a (rows, 0) weight
    return set()
