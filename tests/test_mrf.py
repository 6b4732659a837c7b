"""MRF on Box actions: learning runs for every option, SB3's surface (predict, save/load, set_env, vector and
normalised envs, cuda, progress bar), n = 0 against SAC, and the errors bad input raises early."""

import math
import re
from collections.abc import Callable, Mapping
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3 import SAC, HerReplayBuffer
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from sb3_mrf import MRF, MlpPolicy, ShapingInfoError, ShapingRewardWrapper
from sb3_mrf.mrf.fusion import diagonal_gaussian_kl
from sb3_mrf.wrappers import SHAPING_INFO_KEY

# Pendulum-v1 observations are (cos theta, sin theta, theta dot).
SHAPING_FNS = {
    "upright": lambda obs, action, next_obs, info: float(next_obs[0]),
    "slow": lambda obs, action, next_obs, info: -abs(float(next_obs[2])),
    "effort": lambda obs, action, next_obs, info: -float(np.square(action).sum()),
}
TINY = dict(learning_starts=64, batch_size=32, seed=0, policy_kwargs=dict(net_arch=[32]))


def shaping_fns(n: int) -> dict[str, Callable[..., float]]:
    """The first ``n`` shaping functions (``n = 0``: the empty set, which asks for plain SAC)."""
    return dict(list(SHAPING_FNS.items())[:n])


def make_pendulum(n: int = 2) -> gym.Env:
    return ShapingRewardWrapper(gym.make("Pendulum-v1"), shaping_fns(n))


def make_model(env: Any, **kwargs: Any) -> MRF:
    """A tiny MRF: ``kwargs`` override ``TINY``, and ``policy_kwargs`` are merged into its ``net_arch``."""
    policy_kwargs = {**TINY["policy_kwargs"], **kwargs.pop("policy_kwargs", {})}
    return MRF("MlpPolicy", env, **{**TINY, **kwargs, "policy_kwargs": policy_kwargs})


def observation_batch(env: gym.Env, size: int = 8, seed: int = 0) -> np.ndarray:
    env.observation_space.seed(seed)
    return np.stack([env.observation_space.sample() for _ in range(size)])


def train_keys(model: MRF) -> set[str]:
    """The ``train/*`` loss keys of the last ``train`` call (learn records them after its last dump)."""
    return {key for key in model.logger.name_to_value if key.startswith("train/") and key.endswith("_loss")}


def assert_same_state(actual: Any, expected: Any, path: str = "") -> None:
    """Recursive exact equality of state dicts (tensors, NaN included, nested dicts, lists and scalars)."""
    if isinstance(expected, th.Tensor):
        th.testing.assert_close(actual, expected, rtol=0, atol=0, equal_nan=True, msg=f"differs at {path}")
    elif isinstance(expected, Mapping):
        assert set(actual) == set(expected), path
        for key in expected:
            assert_same_state(actual[key], expected[key], f"{path}/{key}")
    elif isinstance(expected, list | tuple):
        assert len(actual) == len(expected), path
        for index, (left, right) in enumerate(zip(actual, expected, strict=True)):
            assert_same_state(left, right, f"{path}/{index}")
    else:
        assert actual == expected, path


def optimizer_states(model: MRF) -> dict[str, dict]:
    optimizers = {"actor": model.actor.optimizer, "critic": model.critic.optimizer}
    if model.lambda_net is not None:
        optimizers["lambda_net"] = model.lambda_net.optimizer
    if model.ent_coef_optimizer is not None:
        optimizers["ent_coef"] = model.ent_coef_optimizer
    return {name: optimizer.state_dict() for name, optimizer in optimizers.items()}


def parameter_vector(model: MRF) -> th.Tensor:
    return th.cat([parameter.detach().flatten().cpu() for parameter in model.policy.parameters()])


class ToyShapingEnv(gym.Env):
    """A one-step-at-a-time env with two declared shaping names; subclasses emit whatever ``shaping`` says."""

    shaping_names = ("a", "b")

    def __init__(self, action_space: spaces.Space | None = None, observation_space: spaces.Space | None = None):
        self.action_space = action_space or spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.observation_space = observation_space or spaces.Box(-1.0, 1.0, (2,), np.float32)

    def shaping(self) -> np.ndarray:
        return np.zeros(2, dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict]:
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        return self.observation_space.sample(), 1.0, False, False, {SHAPING_INFO_KEY: self.shaping()}


