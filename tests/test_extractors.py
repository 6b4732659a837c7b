"""Trainable features extractors, image and Dict observations: what SAC users expect of SB3's policies."""

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.her.her_replay_buffer import HerReplayBuffer
from torch import nn

from sb3_mrf import MRF, MultiRewardDictReplayBuffer, ShapingRewardWrapper
from sb3_mrf.envs.random_walk import RandomWalkEnv
from sb3_mrf.wrappers import SHAPING_INFO_KEY

IMAGE_SIZE = 36  # the smallest image NatureCNN reads
TINY = dict(learning_starts=32, batch_size=16, buffer_size=1_000, seed=0)
LEARN_STEPS = 80


class ImageRandomWalk(RandomWalkEnv):
    """Random Walk seen as a 36x36 grey image: the agent's state is a bright band of columns."""

    def __init__(self) -> None:
        super().__init__()
        self.observation_space = spaces.Box(0, 255, (IMAGE_SIZE, IMAGE_SIZE, 1), np.uint8)

    def _obs(self) -> np.ndarray:
        image = np.zeros((IMAGE_SIZE, IMAGE_SIZE, 1), dtype=np.uint8)
        band = IMAGE_SIZE // (self.n_states + 2)
        image[:, self.state * band : (self.state + 1) * band] = 255
        return image


class DictRandomWalk(ImageRandomWalk):
    """Random Walk seen as a Dict: the image and the one-hot state."""

    def __init__(self) -> None:
        super().__init__()
        image_space = self.observation_space
        self.observation_space = spaces.Dict(
            {"image": image_space, "state": spaces.Box(0.0, 1.0, (self.n_states + 2,), np.float32)}
        )

    def _obs(self) -> dict[str, np.ndarray]:
        return {"image": super()._obs(), "state": RandomWalkEnv._obs(self)}


class TinyCnn(BaseFeaturesExtractor):
    """A custom one-layer CNN extractor."""

    def __init__(self, observation_space: spaces.Box, features_dim: int = 16):
        super().__init__(observation_space, features_dim)
        channels = observation_space.shape[0]
        self.net = nn.Sequential(nn.Conv2d(channels, 4, kernel_size=6, stride=6), nn.ReLU(), nn.Flatten())
        with th.no_grad():
            n_flat = self.net(th.zeros(1, *observation_space.shape)).shape[1]
        self.linear = nn.Sequential(nn.Linear(n_flat, features_dim), nn.ReLU())

    def forward(self, observations: th.Tensor) -> th.Tensor:
        return self.linear(self.net(observations))


class BatchNormMlp(BaseFeaturesExtractor):
    """An MLP extractor with BatchNorm and Dropout, whose outputs differ between train and eval mode."""

    def __init__(self, observation_space: spaces.Box, features_dim: int = 16):
        super().__init__(observation_space, features_dim)
        self.net = nn.Sequential(
            nn.Flatten(),
            nn.Linear(int(np.prod(observation_space.shape)), features_dim),
            nn.BatchNorm1d(features_dim),
            nn.ReLU(),
            nn.Dropout(0.2),
        )

    def forward(self, observations: th.Tensor) -> th.Tensor:
        return self.net(observations)


def make_image_walk() -> gym.Env:
    return gym.wrappers.TimeLimit(ImageRandomWalk(), max_episode_steps=10)


def make_dict_walk() -> gym.Env:
    return gym.wrappers.TimeLimit(DictRandomWalk(), max_episode_steps=10)


def make_pendulum() -> gym.Env:
    return ShapingRewardWrapper(
        gym.make("Pendulum-v1"),
        {
            "upright": lambda obs, action, next_obs, info: float(next_obs[0]),
            "slow": lambda obs, action, next_obs, info: -abs(float(next_obs[2])),
        },
    )


# name: (policy, env factory, policy_kwargs); Discrete actions but for the Box Pendulum.
CASES: dict[str, tuple[str, Any, dict[str, Any]]] = {
    "custom_cnn": ("CnnPolicy", make_image_walk, dict(features_extractor_class=TinyCnn)),
    "nature_cnn": ("CnnPolicy", make_image_walk, dict(features_extractor_kwargs=dict(features_dim=16))),
    "batch_norm_box": ("MlpPolicy", make_pendulum, dict(features_extractor_class=BatchNormMlp)),
    "dict": ("MultiInputPolicy", make_dict_walk, dict(features_extractor_kwargs=dict(cnn_output_dim=16))),
}


def make_model(case: str, share_features_extractor: bool = False, **kwargs: Any) -> MRF:
    policy, make_env, policy_kwargs = CASES[case]
    policy_kwargs = dict(policy_kwargs, net_arch=[16], share_features_extractor=share_features_extractor)
    return MRF(policy, make_env(), policy_kwargs=policy_kwargs, **TINY, **kwargs)


