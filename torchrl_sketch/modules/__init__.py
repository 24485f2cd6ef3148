"""The agent's TorchRL modules, by role.

- :mod:`.routed`: symbol routing, written once (stacked per-symbol weights; save, load and
  freeze subpolicies by symbol name);
- :mod:`.policy`: discrete subpolicies (:class:`SketchPolicy`, :func:`make_actor`);
- :mod:`.gaussian`: continuous subpolicies (clipped Gaussian torques and a STOP head);
- :mod:`.critic`: task-conditioned critics, linear (the paper's) and MLP;
- :mod:`.norm`: running observation statistics;
- :mod:`.sparse`, :mod:`.fastops`: the compiled sparse first layers, the critics' faster ``tanh``;
- baselines: :mod:`.joint` (one policy over the sketch's encoding), :mod:`.qnet` (the Q
  automaton's network), :mod:`.options` (the option-critic's options and option values).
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
from torchrl_sketch.modules.joint import ContinuousJointPolicy, JointPolicy, SketchEncoding
from torchrl_sketch.modules.norm import RunningNorm
from torchrl_sketch.modules.options import (
    OptionCriticActor,
    OptionPolicy,
    OptionValues,
    TaskEncoding,
)
from torchrl_sketch.modules.policy import SketchPolicy, SubpolicyStack, make_actor
from torchrl_sketch.modules.qnet import make_egreedy, make_q_network
from torchrl_sketch.modules.routed import RoutedStack, SymbolRouted, grouped

__all__ = [
    "CRITICS",
    "ContinuousJointPolicy",
    "JointPolicy",
    "OptionCriticActor",
    "OptionPolicy",
    "OptionValues",
    "SketchEncoding",
    "TaskEncoding",
    "make_egreedy",
    "make_q_network",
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
