"""Exploration on HungryThirsty-v0: which learner finds a meal within a budget, on one reward?

A reference point for the benchmark's methods, which never ate in 200k steps (docs/experiments.md, Sec. 4.2).
Every learner here trains on ``r_o`` plus at most one of the env's shaping terms, and the script prints for
each seed the number of meals, the step of the first one and the meals per 200-step episode over the last
tenth of training. Learners:

- ``tabular``: epsilon-greedy (0.1) Q-learning over (cell, hungry, thirsty), its table started at ``--q-init``;
- ``dqn``: SB3's DQN; ``sac``: discrete SAC (MRF with n = 0), both with the nets, batch, learning rate and
  other settings they share from ``mrf.yml``'s Hungry-Thirsty entry.

    python benchmarks/hungry_thirsty_exploration.py --shaping singh_optimal --seeds 0 1
    python benchmarks/hungry_thirsty_exploration.py --shaping singh_optimal --q-init -10  # no optimism
    python benchmarks/hungry_thirsty_exploration.py  # r_o alone
    python benchmarks/hungry_thirsty_exploration.py --learner dqn --shaping singh_optimal --steps 100000
"""

import argparse
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3 import DQN

import sb3_mrf  # noqa: F401  (registers HungryThirsty-v0)
from sb3_mrf import MRF
from sb3_mrf.benchmark.methods import read_zoo_entry
from sb3_mrf.envs.hungry_thirsty import SIZE
from sb3_mrf.wrappers import EmptyShapingWrapper, SummedShapingWrapper
from sb3_mrf.zoo import config_path

ENV_ID = "HungryThirsty-v0"
N_CELLS = SIZE * SIZE
DEEP_LEARNERS = ("dqn", "sac")
# The keys of mrf.yml's entry that DQN and discrete SAC share
SHARED_SETTINGS = ("learning_rate", "buffer_size", "batch_size", "learning_starts", "gamma", "policy_kwargs")


class MealCounter(gym.Wrapper):
    """Count the steps and remember the ones at which the agent ate (``r_o`` is 1 exactly then)."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.n_steps = 0
        self.meal_steps: list[int] = []

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        if reward > 0:
            self.meal_steps.append(self.n_steps)
        self.n_steps += 1
        return obs, reward, terminated, truncated, info

    def summary(self) -> tuple[int, int | None, float]:
        """The number of meals, the step of the first (None if none), the meals per episode over the last tenth."""
        late_start = self.n_steps - self.n_steps // 10
        late_meals = sum(step >= late_start for step in self.meal_steps)
        late_episodes = (self.n_steps - late_start) / self.spec.max_episode_steps
        return len(self.meal_steps), (self.meal_steps[0] if self.meal_steps else None), late_meals / late_episodes


def make_env(shaping: str | None) -> tuple[MealCounter, SummedShapingWrapper]:
    """The env rewarding ``r_o`` (+ the shaping term named ``shaping``), and the meal counter under it."""
    counter = MealCounter(gym.make(ENV_ID))
    weights = [float(name == shaping) for name in counter.unwrapped.shaping_names]
    return counter, SummedShapingWrapper(counter, weights=weights)


def table_index(obs: np.ndarray) -> tuple[int, int, int]:
    """(cell, hungry, thirsty) from the observation; the food and water corners are fixed by default."""
    return int(obs[:N_CELLS].argmax()), int(obs[N_CELLS]), int(obs[N_CELLS + 1])


def q_learning(
    shaping: str | None,
    seed: int,
    n_steps: int,
    q_init: float,
    epsilon: float = 0.1,
    learning_rate: float = 0.1,
    gamma: float = 0.99,
) -> tuple[int, int | None, float]:
    """
    One run of tabular Q-learning on ``r_o`` (+ the shaping term named ``shaping``).

    :return: ``MealCounter.summary()``
    """
    counter, env = make_env(shaping)
    n_actions = env.action_space.n
    rng = np.random.default_rng(seed)
    q_table = np.full((N_CELLS, 2, 2, n_actions), q_init)
    obs, _ = env.reset(seed=seed)
    state = table_index(obs)
    for _ in range(n_steps):
        if rng.random() < epsilon:
            action = int(rng.integers(n_actions))
        else:  # greedy, ties broken at random
            values = q_table[state]
            action = int(rng.choice(np.flatnonzero(values == values.max())))
        obs, reward, _, truncated, _ = env.step(action)
        next_state = table_index(obs)
        q_table[state][action] += learning_rate * (reward + gamma * q_table[next_state].max() - q_table[state][action])
        state = next_state
        if truncated:  # the task never terminates; the time limit is not a terminal state for the update above
            obs, _ = env.reset()
            state = table_index(obs)
    return counter.summary()


def deep_learning(learner: str, shaping: str | None, seed: int, n_steps: int) -> tuple[int, int | None, float]:
    """
    One run of SB3's DQN or of discrete SAC on ``r_o`` (+ the shaping term named ``shaping``).

    :return: ``MealCounter.summary()``
    """
    counter, summed = make_env(shaping)
    env = EmptyShapingWrapper(summed)  # MRF with n = 0 learns on the summed reward alone
    entry = read_zoo_entry(config_path("mrf.yml"), ENV_ID)
    settings = {key: entry[key] for key in SHARED_SETTINGS} | {"seed": seed}
    settings["policy_kwargs"] = eval(settings["policy_kwargs"])  # a string in zoo ymls, which the zoo evals too
    if learner == "dqn":
        model = DQN("MlpPolicy", env, **settings)
    else:
        model = MRF("MlpPolicy", env, original_reward_auxiliary=False, **settings)
    model.learn(n_steps)
    return counter.summary()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--learner", choices=("tabular", *DEEP_LEARNERS), default="tabular")
    parser.add_argument("--shaping", default=None, help="a shaping term of HungryThirsty-v0 to add to r_o")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--steps", type=int, default=200_000)
    parser.add_argument(
        "--q-init", type=float, default=0.0, help="tabular: initial Q value (0 is optimistic for negative rewards)"
    )
    args = parser.parse_args()
    for seed in args.seeds:
        if args.learner == "tabular":
            meals, first_meal, late_rate = q_learning(args.shaping, seed, args.steps, args.q_init)
            learner = f"tabular, Q init {args.q_init:g}"
        else:
            meals, first_meal, late_rate = deep_learning(args.learner, args.shaping, seed, args.steps)
            learner = args.learner
        print(
            f"{learner}, r_o + {args.shaping or 'nothing'}, seed {seed}: {meals} meals, "
            f"first at step {first_meal}, {late_rate:.1f} per episode over the last {args.steps // 10} steps"
        )


if __name__ == "__main__":
    main()
