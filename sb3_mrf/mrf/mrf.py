import io
import math
import pathlib
import random
from collections import defaultdict
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import get_parameters_by_name, polyak_update
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.her.her_replay_buffer import HerReplayBuffer

from sb3_mrf.buffers import (
    MultiRewardDictReplayBuffer,
    MultiRewardReplayBuffer,
    MultiRewardReplayBufferSamples,
    ShapingInfoError,
)
from sb3_mrf.evaluation import evaluate_components
from sb3_mrf.mrf.checks import (
    DEFAULT_NON_FINITE_FIX,
    NON_FINITE_FIXES,
    NonFiniteTrainingError,
    check_observation_space,
    check_saved_by_mrf,
    read_shaping_names,
)
from sb3_mrf.mrf.distillation import FUSIONS, CategoricalOutputs, Distillation, GaussianOutputs, PolicyOutputs
from sb3_mrf.mrf.policies import (
    CnnPolicy,
    ComponentCritics,
    Features,
    LambdaCalculator,
    MlpPolicy,
    MRFPolicy,
    MultiInputPolicy,
    TargetActor,
    sample_squashed_gaussian,
    squashed_gaussian_log_prob,
)
from sb3_mrf.mrf.report import ShapingReport, shaping_report
from sb3_mrf.mrf.transfer import (
    BehaviourSchedule,
    TransferConfig,
    critic_guidance,
    guidance_diagnostics,
    guided_distillation_loss,
    preferred_auxiliaries,
    self_imitation_loss,
    self_imitation_weight,
    transfer_from_saved_options,
)

SelfMRF = TypeVar("SelfMRF", bound="MRF")


# Discrete target entropy: this fraction of the uniform policy's log |A|. Christodoulou (2019) used 0.98,
# which keeps policies near uniform; a lower target lets them commit (see docs/mrf.md).
DISCRETE_TARGET_ENTROPY_FRACTION = 0.5
# Keyword arguments of SAC's policy that MRF's do not take (its actors have no gSDE): refused with that reason.
SAC_ACTOR_OPTIONS = frozenset({"use_sde", "log_std_init", "use_expln", "clip_mean", "full_std"})
ORIGINAL_AUXILIARY_NAME = "original"
# Self-imitation reads stored Box actions through atanh: a sample that saturated tanh in float32 is clipped to this.
SAVED_ACTION_LIMIT = 1.0 - 1e-3
TARGET_NAME = "target"


