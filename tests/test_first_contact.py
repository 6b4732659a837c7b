"""A user's own env meeting MRF for the first time: the slips it can have get an error that names the fix."""

import warnings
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


# --- MRF's own errors ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("with_env", [False, True])
def test_loading_a_sac_file_says_it_holds_a_sac_model_and_what_to_do(tmp_path, with_env):
    from stable_baselines3 import SAC

    SAC("MlpPolicy", "Pendulum-v1", policy_kwargs=dict(net_arch=[8])).save(tmp_path / "sac")
    with pytest.raises(ValueError) as error:
        MRF.load(tmp_path / "sac", env=gym.make("Pendulum-v1") if with_env else None)
    message = str(error.value)
    assert message.startswith(
        "This file holds a SAC model (its policy class is from stable_baselines3.sac.policies), not an MRF one: "
        "load it with SAC's own load."
    )
    assert "train MRF('MlpPolicy', env) instead" in message
    with open(tmp_path / "sac.zip", "rb") as stream, pytest.raises(ValueError, match="holds a SAC model"):
        MRF.load(stream)


def test_a_model_saved_by_mrf_loads_from_a_stream(tmp_path):
    MRF("MlpPolicy", OwnEnv(), policy_kwargs=dict(net_arch=[8])).save(tmp_path / "mrf")
    with open(tmp_path / "mrf.zip", "rb") as stream:
        assert MRF.load(stream, env=OwnEnv()).shaping_names == OwnEnv().shaping_names


@pytest.mark.parametrize("option", [{"use_sde": True}, {"log_std_init": -3.0}])
@pytest.mark.parametrize("env_id", ["RandomWalk-v0", "Pendulum-v1"])
def test_sacs_actor_options_are_refused_with_the_reason(option, env_id):
    from sb3_mrf import ShapingRewardWrapper

    env = gym.make(env_id) if env_id == "RandomWalk-v0" else ShapingRewardWrapper(gym.make(env_id), {})
    with pytest.raises(ValueError) as error:
        MRF("MlpPolicy", env, policy_kwargs=option)
    assert str(error.value).startswith(
        f"policy_kwargs {sorted(option)} are options of SAC's actor (gSDE, its initial log std), which MRF's "
        "policies do not have: remove them."
    )


@pytest.mark.parametrize("env_id", ["RandomWalk-v0", "Pendulum-v1"])
def test_sacs_use_sde_is_refused_with_the_reason(env_id):
    with pytest.raises(ValueError) as error:
        MRF("MlpPolicy", env_id, use_sde=True)
    assert str(error.value).startswith(
        "use_sde=True asks for SAC's gSDE exploration, which MRF's policies do not have: remove it"
    )


def test_action_noise_on_discrete_actions_is_refused_not_ignored():
    from stable_baselines3.common.noise import NormalActionNoise

    with pytest.raises(ValueError) as error:
        MRF("MlpPolicy", "RandomWalk-v0", action_noise=NormalActionNoise(np.zeros(1), np.ones(1)))
    assert str(error.value) == (
        "action_noise perturbs Box actions, and this env's actions are Discrete: remove it. Discrete policies "
        "explore through their entropy (ent_coef, target_entropy)."
    )


def test_the_report_on_a_bare_gym_env_evaluates_without_sb3s_monitor_warning():
    from sb3_mrf import ShapingRewardWrapper

    def upright(obs: Any, action: Any, next_obs: Any, info: Any) -> float:
        return float(next_obs[0])

    model = MRF("MlpPolicy", ShapingRewardWrapper(gym.make("Pendulum-v1"), {"upright": upright}), learning_starts=10)
    model.learn(20)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the README's quick start call, with a plain gym.make env
        report = model.shaping_report(eval_env=gym.make("Pendulum-v1"), n_eval_episodes=1)
    assert np.isfinite(report.target_return)


# --- every step that changes learning is counted ---------------------------------------------------------------


class CountingEnv(OwnEnv):
    """Counts ``step`` over every instance a run creates (class-wide), so that no hidden copy goes unseen."""

    steps = 0

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        type(self).steps += 1
        return super().step(action)


gym.register("CountingFiveStep-v0", entry_point=CountingEnv)


@pytest.mark.parametrize("make_env", ["by_hand", "registered"])
@pytest.mark.parametrize("n_envs", [1, 3])
def test_with_the_default_settings_every_env_step_is_one_of_num_timesteps(make_env, n_envs):
    from stable_baselines3.common.env_util import make_vec_env

    CountingEnv.steps = 0
    env = make_vec_env(CountingEnv if make_env == "by_hand" else "CountingFiveStep-v0", n_envs=n_envs, seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the default is one algorithm on any env: nothing to warn about
        model = MRF("MlpPolicy", env, learning_starts=30, policy_kwargs=dict(net_arch=[8]), seed=0)
        # past 1000 steps, where the evaluated guide of e3d1702 played its first uncounted episodes
        model.learn(1_100)
    assert model.behaviour_schedule is not None and model.behaviour_schedule.acting_steps[:-1].sum() > 0
    assert CountingEnv.steps == model.num_timesteps
