import re
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from gymnasium.wrappers import RecordEpisodeStatistics
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_mrf.buffers import ShapingInfoError
from sb3_mrf.wrappers import (
    ORIGINAL_REWARD_INFO_KEY,
    SHAPING_INFO_KEY,
    SHAPING_NAMES_ATTR,
    InfoRewardTermsWrapper,
    PotentialShapingWrapper,
    ShapingRewardWrapper,
    SummedShapingTerm,
    SummedShapingWrapper,
    VectorRewardAdapter,
)


class LineEnv(gym.Env):
    """Walk on a line from x = 0: x' = x + a, reward x', terminated at ``goal``, truncated after ``max_steps``."""

    def __init__(self, goal: float = 10.0, max_steps: int = 100):
        self.observation_space = gym.spaces.Box(-100.0, 100.0, shape=(1,), dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.goal = goal
        self.max_steps = max_steps

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.x, self.t = 0.0, 0
        return np.array([self.x], dtype=np.float32), {}

    def step(self, action):
        a = float(action[0])
        self.x += a
        self.t += 1
        info = {"reward_forward": a, "reward_ctrl": -0.1 * a**2}
        return np.array([self.x], dtype=np.float32), self.x, self.x >= self.goal, self.t >= self.max_steps, info


class FakeMOEnv(LineEnv):
    """LineEnv with the MO-Gymnasium reward vector [x', a, -a^2] and a matching ``reward_space``."""

    def __init__(self, reward_space: bool = True):
        super().__init__()
        if reward_space:
            self.reward_space = gym.spaces.Box(-np.inf, np.inf, shape=(3,), dtype=np.float32)

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        a = float(action[0])
        return obs, np.array([reward, a, -(a**2)], dtype=np.float32), terminated, truncated, info


def step_a(env: gym.Env, a: float):
    return env.step(np.array([a], dtype=np.float32))


def shaping_names(env: gym.Env) -> tuple[str, ...]:
    return env.get_wrapper_attr(SHAPING_NAMES_ATTR)


def test_shaping_fns_see_the_obs_before_and_after_the_step():
    seen = []

    def record(obs, action, next_obs, info):
        seen.append((float(obs[0]), float(action[0]), float(next_obs[0]), info["reward_forward"]))
        return 0.0

    env = ShapingRewardWrapper(LineEnv(), {"record": record})
    env.reset(seed=0)
    step_a(env, 1.0)
    step_a(env, 0.5)
    env.reset()
    step_a(env, -1.0)
    assert seen == [(0.0, 1.0, 1.0, 1.0), (1.0, 0.5, 1.5, 0.5), (0.0, -1.0, -1.0, -1.0)]


def test_shaping_vector_is_float32_of_length_n_and_reward_stays_original():
    env = ShapingRewardWrapper(
        LineEnv(),
        {"progress": lambda o, a, o2, i: o2[0] - o[0], "effort": lambda o, a, o2, i: -float(a[0] ** 2)},
    )
    env.reset(seed=0)
    step_a(env, 1.0)
    _, reward, _, _, info = step_a(env, 0.5)
    assert shaping_names(env) == ("progress", "effort")
    assert info[SHAPING_INFO_KEY].dtype == np.float32
    np.testing.assert_allclose(info[SHAPING_INFO_KEY], [0.5, -0.25])
    assert reward == 1.5


def test_empty_mapping_gives_zero_shaping_components():
    env = ShapingRewardWrapper(LineEnv(), {})
    env.reset(seed=0)
    _, reward, _, _, info = step_a(env, 1.0)
    assert shaping_names(env) == ()
    assert info[SHAPING_INFO_KEY].shape == (0,)
    assert info[SHAPING_INFO_KEY].dtype == np.float32
    assert reward == 1.0


def test_shaping_components_append_to_inner_env_components():
    env = VectorRewardAdapter(FakeMOEnv(), names=["speed", "effort"])
    env = ShapingRewardWrapper(InfoRewardTermsWrapper(env, ["reward_forward"]), {"position": lambda o, a, o2, i: o2[0]})
    env.reset(seed=0)
    step_a(env, 1.0)
    _, reward, _, _, info = step_a(env, 0.5)
    assert shaping_names(env) == ("speed", "effort", "reward_forward", "position")
    np.testing.assert_allclose(info[SHAPING_INFO_KEY], [0.5, -0.25, 0.5, 1.5])
    assert info[SHAPING_INFO_KEY].dtype == np.float32
    assert reward == 1.5


def test_duplicate_shaping_names_raise():
    inner = InfoRewardTermsWrapper(LineEnv(), ["reward_forward"])
    with pytest.raises(ValueError, match="Duplicate shaping component name 'reward_forward'"):
        ShapingRewardWrapper(inner, {"reward_forward": lambda o, a, o2, i: 0.0})
    with pytest.raises(ValueError, match="Duplicate shaping component name 'reward_ctrl'"):
        InfoRewardTermsWrapper(LineEnv(), ["reward_ctrl", "reward_ctrl"])


@pytest.mark.parametrize("name", ["", 3])
def test_shaping_names_must_be_non_empty_strings(name):
    with pytest.raises(ValueError, match=f"names must be non-empty strings, got {name!r}"):
        ShapingRewardWrapper(LineEnv(), {name: lambda o, a, o2, i: 0.0})


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_non_finite_shaping_value_raises_naming_the_component(value):
    env = ShapingRewardWrapper(LineEnv(), {"ok": lambda o, a, o2, i: 0.0, "broken": lambda o, a, o2, i: value})
    env.reset(seed=0)
    with pytest.raises(ValueError, match=rf"component 'broken' gave {value}, expected a finite float: .* clip"):
        step_a(env, 1.0)


def test_non_scalar_shaping_value_raises_naming_the_component():
    env = ShapingRewardWrapper(LineEnv(), {"vector": lambda o, a, o2, i: np.array([1.0, 2.0])})
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"component 'vector' gave .* of shape \(2,\), expected a scalar: .*np\.sum"):
        step_a(env, 1.0)


