"""Drawing of the maze world: text maps (which parse back), RGB boards and annotated frames.

Rows of one batch hold boards of different sizes (padded to the largest, see ``world.py``). The
RGB views crop every row to its own board and scale it to fill the frame: rows are drawn in
groups of one board size (at most ``rx * ry`` groups, never a loop over rows).
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from ..palette import BACKGROUND_COLOR, KIND_COLORS, MARGIN_COLOR
from ..render import (
    ICON_PX,
    annotate_frames,
    grid_rgb,
    kind_icons,
    palette,
    rgb_to_ansi256,
    sketch_view,
)
from .maps import AGENT, AGENT_ON_KEY, FLOOR, GOAL, KEYS, LOCKED_DOORS, OPEN_DOOR, WALL
from .rules import MID, ROOM

__all__ = ["glyphs", "render_text", "render_rgb", "render_frames"]

# render kinds of the plain RGB view, chosen for their envs.render palette colours
R_WALL, R_LOCKED, R_VOID, R_OPEN, R_KEY, R_KINDS = 0, 1, 5, 7, 9, 10
FRAME_BOARD_PX = 480  # side of the annotated frames' board box
N_LETTERS = len(LOCKED_DOORS)
# icon kinds of the annotated frames: one locked door and one key per letter, so that a key
# and the door it opens carry the same letter (as in the text maps)
F_WALL, F_OPEN, F_GOAL_FLOOR, F_GOAL = 0, 1, 2, 3
F_LOCKED, F_KEY = 4, 4 + N_LETTERS
F_KINDS = 4 + 2 * N_LETTERS
GOAL_FLOOR_COLOR = (255, 226, 236)
GOAL_COLOR = (220, 40, 150)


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


def _cells(
    env, lay, wall: int, open_door: int, locked: int, key: int, empty: int, lettered: bool = False
) -> torch.Tensor:
    """Kinds ``(B, W, H)`` of every row's padded board: walls, doors, keys, the rest ``empty``.

    With ``lettered``, the ``j``-th locked door of a row (in door-slot order, as the text maps
    letter them) is kind ``locked + j`` and its key ``key + j`` (modulo the 26 letters).
    """
    B, W, H = env.num_envs, env.width, env.height
    x = torch.arange(W)[None, :, None]
    y = torch.arange(H)[None, None, :]
    grid = torch.where((x % ROOM == 0) | (y % ROOM == 0), wall, empty).expand(B, W, H).clone()
    b = torch.arange(B)[:, None].expand(-1, lay["doors"].shape[1])
    doors, keys = lay["doors"], lay["keys"]
    present, shut = doors[..., 0] >= 0, keys[..., 0] >= 0
    letter = (shut.long().cumsum(1) - 1) % N_LETTERS if lettered else torch.zeros_like(shut).long()
    kind = torch.where(shut, locked + letter, open_door)
    grid[b[present], doors[..., 0][present], doors[..., 1][present]] = kind[present]
    grid[b[shut], keys[..., 0][shut], keys[..., 1][shut]] = (key + letter)[shut]
    return grid


def _fitted(env, lay, box: int, draw: Callable) -> torch.Tensor:
    """Every row's own board, scaled to fill a ``box`` x ``box`` frame and centred in it.

    ``draw(rows, w, h, cell_px)`` returns the uint8 images ``(len(rows), h * c, w * c, 3)`` of
    the given rows on their ``w`` x ``h``-cell boards; rows sharing a board size are drawn at once.
    """
    rooms = lay["rooms"]
    out = torch.tensor(MARGIN_COLOR, dtype=torch.uint8).repeat(env.num_envs, box, box, 1)
    for rx, ry in rooms.unique(dim=0).tolist():
        rows = ((rooms[:, 0] == rx) & (rooms[:, 1] == ry)).nonzero().squeeze(1)
        w, h = ROOM * rx + 1, ROOM * ry + 1
        c = box // max(w, h)
        img = draw(rows, w, h, c)
        top, left = (box - h * c) // 2, (box - w * c) // 2
        out[rows, top : top + h * c, left : left + w * c] = img
    return out


def render_rgb(env, cell_px: int = 12) -> torch.Tensor:
    """uint8 frames ``(n, H, W, 3)`` of every row, ``H = W = cell_px`` times the padded board side.

    Each row's own board fills the frame (scaled to the frame's side, centred along its shorter
    side). Walls slate, locked doors red, open doors green, keys yellow, the goal room's floor
    ringed in magenta; the agent is a dark triangle (it has no facing; the triangle points up).
    """
    lay = env.layout().cpu()
    grid = _cells(env, lay, R_WALL, R_OPEN, R_LOCKED, R_KEY, R_KINDS)
    gx, gy = lay["goal_room"][:, 0, None, None], lay["goal_room"][:, 1, None, None]
    x = torch.arange(env.width)[None, :, None]
    y = torch.arange(env.height)[None, None, :]
    mark = (x // ROOM == gx) & (y // ROOM == gy) & (x % ROOM != 0) & (y % ROOM != 0)

    def draw(rows: torch.Tensor, w: int, h: int, c: int) -> torch.Tensor:
        return grid_rgb(
            grid[rows, :w, :h], lay["agent_pos"][rows], torch.ones(len(rows), dtype=torch.long),
            n_kinds=R_KINDS, cell_px=c, mark=mark[rows, :w, :h],
        )  # fmt: skip

    return _fitted(env, lay, max(env.width, env.height) * cell_px, draw)


def icons(cell_px: int) -> torch.Tensor:
    """Icons ``(F_KINDS + 1, c, c, 3)`` of the annotated frames: walls, open doorways, the goal
    room's floor and star, and per letter a locked door tile and a key token."""
    red, yellow, green = KIND_COLORS[1], KIND_COLORS[9], KIND_COLORS[7]
    colors = torch.stack(
        [KIND_COLORS[0], green, torch.tensor(GOAL_FLOOR_COLOR, dtype=torch.uint8),
         torch.tensor(GOAL_COLOR, dtype=torch.uint8)]
        + [red] * N_LETTERS + [yellow] * N_LETTERS
    )  # fmt: skip
    shapes = ["full", "frame", "full", "disc"] + ["block"] * N_LETTERS + ["disc"] * N_LETTERS
    letters = ["", "", "", "★", *LOCKED_DOORS, *KEYS]
    ground = torch.tensor(BACKGROUND_COLOR, dtype=torch.uint8).repeat(F_KINDS + 1, 1)
    ground[F_GOAL] = torch.tensor(GOAL_FLOOR_COLOR, dtype=torch.uint8)
    return kind_icons(colors, cell_px, shapes, letters, background=ground)


