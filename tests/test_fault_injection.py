"""Fault injection: short ``learn`` calls with a fault put in on purpose, and the outcome each must have (a clean
run, or an error that names the fault), as docs/mrf.md's "No silent failure" describes."""

import re
import warnings
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize

from sb3_mrf import MRF, NonFiniteTrainingError, ShapingInfoError, ShapingRewardWrapper
from sb3_mrf.buffers import COMPONENT_RETURNS_ATTR
from sb3_mrf.wrappers import SHAPING_INFO_KEY

TINY = dict(learning_starts=64, batch_size=32, seed=0, policy_kwargs=dict(net_arch=[16]))
# Pendulum-v1 observations are (cos theta, sin theta, theta dot).
UPRIGHT = {"upright": lambda obs, action, next_obs, info: float(next_obs[0])}
SLOW = {"slow": lambda obs, action, next_obs, info: -abs(float(next_obs[2]))}


def pendulum(shaping_fns: dict[str, Any]) -> gym.Env:
    return ShapingRewardWrapper(gym.make("Pendulum-v1"), shaping_fns)


def make_model(env: Any, **kwargs: Any) -> MRF:
    return MRF("MlpPolicy", env, **{**TINY, "policy_kwargs": dict(net_arch=[16]), **kwargs})


def scaled(shaping_fns: dict[str, Any], scale: float) -> dict[str, Any]:
    def times_scale(fn: Any) -> Any:
        return lambda *step: scale * fn(*step)

    return {name: times_scale(fn) for name, fn in shaping_fns.items()}


def assert_every_weight_finite(model: MRF) -> None:
    for name, parameter in model.policy.named_parameters():
        assert th.all(th.isfinite(parameter)), name


def fusion_on_buffer(model: MRF, size: int = 64) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
    """lambda and q at pi_o's mode on a replay sample, and Q_o there."""
    data = model.replay_buffer.sample(size, env=model.get_vec_normalize_env())
    with th.no_grad():
        features = model.policy.features(data.observations)
        mode = th.tanh(model.policy.actor(features.actor)[0][-1])
        values = model.critic.min_q(features.critic, mode)  # [C, B]
        fusion = model.distillation.fuse(features.critic, mode, values, None)
    return fusion.confidences, fusion.scaled_values, values[-1]


def test_shaping_a_million_times_r_o_trains_and_the_fusion_still_meets_its_constraint():
    model = make_model(pendulum(scaled({**UPRIGHT, **SLOW}, 1e6)))
    model.learn(100)
    # A few hundred steps do not grow the critics to the term's scale: start them there, as if learned.
    n_aux_members = model.n_auxiliary * model.policy.n_critics
    with th.no_grad():
        for critic in (model.critic, model.critic_target):
            critic.q_net[-1].bias[:n_aux_members] -= 1e6
    model.learn(100, reset_num_timesteps=False)
    assert_every_weight_finite(model)
    confidences, scaled_values, target_values = fusion_on_buffer(model)
    aux_scale = scaled_values.abs().max().item()
    assert aux_scale > 1e3 * target_values.abs().max().item()  # the auxiliary values dwarf Q_o...
    # ... and sum_i lambda_i q_i still gives Q_o to float32's precision of Q_o itself.
    fused = (confidences * scaled_values).sum(dim=0).double()  # [B]
    th.testing.assert_close(fused, target_values.double(), rtol=1e-5, atol=1e-6)


def zero_output_layers(model: MRF) -> None:
    """Every critic (and target critic) answers 0 everywhere: the last layer's weights and biases are zeroed."""
    with th.no_grad():
        for critic in (model.critic, model.critic_target):
            critic.q_net[-1].weight.zero_()
            critic.q_net[-1].bias.zero_()


@pytest.mark.parametrize("make_env", [lambda: pendulum({**UPRIGHT, **SLOW}), lambda: gym.make("RandomWalk-v0")])
def test_all_zero_critics_at_the_start_are_dropped_from_the_distillation_and_counted(make_env):
    # A learning rate small enough that one Adam step keeps every |Q| below the guard, 1e-3. The paper's form: its
    # Eq. 8 is pi_o's loss at every step (under the default it is a diagnostic, every diagnostic_interval steps).
    model = make_model(make_env(), transfer="paper", learning_rate=1e-5)
    zero_output_layers(model)
    model.learn(TINY["learning_starts"] + 1)  # one gradient step, on critics that are 0 everywhere
    logged = model.logger.name_to_value
    # Every |Q_i| is below the pivot guard: no w meets Eq. 1, so no state is distilled (and nothing is NaN).
    assert logged["train/pivot_guarded_fraction"] == 1.0
    assert logged["train/distillation_loss"] == 0.0
    assert_every_weight_finite(model)
    model.learning_rate = 1e-3
    model._setup_lr_schedule()
    model.learn(200, reset_num_timesteps=False)
    # The critics have moved off 0: the states are distilled again.
    assert model.logger.name_to_value["train/pivot_guarded_fraction"] < 0.5
    assert_every_weight_finite(model)


