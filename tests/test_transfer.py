"""Transfer beyond Eq. 8: critic-guided distillation and scheduled behaviour (docs/mrf.md, "Transfer")."""

import csv
import math
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from stable_baselines3.common.logger import configure

from sb3_mrf import MRF, ShapingRewardWrapper
from sb3_mrf.envs.shaping_tasks import BOX_STEP, GRID_MOVES, make_shaping_task
from sb3_mrf.mrf.mrf import GaussianOutputs
from sb3_mrf.mrf.policies import Features
from sb3_mrf.mrf.report import ShapingReport, ShapingTermReport, verdict
from sb3_mrf.mrf.transfer import (
    BehaviourSchedule,
    SegmentAdvantages,
    SegmentTermRates,
    Successes,
    TransferConfig,
    critic_guidance,
    guided_distillation_loss,
    self_imitation_weight,
)

TINY = dict(policy_kwargs=dict(net_arch=[32]), learning_starts=20, batch_size=32, buffer_size=2_000)


class FarGoalChain(gym.Env):
    """
    A chain ``0..length`` with a wall at 0: each episode starts at 0, and ``r_o`` is +10 on reaching ``length``,
    0 otherwise (enough that the goal is worth more to a soft learner than the entropy of staying on).

    The time limit (``length + 10`` steps) makes the goal all but unreachable for a near-uniform policy (it
    needs at least 25 of 30 steps to go right), while the ``progress`` shaping term's own policy walks there.
    """

    def __init__(self, length: int = 14):
        self.length = length
        self.observation_space = spaces.Box(0.0, 1.0, shape=(length + 1,), dtype=np.float32)
        self.action_space = spaces.Discrete(2)
        self.position = 0

    def _obs(self) -> np.ndarray:
        return np.eye(self.length + 1, dtype=np.float32)[self.position]

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.position = 0
        return self._obs(), {}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.position = max(self.position + (1 if int(action) == 1 else -1), 0)
        reached = self.position == self.length
        return self._obs(), 10.0 * reached, reached, False, {}


def schedule_of(
    n_envs: int, n_auxiliary: int, discount: float = 0.99, seed: int | None = None, **config: Any
) -> BehaviourSchedule:
    """A schedule with ``config``'s TransferConfig fields, the default's elsewhere."""
    return BehaviourSchedule(n_envs, n_auxiliary, TransferConfig(**config), discount=discount, seed=seed)


def far_goal_env(length: int = 20) -> gym.Env:
    env = gym.wrappers.TimeLimit(FarGoalChain(length), max_episode_steps=length + 10)
    # +1 per step towards the goal: its own policy goes straight there, and it is blind to nothing r_o rewards.
    progress = {"progress": lambda obs, action, next_obs, info: float(next_obs.argmax() - obs.argmax())}
    return ShapingRewardWrapper(env, progress)


# Fast learning on the far-goal chain: a large step size and a short horizon.
FAR_GOAL_LEARNING = dict(
    learning_rate=3e-3, gamma=0.95, seed=0, policy_kwargs=dict(net_arch=[32]), learning_starts=100, batch_size=64
)


def reaches_goal(model: MRF, length: int = 20) -> bool:
    env = far_goal_env(length)
    obs, _ = env.reset(seed=0)
    for _ in range(length + 10):
        action, _ = model.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            return reward > 0
    return False


# ------------------------------------------------------------------- the guide


def test_guidance_weight_grows_with_the_preference_and_stops_at_the_margin():
    # Q_o(s, a_o) = -1 at both states: scale 1. Auxiliary 0 is better by 0.5 at state 0 and by 0.005 at state 1.
    ratings = th.tensor([[-0.5, -0.995], [-2.0, -3.0], [-1.0, -1.0]])  # [C = 3, B = 2]
    guidance = critic_guidance(ratings, coef=10.0, margin=0.01)
    assert guidance.guide.tolist() == [0, 0]
    assert guidance.weight.tolist() == pytest.approx([10.0, 0.0])  # 0.5 is past twice the margin: the full weight
    assert guidance.preferred.tolist() == [[1.0, 0.0], [0.0, 0.0]]


def test_guidance_weight_is_capped_at_the_coefficient_and_ramps_up_between_one_and_two_margins():
    ratings = th.tensor([[100.0], [-1.0]])
    assert critic_guidance(ratings, coef=3.0, margin=0.0).weight.item() == pytest.approx(3.0)
    ramp = th.tensor([[-0.85, -0.95, -0.75], [-1.0, -1.0, -1.0]])  # preferences 0.15, 0.05, 0.25 over scale 1
    assert critic_guidance(ramp, coef=2.0, margin=0.1).weight.tolist() == pytest.approx([1.0, 0.0, 2.0])


def test_guided_pull_is_the_weighted_kl_to_each_states_guide():
    ratings = th.tensor([[0.0, -2.0], [-2.0, 0.0], [-1.0, -1.0]])  # guide 0 at state 0, guide 1 at state 1
    kl_to_aux = th.tensor([[1.0, 5.0], [7.0, 2.0]])  # [m, B]
    guidance = critic_guidance(ratings, coef=1.0, margin=0.01)  # preference 1 at both: weight 1
    assert guided_distillation_loss(kl_to_aux, guidance).item() == pytest.approx((1.0 + 2.0) / 2)


# ------------------------------------------------------------------- evaluation


def test_evaluations_under_vec_normalize_read_normalised_observations():
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from sb3_mrf.evaluation import evaluate_components, normalized_like

    def seeded_pendulum() -> DummyVecEnv:
        env = DummyVecEnv([lambda: zero_shaping(gym.make("Pendulum-v1"))])
        env.seed(1)
        return env

    training = VecNormalize(make_vec_env("Pendulum-v1", seed=0, wrapper_class=zero_shaping), norm_reward=False)
    model = MRF("MlpPolicy", training, seed=0, **TINY).learn(200)
    training.obs_rms.mean += 5.0  # statistics far from the raw observations: a raw evaluation would differ
    frozen = normalized_like(training, seeded_pendulum())
    assert frozen.obs_rms is training.obs_rms and not frozen.training and not frozen.norm_reward
    expected = evaluate_components(model, frozen, n_eval_episodes=1)  # a VecNormalize is evaluated on as it is
    assert evaluate_components(model, seeded_pendulum(), n_eval_episodes=1) == pytest.approx(expected)
    with model.policy.acting_as(-1):
        unnormalised, _ = evaluate_policy(model, seeded_pendulum(), n_eval_episodes=1)
    assert unnormalised != pytest.approx(expected["target"])