class LengthLyingEnv(ToyShapingEnv):
    """Declares two shaping names, emits three values."""

    def shaping(self) -> np.ndarray:
        return np.zeros(3, dtype=np.float32)


class NaNShapingEnv(ToyShapingEnv):
    def shaping(self) -> np.ndarray:
        return np.array([0.0, np.nan], dtype=np.float32)


# --- learning runs, and logs every loss that applies ---------------------------------------------------


def test_a_kl_coef_above_one_makes_pi_o_distil_the_auxiliary_policies_that_lambda_trusts():
    def lambda_weighted_kl_to_aux(kl_coef: float) -> float:
        env = make_pendulum(2)
        model = make_model(env, transfer="paper", kl_coef=kl_coef)
        model.learn(600)
        obs = observation_batch(env, 256)
        with th.no_grad():
            mean, log_std = model.policy.actor(model.policy.actor_features(th.as_tensor(obs)))
            kl = diagonal_gaussian_kl(mean[-1], log_std[-1], mean[:-1], log_std[:-1])  # [m, B]
        return float((th.as_tensor(model.lambda_weights(obs)).T * kl).sum(dim=0).mean())

    # Under the paper's bound the KL's pull cancels; measured 0.045 against 0.011 (seeds 1 and 2: 0.025
    # against 0.012, 0.095 against 0.029).
    assert lambda_weighted_kl_to_aux(30.0) < 0.5 * lambda_weighted_kl_to_aux(1.0)


@pytest.mark.parametrize("transfer", ["guided", "paper"])
@pytest.mark.parametrize("original_reward_auxiliary", [False, True])
@pytest.mark.parametrize("fusion", ["q", "advantage"])
@pytest.mark.parametrize("n_shaping", [0, 1, 3])
def test_learn_logs_the_losses_that_apply(n_shaping: int, fusion: str, original_reward_auxiliary: bool, transfer: str):
    model = make_model(
        make_pendulum(n_shaping), fusion=fusion, original_reward_auxiliary=original_reward_auxiliary, transfer=transfer
    )
    model.learn(200, log_interval=1)

    has_auxiliary = n_shaping + original_reward_auxiliary > 0
    expected = {"train/critic_loss", "train/actor_loss", "train/ent_coef_loss"}
    # The default trains pi_o with SAC's loss, the guide's pull and self-imitation; Eq. 8 and Eq. 5 are diagnostics,
    # computed every diagnostic_interval gradient steps, and not logged as losses in between
    if has_auxiliary and transfer == "guided":
        expected |= {"train/guidance_loss", "train/self_imitation_loss"}
    elif has_auxiliary:
        expected |= {"train/distillation_loss", "train/similarity_loss"}
    assert train_keys(model) == expected
    assert all(np.isfinite(model.logger.name_to_value[key]) for key in expected)
    assert model.n_auxiliary == n_shaping + original_reward_auxiliary
    assert (model.lambda_net is not None) == (model.n_auxiliary > 1)
    assert th.isfinite(parameter_vector(model)).all()


def test_the_similarity_regulariser_trains_the_lambda_calculator_alone_and_scaled_by_reg_coef():
    def one_gradient_step(reg_coef: float) -> tuple[th.Tensor, th.Tensor, float]:
        """From one seed, so the same networks and transitions, one train step on the same batch."""
        model = make_model(make_pendulum(3), reg_coef=reg_coef)
        model.learn(model.learning_starts)  # collects, does not train
        np.random.seed(0)  # the replay buffer's sampling
        th.manual_seed(0)  # the policies' samples
        model.train(gradient_steps=1, batch_size=model.batch_size)
        assert model.lambda_net is not None
        lambda_grads = th.cat([parameter.grad.flatten() for parameter in model.lambda_net.parameters()])
        modules = (model.policy.actor, model.critic, model.critic_target)
        others = th.cat([parameter.detach().flatten() for module in modules for parameter in module.parameters()])
        return lambda_grads, others, model.logger.name_to_value["train/similarity_loss"]

    basic, basic_others, penalty = one_gradient_step(0.0)
    # Some auxiliary gradient disagrees with Q_o's at the untrained critics, so there is a penalty to train on
    assert penalty > 0
    once, once_others, _ = one_gradient_step(1.0)
    twice, _, _ = one_gradient_step(2.0)
    assert not th.allclose(once, basic)
    th.testing.assert_close(twice - basic, 2 * (once - basic), rtol=1e-4, atol=1e-7)
    # Algorithm 1: L_reg trains phi only; the policies and critics step as in basic MRF
    assert th.equal(once_others, basic_others)