def test_step_before_reset_raises():
    with pytest.raises(gym.error.ResetNeeded, match="Call reset"):
        step_a(ShapingRewardWrapper(LineEnv(), {}), 1.0)
    with pytest.raises(gym.error.ResetNeeded, match="Call reset"):
        step_a(PotentialShapingWrapper(LineEnv(), potential=lambda obs: 0.0), 1.0)


def test_info_reward_terms_become_shaping_components():
    env = InfoRewardTermsWrapper(LineEnv(), ["reward_ctrl", "reward_forward"])
    env.reset(seed=0)
    _, reward, _, _, info = step_a(env, 0.5)
    assert shaping_names(env) == ("reward_ctrl", "reward_forward")
    np.testing.assert_allclose(info[SHAPING_INFO_KEY], [-0.025, 0.5])
    assert info[SHAPING_INFO_KEY].dtype == np.float32
    assert reward == 0.5


def test_missing_info_key_lists_the_keys_the_info_has():
    env = InfoRewardTermsWrapper(LineEnv(), ["reward_forward", "reward_survive"])
    env.reset(seed=0)
    with pytest.raises(KeyError, match=r"no key\(s\) \['reward_survive'\]; .* \['reward_ctrl', 'reward_forward'\]"):
        step_a(env, 1.0)


def test_empty_info_keys_raise():
    with pytest.raises(ValueError, match=r"keys is empty: .* ShapingRewardWrapper\(env, \{\}\)"):
        InfoRewardTermsWrapper(LineEnv(), [])


def test_hopper_reward_terms_sum_to_the_task_reward():
    pytest.importorskip("mujoco")
    keys = ["reward_forward", "reward_ctrl", "reward_survive"]
    env = InfoRewardTermsWrapper(gym.make("Hopper-v5"), keys)
    env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(5):
        _, reward, _, _, info = env.step(env.action_space.sample())
        assert info[SHAPING_INFO_KEY].sum() == pytest.approx(reward, rel=1e-5)


def test_inner_env_declaring_names_must_emit_the_vector():
    class Declares(gym.Wrapper):
        shaping_names = ("forgotten",)

    env = ShapingRewardWrapper(Declares(LineEnv()), {})
    env.reset(seed=0)
    with pytest.raises(KeyError, match=r"declares shaping components \('forgotten',\) but its step info has no"):
        step_a(env, 1.0)


class WritesShapingEnv(LineEnv):
    """LineEnv whose own step writes two shaping rewards, [x', -|a|], with no ``shaping_names`` attribute."""

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        info[SHAPING_INFO_KEY] = np.array([self.x, -abs(float(action[0]))], dtype=np.float32)
        return obs, reward, terminated, truncated, info