class MRF(OffPolicyAlgorithm):
    """
    Multi-Reward Fusion (MRF): one soft actor-critic per shaping reward, and a target policy distilled
    from them with learned confidences lambda.

    Paper: "Multi-Reward Fusion: Learn from Other Policies by Distilling" (withdrawn ICLR 2023 submission).
    Every equation is read as in ``docs/mrf.md``, "The equations, as implemented", which lists the deviations.

    The environment must emit its ``n`` shaping rewards ``f_i`` in ``info["shaping_rewards"]`` and name them in its
    ``shaping_names`` attribute (or be wrapped by ``sb3_mrf.ShapingRewardWrapper``). Auxiliary component ``i`` learns
    SAC on ``r_o + f_i``; the target component ``o`` learns its critic on ``r_o``. How ``pi_o`` learns from the
    auxiliaries is ``transfer`` (``sb3_mrf.TransferConfig``): by default SAC's loss on ``Q_o`` plus a pull towards an
    auxiliary policy where ``Q_o`` rates its action higher, with auxiliary policies acting part of the training
    episodes; ``transfer="paper"`` is the paper's form, Eq. 8 alone. With ``n = 0`` (and no extra auxiliary
    component) MRF is SAC. Box actions use tanh-squashed Gaussian policies as SAC; Discrete actions use categorical
    policies and exact expectations over actions (SAC-Discrete).

    :param policy: the policy model to use (``"MlpPolicy"``, ``"CnnPolicy"`` for images, ``"MultiInputPolicy"`` for
        Dict observations)
    :param env: the environment to learn from (if registered in Gym, can be str)
    :param learning_rate: learning rate of every optimizer; it can be a function of the remaining progress
    :param buffer_size: size of the replay buffer
    :param learning_starts: how many steps to collect transitions for before learning starts
    :param batch_size: minibatch size of each gradient update
    :param tau: the soft update coefficient of the target critics ("Polyak update", between 0 and 1)
    :param gamma: the discount factor
    :param train_freq: update the model every ``train_freq`` steps, or a tuple like ``(5, "step")``
    :param gradient_steps: gradient steps after each rollout; -1 means as many as environment steps
    :param action_noise: action noise added to ``pi_o``'s actions (None by default)
    :param replay_buffer_class: a ``MultiRewardReplayBuffer`` subclass; None picks ``MultiRewardReplayBuffer``
        (``MultiRewardDictReplayBuffer`` for Dict observations)
    :param replay_buffer_kwargs: keyword arguments of the replay buffer
    :param optimize_memory_usage: the memory-efficient replay buffer variant (needs
        ``replay_buffer_kwargs=dict(handle_timeout_termination=False)``, as in SB3)
    :param ent_coef: the temperature of every component: ``"auto"`` (learned, initial value 1),
        ``"auto_0.1"`` (learned, initial value 0.1) or a fixed float. A learned ``alpha_o`` is kept at most the
        largest auxiliary temperature (see ``_cap_target_temperature``)
    :param target_update_interval: update the target critics every ``target_update_interval`` gradient steps
    :param target_entropy: target entropy of every component's temperature; ``"auto"`` is ``-dim(A)`` for Box
        actions and ``0.5 log |A|`` for Discrete ones
    :param use_sde: only False: MRF's policies have no gSDE (SAC's option, refused here with that reason)
    :param reg_coef: weight of the similarity regulariser of Eq. 5 in the lambda calculator's loss;
        0 is the paper's "basic MRF"
    :param kl_coef: weight of Eq. 8's KL term, under ``TransferConfig(objective="bound")`` (the paper's form); 1 is
        the paper's bound, under which the auxiliary policies' pull on ``pi_o`` through the KL cancels against their
        ``log pi_i`` in the bound's second term, so that ``pi_o`` follows ``Q_o`` alone. Above 1, ``pi_o`` distils
        the auxiliary policies that lambda trusts (an option beyond the paper, see the docs)
    :param fusion: ``"q"``, the paper's fusion of raw critic values, or ``"advantage"``, the offset- and
        scale-free fusion of advantages (``docs/mrf.md``, "A known weakness")
    :param transfer: how ``pi_o`` learns from the auxiliary policies: ``"guided"`` (default), ``"paper"``, a
        ``TransferConfig``, or a dict of its fields (``TransferConfig`` documents each; ``docs/mrf.md``, "Transfer")
    :param original_reward_auxiliary: add one auxiliary component with ``f = 0`` (a second learner of ``r_o``,
        paper Sec. 4.2) that ``pi_o`` can polarise onto
    :param critic_diversity_coef: ``eta`` of EDAC's ensemble-diversity term (An et al. 2021) in the critic
        loss; 0 disables it. Use it with ``policy_kwargs=dict(n_critics=K)``, ``K > 2``
    :param stats_window_size: window size of the rollout logging
    :param tensorboard_log: the log location for tensorboard (if None, no logging)
    :param policy_kwargs: arguments of the policy: ``net_arch``, ``n_critics``, ``lambda_net_arch``, ...
    :param verbose: 0 for no output, 1 for info messages, 2 for debug messages
    :param seed: seed of the pseudo random generators
    :param device: device (cpu, cuda, ...) of the networks; "auto" takes the GPU if there is one
    :param _init_setup_model: whether to build the networks at the creation of the instance
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": MlpPolicy,
        "CnnPolicy": CnnPolicy,
        "MultiInputPolicy": MultiInputPolicy,
    }
    policy: MRFPolicy
    actor: TargetActor
    critic: ComponentCritics
    critic_target: ComponentCritics
    lambda_net: LambdaCalculator | None
    replay_buffer: MultiRewardReplayBuffer

    def __init__(
        self,
        policy: str | type[MRFPolicy],
        env: GymEnv | str | None,
        learning_rate: float | Schedule = 3e-4,
        buffer_size: int = 1_000_000,
        learning_starts: int = 100,
        batch_size: int = 256,
        tau: float = 0.005,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        action_noise: ActionNoise | None = None,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = False,
        ent_coef: str | float = "auto",
        target_update_interval: int = 1,
        target_entropy: str | float = "auto",
        use_sde: bool = False,
        reg_coef: float = 1.0,
        kl_coef: float = 1.0,
        fusion: str = "q",
        transfer: str | TransferConfig | dict[str, Any] = "guided",
        original_reward_auxiliary: bool = False,
        critic_diversity_coef: float = 0.0,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ):
        if use_sde:
            raise ValueError(
                "use_sde=True asks for SAC's gSDE exploration, which MRF's policies do not have: remove it (a zoo "
                "entry copied from SAC's too). MRF explores through its entropy (ent_coef, target_entropy), and on Box "
                "actions through action_noise."
            )
        if fusion not in FUSIONS:
            raise ValueError(f"fusion must be one of {FUSIONS}, got {fusion!r}")
        if not (math.isfinite(reg_coef) and reg_coef >= 0):
            raise ValueError(f"reg_coef must be a finite number >= 0 (0 is the paper's basic MRF), got {reg_coef!r}")
        if not (math.isfinite(kl_coef) and kl_coef >= 0):
            raise ValueError(f"kl_coef must be a finite number >= 0 (1 is the paper's Eq. 8), got {kl_coef!r}")
        transfer = TransferConfig.from_argument(transfer)
        if transfer.objective == "sac" and kl_coef != 1.0:
            raise ValueError(
                f"kl_coef={kl_coef!r} weights Eq. 8's KL term, and the default transfer trains pi_o with SAC's loss "
                "(objective='sac'), without Eq. 8: drop kl_coef, or use the paper's form, transfer='paper'."
            )
        # Before SB3's own check, which would suggest a MultiInputPolicy that MRF does not have.
        check_observation_space(getattr(env, "observation_space", None))
        if "n_auxiliary" in (policy_kwargs or {}):
            raise ValueError(
                "policy_kwargs['n_auxiliary'] is set by MRF from the env's shaping rewards: remove it, "
                "and use original_reward_auxiliary=True to add the extra f = 0 component."
            )
        super().__init__(
            policy,
            env,
            learning_rate,
            buffer_size,
            learning_starts,
            batch_size,
            tau,
            gamma,
            train_freq,
            gradient_steps,
            action_noise,
            replay_buffer_class=replay_buffer_class,
            # Copies: MRF writes the component counts into them, and the caller may reuse theirs.
            replay_buffer_kwargs=dict(replay_buffer_kwargs or {}),
            optimize_memory_usage=optimize_memory_usage,
            policy_kwargs=dict(policy_kwargs or {}),
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=seed,
            sde_support=False,
            support_multi_env=True,
        )
        self.ent_coef = ent_coef
        self.target_entropy = target_entropy
        self.target_update_interval = target_update_interval
        self.reg_coef = reg_coef
        self.kl_coef = kl_coef
        self.fusion = fusion
        self.transfer = transfer
        # Built by `_setup_model`; a loaded model keeps the one it was saved with.
        self.behaviour_schedule: BehaviourSchedule | None = None
        self.original_reward_auxiliary = original_reward_auxiliary
        self.critic_diversity_coef = critic_diversity_coef
        self.log_ent_coef: th.Tensor | None = None
        self.ent_coef_optimizer: th.optim.Adam | None = None
        self.shaping_names: tuple[str, ...] | None = read_shaping_names(self.env) if self.env is not None else None
        # Per-component diagnostics of the last `train` call, read by LambdaLoggerCallback and the shaping report, and
        # saved with the model, so that a loaded model reports what it measured.
        self.fusion_stats: dict[str, np.ndarray] = {}
        # Each component's last evaluated return on r_o, by name (LambdaLoggerCallback), for the shaping report.
        self.component_returns: dict[str, float] = {}
        # The global generators' states when saved (see `save`): restored by a load, then dropped.
        self._saved_rng_states: dict[str, Any] | None = None

        if _init_setup_model:
            self._setup_model()

    @property
    def n_auxiliary(self) -> int:
        """``m``: the shaping components, plus the optional extra learner of ``r_o``."""
        assert self.shaping_names is not None
        return len(self.shaping_names) + int(self.original_reward_auxiliary)

    @property
    def auxiliary_names(self) -> tuple[str, ...]:
        """The names of the auxiliary components, in the order of the component axis."""
        assert self.shaping_names is not None
        return self.shaping_names + ((ORIGINAL_AUXILIARY_NAME,) if self.original_reward_auxiliary else ())

    @property
    def component_names(self) -> tuple[str, ...]:
        """Every component's name: the auxiliary ones, then ``"target"``."""
        return (*self.auxiliary_names, TARGET_NAME)

    def _check_shaping_names(self, env: VecEnv) -> None:
        """Take the env's shaping names, or check them against the model's (after a load, on ``set_env``)."""
        env_names = read_shaping_names(env)
        # A loaded model's names come back from the save file as a list.
        if self.shaping_names is not None and env_names != tuple(self.shaping_names):
            raise ShapingInfoError(
                f"The env's shaping rewards {env_names} differ from the model's {tuple(self.shaping_names)}. "
                "Use an env with the same shaping components, in the same order."
            )
        self.shaping_names = env_names

    def _check_setup(self) -> None:
        """Reject what MRF cannot learn from, with the fix, before anything is built."""
        if self.env is not None:
            self._check_shaping_names(self.env)
        elif self.shaping_names is None:
            raise ValueError("MRF needs an env to learn its shaping rewards' names: pass env=...")
        self.shaping_names = tuple(self.shaping_names)
        if not isinstance(self.action_space, spaces.Box | spaces.Discrete):
            raise ValueError(
                f"MRF supports Box and Discrete action spaces, got {self.action_space}. "
                "Map the actions onto one of them with a gymnasium.ActionWrapper."
            )
        gaussian_actor_options = sorted(SAC_ACTOR_OPTIONS & set(self.policy_kwargs))
        if gaussian_actor_options:
            raise ValueError(
                f"policy_kwargs {gaussian_actor_options} are options of SAC's actor (gSDE, its initial log std), "
                "which MRF's policies do not have: remove them. MRF's Box policies are SAC's tanh-squashed Gaussians "
                "with a learned state-dependent log std, without gSDE; its Discrete policies are categorical."
            )
        if isinstance(self.action_space, spaces.Discrete) and self.action_noise is not None:
            raise ValueError(
                "action_noise perturbs Box actions, and this env's actions are Discrete: remove it. Discrete policies "
                "explore through their entropy (ent_coef, target_entropy)."
            )
        if self.critic_diversity_coef > 0 and self.policy_kwargs.get("n_critics", 2) < 2:
            raise ValueError(
                "critic_diversity_coef (EDAC) compares the critics of an ensemble: use policy_kwargs=dict(n_critics=K) "
                "with K >= 2 (EDAC uses K > 2), or set it to 0."
            )
        if isinstance(self.action_space, spaces.Discrete) and self.critic_diversity_coef > 0:
            raise ValueError(
                "critic_diversity_coef (EDAC) needs action gradients, which Discrete actions do not have: set it to 0."
            )
        check_observation_space(self.observation_space)
        if self.replay_buffer_class is not None and issubclass(self.replay_buffer_class, HerReplayBuffer):
            raise ValueError(
                "HerReplayBuffer is not supported by MRF: HER relabels a transition's goal and recomputes its scalar "
                "reward with compute_reward, but not the shaping rewards, which would stay those of the original "
                "goal. Leave replay_buffer_class=None (MultiRewardReplayBuffer, MultiRewardDictReplayBuffer for Dict "
                "observations)."
            )
        if self.replay_buffer_class is not None and not issubclass(self.replay_buffer_class, MultiRewardReplayBuffer):
            raise ValueError(
                f"MRF needs a replay buffer that stores the shaping rewards, got {self.replay_buffer_class.__name__}. "
                "Leave replay_buffer_class=None, or subclass sb3_mrf.MultiRewardReplayBuffer."
            )

    def _setup_model(self) -> None:
        # A model saved before TransferConfig (e3d1702 and earlier) stored its transfer options one by one.
        if not isinstance(self.transfer, TransferConfig):
            self.transfer = transfer_from_saved_options(self.__dict__)
        self._check_setup()
        if self.replay_buffer_class is None:
            dict_observations = isinstance(self.observation_space, spaces.Dict)
            self.replay_buffer_class = MultiRewardDictReplayBuffer if dict_observations else MultiRewardReplayBuffer
        self.replay_buffer_kwargs["n_shaping"] = len(self.shaping_names)
        # The bound is a transfer mechanism: with nothing to transfer (n = 0), MRF stays SAC.
        if self.transfer.episode_return_bound and self.n_auxiliary > 0:
            self.replay_buffer_kwargs["return_discount"] = self.gamma
        self.policy_kwargs["n_auxiliary"] = self.n_auxiliary
        super()._setup_model()
        self._create_aliases()
        n_components = self.policy.n_components

        if self.target_entropy == "auto" and isinstance(self.action_space, spaces.Discrete):
            self.target_entropy = DISCRETE_TARGET_ENTROPY_FRACTION * float(np.log(self.action_space.n))
        elif self.target_entropy == "auto":
            self.target_entropy = -float(np.prod(self.action_space.shape))
        else:
            self.target_entropy = float(self.target_entropy)

        # One temperature per component, as in SB3's SAC: the log is learned, see
        # https://github.com/rail-berkeley/softlearning/issues/37
        if isinstance(self.ent_coef, str) and self.ent_coef.startswith("auto"):
            init_value = float(self.ent_coef.split("_")[1]) if "_" in self.ent_coef else 1.0
            if init_value <= 0.0:
                raise ValueError(f"The initial value of ent_coef must be positive, got {self.ent_coef!r}")
            self.log_ent_coef = th.full((n_components,), np.log(init_value), device=self.device).requires_grad_(True)
            self.ent_coef_optimizer = th.optim.Adam([self.log_ent_coef], lr=self.lr_schedule(1))
        else:
            self.ent_coef_tensor = th.full((n_components,), float(self.ent_coef), device=self.device)

        # With no auxiliary policy there is nothing to schedule: pi_o acts alone, as under "target".
        if self.transfer.scheduled and self.n_auxiliary > 0 and self.behaviour_schedule is None:
            # Seeded from the global generator, which `set_random_seed` has seeded with `seed`.
            self.behaviour_schedule = BehaviourSchedule(
                self.n_envs, self.n_auxiliary, self.transfer, discount=self.gamma, seed=int(np.random.randint(2**31))
            )
        self._restore_saved_rng_states()

    def _restore_saved_rng_states(self) -> None:
        """After a load's reseeding (``_setup_model``), continue the random streams where ``save`` left them."""
        states, self._saved_rng_states = self._saved_rng_states, None
        if states is None or states["seed"] != self.seed:  # a load with a new seed asks for that seed's streams
            return
        random.setstate(states["python"])
        np.random.set_state(states["numpy"])
        th.random.set_rng_state(states["torch"])
        if states["cuda"] is not None and th.cuda.is_available():
            th.cuda.set_rng_state_all(states["cuda"])

    def save(
        self,
        path: str | pathlib.Path | io.BufferedIOBase,
        exclude: list[str] | None = None,
        include: list[str] | None = None,
    ) -> None:
        """
        SB3's ``save``, plus the states of the global random generators (python, numpy, torch), which a load would
        otherwise reseed with ``seed``: so that save, load (same seed) and ``learn(reset_num_timesteps=False)`` on the
        same env draw what an uninterrupted run draws (docs/mrf.md, "Save, load and continue").
        """
        self._saved_rng_states = {
            "seed": self.seed,
            "python": random.getstate(),
            "numpy": np.random.get_state(),
            "torch": th.random.get_rng_state(),
            "cuda": th.cuda.get_rng_state_all() if th.cuda.is_available() else None,
        }
        try:
            super().save(path, exclude, include)
        finally:
            self._saved_rng_states = None

    @classmethod
    def load(cls, path: str | pathlib.Path | io.BufferedIOBase, *args: Any, **kwargs: Any) -> "MRF":
        """
        SB3's ``load``. A model saved before ``TransferConfig`` (e3d1702 and earlier) stored an ``EvaluatedGuide``,
        a class that measurement retired: it is not unpickled, and its options map onto a ``TransferConfig``
        (``transfer_from_saved_options``).
        """
        check_saved_by_mrf(path)
        kwargs["custom_objects"] = {"evaluated_guide": None, **(kwargs.get("custom_objects") or {})}
        return super().load(path, *args, **kwargs)

    def _create_aliases(self) -> None:
        self.distillation = Distillation(self.policy, self.fusion, self.kl_coef)
        self.actor = self.policy.target_actor
        self.critic = self.policy.critic
        self.critic_target = self.policy.critic_target
        self.lambda_net = self.policy.lambda_net
        self.batch_norm_stats = get_parameters_by_name(self.critic, ["running_"])
        self.batch_norm_stats_target = get_parameters_by_name(self.critic_target, ["running_"])

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        self._check_shaping_names(self._wrap_env(env, verbose=0))  # before the model takes the env
        super().set_env(env, force_reset)

    def load_replay_buffer(self, path: str | pathlib.Path | io.BufferedIOBase, truncate_last_traj: bool = True) -> None:
        super().load_replay_buffer(path, truncate_last_traj)
        n_stored = getattr(self.replay_buffer, "n_shaping", None)
        if n_stored != len(self.shaping_names):
            raise ShapingInfoError(
                f"The loaded replay buffer stores {n_stored} shaping rewards per transition, but the model has "
                f"{len(self.shaping_names)} ({self.shaping_names}). Load a buffer saved by a model with the same "
                "shaping components."
            )

    def _setup_learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ) -> tuple[int, BaseCallback]:
        env_resets = reset_num_timesteps or self._last_obs is None  # SB3's condition for resetting the env
        result = super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)
        episode_returns = getattr(self.replay_buffer, "episode_returns", None)
        if env_resets and episode_returns is not None:
            episode_returns.start_episodes()  # the running episodes will not end: their returns stay unknown
        if self._vec_normalize_env is not None and self._vec_normalize_env.norm_reward:
            self.replay_buffer.normalize_components_with(
                self._vec_normalize_env, self.shaping_names, reset_num_timesteps
            )
        if self.behaviour_schedule is not None and (
            reset_num_timesteps or self.behaviour_schedule.n_envs != self.n_envs
        ):
            # The env was reset (or replaced): every sub-env starts a new segment.
            self.behaviour_schedule.start_segments(self.n_envs)
        return result

    def _sample_action(
        self, learning_starts: int, action_noise: ActionNoise | None = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        """SB3's exploration, with the scheduled component acting in each sub-env under scheduled behaviour."""
        schedule = self.behaviour_schedule
        if schedule is None or self.num_timesteps < learning_starts:
            return super()._sample_action(learning_starts, action_noise, n_envs)
        starting = schedule.segment_starts()
        if len(starting) > 0:
            obs_tensor, _ = self.policy.obs_to_tensor(self._last_obs)
            ratings = self.rate_component_actions(self.policy.features(obs_tensor))  # [C, n_envs]
            schedule.choose(starting, ratings[:, starting].cpu().numpy(), self._current_progress_remaining)
        acting = th.as_tensor(schedule.acting, device=self.device)
        at_mode = th.as_tensor(schedule.acting_at_mode(self.transfer.auxiliary_at_mode), device=self.device)
        with self.policy.acting_as(acting, at_mode):
            return super()._sample_action(learning_starts, action_noise, n_envs)

    def _store_transition(
        self,
        replay_buffer: ReplayBuffer,
        buffer_action: np.ndarray,
        new_obs: np.ndarray | dict[str, np.ndarray],
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)
        schedule = self.behaviour_schedule
        if schedule is None:
            return
        schedule.observe_episode_ends(dones)  # before `learning_starts` too: the first choice needs to know
        # `num_timesteps` has already counted this step: the schedule acted if it had reached `learning_starts` before.
        if self.num_timesteps - self.n_envs >= self.learning_starts:
            truncated = np.array([info.get("TimeLimit.truncated", False) for info in infos])
            succeeded = np.flatnonzero(dones & ~truncated & (reward > 0))  # the goal: a terminal step that pays
            shaping_rewards = replay_buffer.latest_shaping_rewards()  # as the buffer read and checked them
            schedule.record_step(reward, dones, succeeded, self.num_timesteps, shaping_rewards)

    def dump_logs(self) -> None:
        if self.behaviour_schedule is not None:
            for name, share in zip(self.component_names, self.behaviour_schedule.pop_recent_shares(), strict=True):
                self.logger.record(f"rollout/acting_share/{name}", float(share))
        super().dump_logs()

    def _ent_coefs(self) -> th.Tensor:
        """The temperatures ``alpha_c`` ``[C]``, detached from their optimizer."""
        if self.log_ent_coef is not None:
            return th.exp(self.log_ent_coef.detach())
        return self.ent_coef_tensor

    def _component_rewards(self, data: MultiRewardReplayBufferSamples) -> th.Tensor:
        """``r_c = r_o + f_c`` for every component (``f = 0`` for the extra auxiliary and the target): ``[C, B]``."""
        batch_size = data.rewards.shape[0]
        no_shaping = data.rewards.new_zeros(batch_size, self.policy.n_components - data.shaping_rewards.shape[1])
        return (data.rewards + th.cat([data.shaping_rewards, no_shaping], dim=1)).T

    def _soft_state_values(
        self, features: Features, critic: ComponentCritics, ent_coef: th.Tensor
    ) -> tuple[th.Tensor, th.Tensor, PolicyOutputs]:
        """
        Every component's soft value under its own policy, ``E_{a ~ pi_c} [min_k Q_c(s, a) - alpha_c log pi_c(a|s)]``.

        Box: one reparameterised sample per state. Discrete: the exact expectation over actions.
        It is the bootstrap of Eq. 6 (with the target critics) and minus the loss of Eq. 7 (with the critics).

        :return: the soft values ``[C, B]``, ``E log pi_c(a|s)`` ``[C, B]`` and the policies' outputs
        """
        if self.policy.discrete:
            log_probs = self.policy.actor(features.actor)  # [C, B, n_actions]
            probs = log_probs.exp()
            q_values = critic.min_q(features.critic)  # [C, B, n_actions]
            soft_values = (probs * (q_values - ent_coef.view(-1, 1, 1) * log_probs)).sum(dim=-1)  # [C, B]
            return soft_values, (probs * log_probs).sum(dim=-1), CategoricalOutputs(log_probs)
        mean, log_std = self.policy.actor(features.actor)  # [C, B, A]
        actions, pre_tanh, log_prob = sample_squashed_gaussian(mean, log_std)  # [C, B, A], [C, B, A], [C, B]
        soft_values = critic.min_q(features.critic, actions) - ent_coef.unsqueeze(1) * log_prob  # [C, B]
        return soft_values, log_prob, GaussianOutputs(mean, log_std, actions[-1], pre_tanh[-1])

    def _critic_loss(
        self, data: MultiRewardReplayBufferSamples, features: th.Tensor, next_features: Features, ent_coef: th.Tensor
    ) -> tuple[th.Tensor, th.Tensor | None]:
        """
        Eq. 6 for every component and ensemble member, in one batched pass, plus EDAC's diversity term.

        ``y_c = r_c + gamma (1 - d) (min_k Qbar_{c,k}(s', a') - alpha_c log pi_c(a'|s'))``, ``a' ~ pi_c(.|s')``;
        ``d`` is termination only (time-limit truncations bootstrap, as in SB3).

        With ``TransferConfig.episode_return_bound``, the target component's ``y_o`` is at least the stored
        episode's return from that step, where it is known (``_episode_return_bound``).

        :param features: the critics' features of the observations ``[B, F_q]``
        :param next_features: the next observations' features, the critics' part from the target critics
        :return: the critic loss, and what to log: the diversity term when it is on, and the share of states whose
            target the episode return raised when that bound is on
        """
        n_comp, n_crit = self.policy.n_components, self.policy.n_critics
        with th.no_grad():
            next_soft_values = self._soft_state_values(next_features, self.critic_target, ent_coef)[0]  # [C, B]
            target_q = self._component_rewards(data) + (1 - data.dones.T) * self.gamma * next_soft_values  # [C, B]
            logged: dict[str, th.Tensor] = {}
            if data.episode_returns is not None:
                target_q[-1], logged["return_bound_fraction"] = self._episode_return_bound(
                    target_q[-1], data.episode_returns
                )

        actions = data.actions  # [B, A] (Discrete: the action index [B, 1])
        if self.policy.discrete:
            all_q = self.critic(features)  # [C, K, B, n_actions]
            index = actions.long().expand(n_comp, n_crit, *actions.shape)  # [C, K, B, 1]
            current_q = all_q.gather(-1, index).squeeze(-1)  # [C, K, B]
        else:
            if self.critic_diversity_coef > 0:
                # One leaf per member, so that each member's action gradient can be taken.
                actions = actions.expand(n_comp, n_crit, *actions.shape).clone().requires_grad_(True)  # [C, K, B, A]
            current_q = self.critic(features, actions)  # [C, K, B]
        # SB3's 0.5 * sum over critics of the MSE, summed over components too.
        critic_loss = 0.5 * (current_q - target_q.unsqueeze(1)).pow(2).mean(dim=2).sum()
        if self.critic_diversity_coef == 0:
            return critic_loss, logged
        logged["critic_diversity"] = diversity = self._ensemble_diversity(current_q, actions)
        return critic_loss + self.critic_diversity_coef * diversity, logged

    @staticmethod
    def _episode_return_bound(target_q: th.Tensor, episode_returns: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """
        ``max(y_o, G)`` where the episode return ``G`` is known, ``y_o`` elsewhere, and the share of states it raised
        (beyond the paper: the lower bound of self-imitation learning, Oh et al. 2018).

        ``G``, the discounted return on ``r_o`` that the stored episode collected from ``(s, a)`` on to its terminal
        state, is what one policy did get from there: a lower bound of the optimal value, if not of ``pi_o``'s.
        SAC's bootstrap moves a goal's value back one step per target update, so on Mountain Car, whose goal
        episodes last a few hundred steps, ``Q_o`` took most of 20k steps to value what an auxiliary policy reached
        by 8k; with the bound, every step of a goal episode is valued by its return as soon as the episode ends.

        :param target_q: ``y_o`` ``[B]``
        :param episode_returns: ``G`` ``[B]``, NaN where the episode did not end at a terminal state (yet)
        :return: the bounded target ``[B]`` and the share of states where ``G > y_o`` ``[]``
        """
        raised = episode_returns > target_q  # [B], False where G is NaN
        return th.where(raised, episode_returns, target_q), raised.float().mean()

    @staticmethod
    def _ensemble_diversity(q_values: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """
        EDAC's ensemble-diversity term (An et al. 2021, paper Sec. 4.3): the mean pairwise cosine similarity
        of the members' action gradients, summed over components.

        :param q_values: ``[C, K, B]``
        :param actions: the per-member action leaf they were computed from ``[C, K, B, A]``
        """
        n_crit = q_values.shape[1]
        grads = th.autograd.grad(q_values.sum(), actions, create_graph=True)[0]  # [C, K, B, A]
        grads = grads / (grads.norm(dim=-1, keepdim=True) + 1e-10)
        grads = grads.transpose(1, 2)  # [C, B, K, A]
        similarity = grads @ grads.transpose(-1, -2)  # [C, B, K, K]
        off_diagonal = similarity.sum(dim=(-1, -2)) - similarity.diagonal(dim1=-2, dim2=-1).sum(dim=-1)  # [C, B]
        return off_diagonal.mean(dim=1).sum() / (n_crit - 1)

    def _auxiliary_policy_loss(self, soft_values: th.Tensor) -> th.Tensor:
        """
        Eq. 7 (bracket read as in SAC): ``sum_i E_s E_{a ~ pi_i} [alpha_i log pi_i(a|s) - min_k Q_i(s, a)]``.

        The target policy takes this loss too, SAC's on ``Q_o``, where nothing else trains it: with no auxiliary
        component (``n = 0``, MRF is then SAC) and under ``TransferConfig(objective="sac")``.

        :param soft_values: every component's soft value under its own policy ``[C, B]``
        """
        pi_o_is_sac = self.transfer.objective == "sac" or self.n_auxiliary == 0
        sac_components = slice(0, self.policy.n_components if pi_o_is_sac else self.n_auxiliary)
        return -soft_values[sac_components].mean(dim=1).sum()

    def _distils_at(self, update: int) -> bool:
        """
        Whether gradient step ``update`` computes Eq. 8 and Eq. 5: at every step under the paper's objective; under
        ``objective="sac"`` every ``diagnostic_interval`` steps, for lambda's diagnostics and the shaping report.
        """
        if self.n_auxiliary == 0:
            return False
        return self.transfer.objective == "bound" or update % self.transfer.diagnostic_interval == 0

    def _transfer_losses(
        self,
        data: MultiRewardReplayBufferSamples,
        outputs: PolicyOutputs,
        ratings: th.Tensor,
        diagnostics: dict[str, th.Tensor],
    ) -> dict[str, th.Tensor]:
        """
        The transfer's losses on ``pi_o``, by name: the critic-guided pull (``guided_distillation_loss``) and
        self-imitation (``self_imitation_loss``), each where its ``TransferConfig`` coefficient is above 0 and there
        is an auxiliary; their diagnostics are added to ``diagnostics``.

        :param ratings: ``Q_o(s, a_c)`` at every component's mode (``rate_component_actions``) ``[C, B]``
        """
        transfer_losses: dict[str, th.Tensor] = {}
        if self.n_auxiliary == 0:
            return transfer_losses
        if self.transfer.guided_pull:
            guidance = critic_guidance(ratings, self.transfer.guide_coef)
            diagnostics.update(guidance_diagnostics(guidance, self.n_auxiliary))
            kl_to_aux = self.distillation.kl_to_auxiliaries(outputs)
            transfer_losses["guidance_loss"] = guided_distillation_loss(kl_to_aux, guidance)
        if self.transfer.self_imitates and data.episode_returns is not None:
            weight = self_imitation_weight(data.episode_returns, ratings[-1], self.transfer.self_imitation_coef)
            diagnostics["self_imitation_fraction"] = (weight > 0).float().mean()
            log_likelihood = self._target_log_likelihood(outputs, data.actions)
            transfer_losses["self_imitation_loss"] = self_imitation_loss(log_likelihood, weight)
        return transfer_losses

    def _target_log_likelihood(self, outputs: PolicyOutputs, actions: th.Tensor) -> th.Tensor:
        """
        ``log pi_o(a|s)`` of stored actions ``[B]``, differentiable in ``pi_o``. Box: the actions are clipped inside
        ``(-1, 1)`` first, where a sample saturated tanh in float32 (``SAVED_ACTION_LIMIT``).
        """
        if self.policy.discrete:
            return outputs.log_probs[-1].gather(-1, actions.long()).squeeze(-1)
        pre_tanh = th.atanh(actions.clamp(-SAVED_ACTION_LIMIT, SAVED_ACTION_LIMIT))
        return squashed_gaussian_log_prob(pre_tanh, outputs.mean[-1], outputs.log_std[-1])

    def rate_component_actions(
        self, features: Features, outputs: PolicyOutputs | None = None, critic: ComponentCritics | None = None
    ) -> th.Tensor:
        """
        The target critic's rating of every component's policy at each state, ``Q_o(s, a_c)`` at ``pi_c``'s mode:
        the guide's and the schedule's measure of worth on ``r_o``.

        Discrete too is rated at the mode, not at ``E_{a ~ pi_c} Q_o(s, a)``, the first design (docs/mrf.md,
        "Transfer"): the expectation counts ``pi_o``'s own exploration against it, so that an auxiliary policy with
        the same best action but less spread was "preferred" on every state (Random Walk, with ``pi_o`` at 99.8).

        :param features: the states' features, the critics' part from ``critic``'s extractor (``MRFPolicy.features``)
        :param outputs: the policies' outputs at ``features``, when already computed
        :param critic: the critics to rate with (default: ``self.critic``; the bootstrap uses the target critics)
        :return: ``[C, B]``, auxiliaries first and ``pi_o`` last, detached
        """
        critic = self.critic if critic is None else critic
        with th.no_grad():
            if self.policy.discrete:
                log_probs = self.policy.actor(features.actor) if outputs is None else outputs.log_probs  # [C, B, n]
                q_target = critic.min_q(features.critic)[-1]  # [B, n]
                return q_target.gather(-1, log_probs.argmax(dim=-1).T).T  # [C, B]
            mean = self.policy.actor(features.actor)[0] if outputs is None else outputs.mean  # [C, B, A]
            return critic.target_min_q_at(features.critic, th.tanh(mean))  # [C, B]

    def _temperature_loss(self, expected_log_prob: th.Tensor) -> th.Tensor:
        """
        Eq. 9 read as SAC's rule for every component: ``-alpha_c (log pi_c(a|s) + H_target)``, ``a ~ pi_c``.

        :param expected_log_prob: ``log pi_c(a|s)`` of each component's own samples (Discrete: its exact
            expectation, minus the entropy) ``[C, B]``
        """
        assert self.log_ent_coef is not None
        # Detached, so the policies are not moved by this loss (rail-berkeley/softlearning#60).
        return -(self.log_ent_coef.unsqueeze(1) * (expected_log_prob.detach() + self.target_entropy)).mean(1).sum()

    def _cap_target_temperature(self) -> None:
        """
        Keep ``alpha_o`` at most the largest auxiliary temperature, after each step of Eq. 9 (a deviation).

        Eq. 9 raises ``alpha_o`` while ``pi_o``'s entropy is below its target. Under Eq. 8, though, confident
        auxiliary policies that disagree fix ``pi_o``'s entropy through the KL and mixture terms whatever
        ``alpha_o`` is, so the rule can raise ``alpha_o`` without bound. The target critic's entropy bonus then
        outgrows ``r_o``: on Random Walk, ``alpha_o`` reached 30 in 5k steps (the auxiliaries' 2.4-4.0), and
        ``Q_o`` came to prefer wandering over the goal. The auxiliaries are plain SAC, so their temperatures
        are a scale that the rule does keep in check.
        """
        assert self.log_ent_coef is not None
        if self.n_auxiliary > 0:
            with th.no_grad():
                self.log_ent_coef[-1].clamp_(max=self.log_ent_coef[:-1].max())

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        """
        Algorithm 1's gradient steps: 1. the critics (Eq. 6), 2. the auxiliary policies (Eq. 7), 3. the lambda
        calculator (Eq. 5 on Eq. 8), 4. the target policy (Eq. 8), 5. the temperatures (Eq. 9), 6. the target critics;
        then one step beyond the paper, the transfer's critic-guided pull (``TransferConfig.guide_coef``).

        Where the default (``transfer="guided"``) departs from the paper:

        - step 4 is not Eq. 8: ``pi_o`` takes SAC's own loss on ``Q_o`` (in step 2's sum) plus the guided pull, and
          Eq. 8 and Eq. 5 run every ``diagnostic_interval`` steps on detached outputs, so that step 3 trains the
          lambda calculator for the diagnostics and the shaping report alone (``TransferConfig.objective``);
        - step 1's target for ``Q_o`` is raised to the stored episode's return where known (``episode_return_bound``);
        - auxiliary policies act part of the episodes (``_sample_action``), so the replay holds what they reach.

        Deviations in every form, which avoid doing work twice or keep ``alpha_o`` bounded:

        - steps 3 and 4 are one simultaneous update from one evaluation of the loss, and step 2 shares its
          backward pass: their parameters are disjoint, so each still gets exactly its own gradient;
        - the temperatures (step 5) use the log-probabilities of the policy step's samples, and ``alpha_o``
          is then capped (``_cap_target_temperature``).

        Nothing here plays an episode: every environment step is the rollout's, counted in ``num_timesteps``.
        """
        self.policy.set_training_mode(True)
        optimizers = [self.policy.actor.optimizer, self.critic.optimizer]
        if self.lambda_net is not None:
            optimizers.append(self.lambda_net.optimizer)
        if self.ent_coef_optimizer is not None:
            optimizers.append(self.ent_coef_optimizer)
        self._update_learning_rate(optimizers)

        losses: dict[str, list[float]] = defaultdict(list)
        diagnostics: dict[str, list[np.ndarray]] = defaultdict(list)
        for gradient_step in range(gradient_steps):
            data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
            ent_coef = self._ent_coefs()  # [C]
            features = self.policy.features(data.observations)
            with th.no_grad():
                next_features = self.policy.features(data.next_observations, critic=self.critic_target)

            # 1. Critics of every component, and the critics' features extractor.
            critic_loss, critic_logged = self._critic_loss(data, features.critic, next_features, ent_coef)
            self._check_finite("critic", critic_loss, data, gradient_step)
            self.critic.optimizer.zero_grad()
            critic_loss.backward()
            self.critic.optimizer.step()
            losses["critic_loss"].append(critic_loss.item())
            for key, value in critic_logged.items():
                losses[key].append(value.item())

            # 2-4. Auxiliary policies (and their features extractor), lambda calculator and target policy; the
            # critics are constants, their features too (the critic loss's backward has spent their graph).
            features = features._replace(critic=features.critic.detach())
            self.critic.requires_grad_(False)
            with self.critic.frozen_at(features.critic):
                soft_values, expected_log_prob, outputs = self._soft_state_values(features, self.critic, ent_coef)
                # 2. Eq. 7 (and, under objective="sac" or n = 0, SAC's own loss for pi_o on Q_o).
                policy_loss = self._auxiliary_policy_loss(soft_values)
                losses["actor_loss"].append(policy_loss.item())
                step_diagnostics: dict[str, th.Tensor] = {}
                update = self._n_updates + gradient_step
                distils = self._distils_at(update)
                if distils:
                    # 3-4. Eq. 8 for pi_o and Eq. 5 for the lambda calculator. Under objective="sac" they read
                    # detached policy outputs, so that they step the lambda calculator and move no policy.
                    paper_objective = self.transfer.objective == "bound"
                    distilled = outputs if paper_objective else type(outputs)(*(t.detach() for t in outputs))
                    bound, regulariser, step_diagnostics = self.distillation.terms(features, distilled, ent_coef)
                    policy_loss = policy_loss + bound + self.reg_coef * regulariser
                    losses["distillation_loss"].append(bound.item())
                    losses["similarity_loss"].append(regulariser.item())
                # Transfer (beyond the paper): the critic-guided pull and self-imitation, both judged by Q_o.
                on_diagnostic_step = self.n_auxiliary > 0 and update % self.transfer.diagnostic_interval == 0
                transfers = self.n_auxiliary > 0 and (self.transfer.guided_pull or self.transfer.self_imitates)
                if transfers or on_diagnostic_step:
                    ratings = self.rate_component_actions(features, outputs)  # [C, B]
                    transfer_losses = self._transfer_losses(data, outputs, ratings, step_diagnostics)
                    for name, loss in transfer_losses.items():
                        policy_loss = policy_loss + loss
                        losses[name].append(loss.item())
                    # The report's preference share, which the guide measures where it pulls.
                    if "preferred" not in step_diagnostics:
                        step_diagnostics["preferred"] = preferred_auxiliaries(ratings).float().mean(dim=1)
                for key, value in step_diagnostics.items():
                    diagnostics[key].append(value.cpu().numpy())
            self._check_finite("policy", policy_loss, data, gradient_step)
            self.policy.actor.optimizer.zero_grad()
            if self.lambda_net is not None:
                self.lambda_net.optimizer.zero_grad()
            policy_loss.backward()
            self.policy.actor.optimizer.step()
            # Under objective="sac" the lambda calculator has a loss on diagnostic steps only.
            if self.lambda_net is not None and distils:
                self.lambda_net.optimizer.step()
            self.critic.requires_grad_(True)

            # 5. Temperatures.
            if self.ent_coef_optimizer is not None:
                ent_coef_loss = self._temperature_loss(expected_log_prob)
                self._check_finite("temperature", ent_coef_loss, data, gradient_step)
                self.ent_coef_optimizer.zero_grad()
                ent_coef_loss.backward()
                self.ent_coef_optimizer.step()
                self._cap_target_temperature()
                losses["ent_coef_loss"].append(ent_coef_loss.item())

            # 6. Target critics.
            if gradient_step % self.target_update_interval == 0:
                polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
                # BatchNorm's running statistics are copied, as in SB3's SAC.
                polyak_update(self.batch_norm_stats, self.batch_norm_stats_target, 1.0)

        self._n_updates += gradient_steps
        ent_coefs = self._ent_coefs().cpu().numpy()
        # Merged: under objective="sac", lambda's diagnostics stay those of the last diagnostic step.
        self.fusion_stats = {
            **self.fusion_stats,
            **{key: np.mean(values, axis=0) for key, values in diagnostics.items()},
        }
        self.fusion_stats["ent_coef"] = ent_coefs
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/ent_coef", float(ent_coefs[-1]))
        for key, values in losses.items():
            self.logger.record(f"train/{key}", np.mean(values))
        if "pivot_guarded_fraction" in self.fusion_stats:
            self.logger.record("train/pivot_guarded_fraction", float(self.fusion_stats["pivot_guarded_fraction"]))

    def _check_finite(
        self, loss_name: str, loss: th.Tensor, data: MultiRewardReplayBufferSamples, gradient_step: int
    ) -> None:
        """
        Stop before an optimizer step spreads a NaN or inf in ``loss`` to every weight: one ``isfinite`` per loss,
        and ``_diagnose_non_finite`` only when it fails. The advantage scale is checked with the policy loss.

        :raises NonFiniteTrainingError: naming the component, the quantity and the gradient step
        """
        checked = loss.detach()
        if loss_name == "policy" and self.fusion == "advantage" and self.n_auxiliary > 0:
            checked = checked + self.policy.advantage_scale.sum()
        if th.isfinite(checked).item():
            return
        step = self._n_updates + gradient_step
        quantity, component = self._diagnose_non_finite(data)
        where = f"the {quantity} of component '{component}'" if quantity else f"the {loss_name} loss itself"
        fix = NON_FINITE_FIXES.get(quantity, DEFAULT_NON_FINITE_FIX)
        raise NonFiniteTrainingError(
            f"Non-finite training at gradient step {step}: {where} is NaN or infinite (the {loss_name} loss is "
            f"{loss.item()}). Likely fix: {fix}. See docs/mrf.md, 'No silent failure'."
        )

    def _diagnose_non_finite(self, data: MultiRewardReplayBufferSamples) -> tuple[str, str]:
        """
        The first quantity, in the order one feeds the next, that is non-finite on ``data``, and the first component
        where it is: ``("", "")`` when all are finite (then the loss itself overflowed).
        """
        with th.no_grad():
            features = self.policy.features(data.observations)
            next_features = self.policy.features(data.next_observations, critic=self.critic_target)
            ent_coef = self._ent_coefs()  # [C]
            outputs = self._soft_state_values(features, self.critic, ent_coef)[2]
            # Box [C, K, B] and the pre-tanh means [C, B, A]; Discrete [C, K, B, n] and the log-probabilities [C, B, n]
            if self.policy.discrete:
                critic_values, policy_outputs = self.critic(features.critic), outputs.log_probs
            else:
                critic_values, policy_outputs = self.critic(features.critic, data.actions), outputs.mean
            quantities = {
                "reward r_o + f_c": self._component_rewards(data),  # [C, B]
                "temperature alpha_c": ent_coef,  # [C]
                "critic value Q_c(s, a)": critic_values,
                "target critic value": self._soft_state_values(next_features, self.critic_target, ent_coef)[0],
                "policy output": policy_outputs,
            }
            scale = self.policy.advantage_scale  # [C], all NaN until first measured
            if self.fusion == "advantage" and not th.isnan(scale).all():
                quantities["advantage scale"] = scale
            if self.n_auxiliary > 0:
                quantities["lambda"] = self.distillation.fusion_at_mode(features.critic, outputs)[1]  # [m, B]
        for quantity, values in quantities.items():
            finite = th.isfinite(values).reshape(values.shape[0], -1).all(dim=1)  # [C] (lambda: [m])
            if not finite.all():
                return quantity, self.component_names[int((~finite).nonzero()[0])]
        return "", ""

    def lambda_weights(self, observation: np.ndarray) -> np.ndarray:
        """
        The confidences ``lambda_i`` at the target policy's mode, as used in Eq. 8's KL term
        (Discrete: weighted by ``pi_o(a|s)``).

        :param observation: one observation or a batch of them
        :return: ``[batch, m]``, each row non-negative and summing to 1 (``[batch, 0]`` when ``m = 0``)
        """
        self.policy.set_training_mode(False)  # as `predict`: BatchNorm and Dropout of the extractors in eval mode
        obs_tensor, _ = self.policy.obs_to_tensor(observation)
        with th.no_grad():
            actor_features, critic_features = self.policy.features(obs_tensor)
            if self.n_auxiliary == 0:
                return np.zeros((critic_features.shape[0], 0), dtype=np.float32)
            if self.policy.discrete:
                outputs: PolicyOutputs = CategoricalOutputs(self.policy.actor(actor_features))
            else:
                mean, log_std = self.policy.actor(actor_features)  # [C, B, A]
                # Lambda at the mode reads no sample of pi_o: its mode stands in for one.
                outputs = GaussianOutputs(mean, log_std, th.tanh(mean[-1]), mean[-1])
            confidences = self.distillation.fusion_at_mode(critic_features, outputs)[1]  # [m, B]
        return confidences.T.cpu().numpy()

    def shaping_report(self, eval_env: GymEnv | None = None, n_eval_episodes: int = 5) -> ShapingReport:
        """
        What each shaping term did for ``pi_o``, one row per auxiliary component, with a verdict (``helpful``,
        ``unused`` or ``adverse``; the thresholds are in ``docs/mrf.md``, "The shaping report"). ``print`` it for a
        table.

        :param eval_env: an env whose reward is ``r_o``, to evaluate every policy on now; None takes the returns
            of the last evaluation by ``LambdaLoggerCallback`` (NaN where there was none)
        :param n_eval_episodes: episodes per policy, with ``eval_env``
        """
        if eval_env is not None:
            self.component_returns = evaluate_components(self, eval_env, n_eval_episodes)
        return shaping_report(self, self.component_returns)

    def learn(
        self: SelfMRF,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "MRF",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfMRF:
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )

    def _excluded_save_params(self) -> list[str]:
        return [
            *super()._excluded_save_params(),
            "actor",
            "critic",
            "critic_target",
            "lambda_net",
            "distillation",
            "batch_norm_stats",
            "batch_norm_stats_target",
        ]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts = ["policy", "actor.optimizer", "critic.optimizer"]
        if self.lambda_net is not None:
            state_dicts.append("lambda_net.optimizer")
        if self.ent_coef_optimizer is not None:
            state_dicts.append("ent_coef_optimizer")
            return state_dicts, ["log_ent_coef"]
        return state_dicts, ["ent_coef_tensor"]
