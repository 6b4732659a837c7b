"""The paper's environments: dynamics, rewards, shaping contract, seeding and both env checkers."""

import importlib.util
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.registration import load_env_creator
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import sb3_mrf.envs
from sb3_mrf.envs.hungry_thirsty import DOWN, DRINK, EAT, LEFT, RIGHT, UP, HungryThirstyEnv
from sb3_mrf.envs.random_walk import RandomWalkEnv
from sb3_mrf.wrappers import SHAPING_INFO_KEY, SHAPING_NAMES_ATTR, SummedShapingWrapper


def _requires(module: str):
    return pytest.mark.skipif(importlib.util.find_spec(module) is None, reason=f"needs {module}")


EXPECTED_NAMES = {
    "RandomWalk-v0": ("approach", "leave_left", "away"),
    "HungryThirsty-v0": ("consume", "count_norm", "singh_optimal", "food_distance", "water_distance"),
    "MountainCarContinuousShaped-v1": ("approach", "away"),
    "LunarLanderContinuousSparse-v3": ("position", "velocity", "angle", "leg_contact"),
    "HopperShaped-v5": ("forward", "healthy", "ctrl"),
}
ENV_IDS = [
    "RandomWalk-v0",
    "HungryThirsty-v0",
    "MountainCarContinuousShaped-v1",
    pytest.param("LunarLanderContinuousSparse-v3", marks=_requires("Box2D")),
    pytest.param("HopperShaped-v5", marks=_requires("mujoco")),
]


def test_every_env_is_registered():
    assert set(sb3_mrf.envs.ENV_IDS) == set(EXPECTED_NAMES)
    assert all(env_id in gym.registry for env_id in sb3_mrf.envs.ENV_IDS)


def _rollout(env: gym.Env, seed: int, n_steps: int) -> list:
    """Observations, rewards, flags and shaping vectors of ``n_steps`` random steps, resetting as needed."""
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    trajectory = [obs]
    for _ in range(n_steps):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        trajectory += [obs, reward, terminated, truncated, info[SHAPING_INFO_KEY]]
        if terminated or truncated:
            obs, _ = env.reset()
            trajectory.append(obs)
    return trajectory


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_make_emits_named_float32_shaping_every_step(env_id):
    env = gym.make(env_id)
    names = env.get_wrapper_attr(SHAPING_NAMES_ATTR)
    assert names == EXPECTED_NAMES[env_id]
    env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(30):
        _, reward, terminated, truncated, info = env.step(env.action_space.sample())
        shaping = info[SHAPING_INFO_KEY]
        assert isinstance(shaping, np.ndarray) and shaping.dtype == np.float32 and shaping.shape == (len(names),)
        assert np.all(np.isfinite(shaping)) and isinstance(reward, float)
        if terminated or truncated:
            env.reset()
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_same_seed_gives_same_trajectory(env_id):
    first, second = (_rollout(gym.make(env_id), seed=3, n_steps=60) for _ in range(2))
    assert len(first) == len(second)
    for a, b in zip(first, second, strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_passes_gymnasium_and_sb3_env_checkers(env_id):
    # The entry point's env: the env itself for the custom ones, the shaping wrapper around the gymnasium env
    # for the others (gymnasium then warns that it is wrapped, which is expected)
    env = load_env_creator(gym.spec(env_id).entry_point)()
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*different from the unwrapped version.*")
        gym_check_env(env, skip_render_check=True)
    sb3_check_env(gym.make(env_id))


# --- Random Walk (Sec. 4.1, Eq. 10) ---


def test_random_walk_reaches_goal_in_three_steps_from_the_middle():
    env = gym.make("RandomWalk-v0")
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs, [0, 0, 0, 1, 0, 0, 0])
    obs, reward, terminated, truncated, info = env.step(1)
    np.testing.assert_array_equal(obs, [0, 0, 0, 0, 1, 0, 0])
    assert (reward, terminated, truncated) == (-0.1, False, False)
    # s' = 4, S_G = 6, S_L = 0: r1 = -|6 - 4|, r2 = |0 - 4|, r3 = |6 - 4|
    np.testing.assert_array_equal(info[SHAPING_INFO_KEY], [-2.0, 4.0, 2.0])
    env.step(1)
    obs, reward, terminated, truncated, info = env.step(1)
    assert (reward, terminated, truncated) == (100.0, True, False)
    np.testing.assert_array_equal(info[SHAPING_INFO_KEY], [0.0, 6.0, 0.0])


