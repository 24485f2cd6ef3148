"""Lookup tables of the crafting world, built once per env from its rules.

Both backends read them (the tensor code in ``world.py`` and the compiled kernels in
``kernels.py``), so the two cannot drift apart:

- recipes: per workshop and recipe slot, the inputs needed and the inventory change (recipes
  fire in table order, each against the inventory the earlier ones left);
- per kind: its workshop, whether it is grabbable, the tool that clears it and whether the
  tool is consumed;
- cell ids: the 64 interior cells first (x-major), then the border ring, then one dummy cell
  (id ``CELLS``, always empty) standing for "off the grid"; the move table ``[id * 4 + dir]``;
- the scenario template, each task's goal and guard, the objects to place;
- features: for (agent cell, cell, kind) the index of its local-view and coarse-view feature,
  the coarse block of each (agent cell, cell) for the kernels, the border ring's fixed coarse
  features per agent cell, and the 25 cells of each agent cell's local window.
"""

from __future__ import annotations

import torch

from .rules import CELLS, SIZE

__all__ = ["build_tables"]


def build_tables(env) -> None:
    """Builds the lookup tables of ``env`` (a ``CraftEnv``) as its private attributes."""
    r, K, dev = env.rules, env.n_kinds, env.device
    E = K  # the "empty" kind index; inventory column K is a dummy that stays 0
    ws_index = {w: i for i, w in enumerate(r.workshops)}
    W = len(r.workshops)
    n_slots = max([sum(1 for w, _, _ in r.recipes if w == ws) for ws in r.workshops] + [1])
    # recipe slot j of workshop w: inputs needed and inventory change; row W = "no workshop"
    need = torch.zeros(W + 1, n_slots, K + 1)
    delta = torch.zeros(W + 1, n_slots, K + 1)
    need[:, :, K] = float("inf")  # unused slots can never fire
    fill = [0] * W
    for ws, out, inputs in r.recipes:
        w, j = ws_index[ws], fill[ws_index[ws]]
        fill[w] += 1
        need[w, j, K] = 0
        for i in inputs:
            need[w, j, r.kind(i)] += 1
            delta[w, j, r.kind(i)] -= 1
        delta[w, j, r.kind(out)] += 1
    env._need, env._delta, env._n_slots = need.to(dev), delta.to(dev), n_slots
    workshop_of = torch.full((K + 1,), W, dtype=torch.long)
    for ws, w in ws_index.items():
        workshop_of[r.kind(ws)] = w
    grabbable = torch.zeros(K + 1, dtype=torch.bool)
    grabbable[[r.kind(k) for k in r.grabbable]] = True
    tool_of = torch.full((K + 1,), K, dtype=torch.long)
    consumes = torch.zeros(K + 1, dtype=torch.float32)
    for k, (tool, consumed) in r.obstacles.items():
        tool_of[r.kind(k)] = r.kind(tool)
        consumes[r.kind(k)] = float(consumed)
    env._workshop_of, env._grabbable = workshop_of.to(dev), grabbable.to(dev)
    env._tool_of, env._consumes = tool_of.to(dev), consumes.to(dev)
    # Cell ids: the 64 interior cells first (x-major), then the border ring, then one dummy
    # cell (id CELLS, always empty) standing for "off the grid". Interior first keeps the
    # per-step feature work on one contiguous slice.
    xy = [(x, y) for x in range(1, SIZE - 1) for y in range(1, SIZE - 1)]
    xy += [
        (x, y) for x in range(SIZE) for y in range(SIZE) if x in (0, SIZE - 1) or y in (0, SIZE - 1)
    ]
    cell_xy = torch.tensor(xy)
    cell_id = torch.full((SIZE, SIZE), CELLS, dtype=torch.long)
    cell_id[cell_xy[:, 0], cell_xy[:, 1]] = torch.arange(CELLS)
    env.n_interior = (SIZE - 2) ** 2
    env._xy_to_id = cell_id.flatten().to(dev)  # [x * SIZE + y] -> id
    env._id_to_xy = (cell_xy[:, 0] * SIZE + cell_xy[:, 1]).to(dev)  # [id] -> x * SIZE + y

    def ids(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        on = (x >= 0) & (x < SIZE) & (y >= 0) & (y < SIZE)
        return torch.where(on, cell_id[x.clamp(0, SIZE - 1), y.clamp(0, SIZE - 1)], CELLS)

    step_xy = torch.tensor([[0, -1], [0, 1], [-1, 0], [1, 0]])  # down, up, left, right
    cx, cy = cell_xy[:, 0:1], cell_xy[:, 1:2]
    env._next = ids(cx + step_xy[:, 0], cy + step_xy[:, 1]).flatten().to(dev)  # [id * 4 + dir]
    # scenario
    template = torch.full((CELLS + 1,), E, dtype=torch.long)
    template[env.n_interior : CELLS] = r.kind(r.boundary)
    env._template = template.to(dev)
    goal = torch.tensor([r.kind(t.goal) for t in r.tasks], dtype=torch.long)
    guard = torch.tensor([r.kind(r.guarded[t.goal]) if t.goal in r.guarded else E for t in r.tasks])
    env._task_goal, env._task_guard = goal.to(dev), guard.to(dev)
    env._place = torch.tensor(
        [r.kind(k) for k, c in r.place for _ in range(c)], dtype=torch.long, device=dev
    )
    gxs = torch.arange(SIZE)[:, None]
    d3 = torch.tensor([-1, 0, 1])
    env._goal_cell = ids(gxs[:, 0], torch.ones(SIZE, dtype=torch.long)).to(dev)  # [gx]
    env._around = ids(gxs + d3.repeat_interleave(3), 1 + d3.repeat(3)).to(dev)  # [gx, 9]
    # features: for (agent cell a, cell c, kind g) the index of the coarse-view feature and
    # of the local-view feature (of the 25 cells around a); absent features (empty cells)
    # point at the first inventory column, which is overwritten after the fill.
    axy = cell_xy[:, None, None, :]
    cxy = torch.cat([cell_xy, torch.tensor([[-100, -100]])])[None, :, None, :]
    g = torch.arange(K + 1)[None, None, :]
    dx, dy = cxy[..., 0] - axy[..., 0], cxy[..., 1] - axy[..., 1]
    present = (g < K) & (torch.arange(CELLS + 1)[None, :, None] < CELLS)
    local = torch.where(present, ((dx + 2) * 5 + (dy + 2)) * K + g, env._inv_at)
    coarse = torch.where(
        present, 25 * K + (((dx + 12) // 5) * 5 + (dy + 12) // 5) * K + g, env._inv_at
    )
    # the compiled kernels use the same geometry from a smaller table: the coarse block
    # (0..24) of each (agent cell, cell); the local feature is (window slot) * K + kind
    blk = ((dx + 12) // 5) * 5 + (dy + 12) // 5
    env._coarse_block = blk[:, :CELLS, 0].to(torch.int8).contiguous().to(dev)
    env._local_feat = local.flatten().to(torch.int16).to(dev)  # small tables stay in cache
    env._coarse_feat = coarse.flatten().to(torch.int16).to(dev)
    env._key_stride = (CELLS + 1) * (K + 1)
    # the border ring never changes (boundary can be neither grabbed nor cleared), so its
    # coarse features depend on the agent cell alone
    bnd = r.kind(r.boundary)
    ring_feat = [torch.unique(coarse[a_, env.n_interior : CELLS, bnd]) for a_ in range(CELLS)]
    width = max(len(f) for f in ring_feat)
    env._ring_feat = torch.stack(
        [torch.cat([f, f[:1].expand(width - len(f))]) for f in ring_feat]
    ).to(dev)
    # the kernels' form of the ring: per agent cell and coarse block, its kinds as bits in
    # words of 64 (a sum of distinct powers of two is their OR; bit 63 wraps as it should)
    nw = (K + 64) // 64
    hit = torch.zeros(CELLS, 25 * K, dtype=torch.bool)
    hit.scatter_(1, env._ring_feat.cpu() - 25 * K, True)
    bits = torch.zeros(CELLS, 25, nw * 64, dtype=torch.long)
    bits[:, :, :K] = hit.view(CELLS, 25, K).long()
    bits = (bits.view(CELLS, 25, nw, 64) << torch.arange(64)).sum(-1)
    env._ring_kinds = bits.view(CELLS, 25 * nw).contiguous().to(dev)
    # the 25 cells of the local window of each agent cell (CELLS where off the grid)
    off = torch.arange(25)[None, :]
    env._window = ids(cx + off // 5 - 2, cy + off % 5 - 2).to(dev)
    env._cell_key = (torch.arange(CELLS + 1) * (K + 1)).to(torch.int32).to(dev)
    env._row_base = (torch.arange(env.num_envs) * env.obs_dim)[:, None].to(dev)
