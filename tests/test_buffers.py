"""MultiRewardReplayBuffer: SB3's ReplayBuffer plus one shaping vector per transition, kept in its row."""

import pickle
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.save_util import load_from_pkl, save_to_pkl
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from sb3_mrf.buffers import MultiRewardReplayBuffer, ShapingInfoError
from sb3_mrf.wrappers import SHAPING_INFO_KEY

OBS_SPACE = spaces.Box(-1e6, 1e6, shape=(3,), dtype=np.float32)
ACTION_SPACE = spaces.Box(-1e6, 1e6, shape=(2,), dtype=np.float32)
N_SHAPING = 3


def make_buffer(buffer_size: int = 32, n_envs: int = 1, **kwargs: Any) -> MultiRewardReplayBuffer:
    return MultiRewardReplayBuffer(
        buffer_size, OBS_SPACE, ACTION_SPACE, device="cpu", n_envs=n_envs, n_shaping=N_SHAPING, **kwargs
    )


# Every field of transition (t, env) encodes t and env, so a sample shows whether its parts belong together.
def transition_obs(step: int, n_envs: int) -> np.ndarray:
    return np.array([[step, env, -step] for env in range(n_envs)], dtype=np.float32)  # [n_envs, 3]


def transition_action(step: int, n_envs: int) -> np.ndarray:
    return np.array([[step + 0.5, env + 0.25] for env in range(n_envs)], dtype=np.float32)  # [n_envs, 2]


def transition_reward(step: int, n_envs: int) -> np.ndarray:
    return np.array([10 * step + env for env in range(n_envs)], dtype=np.float32)  # [n_envs]


def transition_shaping(step: int, env: int) -> np.ndarray:
    return np.array([100 * step + 10 * env + k for k in range(N_SHAPING)], dtype=np.float32)  # [n]


def add_steps(
    buffer: MultiRewardReplayBuffer,
    steps: range,
    terminal: frozenset[int] = frozenset(),
    truncated: frozenset[int] = frozenset(),
) -> None:
    """Add one transition per step and env; next_obs is the next step's obs."""
    n_envs = buffer.n_envs
    for step in steps:
        infos = [
            {SHAPING_INFO_KEY: transition_shaping(step, env), "TimeLimit.truncated": step in truncated}
            for env in range(n_envs)
        ]
        done = np.full(n_envs, step in terminal or step in truncated)
        buffer.add(
            transition_obs(step, n_envs),
            transition_obs(step + 1, n_envs),
            transition_action(step, n_envs),
            transition_reward(step, n_envs),
            done,
            infos,
        )


def assert_sample_aligned(samples, n_envs: int) -> None:
    """Each sampled row's action, reward, next obs and shaping vector belong to its obs's transition."""
    obs = samples.observations.numpy()
    steps, envs = obs[:, 0].astype(int), obs[:, 1].astype(int)
    for row, (step, env) in enumerate(zip(steps, envs, strict=True)):
        assert 0 <= env < n_envs
        np.testing.assert_array_equal(obs[row], transition_obs(step, n_envs)[env])
        np.testing.assert_array_equal(samples.actions[row].numpy(), transition_action(step, n_envs)[env])
        np.testing.assert_array_equal(samples.next_observations[row].numpy(), transition_obs(step + 1, n_envs)[env])
        assert samples.rewards[row].item() == transition_reward(step, n_envs)[env]
        np.testing.assert_array_equal(samples.shaping_rewards[row].numpy(), transition_shaping(step, env))


def test_shaping_vector_lands_in_its_transition_row():
    buffer = make_buffer(buffer_size=8)
    add_steps(buffer, range(5))
    for step in range(5):
        np.testing.assert_array_equal(buffer.shaping_rewards[step, 0], transition_shaping(step, 0))
        np.testing.assert_array_equal(buffer.observations[step, 0], transition_obs(step, 1)[0])
    assert np.all(buffer.shaping_rewards[5:] == 0)
    # Wrapping around overwrites the oldest rows, shaping included.
    add_steps(buffer, range(5, 11))
    for step in range(3, 11):
        np.testing.assert_array_equal(buffer.shaping_rewards[step % 8, 0], transition_shaping(step, 0))