# The assume below (a unique best and worst auxiliary at every state) rejects most draws: CI once failed on
# hypothesis's filter_too_much health check (8 kept, 50 rejected), not on an assertion.
@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(
    modes=arrays(np.float32, (4, 3, 1), elements=st.floats(-0.875, 0.875, width=32)),
    best=st.floats(-0.9, 0.9),
)
def test_the_guide_is_never_the_auxiliary_whose_action_q_o_rates_lowest(modes, best):
    """Through ``rate_component_actions`` on a hand-built critic ``Q_o(s, a) = -(a - best)^2``."""
    model = MRF("MlpPolicy", ShapingRewardWrapper(gym.make("Pendulum-v1"), {"a": _zero, "b": _zero, "c": _zero}))

    class HandBuiltCritic:
        def target_min_q_at(self, features: th.Tensor, actions: th.Tensor) -> th.Tensor:
            return -((actions[..., 0] - best) ** 2)  # [N, B]

    model.critic = HandBuiltCritic()
    mean = th.atanh(th.as_tensor(modes))  # [C, B, A]: pi_c's mode at states b is modes[c, b]
    outputs = GaussianOutputs(mean, th.zeros_like(mean), mean[-1], mean[-1])
    ratings = model.rate_component_actions(Features(th.zeros(3, 3), th.zeros(3, 3)), outputs)  # [C, B]
    expected = -((th.as_tensor(modes)[..., 0] - best) ** 2)
    gaps = (expected[:-1].unsqueeze(0) - expected[:-1].unsqueeze(1)).abs() + th.eye(3).unsqueeze(-1)
    assume(bool(gaps.min() > 1e-3))  # a unique best and worst auxiliary at every state
    th.testing.assert_close(ratings, expected)
    guide = critic_guidance(ratings, coef=1.0, margin=0.0).guide
    assert th.equal(guide, expected[:-1].argmax(dim=0))
    assert not th.any(guide == expected[:-1].argmin(dim=0))


def _zero(obs: Any, action: Any, next_obs: Any, info: Any) -> float:
    return 0.0


def zero_shaping(env: gym.Env) -> ShapingRewardWrapper:
    return ShapingRewardWrapper(env, {"a": _zero})


@pytest.mark.parametrize("env_id", ["RandomWalk-v0", "Pendulum-v1"])
def test_guided_loss_is_the_paper_loss_where_no_guide_is_preferred(env_id):
    env = gym.make(env_id)
    if env_id == "Pendulum-v1":
        env = ShapingRewardWrapper(env, {"a": _zero, "b": _zero})
    model = MRF("MlpPolicy", env, transfer="guided", seed=0, **TINY)
    model.learn(60)
    # Every auxiliary policy a copy of pi_o: Q_o rates their actions as pi_o's, so no state is guided.
    with th.no_grad():
        for parameter in model.policy.actor.parameters():
            parameter[:-1] = parameter[-1:]
    data = model.replay_buffer.sample(32)
    features = model.policy.features(data.observations)
    ent_coef = model._ent_coefs()

    def losses(transfer: TransferConfig) -> tuple:
        model.transfer = transfer
        th.manual_seed(0)
        _, _, outputs = model._soft_state_values(features, model.critic, ent_coef)
        bound, regulariser, diagnostics = model.distillation.terms(features, outputs, ent_coef)
        ratings = model.rate_component_actions(features, outputs)
        pull = model._transfer_losses(data, outputs, ratings, diagnostics).get("guidance_loss")
        return bound, regulariser, pull, diagnostics

    guided_bound, guided_reg, guided_pull, diagnostics = losses(TransferConfig.paper(guide_coef=10.0))
    paper_bound, paper_reg, paper_pull, _ = losses(TransferConfig.paper())
    assert paper_pull is None
    assert guided_pull.item() == 0.0
    assert diagnostics["guided_fraction"].item() == 0.0
    assert guided_bound.item() == paper_bound.item()
    assert guided_reg.item() == paper_reg.item()


def test_paper_transfer_computes_no_guide():
    model = MRF("MlpPolicy", "RandomWalk-v0", transfer="paper", seed=0, **TINY).learn(60)
    assert "guided_fraction" not in model.fusion_stats


# ------------------------------------------------------------------- self-imitation


@settings(max_examples=100, deadline=None)
@given(
    returns=arrays(np.float32, 16, elements=st.floats(-200, 200, width=32) | st.just(np.nan)),
    own_values=arrays(np.float32, 16, elements=st.floats(-200, 200, width=32)),
    coef=st.floats(0.1, 10.0),
)
def test_self_imitation_weighs_only_known_returns_that_beat_q_o_of_pi_o(returns, own_values, coef):
    assume(np.abs(own_values).mean() > 1e-3)
    weight = self_imitation_weight(th.as_tensor(returns), th.as_tensor(own_values), coef, margin=0.01).numpy()
    assert np.all((weight >= 0) & (weight <= coef + 1e-6))
    assert np.all(weight[np.isnan(returns)] == 0)  # a running or truncated episode's return is not known
    relative = (returns - own_values) / np.abs(own_values).mean()
    assert np.all(weight[relative <= 0.01] == 0)  # at most the margin better: not imitated
    beats = relative >= 0.02 + 1e-4  # twice the margin: the full weight
    np.testing.assert_allclose(weight[beats], coef, rtol=1e-5)


def scripted_episode(env: gym.Env, towards_goal: bool, rng: np.random.Generator) -> list[tuple]:
    """One episode of (obs, next_obs, action, reward, done, info): straight to the goal, or random to the limit."""
    task = env.unwrapped
    obs, _ = env.reset()
    steps = []
    while True:
        if task.discrete:
            wanted = task._to_cell(task.goal) - task._to_cell(task.position)
            moves = [i for i, move in enumerate(GRID_MOVES) if np.dot(move, wanted) > 0]
            action = np.array([moves[0] if towards_goal else rng.integers(len(GRID_MOVES))])
        else:
            direction = np.clip((task.goal - task.position) / BOX_STEP, -1.0, 1.0)
            action = (direction if towards_goal else rng.uniform(-1.0, 1.0, 2)).astype(np.float32)
        next_obs, reward, terminated, truncated, info = env.step(action[0] if task.discrete else action)
        info = {**info, "TimeLimit.truncated": truncated and not terminated}
        steps.append((obs, next_obs, action, reward, terminated or truncated, info))
        obs = next_obs
        if terminated or truncated:
            return steps


