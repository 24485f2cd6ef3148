"""Logging and plots of a run: TorchRL's loggers (wandb offline by default, CSV) and the
learning-curve PNG written beside the checkpoint."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

__all__ = ["LOGGERS", "make_logger", "log_scalars", "plot_learning_curve"]

LOGGERS = ("wandb", "csv", "none")


def make_logger(logger_cfg, run_dir: Path | None):
    """The logger of ``logger_cfg.backend`` writing under ``run_dir`` (None: no logger)."""
    backend = logger_cfg.backend
    if backend not in LOGGERS:
        raise ValueError(f"unknown logger {backend!r}; valid: {list(LOGGERS)}")
    if backend == "none" or run_dir is None:
        return None
    from torchrl.record.loggers import CSVLogger, WandbLogger

    if backend == "csv":
        return CSVLogger(exp_name=logger_cfg.exp_name, log_dir=str(run_dir / "logs"))
    os.environ.setdefault("WANDB_SILENT", "true")
    return WandbLogger(
        exp_name=logger_cfg.exp_name, offline=logger_cfg.mode == "offline",
        save_dir=str(run_dir), project=logger_cfg.project,
    )  # fmt: skip


def log_scalars(logger, values: Mapping[str, float], step: int) -> None:
    """Logs every value at ``step`` (env steps); nothing without a logger."""
    if logger is not None:
        for k, v in values.items():
            logger.log_scalar(k, float(v), step=step)


def plot_learning_curve(
    history: Sequence[Mapping[str, Any]],
    task_names: Sequence[str],
    path: Path,
    title: str,
    x: str = "episodes",
    xlabel: str = "training episodes",
    legend: str = "lower right",
) -> Path | None:
    """Writes completion per task and its mean against ``history``'s ``x`` to ``path``."""
    if not history:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    xs = [h[x] for h in history]
    for name in task_names:
        ax.plot(xs, [h["per_task"][name] for h in history], lw=1, alpha=0.6, label=name)
    ax.plot(xs, [h["completion"] for h in history], "k-", lw=2.5, label="mean")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("task completion")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2, loc=legend)
    ax.set_title(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