class StronglyAdverseRandomWalk(gym.Wrapper):
    """Random Walk's ``approach`` and 30 times its ``away``, which then pays more for wandering than the goal."""

    shaping_names = ("approach", "away")

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        approach, _, away = info[SHAPING_INFO_KEY]
        info[SHAPING_INFO_KEY] = [approach, 30 * away]
        return obs, reward, terminated, truncated, info


@pytest.mark.slow
def test_a_strongly_adverse_term_is_ruled_out_and_pi_o_still_reaches_the_goal():
    # Under the paper's transfer alone pi_o wanders here (return -1.0 at 500 and 1500 steps): it does not
    # follow its best auxiliary policy (docs/mrf.md, "Transfer"). MRF's default does.
    model = MRF(
        "MlpPolicy",
        StronglyAdverseRandomWalk(gym.make("RandomWalk-v0")),
        reg_coef=1.0,
        learning_rate=1e-3,
        learning_starts=50,
        batch_size=64,
        policy_kwargs=dict(net_arch=[64, 64]),
        seed=0,
    ).learn(1500)
    report = {row.name: row for row in model.shaping_report(Monitor(gym.make("RandomWalk-v0")), n_eval_episodes=3).rows}
    assert report["away"].verdict == "adverse"
    assert report["approach"].verdict == "helpful"
    # Ruled out by the critic: Q_o never preferred its actions, so it never guided pi_o. (Under the default lambda is
    # a diagnostic, stepped once per diagnostic_interval updates: 6 times in this run, so its values say little.)
    assert report["away"].preferred == 0.0 and report["away"].guide_share == 0.0
    returns, _ = evaluate_policy(model, Monitor(gym.make("RandomWalk-v0")), n_eval_episodes=3, deterministic=True)
    assert returns > 90  # the goal, 3 steps right of the start


class NaNShapingAtStep(gym.Wrapper):
    """Writes its own ``info["shaping_rewards"]`` (no ShapingRewardWrapper check), NaN from step ``nan_step`` on."""

    shaping_names = ("upright",)

    def __init__(self, env: gym.Env, nan_step: int):
        super().__init__(env)
        self.nan_step, self.steps = nan_step, 0

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.steps += 1
        info[SHAPING_INFO_KEY] = [float("nan") if self.steps >= self.nan_step else float(obs[0])]
        return obs, reward, terminated, truncated, info


def test_nan_in_a_shaping_reward_stops_learn_before_the_step_is_stored():
    model = make_model(NaNShapingAtStep(gym.make("Pendulum-v1"), nan_step=80))
    with pytest.raises(ShapingInfoError, match=re.escape("holds a non-finite value: [nan]. Fix the shaping function")):
        model.learn(200)
    assert model.replay_buffer.pos == 79  # steps 1..79, not the NaN one
    assert np.all(np.isfinite(model.replay_buffer.shaping_rewards))
    assert_every_weight_finite(model)


def first_layer_member(model: MRF, component: int) -> tuple[th.nn.Parameter, int]:
    """The critics' first layer and the row of ``component``'s first ensemble member in it."""
    return model.critic.q_net[0].weight, component * model.policy.n_critics


@pytest.mark.parametrize(
    ("make_env", "component"),
    [(lambda: pendulum({**UPRIGHT, **SLOW}), "slow"), (lambda: gym.make("RandomWalk-v0"), "leave_left")],
)
def test_nan_in_one_critics_weights_raises_naming_the_component_before_any_weight_is_spoiled(make_env, component):
    model = make_model(make_env())
    model.learn(100)
    weight, member = first_layer_member(model, component=model.component_names.index(component))
    with th.no_grad():
        weight[member, 0, 0] = float("nan")
    before = {name: parameter.detach().clone() for name, parameter in model.policy.named_parameters()}
    n_updates = model._n_updates
    with pytest.raises(NonFiniteTrainingError) as error:
        model.learn(10, reset_num_timesteps=False)
    message = str(error.value)
    assert f"at gradient step {n_updates}: the critic value Q_c(s, a) of component '{component}'" in message
    assert "Likely fix: scale the shaping term down, or normalise the rewards with VecNormalize" in message
    # No optimizer stepped: every other weight is as it was, and finite.
    for name, parameter in model.policy.named_parameters():
        th.testing.assert_close(parameter, before[name], rtol=0, atol=0, equal_nan=True, msg=name)
    with th.no_grad():
        weight[member, 0, 0] = 0.0
    assert_every_weight_finite(model)