@pytest.mark.parametrize("ent_coef", ["auto", "auto_0.1", 0.05])
def test_learn_with_learned_or_fixed_temperatures(ent_coef: str | float):
    model = make_model(make_pendulum(2), ent_coef=ent_coef)
    model.learn(150)
    temperatures = model._ent_coefs().cpu().numpy()
    assert temperatures.shape == (len(model.component_names),)
    if isinstance(ent_coef, float):
        assert "train/ent_coef_loss" not in model.logger.name_to_value
        assert model.log_ent_coef is None
        np.testing.assert_allclose(temperatures, ent_coef)
    else:
        assert np.isfinite(model.logger.name_to_value["train/ent_coef_loss"])
        initial = 0.1 if ent_coef == "auto_0.1" else 1.0
        # Learned, one per component: they moved away from the initial value.
        assert not np.allclose(temperatures, initial)


@pytest.mark.parametrize("n_critics", [2, 3])
def test_learn_with_critic_ensembles_and_edac_diversity(n_critics: int):
    model = make_model(make_pendulum(2), critic_diversity_coef=0.5, policy_kwargs=dict(n_critics=n_critics))
    model.learn(150)
    logged = model.logger.name_to_value
    assert np.isfinite(logged["train/critic_loss"])
    assert np.isfinite(logged["train/critic_diversity"])
    assert th.isfinite(parameter_vector(model)).all()


def test_ensemble_diversity_is_the_mean_pairwise_cosine_of_the_members_action_gradients():
    # q_{c,k,b}(a) = <g_{c,k,b}, a>, so each member's action gradient is its g: [C=2, K=3, B=2, A=2]
    gradients = th.tensor(
        [
            [[[1.0, 0.0], [1.0, 0.0]], [[0.0, 1.0], [-1.0, 0.0]], [[2.0, 2.0], [3.0, 0.0]]],
            [[[0.0, 5.0], [0.0, 5.0]], [[0.0, 1.0], [0.0, 1.0]], [[0.0, 2.0], [0.0, 2.0]]],
        ],
        requires_grad=True,
    )
    actions = th.rand(2, 3, 2, 2, requires_grad=True)
    q_values = (gradients * actions).sum(dim=-1)  # [C, K, B]

    # Cosines of the pairs (1, 2), (1, 3), (2, 3): component 0, state 0: 0, 1/sqrt 2, 1/sqrt 2; state 1: -1, 1, -1;
    # component 1: all parallel, 1, 1, 1 at both states. EDAC sums both orders of each pair, divides by K - 1
    # and averages over states; MRF sums over components.
    component_0 = (2 * (0 + 2 / math.sqrt(2)) + 2 * (-1 + 1 - 1)) / 2 / 2
    component_1 = 2 * 3 / 2
    diversity = MRF._ensemble_diversity(q_values, actions)
    assert diversity.item() == pytest.approx(component_0 + component_1, rel=1e-6)
    # Differentiable in what produced the action gradients (the critics' parameters, in MRF)
    diversity.backward()
    assert gradients.grad is not None and gradients.grad.abs().sum() > 0


def test_learn_without_edac_logs_no_diversity():
    model = make_model(make_pendulum(2), policy_kwargs=dict(n_critics=3))
    model.learn(100)
    assert "train/critic_diversity" not in model.logger.name_to_value


# --- predict and lambda_weights --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def trained_model() -> MRF:
    model = make_model(make_pendulum(3), reg_coef=1.0)
    return model.learn(150)


