"""Scalar reference implementation of the crafting world (arXiv 1611.01796, §4.2; appendix).

This is a deliberately slow, plain-Python (standard library only) transcription of
the rules of the crafting world ("Modular Multitask RL with Policy Sketches",
paper section 4.2), meant as a yardstick for the fast batched implementation.
Every rule is written out literally, one cell and one step at a time.

Coordinates are (x, y) with x, y in 0..9; the grid is indexed grid[x][y] and each
cell holds a kind index (see KINDS) or None when empty.  The agent is not an
object: its own cell is always empty.
"""

KINDS = [
    "boundary",
    "toolshed",
    "workbench",
    "factory",
    "water",
    "stone",
    "iron",
    "grass",
    "wood",
    "gold",
    "gem",
    "plank",
    "stick",
    "axe",
    "rope",
    "bed",
    "shears",
    "cloth",
    "bridge",
    "ladder",
]
K = {name: i for i, name in enumerate(KINDS)}

NUM_KINDS = len(KINDS)
SIZE = 10
ACTIONS = 5
DOWN, UP, LEFT, RIGHT, USE = 0, 1, 2, 3, 4
OFFSETS = {DOWN: (0, -1), UP: (0, 1), LEFT: (-1, 0), RIGHT: (1, 0)}

# workshop -> list of (output, [inputs]), tried in this order on each USE.
RECIPES = {
    "toolshed": [
        ("plank", ["wood"]),
        ("axe", ["stick", "iron"]),
        ("rope", ["grass"]),
    ],
    "workbench": [
        ("stick", ["wood"]),
        ("bed", ["plank", "grass"]),
        ("shears", ["stick", "iron"]),
    ],
    "factory": [
        ("cloth", ["grass"]),
        ("bridge", ["iron", "wood"]),
        ("ladder", ["plank", "stick"]),
    ],
}

# USE picks up any item that is not part of the environment (the authors' rule), crafted
# items included
ENVIRONMENT = ["boundary", "toolshed", "workbench", "factory", "water", "stone"]
GRABBABLE = [k for k in KINDS if k not in ENVIRONMENT]

OBS_SIZE = 1024
LOCAL_START = 0
COARSE_START = 500
INV_START = 1000
FACING_START = 1020


def on_grid(x, y):
    return 0 <= x < SIZE and 0 <= y < SIZE