def observation_batch(case: str, size: int = 8) -> np.ndarray | dict[str, np.ndarray]:
    """``size`` observations of the case's env, as the env emits them (before SB3's image transpose)."""
    env = CASES[case][1]()
    env.action_space.seed(0)
    observations = [env.reset(seed=0)[0]]
    while len(observations) < size:
        observation, _, terminated, truncated, _ = env.step(env.action_space.sample())
        observations.append(env.reset()[0] if terminated or truncated else observation)
    if isinstance(observations[0], dict):
        return {key: np.stack([observation[key] for observation in observations]) for key in observations[0]}
    return np.stack(observations)


def parameters(module: nn.Module) -> list[th.Tensor]:
    return [parameter.detach().clone() for parameter in module.parameters()]


def changed(before: list[th.Tensor], module: nn.Module) -> bool:
    return all(not th.equal(old, new) for old, new in zip(before, module.parameters(), strict=True))


def optimized(optimizer: th.optim.Optimizer) -> set[int]:
    return {id(parameter) for group in optimizer.param_groups for parameter in group["params"]}


def running_stats(model: MRF) -> dict[str, th.Tensor]:
    return {name: value.clone() for name, value in model.policy.state_dict().items() if "running_" in name}


@pytest.fixture(scope="module", params=list(CASES))
def trained(request) -> tuple[str, MRF]:
    model = make_model(request.param)
    model.learn(LEARN_STEPS)
    return request.param, model


@pytest.mark.parametrize("share_features_extractor", [False, True])
@pytest.mark.parametrize("case", list(CASES))
def test_learn_trains_each_extractor_with_its_own_optimizer(case: str, share_features_extractor: bool):
    model = make_model(case, share_features_extractor)
    actor_extractor = model.actor.features_extractor
    critic_extractor = model.critic.features_extractor
    target_extractor = model.critic_target.features_extractor
    before = {
        "actor": parameters(actor_extractor),
        "critic": parameters(critic_extractor),
        "target": parameters(target_extractor),
    }
    model.learn(LEARN_STEPS)

    actor_parameters, critic_parameters = optimized(model.actor.optimizer), optimized(model.critic.optimizer)
    critic_extractor_parameters = {id(parameter) for parameter in critic_extractor.parameters()}
    assert critic_extractor_parameters <= critic_parameters
    assert not critic_extractor_parameters & actor_parameters
    assert changed(before["critic"], critic_extractor)
    # The target critics' extractor is their own, and follows the critics' by Polyak averaging.
    assert target_extractor is not critic_extractor
    assert changed(before["target"], target_extractor)
    if share_features_extractor:
        # One extractor, trained by the critic loss alone: the policies read its features detached.
        assert actor_extractor is critic_extractor
        assert not model.policy.features(model.replay_buffer.sample(4).observations).actor.requires_grad
    else:
        actor_extractor_parameters = {id(parameter) for parameter in actor_extractor.parameters()}
        assert actor_extractor_parameters <= actor_parameters
        assert not actor_extractor_parameters & critic_parameters
        assert changed(before["actor"], actor_extractor)


def test_predict_single_and_batched_is_repeatable_and_keeps_batchnorm_statistics(trained):
    case, model = trained
    observations = observation_batch(case)
    single = (
        {key: value[0] for key, value in observations.items()} if isinstance(observations, dict) else observations[0]
    )
    stats = running_stats(model)

    action, _ = model.predict(single, deterministic=True)
    actions, _ = model.predict(observations, deterministic=True)
    again, _ = model.predict(observations, deterministic=True)
    model.predict(observations, deterministic=False)

    np.testing.assert_array_equal(actions, again)
    assert action.shape == model.action_space.shape
    assert actions.shape == (8, *model.action_space.shape)
    for name, value in running_stats(model).items():
        th.testing.assert_close(value, stats[name], rtol=0, atol=0, msg=f"predict changed {name}")
    if case == "batch_norm_box":
        assert stats, "the BatchNorm extractor has running statistics"


def test_lambda_weights_and_the_report_right_after_learn_are_repeatable_and_keep_batchnorm_statistics(trained):
    case, model = trained
    observations = observation_batch(case)
    model.policy.set_training_mode(True)  # as `learn` leaves it, after its last gradient step
    stats = running_stats(model)
    weights = model.lambda_weights(observations)
    np.testing.assert_array_equal(model.lambda_weights(observations), weights)
    model.policy.set_training_mode(True)
    model.shaping_report()
    for name, value in running_stats(model).items():
        th.testing.assert_close(value, stats[name], rtol=0, atol=0, msg=f"changed {name}")


