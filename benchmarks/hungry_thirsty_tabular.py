"""Tabular epsilon-greedy Q-learning on HungryThirsty-v0: can exploration find a meal within a budget?

A reference point for the deep methods of the benchmark, which never ate in 200k steps (docs/results.md,
Sec. 4.2). It learns on ``r_o`` plus at most one of the env's shaping terms, with the Q table started at
``--q-init``, and prints for each seed the number of meals, the step of the first one and the meals per
200-step episode over the last tenth of training.

    python benchmarks/hungry_thirsty_tabular.py --shaping singh_optimal --seeds 0 1
    python benchmarks/hungry_thirsty_tabular.py --shaping singh_optimal --q-init -10  # no optimism
    python benchmarks/hungry_thirsty_tabular.py  # r_o alone
"""

import argparse

import gymnasium as gym
import numpy as np

import sb3_mrf  # noqa: F401  (registers HungryThirsty-v0)
from sb3_mrf.envs.hungry_thirsty import SIZE
from sb3_mrf.wrappers import SHAPING_INFO_KEY

N_CELLS = SIZE * SIZE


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
    One run of Q-learning on ``r_o`` (+ the shaping term named ``shaping``).

    :return: the number of meals, the step of the first meal (None if none) and the meals per 200-step
        episode over the last tenth of the steps
    """
    env = gym.make("HungryThirsty-v0")
    shaping_index = env.unwrapped.shaping_names.index(shaping) if shaping else None
    n_actions = env.action_space.n
    rng = np.random.default_rng(seed)
    q_table = np.full((N_CELLS, 2, 2, n_actions), q_init)
    obs, _ = env.reset(seed=seed)
    state = table_index(obs)
    meals, first_meal, late_meals = 0, None, 0
    late_start = n_steps - n_steps // 10
    for step in range(n_steps):
        if rng.random() < epsilon:
            action = int(rng.integers(n_actions))
        else:  # greedy, ties broken at random
            values = q_table[state]
            action = int(rng.choice(np.flatnonzero(values == values.max())))
        obs, meal, _, truncated, info = env.step(action)
        reward = meal + (info[SHAPING_INFO_KEY][shaping_index] if shaping_index is not None else 0.0)
        next_state = table_index(obs)
        q_table[state][action] += learning_rate * (reward + gamma * q_table[next_state].max() - q_table[state][action])
        meals += int(meal)
        late_meals += int(meal) if step >= late_start else 0
        if meal and first_meal is None:
            first_meal = step
        state = next_state
        if truncated:  # the task never terminates; the time limit is not a terminal state for the update above
            obs, _ = env.reset()
            state = table_index(obs)
    late_episodes = (n_steps - late_start) / env.spec.max_episode_steps
    return meals, first_meal, late_meals / late_episodes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shaping", default=None, help="a shaping term of HungryThirsty-v0 to add to r_o")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--steps", type=int, default=200_000)
    parser.add_argument(
        "--q-init", type=float, default=0.0, help="initial Q value (0 is optimistic for negative rewards)"
    )
    args = parser.parse_args()
    for seed in args.seeds:
        meals, first_meal, late_rate = q_learning(args.shaping, seed, args.steps, args.q_init)
        print(
            f"r_o + {args.shaping or 'nothing'}, Q init {args.q_init:g}, seed {seed}: {meals} meals, "
            f"first at step {first_meal}, {late_rate:.1f} per episode over the last {args.steps // 10} steps"
        )


if __name__ == "__main__":
    main()
