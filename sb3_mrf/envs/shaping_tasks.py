"""Generated shaping tasks whose terms' roles are known: ground truth for the shaping report and for the transfer.

A task is a point that must travel to a far goal in a square: with Box actions (a velocity) or Discrete ones (moves
on a grid). The task's own reward ``r_o`` pays only at the goal, so that SAC on ``r_o`` alone rarely finds it. Each
term is built to play one role, its kind:

- ``helpful``: potential-based shaping towards the goal (Ng et al. 1999), ``f = gamma Phi(s') - Phi(s)`` with
  ``Phi(s) = -scale * |s - goal| / |start - goal|``: it leaves ``r_o``'s optimal policy as it is, and it pays along
  the way to the goal;
- ``noise``: potential-based shaping with a random potential, ``f = gamma u(tile(s')) - u(tile(s))`` times its
  scale, ``u`` a fixed draw in ``[-1, 1]`` per tile of a coarse tiling, centred on its mean: state-dependent, zero-mean
  over the square, and it points nowhere. Being potential-based, it leaves ``r_o``'s optimal policy as it is, so its
  policy's optimum is the task's: it cannot be adverse, and whatever it adds is noise;
- ``adverse``: a reward for being near the corner of the square farthest from the goal,
  ``scale * (1 - |s' - p| / diameter)`` per step, large enough that its optimum (staying at ``p``) outweighs the
  goal's reward when the terms are summed;
- ``decoy``: a reward for being near a point beside the path, about 40% of the way to the goal and off to the side,
  ``scale * exp(-|s' - p|^2 / (2 width^2))`` per step: its policy first moves the goal's way, which looks helpful
  early, and then stays at a state that is not the goal.

The layout (start, goal, points), the kinds and number of terms, and their scales are drawn from ``task_seed``; the
terms are named ``term_0 ..`` in a shuffled order, so that a name says nothing of its kind. ``term_kinds`` gives the
kinds in the order of ``shaping_names``: the labels to check a verdict against. Registered as ``ShapingTask-v0``
(``gym.make("ShapingTask-v0", task_seed=3, actions="discrete")``).
"""

from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_mrf.wrappers import SHAPING_INFO_KEY

KINDS = ("helpful", "noise", "adverse", "decoy")
# The shaping report's verdicts that are right for each kind: a helpful term taught (or taught and was outgrown), noise
# adds nothing pi_o uses, an adverse term pulls away from r_o's optimum, and a decoy does one or the other.
KIND_VERDICTS = {
    "helpful": ("helpful", "absorbed"),
    "noise": ("unused",),
    "adverse": ("adverse",),
    "decoy": ("adverse", "unused"),
}
ACTIONS = ("box", "discrete")
GOAL_REWARD = 100.0
STEP_COST = 0.05  # per step that does not reach the goal: an episode that wanders ends a little below 0
# Box: the square [-1, 1]^2, moves of at most BOX_STEP per axis, the goal reached within GOAL_RADIUS.
BOX_STEP, GOAL_RADIUS, BOX_HORIZON = 0.05, 0.1, 200
# Discrete: a GRID_SIZE x GRID_SIZE grid, moves up, down, left, right; the goal is one cell.
GRID_SIZE, GRID_HORIZON = 25, 150
GRID_MOVES = np.array([[0, 1], [0, -1], [-1, 0], [1, 0]])
# The goal is at least this far from the start, as a fraction of the square's side: a far goal.
MIN_GOAL_DISTANCE = 0.6
NOISE_TILES = 6  # the noise term's tiling is NOISE_TILES x NOISE_TILES cells
DECOY_WIDTH = 0.15  # the decoy term's reward falls off over about this distance from its point
DISCOUNT = 0.99  # of the helpful and noise terms' potential shaping: MRF's and SAC's default gamma


@dataclass(frozen=True)
class ShapingTerm:
    """One generated term: its kind, its scale, and the point it is about (adverse and decoy; else the goal)."""

    kind: str
    scale: float
    point: np.ndarray