@pytest.mark.parametrize("actions", ["discrete", "box"])
def test_self_imitation_pulls_pi_o_to_the_actions_of_stored_successes_only(actions):
    # A hand-built replay: one episode straight to the goal (an auxiliary's success) and one random one that the time
    # limit truncates. Before any training Q_o is about 0, so the success's return beats it at every step.
    env = make_shaping_task(3, actions, kinds=("helpful",))
    model = MRF("MlpPolicy", env, seed=0, **TINY)
    model._setup_learn(0)
    rng = np.random.default_rng(0)
    episodes = [scripted_episode(env, True, rng), scripted_episode(env, False, rng)]
    assert episodes[0][-1][3] > 0 and episodes[1][-1][5]["TimeLimit.truncated"]
    for steps in episodes:
        for obs, next_obs, action, reward, done, info in steps:
            stored = (obs[None], next_obs[None], action[None], np.array([reward]), np.array([done]), [info])
            model.replay_buffer.add(*stored)
    n_success = len(episodes[0])
    data = model.replay_buffer._get_samples(np.arange(model.replay_buffer.pos))
    features = model.policy.features(data.observations)

    def self_imitation() -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        _, _, outputs = model._soft_state_values(features, model.critic, model._ent_coefs())
        ratings = model.rate_component_actions(features, outputs)
        diagnostics: dict[str, th.Tensor] = {}
        loss = model._transfer_losses(data, outputs, ratings, diagnostics)["self_imitation_loss"]
        weight = self_imitation_weight(data.episode_returns, ratings[-1], model.transfer.self_imitation_coef)
        return loss, weight, model._target_log_likelihood(outputs, data.actions)

    loss, weight, before = self_imitation()
    assert th.all(weight[:n_success] == model.transfer.self_imitation_coef) and th.all(weight[n_success:] == 0)
    model.policy.actor.optimizer.zero_grad()
    loss.backward()
    model.policy.actor.optimizer.step()
    after = self_imitation()[2].detach()
    assert (after[:n_success] - before[:n_success].detach()).mean() > 0  # the successful actions grew likelier


# ------------------------------------------------------------------- the schedule


@settings(max_examples=100, deadline=None)
@given(
    ratings=arrays(np.float64, (4, 3), elements=st.floats(-100, 100), unique=True),
    progress=st.floats(0.0, 1.0),
)
def test_choice_probabilities_keep_pi_os_share_and_give_the_greedy_part_to_the_best_rated_auxiliary(ratings, progress):
    schedule = schedule_of(3, 3, initial_share=0.6, final_share=0.2, anneal_fraction=0.5, greedy_fraction=0.5)
    probabilities = schedule.choice_probabilities(ratings, progress)  # [E, C]
    np.testing.assert_allclose(probabilities.sum(axis=1), 1.0)
    assert np.all(probabilities[:, -1] >= 0.4 - 1e-12)  # pi_o's floor, 1 - initial_share
    share = schedule.auxiliary_share(progress)
    uniform = share * 0.5 / 3
    expected = np.tile([uniform, uniform, uniform, 1.0 - share], (3, 1))
    expected[np.arange(3), ratings[:-1].argmax(axis=0)] += share * 0.5
    np.testing.assert_allclose(probabilities, expected)


def test_auxiliary_share_anneals_linearly_then_stays_at_its_final_value():
    schedule = schedule_of(1, 2, initial_share=0.5, final_share=0.1, anneal_fraction=0.5)
    shares = [schedule.auxiliary_share(progress) for progress in (1.0, 0.75, 0.5, 0.25, 0.0)]
    assert shares == pytest.approx([0.5, 0.3, 0.1, 0.1, 0.1])


def test_segments_draw_each_component_with_its_probability():
    schedule = schedule_of(20_000, 2, initial_share=0.5, greedy_fraction=0.5, auxiliary_segment_length=10, seed=0)
    ratings = np.tile([[0.0], [1.0], [1.0]], (1, 20_000))  # auxiliary 1 rated best everywhere, pi_o last
    schedule.choose(np.arange(20_000), ratings, progress_remaining=1.0)
    frequencies = np.bincount(schedule.acting, minlength=3) / 20_000
    np.testing.assert_allclose(frequencies, [0.125, 0.375, 0.5], atol=0.015)


def test_a_segment_lasts_its_length_or_until_the_episode_ends():
    schedule = schedule_of(2, 1, segment_length=3, seed=0)
    assert schedule.segment_starts().tolist() == [0, 1]
    schedule.choose(np.array([0, 1]), np.zeros((2, 2)), 1.0)
    schedule.record_step(np.zeros(2), np.array([False, True]))  # sub-env 1's episode ends
    assert schedule.segment_starts().tolist() == [1]
    schedule.record_step(np.zeros(2), np.array([False, False]))
    schedule.record_step(np.zeros(2), np.array([False, False]))
    assert schedule.segment_starts().tolist() == [0]
    assert schedule.acting_steps.sum() == 6


def test_an_auxiliary_acts_its_own_segment_length_and_pi_o_the_shorter_one():
    schedule = schedule_of(1000, 1, segment_length=2, auxiliary_segment_length=5, seed=1)
    schedule.choose(np.arange(1000), np.zeros((2, 1000)), progress_remaining=1.0)
    assert 0 < (schedule.acting == 0).sum() < 1000  # both components drawn
    assert set(schedule.steps_left[schedule.acting == 0].tolist()) == {5}  # the auxiliary
    assert set(schedule.steps_left[schedule.acting == 1].tolist()) == {2}  # pi_o
    # An episode's end still ends an auxiliary's segment.
    schedule.record_step(np.zeros(1000), np.ones(1000, dtype=bool))
    assert len(schedule.segment_starts()) == 1000


def step_schedule(schedule: BehaviourSchedule, dones: np.ndarray) -> None:
    """One step of every sub-env, as MRF records it."""
    schedule.observe_episode_ends(dones)
    schedule.record_step(np.zeros(len(dones)), dones)


def test_by_default_an_auxiliary_acts_whole_episodes_from_the_reset_and_pi_o_the_rest():
    schedule = schedule_of(1000, 1, segment_length=2, initial_share=0.5, seed=1)
    schedule.choose(np.arange(1000), np.zeros((2, 1000)), progress_remaining=1.0)
    auxiliary = schedule.acting == 0
    assert 400 < auxiliary.sum() < 600  # the share, at the episodes' start
    for _ in range(2):
        step_schedule(schedule, np.zeros(1000, dtype=bool))
    assert schedule.segment_starts().tolist() == np.flatnonzero(~auxiliary).tolist()  # pi_o's segments only
    assert schedule.steps_left[auxiliary].min() > 10**9
    # Mid-episode, pi_o's next segment is pi_o's again: an auxiliary starts only from the reset.
    schedule.choose(schedule.segment_starts(), np.zeros((2, 1000 - auxiliary.sum())), progress_remaining=1.0)
    assert (schedule.acting[~auxiliary] == 1).all()
    step_schedule(schedule, np.ones(1000, dtype=bool))
    assert len(schedule.segment_starts()) == 1000
    schedule.choose(np.arange(1000), np.zeros((2, 1000)), progress_remaining=1.0)
    assert 400 < (schedule.acting == 0).sum() < 600