def test_deterministic_predict_is_repeatable_and_in_the_action_space(trained_model: MRF):
    observations = observation_batch(trained_model.get_env().envs[0])
    first, _ = trained_model.predict(observations, deterministic=True)
    second, _ = trained_model.predict(observations, deterministic=True)
    np.testing.assert_array_equal(first, second)
    assert first.shape == (len(observations), *trained_model.action_space.shape)
    assert all(trained_model.action_space.contains(action) for action in first)

    single, _ = trained_model.predict(observations[0], deterministic=True)
    assert single.shape == trained_model.action_space.shape
    np.testing.assert_allclose(single, first[0], rtol=1e-6)


def test_stochastic_predict_stays_in_the_action_space(trained_model: MRF):
    actions, _ = trained_model.predict(observation_batch(trained_model.get_env().envs[0], size=64))
    assert all(trained_model.action_space.contains(action) for action in actions)


def test_lambda_weights_are_a_distribution_for_a_batch_and_a_single_obs(trained_model: MRF):
    observations = observation_batch(trained_model.get_env().envs[0])
    weights = trained_model.lambda_weights(observations)
    assert weights.shape == (len(observations), 3)
    assert np.all(weights >= 0)
    np.testing.assert_allclose(weights.sum(axis=1), 1.0, rtol=1e-5)

    single = trained_model.lambda_weights(observations[0])
    assert single.shape == (1, 3)
    np.testing.assert_allclose(single[0], weights[0], rtol=1e-5)


@pytest.mark.parametrize("fusion", ["q", "advantage"])
def test_lambda_weights_are_repeatable(fusion: str):
    model = make_model(make_pendulum(3), fusion=fusion)
    model.learn(100)
    observations = observation_batch(make_pendulum(3))
    np.testing.assert_array_equal(model.lambda_weights(observations), model.lambda_weights(observations))


@pytest.mark.parametrize("fusion", ["q", "advantage"])
def test_lambda_weights_of_one_component_are_all_on_it(fusion: str):
    model = make_model(make_pendulum(1), fusion=fusion)
    model.learn(100)
    weights = model.lambda_weights(observation_batch(make_pendulum(1)))
    np.testing.assert_allclose(weights, 1.0)


def test_lambda_weights_are_empty_without_auxiliary_components():
    model = make_model(make_pendulum(0))
    observations = observation_batch(make_pendulum(0), size=5)
    assert model.lambda_weights(observations).shape == (5, 0)
    assert model.lambda_weights(observations[0]).shape == (1, 0)


# --- save / load -------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("n_shaping", "ent_coef"), [(0, "auto"), (3, "auto"), (3, 0.1)])
def test_save_load_round_trip_keeps_predict_parameters_and_names(tmp_path, n_shaping: int, ent_coef: str | float):
    model = make_model(make_pendulum(n_shaping), ent_coef=ent_coef, fusion="advantage", transfer=dict(guide_coef=3.0))
    model.learn(150)
    model.save(tmp_path / "mrf")
    loaded = MRF.load(tmp_path / "mrf", env=make_pendulum(n_shaping))
    assert (loaded.fusion, loaded.transfer) == ("advantage", model.transfer)

    assert loaded.shaping_names == model.shaping_names == tuple(shaping_fns(n_shaping))
    assert loaded.component_names == model.component_names
    observations = observation_batch(make_pendulum(n_shaping))
    np.testing.assert_array_equal(
        loaded.predict(observations, deterministic=True)[0], model.predict(observations, deterministic=True)[0]
    )
    np.testing.assert_array_equal(loaded.lambda_weights(observations), model.lambda_weights(observations))
    assert_same_state(loaded.policy.state_dict(), model.policy.state_dict())
    assert_same_state(optimizer_states(loaded), optimizer_states(model))
    if model.log_ent_coef is not None:
        assert_same_state(loaded.log_ent_coef, model.log_ent_coef)
        # The loaded temperature is the one its optimizer steps.
        assert loaded.ent_coef_optimizer.param_groups[0]["params"][0] is loaded.log_ent_coef
    else:
        assert_same_state(loaded.ent_coef_tensor, model.ent_coef_tensor)


def test_learning_goes_on_after_load(tmp_path):
    model = make_model(make_pendulum(2))
    model.learn(150)
    model.save(tmp_path / "mrf")
    loaded = MRF.load(tmp_path / "mrf", env=make_pendulum(2))
    before, timesteps = parameter_vector(loaded), loaded.num_timesteps
    loaded.learn(100, reset_num_timesteps=False)
    assert loaded.num_timesteps == timesteps + 100
    assert not th.equal(parameter_vector(loaded), before)
    assert th.isfinite(parameter_vector(loaded)).all()