def test_the_latest_shaping_rewards_are_the_row_just_added_also_across_the_wrap():
    buffer = make_buffer(buffer_size=10, n_envs=2)  # 5 rows of 2 sub-envs
    for step in range(12):
        add_steps(buffer, range(step, step + 1))
        expected = np.stack([transition_shaping(step, env) for env in range(2)])
        np.testing.assert_array_equal(buffer.latest_shaping_rewards(), expected)


def test_samples_pair_each_transition_with_its_shaping_vector():
    np.random.seed(0)
    buffer = make_buffer(buffer_size=16)
    add_steps(buffer, range(23))  # full and wrapped
    samples = buffer.sample(256)
    assert samples.shaping_rewards.shape == (256, N_SHAPING)
    assert samples.rewards.shape == (256, 1)
    assert_sample_aligned(samples, n_envs=1)


def test_two_envs_keep_their_own_rows():
    np.random.seed(1)
    buffer = make_buffer(buffer_size=20, n_envs=2)
    assert buffer.buffer_size == 10  # SB3 splits buffer_size over the envs
    add_steps(buffer, range(13))
    for step in range(3, 13):
        for env in range(2):
            np.testing.assert_array_equal(buffer.shaping_rewards[step % 10, env], transition_shaping(step, env))
    samples = buffer.sample(256)
    assert set(samples.observations[:, 1].int().tolist()) == {0, 1}
    assert_sample_aligned(samples, n_envs=2)


def test_terminations_stop_the_bootstrap_and_truncations_do_not():
    np.random.seed(2)
    buffer = make_buffer(buffer_size=16, n_envs=2)
    terminal, truncated = frozenset({2, 5}), frozenset({3, 6})
    add_steps(buffer, range(8), terminal=terminal, truncated=truncated)
    samples = buffer.sample(512)
    steps = samples.observations[:, 0].int().numpy()
    dones = samples.dones.numpy().reshape(-1)
    assert set(steps) == set(range(8))
    np.testing.assert_array_equal(dones, np.isin(steps, list(terminal)).astype(np.float32))
    assert_sample_aligned(samples, n_envs=2)


def test_optimize_memory_usage_gives_the_right_next_obs():
    np.random.seed(3)
    buffer = make_buffer(buffer_size=8, optimize_memory_usage=True, handle_timeout_termination=False)
    assert getattr(buffer, "next_observations", None) is None  # next obs come from the following row
    add_steps(buffer, range(5))  # not full yet
    assert_sample_aligned(buffer.sample(128), n_envs=1)
    add_steps(buffer, range(5, 13))  # full and wrapped: the row at `pos` has no next obs yet and is not sampled
    samples = buffer.sample(256)
    assert set(samples.observations[:, 0].int().tolist()) == set(range(6, 13))
    assert_sample_aligned(samples, n_envs=1)


@pytest.mark.parametrize("round_trip", ["pickle", "save_to_pkl"])
def test_pickle_round_trip_keeps_every_field(round_trip: str, tmp_path):
    buffer = make_buffer(buffer_size=8, n_envs=2)
    add_steps(buffer, range(11), terminal=frozenset({4}), truncated=frozenset({7}))
    if round_trip == "pickle":
        loaded = pickle.loads(pickle.dumps(buffer))
    else:
        save_to_pkl(tmp_path / "buffer.pkl", buffer)
        loaded = load_from_pkl(tmp_path / "buffer.pkl")

    assert isinstance(loaded, MultiRewardReplayBuffer)
    assert (loaded.pos, loaded.full, loaded.n_envs, loaded.n_shaping) == (buffer.pos, buffer.full, 2, N_SHAPING)
    for name in ("observations", "next_observations", "actions", "rewards", "dones", "timeouts", "shaping_rewards"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(buffer, name), err_msg=name)
    np.random.seed(4)
    before = buffer.sample(64)
    np.random.seed(4)
    after = loaded.sample(64)
    for name, tensor in before._asdict().items():
        if tensor is not None:
            np.testing.assert_array_equal(getattr(after, name).numpy(), tensor.numpy(), err_msg=name)


def array_nbytes(buffer: ReplayBuffer) -> int:
    return sum(value.nbytes for value in vars(buffer).values() if isinstance(value, np.ndarray))


