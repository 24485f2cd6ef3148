"""Compiled CPU kernels of the crafting world (numba), bit-for-bit the tensor code's results.

These kernels fuse a step of :class:`~torchrl_sketch.envs.CraftEnv` into one pass per row: the
observation row is zeroed and filled while it sits in L1, and the move/craft/grab rules touch
only the row's own state (see ``docs/experiments_worlds.md`` for why). Rows are split in chunks over a small
thread pool (the kernels release the GIL), one chunk per thread of the world (``CraftEnv``'s
``n_threads``; by default one per torch intra-op thread).

Both kernels read the same lookup tables as the tensor code (built in
``tables.build_tables``), so the two paths cannot drift apart: ``tests/envs/test_craft_kernels.py``
steps both side by side and ``tests/envs/test_craft_diff.py`` checks each against the scalar
reference world (:mod:`torchrl_sketch.envs.reference.craft`). With ``emit_index`` the kernel
also scans the freshly written row, still in L1, for its non-zero entries.
"""

from __future__ import annotations

import numpy as np
import torch

from torchrl_sketch.perf import chunk_bounds, run_split

try:  # numba is a dependency, but the tensor path works without it
    import numba

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised only where numba is missing
    numba = None
    HAVE_NUMBA = False

__all__ = ["HAVE_NUMBA", "OBS_DTYPES", "observe", "advance"]

# observation dtypes the kernels write (the others go through the tensor code)
OBS_DTYPES = (torch.float32, torch.float64, torch.uint8)

# below this many rows a chunk costs more to hand out than it saves
_MIN_ROWS_PER_CHUNK = 256


def _chunks(n: int, threads: int | None = None) -> list[tuple[int, int]]:
    return chunk_bounds(n, _MIN_ROWS_PER_CHUNK, threads)


def _run(kernel, n: int, *args, threads: int | None = None) -> None:
    """Runs ``kernel(lo, hi, *args)`` over ``[0, n)`` in one chunk per thread (``threads``;
    ``None``: torch's intra-op threads)."""
    run_split(kernel, n, _MIN_ROWS_PER_CHUNK, *args, threads=threads)