def test_load_with_other_shaping_names_raises(tmp_path):
    make_model(make_pendulum(2)).save(tmp_path / "mrf")
    other = ShapingRewardWrapper(
        gym.make("Pendulum-v1"), {"slow": SHAPING_FNS["slow"], "upright": SHAPING_FNS["upright"]}
    )
    with pytest.raises(ShapingInfoError, match=re.escape("differ from the model's ('upright', 'slow')")):
        MRF.load(tmp_path / "mrf", env=other)


def test_replay_buffer_round_trip_keeps_shaping_rewards(tmp_path):
    model = make_model(make_pendulum(3))
    model.learn(100)
    model.save_replay_buffer(tmp_path / "buffer")
    stored = model.replay_buffer
    fresh = make_model(make_pendulum(3))
    fresh.load_replay_buffer(tmp_path / "buffer")
    assert fresh.replay_buffer.pos == stored.pos == 100
    assert fresh.replay_buffer.n_shaping == 3
    np.testing.assert_array_equal(fresh.replay_buffer.shaping_rewards, stored.shaping_rewards)
    assert np.any(fresh.replay_buffer.shaping_rewards[: stored.pos] != 0)
    fresh.learn(50)  # the loaded buffer samples


def test_loading_a_replay_buffer_with_other_shaping_components_raises(tmp_path):
    model = make_model(make_pendulum(3))
    model.learn(60)
    model.save_replay_buffer(tmp_path / "buffer")
    other = make_model(make_pendulum(2))
    with pytest.raises(ShapingInfoError, match="stores 3 shaping rewards per transition, but the model has 2"):
        other.load_replay_buffer(tmp_path / "buffer")


# --- set_env, vector and normalised envs, devices, progress bar --------------------------------------------


def test_set_env_with_the_same_shaping_names_learns():
    model = make_model(make_pendulum(2))
    model.learn(80)
    model.set_env(make_pendulum(2))
    model.learn(80, reset_num_timesteps=False)
    assert model.num_timesteps == 160


def test_set_env_with_other_shaping_names_raises():
    model = make_model(make_pendulum(2))
    with pytest.raises(ShapingInfoError, match=re.escape("('upright',) differ from the model's ('upright', 'slow')")):
        model.set_env(make_pendulum(1))


def test_rejected_set_env_keeps_the_previous_env():
    model = make_model(make_pendulum(2))
    previous = model.get_env()
    with pytest.raises(ShapingInfoError):
        model.set_env(make_pendulum(1))
    assert model.get_env() is previous


def test_two_envs_learn_and_fill_both_buffer_columns():
    env = make_vec_env(
        "Pendulum-v1",
        n_envs=2,
        seed=0,
        wrapper_class=ShapingRewardWrapper,
        wrapper_kwargs=dict(shaping_fns=shaping_fns(2)),
    )
    model = make_model(env)
    model.learn(120)
    buffer = model.replay_buffer
    assert buffer.n_envs == 2 and buffer.pos == 60
    shaping, next_obs = buffer.shaping_rewards[: buffer.pos], buffer.next_observations[: buffer.pos]  # [T, 2, n]
    # "upright" is cos(theta') and "slow" is -|theta dot'|: each row holds its own transition's values.
    np.testing.assert_allclose(shaping[..., 0], next_obs[..., 0], rtol=1e-6)
    np.testing.assert_allclose(shaping[..., 1], -np.abs(next_obs[..., 2]), rtol=1e-6)
    assert not np.allclose(shaping[:, 0], shaping[:, 1])


def test_vec_normalize_with_reward_normalisation_learns():
    env = VecNormalize(DummyVecEnv([lambda: make_pendulum(2)]), norm_reward=True)
    model = make_model(env)
    model.learn(150)
    assert model.get_vec_normalize_env() is env
    assert all(np.isfinite(model.logger.name_to_value[key]) for key in train_keys(model))