class NamesShapingEnv(WritesShapingEnv):
    """WritesShapingEnv that names its two shaping rewards, as an attribute."""

    def __init__(self):
        super().__init__()
        self.shaping_names = ("position", "effort")


class NamesInInfoEnv(WritesShapingEnv):
    """WritesShapingEnv that puts the names into the step info instead of declaring them."""

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        info[SHAPING_NAMES_ATTR] = ("position", "effort")
        return obs, reward, terminated, truncated, info


APPENDING_WRAPPERS = {
    "callables": lambda env: ShapingRewardWrapper(env, {"speed": lambda o, a, o2, i: float(a[0])}),
    "info_terms": lambda env: InfoRewardTermsWrapper(env, ["reward_forward"]),
}


@pytest.mark.parametrize("wrap", APPENDING_WRAPPERS.values(), ids=APPENDING_WRAPPERS.keys())
def test_wrapping_an_env_that_writes_unnamed_shaping_rewards_raises_instead_of_dropping_them(wrap):
    env = wrap(WritesShapingEnv())
    env.reset(seed=0)
    with pytest.raises(
        ShapingInfoError,
        match=r"writes info\['shaping_rewards'\] but declares no 'shaping_names' attribute.*"
        r"self\.shaping_names = \('a', 'b'\)",
    ):
        step_a(env, 1.0)


@pytest.mark.parametrize("wrap", APPENDING_WRAPPERS.values(), ids=APPENDING_WRAPPERS.keys())
def test_an_inner_env_that_names_its_shaping_rewards_keeps_them_before_the_wrappers(wrap):
    env = wrap(NamesShapingEnv())
    env.reset(seed=0)
    _, _, _, _, info = step_a(env, 0.5)
    assert shaping_names(env)[:2] == ("position", "effort") and len(shaping_names(env)) == 3
    np.testing.assert_allclose(info[SHAPING_INFO_KEY], [0.5, -0.5, 0.5])


def test_shaping_names_written_into_info_are_pointed_to_the_env_attribute():
    env = ShapingRewardWrapper(NamesInInfoEnv(), {})
    env.reset(seed=0)
    with pytest.raises(ShapingInfoError, match=r"info\['shaping_names'\] is not read: the names belong on the env"):
        step_a(env, 1.0)
    with pytest.raises(ValueError, match=r"an env that writes info\['shaping_rewards'\] itself declares their names"):
        SummedShapingWrapper(NamesInInfoEnv())


NOT_REAL_NUMBERS = ["0.1", "high", b"0.1", {"value": 0.1}, None, 1 + 2j, ["0.1"]]


@pytest.mark.parametrize("value", NOT_REAL_NUMBERS, ids=repr)
def test_a_shaping_function_returning_anything_but_a_real_number_raises_naming_it(value):
    env = ShapingRewardWrapper(LineEnv(), {"ok": lambda o, a, o2, i: 0.0, "broken": lambda o, a, o2, i: value})
    env.reset(seed=0)
    with pytest.raises(ShapingInfoError, match=r"^Shaping component 'broken'.* is not a real number"):
        step_a(env, 1.0)


@pytest.mark.parametrize("value", ["0.1", None, {"value": 0.1}], ids=repr)
def test_an_info_reward_term_that_is_not_a_real_number_raises_naming_it(value):
    class WritesTextTerm(LineEnv):
        def step(self, action):
            obs, reward, terminated, truncated, info = super().step(action)
            return obs, reward, terminated, truncated, {**info, "reward_forward": value}

    env = InfoRewardTermsWrapper(WritesTextTerm(), ["reward_ctrl", "reward_forward"])
    env.reset(seed=0)
    with pytest.raises(ShapingInfoError, match=rf"^Shaping component 'reward_forward': {re.escape(repr(value))} \("):
        step_a(env, 1.0)


def test_an_inner_env_writing_text_into_its_shaping_vector_raises_naming_the_entry():
    class WritesText(NamesShapingEnv):
        def step(self, action):
            obs, reward, terminated, truncated, info = super().step(action)
            return obs, reward, terminated, truncated, {**info, SHAPING_INFO_KEY: [0.5, "0.1"]}

    env = ShapingRewardWrapper(WritesText(), {})
    env.reset(seed=0)
    with pytest.raises(
        ShapingInfoError, match=r"^info\['shaping_rewards'\], entry 1 \('effort'\): '0.1' \(a str\) is not a real"
    ):
        step_a(env, 1.0)


