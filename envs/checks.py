"""Checks at the boundary, written once for the worlds and the sketch layers: batch sizes,
task distributions and discrete actions. Bad input is refused here, naming the value (and
its row) and what was expected, before any world or compiled kernel sees it."""

from __future__ import annotations

from collections.abc import Sequence

import torch

__all__ = [
    "check_batch_size",
    "check_probs",
    "check_row_probs",
    "sample_tasks",
    "sample_row_tasks",
    "check_discrete_action",
]


def check_batch_size(batch_size: int | Sequence[int] | torch.Size) -> torch.Size:
    """Returns ``batch_size`` as a one-dimensional ``torch.Size`` of at least one env.

    Raises:
        ValueError: if the batch size is not one positive integer.
    """
    if isinstance(batch_size, int):
        batch_size = [batch_size]
    size = torch.Size(batch_size)
    if len(size) != 1 or size[0] < 1:
        raise ValueError(
            f"batch_size={list(size)} is not supported: expected one dimension with at least "
            "one env, e.g. batch_size=[1024]"
        )
    return size


def check_probs(probs: torch.Tensor | Sequence[float], n: int, what: str) -> torch.Tensor:
    """Validates a probability vector over ``n`` items (any non-negative weights, sum > 0)."""
    p = torch.as_tensor(probs, dtype=torch.float32).detach().flatten()
    if p.numel() != n:
        raise ValueError(f"{what} has {p.numel()} entries, expected one per task ({n})")
    if not torch.isfinite(p).all() or (p < 0).any() or p.sum() <= 0:
        raise ValueError(
            f"{what}={p.tolist()} is not a distribution: expected finite non-negative weights "
            "with a positive sum"
        )
    return p / p.sum()


def check_row_probs(probs: torch.Tensor, rows: int, n: int, what: str) -> torch.Tensor:
    """Validates one probability vector over ``n`` items per row, ``(rows, n)``, as
    :func:`check_probs` each row (naming the first bad row); returns them normalised."""
    p = torch.as_tensor(probs, dtype=torch.float32).detach()
    if p.shape != (rows, n):
        raise ValueError(
            f"{what} of shape {tuple(p.shape)}: expected ({n},) for every row or ({rows}, {n}), "
            "one distribution per row"
        )
    bad = ~torch.isfinite(p).all(1) | (p < 0).any(1) | ~(p.sum(1) > 0)
    if bad.any():
        i = int(bad.nonzero()[0])
        raise ValueError(
            f"{what}[{i}]={p[i].tolist()} is not a distribution: expected finite non-negative "
            "weights with a positive sum in every row"
        )
    return p / p.sum(1, keepdim=True)


def sample_tasks(probs: torch.Tensor, n: int, generator: torch.Generator) -> torch.Tensor:
    """Draws ``n`` task indices from ``probs`` (on the generator's device)."""
    return torch.multinomial(probs, n, replacement=True, generator=generator)


def sample_row_tasks(probs: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """Draws one task index per row of ``probs`` ``(N, n)``, each from its own row."""
    if not probs.shape[0]:
        return torch.zeros(0, dtype=torch.long, device=probs.device)
    return torch.multinomial(probs, 1, generator=generator).reshape(-1)


def check_discrete_action(
    action: torch.Tensor,
    n: int,
    batch_size: Sequence[int] | torch.Size,
    device: torch.device | None = None,
) -> torch.Tensor:
    """Returns a discrete action as long ``batch_size``, refusing anything else by name.

    Args:
        action: one action index per row: an integer tensor, or a float one holding exact
            integers (as some TorchRL specs produce); any shape with ``prod(batch_size)``
            entries.
        n: the number of actions (``|A|`` for a world, ``|A| + 1`` with STOP).
        batch_size: the env's batch size ``(B,)``.
        device: the env's device (``None``: not checked).

    Returns:
        ``action`` as long ``(B,)``.

    Raises:
        TypeError: a bool or complex action, or not a tensor.
        ValueError: the wrong number of entries, another device, a non-finite or fractional
            value, or a value outside ``0..n-1``, naming the value and its row.
    """
    if not isinstance(action, torch.Tensor):
        raise TypeError(f"action must be a tensor of action indices, got {type(action).__name__}")
    shape = torch.Size(batch_size)
    if action.numel() != shape.numel():
        raise ValueError(
            f"action of shape {tuple(action.shape)}: expected one action index per env, "
            f"shape {tuple(shape)}"
        )
    if device is not None and action.device != device:
        raise ValueError(f"action on {action.device}: expected the env's device {device}")
    if action.dtype == torch.bool or action.is_complex():
        raise TypeError(f"action of dtype {action.dtype}: expected integer indices 0..{n - 1}")
    a = action.reshape(shape)
    if a.dtype.is_floating_point:
        bad = ~torch.isfinite(a) | (a != a.round())
        if bad.any():
            row = int(bad.nonzero()[0, 0])
            raise ValueError(
                f"action {a[row].item():g} (row {row}) is not an action index: expected "
                f"integers 0..{n - 1}"
            )
    lo, hi = torch.aminmax(a)
    if lo < 0 or hi >= n:
        row = int(((a < 0) | (a >= n)).nonzero()[0, 0])
        bad = a[row].item()
        raise ValueError(
            f"action {int(bad)} is outside the action space: expected 0..{n - 1} (row {row})"
        )
    return a.long()