def test_random_walk_left_terminal_ends_with_step_cost():
    env = gym.make("RandomWalk-v0")
    env.reset(seed=0)
    for _ in range(2):
        _, reward, terminated, _, _ = env.step(0)
        assert (reward, terminated) == (-0.1, False)
    obs, reward, terminated, _, info = env.step(0)
    assert (reward, terminated) == (-0.1, True)
    assert obs[0] == 1.0
    np.testing.assert_array_equal(info[SHAPING_INFO_KEY], [-6.0, 0.0, 6.0])


def test_random_walk_truncates_after_ten_steps():
    env = gym.make("RandomWalk-v0")
    env.reset(seed=0)
    for t in range(10):
        _, reward, terminated, truncated, _ = env.step(t % 2)  # left, right, left, ...
        assert reward == -0.1 and not terminated
        assert truncated == (t == 9)


def test_random_walk_chain_length_is_configurable():
    env = RandomWalkEnv(n_states=7)
    obs, _ = env.reset()
    assert obs.shape == (9,) and obs[4] == 1.0
    for _ in range(3):
        env.step(1)
    _, reward, terminated, _, _ = env.step(1)
    assert (reward, terminated) == (100.0, True)
    with pytest.raises(ValueError):
        RandomWalkEnv(n_states=0)


# --- Hungry-Thirsty (Sec. 4.2, Eq. 11) ---


def _place(env: HungryThirstyEnv, pos: tuple[int, int], hungry: bool = True, thirsty: bool = True) -> None:
    env.pos, env.hungry, env.thirsty = pos, hungry, thirsty


def test_hungry_thirsty_walls_block_both_ways_and_leave_the_gaps_open():
    env = HungryThirstyEnv()
    env.reset(seed=0)
    for start, action, end in [
        ((0, 3), UP, (0, 3)),  # horizontal wall between rows 2 and 3 ...
        ((4, 2), DOWN, (4, 2)),
        ((5, 3), UP, (5, 2)),  # ... with its gap in column 5
        ((2, 1), RIGHT, (2, 1)),  # vertical wall between columns 2 and 3 ...
        ((3, 5), LEFT, (3, 5)),
        ((2, 0), RIGHT, (3, 0)),  # ... with its gaps in rows 0 and 4
        ((3, 4), LEFT, (2, 4)),
        ((0, 0), LEFT, (0, 0)),  # the grid's edge
        ((5, 5), DOWN, (5, 5)),
    ]:
        _place(env, start)
        env.step(action)
        assert env.pos == end, (start, action)


def test_hungry_thirsty_eat_needs_water_first_and_rewards_one_step():
    env = HungryThirstyEnv(thirst_prob=0.0)
    env.reset(seed=0)
    assert (env.food, env.water) == ((0, 0), (5, 5))
    far = -np.hypot(5, 5)

    _place(env, (0, 0))  # at the food, but thirsty: eating fails
    _, reward, *_, info = env.step(EAT)
    assert reward == 0.0 and env.hungry
    np.testing.assert_allclose(info[SHAPING_INFO_KEY], [0, 0, -0.05, 0, far], rtol=1e-6)

    _place(env, (5, 5))
    _, reward, *_, info = env.step(DRINK)  # N_drink = 1
    assert reward == 0.0 and not env.thirsty
    np.testing.assert_allclose(info[SHAPING_INFO_KEY], [1, 1, -0.01, far, 0], rtol=1e-6)
    _, _, *_, info = env.step(DRINK)  # N_drink = 2
    np.testing.assert_allclose(info[SHAPING_INFO_KEY], [2, 4, -0.01, far, 0], rtol=1e-6)

    _place(env, (0, 0), thirsty=False)
    obs, reward, *_, info = env.step(EAT)  # N_eat = 1: r1 = 1 * 1, r2 = 1 + 4
    assert reward == 1.0 and not env.hungry
    assert obs[36] == 0.0 and obs[37] == 0.0  # H, T
    np.testing.assert_allclose(info[SHAPING_INFO_KEY], [1, 5, 0.5, 0, far], rtol=1e-6)

    _, reward, *_, info = env.step(RIGHT)  # not-hungry lasts one step only
    assert reward == 0.0 and env.hungry
    np.testing.assert_allclose(info[SHAPING_INFO_KEY], [0, 5, -0.01, -1, -np.hypot(4, 5)], rtol=1e-6)

    _place(env, (0, 0), thirsty=True)
    _, reward, *_, info = env.step(EAT)
    assert reward == 0.0 and info[SHAPING_INFO_KEY][0] == 0.0