@pytest.mark.parametrize("flag", [True, np.bool_(False)], ids=repr)
def test_a_bool_shaping_value_is_refused_with_the_fix_for_a_flag(flag):
    env = ShapingRewardWrapper(LineEnv(), {"contact": lambda o, a, o2, i: flag})
    env.reset(seed=0)
    with pytest.raises(ShapingInfoError, match=r"'contact'.* is not a real number: .*float\(flag\)"):
        step_a(env, 1.0)


@pytest.mark.parametrize("value", [1, 0.5, np.float32(0.5), np.int64(2), np.array(0.5)], ids=repr)
def test_a_shaping_value_of_any_real_numeric_type_is_taken_as_a_float(value):
    env = ShapingRewardWrapper(LineEnv(), {"value": lambda o, a, o2, i: value})
    env.reset(seed=0)
    _, _, _, _, info = step_a(env, 1.0)
    np.testing.assert_array_equal(info[SHAPING_INFO_KEY], np.asarray(value, dtype=np.float32).reshape(1))


def test_shaping_names_reach_through_monitor_and_dummy_vec_env():
    def make_env():
        env = ShapingRewardWrapper(gym.make("Pendulum-v1"), {"upright": lambda o, a, o2, i: o2[0]})
        return Monitor(RecordEpisodeStatistics(env))

    env = make_env()
    assert shaping_names(env) == ("upright",)
    vec_env = DummyVecEnv([make_env, make_env])
    assert vec_env.get_attr(SHAPING_NAMES_ATTR) == [("upright",), ("upright",)]
    next_obs = vec_env.reset()
    next_obs, _, _, infos = vec_env.step(np.zeros((2, 1), dtype=np.float32))
    for obs, info in zip(next_obs, infos, strict=True):
        np.testing.assert_allclose(info[SHAPING_INFO_KEY], [obs[0]], rtol=1e-6)


def test_vector_reward_adapter_splits_original_and_shaping_rewards():
    env = VectorRewardAdapter(FakeMOEnv(), original_index=1)
    env.reset(seed=0)
    _, reward, _, _, info = step_a(env, 0.5)
    assert shaping_names(env) == ("objective_0", "objective_2")
    assert reward == 0.5
    assert isinstance(reward, float)
    np.testing.assert_allclose(info[SHAPING_INFO_KEY], [0.5, -0.25])
    assert info[SHAPING_INFO_KEY].dtype == np.float32


def test_vector_reward_adapter_without_reward_space_needs_names():
    with pytest.raises(ValueError, match=r"no reward_space\. Pass names=\[\.\.\.\] for the entries other than"):
        VectorRewardAdapter(FakeMOEnv(reward_space=False))
    env = VectorRewardAdapter(FakeMOEnv(reward_space=False), names=["speed", "effort"])
    env.reset(seed=0)
    _, reward, _, _, info = step_a(env, 1.0)
    assert reward == 1.0
    np.testing.assert_allclose(info[SHAPING_INFO_KEY], [1.0, -1.0])


def test_vector_reward_adapter_checks_vector_length_and_index():
    with pytest.raises(ValueError, match="reward_space has 3 entries but 1 names plus the original reward make 2"):
        VectorRewardAdapter(FakeMOEnv(), names=["speed"])
    with pytest.raises(ValueError, match="original_index=3 is out of range for a reward vector of length 3"):
        VectorRewardAdapter(FakeMOEnv(), original_index=3)
    env = VectorRewardAdapter(FakeMOEnv(reward_space=False), names=["speed"])
    env.reset(seed=0)
    with pytest.raises(
        ValueError, match=r"reward of shape \(3,\), expected \(2,\): .* shaping components \('speed',\)"
    ):
        step_a(env, 1.0)


def test_summed_shaping_adds_weighted_components_and_keeps_the_original_reward():
    inner = InfoRewardTermsWrapper(LineEnv(), ["reward_forward", "reward_ctrl"])
    env = SummedShapingWrapper(inner, weights=[2.0, 10.0])
    env.reset(seed=0)
    _, reward, _, _, info = step_a(env, 0.5)
    # r_o = x' = 0.5, shaping = 2 * 0.5 + 10 * (-0.025)
    assert reward == pytest.approx(0.5 + 1.0 - 0.25)
    assert info[ORIGINAL_REWARD_INFO_KEY] == 0.5
    np.testing.assert_allclose(info[SHAPING_INFO_KEY], [0.5, -0.025])
    assert shaping_names(env) == ("reward_forward", "reward_ctrl")


