"""MRF on Discrete actions (SAC-Discrete): learning runs on the paper's envs, predict, lambda_weights, save/load,
n = 0, and the Random Walk learning check with all three shaping rewards (the adverse one included)."""

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor

from sb3_mrf import MRF, ShapingRewardWrapper
from sb3_mrf.benchmark.records import final_window
from sb3_mrf.callbacks import BenchmarkDiagnosticsCallback

TINY = dict(learning_starts=64, batch_size=32, seed=0, policy_kwargs=dict(net_arch=[32]))


def make_model(env: Any, **kwargs: Any) -> MRF:
    """A tiny MRF: ``kwargs`` override ``TINY``, and ``policy_kwargs`` are merged into its ``net_arch``."""
    policy_kwargs = {**TINY["policy_kwargs"], **kwargs.pop("policy_kwargs", {})}
    return MRF("MlpPolicy", env, **{**TINY, **kwargs, "policy_kwargs": policy_kwargs})


def make_cartpole_without_shaping() -> gym.Env:
    return ShapingRewardWrapper(gym.make("CartPole-v1"), {})


def observation_batch(env: gym.Env, size: int = 8, seed: int = 0) -> np.ndarray:
    env.observation_space.seed(seed)
    return np.stack([env.observation_space.sample() for _ in range(size)])


def random_walk_observations() -> np.ndarray:
    """Every non-terminal state of the default chain, one-hot."""
    return np.eye(7, dtype=np.float32)[1:6]


def parameter_vector(model: MRF) -> th.Tensor:
    return th.cat([parameter.detach().flatten().cpu() for parameter in model.policy.parameters()])


@pytest.mark.parametrize("fusion", ["q", "advantage"])
@pytest.mark.parametrize("env_id", ["RandomWalk-v0", "HungryThirsty-v0"])
def test_learn_on_the_papers_discrete_envs(env_id: str, fusion: str):
    model = make_model(gym.make(env_id), fusion=fusion, reg_coef=1.0)
    before = parameter_vector(model)
    model.learn(200)
    logged = model.logger.name_to_value
    for key in ("critic_loss", "actor_loss", "distillation_loss", "similarity_loss", "ent_coef_loss"):
        assert np.isfinite(logged[f"train/{key}"]), key
    assert not th.equal(parameter_vector(model), before)
    # Discrete target entropy: a fraction of log |A| (docs/mrf.md, Eq. 9), positive.
    assert 0 < model.target_entropy < np.log(model.action_space.n)


def test_learn_with_the_original_reward_auxiliary_and_a_fixed_temperature():
    model = make_model(gym.make("RandomWalk-v0"), original_reward_auxiliary=True, ent_coef=0.05)
    model.learn(150)
    assert model.component_names == ("approach", "leave_left", "away", "original", "target")
    assert "train/ent_coef_loss" not in model.logger.name_to_value
    assert np.isfinite(model.logger.name_to_value["train/distillation_loss"])


def test_learn_without_shaping_is_discrete_sac():
    model = make_model(make_cartpole_without_shaping())
    model.learn(200)
    assert model.n_auxiliary == 0 and model.lambda_net is None
    logged = model.logger.name_to_value
    assert {"train/critic_loss", "train/actor_loss", "train/ent_coef_loss"} <= set(logged)
    assert "train/distillation_loss" not in logged
    assert model.lambda_weights(observation_batch(make_cartpole_without_shaping(), size=4)).shape == (4, 0)


@pytest.fixture(scope="module")
def random_walk_model() -> MRF:
    return make_model(gym.make("RandomWalk-v0"), reg_coef=1.0).learn(200)


def test_deterministic_predict_is_the_greedy_action_in_the_action_space(random_walk_model: MRF):
    observations = random_walk_observations()
    actions, _ = random_walk_model.predict(observations, deterministic=True)
    again, _ = random_walk_model.predict(observations, deterministic=True)
    np.testing.assert_array_equal(actions, again)
    assert actions.shape == (len(observations),)
    assert all(random_walk_model.action_space.contains(int(action)) for action in actions)
    with th.no_grad():
        features = random_walk_model.policy.actor_features(th.as_tensor(observations))
        log_probs = random_walk_model.policy.actor(features)[-1]
    np.testing.assert_array_equal(actions, log_probs.argmax(dim=-1).numpy())


@pytest.mark.parametrize("fusion", ["q", "advantage"])
def test_lambda_weights_are_a_repeatable_distribution(fusion: str):
    model = make_model(gym.make("RandomWalk-v0"), fusion=fusion)
    model.learn(150)
    observations = random_walk_observations()
    weights = model.lambda_weights(observations)
    assert weights.shape == (len(observations), 3)
    assert np.all(weights >= 0)
    np.testing.assert_allclose(weights.sum(axis=1), 1.0, rtol=1e-5)
    # Discrete expectations are exact, so nothing is sampled.
    np.testing.assert_array_equal(model.lambda_weights(observations), weights)
    single = model.lambda_weights(observations[0])
    assert single.shape == (1, 3)
    np.testing.assert_allclose(single[0], weights[0], rtol=1e-5)


