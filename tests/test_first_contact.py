"""A user's own env meeting MRF for the first time: the slips it can have get an error that names the fix."""

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from sb3_mrf import MRF, LambdaLoggerCallback, ShapingInfoError
from sb3_mrf.wrappers import SHAPING_INFO_KEY, SHAPING_NAMES_ATTR


class FiveStepEnv(gym.Env):
    """Five steps to an episode's end; ``step`` writes two shaping rewards into ``info``."""

    def __init__(self):
        self.observation_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict]:
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(2, dtype=np.float32), {}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        self.t += 1
        terminated = self.t == 5
        return np.zeros(2, dtype=np.float32), 0.0, terminated, False, self.info(terminated)

    def info(self, terminated: bool) -> dict[str, Any]:
        return {SHAPING_INFO_KEY: [0.1, -0.2]}


class OwnEnv(FiveStepEnv):
    """Names its shaping rewards as an attribute: the route MRF reads."""

    def __init__(self):
        super().__init__()
        self.shaping_names = ("a", "b")


class NamesInInfoEnv(FiveStepEnv):
    """Puts the names into the step info instead of declaring them on the env."""

    def info(self, terminated: bool) -> dict[str, Any]:
        return {**super().info(terminated), SHAPING_NAMES_ATTR: ("a", "b")}


class SkipsTheLastStepEnv(OwnEnv):
    """Writes no shaping rewards on the step that ends an episode."""

    def info(self, terminated: bool) -> dict[str, Any]:
        return {} if terminated else super().info(terminated)


def test_the_own_env_route_trains():
    model = MRF("MlpPolicy", OwnEnv(), learning_starts=8, batch_size=8, policy_kwargs=dict(net_arch=[8]), seed=0)
    model.learn(12)
    assert model.shaping_names == ("a", "b")


def test_names_written_into_info_get_the_fix_to_declare_them_on_the_env():
    with pytest.raises(ShapingInfoError, match=r"from that attribute of the env, not from info.*self\.shaping_names ="):
        MRF("MlpPolicy", NamesInInfoEnv())


@pytest.mark.parametrize("callback", [None, LambdaLoggerCallback(report=False)])
def test_an_episode_end_without_shaping_rewards_names_the_env_the_step_and_the_fix(callback):
    # LambdaLoggerCallback reads each step before the replay buffer does: its error must be the buffer's
    model = MRF("MlpPolicy", SkipsTheLastStepEnv(), learning_starts=100, seed=0)
    with pytest.raises(ShapingInfoError) as error:
        model.learn(20, callback=callback)
    message = str(error.value)
    assert "env 0 has no 'shaping_rewards' key, though the 4 earlier steps in the replay buffer had it" in message
    assert "This step ended an episode" in message
    assert "must write info['shaping_rewards'] on every step" in message
    assert model.num_timesteps == 5