@pytest.mark.parametrize("n_envs", [1, 2])
@pytest.mark.parametrize("optimize_memory_usage", [False, True])
def test_memory_is_replay_buffer_plus_four_bytes_per_shaping_reward(n_envs: int, optimize_memory_usage: bool):
    kwargs = dict(
        n_envs=n_envs,
        optimize_memory_usage=optimize_memory_usage,
        handle_timeout_termination=not optimize_memory_usage,
    )
    buffer = make_buffer(buffer_size=100, **kwargs)
    reference = ReplayBuffer(100, OBS_SPACE, ACTION_SPACE, device="cpu", **kwargs)
    assert buffer.shaping_rewards.dtype == np.float32
    assert buffer.shaping_rewards.shape == (reference.buffer_size, n_envs, N_SHAPING)
    n_transitions = reference.buffer_size * n_envs
    assert array_nbytes(buffer) <= array_nbytes(reference) + 4 * N_SHAPING * n_transitions


def add_one(buffer: MultiRewardReplayBuffer, info: dict[str, Any]) -> None:
    buffer.add(
        transition_obs(0, 1),
        transition_obs(1, 1),
        transition_action(0, 1),
        transition_reward(0, 1),
        np.zeros(1),
        [info],
    )


@pytest.mark.parametrize(
    ("info", "match"),
    [
        ({SHAPING_INFO_KEY: np.zeros(N_SHAPING - 1, dtype=np.float32)}, r"length 2.*3 shaping rewards.*shaping_names"),
        ({SHAPING_INFO_KEY: np.zeros(N_SHAPING + 1, dtype=np.float32)}, r"length 4.*3 shaping rewards.*shaping_names"),
        ({SHAPING_INFO_KEY: np.array([0.0, np.nan, 1.0], dtype=np.float32)}, r"non-finite.*Fix the shaping function"),
        ({SHAPING_INFO_KEY: np.array([np.inf, 0.0, 1.0], dtype=np.float32)}, r"non-finite.*Fix the shaping function"),
        ({SHAPING_INFO_KEY: np.array([0.0, 0.0, -np.inf], dtype=np.float32)}, r"non-finite.*Fix the shaping function"),
        ({SHAPING_INFO_KEY: ["0.1", "0.2", "0.3"]}, r"^info\['shaping_rewards'\] of env 0, entry 0: '0.1' \(a str\)"),
        ({SHAPING_INFO_KEY: [0.0, "high", 1.0]}, r"^info\['shaping_rewards'\] of env 0, entry 1: 'high' \(a str\)"),
        ({SHAPING_INFO_KEY: [0.0, None, 1.0]}, r"of env 0, entry 1: None \(a NoneType\) is not a real number"),
        ({SHAPING_INFO_KEY: {"a": 0.0}}, r"^info\['shaping_rewards'\] of env 0: \{'a': 0.0\} \(a dict\) is not a real"),
        (
            {SHAPING_INFO_KEY: np.zeros(N_SHAPING, dtype=bool)},
            r"entry 0: False \(a bool\) is not a real.*float\(flag\)",
        ),
        ({SHAPING_INFO_KEY: np.zeros(N_SHAPING, dtype=complex)}, r"of env 0, entry 0: 0j \(a complex\) is not a real"),
    ],
    ids=["too-short", "too-long", "nan", "inf", "minus-inf", "numbers-as-text", "text", "none", "dict", "bool", "cplx"],
)
def test_bad_shaping_info_raises_an_error_naming_the_fix(info: dict[str, Any], match: str):
    buffer = make_buffer(buffer_size=8)
    add_one(buffer, {SHAPING_INFO_KEY: transition_shaping(0, 0)})
    with pytest.raises(ShapingInfoError, match=match):
        add_one(buffer, info)
    # Nothing of the bad step was stored.
    assert buffer.pos == 1
    assert np.all(buffer.shaping_rewards[1] == 0)


def test_a_first_step_without_shaping_rewards_names_the_wrapper_fix():
    buffer = make_buffer(buffer_size=8)
    with pytest.raises(ShapingInfoError, match=r"env 0 has no 'shaping_rewards' key.*ShapingRewardWrapper\(env, \{"):
        add_one(buffer, {})


def test_a_later_step_without_shaping_rewards_names_the_env_and_asks_for_them_on_every_step():
    buffer = make_buffer(buffer_size=8, n_envs=2)
    add_steps(buffer, range(3))
    infos = [{SHAPING_INFO_KEY: transition_shaping(3, 0)}, {"terminal_observation": np.zeros(3, dtype=np.float32)}]
    with pytest.raises(ShapingInfoError) as error:
        buffer.add(transition_obs(3, 2), transition_obs(4, 2), transition_action(3, 2), np.zeros(2), np.ones(2), infos)
    message = str(error.value)
    assert "env 1 has no 'shaping_rewards' key, though the 3 earlier steps in the replay buffer had it" in message
    assert "This step ended an episode" in message
    assert "must write info['shaping_rewards'] on every step" in message
    assert "ShapingRewardWrapper" not in message  # wrapping is not the fix for an env that writes it on most steps