def render_frames(env, board_px: int = FRAME_BOARD_PX) -> torch.Tensor:
    """Annotated uint8 frames ``(n, H, W, 3)`` of every row, to read at a glance.

    The row's own board fills a ``board_px`` square: walls, locked doors lettered like the keys
    that open them, open doorways, the goal room's floor tinted with a star at its centre, the
    agent a dark dot. Beside it the task (its route of room moves), the agent's and the goal's
    rooms, and the sketch with the current subtask highlighted; under them a legend. ``env`` is
    a :class:`MazeEnv` or a sketch layer over one (which knows the sketch pointer).

    Args:
        env: The maze world, or a sketch env whose ``world`` is one.
        board_px: Side of the board's box in pixels.

    Returns:
        A uint8 tensor ``(n, H, W, 3)`` whose size depends only on the task table and
        ``board_px``.

    Examples:
        >>> from torchrl_sketch.envs import MazeEnv
        >>> env = MazeEnv(batch_size=[2], seed=0)
        >>> _ = env.reset()
        >>> render_frames(env).shape
        torch.Size([2, 598, 822, 3])
    """
    world, tasks, sketches, steps, length = sketch_view(env)
    lay = world.layout().cpu()
    empty = F_KINDS
    grid = _cells(world, lay, F_WALL, F_OPEN, F_LOCKED, F_KEY, empty, lettered=True)
    gx, gy = lay["goal_room"][:, 0, None, None], lay["goal_room"][:, 1, None, None]
    x = torch.arange(world.width)[None, :, None]
    y = torch.arange(world.height)[None, None, :]
    in_goal = (x // ROOM == gx) & (y // ROOM == gy) & (grid == empty)
    centre = (x == ROOM * gx + MID) & (y == ROOM * gy + MID)
    grid = torch.where(in_goal, torch.where(centre, F_GOAL, F_GOAL_FLOOR), grid)
    up = torch.ones(world.num_envs, dtype=torch.long)

    def draw(rows: torch.Tensor, w: int, h: int, c: int) -> torch.Tensor:
        return grid_rgb(
            grid[rows, :w, :h], lay["agent_pos"][rows], up[rows], n_kinds=F_KINDS, cell_px=c,
            icons=icons(c), agent="dot",
        )  # fmt: skip

    board = _fitted(world, lay, board_px, draw)
    small = icons(ICON_PX)
    you = grid_rgb(torch.full((1, 1), empty), torch.zeros(2, dtype=torch.long), 1,
                   n_kinds=F_KINDS, cell_px=ICON_PX, icons=small, agent="dot")  # fmt: skip
    legend = [
        ("you", you), ("wall", small[F_WALL]), ("locked door A", small[F_LOCKED]),
        ("key a: opens door A", small[F_KEY]), ("open door", small[F_OPEN]),
        ("goal room", small[F_GOAL]),
    ]  # fmt: skip
    ry = world.max_rooms[1]
    room = world._room[world.pos].cpu()
    status = [
        f"step {int(s)}\nagent in room {(int(r) // ry, int(r) % ry)}\ngoal room {tuple(g)}"
        for r, g, s in zip(room, lay["goal_room"].tolist(), env.steps.cpu())
    ]
    return annotate_frames(board, tasks, sketches, steps, legend=legend, status=status,
                           max_sketch_len=length)  # fmt: skip