class ShapingTask(gym.Env[np.ndarray, Any]):
    """
    One generated task (module docstring): a far goal, and shaping terms of known kinds.

    Observation: the position in ``[-1, 1]^2`` (float32); the layout is fixed by ``task_seed``, so it is not
    observed. ``r_o``: ``+100`` on the step that reaches the goal (which ends the episode), ``-0.05`` on every other
    step. Time limit: ``BOX_HORIZON`` steps (Box, 200), ``GRID_HORIZON`` (Discrete, 150), as a truncation.

    :param task_seed: draws the layout, the terms and their scales
    :param actions: ``"box"``, a velocity in ``[-1, 1]^2`` scaled to at most 0.05 per axis, or ``"discrete"``, moves
        on a ``GRID_SIZE`` x ``GRID_SIZE`` grid (25 x 25)
    :param kinds: the kinds of the terms, in any order (None: drawn from ``task_seed``: one helpful term on four
        tasks in five, up to two noise terms, up to one adverse and one decoy, at least one term in all)
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(self, task_seed: int = 0, actions: str = "box", kinds: tuple[str, ...] | None = None):
        if actions not in ACTIONS:
            raise ValueError(f"actions must be one of {ACTIONS}, got {actions!r}")
        unknown = sorted(set(kinds or ()) - set(KINDS))
        if unknown or (kinds is not None and len(kinds) == 0):
            raise ValueError(f"kinds must be a non-empty tuple of {KINDS}, got {kinds!r}")
        rng = np.random.default_rng(task_seed)
        self.task_seed, self.discrete = task_seed, actions == "discrete"
        self.start, self.goal = self._draw_far_apart(rng)
        terms = [self._draw_term(kind, rng) for kind in (kinds if kinds is not None else self._draw_kinds(rng))]
        order = rng.permutation(len(terms))
        self.terms = tuple(terms[i] for i in order)
        self.shaping_names = tuple(f"term_{i}" for i in range(len(self.terms)))
        self.term_kinds = tuple(term.kind for term in self.terms)
        self.noise_table = rng.uniform(-1.0, 1.0, (NOISE_TILES, NOISE_TILES))
        self.noise_table -= self.noise_table.mean()  # zero mean over the square
        self.observation_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.action_space = spaces.Discrete(len(GRID_MOVES)) if self.discrete else spaces.Box(-1.0, 1.0, (2,))
        self.max_episode_steps = GRID_HORIZON if self.discrete else BOX_HORIZON
        self.position = self.start.copy()

    # --- the layout --------------------------------------------------------------------------------------------

    def _draw_position(self, rng: np.random.Generator) -> np.ndarray:
        if self.discrete:
            return self._from_cell(rng.integers(0, GRID_SIZE, 2))
        return rng.uniform(-0.9, 0.9, 2)

    def _draw_far_apart(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        while True:
            start, goal = self._draw_position(rng), self._draw_position(rng)
            if np.linalg.norm(goal - start) >= 2.0 * MIN_GOAL_DISTANCE:  # the side is 2
                return start, goal

    @staticmethod
    def _draw_kinds(rng: np.random.Generator) -> list[str]:
        counts = {
            "helpful": int(rng.random() < 0.8),
            "noise": int(rng.integers(0, 3)),
            "adverse": int(rng.integers(0, 2)),
            "decoy": int(rng.integers(0, 2)),
        }
        if sum(counts.values()) == 0:
            counts["noise"] = 1
        return [kind for kind, count in counts.items() for _ in range(count)]

    def _draw_term(self, kind: str, rng: np.random.Generator) -> ShapingTerm:
        path = self.goal - self.start
        if kind == "helpful":  # the whole path's shaping, in r_o's units: up to half the goal's reward
            return ShapingTerm(kind, float(np.exp(rng.uniform(np.log(5.0), np.log(50.0)))), self.goal)
        if kind == "noise":  # a potential step of up to 2 * scale between tiles, the helpful term's size per tile
            return ShapingTerm(kind, float(np.exp(rng.uniform(np.log(1.0), np.log(10.0)))), self.goal)
        if kind == "adverse":  # the corner farthest from the goal; per step, so that staying there dominates
            corners = np.array([[-1.0, -1.0], [-1.0, 1.0], [1.0, -1.0], [1.0, 1.0]])
            point = corners[np.argmax(np.linalg.norm(corners - self.goal, axis=1))]
            return ShapingTerm(kind, float(np.exp(rng.uniform(np.log(1.0), np.log(3.0)))), point)
        side = np.array([-path[1], path[0]]) * rng.choice([-1.0, 1.0])  # the decoy: beside the path, 40% along
        point = np.clip(self.start + 0.4 * path + 0.35 * side, -1.0, 1.0)
        return ShapingTerm(kind, float(np.exp(rng.uniform(np.log(0.5), np.log(2.0)))), point)

    @staticmethod
    def _from_cell(cell: np.ndarray) -> np.ndarray:
        return (2.0 * cell / (GRID_SIZE - 1) - 1.0).astype(np.float64)

    @staticmethod
    def _to_cell(position: np.ndarray) -> np.ndarray:
        return np.rint((position + 1.0) * (GRID_SIZE - 1) / 2.0).astype(np.int64)

    # --- the terms ----------------------------------------------------------------------------------------------

    def potential(self, position: np.ndarray) -> float:
        """The helpful terms' potential without their scale: ``-|s - goal| / |start - goal|``."""
        return -float(np.linalg.norm(position - self.goal) / np.linalg.norm(self.start - self.goal))

    def noise(self, position: np.ndarray) -> float:
        """The noise terms' potential at the tile of ``position``, without their scale (zero mean over the tiles)."""
        tile = np.clip(((position + 1.0) / 2.0 * NOISE_TILES).astype(np.int64), 0, NOISE_TILES - 1)
        return float(self.noise_table[tile[0], tile[1]])

    def shaping_rewards(self, position: np.ndarray, next_position: np.ndarray) -> np.ndarray:
        """Every term of the step from ``position`` to ``next_position``, in the order of ``shaping_names``."""
        values = []
        for term in self.terms:
            if term.kind == "helpful":
                value = term.scale * (DISCOUNT * self.potential(next_position) - self.potential(position))
            elif term.kind == "noise":
                value = term.scale * (DISCOUNT * self.noise(next_position) - self.noise(position))
            elif term.kind == "adverse":
                value = term.scale * (1.0 - np.linalg.norm(next_position - term.point) / (2.0 * np.sqrt(2.0)))
            else:
                value = term.scale * np.exp(-np.sum((next_position - term.point) ** 2) / (2.0 * DECOY_WIDTH**2))
            values.append(value)
        return np.asarray(values, dtype=np.float32)

    # --- gymnasium ----------------------------------------------------------------------------------------------

    def reached_goal(self, position: np.ndarray) -> bool:
        if self.discrete:
            return bool(np.array_equal(self._to_cell(position), self._to_cell(self.goal)))
        return bool(np.linalg.norm(position - self.goal) <= GOAL_RADIUS)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.position = self.start.copy()
        return self.position.astype(np.float32), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self.discrete:
            cell = np.clip(self._to_cell(self.position) + GRID_MOVES[int(action)], 0, GRID_SIZE - 1)
            next_position = self._from_cell(cell)
        else:
            move = BOX_STEP * np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
            next_position = np.clip(self.position + move, -1.0, 1.0)
        info = {SHAPING_INFO_KEY: self.shaping_rewards(self.position, next_position)}
        self.position = next_position
        reached = self.reached_goal(next_position)
        return next_position.astype(np.float32), GOAL_REWARD if reached else -STEP_COST, reached, False, info


def make_shaping_task(task_seed: int = 0, actions: str = "box", kinds: tuple[str, ...] | None = None) -> gym.Env:
    """A generated task under its time limit: ``BOX_HORIZON`` steps with Box actions, ``GRID_HORIZON`` with Discrete."""
    task = ShapingTask(task_seed, actions, kinds)
    return gym.wrappers.TimeLimit(task, max_episode_steps=task.max_episode_steps)