def test_the_auxiliaries_take_turns_at_the_episodes_start_whatever_q_o_rates():
    schedule = schedule_of(1, 3, initial_share=0.99, final_share=0.99, seed=0)
    ratings = np.array([[0.0], [9.0], [0.0], [0.0]])  # auxiliary 1 rated best: under turns, no matter
    chosen = []
    for _ in range(300):
        schedule.choose(np.array([0]), ratings, progress_remaining=1.0)
        chosen.append(int(schedule.acting[0]))
        step_schedule(schedule, np.ones(1, dtype=bool))
    by_auxiliary = [component for component in chosen if component < 3]
    assert len(by_auxiliary) > 280
    assert by_auxiliary == [turn % 3 for turn in range(len(by_auxiliary))]


def test_pi_o_acts_its_drawn_share_of_episodes_at_its_mode_and_auxiliaries_as_configured():
    schedule = schedule_of(1, 2, segment_length=3, initial_share=0.4, final_share=0.4, seed=0)
    episodes = []  # per episode: who acted, and whether each of its steps was at the mode
    for _ in range(2000):
        steps = []
        for step in range(7):  # three of pi_o's segments in an episode
            if len(schedule.segment_starts()):
                schedule.choose(schedule.segment_starts(), np.zeros((3, 1)), progress_remaining=1.0)
            steps.append((int(schedule.acting[0]), bool(schedule.acting_at_mode(auxiliary_at_mode=False)[0])))
            step_schedule(schedule, np.array([step == 6]))
        episodes.append(steps)
    by_target = [[mode for _, mode in steps] for steps in episodes if steps[0][0] == 2]
    assert all(len(set(modes)) == 1 for modes in by_target)  # drawn once, for the whole episode
    assert np.mean([modes[0] for modes in by_target]) == pytest.approx(0.25, abs=0.03)
    assert not any(mode for steps in episodes if steps[0][0] < 2 for _, mode in steps)  # auxiliary_at_mode=False
    schedule.acting[:] = 0
    assert schedule.acting_at_mode(auxiliary_at_mode=True).tolist() == [True]


def test_at_a_target_mode_share_of_0_the_schedule_draws_only_who_acts_as_before_the_share_existed():
    schedule = schedule_of(4, 2, target_mode_share=0.0, seed=3)
    schedule.choose(np.arange(4), np.zeros((3, 4)), progress_remaining=1.0)  # four episode starts
    reference = np.random.default_rng(3)
    reference.random(4)  # one draw per start: auxiliary or pi_o
    assert schedule.rng.random() == reference.random()
    assert not schedule.target_at_mode.any()


def test_a_training_step_of_an_episode_drawn_for_the_mode_is_predicts_action():
    env = ShapingRewardWrapper(gym.make("Pendulum-v1"), {"upright": lambda obs, action, next_obs, info: next_obs[0]})
    model = MRF("MlpPolicy", env, seed=0, **TINY).learn(TINY["learning_starts"] + 10)
    schedule = model.behaviour_schedule
    schedule.acting[:], schedule.steps_left[:] = model.n_auxiliary, 5  # pi_o, mid-segment
    expected, _ = model.predict(model._last_obs, deterministic=True)
    for at_mode in (True, False):
        schedule.target_at_mode[:] = at_mode
        actions = [model._sample_action(TINY["learning_starts"])[0] for _ in range(2)]
        # (allclose: the action went through SB3's scaling to [-1, 1] and back)
        assert np.allclose(actions[0], expected, atol=1e-6) is at_mode
        assert np.allclose(actions[0], actions[1], atol=1e-6) is at_mode  # sampling differs from draw to draw


def test_the_first_choice_after_learning_starts_mid_episode_goes_to_pi_o():
    schedule = schedule_of(2, 1, initial_share=0.99, final_share=0.99, seed=0)
    schedule.observe_episode_ends(np.array([False, True]))  # a step before learning starts: sub-env 1 was reset
    schedule.choose(np.array([0, 1]), np.zeros((2, 2)), progress_remaining=1.0)
    assert schedule.acting.tolist() == [1, 0]


def test_a_segments_advantage_is_its_discounted_return_on_r_o_minus_q_o_of_pi_o_at_its_start():
    advantages = SegmentAdvantages(n_components=2, discount=0.5)
    advantages.start_envs(2)
    advantages.open(np.array([0, 1]), start_values=np.array([1.0, 5.0]))
    advantages.add_rewards(np.array([1.0, 1.0]))
    advantages.add_rewards(np.array([2.0, 4.0]))
    # Sub-env 0's episode ends (no bootstrap); sub-env 1's segment ends mid-episode, where Q_o(s', a_o) = 8.
    advantages.close(np.array([0]), components=np.array([0]), end_values=np.array([0.0]))
    advantages.close(np.array([1]), components=np.array([1]), end_values=np.array([8.0]))
    np.testing.assert_allclose(advantages.total, [1.0 + 0.5 * 2.0 - 1.0, 1.0 + 0.5 * 4.0 + 0.25 * 8.0 - 5.0])
    assert advantages.count.tolist() == [1, 1]
    # A closed segment is not closed again, and a sub-env with no open segment counts nothing.
    advantages.close(np.array([0, 1]), components=np.array([0, 0]), end_values=np.zeros(2))
    assert advantages.count.tolist() == [1, 1]


def test_the_lead_is_the_difference_of_mean_advantages_with_welchs_t():
    advantages = SegmentAdvantages(n_components=2, discount=0.9)
    aux, target = np.array([10.0, 12.0, 14.0]), np.array([0.0, 1.0, 2.0, 3.0])
    for component, values in ((0, aux), (1, target)):
        for value in values:  # a one-step segment per value, ended by its episode
            advantages.start_envs(1)
            advantages.open(np.array([0]), start_values=np.array([0.0]))
            advantages.add_rewards(np.array([value]))
            advantages.close(np.array([0]), np.array([component]), end_values=np.zeros(1))
    lead, t_statistic = advantages.lead_over_target()
    expected_lead = aux.mean() - target.mean()
    expected_t = expected_lead / np.sqrt(aux.var(ddof=1) / 3 + target.var(ddof=1) / 4)
    np.testing.assert_allclose(lead, [expected_lead])
    np.testing.assert_allclose(t_statistic, [expected_t])
    # Under 2 segments of a component there is no lead.
    assert np.isnan(SegmentAdvantages(2, 0.9).lead_over_target()[0]).all()


