"""MRF's constructor parameters and SB3's training options: every parameter survives save/load, the discrete
advantage fusion round-trips, SubprocVecEnv with VecNormalize, and gradient_steps, train_freq,
target_update_interval, optimize_memory_usage and learning-rate schedules each have their effect. Last, the
errors that no other test triggers."""

import dataclasses
import inspect
import re
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.vec_env import SubprocVecEnv, VecNormalize

from sb3_mrf import MRF, MultiRewardReplayBuffer, ShapingRewardWrapper, TransferConfig
from sb3_mrf.mrf import mrf as mrf_module
from sb3_mrf.mrf.policies import ComponentCritics, MRFPolicy
from sb3_mrf.wrappers import SHAPING_INFO_KEY, VectorRewardAdapter, get_shaping_rewards
from sb3_mrf.zoo import config_path

TINY = dict(learning_starts=64, batch_size=32, seed=0, policy_kwargs=dict(net_arch=[32]))


def cos_theta(obs, action, next_obs, info) -> float:
    return float(next_obs[0])


def slowness(obs, action, next_obs, info) -> float:
    return -abs(float(next_obs[2]))


def make_pendulum() -> gym.Env:
    # Pendulum-v1 observations are (cos theta, sin theta, theta dot).
    return ShapingRewardWrapper(gym.make("Pendulum-v1"), {"upright": cos_theta, "slow": slowness})


def make_model(env: Any, **kwargs: Any) -> MRF:
    policy_kwargs = {**TINY["policy_kwargs"], **kwargs.pop("policy_kwargs", {})}
    return MRF("MlpPolicy", env, **{**TINY, **kwargs, "policy_kwargs": policy_kwargs})


def random_walk_observations() -> np.ndarray:
    """Every non-terminal state of the default chain, one-hot."""
    return np.eye(7, dtype=np.float32)[1:6]


# --- every constructor parameter survives save/load -----------------------------------------------------------


class UsersReplayBuffer(MultiRewardReplayBuffer):
    """A user's buffer subclass, which MRF accepts and a loaded model keeps."""


# A value other than the default for every parameter of MRF.__init__, all in one model that can learn.
NON_DEFAULTS: dict[str, Any] = dict(
    learning_rate=7e-4,
    buffer_size=5_000,
    learning_starts=40,
    batch_size=16,
    tau=0.02,
    gamma=0.95,
    train_freq=(2, "step"),
    gradient_steps=2,
    action_noise=NormalActionNoise(np.zeros(1), np.full(1, 0.1)),
    replay_buffer_class=UsersReplayBuffer,
    replay_buffer_kwargs=dict(handle_timeout_termination=False),
    optimize_memory_usage=True,
    ent_coef="auto_0.5",
    target_update_interval=2,
    target_entropy=-0.5,
    reg_coef=0.3,
    kl_coef=2.0,
    fusion="advantage",
    # Every field away from both presets: Eq. 8 with the guided pull, scheduled segments and the return bound.
    transfer=TransferConfig(
        objective="bound",
        guide_coef=3.0,
        behaviour="scheduled",
        episode_return_bound=True,
        segment_length=7,
        auxiliary_segment_length=9,
        initial_share=0.4,
        final_share=0.2,
        anneal_fraction=0.3,
        greedy_fraction=0.7,
        diagnostic_interval=3,
    ),
    original_reward_auxiliary=True,
    critic_diversity_coef=0.1,
    stats_window_size=7,
    policy_kwargs=dict(net_arch=[16], n_critics=3, lambda_net_arch=[8], share_actor_trunk=True),
    verbose=1,
    seed=3,
)
# Not attributes of a saved model: what to learn from, evaluate on and where (SB3 does not save the device either).
NOT_SAVED = {"policy", "env", "device", "_init_setup_model"}
# SAC's parameters that MRF refuses whatever their value but SAC's default (its policies have no gSDE)
ONLY_DEFAULT = {"use_sde"}
# The attribute that holds a parameter, where SB3 names it otherwise.
ATTRIBUTE = {"stats_window_size": "_stats_window_size"}


