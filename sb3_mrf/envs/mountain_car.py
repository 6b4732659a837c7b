"""Mountain Car, energy-optimal, with the distance shaping rewards of Sec. 4.1 (paper Sec. 4.3)."""

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.envs.classic_control.continuous_mountain_car import Continuous_MountainCarEnv

from sb3_mrf.wrappers import SHAPING_INFO_KEY


class MountainCarShaping(gym.Wrapper[np.ndarray, np.ndarray, np.ndarray, np.ndarray]):
    """
    Gymnasium's ``MountainCarContinuous-v0`` with two distance shaping rewards.

    Original reward ``r_o``: gymnasium's own reward, unchanged: +100 on the step that reaches the goal,
    minus ``0.1 a^2`` on every step. It is already the sparse "energy optimal control" reward of Sec. 4.3:
    the only information on task completion comes at the goal, the rest is an energy cost.

    Shaping rewards, in ``info["shaping_rewards"]`` in this order, following the pattern of Eq. 10 (Sec. 4.3:
    "the form of these rewards are likely to the form we mentioned in section 4.1"), with ``x'`` the car's
    position after the step:

    - ``approach``: ``-|x_goal - x'|``, with ``x_goal = 0.45``; Eq. 10's ``r1``, helpful;
    - ``away``: ``|x_goal - x'|``; Eq. 10's ``r3 = |S_G - s|``, "the interference term", adverse: its policy stays
      as far from the goal as it can (the paper reports that this component's own return converges to about -20).

    ``approach + away = 0``: summed into ``r_o`` the two cancel, so ``sac_rs`` learns from ``r_o`` alone here.
    Eq. 10's ``r2 = |S_L - s|`` is not shipped: the paper counts it among the terms that "encourage the agent
    approaching the goal state", and as ``MountainCarContinuousShaped-v0``'s ``away`` (``|x' - x_left|``) the shaping
    report called it helpful on 9 of 10 seeds. Distances are in the track's units (the track spans 1.8), unscaled.

    :param env: A ``Continuous_MountainCarEnv``, unwrapped or not
    """

    shaping_names = ("approach", "away")

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        car = self.env.unwrapped
        position = float(car.state[0])
        distance_to_goal = abs(car.goal_position - position)
        shaping = [-distance_to_goal, distance_to_goal]
        info[SHAPING_INFO_KEY] = np.array(shaping, dtype=np.float32)
        return obs, float(reward), terminated, truncated, info


def make_mountain_car_shaped(**kwargs: Any) -> MountainCarShaping:
    """
    Entry point of ``MountainCarContinuousShaped-v1``; ``gym.make`` adds the 999-step time limit.

    :param kwargs: Passed to ``Continuous_MountainCarEnv`` (``render_mode``, ``goal_velocity``)
    """
    return MountainCarShaping(Continuous_MountainCarEnv(**kwargs))