if HAVE_NUMBA:

    @numba.njit(nogil=True, cache=True, boundscheck=False)
    def _observe_rows(
        lo, hi, obs, spare, has_spare, rows, grid, pos, dirs, inv, coarse_block, ring_feat,
        ring_kinds, window, n_interior, n_kinds, inv_at, has_index, index, value, index_spare,
        value_spare, has_dense,
    ):  # fmt: skip
        K = n_kinds
        coarse_at = 25 * K
        # _row_index's scratch: per coarse block, its kinds as bits in words of 64
        kinds = np.zeros(25 * ((K + 64) // 64), dtype=np.int64)
        # without the dense output (has_dense false) the non-zeros come straight from the state
        # (no 4 KB row to zero and fill, nor its spare); one cell converts an inventory count
        # to the observation's dtype, as the dense row would hold it
        cell = np.zeros(1, dtype=obs.dtype)
        for i in range(lo, hi):
            r = rows[i]
            a = pos[r]
            if has_dense:
                o = obs[i]
                o[:] = 0
                # branch-free: an empty cell (kind K) writes the first inventory feature
                # instead, which the inventory overwrites below
                for c in range(n_interior):  # coarse view: the 5x5 block of each interior cell
                    g = grid[r, c]
                    f = coarse_at + coarse_block[a, c] * K + g
                    o[f if g < K else inv_at] = 1
                for w in range(window.shape[1]):  # local view: the 5x5 window around the agent
                    g = grid[r, window[a, w]]  # the always-empty dummy cell where off the grid
                    o[w * K + g if g < K else inv_at] = 1
                for j in range(ring_feat.shape[1]):  # coarse view of the (fixed) border ring
                    o[ring_feat[a, j]] = 1
                o[inv_at + K + dirs[r]] = 1
                for k in range(K):
                    o[inv_at + k] = inv[r, k]
                if has_spare:  # the row is still in L1: a second copy costs its write only
                    _copy(o, spare[i])
            else:
                o = cell
            if has_index:  # its non-zeros, in column order, then padding (index 0, value 0)
                m = _row_index(
                    o, index[i], value[i], r, a, grid, dirs, inv, coarse_block, ring_kinds,
                    window, n_interior, K, inv_at, kinds, has_dense,
                )  # fmt: skip
                index[i, m:] = 0
                value[i, m:] = 0
                if has_spare:
                    _copy(index[i], index_spare[i])
                    _copy(value[i], value_spare[i])

    @numba.njit(nogil=True, cache=True, boundscheck=False)
    def _copy(src, dst):
        # an element loop, which vectorizes: numba compiles ``dst[:] = src`` between two
        # views into a generic copy (with it the spare made a 4,096-row uint8 observe 3.6
        # times slower; as this loop 1.6 times)
        for c in range(src.shape[0]):
            dst[c] = src[c]

    # bit index of a power of two (a 64-bit word with one bit set) by a de Bruijn product:
    # _DEBRUIJN[((low * _DEBRUIJN_MUL) >> 58) & 63]
    _DEBRUIJN_MUL = 0x03F79D71B4CB0A89
    _DEBRUIJN = np.zeros(64, dtype=np.int64)
    _DEBRUIJN[[((1 << k) * _DEBRUIJN_MUL) % 2**64 >> 58 for k in range(64)]] = np.arange(64)

    @numba.njit(nogil=True, cache=True, boundscheck=False)
    def _row_index(
        o, index, value, r, a, grid, dirs, inv, coarse_block, ring_kinds, window, n_interior, K,
        inv_at, kinds, has_dense,
    ):  # fmt: skip
        """Writes the non-zero columns of the filled row ``o`` (with ``has_dense``; else of the
        row the state would fill, ``o`` one cell of its dtype) in ascending order, and their
        values; returns how many. The column ranges come in order: local view, coarse view,
        inventory, facing. The local view's columns rise with the window slot; the coarse
        view's kinds are collected as bit masks per block (``kinds``, scratch: 64 kinds a word,
        the border ring's bits from ``ring_kinds``), then read out block by block, lowest kind
        first: ascending, each column once, without a sort. Branch-free where the data decide:
        an empty cell (kind ``K``) writes its column and does not count it (the next write
        replaces it), and sets bit ``K``, cleared before the read-out."""
        nw = (K + 64) // 64  # words per block: the kinds and the empty kind's bit
        gr, cb, win, rk = grid[r], coarse_block[a], window[a], ring_kinds[a]
        m = 0
        for w in range(win.shape[0]):
            g = gr[win[w]]
            index[m] = w * K + g
            m += g < K
        for j in range(25 * nw):
            kinds[j] = rk[j]
        for c in range(n_interior):
            g = gr[c]
            kinds[cb[c] * nw + (g >> 6)] |= np.int64(1) << (g & 63)
        empty_word, empty_bit = K >> 6, np.int64(1) << (K & 63)
        coarse_at = 25 * K
        for b in range(25):
            kinds[b * nw + empty_word] &= ~empty_bit
            for word in range(nw):
                bits = kinds[b * nw + word]
                base = coarse_at + b * K + 64 * word
                while bits:
                    low = bits & -bits
                    index[m] = base + _DEBRUIJN[((low * _DEBRUIJN_MUL) >> 58) & 63]
                    m += 1
                    bits ^= low
        if not has_dense:  # no row to read them from: the views' and the ring's are ones
            for j in range(m):
                value[j] = 1
        for k in range(K):
            if has_dense:
                x = o[inv_at + k]
            else:  # the count as the row would hold it (o: one cell of the row's dtype)
                o[0] = inv[r, k]
                x = o[0]
            index[m] = inv_at + k
            value[m] = x
            m += x != 0
        index[m] = inv_at + K + dirs[r]
        value[m] = 1
        m += 1
        if has_dense:
            for j in range(m):
                value[j] = o[index[j]]
        return m

    @numba.njit(nogil=True, cache=True, boundscheck=False)
    def _advance_rows(
        lo, hi, action, active, has_active, grid, pos, dirs, inv, next_cell, workshop_of,
        need, delta, tool_of, consumes, grabbable, n_workshops, empty, use_action,
    ):  # fmt: skip
        n_slots, K1 = need.shape[1], need.shape[2]
        for r in range(lo, hi):
            if has_active and not active[r]:
                continue
            a = action[r]
            d = a if a < use_action else dirs[r]
            faced = next_cell[pos[r] * 4 + d]
            kind = grid[r, faced]
            dirs[r] = d
            if a < use_action:
                if kind == empty:
                    pos[r] = faced
                continue
            if a != use_action or kind == empty:
                continue
            w = workshop_of[kind]
            if w < n_workshops:  # recipes in table order, each against what the earlier left
                for j in range(n_slots):
                    fire = True
                    for c in range(K1):
                        if inv[r, c] < need[w, j, c]:
                            fire = False
                            break
                    if fire:
                        for c in range(K1):
                            inv[r, c] += delta[w, j, c]
            tool = tool_of[kind]
            clear = inv[r, tool] > 0
            if clear:
                inv[r, tool] -= consumes[kind]
            grab = grabbable[kind]
            if grab:
                inv[r, kind] += 1
            if grab or clear:
                grid[r, faced] = empty


def observe(env, rows: torch.Tensor | None, spare: bool = False):
    """The observation of ``env`` (a CPU ``CraftEnv``) for all rows or the rows ``rows``
    (``"observation"`` unless ``env.dense`` is off, and with ``env.emit_index`` its
    non-zeros); with ``spare``, also a second tensor per key with the same values, written in
    the same pass."""
    if rows is None:
        rows = env._all_rows
    n = rows.numel()
    dense = torch.empty(n if env.dense else 0, env.obs_dim, dtype=env.obs_dtype)
    out = {"observation": dense} if env.dense else {}
    if env.emit_index:
        out["observation_index"] = torch.empty(n, env.index_width, dtype=env.index_dtype)
        out["observation_value"] = torch.empty(n, env.index_width, dtype=torch.float32)
    copy = {k: torch.empty_like(v) for k, v in out.items()} if spare else out
    if n:
        # placeholders of the index's own dtype: one compiled signature either way
        no_index = (torch.empty(0, 0, dtype=env.index_dtype).numpy(),
                    np.zeros((0, 0), dtype=np.float32))  # fmt: skip
        index, value = (
            (out["observation_index"].numpy(), out["observation_value"].numpy())
            if env.emit_index
            else no_index
        )
        index_copy, value_copy = (
            (copy["observation_index"].numpy(), copy["observation_value"].numpy())
            if env.emit_index
            else no_index
        )
        dense_copy = copy["observation"] if env.dense else dense
        _run(
            _observe_rows, n, dense.numpy(), dense_copy.numpy(), spare,
            rows.numpy(), env.grid.numpy(), env.pos.numpy(), env.dir.numpy(), env.inv.numpy(),
            env._coarse_block.numpy(), env._ring_feat.numpy(), env._ring_kinds.numpy(),
            env._window.numpy(),
            env.n_interior, env.n_kinds, env._inv_at, env.emit_index, index, value, index_copy,
            value_copy, env.dense, threads=env.n_threads,
        )  # fmt: skip
    return (out, copy) if spare else out


def advance(env, action: torch.Tensor, active: torch.Tensor | None) -> None:
    """Applies ``action`` to the state of ``env`` (a CPU ``CraftEnv``) in place."""
    has_active = active is not None
    act = (active if has_active else env._no_mask).contiguous()
    _run(
        _advance_rows, env.num_envs, action.contiguous().numpy(), act.numpy(), has_active,
        env.grid.numpy(), env.pos.numpy(), env.dir.numpy(), env.inv.numpy(),
        env._next.numpy(), env._workshop_of.numpy(), env._need.numpy(), env._delta.numpy(),
        env._tool_of.numpy(), env._consumes.numpy(), env._grabbable.numpy(),
        len(env.rules.workshops), env.EMPTY, 4, threads=env.n_threads,
    )  # fmt: skip
