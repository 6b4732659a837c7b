"""Online reward selection in the spirit of ORSO (Zhang et al. 2024), a baseline of the benchmark: ``--algo orso``.

Zhang et al., "ORSO: Accelerating Reward Design via Online Reward Selection and Policy Optimization", 2024: one
policy per candidate reward, and a bandit that shares the training budget among them by how well each does on the
task's own reward. Here the candidates are the env's shaping terms, each learner is SB3's SAC on ``r_o + f_i`` with
its own replay buffer, and the task reward is ``r_o``.

Not the product: a baseline that ``rl_zoo3 train --algo orso`` runs (``sb3_mrf.zoo`` registers it), configured by
``hyperparams/orso.yml``. It imports nothing of the harness, as a zoo run must not.
"""

import math
from collections import deque
from collections.abc import Sequence
from copy import deepcopy
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from stable_baselines3 import SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.save_util import load_from_zip_file, recursive_getattr, recursive_setattr
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule, TrainFreq, TrainFrequencyUnit
from stable_baselines3.common.utils import should_collect_more_steps
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

from sb3_mrf.mrf.checks import read_shaping_names
from sb3_mrf.wrappers import get_shaping_rewards

# A learner's collect_rollouts is called one step at a time, so that a round can end with any episode
ONE_STEP = TrainFreq(1, TrainFrequencyUnit.STEP)


class UCB1:
    """
    UCB1 (Auer, Cesa-Bianchi and Fischer 2002) over ORSO's learners, on the ``r_o`` returns of their training episodes.

    An arm's value is the mean return of its last ``window`` episodes. Each arm plays one round first, in order; then
    a round goes to the arm with the highest ``value + coef * spread * sqrt(2 ln t / n)``, with ``n`` its rounds, ``t``
    all rounds and ``spread`` the range of every return seen: UCB1 on returns rescaled to [0, 1] by the range seen, as
    returns have no known bounds. Ties go to the arm played least, then to the lower index.

    :param n_arms: The number of learners
    :param coef: The weight of the exploration bonus (UCB1's is 1; 0: greedy)
    :param window: The episodes an arm's value is the mean of, its latest
    """

    def __init__(self, n_arms: int, coef: float = 1.0, window: int = 10):
        self.coef = coef
        self.plays = [0] * n_arms
        self.recent: list[deque[float]] = [deque(maxlen=window) for _ in range(n_arms)]
        self.low, self.high = math.inf, -math.inf

    def update(self, arm: int, returns: Sequence[float]) -> None:
        """One round of ``arm``, with the returns of the episodes it played whole; without any, it is no evidence."""
        if not returns:
            return
        self.plays[arm] += 1
        self.recent[arm].extend(returns)
        self.low, self.high = min(self.low, *returns), max(self.high, *returns)

    def value(self, arm: int) -> float:
        """The mean of ``arm``'s latest returns (NaN before any)."""
        return float(np.mean(self.recent[arm])) if self.recent[arm] else math.nan

    def select(self) -> int:
        """The arm of the next round."""
        if 0 in self.plays:
            return self.plays.index(0)
        t, spread = sum(self.plays), self.high - self.low
        scores = [
            self.value(arm) + self.coef * spread * math.sqrt(2 * math.log(t) / n) for arm, n in enumerate(self.plays)
        ]
        return max(range(len(scores)), key=lambda arm: (scores[arm], -self.plays[arm], -arm))

    def best(self) -> int:
        """The arm rated best now, by value alone (ties: the lower index; before any return: arm 0)."""
        return max(range(len(self.plays)), key=lambda arm: (self.value(arm) if self.recent[arm] else -math.inf, -arm))


class TermReward(VecEnvWrapper):
    """
    The env ORSO's learners share, as the learner of one term sees it: its reward is ``r_o + f_term``.

    :param venv: The shared env, which emits shaping rewards
    :param term: The index of the learner's term in the shaping vector
    """

    def __init__(self, venv: VecEnv, term: int):
        super().__init__(venv)
        self.names = read_shaping_names(venv)
        self.term = term

    def reset(self) -> VecEnvObs:
        return self.venv.reset()

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        terms = [get_shaping_rewards(info, self.names)[self.term] for info in infos]
        return obs, rewards + np.asarray(terms, dtype=rewards.dtype), dones, infos