def normalised_pendulum(**kwargs: Any) -> VecNormalize:
    return VecNormalize(DummyVecEnv([lambda: gym.make("Pendulum-v1")]), norm_obs=False, norm_reward=True, **kwargs)


SHAPING_NAMES = tuple(f"f{k}" for k in range(N_SHAPING))


def test_vec_normalize_normalises_each_component_reward_as_a_whole_by_its_own_returns():
    np.random.seed(5)
    vec_env = normalised_pendulum(gamma=0.9)
    vec_env.ret_rms.var = np.array(1e4)  # r_o's return std: about 100
    buffer = make_buffer(buffer_size=16)
    buffer.normalize_components_with(vec_env, SHAPING_NAMES)
    add_steps(buffer, range(12), terminal=frozenset({5}))

    # The statistics are VecNormalize's rule applied to each r_o + f_i: a discounted return reset at episode ends.
    expected_rms = RunningMeanStd(shape=(N_SHAPING,))
    running = np.zeros(N_SHAPING)
    for step in range(12):
        running = 0.9 * running + transition_reward(step, 1)[0] + transition_shaping(step, 0)
        expected_rms.update(running[None])
        running = running * (step != 5)
    stats = buffer.component_returns.return_rms
    np.testing.assert_allclose(stats.mean, expected_rms.mean)
    np.testing.assert_allclose(stats.var, expected_rms.var)

    samples = buffer.sample(128, env=vec_env)
    steps = samples.observations[:, 0].int().numpy()
    raw_rewards = np.array([transition_reward(step, 1)[0] for step in steps])[:, None]  # [batch, 1]
    raw_components = raw_rewards + np.stack([transition_shaping(step, 0) for step in steps])  # [batch, n]
    clip = vec_env.clip_reward
    expected_components = np.clip(raw_components / np.sqrt(expected_rms.var + vec_env.epsilon), -clip, clip)
    np.testing.assert_allclose((samples.rewards + samples.shaping_rewards).numpy(), expected_components, rtol=1e-5)
    # r_o itself stays VecNormalize's.
    expected_rewards = np.clip(raw_rewards / np.sqrt(1e4 + vec_env.epsilon), -clip, clip)
    np.testing.assert_allclose(samples.rewards.numpy(), expected_rewards, rtol=1e-6)
    # Unnormalised when no env is given.
    raw = buffer.sample(16)
    steps = raw.observations[:, 0].int().numpy()
    np.testing.assert_array_equal(
        raw.shaping_rewards.numpy(), np.stack([transition_shaping(step, 0) for step in steps])
    )


def test_a_term_a_million_times_r_o_keeps_its_size_not_only_its_sign():
    # Under r_o's statistics alone, f = 1e6 r_o would be clipped to +-10 everywhere.
    np.random.seed(0)
    vec_env = normalised_pendulum()
    buffer = MultiRewardReplayBuffer(16, OBS_SPACE, ACTION_SPACE, device="cpu", n_shaping=1)
    buffer.normalize_components_with(vec_env, ("huge",))
    for step in range(16):
        reward = np.array([-1.0 - step % 4], dtype=np.float32)
        vec_env.ret_rms.update(reward)  # r_o's own statistics, as VecNormalize keeps them while it steps
        obs = np.full((1, 3), step, dtype=np.float32)
        buffer.add(obs, obs, np.zeros((1, 2)), reward, np.array([step % 4 == 3]), [{SHAPING_INFO_KEY: 1e6 * reward}])
    samples = buffer.sample(256, env=vec_env)
    component = (samples.rewards + samples.shaping_rewards).numpy().ravel()
    assert np.abs(component).max() < vec_env.clip_reward
    assert len(np.unique(np.round(component, 4))) == 4  # the four reward levels stay apart


