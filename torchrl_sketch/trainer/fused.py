"""The runs of a population acting as one actor over blocks of rows
(:mod:`torchrl_sketch.trainer.population`): block ``s`` of the rows through run ``s``'s actor,
in one forward where the runs' actors can be fused (their stacks moved into one stack whose
blocks their parameters view), else one call per run."""

from __future__ import annotations

from collections.abc import Sequence
from copy import deepcopy

import torch
from tensordict import TensorDict, TensorDictBase
from torch import nn

__all__ = ["BlockActor", "fuse_actors", "fuse_option_actors"]


class BlockActor:
    """``actors[s]`` on rows ``s*n`` to ``(s+1)*n - 1`` of each call's TensorDict, writing
    their outputs into it.

    Args:
        actors: each run's actor.
        n: rows per run.
        fuse: one forward of all the rows where the actors allow it
            (:func:`fuse_option_actors`, then :func:`fuse_actors`), else one call per run.
        device: where the rows are (the fused sketch policy's symbol offsets live there).
    """

    def __init__(self, actors: Sequence, n: int, fuse: bool = True, device=None) -> None:
        self.actors, self.n = list(actors), int(n)
        self.fused, self._symbol_offset = None, None
        if not fuse:
            return
        self.fused = fuse_option_actors(self.actors)
        if self.fused is None and (plain := fuse_actors(self.actors)) is not None:
            per = self.actors[0].module[0].stack.n_symbols
            rows = torch.arange(len(self.actors) * self.n, device=device)
            self.fused, self._symbol_offset = plain, (rows // self.n) * per

    def __call__(self, td: TensorDictBase) -> TensorDictBase:
        f = self.fused
        if f is None:
            return _act_by_blocks(self.actors, self.n, td)
        inputs = {k: td.get(k) for k in f.in_keys}
        if self._symbol_offset is not None:  # a sketch policy: each row's symbol in its run's
            inputs["symbol"] = inputs["symbol"] + self._symbol_offset.view_as(inputs["symbol"])
        out = f(TensorDict(inputs, batch_size=td.batch_size, device=td.device))
        for k in f.out_keys:
            td.set(k, out.get(k))
        return td


def _act_by_blocks(actors: Sequence, n: int, td: TensorDictBase) -> TensorDictBase:
    """Each actor on its block of ``n`` rows (the entries it reads); outputs back into td."""
    outs = []
    for s, a in enumerate(actors):
        block = {k: td.get(k)[s * n : (s + 1) * n] for k in a.in_keys}
        outs.append(a(TensorDict(block, batch_size=[n], device=td.device)))
    for k in actors[0].out_keys:
        td.set(k, torch.cat([o.get(k) for o in outs], 0))
    return td


def _fuse_stacks(stacks: Sequence, fused_stack) -> None:
    """Moves the parameters of ``stacks`` (one shape) into ``fused_stack`` (a copy of the
    first), as blocks of ``len(stacks) * n_symbols`` symbols: each stack's parameters become
    views of its block (their values, gradients and optimizers untouched)."""
    per = stacks[0].n_symbols
    with torch.no_grad():
        for name in ("w1", "b1", "w2", "b2"):
            big = torch.cat([getattr(st, name).detach() for st in stacks], 0)
            for s, st in enumerate(stacks):
                getattr(st, name).data = big[s * per : (s + 1) * per]
            setattr(fused_stack, name, nn.Parameter(big, requires_grad=False))
    fused_stack.n_symbols = len(stacks) * per
    fused_stack.frozen = torch.zeros(fused_stack.n_symbols, dtype=torch.bool,
                                     device=fused_stack.frozen.device)  # fmt: skip


def fuse_option_actors(actors: Sequence):
    """One :class:`~torchrl_sketch.modules.OptionCriticActor` that computes each run's actor
    on its block of rows, or ``None`` where the actors are not all option-critic actors of one
    shape on a lean path (discrete options over sparse or dense features, values given the
    task; see :func:`fuse_actors` for how the parameters are shared). Its termination and option-value stacks hold one symbol
    per run, its intra-option stack ``runs x K`` symbols; the random draws are those of one
    actor over all the rows."""
    from torchrl_sketch.modules.options import OptionCriticActor
    from torchrl_sketch.modules.policy import SubpolicyStack

    def stacks(a):
        return (a.policy.termination, a.policy.intra, a.values.module.stack)

    def shape(a):
        if type(a) is not OptionCriticActor or not (a._lean() or a._dense_lean()) or a.runs != 1:
            return None
        if any(type(st) is not SubpolicyStack for st in stacks(a)):
            return None
        return (a.eps, a.policy.n_options, a.values.module.encoding.n_tasks,
                tuple(a.in_keys), tuple(a.out_keys),
                *((st.n_symbols, st.in_dim, st.n_actions, st.hidden, st.first_layer,
                   st.w1.device) for st in stacks(a)))  # fmt: skip

    shapes = {shape(a) for a in actors}
    if None in shapes or len(shapes) != 1:
        return None
    first = actors[0]
    policy, values = deepcopy(first.policy), deepcopy(first.values)
    fused = OptionCriticActor(policy, values, first.eps)
    for i, fst in enumerate(stacks(fused)):
        _fuse_stacks([stacks(a)[i] for a in actors], fst)
    fused.runs = len(actors)
    return fused


def fuse_actors(actors: Sequence):
    """One actor that computes each run's actor on its rows, or ``None`` where the actors are
    not all :class:`CategoricalActor` over a plain :class:`SketchPolicy` of the same shape.

    The runs' subpolicy stacks are moved into one stack of ``len(actors) * n_symbols``
    symbols: each run's parameters become views of its block of the fused stack's (their
    values, gradients and optimizers untouched), so the fused actor always reads the runs'
    current weights. Its symbol ``s * n_symbols + b`` is run ``s``'s symbol ``b``. (Saved
    state dicts are cloned: a view would save the fused storage.)
    """
    from torchrl_sketch.modules.policy import CategoricalActor, SketchPolicy, SubpolicyStack

    def shape(a):
        if type(a) is not CategoricalActor or type(a.module[0]) is not SketchPolicy:
            return None
        st = a.module[0].stack
        if type(st) is not SubpolicyStack or getattr(a.module[0], "norm", None) is not None:
            return None
        return (st.n_symbols, st.in_dim, st.n_actions, st.hidden, st.first_layer,
                tuple(a.module[0].in_keys), tuple(a.out_keys), st.w1.device)  # fmt: skip

    shapes = {shape(a) for a in actors}
    if None in shapes or len(shapes) != 1:
        return None
    fused = deepcopy(actors[0])
    _fuse_stacks([a.module[0].stack for a in actors], fused.module[0].stack)
    fused.module[0].symbols = [f"{s}:{b}" for s in range(len(actors))
                               for b in fused.module[0].symbols]  # fmt: skip
    return fused