def test_the_own_term_lead_compares_each_auxiliarys_rate_of_its_own_term_with_pi_os():
    rates = SegmentTermRates(n_components=4)  # auxiliaries 0 and 1 learn f_0 and f_1; 2 is the extra f = 0 learner
    assert all(np.isnan(values).all() for values in rates.own_term_lead())  # before any step
    # One segment per row: the component that acted it and its per-step rewards (f_0, f_1) over its steps
    segments = [
        (0, [[2.0, 9.0], [4.0, 9.0]]),  # rate (3, 9)
        (0, [[5.0, 0.0]]),  # (5, 0)
        (1, [[0.0, 1.0], [0.0, 3.0], [0.0, 2.0]]),  # (0, 2)
        (1, [[9.0, 4.0]]),  # (9, 4)
        (3, [[1.0, 1.0]]),  # pi_o: (1, 1)
        (3, [[2.0, 2.0], [0.0, 2.0]]),  # (1, 2)
        (3, [[1.0, 3.0]]),  # (1, 3)
    ]
    for component, steps in segments:
        rates.start_envs(1)
        rates.open(np.array([0]))
        for step in steps:
            rates.add(np.array([step]))
        rates.close(np.array([0]), np.array([component]))
    lead, t_statistic = rates.own_term_lead()
    own = {0: np.array([3.0, 5.0]), 1: np.array([2.0, 4.0])}  # each auxiliary's segments' rates of its own term
    target = {0: np.array([1.0, 1.0, 1.0]), 1: np.array([1.0, 2.0, 3.0])}  # pi_o's segments' rates of that term
    for i in (0, 1):
        expected = own[i].mean() - target[i].mean()
        standard_error = np.sqrt(own[i].var(ddof=1) / 2 + target[i].var(ddof=1) / 3)
        np.testing.assert_allclose([lead[i], t_statistic[i]], [expected, expected / standard_error])
    assert np.isnan(lead[2]) and np.isnan(t_statistic[2])  # no term of its own
    # A segment with no recorded step counts not, and a closed one is not closed again
    rates.start_envs(2)
    rates.open(np.array([0, 1]))
    rates.close(np.array([0, 1]), np.array([0, 0]))
    rates.close(np.array([0, 1]), np.array([0, 0]))
    assert rates.count.tolist() == [2, 2, 0, 3]


def test_the_schedule_records_the_terms_rates_in_its_segments_and_loads_without_them():
    schedule = schedule_of(1, 2, segment_length=2, auxiliary_segment_length=2, seed=0)
    for _ in range(400):
        starting = schedule.segment_starts()
        if len(starting):
            schedule.choose(starting, np.zeros((3, len(starting))), 1.0)
        shaping_rewards = np.zeros((1, 2))
        if schedule.acting[0] < 2:  # each term pays its own policy, and nothing to pi_o
            shaping_rewards[0, schedule.acting[0]] = 1.0
        schedule.record_step(np.zeros(1), np.zeros(1, dtype=bool), shaping_rewards=shaping_rewards)
    assert (schedule.term_rates.count >= 2).all()
    np.testing.assert_allclose(schedule.term_rates.own_term_lead()[0], 1.0)  # a rate of 1 against pi_o's 0
    # A schedule pickled before it measured the rates (410560e and earlier) starts measuring them on load
    state = schedule.__dict__.copy()
    del state["term_rates"]
    loaded = BehaviourSchedule.__new__(BehaviourSchedule)
    loaded.__setstate__(state)
    assert np.isnan(loaded.term_rates.own_term_lead()[0]).all()
    for _ in range(10):  # and goes on scheduling, from its next segment
        loaded.choose(loaded.segment_starts(), np.zeros((3, len(loaded.segment_starts()))), 1.0)
        loaded.record_step(np.zeros(1), np.zeros(1, dtype=bool), shaping_rewards=np.ones((1, 2)))
    assert loaded.term_rates.count.sum() > 0


def test_the_schedule_closes_a_segment_with_q_o_at_the_next_start_or_at_the_episodes_end():
    schedule = schedule_of(2, 1, segment_length=1, auxiliary_segment_length=1, discount=1.0, seed=0)
    schedule.choose(np.array([0, 1]), np.array([[0.0, 0.0], [2.0, 3.0]]), 1.0)  # Q_o(s_0, a_o): 2 and 3
    acted = schedule.acting.copy()
    schedule.record_step(np.array([1.0, 1.0]), np.array([False, True]))  # sub-env 1's episode ends
    np.testing.assert_allclose(schedule.advantages.total[acted[1]], 1.0 - 3.0)
    schedule.choose(np.array([0, 1]), np.array([[0.0, 0.0], [7.0, 4.0]]), 1.0)  # sub-env 0 bootstraps with 7
    expected = np.zeros(2)
    np.add.at(expected, acted, [1.0 + 7.0 - 2.0, 1.0 - 3.0])
    np.testing.assert_allclose(schedule.advantages.total, expected)
    assert schedule.advantages.count.sum() == 2


def test_with_no_auxiliary_nothing_is_transferred_and_mrf_is_sac():
    # n = 0: no schedule, and the replay buffer samples no episode returns to raise Q_o's targets
    plain = MRF("MlpPolicy", ShapingRewardWrapper(gym.make("CartPole-v1"), {}), seed=0, **TINY)
    assert plain.n_auxiliary == 0 and plain.transfer.episode_return_bound and plain.transfer.scheduled
    plain.learn(200)  # CartPole's random episodes end at a terminal state within these steps
    assert plain.replay_buffer.sample(32).episode_returns is None
    assert plain.behaviour_schedule is None


def test_scheduled_behaviour_acts_with_auxiliaries_and_predict_with_pi_o_only(tmp_path):
    env = gym.make("RandomWalk-v0")
    model = MRF(
        "MlpPolicy",
        env,
        # pi_o's floor is a share of the segments: with segments of one length, also of the acting time
        transfer=dict(segment_length=2, auxiliary_segment_length=2, final_share=0.5),
        seed=0,
        **TINY,
    )
    model.learn(400)
    shares = model.behaviour_schedule.acting_shares()
    assert shares[:-1].sum() > 0.2  # the auxiliaries acted
    assert shares[-1] >= 0.5  # pi_o's floor, 1 - initial_share, up to the draw
    assert model.policy.acting_component == -1
    obs = np.eye(7, dtype=np.float32)[1:6]
    action, _ = model.predict(obs, deterministic=True)
    target_mode = model.policy.component_action(model.policy.obs_to_tensor(obs)[0], -1, deterministic=True)
    np.testing.assert_array_equal(action, target_mode.cpu().numpy())