class _CountedSteps(BaseCallback):
    """
    The callback of a learner's ``collect_rollouts``: each step counted in ORSO's ``num_timesteps`` and handed to
    ORSO's own callbacks (the zoo's ``EvalCallback``, whose model is ORSO), and the ``r_o`` return of each episode
    that ends kept for the bandit.

    :param callback: ORSO's callbacks
    """

    def __init__(self, callback: BaseCallback):
        super().__init__()
        self.callback = callback
        self.episode_returns: list[float] = []

    def _on_step(self) -> bool:
        self.model.num_timesteps += self.locals["env"].num_envs
        for info, done in zip(self.locals["infos"], self.locals["dones"], strict=True):
            if done:
                if "episode" not in info:
                    raise ValueError(
                        "ORSO judges its learners by the episode returns of the env's Monitor, and this env has none: "
                        "give ORSO an unvectorised env (it adds the Monitor) or a VecEnv of Monitor-wrapped envs."
                    )
                self.episode_returns.append(float(info["episode"]["r"]))
        self.callback.update_locals(self.locals)
        return self.callback.on_step()


class ORSO(BaseAlgorithm):
    """
    One SAC learner per shaping term ``i``, each on ``r_o + f_i`` with its own replay buffer, sharing one env and one
    step budget; a bandit (``UCB1``) picks the learner of each round by the ``r_o`` returns of the learners' own
    training episodes, so that no step goes uncounted: ``num_timesteps`` is the sum of the learners' steps.

    A round is at least ``round_steps`` env steps and ends with an episode, so that every judged episode was played by
    one learner from its start (Monitor's return on the env: ``r_o`` where the Monitor sits under the shaping wrappers,
    as in the zoo). Each learner acts, stores and trains on SAC's own schedule in its own steps (``train_freq``,
    ``gradient_steps``, ``learning_starts``: each learner has its own warm-up), with learning-rate schedules following
    the run's progress. ``predict`` acts with the learner rated best now (``UCB1.best``), which is what the zoo's
    ``EvalCallback`` scores every ``eval_freq`` counted steps.

    UCB1 rather than ORSO's own strategies (D3RB, its default, explore-then-commit, EXP3): it needs no horizon, where
    explore-then-commit's exploration length and EXP3's learning rate are set from it, has one constant, and, given the
    returns, is deterministic, so that a seed's run repeats and the rule is testable on hand-built returns.

    Not defined on Discrete actions: the learners are SB3's SAC, which has none. A discrete SAC here is MRF with n = 0,
    whose acting (segments, scheduled behaviour) lives in MRF's own rollout code, and driving that one step at a time is
    not the cheap change it is for SAC: the benchmark's ``orso`` has ``actions="Box"``. Every learner is seeded with
    the run's seed, as each single-term run of that seed is. A saved model keeps every learner's networks, optimisers
    and temperature and the bandit's state; not the replay buffers, nor the learners' own step counts (``rounds``
    records which learner took which steps).

    :param policy: Every learner's policy (SAC's: ``MlpPolicy``, ...)
    :param env: The environment, which emits shaping rewards (``sb3_mrf.wrappers``): one env, not several
    :param learning_rate: Every learner's learning rate, or its schedule of the run's progress remaining
    :param round_steps: A round is at least this many steps, and ends with an episode
    :param ucb_coef: The weight of UCB1's exploration bonus (``UCB1``'s ``coef``)
    :param window: An arm's value is the mean ``r_o`` return of its last ``window`` training episodes
    :param policy_kwargs: Every learner's policy kwargs
    :param tensorboard_log: ORSO's log folder; the learners log nothing of their own
    :param verbose: ORSO's verbosity
    :param seed: The run's seed, and every learner's
    :param device: Where the learners' networks live
    :param _init_setup_model: Build the learners (False: ``load`` builds them once the saved attributes are set)
    :param learner_kwargs: SAC's other arguments, the same for every learner (``buffer_size``, ``train_freq``,
        ``action_noise``, ...); each learner gets its own copy, so an action noise has its own state in each
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = SAC.policy_aliases

    def __init__(
        self,
        policy: str | type[BasePolicy],
        env: GymEnv | str | None,
        learning_rate: float | Schedule = 3e-4,
        round_steps: int = 1000,
        ucb_coef: float = 1.0,
        window: int = 10,
        policy_kwargs: dict[str, Any] | None = None,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: str = "auto",
        _init_setup_model: bool = True,
        **learner_kwargs: Any,
    ):
        super().__init__(
            policy,
            env,
            learning_rate,
            policy_kwargs=policy_kwargs,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=seed,
            supported_action_spaces=(spaces.Box,),
        )
        if learner_kwargs.get("use_sde"):
            raise ValueError(
                "ORSO steps its learners one env step at a time, which would draw gSDE's noise anew at every step: "
                "explore with action_noise (the zoo's noise_type) instead of use_sde."
            )
        if round_steps < 1:
            raise ValueError(f"round_steps must be at least 1, got {round_steps}.")
        self.round_steps = round_steps
        self.learner_kwargs = learner_kwargs
        self.term_names: tuple[str, ...] = () if self.env is None else read_shaping_names(self.env)
        if self.env is not None and not self.term_names:
            raise ValueError(
                f"ORSO selects among SAC learners on r_o + f_i, one per shaping term, and {self.env} emits none: "
                "give the env its terms (sb3_mrf.wrappers.ShapingRewardWrapper, or the zoo entry's env_wrapper)."
            )
        # Set here, not in _setup_model, so that load restores them before it builds the learners
        self.bandit = UCB1(len(self.term_names), ucb_coef, window)
        self.rounds: list[tuple[int, int]] = []  # (learner, num_timesteps at the round's end) per round
        self._since_train = [[0, 0] for _ in self.term_names]  # per learner: steps and episodes since it trained
        self._fresh_episode = True  # the shared env is at an episode's start
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        self.set_random_seed(self.seed)
        self.learners = [self._make_learner(term) for term in range(len(self.term_names))]

    def _make_learner(self, term: int) -> SAC:
        """SAC on ``r_o + f_term`` in the shared env; without an env (``load``'s), as ``SAC.load`` builds one."""
        env = None if self.env is None else TermReward(self.env, term)
        learner = SAC(
            self.policy_class,
            env,
            learning_rate=self.learning_rate,
            policy_kwargs=deepcopy(self.policy_kwargs),
            seed=self.seed,
            device=self.device,
            _init_setup_model=env is not None,
            **deepcopy(self.learner_kwargs),
        )
        if env is None:
            learner.observation_space, learner.action_space = self.observation_space, self.action_space
            learner.n_envs = self.n_envs
            if learner.target_entropy == "auto":  # SAC's own rule, which reads the action space off the env
                learner.target_entropy = -float(np.prod(self.action_space.shape))
            learner._setup_model()
        return learner

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        super().set_env(env, force_reset)
        names = read_shaping_names(self.env)
        if names != tuple(self.term_names):
            raise ValueError(f"The env's shaping terms are {names}, the learners' {tuple(self.term_names)}.")
        for term, learner in enumerate(self.learners):
            learner.set_env(TermReward(self.env, term), force_reset)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "learners"]

    def get_parameters(self) -> dict[str, dict]:
        """Every learner's state dicts as ``learner<k>.<name>``, and its tensors (the temperature) as
        ``learner<k>.variables``."""
        params = {}
        for k, learner in enumerate(self.learners):
            params |= {f"learner{k}.{name}": state for name, state in learner.get_parameters().items()}
            _, variables = learner._get_torch_save_params()
            params[f"learner{k}.variables"] = {name: recursive_getattr(learner, name) for name in variables}
        return params

    def set_parameters(
        self, load_path_or_dict: str | dict[str, dict], exact_match: bool = True, device: str = "auto"
    ) -> None:
        params = load_path_or_dict
        if not isinstance(params, dict):
            _, params, _ = load_from_zip_file(params, device=device, load_data=False)
        for k, learner in enumerate(self.learners):
            prefix = f"learner{k}."
            own = {name[len(prefix) :]: state for name, state in params.items() if name.startswith(prefix)}
            for name, tensor in own.pop("variables", {}).items():
                recursive_setattr(learner, f"{name}.data", tensor.data)
            learner.set_parameters(own, exact_match=exact_match, device=device)

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """The action of the learner the bandit rates best now."""
        return self.learners[self.bandit.best()].predict(observation, state, episode_start, deterministic)

    def learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int | None = 1,
        tb_log_name: str = "ORSO",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> "ORSO":
        """
        Train for ``total_timesteps`` env steps in all, round by round, each round one learner's.

        :param log_interval: Rounds between two dumps of ORSO's logs (None: none)
        """
        if reset_num_timesteps or self._last_obs is None:
            self._fresh_episode = True  # _setup_learn resets the env
        total_timesteps, callback = self._setup_learn(
            total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar
        )
        for learner in self.learners:
            if reset_num_timesteps:
                learner.num_timesteps, learner._episode_num = 0, 0
            # The shared env's observation: a learner's own set-up would reset the env again
            learner._last_obs = self._last_obs
            learner._setup_learn(total_timesteps, reset_num_timesteps=False)
        callback.on_training_start(locals(), globals())
        steps = _CountedSteps(callback)
        steps.init_callback(self)
        while self.num_timesteps < total_timesteps:
            arm = self.bandit.select()
            callback.on_rollout_start()
            returns, keep_training = self._play_round(arm, steps, total_timesteps)
            callback.on_rollout_end()
            self.bandit.update(arm, returns)
            self.rounds.append((arm, self.num_timesteps))
            self.logger.record("orso/learner", arm)
            for k, name in enumerate(self.term_names):
                self.logger.record(f"orso/value_{name}", self.bandit.value(k))
            if log_interval is not None and len(self.rounds) % log_interval == 0:
                self.logger.dump(step=self.num_timesteps)
            if not keep_training:
                break
        callback.on_training_end()
        return self

    def _play_round(self, arm: int, steps: _CountedSteps, total_timesteps: int) -> tuple[list[float], bool]:
        """
        Learner ``arm`` acts and trains until the round has ``round_steps`` steps and an episode ends, or the budget
        does.

        :return: The ``r_o`` returns of the episodes it played from their start, and whether training goes on
        """
        learner = self.learners[arm]
        learner._last_obs = self._last_obs
        steps.episode_returns.clear()
        whole, played, episode_ended, keep_training = self._fresh_episode, 0, False, True
        while self.num_timesteps < total_timesteps:
            rollout = learner.collect_rollouts(
                learner.env,
                steps,
                ONE_STEP,
                learner.replay_buffer,
                learner.action_noise,
                learner.learning_starts,
                log_interval=None,
            )
            if not rollout.continue_training:
                keep_training = False
                break
            played += 1
            episode_ended = rollout.n_episodes > 0
            self._update_current_progress_remaining(self.num_timesteps, self._total_timesteps)
            # The learner's schedules follow the run's progress, not its own share of the steps
            learner._current_progress_remaining = self._current_progress_remaining
            self._train_if_due(arm, rollout.n_episodes)
            if episode_ended and played >= self.round_steps:
                break
        self._last_obs = learner._last_obs
        self._fresh_episode = episode_ended
        returns = steps.episode_returns if whole else steps.episode_returns[1:]
        return list(returns), keep_training

    def _train_if_due(self, arm: int, episodes: int) -> None:
        """One step of learner ``arm`` taken: train it as SAC's ``learn`` would after its ``train_freq``."""
        learner, since = self.learners[arm], self._since_train[arm]
        since[0] += 1
        since[1] += episodes
        if should_collect_more_steps(learner.train_freq, *since):
            return
        if learner.num_timesteps > learner.learning_starts:
            gradient_steps = learner.gradient_steps if learner.gradient_steps >= 0 else since[0]
            if gradient_steps > 0:
                learner.train(batch_size=learner.batch_size, gradient_steps=gradient_steps)
        since[:] = [0, 0]