@pytest.mark.gpu
@pytest.mark.skipif(not th.cuda.is_available(), reason="needs a CUDA device")
def test_learn_on_cuda_keeps_every_tensor_on_cuda():
    model = make_model(make_pendulum(3), device="cuda", fusion="advantage")
    model.learn(100)
    assert all(parameter.is_cuda for parameter in model.policy.parameters())
    assert all(buffer.is_cuda for buffer in model.policy.buffers())
    assert model.log_ent_coef.is_cuda
    assert model.lambda_weights(observation_batch(make_pendulum(3))).shape == (8, 3)


def test_learn_with_a_progress_bar():
    model = make_model(make_pendulum(1))
    model.learn(80, progress_bar=True)
    assert model.num_timesteps == 80


# --- n = 0 is SAC --------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_mrf_without_shaping_learns_pendulum_about_as_well_as_sac():
    def settings() -> dict[str, Any]:
        # Fresh dicts per model: SB3's SAC writes into the policy_kwargs it is given.
        return dict(
            learning_rate=1e-3, learning_starts=1000, batch_size=128, seed=0, policy_kwargs=dict(net_arch=[64, 64])
        )

    budget = 8000
    mrf = MRF("MlpPolicy", make_pendulum(0), **settings()).learn(budget)
    sac = SAC("MlpPolicy", gym.make("Pendulum-v1"), **settings()).learn(budget)
    mrf_return, _ = evaluate_policy(mrf, Monitor(gym.make("Pendulum-v1")), n_eval_episodes=10, deterministic=True)
    sac_return, _ = evaluate_policy(sac, Monitor(gym.make("Pendulum-v1")), n_eval_episodes=10, deterministic=True)
    print(f"Pendulum-v1, {budget} steps: MRF (n = 0) {mrf_return:.1f}, SAC {sac_return:.1f}")
    # An untrained policy scores about -1160 to -1450
    assert mrf_return > -400
    assert mrf_return >= sac_return - 300


def test_policy_and_buffer_kwargs_can_be_reused_for_a_second_model():
    policy_kwargs, replay_buffer_kwargs = dict(net_arch=[32]), dict(handle_timeout_termination=True)
    MRF("MlpPolicy", make_pendulum(2), policy_kwargs=policy_kwargs, replay_buffer_kwargs=replay_buffer_kwargs)
    assert policy_kwargs == dict(net_arch=[32])
    assert replay_buffer_kwargs == dict(handle_timeout_termination=True)
    MRF("MlpPolicy", make_pendulum(2), policy_kwargs=policy_kwargs, replay_buffer_kwargs=replay_buffer_kwargs)


# --- bad input raises early, naming the fix ------------------------------------------------------------------


def test_env_without_shaping_info_raises_at_construction():
    with pytest.raises(ShapingInfoError, match=re.escape("ShapingRewardWrapper(env, {}) to ask for plain SAC")):
        MRF("MlpPolicy", gym.make("Pendulum-v1"))


def test_shaping_vector_of_the_wrong_length_raises_on_the_first_step():
    model = make_model(LengthLyingEnv())
    with pytest.raises(ShapingInfoError, match=re.escape("has length 3, but the model was built for 2")):
        model.learn(10)
    assert model.num_timesteps == 1


def test_wrong_shaping_length_raises_the_same_error_with_the_lambda_logger():
    from sb3_mrf import LambdaLoggerCallback

    model = make_model(LengthLyingEnv())
    with pytest.raises(ShapingInfoError, match=re.escape("has length 3, but the model was built for 2")):
        model.learn(10, callback=LambdaLoggerCallback())


def test_nan_shaping_reward_raises_on_the_first_step():
    model = make_model(NaNShapingEnv())
    with pytest.raises(ShapingInfoError, match="holds a non-finite value"):
        model.learn(10)
    assert model.num_timesteps == 1


def test_sub_envs_with_different_shaping_names_raise_at_construction():
    env = DummyVecEnv([lambda: make_pendulum(1), lambda: make_pendulum(2)])
    with pytest.raises(ShapingInfoError, match="The sub-envs name their shaping rewards differently"):
        MRF("MlpPolicy", env)


@pytest.mark.parametrize("action_space", [spaces.MultiDiscrete([2, 3]), spaces.MultiBinary(3)])
def test_unsupported_action_space_raises(action_space: spaces.Space):
    with pytest.raises(ValueError, match="MRF supports Box and Discrete action spaces"):
        MRF("MlpPolicy", ToyShapingEnv(action_space=action_space))


