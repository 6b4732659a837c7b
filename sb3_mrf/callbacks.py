"""Callbacks that log what MRF's fusion does: lambda, gradient similarity, temperatures and returns."""

from collections import deque
from collections.abc import Callable

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import is_wrapped
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.type_aliases import GymEnv
from stable_baselines3.common.vec_env import VecEnv

from sb3_mrf.buffers import shaping_rewards_from_infos
from sb3_mrf.mrf.report import evaluate_components


def registered_eval_env(
    training_env: VecEnv, seed: int | None, wrapper: Callable[[gym.Env], gym.Env] | None = None
) -> Monitor | None:
    """
    A fresh copy of the training env's registered env, by its spec's id and kwargs only (the spec's recorded
    wrappers include the zoo's ``Monitor`` and ``env_wrapper``), optionally under ``wrapper``, with a
    ``Monitor`` on top; None when the env is not registered. Shaping wrappers leave the reward alone, so its
    reward is ``r_o``. It is reset once with ``seed``, as the zoo seeds its eval env, so that evaluations repeat.
    """
    spec = training_env.get_attr("spec")[0]
    if spec is None:
        return None
    env = gym.make(spec.id, **spec.kwargs)
    eval_env = Monitor(wrapper(env) if wrapper else env)
    eval_env.reset(seed=seed)
    return eval_env


class LambdaLoggerCallback(BaseCallback):
    """
    Record MRF's per-component diagnostics through SB3's logger (stdout, CSV and TensorBoard alike).

    Keys, one per component name:

    - ``train/lambda/<aux>``: mean confidence lambda_i at pi_o's mode over the last ``train`` call (Eq. 2)
    - ``train/similarity/<aux>``: mean cosine similarity of dQ_i/da and dQ_o/da (Eq. 5, the paper's Fig. 4-6)
    - ``train/ent_coef/<component>``: each temperature alpha_c
    - ``rollout/ep_rew/<aux>``: the episode return of r_o + f_i along pi_o's episodes, and
      ``rollout/ep_shaping/<aux>``: the return of f_i alone (the r_o return is SB3's ``rollout/ep_rew_mean``)
    - with ``eval_env``: ``eval/mean_reward/<component>``, every policy's own deterministic return on the
      eval env's reward r_o, so that a gap between the best auxiliary policy and the distilled pi_o shows
    - ``train/guided_fraction`` and ``train/guide_share/<aux>`` (``transfer="guided"``), and
      ``rollout/acting_share/<component>`` (``behaviour="scheduled"``, logged by MRF itself)

    At the end of training it prints the shaping report (``MRF.shaping_report``), evaluating every policy once
    more on ``eval_env`` or, without one, on a fresh copy of the training env's registered env.

    :param eval_env: an env with the same spaces whose reward is ``r_o`` (None: no periodic per-policy evaluation)
    :param eval_freq: evaluate every ``eval_freq`` calls of ``env.step``
    :param n_eval_episodes: episodes per policy and evaluation
    :param report: print the shaping report at the end of training
    :param verbose: verbosity
    """

    def __init__(
        self,
        eval_env: GymEnv | None = None,
        eval_freq: int = 10_000,
        n_eval_episodes: int = 5,
        report: bool = True,
        verbose: int = 0,
    ):
        super().__init__(verbose)
        self.eval_env = eval_env
        self.eval_freq = eval_freq
        self.n_eval_episodes = n_eval_episodes
        self.report = report
        self.last_evaluation: dict[str, float] = {}
        self._last_evaluation_step: int | None = None
        self._reported = False

    def _init_callback(self) -> None:
        # As SB3's EvalCallback: episode returns are read off a Monitor, so that no wrapper alters them.
        if isinstance(self.eval_env, gym.Env) and not is_wrapped(self.eval_env, Monitor):
            self.eval_env = Monitor(self.eval_env)
        self._running_shaping = np.zeros((self.training_env.num_envs, len(self.model.shaping_names)))
        self._episode_shaping: deque[np.ndarray] = deque(maxlen=self.model._stats_window_size)
        self._episode_returns: deque[float] = deque(maxlen=self.model._stats_window_size)
        self._reported = False

    def _on_rollout_start(self) -> None:
        # `train` runs between rollouts, so its latest diagnostics are fresh here.
        stats = self.model.fusion_stats
        for key in ("lambda", "similarity"):
            for name, value in zip(self.model.auxiliary_names, stats.get(key, ()), strict=False):
                self.logger.record(f"train/{key}/{name}", float(value))
        for name, value in zip(self.model.component_names, stats.get("ent_coef", ()), strict=False):
            self.logger.record(f"train/ent_coef/{name}", float(value))
        if "guided_fraction" in stats:
            self.logger.record("train/guided_fraction", float(stats["guided_fraction"]))
            for name, value in zip(self.model.auxiliary_names, stats["guide_share"], strict=True):
                self.logger.record(f"train/guide_share/{name}", float(value))

    def _on_step(self) -> bool:
        infos, dones = self.locals["infos"], self.locals["dones"]
        # The callback sees a step before the replay buffer does: read it with the buffer's checks.
        self._running_shaping += shaping_rewards_from_infos(infos, len(self.model.shaping_names))
        for env_idx in np.flatnonzero(dones):
            episode = infos[env_idx].get("episode")
            if episode is not None:
                self._episode_shaping.append(self._running_shaping[env_idx].copy())
                self._episode_returns.append(float(episode["r"]))
            self._running_shaping[env_idx] = 0.0
        # Only when an episode ended: the window changes then, and SB3 dumps its logs at episode ends.
        if np.any(dones) and len(self._episode_returns) > 0:
            shaping = np.mean(self._episode_shaping, axis=0)
            for name, shaping_return in zip(self.model.shaping_names, shaping, strict=True):
                self.logger.record(f"rollout/ep_shaping/{name}", float(shaping_return))
                self.logger.record(f"rollout/ep_rew/{name}", float(np.mean(self._episode_returns) + shaping_return))
        if self.eval_env is not None and self.n_calls % self.eval_freq == 0:
            self.evaluate_components()
        return True

    def evaluate_components(self) -> dict[str, float]:
        """Every component's policy, deterministic, on ``eval_env``: mean return per component name."""
        assert self.eval_env is not None, "evaluate_components needs an eval_env"
        self.last_evaluation = evaluate_components(self.model, self.eval_env, self.n_eval_episodes)
        self.model.component_returns = dict(self.last_evaluation)
        for name, mean_return in self.last_evaluation.items():
            self.logger.record(f"eval/mean_reward/{name}", mean_return)
        self._last_evaluation_step = self.num_timesteps
        return self.last_evaluation

    def _on_training_end(self) -> None:
        # Once per learn(): the zoo calls on_training_end a second time, to close its progress bar.
        if not self.report or self._reported or self.model.n_auxiliary == 0:
            return
        self._reported = True
        if self._last_evaluation_step != self.num_timesteps:
            # A registered copy for the report only: setting it as eval_env would start periodic evaluations
            # in a later learn() call.
            eval_env = (
                self.eval_env if self.eval_env is not None else registered_eval_env(self.training_env, self.model.seed)
            )
            if eval_env is not None:
                self.model.component_returns = evaluate_components(self.model, eval_env, self.n_eval_episodes)
        print(self.model.shaping_report())
