"""LambdaLoggerCallback: per-component lambda, similarity, temperatures and returns through SB3's logger, and the
per-policy evaluation, checked on a toy env whose rewards are known constants."""

import csv
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.logger import configure
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_mrf import MRF, LambdaLoggerCallback
from sb3_mrf.wrappers import SHAPING_INFO_KEY

EPISODE_LENGTH = 4
ORIGINAL_REWARD = 1.0  # r_o of every step, so every policy's episode return is EPISODE_LENGTH
SHAPING = (0.5, -2.0)  # f_a, f_b of every step


class ConstantRewardEnv(gym.Env):
    """Episodes of ``EPISODE_LENGTH`` steps; every step pays ``r_o = 1`` and the shaping rewards ``shaping``."""

    shaping_names = ("a", "b")

    def __init__(self, discrete: bool = False, shaping: tuple[float, float] = SHAPING):
        self.action_space = spaces.Discrete(3) if discrete else spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.observation_space = spaces.Box(0.0, 1.0, (1,), np.float32)
        self.shaping = np.array(shaping, dtype=np.float32)
        self.steps = 0

    def _obs(self) -> np.ndarray:
        return np.array([self.steps / EPISODE_LENGTH], dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.steps = 0
        return self._obs(), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.steps += 1
        terminated = self.steps == EPISODE_LENGTH
        return self._obs(), ORIGINAL_REWARD, terminated, False, {SHAPING_INFO_KEY: self.shaping.copy()}


def make_model(env: Any, tmp_path: Path, **kwargs: Any) -> MRF:
    model = MRF(
        "MlpPolicy", env, learning_starts=16, batch_size=16, seed=0, policy_kwargs=dict(net_arch=[16]), **kwargs
    )
    model.set_logger(configure(str(tmp_path), ["csv"]))
    return model


def read_csv_log(folder: Path) -> list[dict[str, float]]:
    """The rows of ``progress.csv``, each holding only the keys recorded before that dump."""
    with open(folder / "progress.csv", newline="") as file:
        return [{key: float(value) for key, value in row.items() if value != ""} for row in csv.DictReader(file)]


def last_value(rows: list[dict[str, float]], key: str) -> float:
    values = [row[key] for row in rows if key in row]
    assert values, f"{key} was never logged"
    return values[-1]


@pytest.mark.parametrize("discrete", [False, True])
def test_every_component_key_reaches_the_csv_log(tmp_path, discrete: bool):
    model = make_model(ConstantRewardEnv(discrete), tmp_path)
    callback = LambdaLoggerCallback(eval_env=ConstantRewardEnv(discrete), eval_freq=40, n_eval_episodes=2)
    model.learn(80, callback=callback, log_interval=1)
    rows = read_csv_log(tmp_path)
    logged = set().union(*rows)

    expected = {
        *(f"train/{key}/{name}" for key in ("lambda", "similarity") for name in ("a", "b")),
        *(f"train/ent_coef/{name}" for name in ("a", "b", "target")),
        *(f"rollout/{key}/{name}" for key in ("ep_rew", "ep_shaping") for name in ("a", "b")),
        *(f"eval/mean_reward/{name}" for name in ("a", "b", "target")),
    }
    assert expected <= logged, expected - logged
    lambdas = [last_value(rows, f"train/lambda/{name}") for name in ("a", "b")]
    assert all(value >= 0 for value in lambdas)
    np.testing.assert_allclose(sum(lambdas), 1.0, rtol=1e-5)
    assert all(-1 <= last_value(rows, f"train/similarity/{name}") <= 1 for name in ("a", "b"))
    assert all(last_value(rows, f"train/ent_coef/{name}") > 0 for name in ("a", "b", "target"))


def test_component_episode_return_is_the_original_return_plus_the_shaping_sum(tmp_path):
    model = make_model(ConstantRewardEnv(), tmp_path)
    model.learn(60, callback=LambdaLoggerCallback(), log_interval=1)
    rows = read_csv_log(tmp_path)
    original_return = last_value(rows, "rollout/ep_rew_mean")
    assert original_return == pytest.approx(EPISODE_LENGTH * ORIGINAL_REWARD)
    for name, shaping in zip(("a", "b"), SHAPING, strict=True):
        shaping_return = last_value(rows, f"rollout/ep_shaping/{name}")
        assert shaping_return == pytest.approx(EPISODE_LENGTH * shaping)
        assert last_value(rows, f"rollout/ep_rew/{name}") == pytest.approx(original_return + shaping_return)
    assert not any(key.startswith("eval/") for key in set().union(*rows))


def test_component_returns_average_over_the_episodes_of_every_sub_env(tmp_path):
    # Both sub-envs end their episodes on the same steps, so each contributes as many episodes.
    # Monitor-wrapped, as make_vec_env does: the callback reads the episode ends off Monitor's info.
    env = DummyVecEnv(
        [
            lambda: Monitor(ConstantRewardEnv(shaping=(0.5, -2.0))),
            lambda: Monitor(ConstantRewardEnv(shaping=(1.0, 0.0))),
        ]
    )
    model = make_model(env, tmp_path)
    model.learn(60, callback=LambdaLoggerCallback(), log_interval=1)
    rows = read_csv_log(tmp_path)
    assert last_value(rows, "rollout/ep_shaping/a") == pytest.approx(EPISODE_LENGTH * 0.75)
    assert last_value(rows, "rollout/ep_shaping/b") == pytest.approx(EPISODE_LENGTH * -1.0)
    assert last_value(rows, "rollout/ep_rew/b") == pytest.approx(EPISODE_LENGTH * (ORIGINAL_REWARD - 1.0))


@pytest.mark.parametrize("discrete", [False, True])
def test_evaluate_components_returns_every_policys_original_return(tmp_path, discrete: bool):
    model = make_model(ConstantRewardEnv(discrete), tmp_path, original_reward_auxiliary=True)
    callback = LambdaLoggerCallback(eval_env=ConstantRewardEnv(discrete), eval_freq=10_000, n_eval_episodes=2)
    model.learn(40, callback=callback)
    evaluation = callback.evaluate_components()
    assert set(evaluation) == {"a", "b", "original", "target"}
    # The eval env's reward is r_o alone: EPISODE_LENGTH, whatever each policy does.
    for value in evaluation.values():
        assert value == pytest.approx(EPISODE_LENGTH * ORIGINAL_REWARD)
    assert model.policy.acting_component == -1  # pi_o acts again after the evaluation


def greedy_return(model: MRF, component: int, env: gym.Env) -> float:
    """One episode of ``pi_component``'s greedy action, read straight off the actor's logits."""
    observation, _ = env.reset(seed=0)
    total, done = 0.0, False
    while not done:
        with th.no_grad():
            features = model.policy.actor_features(th.as_tensor(observation[None]))
            action = int(model.policy.actor(features)[component].argmax(dim=-1))
        observation, reward, terminated, truncated, _ = env.step(action)
        total, done = total + float(reward), terminated or truncated
    return total


def test_evaluate_components_runs_each_components_own_policy(tmp_path):
    # On Random Walk the return depends on the actions, so each component's own policy must be the one acting.
    model = MRF(
        "MlpPolicy",
        gym.make("RandomWalk-v0"),
        learning_starts=32,
        batch_size=32,
        seed=0,
        policy_kwargs=dict(net_arch=[16]),
    )
    model.set_logger(configure(str(tmp_path), ["csv"]))
    callback = LambdaLoggerCallback(eval_env=gym.make("RandomWalk-v0"), eval_freq=10_000, n_eval_episodes=1)
    model.learn(100, callback=callback)
    evaluation = callback.evaluate_components()
    assert list(evaluation) == list(model.component_names)
    for component, name in enumerate(model.component_names):
        assert evaluation[name] == pytest.approx(greedy_return(model, component, gym.make("RandomWalk-v0"))), name
