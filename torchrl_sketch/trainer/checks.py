"""The checks a run's config passes at start-up beyond its types (which
:mod:`torchrl_sketch.trainer.config` enforces): a recipe made for the world, known modes that
fit together, a device this machine has, sizes that fit together. Each refuses with a
:class:`ConfigError` naming the value and what was expected."""

from __future__ import annotations

from torchrl_sketch.trainer.config import ConfigError

__all__ = ["RECIPE_WORLDS", "check_recipe", "check_modes", "check_device", "check_sizes"]

# the worlds each recipe of conf/recipe/ is made for
RECIPE_WORLDS = {
    "fast": ("craft", "maze"),
    "faithful": ("craft", "maze"),
    "slices": ("craft", "maze"),
    "cliff": ("cliff",),
}


def check_recipe(cfg) -> None:
    """Refuses a recipe made for another world (``env=cliff`` keeping the crafting recipe's
    1024 worlds and its losses), naming the recipe to use."""
    recipe, world = cfg.recipe, cfg.env.name
    if recipe is None or world in RECIPE_WORLDS.get(recipe, (world,)):
        return
    fits = [r for r, worlds in RECIPE_WORLDS.items() if world in worlds]
    raise ConfigError(
        f"recipe={recipe} is made for the {' and '.join(RECIPE_WORLDS[recipe])} worlds, not "
        f"env={world}: add recipe={fits[0] if fits else '<one for ' + world + '>'}"
        + (f" (recipes for {world}: {fits})" if len(fits) > 1 else "")
    )


def check_modes(cfg) -> None:
    """Refuses an unknown collector mode, estimator, gradient rescaling or initialisation, an
    overlap with a collector other than the slices, and a whole-episode collector without the
    Monte Carlo estimator (or the reverse)."""
    choices = {
        "collector.mode": (cfg.collector.mode, ("steps", "torchrl", "episodes", "distributed")),
        "loss.estimator": (cfg.loss.estimator, ("gae", "mc")),
        "optim.rescale": (cfg.optim.rescale, ("norm", "squared_norm")),
    }
    if "init" in cfg.agent:
        choices["agent.init"] = (cfg.agent.init, ("torch", "unit_scaling"))
    for key, (value, valid) in choices.items():
        if value not in valid:
            raise ConfigError(f"{key}={value!r}: expected one of {list(valid)}")
    if cfg.collector.overlap and cfg.collector.mode != "steps":
        raise ConfigError(
            f"collector.overlap=true with collector.mode={cfg.collector.mode}: only the slice "
            "collector (collector.mode=steps) collects beside the learner"
        )
    if cfg.collector.overlap_values and not cfg.collector.overlap:
        raise ConfigError(
            "collector.overlap_values=true without collector.overlap=true: the values are "
            "estimated in the collecting thread, which only the overlap has"
        )
    if (cfg.collector.mode == "episodes") != (cfg.loss.estimator == "mc"):
        raise ConfigError(
            f"collector.mode={cfg.collector.mode} with loss.estimator={cfg.loss.estimator}: the "
            "Monte Carlo estimator reads the whole-episode returns that collector.mode=episodes "
            "writes, and GAE needs the time order that mode drops; set both or neither"
        )


def check_device(name: str):
    """The torch device ``name``, or a ``ConfigError`` naming it and what this machine has."""
    import torch

    try:
        device = torch.device(name)
    except (RuntimeError, TypeError) as err:
        raise ConfigError(
            f"device={name!r} is not a torch device ({err}); e.g. cpu, cuda:0"
        ) from None
    if device.type == "cuda":
        n = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if n == 0 or (device.index is not None and device.index >= n):
            raise ConfigError(
                f"device={name!r}: this machine has {n} CUDA device(s)"
                + ("" if n else " (torch.cuda.is_available() is False); use device=cpu")
            )
    elif device.type != "cpu" and not getattr(torch, device.type).is_available():
        raise ConfigError(f"device={name!r}: no {device.type} device on this machine")
    return device


def check_sizes(cfg) -> None:
    """Refuses a thread count or a number of worlds below one, and a batch that is not a
    positive multiple of the worlds (the slice collectors step every world alike; whole
    episodes need only a positive batch)."""
    if cfg.threads is not None and cfg.threads < 1:
        raise ConfigError(f"threads={cfg.threads}: expected a positive number of threads")
    if cfg.env.n_envs < 1:
        raise ConfigError(f"env.n_envs={cfg.env.n_envs}: expected at least one env")
    frames, episodic = cfg.collector.frames_per_batch, cfg.collector.mode == "episodes"
    if frames < 1 or (not episodic and frames % cfg.env.n_envs):
        raise ConfigError(
            f"collector.frames_per_batch={frames} must be a positive multiple "
            f"of env.n_envs={cfg.env.n_envs}"
        )
