"""A checkpoint stored as its difference from the run's state at update 0, for carrying.

A crafting run's sparse first layers hold a row per (symbol, feature); the rows that training
never touched keep their initial random values, which no compressor can shrink. Stored XOR the
same tensor at update 0 (rebuilt from the checkpoint's own config and seed by a fresh
:class:`~torchrl_sketch.trainer.loop.Trainer`) those rows become zeros and compress away.
Only the networks are stored so (``policy``, ``critic``, ``learner``); everything else stays as
it is. Each XOR'd tensor's SHA-1 is kept, and :func:`undelta` refuses a result that differs
from the original in one bit (a code change between save and restore that moved the
initialisation, say): lossless or an error, never a silently different run.
"""

from __future__ import annotations

import copy
import hashlib
from typing import Any

import torch

FORMAT = "xor-update0"
SECTIONS = ("policy", "critic", "learner")


class DeltaError(RuntimeError):
    pass


def initial_state(ckpt: dict[str, Any]) -> dict[str, Any]:
    """The state the run of ``ckpt`` had before its first update: a fresh trainer from the
    checkpoint's config (its seed included). The caller's torch RNG is left as it was."""
    from torchrl_sketch.trainer.checkpoint import trainer_state
    from torchrl_sketch.trainer.loop import Trainer

    if "config" not in ckpt:
        raise DeltaError("the checkpoint holds no config to rebuild its update-0 state from")
    cfg = copy.deepcopy(ckpt["config"])
    if cfg.get("collector", {}).get("mode") == "distributed":
        raise DeltaError("collector.mode=distributed: rebuilding it would start Ray workers")
    cfg["checkpoint"] = {**cfg.get("checkpoint", {}), "resume": None, "init": None}
    rng = torch.get_rng_state()
    try:
        trainer = Trainer(cfg, run_dir=None)
        try:
            state = trainer_state(trainer)
            return {k: state[k] for k in SECTIONS}
        finally:
            trainer.shutdown()
    finally:
        torch.set_rng_state(rng)


def _bytes(t: torch.Tensor) -> torch.Tensor:
    return t.detach().contiguous().reshape(-1).view(torch.uint8)


def _digest(t: torch.Tensor) -> str:
    return hashlib.sha1(_bytes(t).numpy().tobytes()).hexdigest()


def _xor(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    return (_bytes(a) ^ _bytes(b)).view(a.dtype).reshape(a.shape)


def _alike(a: Any, b: Any) -> bool:
    return (isinstance(a, torch.Tensor) and isinstance(b, torch.Tensor) and a.numel() > 0
            and a.shape == b.shape and a.dtype == b.dtype and a.layout == torch.strided
            and b.layout == torch.strided and not a.is_quantized)  # fmt: skip


def _walk(a: Any, b: Any, path: str, done: dict[str, str], undo: bool) -> Any:
    """``a`` with each tensor that has a like one at the same place in ``b`` XOR'd with it;
    ``done`` collects their paths and digests (of the original: ``a``'s before, the result
    after, when ``undo``)."""
    if isinstance(a, torch.Tensor):
        if undo:
            if path not in done:
                return a
            if not _alike(a, b):
                raise DeltaError(f"{path}: the update-0 state has no like tensor to undo with")
            out = _xor(a, b)
            if _digest(out) != done[path]:
                raise DeltaError(
                    f"{path}: restored tensor differs from the saved one (the update-0 state "
                    "rebuilt here is not the one it was saved against: restore with the code "
                    "that saved it)"
                )
            return out
        if not _alike(a, b):
            return a
        done[path] = _digest(a)
        return _xor(a, b)
    if isinstance(a, dict):
        other = b if isinstance(b, dict) else {}
        return type(a)((k, _walk(v, other.get(k), f"{path}/{k}", done, undo))
                       for k, v in a.items())  # fmt: skip
    if isinstance(a, (list, tuple)):
        other = b if isinstance(b, (list, tuple)) and len(b) == len(a) else [None] * len(a)
        return type(a)(_walk(v, w, f"{path}/{i}", done, undo)
                       for i, (v, w) in enumerate(zip(a, other)))  # fmt: skip
    return a


def delta(ckpt: dict[str, Any], init: dict[str, Any] | None = None) -> dict[str, Any]:
    """``ckpt`` with its networks XOR their update-0 values (``init``: rebuilt when None)."""
    init = initial_state(ckpt) if init is None else init
    done: dict[str, str] = {}
    state = dict(ckpt)
    for k in SECTIONS:
        if k in ckpt:
            state[k] = _walk(ckpt[k], init.get(k), k, done, undo=False)
    return {"carry_format": FORMAT, "xor": done, "state": state}


def undelta(saved: dict[str, Any], init: dict[str, Any] | None = None) -> dict[str, Any]:
    """The checkpoint that :func:`delta` was given, bit for bit, or :class:`DeltaError`."""
    if saved.get("carry_format") != FORMAT:
        raise DeltaError(f"carry_format={saved.get('carry_format')!r}: expected {FORMAT!r}")
    state = dict(saved["state"])
    init = initial_state(state) if init is None else init
    for k in SECTIONS:
        if k in state:
            state[k] = _walk(state[k], init.get(k), k, saved["xor"], undo=True)
    return state