def comparable(value: Any) -> Any:
    """Action noise has no ``__eq__``: compare its repr, which shows its mean and std."""
    return repr(value) if isinstance(value, NormalActionNoise) else value


def test_every_constructor_parameter_survives_save_and_load(tmp_path):
    parameters = set(inspect.signature(MRF.__init__).parameters) - {"self"}
    # A new parameter fails here until it is given a non-default value above, and so is checked below
    assert parameters - NOT_SAVED - ONLY_DEFAULT == set(NON_DEFAULTS) | {"tensorboard_log"}

    model = MRF("MlpPolicy", make_pendulum(), tensorboard_log=str(tmp_path / "tb"), **NON_DEFAULTS)
    model.learn(60)  # the options work together
    model.save(tmp_path / "mrf")
    loaded = MRF.load(tmp_path / "mrf", env=make_pendulum())
    # Each value against its default (kl_coef other than 1 needs Eq. 8: the paper's form)
    default = MRF("MlpPolicy", make_pendulum(), transfer="paper")
    paper, guided = TransferConfig.paper(), TransferConfig.guided()
    for field in dataclasses.fields(TransferConfig):
        value = getattr(NON_DEFAULTS["transfer"], field.name)
        assert value != getattr(paper, field.name) or value != getattr(guided, field.name), field.name

    for name in sorted(parameters - NOT_SAVED - ONLY_DEFAULT):
        attribute = ATTRIBUTE.get(name, name)
        expected = comparable(getattr(model, attribute))
        assert comparable(getattr(loaded, attribute)) == expected, name
        assert comparable(getattr(default, attribute)) != expected, f"{name} did not take its non-default value"
    assert loaded.behaviour_schedule.segment_length == 7
    assert loaded.behaviour_schedule.auxiliary_segment_length == 9
    assert loaded.policy.n_critics == 3 and loaded.policy.share_actor_trunk
    loaded.learn(20, reset_num_timesteps=False)  # and go on learning
    assert loaded.num_timesteps == 80


def test_the_discrete_advantage_fusion_round_trips_its_scale_and_lambda(tmp_path):
    model = make_model(gym.make("RandomWalk-v0"), fusion="advantage").learn(150)
    scale = model.policy.advantage_scale.clone()
    assert th.isfinite(scale).all()  # set by training; NaN until then
    model.save(tmp_path / "mrf")
    loaded = MRF.load(tmp_path / "mrf", env=gym.make("RandomWalk-v0"))
    assert loaded.fusion == "advantage"
    th.testing.assert_close(loaded.policy.advantage_scale, scale, rtol=0, atol=0)
    observations = random_walk_observations()
    np.testing.assert_array_equal(loaded.lambda_weights(observations), model.lambda_weights(observations))
    # The scale is what the fusion reads: another scale gives another lambda
    with th.no_grad():
        loaded.policy.advantage_scale[0] *= 10
    assert not np.allclose(loaded.lambda_weights(observations), model.lambda_weights(observations))


# --- vector envs ----------------------------------------------------------------------------------------------


def test_subprocess_envs_under_vec_normalize_store_each_envs_shaping_rewards():
    # "module:id" makes each worker process import sb3_mrf, which registers the env
    env = VecNormalize(
        make_vec_env("sb3_mrf:RandomWalk-v0", n_envs=2, seed=0, vec_env_cls=SubprocVecEnv), norm_obs=False
    )
    try:
        model = make_model(env, learning_starts=32)
        model.learn(160)
        buffer = model.replay_buffer
        assert model.get_vec_normalize_env() is env
        assert buffer.n_envs == 2 and buffer.pos == 80
        # Eq. 10 at the state reached, one-hot in next_observations: approach -|6 - s'|, leave_left s', away |6 - s'|
        reached = buffer.next_observations[: buffer.pos].argmax(axis=-1)  # [T, 2]
        expected = np.stack([-np.abs(6 - reached), reached, np.abs(6 - reached)], axis=-1)
        np.testing.assert_array_equal(buffer.shaping_rewards[: buffer.pos], expected)
        assert not np.array_equal(reached[:, 0], reached[:, 1])  # two envs, two walks
        logged = model.logger.name_to_value
        assert all(np.isfinite(logged[f"train/{key}"]) for key in ("critic_loss", "actor_loss", "distillation_loss"))
    finally:
        env.close()