@pytest.mark.parametrize("policy", ["MlpPolicy", MlpPolicy])
def test_tuple_observation_space_raises(policy):
    observation_space = spaces.Tuple([spaces.Box(-1.0, 1.0, (2,), np.float32)])
    with pytest.raises(ValueError, match=r"got Tuple. Make it a Dict \(MultiInputPolicy\), or flatten it"):
        MRF(policy, ToyShapingEnv(observation_space=observation_space))


def test_her_replay_buffer_raises():
    with pytest.raises(ValueError, match="HerReplayBuffer is not supported by MRF"):
        MRF("MlpPolicy", make_pendulum(1), replay_buffer_class=HerReplayBuffer)


def test_zero_critics_raise():
    with pytest.raises(ValueError, match=re.escape("n_critics must be at least 1 (got 0)")):
        MRF("MlpPolicy", make_pendulum(1), policy_kwargs=dict(n_critics=0))


def test_n_auxiliary_in_policy_kwargs_raises():
    with pytest.raises(ValueError, match=re.escape("policy_kwargs['n_auxiliary'] is set by MRF")):
        MRF("MlpPolicy", make_pendulum(1), policy_kwargs=dict(n_auxiliary=3))


def test_unknown_fusion_raises():
    with pytest.raises(ValueError, match=re.escape("fusion must be one of ('q', 'advantage'), got 'bogus'")):
        MRF("MlpPolicy", make_pendulum(1), fusion="bogus")


@pytest.mark.parametrize("reg_coef", [-0.5, float("nan"), float("inf")])
def test_a_negative_or_non_finite_reg_coef_raises(reg_coef):
    with pytest.raises(
        ValueError, match=re.escape("reg_coef must be a finite number >= 0 (0 is the paper's basic MRF)")
    ):
        MRF("MlpPolicy", make_pendulum(2), reg_coef=reg_coef)


@pytest.mark.parametrize("kl_coef", [-1.0, float("nan"), float("inf")])
def test_a_negative_or_non_finite_kl_coef_raises(kl_coef):
    with pytest.raises(ValueError, match=re.escape("kl_coef must be a finite number >= 0 (1 is the paper's Eq. 8)")):
        MRF("MlpPolicy", make_pendulum(2), kl_coef=kl_coef)


def test_edac_diversity_with_a_single_critic_raises():
    with pytest.raises(ValueError, match=re.escape("critic_diversity_coef (EDAC) compares the critics of an ensemble")):
        MRF("MlpPolicy", make_pendulum(1), critic_diversity_coef=0.5, policy_kwargs=dict(n_critics=1))


def test_edac_diversity_with_discrete_actions_raises():
    with pytest.raises(ValueError, match=r"critic_diversity_coef .* needs action gradients"):
        MRF("MlpPolicy", gym.make("RandomWalk-v0"), critic_diversity_coef=0.1)


@pytest.mark.slow
def test_target_temperature_stays_bounded_and_pendulum_is_learned_with_shaping():
    # Regression: with each alpha_i dividing q_i in Eq. 8, the target's temperature had no feedback and grew
    # from 0.2 to over 1000 within 8k steps of this setting, and the target critic diverged with it.
    from sb3_mrf.shaping_sets import PendulumShaping

    model = MRF(
        "MlpPolicy",
        PendulumShaping(gym.make("Pendulum-v1")),
        learning_rate=1e-3,
        learning_starts=1000,
        batch_size=128,
        seed=0,
        policy_kwargs=dict(net_arch=[64, 64]),
    )
    # With the evaluated guide (e3d1702), pi_o still lost 3 of 10 episodes at 8k steps and none at 10k. Without it
    # (the default since), it loses 3 of 10 at 10k (about -1180 each; mean -461) and none at 12k (mean -166).
    model.learn(12_000)
    target_temperature = float(model._ent_coefs()[-1])
    eval_env = Monitor(gym.make("Pendulum-v1"))
    eval_env.reset(seed=0)
    mean_return, _ = evaluate_policy(model, eval_env, n_eval_episodes=10)
    print(f"alpha_o {target_temperature:.3f}, return {mean_return:.1f}")
    assert target_temperature < 1.0
    # An untrained policy scores about -1160 to -1450
    assert mean_return > -400
