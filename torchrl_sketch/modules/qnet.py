"""The Q automaton's network (arXiv 1611.01796, §4.3 (b)): Q values over ``A+`` from the state
and the current symbol.

One network for every (task, subtask) pair: its input is the state features, a one-hot current
symbol and a one-hot count of the symbols left after it (the automaton's finite-state memory,
:class:`~torchrl_sketch.modules.joint.SymbolEncoding`; the authors' Q model also fed the
remaining plan length). STOP is one of the outputs: taking it moves the sketch pointer, so its
value bootstraps from the next symbol's Q values, which the sketch layer's ``"next"`` state
carries.
"""

from __future__ import annotations

from tensordict.nn import TensorDictModule
from torchrl.data import Categorical
from torchrl.modules import EGreedyModule, QValueActor

from torchrl_sketch.modules.joint import JointNet, SymbolEncoding
from torchrl_sketch.modules.policy import SubpolicyStack
from torchrl_sketch.modules.sparse import feature_keys

__all__ = ["make_q_network", "make_egreedy"]


def make_q_network(
    n_symbols: int,
    max_sketch_len: int,
    in_dim: int,
    n_actions: int,
    hidden: int = 256,
    first_layer: str = "dense",
) -> QValueActor:
    """A :class:`~torchrl.modules.QValueActor` over ``A+``: writes ``action_value``, the greedy
    ``action`` and its ``chosen_action_value``.

    Examples:
        >>> from torchrl_sketch import SketchEnv
        >>> from torchrl_sketch.envs import CraftEnv
        >>> env = SketchEnv(CraftEnv(batch_size=[4]))
        >>> q = make_q_network(len(env.symbols), env.max_sketch_len, 1024, env.n_actions)
        >>> q(env.reset())["action_value"].shape
        torch.Size([4, 6])
    """
    encoding = SymbolEncoding(n_symbols, max_sketch_len)
    stack = SubpolicyStack(1, in_dim + encoding.dim, n_actions, hidden, 0.0, first_layer)
    sparse = first_layer == "sparse"
    net = JointNet(stack, encoding, in_dim, sparse=sparse)
    in_keys = [*feature_keys(sparse), "symbol", "sketch", "sketch_step"]
    module = TensorDictModule(net, in_keys=in_keys, out_keys=["action_value"])
    return QValueActor(module, in_keys=in_keys, spec=Categorical(n_actions))


def make_egreedy(n_actions: int, eps: float) -> EGreedyModule:
    """TorchRL's epsilon-greedy module over ``A+`` (an unbatched spec: any batch of envs);
    its ``eps`` buffer is set by the learner from the env steps taken."""
    return EGreedyModule(Categorical(n_actions), eps_init=float(eps), eps_end=0.0,
                         annealing_num_steps=1)  # fmt: skip
