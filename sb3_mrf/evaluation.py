"""Evaluation of every component's policy on ``r_o``, for the shaping report and ``LambdaLoggerCallback``.

Evaluation here only logs and reports, as SB3's ``EvalCallback`` does: nothing it measures changes learning, so
its episodes stay outside ``num_timesteps`` (docs/mrf.md, "What counts as a step").
"""

from collections.abc import Callable

import gymnasium as gym
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.env_util import is_wrapped
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.type_aliases import GymEnv
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecEnvWrapper, VecNormalize


def evaluate_components(model: BaseAlgorithm, eval_env: GymEnv, n_eval_episodes: int = 5) -> dict[str, float]:
    """
    Every component's policy, deterministic, on ``eval_env`` (whose reward is ``r_o``): mean return by name.

    A gym env is put under a ``Monitor`` first, as SB3's ``EvalCallback`` wants it, so that the returns are the
    episodes' own. Where the model learns under ``VecNormalize`` and ``eval_env`` is not one, its observations are
    normalised with the training statistics, as the policies read them (its rewards stay raw).
    """
    eval_env = monitored(eval_env)
    training_normalization = model.get_vec_normalize_env()
    if training_normalization is not None and not isinstance(eval_env, VecNormalize):
        eval_env = normalized_like(training_normalization, eval_env)
    returns = {}
    for component, name in enumerate(model.component_names):
        with model.policy.acting_as(component):
            returns[name], _ = evaluate_policy(model, eval_env, n_eval_episodes=n_eval_episodes)
    return {name: float(value) for name, value in returns.items()}


def normalized_like(training: VecNormalize, env: GymEnv) -> VecNormalize:
    """``env`` under a frozen ``VecNormalize`` that reads the training statistics, its rewards left raw."""
    vec_env = env if isinstance(env, VecEnv) else DummyVecEnv([lambda: env])
    normalized = VecNormalize(vec_env, training=False, norm_obs=training.norm_obs, norm_reward=False)
    normalized.obs_rms, normalized.clip_obs, normalized.epsilon = training.obs_rms, training.clip_obs, training.epsilon
    return normalized


def monitored(env: GymEnv) -> GymEnv:
    """As SB3's ``EvalCallback``: a gym env under a ``Monitor``, whose episode returns no other wrapper alters."""
    if isinstance(env, gym.Env) and not is_wrapped(env, Monitor):
        return Monitor(env)
    return env


def registered_eval_env(
    training_env: VecEnv, seed: int | None, wrapper: Callable[[gym.Env], gym.Env] | None = None
) -> Monitor | None:
    """
    A fresh copy of the training env's registered env, by its spec's id and kwargs only (the spec's recorded
    wrappers include the zoo's ``Monitor`` and ``env_wrapper``), optionally under ``wrapper``, with a
    ``Monitor`` on top. Shaping wrappers leave the reward alone, so its reward is ``r_o``. It is reset once with
    ``seed``, as the zoo seeds its eval env, so that evaluations repeat.

    None when the env is not registered, or when its sub-envs live in other processes (``SubprocVecEnv``): a spec
    records its wrappers' arguments, a ``ShapingRewardWrapper``'s lambdas among them, and a worker that has to send
    back what cannot be pickled dies.
    """
    in_process = training_env
    while isinstance(in_process, VecEnvWrapper):
        in_process = in_process.venv
    if not isinstance(in_process, DummyVecEnv) or in_process.envs[0].spec is None:
        return None
    spec = in_process.envs[0].spec
    env = gym.make(spec.id, **spec.kwargs)
    eval_env = Monitor(wrapper(env) if wrapper else env)
    eval_env.reset(seed=seed)
    return eval_env