def test_an_infinite_advantage_scale_is_an_error_not_a_scale_of_1():
    model = make_model(pendulum({**UPRIGHT, **SLOW}), fusion="advantage")
    model.learn(100)
    with th.no_grad():
        model.policy.advantage_scale[0] = float("inf")
    with pytest.raises(NonFiniteTrainingError, match="the advantage scale of component 'upright'"):
        model.learn(10, reset_num_timesteps=False)


def test_vec_normalize_with_a_huge_term_normalises_it_by_its_own_returns(tmp_path):
    shaping = {**UPRIGHT, **scaled(SLOW, 1e6)}
    env = VecNormalize(DummyVecEnv([lambda: pendulum(shaping)]), norm_obs=True, norm_reward=True)
    model = make_model(env)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no clipping warning: each component has its own scale
        model.learn(300)
    assert_every_weight_finite(model)
    stats = getattr(env, COMPONENT_RETURNS_ATTR).return_rms
    assert stats.var[1] > 1e10 * stats.var[0]  # "slow" is measured on its own scale, not on r_o's
    samples = model.replay_buffer.sample(256, env=env)
    component_rewards = (samples.rewards + samples.shaping_rewards).numpy()  # [batch, n]
    assert np.mean(np.abs(component_rewards) >= env.clip_reward) < 0.05

    # The statistics travel with VecNormalize's save and load, and learning goes on with them.
    env.save(tmp_path / "vec_normalize.pkl")
    model.save(tmp_path / "model.zip")
    loaded_env = VecNormalize.load(tmp_path / "vec_normalize.pkl", DummyVecEnv([lambda: pendulum(shaping)]))
    loaded = MRF.load(tmp_path / "model.zip", env=loaded_env)
    loaded_stats = getattr(loaded_env, COMPONENT_RETURNS_ATTR).return_rms
    assert loaded_stats.count == stats.count
    loaded.learn(100)
    assert loaded.replay_buffer.component_returns is getattr(loaded_env, COMPONENT_RETURNS_ATTR)
    assert loaded_stats.count == stats.count + 100


def test_four_subprocess_envs_store_every_env_with_its_own_shaping():
    env = make_vec_env(lambda: pendulum({**UPRIGHT, **SLOW}), n_envs=4, seed=0, vec_env_cls=SubprocVecEnv)
    try:
        model = make_model(env).learn(200)
    finally:
        env.close()
    assert model.num_timesteps == 200
    buffer = model.replay_buffer
    # Each sub-env's stored shaping is its own next observation's: upright = cos theta, slow = -|theta dot|.
    next_obs = buffer.next_observations[: buffer.pos]  # [steps, 4, 3]
    np.testing.assert_allclose(buffer.shaping_rewards[: buffer.pos, :, 0], next_obs[..., 0], rtol=1e-6)
    np.testing.assert_allclose(buffer.shaping_rewards[: buffer.pos, :, 1], -np.abs(next_obs[..., 2]), rtol=1e-6)
    assert len({tuple(next_obs[-1, env_idx]) for env_idx in range(4)}) == 4  # four different trajectories
    assert_every_weight_finite(model)


def test_save_load_and_continue_equals_an_uninterrupted_run(tmp_path):
    def fresh() -> tuple[MRF, DummyVecEnv]:
        env = DummyVecEnv([lambda: pendulum({**UPRIGHT, **SLOW})])
        return make_model(env), env

    uninterrupted, _ = fresh()
    uninterrupted.learn(150)
    uninterrupted.learn(150, reset_num_timesteps=False)

    interrupted, env = fresh()
    interrupted.learn(150)
    interrupted.save(tmp_path / "model.zip")
    interrupted.save_replay_buffer(tmp_path / "buffer.pkl")
    del interrupted
    # The same env, mid-episode: an env's state is not saved (so SB3's load resets it by default, force_reset).
    resumed = MRF.load(tmp_path / "model.zip", env=env, force_reset=False)
    resumed.load_replay_buffer(tmp_path / "buffer.pkl")
    resumed.learn(150, reset_num_timesteps=False)

    assert resumed.num_timesteps == uninterrupted.num_timesteps == 300
    for (name, expected), actual in zip(
        uninterrupted.policy.state_dict().items(), resumed.policy.state_dict().values(), strict=True
    ):
        th.testing.assert_close(actual, expected, rtol=0, atol=0, equal_nan=True, msg=name)
    np.testing.assert_array_equal(resumed.replay_buffer.observations, uninterrupted.replay_buffer.observations)
