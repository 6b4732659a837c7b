"""Callbacks that log what MRF's fusion does: lambda, gradient similarity, temperatures and returns.

``BenchmarkDiagnosticsCallback`` and ``DenseReturnCallback`` are the recorders that the benchmark's zoo runs
(``python -m sb3_mrf.benchmark``) name in ``--hyperparams``: they write npz files, as the zoo's ``EvalCallback``
writes ``evaluations.npz``.
"""

import os
from collections import deque

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.type_aliases import GymEnv

from sb3_mrf.buffers import shaping_rewards_from_infos
from sb3_mrf.evaluation import evaluate_components, monitored, registered_eval_env
from sb3_mrf.mrf.report import REPORT_COLUMNS
from sb3_mrf.wrappers import SummedShapingWrapper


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
    - ``train/guided_fraction`` and ``train/guide_share/<aux>`` (where ``TransferConfig.guide_coef > 0``), and
      ``rollout/acting_share/<component>`` (under ``TransferConfig(behaviour="scheduled")``, logged by MRF itself)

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
        if self.eval_env is not None:
            self.eval_env = monitored(self.eval_env)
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
        # n_calls counts this step too: the earlier ones are what the error of a missing key reports
        self._running_shaping += shaping_rewards_from_infos(infos, len(self.model.shaping_names), self.n_calls - 1)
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


class BenchmarkDiagnosticsCallback(LambdaLoggerCallback):
    """
    ``LambdaLoggerCallback`` with its own ``r_o`` eval env, writing what it logs to ``log_path`` (npz).

    The zoo builds callbacks from yml kwargs, which cannot hold an env: this callback makes its eval env
    from the training env's spec, without the yml's wrappers, so its reward is the registered env's,
    ``r_o``, and seeds it with the model's seed, as the zoo seeds its own eval env. Saved arrays:
    ``train_timesteps``, ``lambda`` ``[T, n_aux]``, ``similarity`` ``[T, n_aux]``, ``eval_timesteps``,
    ``eval_returns`` ``[E, n_components]``, the names, and the final shaping report's columns as
    ``report_<column>`` ``[n_aux]`` with ``report_target_return`` and ``report_target_first_goal``, ``pi_o``'s
    (``MRF.shaping_report``).

    :param log_path: the npz file to write at the end of training
    :param record_freq: record lambda and similarity every ``record_freq`` steps
    :param eval_freq: evaluate every component every ``eval_freq`` steps
    :param n_eval_episodes: episodes per component and evaluation
    """

    def __init__(
        self, log_path: str, record_freq: int = 50, eval_freq: int = 1000, n_eval_episodes: int = 2, verbose: int = 0
    ):
        super().__init__(eval_env=None, eval_freq=eval_freq, n_eval_episodes=n_eval_episodes, verbose=verbose)
        self.log_path = log_path
        self.record_freq = record_freq
        self._train_rows: list[tuple[int, list[float], list[float]]] = []
        self._eval_rows: list[tuple[int, list[float]]] = []
        self._last_record = -record_freq
        self._saved = False

    def _init_callback(self) -> None:
        self.eval_env = registered_eval_env(self.training_env, self.model.seed)
        super()._init_callback()

    def _on_rollout_start(self) -> None:
        super()._on_rollout_start()
        stats = self.model.fusion_stats
        if "lambda" in stats and self.num_timesteps - self._last_record >= self.record_freq:
            self._last_record = self.num_timesteps
            similarity = stats.get("similarity", np.full(len(stats["lambda"]), np.nan))
            self._train_rows.append(
                (self.num_timesteps, [float(v) for v in stats["lambda"]], [float(v) for v in similarity])
            )

    def evaluate_components(self) -> dict[str, float]:
        result = super().evaluate_components()
        self._eval_rows.append((self.num_timesteps, [result[name] for name in self.model.component_names]))
        return result

    def _on_training_end(self) -> None:
        # The zoo calls on_training_end once more after learn() (to close its progress bar)
        if self._saved:
            return
        self._saved = True
        self.evaluate_components()
        n_aux, n_rows = len(self.model.auxiliary_names), len(self._train_rows)
        shaping_report = self.model.shaping_report()
        report = {
            f"report_{name}": np.array([getattr(row, name) for row in shaping_report.rows]) for name in REPORT_COLUMNS
        }
        os.makedirs(os.path.dirname(self.log_path) or ".", exist_ok=True)
        np.savez(
            self.log_path,
            train_timesteps=np.array([row[0] for row in self._train_rows], dtype=np.int64),
            lambda_=np.array([row[1] for row in self._train_rows], dtype=np.float64).reshape(n_rows, n_aux),
            similarity=np.array([row[2] for row in self._train_rows], dtype=np.float64).reshape(n_rows, n_aux),
            auxiliary_names=np.array(self.model.auxiliary_names, dtype=str),
            eval_timesteps=np.array([row[0] for row in self._eval_rows], dtype=np.int64),
            eval_returns=np.array([row[1] for row in self._eval_rows], dtype=np.float64),
            component_names=np.array(self.model.component_names, dtype=str),
            report_target_return=np.float64(shaping_report.target_return),
            report_target_first_goal=np.float64(shaping_report.target_first_goal),
            **report,
        )
        super()._on_training_end()


class DenseReturnCallback(BaseCallback):
    """
    Evaluate the acting policy on ``r_o + sum_i f_i`` as well, into ``log_path`` (npz).

    For Lunar Lander (sparse), whose four shaping terms sum with ``r_o`` to gymnasium's own reward, this is
    the return that published LunarLanderContinuous numbers use. The eval env is the registered env (by the
    training env's id and kwargs) under ``SummedShapingWrapper``, with the ``Monitor`` on top, so that it
    records the summed reward, seeded with the model's seed. Saved arrays: ``timesteps`` ``[E]``, ``results``
    ``[E, episodes]``.

    :param log_path: the npz file, rewritten after every evaluation
    :param eval_freq: evaluate every ``eval_freq`` calls of ``env.step``
    :param n_eval_episodes: episodes per evaluation (deterministic)
    """

    def __init__(self, log_path: str, eval_freq: int = 10_000, n_eval_episodes: int = 5, verbose: int = 0):
        super().__init__(verbose)
        self.log_path = log_path
        self.eval_freq = eval_freq
        self.n_eval_episodes = n_eval_episodes
        self._timesteps: list[int] = []
        self._results: list[list[float]] = []

    def _init_callback(self) -> None:
        self.eval_env = registered_eval_env(self.training_env, self.model.seed, SummedShapingWrapper)

    def _on_step(self) -> bool:
        if self.n_calls % self.eval_freq == 0:
            self.evaluate()
        return True

    def evaluate(self) -> None:
        """One evaluation, appended to ``log_path``."""
        returns, _ = evaluate_policy(
            self.model, self.eval_env, n_eval_episodes=self.n_eval_episodes, return_episode_rewards=True
        )
        self._timesteps.append(self.num_timesteps)
        self._results.append([float(r) for r in returns])
        self.logger.record("eval/dense_mean_reward", float(np.mean(returns)))
        os.makedirs(os.path.dirname(self.log_path) or ".", exist_ok=True)
        np.savez(self.log_path, timesteps=np.array(self._timesteps), results=np.array(self._results))