def test_save_load_round_trip_keeps_predict_and_lambda(tmp_path, random_walk_model: MRF):
    random_walk_model.save(tmp_path / "mrf")
    loaded = MRF.load(tmp_path / "mrf", env=gym.make("RandomWalk-v0"))
    observations = random_walk_observations()
    assert loaded.shaping_names == random_walk_model.shaping_names
    np.testing.assert_array_equal(
        loaded.predict(observations, deterministic=True)[0],
        random_walk_model.predict(observations, deterministic=True)[0],
    )
    np.testing.assert_array_equal(loaded.lambda_weights(observations), random_walk_model.lambda_weights(observations))
    for name, tensor in random_walk_model.policy.state_dict().items():
        th.testing.assert_close(loaded.policy.state_dict()[name], tensor, rtol=0, atol=0, equal_nan=True)
    th.testing.assert_close(loaded.log_ent_coef, random_walk_model.log_ent_coef, rtol=0, atol=0)
    before = parameter_vector(loaded)
    loaded.learn(50, reset_num_timesteps=False)
    assert not th.equal(parameter_vector(loaded), before)


# A small budget that solved seeds 0-9 on this machine (about 3-6 s each); the test fixes one seed.
# The searched neighbours: 600 steps with learning_starts=100 failed seed 1, and 3000 steps with
# learning_starts=200 failed seeds 1 and 2, so the margin is seed-to-seed, not budget-to-budget.
RANDOM_WALK_BUDGET = 500


def random_walk_settings() -> dict[str, Any]:
    # Fresh dicts per call: MRF writes into the policy_kwargs it is given.
    return dict(
        reg_coef=1.0,
        learning_rate=1e-3,
        learning_starts=50,
        batch_size=64,
        policy_kwargs=dict(net_arch=[64, 64]),
        seed=0,
    )


def test_greedy_policy_reaches_the_random_walk_goal_with_an_adverse_shaping_reward():
    env = gym.make("RandomWalk-v0")
    assert env.get_wrapper_attr("shaping_names") == ("approach", "leave_left", "away")
    model = MRF("MlpPolicy", env, **random_walk_settings()).learn(RANDOM_WALK_BUDGET)
    returns, lengths = evaluate_policy(
        model, Monitor(gym.make("RandomWalk-v0")), n_eval_episodes=10, deterministic=True, return_episode_rewards=True
    )
    # The goal pays +100 and lies 3 steps right of the start: every episode must end there.
    assert min(returns) > 90, returns
    assert max(lengths) == 3, lengths


def test_target_temperature_stays_at_most_the_largest_auxiliary_one():
    model = make_model(gym.make("RandomWalk-v0"))
    model.learn(100)
    with th.no_grad():
        model.log_ent_coef[-1] = 5.0  # as if Eq. 9 had driven alpha_o far above the auxiliaries' (docs)
    model.train(gradient_steps=1, batch_size=32)
    assert model.log_ent_coef[-1] == model.log_ent_coef[:-1].max()


def test_random_walk_rules_out_the_adverse_term_and_reaches_the_goal(tmp_path):
    """Sec. 4.1's claim at ``hyperparams/mrf.yml``'s settings and the benchmark's 5k steps (seed 1 of 0-9)."""
    budget = 5000
    model = MRF(
        "MlpPolicy",
        gym.make("RandomWalk-v0"),
        learning_rate=1e-3,
        buffer_size=10_000,
        batch_size=64,
        learning_starts=200,
        reg_coef=10.0,
        policy_kwargs=dict(net_arch=[64, 64]),
        seed=1,
    )
    # The benchmark's own recorder and "final" (the mean over the last tenth of the records)
    log_path = str(tmp_path / "diagnostics.npz")
    model.learn(budget, callback=BenchmarkDiagnosticsCallback(log_path, eval_freq=10 * budget, n_eval_episodes=1))
    final_lambda = dict(zip(model.auxiliary_names, final_window(np.load(log_path)["lambda_"]), strict=True))
    # The adverse term gets less trust than the helpful one. Which term gets the least is not fixed by Eq. 8
    # (docs/mrf.md, "Transfer": the bound's gap only drives lambda one-hot), and it changes with the seed: over the
    # benchmark's seeds 0-9 away's final lambda averaged 0.16 and leave_left's 0.12. An earlier bar, away the least
    # at a sixth of approach's, held on this seed until the fusion in float64 with guarded states moved its
    # trajectory (away 0.32, leave_left 0.15).
    assert final_lambda["away"] < final_lambda["approach"], final_lambda
    returns, _ = evaluate_policy(model, Monitor(gym.make("RandomWalk-v0")), n_eval_episodes=1)
    assert returns > 90
    alphas = model._ent_coefs().cpu().numpy()
    assert alphas[-1] <= alphas[:-1].max()


@pytest.mark.slow
def test_discrete_mrf_without_shaping_learns_cartpole():
    budget = 20_000
    model = MRF(
        "MlpPolicy",
        make_cartpole_without_shaping(),
        learning_rate=1e-3,
        learning_starts=1000,
        batch_size=64,
        policy_kwargs=dict(net_arch=[64, 64]),
        seed=0,
    ).learn(budget)
    eval_env = Monitor(gym.make("CartPole-v1"))
    eval_env.reset(seed=0)
    mean_return, _ = evaluate_policy(model, eval_env, n_eval_episodes=10, deterministic=True)
    print(f"CartPole-v1, {budget} steps: MRF (n = 0, discrete SAC) {mean_return:.1f}")
    # A random policy scores about 20, an untrained one 9 to 25. Measured 275; SB3's DQN with RL Zoo's tuned
    # CartPole-v1 hyperparameters reached 500 on the same budget and seed.
    assert mean_return > 100