def test_schedule_state_survives_save_and_load(tmp_path):
    model = MRF("MlpPolicy", "RandomWalk-v0", seed=0, **TINY).learn(200)
    model.save(tmp_path / "model")
    loaded = MRF.load(tmp_path / "model", env=gym.make("RandomWalk-v0"))
    for attribute in ("acting", "steps_left", "acting_steps"):
        np.testing.assert_array_equal(
            getattr(loaded.behaviour_schedule, attribute), getattr(model.behaviour_schedule, attribute)
        )
    assert loaded.behaviour_schedule.rng.random() == model.behaviour_schedule.rng.random()
    assert model.behaviour_schedule.advantages.count.sum() > 0  # Random Walk's episodes are short: segments closed
    for attribute in ("count", "total", "total_squares"):
        np.testing.assert_array_equal(
            getattr(loaded.behaviour_schedule.advantages, attribute),
            getattr(model.behaviour_schedule.advantages, attribute),
        )
    assert loaded.transfer == TransferConfig.guided()


def test_scheduled_behaviour_with_several_envs():
    from stable_baselines3.common.env_util import make_vec_env

    env = make_vec_env("RandomWalk-v0", n_envs=3, seed=0)
    model = MRF("MlpPolicy", env, transfer="guided", seed=0, **TINY).learn(300)
    assert model.behaviour_schedule.n_envs == 3
    # Every sub-env's steps from the first rollout step at or past learning_starts on.
    sampled_after_warmup = [t for t in range(0, 300, 3) if t >= TINY["learning_starts"]]
    assert model.behaviour_schedule.acting_steps.sum() == 3 * len(sampled_after_warmup)


# ------------------------------------------------------------------- learning


@pytest.mark.parametrize(
    "transfer, reaches", [(TransferConfig.paper(), False), (TransferConfig.guided(segment_length=30), True)]
)
def test_pi_o_finds_a_goal_that_only_an_auxiliary_policy_reaches(transfer, reaches):
    """Only the ``progress`` term's policy finds the goal; with guidance and a schedule, ``pi_o`` inherits it."""
    model = MRF("MlpPolicy", far_goal_env(), transfer=transfer, **FAR_GOAL_LEARNING)
    model.learn(3_000)
    assert reaches_goal(model) is reaches


def test_the_episode_return_bound_raises_the_target_only_where_the_known_return_is_higher():
    target_q = th.tensor([1.0, 1.0, 1.0, -2.0])
    episode_returns = th.tensor([3.0, 0.5, float("nan"), -1.0])  # higher, lower, unknown, higher
    bounded, raised_fraction = MRF._episode_return_bound(target_q, episode_returns)
    th.testing.assert_close(bounded, th.tensor([3.0, 1.0, 1.0, -1.0]))
    assert raised_fraction.item() == pytest.approx(0.5)


def test_learning_with_the_episode_return_bound_keeps_random_walks_goal_returns_and_logs_the_raised_share(tmp_path):
    # The returns are discounted by gamma, as the segment returns are.
    model = MRF("MlpPolicy", "RandomWalk-v0", gamma=0.9, seed=0, **TINY)
    assert model.behaviour_schedule.advantages.discount == 0.9
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(400, log_interval=1)
    buffer = model.replay_buffer
    rewards, returns = buffer.rewards[: buffer.pos, 0], buffer.episode_returns.returns[: buffer.pos, 0]
    episode_ends = np.flatnonzero(buffer.dones[: buffer.pos, 0])  # terminal or truncated
    terminal_ends = np.flatnonzero(buffer.dones[: buffer.pos, 0] * (1 - buffer.timeouts[: buffer.pos, 0]))
    assert len(terminal_ends) > 0, "no episode of the tiny run ended at a terminal state"
    last_end = terminal_ends[-1]
    earlier_ends = episode_ends[episode_ends < last_end]
    start = earlier_ends[-1] + 1 if len(earlier_ends) > 0 else 0
    expected, running = [], 0.0
    for reward in rewards[start : last_end + 1][::-1]:
        running = float(reward) + 0.9 * running
        expected.append(running)
    np.testing.assert_allclose(returns[start : last_end + 1], expected[::-1], rtol=1e-5)
    assert np.isnan(returns[last_end + 1 :]).all()  # the episode still running
    with open(tmp_path / "progress.csv") as progress:
        shares = [row["train/return_bound_fraction"] for row in csv.DictReader(progress)]
    shares = [float(share) for share in shares if share]
    assert shares and all(0.0 <= share <= 1.0 for share in shares)


GENERATED_TASK_STEPS = 20_000  # the benchmark's budget


@pytest.fixture(scope="module", params=[("box", 2), ("discrete", 6)], ids=["box-2", "discrete-6"])
def generated_task_run(request) -> tuple[MRF, ShapingReport]:
    """
    MRF's default on a generated task at the benchmark's settings (20k steps), where SAC on ``r_o`` alone never reached
    the goal in 20k steps and MRF's auxiliary policy for the helpful term reached it first
    (``results/shaping_tasks_dev_c``). At 10k the schedule anneals twice as fast: on the Discrete task nothing reached
    the goal, and on the Box task, with whole-episode turns, ``pi_o`` reached it in training and its mode did not
    at the end.
    """
    actions, task_seed = request.param
    model = MRF(
        "MlpPolicy",
        make_shaping_task(task_seed, actions),
        policy_kwargs=dict(net_arch=[64, 64]),
        learning_starts=1000,
        seed=0,
    )
    model.learn(GENERATED_TASK_STEPS)
    return model, model.shaping_report(eval_env=make_shaping_task(task_seed, actions), n_eval_episodes=1)


@pytest.mark.slow
def test_pi_o_follows_the_auxiliary_that_found_the_goal_within_a_fifth_of_the_budget(generated_task_run):
    model, report = generated_task_run
    helpful = model.env.get_attr("term_kinds")[0].index("helpful")
    first_goal = model.behaviour_schedule.successes.first_step  # [C], pi_o last
    assert first_goal[helpful] < first_goal[-1], "the helpful term's policy should reach the goal first"
    assert first_goal[-1] - first_goal[helpful] <= 0.2 * GENERATED_TASK_STEPS
    assert report.target_return > 90  # and pi_o ends at the goal: +100 less its steps' cost