def test_summed_shaping_default_weights_are_ones():
    env = SummedShapingWrapper(InfoRewardTermsWrapper(LineEnv(), ["reward_forward", "reward_ctrl"]))
    env.reset(seed=0)
    _, reward, _, _, _ = step_a(env, 0.5)
    assert reward == pytest.approx(0.5 + 0.5 - 0.025)


def test_summed_shaping_needs_one_weight_per_component_and_shaping_rewards():
    inner = InfoRewardTermsWrapper(LineEnv(), ["reward_forward", "reward_ctrl"])
    with pytest.raises(ValueError, match=r"Got 1 weights for 2 shaping components .*: pass one per component"):
        SummedShapingWrapper(inner, weights=[1.0])
    with pytest.raises(ValueError, match="emits no shaping rewards to sum: wrap it in ShapingRewardWrapper"):
        SummedShapingWrapper(LineEnv())


def test_summed_term_appends_the_sum_of_the_inner_terms_and_keeps_the_reward():
    inner = InfoRewardTermsWrapper(LineEnv(), ["reward_forward", "reward_ctrl"])
    env = SummedShapingTerm(inner)
    assert shaping_names(env) == ("reward_forward", "reward_ctrl", "summed")
    env.reset(seed=0)
    for action in (0.5, -0.8):
        _, reward, _, _, info = step_a(env, action)
        forward, ctrl, summed = info[SHAPING_INFO_KEY]
        assert summed == np.float32(forward + ctrl) and ctrl == pytest.approx(-0.1 * action**2)
        assert reward == pytest.approx(float(env.unwrapped.x))  # r_o untouched
    assert shaping_names(SummedShapingTerm(inner, name="all")) == ("reward_forward", "reward_ctrl", "all")


def test_summed_term_alone_replaces_the_inner_terms():
    env = SummedShapingTerm(InfoRewardTermsWrapper(LineEnv(), ["reward_forward", "reward_ctrl"]), keep_terms=False)
    assert shaping_names(env) == ("summed",)
    env.reset(seed=0)
    _, reward, _, _, info = step_a(env, 0.5)
    np.testing.assert_allclose(info[SHAPING_INFO_KEY], [0.5 - 0.025], rtol=1e-6)
    assert info[SHAPING_INFO_KEY].dtype == np.float32 and reward == 0.5


def test_summed_term_needs_terms_to_sum_and_a_new_name():
    with pytest.raises(ValueError, match="emits no shaping rewards to sum: wrap it in ShapingRewardWrapper"):
        SummedShapingTerm(LineEnv())
    inner = InfoRewardTermsWrapper(LineEnv(), ["reward_forward", "reward_ctrl"])
    with pytest.raises(ValueError, match="Duplicate shaping component name 'reward_ctrl'"):
        SummedShapingTerm(inner, name="reward_ctrl")


def test_potential_shaping_zeroes_the_potential_at_termination():
    env = PotentialShapingWrapper(LineEnv(goal=2.0), potential=lambda obs: obs[0], gamma=0.9)
    env.reset(seed=0)
    _, reward, _, _, info = step_a(env, 1.0)
    assert reward == pytest.approx(1.0 + 0.9 * 1.0 - 0.0)
    assert info[ORIGINAL_REWARD_INFO_KEY] == 1.0
    _, reward, terminated, truncated, info = step_a(env, 1.0)
    assert terminated and not truncated
    assert reward == pytest.approx(2.0 + 0.9 * 0.0 - 1.0)
    assert info[ORIGINAL_REWARD_INFO_KEY] == 2.0


def test_potential_shaping_keeps_the_potential_at_truncation():
    env = PotentialShapingWrapper(LineEnv(max_steps=2), potential=lambda obs: obs[0], gamma=0.9)
    env.reset(seed=0)
    step_a(env, 1.0)
    _, reward, terminated, truncated, _ = step_a(env, 1.0)
    assert truncated and not terminated
    assert reward == pytest.approx(2.0 + 0.9 * 2.0 - 1.0)