def test_hungry_thirsty_not_hungry_and_thirsty_gets_singh_reward():
    env = HungryThirstyEnv(thirst_prob=1.0)
    env.reset(seed=0)
    _place(env, (0, 0), thirsty=False)
    _, reward, *_, info = env.step(EAT)  # eats, then the coin makes it thirsty
    assert reward == 1.0 and env.thirsty
    assert info[SHAPING_INFO_KEY][2] == pytest.approx(1.0)


def test_hungry_thirsty_drinking_step_ends_not_thirsty_then_thirst_returns():
    env = HungryThirstyEnv(thirst_prob=1.0)
    env.reset(seed=0)
    _place(env, (5, 5))
    env.step(DRINK)
    assert not env.thirsty
    env.step(UP)
    assert env.thirsty


def test_hungry_thirsty_observation_and_start():
    env = HungryThirstyEnv()
    obs, _ = env.reset(seed=1)
    x, y = env.pos
    assert obs.shape == (46,) and obs[:36].sum() == 1.0 and obs[y * 6 + x] == 1.0
    assert obs[36] == 1.0 and obs[37] == 1.0  # starts hungry and thirsty
    assert obs[38] == 1.0 and obs[42 + 3] == 1.0  # food top-left, water bottom-right


def test_hungry_thirsty_random_corners_are_distinct_and_observed():
    env = HungryThirstyEnv(random_corners=True)
    seen = set()
    for seed in range(20):
        obs, _ = env.reset(seed=seed)
        assert env.food != env.water
        assert {env.food, env.water} <= {(0, 0), (5, 0), (0, 5), (5, 5)}
        assert obs[38:42].sum() == 1.0 and obs[42:46].sum() == 1.0
        seen.add((env.food, env.water))
    assert len(seen) > 1


def test_hungry_thirsty_without_distance_shaping_is_the_mrf5_list():
    env = HungryThirstyEnv(distance_shaping=False)
    assert env.shaping_names == ("consume", "count_norm", "singh_optimal")
    env.reset(seed=0)
    assert env.step(EAT)[-1][SHAPING_INFO_KEY].shape == (3,)


def test_hungry_thirsty_never_terminates_and_truncates_at_200():
    env = gym.make("HungryThirsty-v0")
    env.reset(seed=0)
    for t in range(200):
        _, _, terminated, truncated, _ = env.step(LEFT)
        assert not terminated and truncated == (t == 199)


# --- Mountain Car (Sec. 4.3) ---


def test_mountain_car_keeps_gymnasium_reward_and_adds_distances():
    env = gym.make("MountainCarContinuousShaped-v1")
    # approach + away = 0 (Eq. 10's r1 + r3): summed shaping, the sac_rs baseline, learns from r_o exactly
    summed = SummedShapingWrapper(gym.make("MountainCarContinuousShaped-v1"))
    reference = gym.make("MountainCarContinuous-v0")
    for e in (env, summed, reference):
        e.reset(seed=5)
    env.action_space.seed(5)
    for _ in range(50):
        action = env.action_space.sample()
        obs, reward, *_, info = env.step(action)
        ref_obs, ref_reward, *_ = reference.step(action)
        np.testing.assert_array_equal(obs, ref_obs)
        assert reward == pytest.approx(ref_reward) and reward == pytest.approx(-0.1 * action[0] ** 2)
        np.testing.assert_allclose(info[SHAPING_INFO_KEY], [-abs(0.45 - obs[0]), abs(0.45 - obs[0])], rtol=1e-6)
        assert summed.step(action)[1] == ref_reward