@pytest.mark.slow
def test_the_report_credits_the_term_that_taught_and_calls_the_adverse_one_adverse(generated_task_run):
    model, report = generated_task_run
    verdicts = dict(zip(model.env.get_attr("term_kinds")[0], (row.verdict for row in report.rows), strict=True))
    assert verdicts["helpful"] in ("helpful", "absorbed")
    assert verdicts["adverse"] == "adverse"


# ------------------------------------------------------------------- the shaping report


def test_verdict_thresholds_in_their_order():
    # verdict(similarity, return_on_r_o, target_return, acting_lead_t, goals_before_target, goal_share, reached)
    assert verdict(-0.5, -10.0, -10.0, 0.0, 0, math.nan, False) == "adverse"  # against Q_o, where nothing solved
    assert verdict(-0.9, -1.0, 99.8, -0.1, 1, 0.03, True) == "adverse"  # Random Walk's away: a goal is no defence
    assert verdict(0.9, 99.0, 99.0, 0.0, 1, 0.1, True) == "absorbed"  # taught: its policy reached the goal first
    assert verdict(0.0, -10.0, 99.0, -5.0, 1, 0.1, True) == "absorbed"  # which outranks a low final return
    # Far below pi_o, never at the goal, and its acting earned more of its own term than pi_o's did
    assert verdict(0.0, -10.0, 99.0, 0.0, 0, 0.0, True, own_term_lead_t=3.0) == "adverse"
    assert verdict(0.0, -10.0, 99.0, 0.0, 0, 0.0, True) == "unused"  # not led elsewhere: it has not learnt the task
    assert verdict(0.0, 0.0, 0.0, 2.5, 0, 0.1, True) == "helpful"  # its segments earned more than pi_o's
    assert verdict(0.0, 0.0, 0.0, 1.5, 0, 0.1, True) == "unused"  # not at the 5% level
    assert verdict(0.9, 99.0, 99.0, 0.0, 0, 0.1, True) == "unused"  # agreeing with Q_o is no longer helpful
    assert verdict(float("nan"), acting_lead_t=0.0) == "unused"  # a NaN similarity is not adverse


def test_the_printed_report_shows_the_lead_with_its_t_and_nan_where_nothing_was_scheduled():
    common = dict(return_on_r_o=99.8, preferred=0.0, guide_share=0.0, mean_lambda=0.5, similarity=0.1)
    scheduled = dict(acting_share=0.1, acting_lead=21.08, acting_lead_t=1.89, goal_share=0.75, goals_before_target=12)
    scheduled |= dict(own_term_lead=0.012, own_term_lead_t=-0.43)
    unscheduled = dict(acting_share=0.0, acting_lead=math.nan, acting_lead_t=math.nan, goal_share=math.nan)
    unscheduled |= dict(own_term_lead=math.nan, own_term_lead_t=math.nan)
    rows = (
        ShapingTermReport("scheduled", **scheduled, verdict="absorbed", **common),
        ShapingTermReport("unscheduled", **unscheduled, goals_before_target=math.nan, verdict="unused", **common),
    )
    lines = str(ShapingReport(99.8, rows, target_first_goal=5120.0)).splitlines()
    assert lines[0] == "Shaping report (pi_o's return on r_o: 99.8; its first goal at step 5120)"
    header, scheduled_row, unscheduled_row = ([line.split(" | ")[k] for k in (4, 5, 7)] for line in lines[1:4])
    assert header == ["acting lead (t)", "own term lead (t)", "goals (before pi_o)"]
    assert scheduled_row == ["+21.08 (+1.9)", "+0.01 (-0.4)", "0.75 (12)"]
    assert unscheduled_row == ["nan", "nan", "nan"]
    assert str(ShapingReport(99.8, rows)).splitlines()[0] == "Shaping report (pi_o's return on r_o: 99.8)"


def test_a_term_whose_policy_reached_the_goal_first_taught_and_is_absorbed_once_pi_o_does():
    taught = dict(similarity=0.0, goals_before_target=1, goal_share=0.2)
    assert verdict(**taught, target_reached_goal=True) == "absorbed"
    assert verdict(**taught, target_reached_goal=False) == "helpful"  # still the only way to the goal
    assert verdict(**{**taught, "goals_before_target": 0}, target_reached_goal=True) == "unused"  # pi_o was first


def test_successes_count_which_component_reached_the_goal_and_who_was_first():
    successes = Successes(3)
    assert np.isnan(successes.shares()).all()
    successes.record(np.array([0, 0]), num_timesteps=100)
    successes.record(np.array([1]), num_timesteps=150)
    successes.record(np.array([2, 0]), num_timesteps=400)  # pi_o's first: what came before it taught
    successes.record(np.array([2]), num_timesteps=500)
    assert successes.count.tolist() == [3, 1, 2]
    # Up to and including the step of pi_o's first success: then pi_o's acting had not yet reached the goal
    assert successes.before_target.tolist() == [3, 1, 1]
    np.testing.assert_array_equal(successes.first_step, [100, 150, 400])
    np.testing.assert_allclose(successes.shares(), [0.5, 1 / 6, 1 / 3])


def test_a_policy_that_acted_better_than_pi_o_is_helpful_after_pi_o_caught_up():
    # Random Walk's approach: pi_o finds the goal by itself, but the term's segments earned more than pi_o's.
    assert verdict(-0.05, return_on_r_o=96.4, target_return=96.7, acting_lead_t=3.0, goal_share=0.1) == "helpful"
    # A lead does not overrule adverse: its critic points against Q_o and its policy scores below pi_o.
    assert verdict(-0.5, return_on_r_o=-1.0, target_return=99.8, acting_lead_t=3.0, target_reached_goal=True) == (
        "adverse"
    )


def test_a_term_whose_policy_solves_as_pi_o_does_is_not_called_adverse_for_its_similarity():
    # Mountain Car's approach on a solved seed: 93.3 on r_o beside pi_o's 96.1, similarity -0.31.
    solved = dict(target_return=96.1, goal_share=0.2, target_reached_goal=True)
    assert verdict(-0.31, return_on_r_o=93.3, **solved) == "unused"
    assert verdict(-0.31, return_on_r_o=80.0, **solved) == "adverse"  # 10% below: adverse
    assert verdict(-0.31, return_on_r_o=float("nan"), **solved) == "adverse"  # not evaluated
    # Where pi_o has not reached the goal, scoring as it does is no defence: both failed
    assert verdict(-0.31, return_on_r_o=-7.5, target_return=-7.5, target_reached_goal=False) == "adverse"


