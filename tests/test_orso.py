"""ORSO, the online reward selection baseline: its bandit's rule, its step count, its learners' rewards, save/load."""

import argparse
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.monitor import Monitor

from sb3_mrf import ShapingRewardWrapper
from sb3_mrf.benchmark.orso import ORSO, UCB1
from sb3_mrf.wrappers import SHAPING_INFO_KEY
from sb3_mrf.zoo import config_path

ENV_ID = "MountainCarContinuousShaped-v1"  # two terms, approach and away
TINY = dict(learning_starts=50, batch_size=32, policy_kwargs=dict(net_arch=[16]), seed=0)


def short_episodes() -> gym.Env:
    """The paper's Mountain Car in 50-step episodes, so that a few hundred steps make several rounds."""
    return gym.make(ENV_ID, max_episode_steps=50)


class Recorder(gym.Wrapper):
    """Counts its own ``step`` calls, keeping each step's reward (``r_o``) and shaping vector."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.rewards: list[float] = []
        self.shaping: list[np.ndarray] = []

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.rewards.append(float(reward))
        self.shaping.append(info[SHAPING_INFO_KEY].copy())
        return obs, reward, terminated, truncated, info


def test_ucb1_plays_each_arm_once_then_the_highest_upper_bound_on_the_scaled_returns():
    bandit = UCB1(3)
    for arm, returns in enumerate([[1.0], [5.0, 5.0], [4.0]]):
        assert bandit.select() == arm
        bandit.update(arm, returns)
    assert bandit.select() == bandit.best() == 1  # one round each, the same bonus: the best mean return
    for _ in range(9):
        bandit.update(1, [5.0])
    # t = 12 rounds, the returns' range 4: arm 2's bound 4 + 4 sqrt(2 ln 12) = 12.9 beats arm 1's
    # 5 + 4 sqrt(2 ln 12 / 10) = 7.8 and arm 0's 9.9
    assert (bandit.select(), bandit.best()) == (2, 1)
    greedy = UCB1(3, coef=0.0)
    for arm, returns in enumerate([[1.0], [5.0], [4.0]]):
        greedy.update(arm, returns)
    assert greedy.select() == 1


def test_ucb1_values_an_arm_by_its_latest_episodes_and_breaks_ties_by_the_least_played():
    bandit = UCB1(2, window=2)
    bandit.update(0, [0.0, 0.0, 0.0, 10.0, 10.0])
    bandit.update(1, [9.0])
    assert (bandit.value(0), bandit.best()) == (10.0, 0)
    bandit.update(1, [])  # a round without a whole episode is no evidence
    assert bandit.plays == [1, 1]
    tied = UCB1(2)
    tied.update(0, [1.0])
    tied.update(1, [1.0])
    assert tied.select() == 0  # equal scores and rounds: the lower index
    tied.update(0, [1.0])
    assert tied.select() == 1  # equal scores: the arm played least
    assert UCB1(2).best() == 0  # before any return


def test_every_env_step_is_counted_and_each_learner_stores_r_o_plus_its_term(tmp_path):
    recorder = Recorder(short_episodes())
    evaluations = EvalCallback(
        Monitor(short_episodes()), eval_freq=200, n_eval_episodes=1, log_path=str(tmp_path), verbose=0
    )
    model = ORSO("MlpPolicy", recorder, round_steps=100, **TINY)
    model.learn(600, callback=evaluations)
    assert len(recorder.rewards) == model.num_timesteps == sum(learner.num_timesteps for learner in model.learners)
    assert model.num_timesteps == 600
    np.testing.assert_array_equal(evaluations.evaluations_timesteps, [200, 400, 600])  # on the counted steps
    # A round has at least 100 steps and ends with an episode, here every 50 steps: each ends at 100
    assert [end for _, end in model.rounds] == [100, 200, 300, 400, 500, 600]
    # every round judged on its two whole episodes, an arm's value on its latest 10
    assert sum(model.bandit.plays) == 6
    assert [len(recent) for recent in model.bandit.recent] == [min(10, 2 * plays) for plays in model.bandit.plays]
    taken: dict[int, list[int]] = {0: [], 1: []}
    start = 0
    for arm, end in model.rounds:
        taken[arm] += range(start, end)
        start = end
    for arm, learner in enumerate(model.learners):
        steps = taken[arm]
        assert steps and learner.num_timesteps == len(steps)
        expected = [recorder.rewards[t] + recorder.shaping[t][arm] for t in steps]
        np.testing.assert_allclose(learner.replay_buffer.rewards[: len(steps), 0], expected, rtol=1e-5, atol=1e-6)
        # SAC's schedule in the learner's own steps: one gradient step per step after its learning_starts
        assert learner._n_updates == len(steps) - TINY["learning_starts"]


def test_predict_acts_with_the_best_rated_learner_and_a_saved_model_acts_the_same(tmp_path):
    model = ORSO("MlpPolicy", short_episodes(), round_steps=50, **TINY)
    model.learn(200)
    obs = np.array([-0.5, 0.01], dtype=np.float32)
    actions = [learner.predict(obs, deterministic=True)[0] for learner in model.learners]
    assert not np.allclose(actions[0], actions[1])  # learnt on different rewards
    for arm, returns in ((1, [1e6]), (0, [1e7])):
        model.bandit.update(arm, returns)
        assert model.bandit.best() == arm
        np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], actions[arm])
    model.save(tmp_path / "orso")
    loaded = ORSO.load(tmp_path / "orso", device="cpu")
    assert (loaded.bandit.best(), loaded.num_timesteps, tuple(loaded.term_names)) == (0, 200, ("approach", "away"))
    for learner, saved in zip(loaded.learners, model.learners, strict=True):
        np.testing.assert_array_equal(
            learner.predict(obs, deterministic=True)[0], saved.predict(obs, deterministic=True)[0]
        )
        assert learner.log_ent_coef.item() == saved.log_ent_coef.item()  # the temperature, not only the networks


def test_orso_refuses_what_it_cannot_run_saying_why():
    with pytest.raises(ValueError, match=r"one per shaping term, and .* emits none"):
        ORSO("MlpPolicy", ShapingRewardWrapper(gym.make("Pendulum-v1"), {}))
    with pytest.raises(ValueError, match="explore with action_noise"):
        ORSO("MlpPolicy", short_episodes(), use_sde=True)
    with pytest.raises(AssertionError, match="only supports"):  # SB3's SAC has no Discrete actions
        ORSO("MlpPolicy", "RandomWalk-v0")


def test_the_zoo_knows_algo_orso_and_its_default_config(tmp_path):
    import rl_zoo3.exp_manager
    import rl_zoo3.utils

    from sb3_mrf import zoo

    zoo.register()
    assert rl_zoo3.utils.ALGOS["orso"] is ORSO
    manager = rl_zoo3.exp_manager.ExperimentManager(argparse.Namespace(), "orso", ENV_ID, str(tmp_path))
    assert Path(manager.config) == Path(config_path("orso.yml"))