# --- SB3's training options -----------------------------------------------------------------------------------


class CountingCalls:
    """Wraps a function and counts its calls."""

    def __init__(self, function):
        self.function, self.calls = function, 0

    def __call__(self, *args, **kwargs):
        self.calls += 1
        return self.function(*args, **kwargs)


@pytest.mark.parametrize(("train_freq", "gradient_steps", "per_call"), [(1, 3, 3), ((4, "step"), -1, 4)])
def test_gradient_steps_per_train_call_are_what_was_asked(train_freq, gradient_steps: int, per_call: int):
    model = make_model(make_pendulum(), train_freq=train_freq, gradient_steps=gradient_steps, learning_starts=40)
    model.replay_buffer.sample = sampled = CountingCalls(model.replay_buffer.sample)
    model.train = trained = CountingCalls(model.train)
    model.learn(80)
    # One train call per rollout after learning_starts: 80 - 40 steps, in rollouts of 1 or 4
    assert trained.calls == 40 // (1 if train_freq == 1 else 4)
    assert sampled.calls == model._n_updates == per_call * trained.calls
    assert model.logger.name_to_value["train/n_updates"] == model._n_updates


def test_train_freq_in_episodes_trains_after_every_second_episode():
    model = make_model(gym.make("RandomWalk-v0"), train_freq=(2, "episode"), learning_starts=20)
    episodes_at_train: list[int] = []
    train = model.train

    def recording_train(*args, **kwargs):
        episodes_at_train.append(model._episode_num)
        return train(*args, **kwargs)

    model.train = recording_train
    model.learn(150)
    assert len(episodes_at_train) > 3
    assert all(episodes % 2 == 0 for episodes in episodes_at_train), episodes_at_train
    assert model._n_updates == len(episodes_at_train)  # gradient_steps=1 per train call


def test_target_critics_update_every_target_update_interval_gradient_steps(monkeypatch):
    polyak = CountingCalls(mrf_module.polyak_update)
    monkeypatch.setattr(mrf_module, "polyak_update", polyak)
    model = make_model(make_pendulum(), gradient_steps=6, target_update_interval=3, learning_starts=40)
    model.train = trained = CountingCalls(model.train)
    model.learn(50)
    assert trained.calls == 10
    # At gradient steps 0 and 3 of each call's 6, the weights and then (as in SAC) the BatchNorm statistics.
    assert polyak.calls == 2 * 2 * trained.calls


def test_the_memory_efficient_buffer_keeps_shaping_rewards_beside_their_next_observations():
    model = make_model(
        make_pendulum(), optimize_memory_usage=True, replay_buffer_kwargs=dict(handle_timeout_termination=False)
    )
    model.learn(150)
    buffer = model.replay_buffer
    assert buffer.optimize_memory_usage and not hasattr(buffer, "next_observations")  # read from the next row
    data = buffer.sample(64)
    # "upright" is cos(theta') of the next observation, which this buffer reads from the next row
    th.testing.assert_close(data.shaping_rewards[:, 0], data.next_observations[:, 0])
    th.testing.assert_close(data.shaping_rewards[:, 1], -data.next_observations[:, 2].abs())


@pytest.mark.parametrize("make_env", [make_pendulum, lambda: gym.make("RandomWalk-v0")], ids=["box", "discrete"])
def test_a_learning_rate_schedule_sets_every_optimizers_rate(make_env):
    def schedule(progress_remaining: float) -> float:
        return 1e-4 + 1e-3 * progress_remaining

    model = make_model(make_env(), learning_rate=schedule, learning_starts=40)
    model.learn(100)
    rate = schedule(model._current_progress_remaining)  # at the last train call
    assert rate < schedule(0.5)
    optimizers = [model.actor.optimizer, model.critic.optimizer, model.lambda_net.optimizer, model.ent_coef_optimizer]
    for optimizer in optimizers:
        assert [group["lr"] for group in optimizer.param_groups] == pytest.approx([rate])
    assert model.logger.name_to_value["train/learning_rate"] == pytest.approx(rate)