def test_a_component_whose_rewards_are_mostly_clipped_warns_once_naming_it():
    np.random.seed(0)
    vec_env = normalised_pendulum(clip_reward=1.0)
    buffer = make_buffer(buffer_size=16)
    buffer.normalize_components_with(vec_env, SHAPING_NAMES)
    add_steps(buffer, range(12))
    buffer.component_returns.return_rms.var[:] = [1e12, 1e-4, 1e12]  # only f1's rewards are clipped
    with pytest.warns(UserWarning, match=r"'f1' at \+-1.0") as record:
        for _ in range(4):
            buffer.sample(500, env=vec_env)
    assert len(record) == 1


def test_component_statistics_survive_vec_normalize_save_and_load(tmp_path):
    vec_env = normalised_pendulum()
    buffer = make_buffer(buffer_size=16)
    buffer.normalize_components_with(vec_env, SHAPING_NAMES)
    add_steps(buffer, range(12))
    vec_env.save(tmp_path / "vec_normalize.pkl")

    loaded = VecNormalize.load(tmp_path / "vec_normalize.pkl", DummyVecEnv([lambda: gym.make("Pendulum-v1")]))
    fresh_buffer = make_buffer(buffer_size=16)
    fresh_buffer.normalize_components_with(loaded, SHAPING_NAMES)
    saved, restored = buffer.component_returns.return_rms, fresh_buffer.component_returns.return_rms
    assert (restored.mean.tolist(), restored.var.tolist(), restored.count) == (
        saved.mean.tolist(),
        saved.var.tolist(),
        saved.count,
    )


def test_sampling_with_a_reward_normalising_env_needs_the_component_statistics():
    buffer = make_buffer(buffer_size=16)
    add_steps(buffer, range(4))
    with pytest.raises(ValueError, match=r"call buffer.normalize_components_with\(vec_normalize, shaping_names\)"):
        buffer.sample(4, env=normalised_pendulum())


def discounted(rewards: list[float], gamma: float) -> list[float]:
    """``G_t = r_t + gamma G_{t+1}`` for every step, by hand."""
    returns, running = [], 0.0
    for reward in reversed(rewards):
        running = reward + gamma * running
        returns.append(running)
    return returns[::-1]


def test_episode_returns_are_filled_in_at_a_terminal_step_and_stay_unknown_after_a_truncation():
    buffer = make_buffer(n_envs=2, return_discount=0.5, handle_timeout_termination=True)
    add_steps(buffer, range(0, 3), terminal=frozenset({2}))  # one episode of 3 steps, ended at a terminal state
    add_steps(buffer, range(3, 5), truncated=frozenset({4}))  # one of 2 steps, cut by a time limit
    add_steps(buffer, range(5, 7))  # one still running
    returns = buffer.episode_returns.returns  # [buffer_size, n_envs]
    for env in range(2):
        rewards = [float(transition_reward(step, 2)[env]) for step in range(3)]
        np.testing.assert_allclose(returns[:3, env], discounted(rewards, 0.5), rtol=1e-6)
    assert np.isnan(returns[3:7]).all()
    samples = buffer._get_samples(np.array([0, 1, 2, 4, 6]))
    assert np.isnan(samples.episode_returns[3:].numpy()).all()
    assert np.isfinite(samples.episode_returns[:3].numpy()).all()


def test_an_overwritten_row_loses_its_episode_return_and_a_long_episode_fills_only_the_rows_it_still_has():
    buffer = make_buffer(buffer_size=4, return_discount=1.0)
    add_steps(buffer, range(0, 2), terminal=frozenset({1}))
    assert np.isfinite(buffer.episode_returns.returns[:2, 0]).all()
    add_steps(buffer, range(2, 5))  # row 0 is overwritten by step 4, of an episode still running
    assert np.isnan(buffer.episode_returns.returns[0, 0]) and np.isfinite(buffer.episode_returns.returns[1, 0])
    add_steps(buffer, range(5, 7), terminal=frozenset({6}))  # steps 2-6: 5 steps, 4 rows kept
    kept = [3, 4, 5, 6]  # steps in rows 3, 0, 1, 2
    rows = [step % 4 for step in kept]
    expected = discounted([float(transition_reward(step, 1)[0]) for step in range(2, 7)], 1.0)[1:]
    np.testing.assert_allclose(buffer.episode_returns.returns[rows, 0], expected)


def test_without_a_return_discount_no_episode_returns_are_kept():
    buffer = make_buffer()
    add_steps(buffer, range(3), terminal=frozenset({2}))
    assert buffer.episode_returns is None
    assert buffer._get_samples(np.array([0, 1])).episode_returns is None