def test_a_term_whose_policy_never_reached_the_goal_and_earns_its_own_term_more_than_pi_o_is_adverse():
    # Mountain Car's away, |x_goal - x'|, on seed 0 of the benchmark: its policy stays far from the goal, where its
    # term pays it more than pi_o's path does
    solved = dict(target_return=97.0, target_reached_goal=True, own_term_lead_t=3.0)
    assert verdict(-0.12, return_on_r_o=-5.97, goal_share=0.0, **solved) == "adverse"
    assert verdict(-0.12, return_on_r_o=float("nan"), goal_share=0.0, **solved) == "adverse"  # no return needed
    # Where pi_o reached the goal once and ends at the loss, as the term's policy does
    assert verdict(0.1, return_on_r_o=-10.0, target_return=-10.0, goal_share=0.0, own_term_lead_t=12.0) == "adverse"
    # A policy whose acting did reach the goal in training has not moved its optimum away (approach there)
    assert verdict(-0.12, return_on_r_o=93.31, goal_share=0.6, **solved) == "unused"
    assert verdict(-0.12, return_on_r_o=-10.0, goal_share=0.03, **solved) == "unused"
    # No goal reached at all (NaN share): a helpful term paid per step earns more of it than pi_o too
    assert verdict(-0.12, return_on_r_o=-10.0, target_return=-10.0, goal_share=math.nan, own_term_lead_t=3.0) == (
        "unused"
    )
    assert verdict(-0.12, return_on_r_o=-5.97, goal_share=0.0, acting_lead_t=2.0, **solved) == "adverse"
    # A policy that earns no more of its own term than pi_o's acting does was not led elsewhere by it: a noise
    # term's, whose optimum is the task's, that has not learnt the task. No lead measured is no evidence.
    for not_led in (1.0, -4.0, math.nan):
        assert verdict(-0.12, return_on_r_o=-5.97, goal_share=0.0, **{**solved, "own_term_lead_t": not_led}) == (
            "unused"
        )


def test_random_walks_shaping_report_calls_approach_helpful_and_away_not(capsys):
    from sb3_mrf import LambdaLoggerCallback

    model = MRF(
        "MlpPolicy",
        "RandomWalk-v0",
        transfer="guided",
        seed=0,
        **{**TINY, "learning_starts": 50},
    )
    model.learn(600, callback=LambdaLoggerCallback())
    printed = capsys.readouterr().out
    assert "Shaping report" in printed and "away" in printed  # printed at the end of training
    report = model.shaping_report(eval_env=gym.make("RandomWalk-v0"), n_eval_episodes=1)
    verdicts = {row.name: row.verdict for row in report.rows}
    assert verdicts["approach"] in ("helpful", "absorbed")  # absorbed: its acting reached the goal before pi_o's
    # In 600 steps with [32] nets, away's policy at its mode reached the goal on this seed, and its row says unused;
    # the slow test below asks for adverse on 4 of 5 seeds at the zoo entry's settings.
    assert verdicts["away"] in ("adverse", "unused")
    rows = {row.name: row for row in report.rows}
    assert rows["approach"].return_on_r_o == pytest.approx(99.8)  # 3 steps right: +100 - 0.1 - 0.1
    assert 0 < sum(row.acting_share for row in report.rows) < 0.6
    assert str(report).splitlines()[0].startswith("Shaping report (pi_o's return on r_o:")


def test_the_shaping_report_of_sac_has_no_rows(capsys):
    from sb3_mrf import LambdaLoggerCallback

    env = ShapingRewardWrapper(gym.make("Pendulum-v1"), {})
    model = MRF("MlpPolicy", env, seed=0, **TINY).learn(40, callback=LambdaLoggerCallback())
    assert model.shaping_report().rows == ()
    assert "Shaping report" not in capsys.readouterr().out


@pytest.mark.slow
def test_random_walks_report_calls_away_adverse_and_approach_helpful_or_absorbed_on_most_seeds():
    # MRF's default with the zoo entry's settings. With [32] nets in place of the entry's [64, 64], Q_away's
    # advantages agreed in sign with Q_o's on seeds 0 and 1 (similarity +1), and away read helpful.
    verdicts = []
    for seed in range(5):
        model = MRF(
            "MlpPolicy",
            "RandomWalk-v0",
            learning_rate=1e-3,
            reg_coef=10.0,
            target_entropy=0.15,
            learning_starts=200,
            buffer_size=10_000,
            batch_size=64,
            policy_kwargs=dict(net_arch=[64, 64]),
            seed=seed,
        ).learn(3_000)
        verdicts.append({row.name: row.verdict for row in model.shaping_report().rows})
    assert sum(v["away"] == "adverse" for v in verdicts) >= 4, verdicts
    assert sum(v["approach"] in ("helpful", "absorbed") for v in verdicts) >= 4, verdicts


def test_before_any_gradient_step_every_row_says_not_measured(capsys):
    from sb3_mrf import LambdaLoggerCallback

    model = MRF("MlpPolicy", "RandomWalk-v0", seed=0, **TINY)
    model.learn(0, callback=LambdaLoggerCallback())
    assert "not measured" in capsys.readouterr().out  # the report printed at the end of training
    assert [row.verdict for row in model.shaping_report().rows] == ["not measured"] * 3
    assert verdict(float("nan"), acting_lead_t=float("nan")) == "not measured"  # neither critic nor segments
    assert verdict(float("nan"), acting_lead_t=2.0) == "helpful"  # one measured column is evidence


@pytest.mark.parametrize("transfer", ["guided", "paper"])
def test_a_loaded_model_reports_what_it_measured(tmp_path, transfer):
    model = MRF("MlpPolicy", "RandomWalk-v0", transfer=transfer, seed=0, **TINY).learn(300)
    model.component_returns = {name: 1.0 + i for i, name in enumerate(model.component_names)}
    before = model.shaping_report()
    assert all(np.isfinite(row.preferred) and np.isfinite(row.similarity) for row in before.rows)
    assert str(model.shaping_report()) == str(before)  # the report samples nothing: the same twice
    model.save(tmp_path / "model")
    loaded = MRF.load(tmp_path / "model", env=gym.make("RandomWalk-v0"))
    assert loaded.replay_buffer.size() == 0  # nothing left to sample: the evidence came with the model
    assert str(loaded.shaping_report()) == str(before)
    assert [row.verdict for row in loaded.shaping_report().rows] == [row.verdict for row in before.rows]
