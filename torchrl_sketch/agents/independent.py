"""The Independent baseline (arXiv 1611.01796, §4.3 (c)): a separate policy per task.

Each task's sketch becomes one task-unique symbol and the whole episode one subtask (the
subtask cap is the episode's time limit), so the routing module of the modular agent gives
every task its own subpolicy and no parameter is shared between tasks. Critic, loss and
curriculum are the modular agent's (the curriculum still orders the tasks by the length of
their real sketches).
"""

from __future__ import annotations

from torchrl_sketch.agents import SketchTable, register_agent
from torchrl_sketch.agents.modular import build_modular, reads_dense, reads_index

__all__ = ["independent_sketches", "build_independent"]


def independent_sketches(cfg, sketches: dict[str, list[str]]) -> SketchTable:
    """One symbol per task (its name), one subtask per episode."""
    return SketchTable({t: [t] for t in sketches}, list(sketches), cfg.env.max_steps)


@register_agent(
    "independent", reads_index=reads_index, sketches=independent_sketches, reads_dense=reads_dense
)
def build_independent(cfg, env):
    """A policy per task: the modular agent's modules over the per-task sketch table."""
    return build_modular(cfg, env)
