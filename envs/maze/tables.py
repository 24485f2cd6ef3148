"""Lookup tables of the maze world: geometry, sensors and the board generator's combos."""

from __future__ import annotations

import torch

from .rules import MID, MOVES, N_GROUPS, N_SIDES, ROOM, SENSOR_RANGE, _box

__all__ = ["build_tables", "build_generator_tables"]


def build_tables(env) -> None:
    """Precomputes the geometry and the sensor table.

    Cell ids are ``x * stride + y`` with ``stride = height + 8``: the 8 spare ids per column
    are never cells, one of them is the code ``ZERO`` of unused slots. Sensors: a slot's
    reading depends on its group ``g`` (locked door, open door, key), on the agent's place in
    its room ``(lx, ly) = (ax % 6, ay % 6)`` and on the object's cell relative to the agent's
    room corner, ``(ox, oy)``, and is non-zero only for ``ox, oy`` in ``0..6``. With
    ``code = g * G + cell`` and ``rowoff[a] = (lx * 6 + ly) * NR + R0 - corner(a)``,
    ``code + rowoff[agent]`` indexes ``tab[g, lx, ly, R0 + ox * stride + oy]``, which holds
    the row of the sensor values ``feat`` (``(N_GROUPS * 169 + 1, 12)``, the last row zero).
    The stride keeps ``ox * stride + oy`` unambiguous for every object and for ``ZERO``.
    """
    RX, RY = env.max_rooms
    W, H = ROOM * RX + 1, ROOM * RY + 1
    S = H + 8
    env.width, env.height, env.stride = W, H, S
    n_ids = W * S
    ids = torch.arange(n_ids)
    x, y = ids // S, ids % S
    real = y < H
    env._floor = (real & (x % ROOM != 0) & (y % ROOM != 0)).to(env.device)
    env._room = ((x // ROOM) * RY + (y // ROOM)).to(env.device)
    nxt = []
    for dx, dy in MOVES:
        nx, ny = (x + dx).clamp(0, W - 1), (y + dy).clamp(0, H - 1)
        nxt.append(torch.where(real, env._cell(nx, ny), ids))
    env._next = torch.stack(nxt, 1).flatten().to(env.device)  # [id * 6 + action]
    # sensors
    env.ZERO = H + 7  # cell (0, H + 7): never within 6 of a room corner
    # relative ids ox * S + oy, for ox in -(W-1)..W-1 and oy in -(H-1)..H+7 (ZERO)
    R0 = (W - 1) * S + H - 1
    NR = 2 * (W - 1) * S + 2 * H + 7
    env.G = G = ROOM * ROOM * NR
    corner = env._cell(x // ROOM * ROOM, y // ROOM * ROOM)
    local = (x % ROOM) * ROOM + (y % ROOM)
    env._rowoff = (local * NR + R0 - corner).to(env.device)
    n_off = (2 * ROOM + 1) ** 2
    env._zero_row = N_GROUPS * n_off
    tab = torch.full((N_GROUPS * G,), env._zero_row, dtype=torch.int32)
    feat = torch.zeros(env._zero_row + 1, N_GROUPS * N_SIDES, dtype=torch.float64)
    box = torch.arange(ROOM + 1)
    ox, oy = box[:, None].expand(-1, ROOM + 1), box[None, :].expand(ROOM + 1, -1)
    door_ok = (ox % ROOM == 0) | (oy % ROOM == 0)  # on the room's boundary
    key_ok = (ox % ROOM != 0) & (oy % ROOM != 0)  # inside the room
    for g, ok in enumerate((door_ok, door_ok, key_ok)):
        for lx in range(ROOM):
            for ly in range(ROOM):
                dx, dy = ox - lx, oy - ly
                row = g * n_off + (dx + ROOM) * (2 * ROOM + 1) + (dy + ROOM)
                at = g * G + (lx * ROOM + ly) * NR + R0 + ox * S + oy
                tab[at[ok]] = row[ok].int()
    d = torch.arange(-ROOM, ROOM + 1, dtype=torch.float64)
    dx, dy = d[:, None].expand(-1, 2 * ROOM + 1), d[None, :].expand(2 * ROOM + 1, -1)
    strength = (SENSOR_RANGE - (dx**2 + dy**2).sqrt()).clamp(min=0) / SENSOR_RANGE
    sides = torch.stack([dx <= 0, dx >= 0, dy <= 0, dy >= 0], -1)  # left, right, down, up
    block = (strength[..., None] * sides).reshape(n_off, N_SIDES)
    for g in range(N_GROUPS):
        feat[g * n_off : (g + 1) * n_off, g * N_SIDES : (g + 1) * N_SIDES] = block
    env._tab = tab.to(env.device)
    feat_dtype = torch.float64 if env.obs_dtype == torch.float64 else torch.float32
    env._feat = feat.to(feat_dtype).to(env.device)
    build_generator_tables(env)


def build_generator_tables(env) -> None:
    """Tables of the board generator, one row per (task, widening) "combo".

    A board is fixed by its task and the widening of its four sides except for the random
    parts: which extra doors, the key offsets and the locks. Per combo: ``_combo`` holds the
    agent's start cell, the goal room id, the board size, the number of extra-door tries and
    of extra-door candidates; ``_combo_doors``/``_combo_keys`` the route's door cells and the
    centre cells of the rooms before them (-1 past the route's end); ``_cand_doors`` /
    ``_cand_keys`` every extra-door candidate (a room with a right and a lower neighbour,
    times the two directions), so that one uniform pick among them draws the room's x, its y
    and the direction independently and uniformly, as the authors' released code does.
    """
    r, S, RY = env.rules, env.stride, env.max_rooms[1]
    w1 = r.widen + 1
    combos, doors, keys, cands = [], [], [], []
    for t in r.tasks:
        rooms = t.rooms
        bx0, bx1, by0, by1 = _box(rooms)
        for k in range(w1**4):
            wl, wr, wd, wu = k // w1**3, k // w1**2 % w1, k // w1 % w1, k % w1
            x0, y0 = bx0 - wl, by0 - wd
            rx, ry = bx1 + wr - x0 + 1, by1 + wu - y0 + 1
            route = [(x - x0, y - y0) for x, y in rooms]
            centre = [ROOM * x * S + MID * S + ROOM * y + MID for x, y in route]
            door = [
                c + MID * ((b[0] - a[0]) * S + (b[1] - a[1]))
                for c, a, b in zip(centre, route, route[1:])
            ]
            pad = [-1] * (env.route_len - len(door))
            doors.append(door + pad)
            keys.append(centre[:-1] + pad)
            cand = [
                (c + step, c)
                for px in range(rx - 1)
                for py in range(1, ry)
                for c in [ROOM * px * S + MID * S + ROOM * py + MID]
                for step in (MID * S, -MID)  # to the right, to the lower neighbour
            ]
            cands.append(cand)
            tries = min(rx, ry) if rx > 1 and ry > 1 else 0
            gx, gy = route[-1]
            combos.append([centre[0], gx * RY + gy, rx, ry, tries, len(cand)])
    m = max(1, max(len(c) for c in cands))
    cands = [c + [(-1, -1)] * (m - len(c)) for c in cands]
    dev = env.device
    env._combos_per_task, env._n_cand = w1**4, m
    env._combo = torch.tensor(combos, dtype=torch.long, device=dev)
    env._combo_doors = torch.tensor(doors, dtype=torch.long, device=dev)
    env._combo_keys = torch.tensor(keys, dtype=torch.long, device=dev)
    cand = torch.tensor(cands, dtype=torch.long).reshape(-1, 2)
    env._cand_doors, env._cand_keys = cand[:, 0].to(dev), cand[:, 1].to(dev)
    lo, hi = r.key_offset
    k = hi - lo + 1
    off = torch.arange(k * k)
    env._key_off = ((lo + off // k) * S + lo + off % k).to(dev)  # uniform lo..hi per axis
    n = env.route_len + env.max_tries
    env._later = torch.ones(n, n, dtype=torch.bool, device=dev).triu(1)
    env._task_end = torch.tensor([t.rooms[-1] for t in r.tasks], dtype=torch.long)
