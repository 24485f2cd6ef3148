"""Logging and plots of a run: TorchRL's loggers (wandb offline by default, TensorBoard, CSV)
and the learning-curve PNG written beside the checkpoint."""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

__all__ = [
    "LOGGERS",
    "make_logger",
    "flat_config",
    "log_config",
    "log_scalars",
    "log_table",
    "close_logger",
    "sketch_lengths",
    "curve_data",
    "plot_learning_curve",
]

LOGGERS = ("wandb", "tensorboard", "csv", "none")


def make_logger(logger_cfg, run_dir: Path | None):
    """The logger of ``logger_cfg.backend`` writing under ``run_dir`` (None: no logger)."""
    backend = logger_cfg.backend
    if backend not in LOGGERS:
        raise ValueError(f"logger.backend={backend!r}: expected one of {list(LOGGERS)}")
    if backend == "none" or run_dir is None:
        return None
    from torchrl.record.loggers import CSVLogger, TensorboardLogger, WandbLogger

    if backend == "csv":
        return CSVLogger(exp_name=logger_cfg.exp_name, log_dir=str(run_dir / "logs"))
    if backend == "tensorboard":
        return TensorboardLogger(exp_name=logger_cfg.exp_name, log_dir=str(run_dir / "tb"))
    os.environ.setdefault("WANDB_SILENT", "true")
    return WandbLogger(
        exp_name=logger_cfg.exp_name, offline=logger_cfg.mode == "offline",
        save_dir=str(run_dir), project=logger_cfg.project,
    )  # fmt: skip


def flat_config(cfg) -> dict[str, Any]:
    """``cfg`` (a DictConfig or mapping) as one level of dotted keys with scalar values
    (lists and None as text), the form TensorBoard's hyperparameters take."""
    from omegaconf import DictConfig, OmegaConf

    data = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else cfg
    out: dict[str, Any] = {}

    def walk(node: Any, prefix: str) -> None:
        if isinstance(node, Mapping):
            for k, v in node.items():
                walk(v, f"{prefix}{k}.")
        elif isinstance(node, bool | int | float | str):
            out[prefix[:-1]] = node
        else:
            out[prefix[:-1]] = str(node)

    walk(data, "")
    return out


def log_config(logger, cfg) -> None:
    """Logs the run's whole config as its hyperparameters (wandb: nested, as the run's
    config; TensorBoard and CSV: flat dotted keys)."""
    if logger is None:
        return
    from omegaconf import DictConfig, OmegaConf

    if type(logger).__name__ == "WandbLogger":
        data = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else cfg
        logger.log_hparams(dict(data))
    else:
        logger.log_hparams(flat_config(cfg))


def log_scalars(logger, values: Mapping[str, float], step: int) -> None:
    """Logs every value at ``step`` (env steps) in one call: wandb writes one history row
    (a call per value cost 8 ms per update, one call 0.5 ms); nothing without a logger."""
    if logger is not None:
        logger.log_metrics({k: float(v) for k, v in values.items()}, step=step)


def log_table(
    logger, name: str, completion: Mapping[str, float], episodes: Mapping[str, int]
) -> None:
    """Logs the per-task table (task, completion, episodes): a wandb ``Table``, a text table
    for TensorBoard and CSV."""
    if logger is None:
        return
    rows = [(task, float(completion[task]), int(episodes[task])) for task in completion]
    if type(logger).__name__ == "WandbLogger":
        import wandb

        table = wandb.Table(columns=["task", "completion", "episodes"], data=rows)
        logger.experiment.log({name: table})
        return
    text = "| task | completion | episodes |\n|---|---|---|\n"
    text += "\n".join(f"| {t} | {c:.3f} | {e} |" for t, c, e in rows)
    logger.experiment.add_text(name, text)


def close_logger(logger) -> None:
    """Finishes the run cleanly: wandb's ``finish``, TensorBoard's and CSV's files flushed."""
    if logger is None:
        return
    kind = type(logger).__name__
    if kind == "WandbLogger":
        logger.experiment.finish()
    elif kind == "TensorboardLogger":
        logger.experiment.flush()
        logger.experiment.close()
    elif hasattr(logger.experiment, "flush"):
        logger.experiment.flush()