def test_potential_shaping_keeps_the_inner_shaping_info():
    inner = InfoRewardTermsWrapper(LineEnv(), ["reward_forward"])
    env = PotentialShapingWrapper(inner, potential=lambda obs: obs[0])
    env.reset(seed=0)
    _, _, _, _, info = step_a(env, 0.5)
    np.testing.assert_allclose(info[SHAPING_INFO_KEY], [0.5])
    assert shaping_names(env) == ("reward_forward",)


def test_potential_shaping_rejects_bad_gamma_and_potential():
    with pytest.raises(ValueError, match=r"gamma must be in \[0, 1\], got 1.5"):
        PotentialShapingWrapper(LineEnv(), potential=lambda obs: 0.0, gamma=1.5)
    with pytest.raises(ValueError, match="component 'potential' gave nan, expected a finite float"):
        PotentialShapingWrapper(LineEnv(), potential=lambda obs: np.nan).reset(seed=0)


def upright(obs, action, next_obs, info):
    return next_obs[0]


@pytest.mark.parametrize(
    "wrap",
    [
        lambda env: ShapingRewardWrapper(env, {"upright": upright}),
        lambda env: ShapingRewardWrapper(env, {}),
        lambda env: SummedShapingWrapper(ShapingRewardWrapper(env, {"upright": upright}), weights=[0.1]),
        lambda env: PotentialShapingWrapper(env, potential=lambda obs: obs[0]),
    ],
    ids=["shaping", "no_shaping", "summed", "potential"],
)
@pytest.mark.filterwarnings("ignore:.*different from the unwrapped version")
@pytest.mark.filterwarnings("ignore:.*symmetric and normalized")
def test_env_checkers_pass_on_wrapped_pendulum(wrap):
    sb3_check_env(wrap(gym.make("Pendulum-v1")))
    # Also recreates the env from its spec, which needs the wrappers to record their constructor arguments
    gym_check_env(wrap(gym.make("Pendulum-v1")), skip_render_check=True)


def test_count_novelty_is_beta_over_the_root_of_the_visits_to_the_reached_state():
    from sb3_mrf.shaping_sets import CountNoveltyShaping

    env = CountNoveltyShaping(gym.make("RandomWalk-v0"), beta=2.0)
    assert env.get_wrapper_attr("shaping_names")[-1] == "novelty"
    env.reset(seed=0)
    novelty = [env.step(step_action)[4]["shaping_rewards"][-1] for step_action in (1, 0, 1, 0)]  # 4, 3, 4, 3
    np.testing.assert_allclose(novelty, [2.0, 2.0, 2.0 / np.sqrt(2), 2.0 / np.sqrt(2)], rtol=1e-6)


def test_count_novelty_discretises_box_observations_with_a_bin_size():
    from sb3_mrf.shaping_sets import StateVisitCounts

    counts = StateVisitCounts(beta=1.0, bin_size=0.5)
    rewards = [counts(None, None, np.array([x], dtype=np.float32), {}) for x in (0.1, 0.4, 0.6, -0.1)]
    np.testing.assert_allclose(rewards, [1.0, 1.0 / np.sqrt(2), 1.0, 1.0])


def test_count_novelty_takes_one_bin_width_per_dimension_where_the_scales_differ():
    from sb3_mrf.shaping_sets import CountNoveltyShaping, StateVisitCounts

    counts = StateVisitCounts(beta=1.0, bin_size=[0.1, 0.01])  # Mountain Car: position, velocity
    states = ([0.05, 0.005], [0.09, 0.009], [0.09, 0.011], [0.11, 0.009])  # 2nd: the 1st's cell; 3rd, 4th: new
    rewards = [counts(None, None, np.array(state, dtype=np.float32), {}) for state in states]
    np.testing.assert_allclose(rewards, [1.0, 1.0 / np.sqrt(2), 1.0, 1.0])
    with pytest.raises(ValueError, match=r"bin_size has 3 widths, but the observations have shape \(2,\)"):
        CountNoveltyShaping(gym.make("MountainCarContinuous-v0"), bin_size=[0.1, 0.01, 1.0])


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(beta=0.0), "beta must be positive"),
        (dict(bin_size=-1.0), "bin_size must be positive"),
        (dict(bin_size=[0.1, 0.0]), "bin_size must be positive, one width or one per observation dimension"),
    ],
)
def test_count_novelty_rejects_bad_settings(kwargs, message):
    from sb3_mrf.shaping_sets import StateVisitCounts

    with pytest.raises(ValueError, match=message):
        StateVisitCounts(**kwargs)
