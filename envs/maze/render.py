"""Drawing of the maze world: text maps (which parse back) and RGB frames of its rows."""

from __future__ import annotations

import torch

from ..render import grid_rgb, palette, rgb_to_ansi256
from .maps import AGENT, AGENT_ON_KEY, FLOOR, GOAL, KEYS, LOCKED_DOORS, OPEN_DOOR, WALL
from .rules import MID, ROOM

__all__ = ["glyphs", "render_text", "render_rgb"]

# render kinds, chosen for their envs.render palette colours
R_WALL, R_LOCKED, R_VOID, R_OPEN, R_KEY, R_KINDS = 0, 1, 5, 7, 9, 10


def glyphs(env, index: int) -> tuple[list[list[str]], list[list[int]], tuple[int, int]]:
    """Text-map glyphs ``[x][y]`` of row ``index`` and its render kinds, on its own board."""
    lay = env.layout()[index].cpu()
    rx, ry = lay["rooms"].tolist()
    w, h = ROOM * rx + 1, ROOM * ry + 1
    glyph = [
        [WALL if x % ROOM == 0 or y % ROOM == 0 else FLOOR for y in range(h)] for x in range(w)
    ]
    kind = [[R_WALL if g == WALL else R_KINDS for g in col] for col in glyph]
    letters = iter(LOCKED_DOORS)
    ax, ay = lay["agent_pos"].tolist()
    for (dx, dy), (kx, ky) in zip(lay["doors"].tolist(), lay["keys"].tolist()):
        if dx < 0:
            continue
        if kx < 0:
            glyph[dx][dy], kind[dx][dy] = OPEN_DOOR, R_OPEN
        else:
            letter = next(letters, None)
            if letter is None:
                raise ValueError(f"row {index} has over 26 locked doors: no text map for it")
            glyph[dx][dy], kind[dx][dy] = letter, R_LOCKED
            glyph[kx][ky], kind[kx][ky] = letter.lower(), R_KEY
    gx, gy = lay["goal_room"].tolist()
    free = [
        (ROOM * gx + MID + i, ROOM * gy + MID + j)
        for i, j in [(0, 0)] + [(i, j) for i in range(-2, 3) for j in range(-2, 3)]
    ]
    mx, my = next(c for c in free if glyph[c[0]][c[1]] == FLOOR and c != (ax, ay))
    glyph[mx][my] = GOAL
    glyph[ax][ay] = AGENT_ON_KEY if glyph[ax][ay] in KEYS else AGENT
    return glyph, kind, (gx, gy)


def render_text(env, index: int = 0, color: bool = False) -> str:
    """Row ``index`` as a text map (its own board size, first line on top) and a status line.

    The map lines parse back with :func:`parse_maze_map` into the same board.
    """
    glyph, kind, goal = glyphs(env, index)
    codes = [rgb_to_ansi256(c) for c in palette(R_KINDS).tolist()]

    def paint(g: str, k: int) -> str:
        if not color:
            return g
        if g in AGENT + AGENT_ON_KEY:
            return f"\x1b[1m{g}\x1b[0m"
        if g == GOAL:
            return f"\x1b[1;35m{g}\x1b[0m"
        return f"\x1b[38;5;{codes[k]}m{g}\x1b[0m" if k < R_KINDS else g

    w, h = len(glyph), len(glyph[0])
    lines = [
        "".join(paint(glyph[x][y], kind[x][y]) for x in range(w)) for y in range(h - 1, -1, -1)
    ]
    t = env.rules.tasks[int(env.task[index])]
    room = int(env._room[env.pos[index]])
    RY = env.max_rooms[1]
    lines.append(
        f"task {t.name} (route {t.route}), goal room {goal}, agent in room "
        f"{(room // RY, room % RY)}, step {int(env.steps[index])}"
    )
    return "\n".join(lines)


def render_rgb(env, cell_px: int = 12) -> torch.Tensor:
    """uint8 frames ``(n, H, W, 3)`` of every row on the padded board.

    Walls slate, locked doors red, open doors green, keys yellow, cells off the row's board
    light grey, the goal room's floor ringed in magenta; the agent is a dark triangle (it
    has no facing; the triangle points up).
    """
    lay = env.layout().cpu()
    B, W, H = env.num_envs, env.width, env.height
    x = torch.arange(W)[None, :, None]
    y = torch.arange(H)[None, None, :]
    rx, ry = lay["rooms"][:, 0, None, None], lay["rooms"][:, 1, None, None]
    on = (x <= ROOM * rx) & (y <= ROOM * ry)
    grid = torch.where((x % ROOM == 0) | (y % ROOM == 0), R_WALL, R_KINDS).expand(B, W, H)
    grid = torch.where(on, grid, R_VOID).clone()
    b = torch.arange(B)[:, None].expand(-1, env.max_doors)
    door, key = lay["doors"], lay["keys"]
    present, locked = door[..., 0] >= 0, key[..., 0] >= 0
    grid[b[present], door[..., 0][present], door[..., 1][present]] = torch.where(
        locked[present], R_LOCKED, R_OPEN
    )
    grid[b[locked], key[..., 0][locked], key[..., 1][locked]] = R_KEY
    gx, gy = lay["goal_room"][:, 0, None, None], lay["goal_room"][:, 1, None, None]
    mark = (x // ROOM == gx) & (y // ROOM == gy) & (x % ROOM != 0) & (y % ROOM != 0)
    return grid_rgb(
        grid, lay["agent_pos"], torch.ones(B, dtype=torch.long), n_kinds=R_KINDS,
        cell_px=cell_px, mark=mark,
    )  # fmt: skip