def sketch_lengths(env) -> dict[str, int]:
    """Each task's sketch length in the world's own task table (the Independent agent's
    one-symbol sketches do not change how long a task is)."""
    rules = getattr(getattr(env, "world", None), "rules", None)
    table = getattr(rules, "sketches", None) or env.sketches
    return {t: len(table.get(t, env.sketches[t])) for t in env.task_names}


def curve_data(
    history: Sequence[Mapping[str, Any]], task_names: Sequence[str], x: str = "episodes"
) -> dict[str, dict[str, list[float]]]:
    """What :func:`plot_learning_curve` draws: per series (``"mean"`` and each task) the
    periodic evaluations' ``x``/``y`` and the final evaluation's ``final_x``/``final_y`` apart,
    so the final one lands at its own x."""
    keys = {"mean": lambda h: h["completion"]}
    keys.update({n: (lambda h, n=n: h["per_task"][n]) for n in task_names})
    out = {}
    for name, key in keys.items():
        series = {"x": [], "y": [], "final_x": [], "final_y": []}
        for h in history:
            final = "final_" if h.get("final") else ""
            series[final + "x"].append(h[x])
            series[final + "y"].append(float(key(h)))
        out[name] = series
    return out


def plot_learning_curve(
    history: Sequence[Mapping[str, Any]],
    task_names: Sequence[str],
    path: Path,
    title: str,
    x: str = "episodes",
    xlabel: str = "training episodes",
    legend: str = "lower right",
    lengths: Mapping[str, int] | None = None,
) -> Path | None:
    """Writes ``path``: the mean completion against ``history``'s ``x`` (periodic evaluations
    as dots on a line, the final one as a star at its own x), and below it one panel per
    task coloured by its sketch length (``lengths``; one colour without)."""
    if not history:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lengths = dict(lengths or {})
    data = curve_data(history, task_names, x)
    cols = min(5, len(task_names))
    rows = math.ceil(len(task_names) / cols)
    fig = plt.figure(figsize=(2.3 * cols + 0.5, 3.6 + 1.9 * rows))
    grid = fig.add_gridspec(1 + rows, cols, height_ratios=[3.2] + [1.6] * rows, hspace=0.65)
    ax = fig.add_subplot(grid[0, :])
    cmap = plt.get_cmap("viridis")
    span = sorted(set(lengths.values())) or [1]
    colour = {n: cmap(i / max(1, len(span) - 1) * 0.85) for i, n in enumerate(span)}

    def colour_of(task: str):
        return colour[lengths[task]] if task in lengths else "tab:blue"

    for name in task_names:
        ax.plot(data[name]["x"], data[name]["y"], lw=0.8, alpha=0.35, color=colour_of(name))
    mean = data["mean"]
    ax.plot(mean["x"], mean["y"], "k-o", lw=2, ms=3.5, label="mean completion")
    if mean["final_x"]:
        ax.plot(mean["final_x"], mean["final_y"], "r*", ms=13, label="final evaluation")
    for n in span if lengths else []:
        ax.plot([], [], color=colour[n], lw=2, label=f"sketch length {n}")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("task completion")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2, loc=legend)
    ax.set_title(title)
    for i, name in enumerate(task_names):
        sub = fig.add_subplot(grid[1 + i // cols, i % cols], sharey=ax)
        d = data[name]
        sub.plot(d["x"], d["y"], "-o", lw=1.4, ms=2.5, color=colour_of(name))
        if d["final_x"]:
            sub.plot(d["final_x"], d["final_y"], "r*", ms=8)
        label = f"{name} ({lengths[name]})" if name in lengths else name
        sub.set_title(label, fontsize=7)
        sub.tick_params(labelsize=6)
        sub.grid(alpha=0.3)
        sub.xaxis.get_offset_text().set_fontsize(6)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path
