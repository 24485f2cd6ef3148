"""Crafting world (Andreas, Klein & Levine 2017, arXiv 1611.01796, §4.2, Fig. 2a; appendix).

:class:`CraftEnv` wires the world's pieces together: its rules (``rules.py``), lookup tables
(``tables.py``), text maps (``maps.py``), compiled kernels (``kernels.py``) and drawing
(``render.py``). Every row of the batch is an independent 10x10 world; nothing loops over rows
in Python.

State (per row): ``grid`` (kind index or ``EMPTY`` per cell id: the 64 interior cells first,
then the border ring, then a dummy off-grid cell), agent cell id, facing (0 down, 1 up,
2 left, 3 right) and inventory counts. :meth:`CraftEnv.layout` gives it as ``[x, y]`` arrays.

Observation ``"observation"`` (float32, 1024 = 500 + 500 + 20 + 4), for kinds ``k`` in the
rules' channel order:

- ``[0, 500)`` local view: index ``(i * 5 + j) * 20 + k``, ``i = dx + 2``, ``j = dy + 2`` for the
  cell ``(ax + dx, ay + dy)``, ``dx, dy`` in ``-2..2``; 1 if that cell holds ``k``;
- ``[500, 1000)`` coarse view: ``500 + (bi * 5 + bj) * 20 + k`` is 1 if some cell ``(cx, cy)``
  with ``bi = (cx - ax + 12) // 5``, ``bj = (cy - ay + 12) // 5`` holds ``k``;
- ``[1000, 1020)`` inventory counts; ``[1020, 1024)`` facing one-hot.

With ``emit_index=True`` the observation also holds its non-zero entries, so that a sparse
first layer reads them instead of searching the dense row: ``"observation_index"`` (int16
``(B, W)``, int32 for a task file with more than 32767 features; per row the columns of the
non-zeros of ``"observation"`` in ascending order, then 0 up to ``W``) and ``"observation_value"`` (float32 ``(B, W)``, their values, 0 for padding).
``W = env.index_width`` bounds the non-zeros of a row: 25 local cells, one coarse feature per
interior cell, the border ring's coarse features, the K inventory counts and the facing.
With ``dense=False`` as well, the world emits those two alone (no ``"observation"``): the
trainer's builders choose it where the agent's first layers and critic all read the non-zeros.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, TensorSpec, Unbounded

from ..base import TaskWorld
from ..grid import GridViews
from . import kernels
from . import render as craft_render
from .maps import check_layout, parse_craft_map
from .rules import CELLS, N_ACTIONS, N_DIRS, SIZE, USE, CraftRules, load_craft_rules
from .tables import build_tables

__all__ = ["CraftEnv"]


class CraftEnv(GridViews, TaskWorld):
    """Batched crafting world (paper §4.2) as a stateful TorchRL environment.

    Each row is one 10x10 world running one task (its goal kind decides the scenario and the
    goal predicate: that kind in the inventory). Stand-alone, the env gives reward 1 and
    ``terminated`` when the goal holds, and ``truncated`` after ``max_steps``; wrap it in
    :class:`torchrl_sketch.SketchEnv` for the sketch-augmented MDP.

    Args:
        batch_size: number of worlds, ``[n]`` with ``n >= 1``.
        rules: a :class:`CraftRules`, a path to a rules YAML file, or ``None`` for
            ``envs/data/craft.yaml``.
        device: device of every state tensor.
        max_steps: stand-alone time limit.
        seed: seed of the generator; same seed, same episodes.
        obs_dtype: dtype of ``"observation"``: ``torch.float32`` (default) or a
            narrower one (``torch.uint8``, ``torch.bfloat16``) that holds the same values in a
            quarter or half of the memory traffic, for throughput-bound collection.
        backend: ``"auto"`` (default: the compiled kernels of :mod:`.kernels` on the CPU
            where numba is installed and ``obs_dtype`` is float32, float64 or uint8, else the
            tensor code), ``"torch"`` (tensor code, any device) or ``"numba"`` (the kernels, or
            an error saying why they cannot run). Both give the same results bit for bit.
        emit_index: also emit ``"observation_index"`` / ``"observation_value"``, the non-zero
            entries of each row (see the module docstring).
        dense: emit the dense ``"observation"`` (default). ``False`` (with ``emit_index``)
            emits its non-zeros alone, for agents that read nothing else: the same index and
            values, without writing 1024 features (and their spare copy) per row.
        n_threads: threads of the compiled kernels (rows split among them: the same results
            for any count); ``None`` (default): one per torch intra-op thread. Two kernel
            threads while torch keeps one spare the step's small tensor ops the wake-ups of a
            second OpenMP thread (``benchmarks/env_throughput.py`` prints the three settings).

    Reset input (optional): ``"_reset"`` (partial reset, only those rows change), ``"task"``
    (long ``(n,)``, the task of each resetting row), ``("layout", "grid")`` (long ``(n, 10, 10)``,
    -1 empty), ``("layout", "agent_pos")`` ``(n, 2)``, ``("layout", "agent_dir")`` ``(n,)`` and
    optionally ``("layout", "inventory")`` ``(n, K)``: resetting rows start from those arrays.

    Examples:
        >>> from torchrl.envs.utils import check_env_specs
        >>> env = CraftEnv(batch_size=[8], seed=0)
        >>> check_env_specs(env)
        >>> td = env.rollout(5, break_when_any_done=False)
        >>> td["next", "observation"].shape
        torch.Size([8, 5, 1024])
    """

    layout_keys = ("grid", "agent_pos", "agent_dir", "inventory")

    _state_names = ("task", "steps", "grid", "pos", "dir", "inv")

    def __init__(
        self,
        batch_size: int | Sequence[int] | torch.Size = (1,),
        rules: CraftRules | str | Path | None = None,
        device: torch.device | str | None = None,
        max_steps: int = 100,
        seed: int | None = None,
        obs_dtype: torch.dtype = torch.float32,
        backend: str = "auto",
        emit_index: bool = False,
        dense: bool = True,
        n_threads: int | None = None,
    ) -> None:
        if obs_dtype not in (
            torch.float32,
            torch.float64,
            torch.float16,
            torch.bfloat16,
            torch.uint8,
        ):
            raise ValueError(
                f"obs_dtype={obs_dtype} unsupported; expected float32, float64, float16, bfloat16 or uint8"
            )
        self.obs_dtype = obs_dtype
        if n_threads is not None and (
            isinstance(n_threads, bool) or not isinstance(n_threads, int) or n_threads < 1
        ):
            raise ValueError(
                f"n_threads={n_threads!r}: expected a positive int (threads of the compiled "
                "kernels) or None (one per torch intra-op thread)"
            )
        self.n_threads = n_threads
        backend = self._pick_backend(backend, torch.device("cpu" if device is None else device))
        self.rules = rules if isinstance(rules, CraftRules) else load_craft_rules(rules)
        r = self.rules
        super().__init__(
            task_names=[t.name for t in r.tasks], n_actions=N_ACTIONS, batch_size=batch_size,
            device=device, max_steps=max_steps, seed=seed,
        )  # fmt: skip
        self.n_kinds = K = r.n_kinds
        self.EMPTY = K
        self.obs_dim = 2 * 25 * K + K + N_DIRS
        self._inv_at = 50 * K
        build_tables(self)
        self.backend = backend
        # a full-batch spare of the observation pays where resets come every step or so
        self.spares_useful = backend == "numba"
        self.emit_index, self.dense = bool(emit_index), bool(dense)
        self._check_features()
        # non-zeros of a row: local cells, interior cells, the ring, inventory counts, facing
        self.index_width = 25 + self.n_interior + self._ring_feat.shape[1] + K + 1
        # the smallest integer type that holds every column: a quarter of long's bytes to
        # write, copy into batches and gather into minibatches
        self.index_dtype = torch.int16 if self.obs_dim <= 2**15 else torch.int32
        B, dev = self.num_envs, self.device
        self._all_rows = torch.arange(B, device=dev)
        self._no_mask = torch.zeros(1, dtype=torch.bool)  # stands for active=None in the kernel
        self.grid = self._template.expand(B, CELLS + 1).clone()  # column CELLS: off the grid
        self.pos = torch.zeros(B, dtype=torch.long, device=dev)
        self.dir = torch.zeros(B, dtype=torch.long, device=dev)
        self.inv = torch.zeros(B, K + 1, dtype=torch.float32, device=dev)  # column K: always 0
        self._make_specs()

    def _pick_backend(self, backend: str, device: torch.device) -> str:
        if backend not in ("auto", "torch", "numba"):
            raise ValueError(f"backend={backend!r} unknown; expected 'auto', 'torch' or 'numba'")
        why = None
        if not kernels.HAVE_NUMBA:
            why = "numba is not installed"
        elif device.type != "cpu":
            why = f"the kernels run on the CPU, the env is on {device}"
        elif self.obs_dtype not in kernels.OBS_DTYPES:
            why = f"the kernels write {[str(d) for d in kernels.OBS_DTYPES]}, not {self.obs_dtype}"
        if backend == "numba" and why:
            raise ValueError(f"backend='numba' cannot run: {why}; use backend='torch'")
        return "torch" if backend == "torch" or why else "numba"

    def set_emit_index(self, on: bool = True) -> None:
        """Turns the emission of ``observation_index``/``observation_value`` on or off (the
        ``emit_index`` argument, for a world already built); the specs follow."""
        self.emit_index = bool(on)
        self._check_features()
        self._make_specs()

    def set_dense(self, on: bool = True) -> None:
        """Turns the dense ``"observation"`` on or off (the ``dense`` argument, for a world
        already built; off needs ``emit_index``); the specs follow."""
        self.dense = bool(on)
        self._check_features()
        self._make_specs()

    def _check_features(self) -> None:
        if not (self.dense or self.emit_index):
            raise ValueError(
                "CraftEnv(dense=False) needs emit_index=True: without the dense observation "
                "and its non-zeros the world would emit no features"
            )

    # ------------------------------------------------------------------ the world contract
    def world_observation_specs(self) -> dict[str, TensorSpec]:
        B, dev = self.batch_size, self.device
        specs = {}
        if self.dense:
            specs["observation"] = Unbounded((*B, self.obs_dim), dtype=self.obs_dtype, device=dev)
        if self.emit_index:
            W = self.index_width
            specs["observation_index"] = Bounded(
                0, self.obs_dim - 1, (*B, W), dtype=self.index_dtype, device=dev
            )
            specs["observation_value"] = Unbounded((*B, W), dtype=torch.float32, device=dev)
        return specs

    def observe(self, rows: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        if self.backend == "numba":
            return kernels.observe(self, rows)
        grid, pos, d, inv = self.grid, self.pos, self.dir, self.inv
        if rows is not None:
            grid, pos, d, inv = grid[rows], pos[rows], d[rows], inv[rows]
        n, K, I = pos.shape[0], self.n_kinds, self.n_interior
        # table keys (agent cell, cell, kind) -> feature index, for the interior cells and the
        # local window; the ring's features come from a per-agent-cell table
        agent = (pos * self._key_stride).to(torch.int32)[:, None]
        key = (grid[:, :I] + self._cell_key[:I]).add_(agent)
        coarse = self._coarse_feat.index_select(0, key.view(-1)).view(n, I)
        win = self._window.index_select(0, pos)
        key = (
            grid.gather(1, win)
            .add_(self._cell_key.index_select(0, win.view(-1)).view(n, 25))
            .add_(agent)
        )
        local = self._local_feat.index_select(0, key.view(-1)).view(n, 25)
        ring = self._ring_feat.index_select(0, pos)  # int64: cat promotes the int16 parts
        facing = d[:, None] + (self._inv_at + K)
        flat = torch.cat([coarse, local, ring, facing], 1).add_(self._row_base[:n])
        obs = torch.zeros(n, self.obs_dim, dtype=self.obs_dtype, device=self.device)
        obs.view(-1).index_fill_(0, flat.view(-1), 1)
        obs[:, self._inv_at : self._inv_at + K] = inv[:, :K]
        if not self.emit_index:
            return {"observation": obs}
        return {"observation": obs, **self._nonzeros(obs)} if self.dense else self._nonzeros(obs)

    def _nonzeros(self, obs: torch.Tensor) -> dict[str, torch.Tensor]:
        """The non-zero entries of each row of ``obs``, in ascending column order, padded."""
        D, W = self.obs_dim, self.index_width
        col = torch.arange(D, device=obs.device)
        nz = obs != 0
        key = torch.where(nz, col, D + col).sort(dim=1).values[:, :W]
        valid = key < D
        index = torch.where(valid, key, 0)
        value = torch.where(valid, obs.gather(1, index).float(), 0.0)
        return {"observation_index": index.to(self.index_dtype), "observation_value": value}

    def observe_with_spares(self):  # only asked for where spares_useful (numba)
        return kernels.observe(self, None, spare=True)

    def goal(self) -> torch.Tensor:
        return self.inv.gather(1, self._task_goal[self.task][:, None]).squeeze(1) > 0

    def advance(self, action: torch.Tensor, active: torch.Tensor | None = None) -> None:
        if self.backend == "numba":
            kernels.advance(self, action, active)
            return
        move, use = action < USE, action == USE
        if active is not None:
            move, use = move & active, use & active
        d = torch.where(move, action, self.dir)
        faced = self._next.take(self.pos * N_DIRS + d)
        kind = self.grid.gather(1, faced[:, None]).squeeze(1)
        self.pos = torch.where(move & (kind == self.EMPTY), faced, self.pos)
        self.dir = d
        # USE: k is the kind acted on (EMPTY where no USE, which every table maps to a no-op)
        k = torch.where(use, kind, self.EMPTY)
        w = self._workshop_of[k]
        at = (w < len(self.rules.workshops)).nonzero().squeeze(-1)
        if at.numel():  # recipes in table order, each against the inventory the earlier left
            w, inv = w[at], self.inv[at]
            for j in range(self._n_slots):
                fire = (inv >= self._need[w, j]).all(1)
                inv.addcmul_(fire.float()[:, None], self._delta[w, j])
            self.inv[at] = inv
        tool = self._tool_of[k][:, None]
        clear = self.inv.gather(1, tool).squeeze(1) > 0
        self.inv.scatter_add_(1, tool, -(clear.float() * self._consumes[k])[:, None])
        grab = self._grabbable[k]
        self.inv.scatter_add_(1, k[:, None], grab.float()[:, None])
        cell = torch.where(grab | clear, self.EMPTY, kind)
        self.grid.scatter_(1, faced[:, None], cell[:, None])

    def reset_rows(
        self, rows: torch.Tensor, task: torch.Tensor, tensordict: TensorDictBase | None = None
    ) -> None:
        if tensordict is not None and "layout" in tensordict.keys():
            self._load_layout(rows, tensordict.get("layout"))
            return
        n, E = rows.numel(), self.EMPTY
        grid = self._template.expand(n, CELLS + 1).clone()
        # step 2: a guarded goal at (gx, 1), its guard in the still-empty cells around it
        goal, guard = self._task_goal[task], self._task_guard[task]
        guarded = guard != E
        gx = torch.randint(1, SIZE - 1, (n,), generator=self.rng, device=self.device)
        at = self._goal_cell[gx]
        grid.scatter_(1, at[:, None], torch.where(guarded, goal, E)[:, None])
        around = self._around[gx]
        cur = grid.gather(1, around)
        grid.scatter_(1, around, torch.where((cur == E) & guarded[:, None], guard[:, None], cur))
        # steps 3-5: objects, workshops, then the agent, each at a uniformly random empty cell
        # (sequential draws without replacement = the head of a random order of the empty cells)
        keys = torch.rand(n, CELLS, generator=self.rng, device=self.device)
        keys.masked_fill_(grid[:, :CELLS] != E, 2.0)
        P = self._place.numel()
        order = keys.topk(P + 1, dim=1, largest=False, sorted=True).indices
        grid.scatter_(1, order[:, :P], self._place.expand(n, P))
        self.grid[rows] = grid
        self.pos[rows] = order[:, P]
        self.dir[rows] = 0
        self.inv[rows] = 0.0

    def _load_layout(self, rows: torch.Tensor, layout: TensorDictBase) -> None:
        grid = layout.get("grid").to(self.device).long()[rows]
        pos = layout.get("agent_pos").to(self.device).long()[rows]
        d = layout.get("agent_dir").to(self.device).long().reshape(-1)[rows]
        check_layout(grid.cpu(), pos.cpu(), d.cpu(), self.rules)
        inv = torch.zeros(rows.numel(), self.n_kinds + 1, device=self.device)
        if "inventory" in layout.keys():
            inv[:, : self.n_kinds] = layout.get("inventory").to(self.device).float()[rows]
        grid = torch.where(grid < 0, self.EMPTY, grid).reshape(-1, CELLS)
        self.grid[rows, :CELLS] = grid[:, self._id_to_xy]
        self.pos[rows] = self._xy_to_id[pos[:, 0] * SIZE + pos[:, 1]]
        self.dir[rows] = d
        self.inv[rows] = inv

    # ------------------------------------------------------------------ layouts & rendering
    def layout(self) -> TensorDict:
        """The current state of every row as layout arrays (the format the reset input takes)."""
        B = self.num_envs
        grid = self.grid[:, self._xy_to_id]
        grid = torch.where(grid == self.EMPTY, -1, grid).reshape(B, SIZE, SIZE)
        pos = self._id_to_xy[self.pos]
        return TensorDict(
            {
                "grid": grid,
                "agent_pos": torch.stack([pos // SIZE, pos % SIZE], -1),
                "agent_dir": self.dir.clone(),
                "inventory": self.inv[:, : self.n_kinds].clone(),
            },
            batch_size=self.batch_size,
            device=self.device,
        )

    def layouts_from_maps(self, maps: Sequence[str] | str) -> TensorDict:
        """Layout arrays for every row from text maps (one map, or one per row).

        Examples:
            >>> env = CraftEnv(batch_size=[2])
            >>> text = "\\n".join(["#" * 10] + ["#v" + "." * 7 + "#"] + ["#" + "." * 8 + "#"] * 7 + ["#" * 10])
            >>> td = env.reset(TensorDict({"layout": env.layouts_from_maps(text)}, batch_size=[2]))
            >>> env.layout()["agent_pos"][0].tolist()
            [1, 8]
        """
        parsed = self._parse_maps(maps, lambda m: parse_craft_map(m, self.rules))
        return TensorDict(
            {k: torch.stack([p[k] for p in parsed]) for k in ("grid", "agent_pos", "agent_dir")},
            batch_size=self.batch_size,
        ).to(self.device)

    def render_text(self, index: int = 0, color: bool = False) -> str:
        """ANSI text view of row ``index`` (first line ``y = 9``), with its inventory."""
        return craft_render.render_text(self, index, color)

    def render_rgb(self, cell_px: int = 12) -> torch.Tensor:
        """uint8 frames ``(n, H, W, 3)`` of every row: kinds, the agent and its facing, the inventory."""
        return craft_render.render_rgb(self, cell_px)