def test_mountain_car_goal_pays_100_minus_energy():
    env = gym.make("MountainCarContinuousShaped-v1")
    env.reset(seed=0)
    env.unwrapped.state = np.array([0.44, 0.07], dtype=np.float32)
    obs, reward, terminated, _, info = env.step(np.array([1.0], dtype=np.float32))
    assert terminated and obs[0] == pytest.approx(0.51)  # the speed is capped at 0.07
    assert reward == pytest.approx(99.9)
    np.testing.assert_allclose(info[SHAPING_INFO_KEY], [-0.06, 0.06], rtol=1e-5)


# --- Lunar Lander (Sec. 4.3) ---


@_requires("Box2D")
@pytest.mark.parametrize("policy", ["random", "heuristic"])
def test_lunar_lander_sparse_reward_plus_components_is_gymnasium_reward(policy):
    from gymnasium.envs.box2d.lunar_lander import heuristic

    from sb3_mrf.envs.lunar_lander import fuel_cost, potential_terms

    env = gym.make("LunarLanderContinuousSparse-v3")
    reference = gym.make("LunarLanderContinuous-v3")
    terminal_rewards = []
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        ref_obs, _ = reference.reset(seed=seed)
        env.action_space.seed(seed)
        prev_potential = potential_terms(env.unwrapped)
        while True:
            action = env.action_space.sample() if policy == "random" else heuristic(env.unwrapped, obs)
            obs, reward, terminated, truncated, info = env.step(action)
            ref_obs, ref_reward, *_ = reference.step(action)
            np.testing.assert_array_equal(obs, ref_obs)
            shaping = info[SHAPING_INFO_KEY]
            assert info["dense_reward"] == ref_reward
            assert reward + shaping.astype(np.float64).sum() == pytest.approx(ref_reward, abs=1e-4)
            potential = potential_terms(env.unwrapped)
            if terminated:
                assert reward in (-100.0, 100.0) and np.all(shaping == 0.0)
                terminal_rewards.append(reward)
            else:
                assert reward == -fuel_cost(action)
                # In float64 the decomposition is exact up to rounding
                assert reward + (potential - prev_potential).sum() == pytest.approx(ref_reward, abs=1e-9)
            prev_potential = potential
            if terminated or truncated:
                break
    assert len(terminal_rewards) == 3
    if policy == "heuristic":
        assert terminal_rewards == [100.0] * 3  # landed: the +100 branch is covered
    else:
        assert -100.0 in terminal_rewards


@_requires("Box2D")
def test_lunar_lander_fuel_costs():
    from sb3_mrf.envs.lunar_lander import fuel_cost

    assert fuel_cost(np.array([0.0, 0.5])) == 0.0  # both engines off
    assert fuel_cost(np.array([0.01, 0.0])) == pytest.approx(0.3 * 0.505)  # main engine at least half power
    assert fuel_cost(np.array([1.0, -1.0])) == pytest.approx(0.33)
    assert fuel_cost(np.array([2.0, 0.6])) == pytest.approx(0.3 + 0.03 * 0.6)  # actions clipped to [-1, 1]


# --- Hopper (Sec. 4.3) ---


@_requires("mujoco")
def test_hopper_reward_is_hopper_v5_and_components_are_its_terms():
    env = gym.make("HopperShaped-v5")
    reference = gym.make("Hopper-v5")
    env.reset(seed=2)
    reference.reset(seed=2)
    env.action_space.seed(2)
    for _ in range(40):
        action = env.action_space.sample()
        obs, reward, terminated, truncated, info = env.step(action)
        ref_obs, ref_reward, ref_terminated, *_ = reference.step(action)
        np.testing.assert_array_equal(obs, ref_obs)
        assert reward == ref_reward and terminated == ref_terminated
        forward, healthy, ctrl = info[SHAPING_INFO_KEY]
        assert forward == np.float32(info["reward_forward"]) and healthy == np.float32(info["reward_survive"])
        assert ctrl == np.float32(info["reward_ctrl"]) and ctrl <= 0.0
        assert reward == pytest.approx(float(forward) + float(healthy) + float(ctrl), abs=1e-5)
        if terminated or truncated:
            break
