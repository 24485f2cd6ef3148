"""Scalar reference implementation of the maze world ("light world", arXiv 1611.01796, §4.2).

A deliberately slow, plain-Python (standard library only) transcription of the rules, one env,
one cell and one step at a time: the yardstick for the batched ``MazeEnv``.

Conventions (shared with the batched world so that the two can be compared): cells (x, y), x to
the right, y up; actions 0 down (y-1), 1 up (y+1), 2 left (x-1), 3 right (x+1), 4 use; route
letters L (x-1), R (x+1), U (y+1), D (y-1); the observation is 12 numbers, locked doors, open
doors, keys, each as (left, right, down, up).

State: the board size in rooms, the set of door cells, a dict key cell -> the door it unlocks
(a door is locked while its key is on the board), the agent cell and the goal room.
"""

import math

ROOM = 6
DOWN, UP, LEFT, RIGHT, USE = 0, 1, 2, 3, 4
MOVES = {DOWN: (0, -1), UP: (0, 1), LEFT: (-1, 0), RIGHT: (1, 0)}
LETTERS = {"L": (-1, 0), "R": (1, 0), "U": (0, 1), "D": (0, -1)}
P_LOCKED = 0.5
KEY_OFFSETS = [-1, 0, 1, 2]
OBS_SIZE = 12


def room_of(x, y):
    return (x // ROOM, y // ROOM)


def on_wall_line(x, y):
    return x % ROOM == 0 or y % ROOM == 0


def on_room_boundary(x, y, room):
    rx, ry = room
    x0, y0 = ROOM * rx, ROOM * ry
    x1, y1 = x0 + ROOM, y0 + ROOM
    if not (x0 <= x <= x1 and y0 <= y <= y1):
        return False
    return x in (x0, x1) or y in (y0, y1)


def inside_room(x, y, room):
    return room_of(x, y) == room and not on_wall_line(x, y)


def strength(ax, ay, ox, oy):
    d = math.sqrt((ox - ax) ** 2 + (oy - ay) ** 2)
    return max(0.0, 10.0 - d) / 10.0


class ScalarMaze:
    def __init__(self, rooms, agent, goal_room, doors, keys, max_steps=100):
        """rooms (rx, ry); agent (x, y); goal_room (gx, gy); doors: door cells; keys: {key cell:
        door cell} for the locked doors."""
        self.rooms = (int(rooms[0]), int(rooms[1]))
        self.width = ROOM * self.rooms[0] + 1
        self.height = ROOM * self.rooms[1] + 1
        self.doors = {(int(x), int(y)) for x, y in doors}
        self.keys = {(int(k[0]), int(k[1])): (int(d[0]), int(d[1])) for k, d in keys.items()}
        for door in self.keys.values():
            if door not in self.doors:
                raise ValueError("a key opens %r, which is not a door" % (door,))
        self.agent = (int(agent[0]), int(agent[1]))
        self.goal_room = (int(goal_room[0]), int(goal_room[1]))
        self.max_steps = max_steps
        self.steps = 0

    # ------------------------------------------------------------------ generator
    @classmethod
    def generate(cls, route, rng, max_steps=100):
        """A random board for ``route`` (the generator of the authors' released code), drawn with ``rng`` (random.Random)."""
        rooms = [(0, 0)]
        for c in route:
            dx, dy = LETTERS[c]
            rooms.append((rooms[-1][0] + dx, rooms[-1][1] + dy))
        # board: bounding box widened by 0 or 1 room on each side, independently
        x0 = min(r[0] for r in rooms) - rng.randint(0, 1)
        x1 = max(r[0] for r in rooms) + rng.randint(0, 1)
        y0 = min(r[1] for r in rooms) - rng.randint(0, 1)
        y1 = max(r[1] for r in rooms) + rng.randint(0, 1)
        rx, ry = x1 - x0 + 1, y1 - y0 + 1
        rooms = [(x - x0, y - y0) for x, y in rooms]
        doors = []
        keys = {}

        def centre(room):
            return ROOM * room[0] + 3, ROOM * room[1] + 3

        def add_door(room, dx, dy):
            cx, cy = centre(room)
            door = (cx + 3 * dx, cy + 3 * dy)
            doors.append(door)
            if rng.random() < P_LOCKED:
                key = (cx + rng.choice(KEY_OFFSETS), cy + rng.choice(KEY_OFFSETS))
                keys[key] = door  # a later key on the same cell replaces an earlier one

        for a, b in zip(rooms, rooms[1:]):
            add_door(a, b[0] - a[0], b[1] - a[1])
        if rx > 1 and ry > 1:
            for _ in range(min(rx, ry)):
                # a random room with a right and a lower neighbour, then one of them
                room = (rng.randrange(rx - 1), 1 + rng.randrange(ry - 1))
                dx, dy = (1, 0) if rng.random() < 0.5 else (0, -1)
                cx, cy = centre(room)
                if (cx + 3 * dx, cy + 3 * dy) in doors:
                    continue
                add_door(room, dx, dy)
        return cls((rx, ry), centre(rooms[0]), rooms[-1], doors, keys, max_steps=max_steps)

    # ---------------------------------------------------------------- queries
    def locked(self, cell):
        return cell in self.keys.values()

    def is_open_door(self, cell):
        return cell in self.doors and not self.locked(cell)

    def blocked(self, x, y):
        if not (0 <= x < self.width and 0 <= y < self.height):
            return True
        if (x, y) in self.doors:
            return self.locked((x, y))
        return on_wall_line(x, y)

    def in_goal(self):
        return room_of(*self.agent) == self.goal_room

    # ---------------------------------------------------------------- observation
    def observation(self):
        obs = [0.0] * OBS_SIZE
        ax, ay = self.agent
        if on_wall_line(ax, ay) and (ax, ay) not in self.doors:
            return obs
        room = room_of(ax, ay)

        def add(base, ox, oy):
            s = strength(ax, ay, ox, oy)
            if ox <= ax:
                obs[base + 0] += s  # left
            if ox >= ax:
                obs[base + 1] += s  # right
            if oy <= ay:
                obs[base + 2] += s  # down
            if oy >= ay:
                obs[base + 3] += s  # up

        for door in sorted(self.doors):
            if on_room_boundary(door[0], door[1], room):
                add(0 if self.locked(door) else 4, door[0], door[1])
        for key in sorted(self.keys):
            if inside_room(key[0], key[1], room):
                add(8, key[0], key[1])
        return obs

    # ----------------------------------------------------------------------- step
    def step(self, action):
        if isinstance(action, bool) or action not in (0, 1, 2, 3, 4):
            raise ValueError("action must be in 0..4, got %r" % (action,))
        if action == USE:
            if self.agent in self.keys:
                del self.keys[self.agent]  # picked up: its door unlocks
        else:
            dx, dy = MOVES[action]
            nx, ny = self.agent[0] + dx, self.agent[1] + dy
            if not self.blocked(nx, ny):
                self.agent = (nx, ny)
        self.steps += 1
        terminated = self.in_goal()
        reward = 1.0 if terminated else 0.0
        truncated = self.steps >= self.max_steps
        return self.observation(), reward, terminated, truncated
