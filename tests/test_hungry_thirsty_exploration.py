"""benchmarks/hungry_thirsty_exploration.py: the check behind the Hungry-Thirsty reading of docs/experiments.md."""

import importlib.util
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from sb3_mrf.envs.hungry_thirsty import DRINK, EAT, UP

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "hungry_thirsty_exploration.py"
_spec = importlib.util.spec_from_file_location("hungry_thirsty_exploration", SCRIPT)
exploration = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(exploration)


def test_optimistic_table_with_singh_reward_finds_a_meal_and_a_pessimistic_one_does_not():
    # Seed 1 first eats at step 14685 (docs/experiments.md); 20k steps leave room for it and for later meals.
    meals, first_meal, _ = exploration.q_learning("singh_optimal", seed=1, n_steps=20_000, q_init=0.0)
    assert meals > 0 and first_meal is not None
    assert exploration.q_learning("singh_optimal", seed=1, n_steps=20_000, q_init=-10.0)[:2] == (0, None)


def test_meal_counter_records_the_steps_at_which_the_agent_eats():
    env = exploration.MealCounter(gym.make("HungryThirsty-v0"))
    env.reset(seed=0)
    for step in range(20):
        if step in (5, 12, 13):  # put the agent at the food, not thirsty, and eat
            env.unwrapped.pos, env.unwrapped.thirsty = env.unwrapped.food, False
            env.step(EAT)
        else:
            env.step(DRINK if env.unwrapped.pos == env.unwrapped.water else UP)
    assert env.meal_steps == [5, 12, 13]
    # the last tenth is steps 18 and 19: no meal there
    assert env.summary() == (3, 5, 0.0)


@pytest.mark.parametrize("learner", exploration.DEEP_LEARNERS)
def test_deep_learners_train_on_the_summed_reward_and_report_meals(learner, monkeypatch):
    # The real learner, which also keeps itself, to read what it trained on from its replay buffer
    algo_name = {"dqn": "DQN", "sac": "MRF"}[learner]
    models = []

    class KeptModel(getattr(exploration, algo_name)):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            models.append(self)

    monkeypatch.setattr(exploration, algo_name, KeptModel)
    n_steps = 1200
    summary = exploration.deep_learning(learner, "singh_optimal", seed=0, n_steps=n_steps)
    (model,) = models
    assert model.batch_size == 128  # mrf.yml's Hungry-Thirsty entry
    rewards = model.replay_buffer.rewards[: model.replay_buffer.pos, 0]
    assert len(rewards) == n_steps
    # r_o is 1 after a meal, else 0; Singh's term adds -0.05 (hungry, thirsty), -0.01 (hungry, not thirsty),
    # 1 or 0.5 (not hungry, thirsty or not). r_o alone would be 0 at every step without a meal.
    assert np.isclose(rewards[:, None], [-0.05, -0.01, 2.0, 1.5]).any(axis=1).all(), np.unique(rewards)
    meal_steps = np.flatnonzero(rewards >= 1)
    late_meals = np.sum(meal_steps >= n_steps - n_steps // 10)
    expected = (len(meal_steps), int(meal_steps[0]) if len(meal_steps) else None, late_meals / (n_steps / 10 / 200))
    assert summary == pytest.approx(expected)