class ScalarCraft:
    def __init__(self, grid, agent, facing=0, inventory=None, goal=None, max_steps=100):
        if len(grid) != SIZE or any(len(col) != SIZE for col in grid):
            raise ValueError("grid must be 10 lists of 10 cells, indexed grid[x][y]")
        self.grid = [list(col) for col in grid]
        self.agent = (int(agent[0]), int(agent[1]))
        if facing not in (0, 1, 2, 3):
            raise ValueError("facing must be in 0..3")
        self.facing = facing
        if inventory is None:
            self.inventory = [0] * NUM_KINDS
        else:
            if len(inventory) != NUM_KINDS:
                raise ValueError("inventory must have 20 counts")
            self.inventory = [int(c) for c in inventory]
        if goal is not None and goal not in K:
            raise ValueError("unknown goal kind: %r" % (goal,))
        self.goal = goal
        self.max_steps = max_steps
        self.steps = 0

    # ------------------------------------------------------------------ generator
    @classmethod
    def generate(cls, goal, rng, max_steps=100):
        """Random scenario for `goal` (the authors' released code's scenario for a goal).

        "Uniformly random empty cell" is rng.choice over the empty cells listed
        x-major (x outer, y inner).
        """
        grid = [[None] * SIZE for _ in range(SIZE)]

        # 1. boundary on the border
        for x in range(SIZE):
            for y in range(SIZE):
                if x == 0 or y == 0 or x == SIZE - 1 or y == SIZE - 1:
                    grid[x][y] = K["boundary"]

        # 2. gold behind water / gem behind stone
        if goal in ("gold", "gem"):
            treasure, guard = ("gold", "water") if goal == "gold" else ("gem", "stone")
            gx = rng.randint(1, 8)
            grid[gx][1] = K[treasure]
            for x in range(gx - 1, gx + 2):
                for y in range(0, 3):
                    if on_grid(x, y) and grid[x][y] is None:
                        grid[x][y] = K[guard]

        def empty_cells():
            return [(x, y) for x in range(SIZE) for y in range(SIZE) if grid[x][y] is None]

        def place(kind):
            x, y = rng.choice(empty_cells())
            grid[x][y] = K[kind]

        # 3. primitive resources: all iron, then all grass, then all wood
        for kind in ("iron", "grass", "wood"):
            for _ in range(4):
                place(kind)

        # 4. workshops
        for kind in ("toolshed", "workbench", "factory"):
            place(kind)

        # 5. the agent
        agent = rng.choice(empty_cells())
        return cls(grid, agent, facing=DOWN, inventory=None, goal=goal, max_steps=max_steps)

    # ---------------------------------------------------------------- observation
    def observation(self):
        obs = [0.0] * OBS_SIZE
        ax, ay = self.agent

        # local view: 5x5 cells centred on the agent
        for dx in range(-2, 3):
            for dy in range(-2, 3):
                cx, cy = ax + dx, ay + dy
                if not on_grid(cx, cy):
                    continue
                k = self.grid[cx][cy]
                if k is None:
                    continue
                i, j = dx + 2, dy + 2
                obs[LOCAL_START + (i * 5 + j) * NUM_KINDS + k] = 1.0

        # coarse view: 25x25 window centred on the agent, 5x5 blocks of 5x5 cells
        for cx in range(SIZE):
            for cy in range(SIZE):
                k = self.grid[cx][cy]
                if k is None:
                    continue
                bi = (cx - ax + 12) // 5
                bj = (cy - ay + 12) // 5
                obs[COARSE_START + (bi * 5 + bj) * NUM_KINDS + k] = 1.0

        # inventory counts
        for k in range(NUM_KINDS):
            obs[INV_START + k] = float(self.inventory[k])

        # facing one-hot
        obs[FACING_START + self.facing] = 1.0
        return obs

    # ----------------------------------------------------------------------- step
    def _use(self):
        ax, ay = self.agent
        ox, oy = OFFSETS[self.facing]
        tx, ty = ax + ox, ay + oy
        if not on_grid(tx, ty):
            return
        k = self.grid[tx][ty]
        if k is None:
            return
        name = KINDS[k]
        inv = self.inventory

        if name in GRABBABLE:
            inv[k] += 1
            self.grid[tx][ty] = None
        elif name in RECIPES:
            for output, inputs in RECIPES[name]:
                if all(inv[K[i]] >= 1 for i in inputs):
                    for i in inputs:
                        inv[K[i]] -= 1
                    inv[K[output]] += 1
        elif name == "water" and inv[K["bridge"]] > 0:
            self.grid[tx][ty] = None
            inv[K["bridge"]] -= 1
        elif name == "stone" and inv[K["axe"]] > 0:
            self.grid[tx][ty] = None
        # anything else: nothing happens

    def step(self, action):
        if isinstance(action, bool) or action not in (0, 1, 2, 3, 4):
            raise ValueError("action must be in 0..4, got %r" % (action,))

        if action == USE:
            self._use()
        else:
            self.facing = action
            ox, oy = OFFSETS[action]
            nx, ny = self.agent[0] + ox, self.agent[1] + oy
            if on_grid(nx, ny) and self.grid[nx][ny] is None:
                self.agent = (nx, ny)

        self.steps += 1
        if self.goal is not None and self.inventory[K[self.goal]] > 0:
            reward, terminated = 1.0, True
        else:
            reward, terminated = 0.0, False
        truncated = self.steps >= self.max_steps
        return self.observation(), reward, terminated, truncated