def test_save_load_keeps_predictions_and_set_env_learns_on(trained, tmp_path):
    case, model = trained
    observations = observation_batch(case)
    expected, _ = model.predict(observations, deterministic=True)
    model.save(tmp_path / "model")

    loaded = MRF.load(tmp_path / "model", env=CASES[case][1]())
    actions, _ = loaded.predict(observations, deterministic=True)
    np.testing.assert_array_equal(actions, expected)
    for name, value in running_stats(model).items():
        th.testing.assert_close(running_stats(loaded)[name], value, rtol=0, atol=0)

    loaded.set_env(CASES[case][1]())
    loaded.learn(40, reset_num_timesteps=False)
    assert loaded.num_timesteps == model.num_timesteps + 40


def test_component_action_is_what_predict_does_acting_as_that_component(trained):
    case, model = trained
    observations = observation_batch(case)
    obs_tensor, _ = model.policy.obs_to_tensor(observations)
    for component in range(model.policy.n_components):
        with model.policy.acting_as(component):
            expected, _ = model.predict(observations, deterministic=True)
        with th.no_grad():
            actions = model.policy.component_action(obs_tensor, component, deterministic=True).numpy()
        if not model.policy.discrete:
            actions = model.policy.unscale_action(actions)  # [-1, 1] to the action space's bounds
        np.testing.assert_array_equal(actions, expected)


def test_the_documented_network_calls_give_every_component_on_the_leading_axis(trained):
    # docs/mrf.md, "model.actor and model.critic"
    case, model = trained
    obs_tensor, _ = model.policy.obs_to_tensor(observation_batch(case))
    n_components, n_critics = model.policy.n_components, model.policy.n_critics
    with th.no_grad():
        outputs = model.policy.actor(model.policy.actor_features(obs_tensor))
        critic_features = model.policy.features(obs_tensor).critic
        if model.policy.discrete:
            assert outputs.shape == (n_components, 8, model.action_space.n)
            assert model.critic(critic_features).shape == (n_components, n_critics, 8, model.action_space.n)
        else:
            mean, log_std = outputs
            assert mean.shape == log_std.shape == (n_components, 8, *model.action_space.shape)
            actions = th.tanh(mean[-1])  # [B, A]
            assert model.critic(critic_features, actions).shape == (n_components, n_critics, 8)
            assert model.critic.min_q(critic_features, actions).shape == (n_components, 8)


def test_save_load_keeps_a_shared_extractor_shared(tmp_path):
    model = make_model("custom_cnn", share_features_extractor=True)
    model.learn(TINY["learning_starts"] + 8)
    observations = observation_batch("custom_cnn")
    expected, _ = model.predict(observations, deterministic=True)
    model.save(tmp_path / "model")

    loaded = MRF.load(tmp_path / "model", env=make_image_walk())
    assert loaded.actor.features_extractor is loaded.critic.features_extractor
    np.testing.assert_array_equal(loaded.predict(observations, deterministic=True)[0], expected)
    loaded.learn(8, reset_num_timesteps=False)


def test_dict_buffer_keeps_each_transitions_shaping_rewards_with_several_envs():
    observation_space = spaces.Dict({"step": spaces.Box(-np.inf, np.inf, (1,), np.float32)})
    buffer = MultiRewardDictReplayBuffer(50, observation_space, spaces.Discrete(2), device="cpu", n_envs=3, n_shaping=1)
    for step in range(50):
        # Every field of a transition carries its (step, env) tag.
        tags = np.array([10.0 * step + env for env in range(3)], dtype=np.float32)
        buffer.add(
            {"step": tags[:, None]},
            {"step": tags[:, None] + 0.5},
            np.zeros((3, 1)),
            tags,
            np.zeros(3),
            [{SHAPING_INFO_KEY: [tag]} for tag in tags],
        )
    samples = buffer.sample(200)
    tags = samples.observations["step"]  # [200, 1]
    th.testing.assert_close(samples.rewards, tags)
    th.testing.assert_close(samples.shaping_rewards, tags)
    th.testing.assert_close(samples.next_observations["step"], tags + 0.5)
    assert len(set(tags.flatten().remainder(10).tolist())) == 3  # rows from every env


def test_dict_observations_with_a_her_buffer_raise_naming_why():
    with pytest.raises(ValueError, match="HER relabels a transition's goal and recomputes its scalar reward"):
        MRF("MultiInputPolicy", make_dict_walk(), replay_buffer_class=HerReplayBuffer)


def test_dict_observations_with_mlp_policy_name_the_multi_input_policy():
    with pytest.raises(ValueError, match="You must use `MultiInputPolicy` when working with dict observation space"):
        MRF("MlpPolicy", make_dict_walk())
