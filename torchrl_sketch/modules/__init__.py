"""The agent's TorchRL modules, by role.

- :mod:`.routed`: symbol routing, written once (stacked per-symbol weights; save, load and
  freeze subpolicies by symbol name);
- :mod:`.policy`: discrete subpolicies (:class:`SketchPolicy`, :func:`make_actor`);
- :mod:`.gaussian`: continuous subpolicies (clipped Gaussian torques and a STOP head);
- :mod:`.critic`: task-conditioned critics, linear (the paper's) and MLP;
- :mod:`.norm`: running observation statistics.
"""

from torchrl_sketch.modules.critic import (
    CRITICS,
    TaskCritic,
    TaskMLPCritic,
    make_critic,
    make_mlp_critic,
    value_group,
)
from torchrl_sketch.modules.gaussian import (
    ClippedNormalStop,
    ContinuousSketchActor,
    ContinuousSketchPolicy,
    ContinuousSubpolicyStack,
)
from torchrl_sketch.modules.norm import RunningNorm
from torchrl_sketch.modules.policy import SketchPolicy, SubpolicyStack, make_actor
from torchrl_sketch.modules.routed import RoutedStack, SymbolRouted, grouped

__all__ = [
    "CRITICS",
    "ClippedNormalStop",
    "ContinuousSketchActor",
    "ContinuousSketchPolicy",
    "ContinuousSubpolicyStack",
    "RoutedStack",
    "RunningNorm",
    "SketchPolicy",
    "SubpolicyStack",
    "SymbolRouted",
    "TaskCritic",
    "TaskMLPCritic",
    "grouped",
    "make_actor",
    "make_critic",
    "make_mlp_critic",
    "value_group",
]