# --- errors that no other test triggers -----------------------------------------------------------------------


def test_a_model_without_env_and_names_raises():
    with pytest.raises(ValueError, match=re.escape("MRF needs an env to learn its shaping rewards' names: pass env=")):
        MRF("MlpPolicy", None)


def test_a_replay_buffer_without_shaping_rewards_raises():
    expected = "MRF needs a replay buffer that stores the shaping rewards, got ReplayBuffer. Leave replay_buffer_class"
    with pytest.raises(ValueError, match=re.escape(expected)):
        MRF("MlpPolicy", make_pendulum(), replay_buffer_class=ReplayBuffer)


def test_a_non_positive_initial_temperature_raises():
    with pytest.raises(ValueError, match=re.escape("The initial value of ent_coef must be positive, got 'auto_0'")):
        MRF("MlpPolicy", make_pendulum(), ent_coef="auto_0")


def test_a_shared_critic_trunk_without_hidden_layers_raises():
    with pytest.raises(ValueError, match="A shared critic trunk needs at least one hidden layer: give a non-empty"):
        MRF("MlpPolicy", make_pendulum(), policy_kwargs=dict(net_arch=[], share_critic_trunk=True))
    with pytest.raises(ValueError, match="A shared critic trunk needs at least one hidden layer"):
        ComponentCritics(3, 1, 1, [], n_components=2, n_critics=2, activation_fn=th.nn.ReLU, shared_trunk=True)


def test_a_policy_with_a_negative_number_of_auxiliary_components_raises():
    env = make_pendulum()
    with pytest.raises(ValueError, match="n_auxiliary must be non-negative, got -1"):
        MRFPolicy(env.observation_space, env.action_space, lambda _: 1e-3, n_auxiliary=-1)


def test_a_random_walk_without_states_raises():
    from sb3_mrf.envs.random_walk import RandomWalkEnv

    with pytest.raises(ValueError, match="n_states must be at least 1, got 0"):
        RandomWalkEnv(n_states=0)


def test_a_missing_zoo_config_names_the_reinstall():
    with pytest.raises(FileNotFoundError, match=r"sb3-mrf's hyperparams/absent\.yml is missing .* reinstall sb3-mrf"):
        config_path("absent.yml")


def test_a_shaping_vector_of_the_wrong_shape_names_the_declared_components():
    expected = "info['shaping_rewards'] has shape (3,) but the env declares 2 shaping components ('a', 'b')"
    with pytest.raises(ValueError, match=re.escape(expected)):
        get_shaping_rewards({SHAPING_INFO_KEY: np.zeros(3)}, ("a", "b"))


class VectorRewardEnv(gym.Env):
    """An MO-Gymnasium-style env whose reward vector is ``reward`` at every step."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def __init__(self, reward: np.ndarray):
        self.reward = np.asarray(reward, dtype=np.float32)
        self.reward_space = gym.spaces.Box(-np.inf, np.inf, self.reward.shape, np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        return np.zeros(1, dtype=np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool, bool, dict]:
        return np.zeros(1, dtype=np.float32), self.reward, False, False, {}


def test_a_non_finite_reward_vector_raises_naming_where_to_look():
    env = VectorRewardAdapter(VectorRewardEnv(np.array([1.0, np.inf])), names=["speed"])
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"non-finite reward vector \[ 1. inf\]: look for a division by zero"):
        env.step(np.zeros(1, dtype=np.float32))


def test_a_reward_space_of_more_than_one_dimension_raises():
    with pytest.raises(
        ValueError, match=re.escape("Expected a 1-D reward_space, one entry per objective, got shape (2, 2)")
    ):
        VectorRewardAdapter(VectorRewardEnv(np.zeros((2, 2))))
