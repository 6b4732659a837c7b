"""The vector-reward replay buffer: SB3's ``ReplayBuffer`` plus the shaping rewards of every transition."""

import warnings
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import DictReplayBuffer, ReplayBuffer
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.vec_env import VecNormalize

from sb3_mrf.wrappers import SHAPING_INFO_KEY, ShapingInfoError, real_array


class MultiRewardReplayBufferSamples(NamedTuple):
    """
    SB3's ``ReplayBufferSamples`` fields, plus the shaping rewards ``[batch, n]`` and, when the buffer records them,
    the episode returns on ``r_o`` ``[batch]`` (NaN where not known; see ``EpisodeReturns``).
    """

    observations: th.Tensor
    actions: th.Tensor
    next_observations: th.Tensor
    dones: th.Tensor
    rewards: th.Tensor
    shaping_rewards: th.Tensor
    discounts: th.Tensor | None = None
    episode_returns: th.Tensor | None = None


def shaping_rewards_from_infos(infos: list[dict[str, Any]], n_shaping: int, n_earlier_steps: int = 0) -> np.ndarray:
    """
    Read ``info["shaping_rewards"]`` of every sub-env into an ``[n_envs, n]`` float32 array.

    :param n_earlier_steps: How many earlier steps of these envs had their shaping rewards (0: none, or not known),
        for the error of a step that lacks them
    :raises ShapingInfoError: on a missing key, an entry that is not a real number, a wrong length, or a non-finite
        value, naming the fix
    """
    rows = []
    for env_idx, info in enumerate(infos):
        if SHAPING_INFO_KEY not in info:
            raise _missing_shaping_rewards(env_idx, info, n_shaping, n_earlier_steps)
        source = f"info['{SHAPING_INFO_KEY}'] of env {env_idx}"
        row = real_array(info[SHAPING_INFO_KEY], source).astype(np.float32).reshape(-1)
        if row.shape[0] != n_shaping:
            raise ShapingInfoError(
                f"info['{SHAPING_INFO_KEY}'] of env {env_idx} has length {row.shape[0]}, but the model was built "
                f"for {n_shaping} shaping rewards. Every step must emit one value per name in shaping_names."
            )
        if not np.all(np.isfinite(row)):
            raise ShapingInfoError(
                f"info['{SHAPING_INFO_KEY}'] of env {env_idx} holds a non-finite value: {row.tolist()}. "
                "Fix the shaping function so that it returns a finite float."
            )
        rows.append(row)
    return np.stack(rows)


def _missing_shaping_rewards(
    env_idx: int, info: dict[str, Any], n_shaping: int, n_earlier_steps: int
) -> ShapingInfoError:
    """The error of a step whose info has no shaping rewards: on the first step, how to give them; later, when."""
    # SB3's VecEnvs put the last observation of an episode into the info of the step that ended it.
    episode_end = " This step ended an episode." if "terminal_observation" in info else ""
    every_step = (
        f"The env must write info['{SHAPING_INFO_KEY}'] on every step, the step that ends an episode (terminated "
        "or truncated) and the first one after a reset included."
    )
    if n_earlier_steps > 0:
        return ShapingInfoError(
            f"The step info of env {env_idx} has no '{SHAPING_INFO_KEY}' key, though the {n_earlier_steps} earlier "
            f"steps in the replay buffer had it.{episode_end} {every_step}"
        )
    return ShapingInfoError(
        f"The step info of env {env_idx} has no '{SHAPING_INFO_KEY}' key.{episode_end} MRF needs the shaping rewards "
        f"in info, {n_shaping} floats (one per name in the env's shaping_names): write them in the env's step, or "
        "wrap the env with sb3_mrf.ShapingRewardWrapper(env, {name: fn, ...}), or with ShapingRewardWrapper(env, {}) "
        f"to ask for plain SAC (n = 0). {every_step}"
    )


# The attribute of a VecNormalize that holds the component statistics, so that VecNormalize.save keeps them.
COMPONENT_RETURNS_ATTR = "mrf_component_returns"
# Warn (once per component) when more than this share of a component's sampled rewards is clipped...
CLIP_WARNING_FRACTION = 0.05
# ...counted over at least this many samples.
CLIP_WARNING_MIN_SAMPLES = 1000


class ComponentReturnNormalizer:
    """
    ``VecNormalize``'s reward normalisation, once per auxiliary component, of its whole reward ``r_o + f_i``.

    As ``VecNormalize`` does for ``r_o``: a running discounted return per sub-env and component, reset at every
    episode end, whose variance scales the component's reward, clipped to ``+-clip_reward`` as a whole. Dividing
    ``r_o + f_i`` by one positive number keeps component ``i``'s task (Eq. 6's ``r_o + f_i``) the same task; dividing
    ``r_o`` and ``f_i`` by different numbers would change the mix. See docs/mrf.md, "VecNormalize".

    :param shaping_names: the components' names, for the clipping warning
    :param n_envs: the number of sub-envs
    """

    def __init__(self, shaping_names: Sequence[str], n_envs: int):
        self.shaping_names = tuple(shaping_names)
        n_shaping = len(self.shaping_names)
        self.return_rms = RunningMeanStd(shape=(n_shaping,))
        self.returns = np.zeros((n_envs, n_shaping))
        self.gamma, self.clip_reward, self.epsilon = 0.99, 10.0, 1e-8  # VecNormalize's defaults, until `follow`
        self.n_clipped = np.zeros(n_shaping, dtype=np.int64)
        self.n_sampled = np.zeros(n_shaping, dtype=np.int64)
        self.warned = np.zeros(n_shaping, dtype=bool)

    def follow(self, vec_normalize: VecNormalize, reset_returns: bool) -> None:
        """Take ``vec_normalize``'s discount, clip bound and epsilon; zero the running returns where it did."""
        self.gamma, self.clip_reward, self.epsilon = (
            vec_normalize.gamma,
            vec_normalize.clip_reward,
            vec_normalize.epsilon,
        )
        if reset_returns or self.returns.shape[0] != vec_normalize.num_envs:
            self.returns = np.zeros((vec_normalize.num_envs, len(self.shaping_names)))

    def update(self, rewards: np.ndarray, shaping_rewards: np.ndarray, dones: np.ndarray) -> None:
        """
        One step of every sub-env, raw (``VecNormalize._update_reward`` per component).

        :param rewards: ``r_o`` ``[n_envs]``
        :param shaping_rewards: ``f`` ``[n_envs, n]``
        :param dones: ``[n_envs]``
        """
        self.returns = self.returns * self.gamma + (rewards.reshape(-1, 1) + shaping_rewards)  # [n_envs, n]
        self.return_rms.update(self.returns)
        self.returns[np.asarray(dones, dtype=bool)] = 0.0

    def normalize(self, component_rewards: np.ndarray) -> np.ndarray:
        """``clip((r_o + f_i) / std_i)`` ``[batch, n]``, counting the clipped ones and warning once per component."""
        scaled = component_rewards / np.sqrt(self.return_rms.var + self.epsilon)  # [batch, n]
        self.n_clipped += (np.abs(scaled) > self.clip_reward).sum(axis=0)
        self.n_sampled += scaled.shape[0]
        fraction = self.n_clipped / np.maximum(self.n_sampled, 1)  # [n]
        for index in np.flatnonzero(
            (fraction > CLIP_WARNING_FRACTION) & (self.n_sampled >= CLIP_WARNING_MIN_SAMPLES) & ~self.warned
        ):
            self.warned[index] = True
            warnings.warn(
                f"VecNormalize clips {fraction[index]:.0%} of the sampled rewards r_o + f of component "
                f"'{self.shaping_names[index]}' at +-{self.clip_reward}: its critic learns a clipped reward. Raise "
                "VecNormalize's clip_reward, or scale the shaping term to the size of r_o.",
                stacklevel=2,
            )
        return np.clip(scaled, -self.clip_reward, self.clip_reward)


class EpisodeReturns:
    """
    The discounted return on ``r_o`` from every stored step of each episode that ended at a terminal state:
    ``G_t = sum_k gamma^k r_o(t + k)``, filled in at the terminal step; NaN for the steps of an episode that is
    still running or was truncated by a time limit (its return is not known), and for overwritten rows.

    :param buffer_size: the buffer's rows
    :param n_envs: its sub-envs
    :param discount: ``gamma``
    """

    def __init__(self, buffer_size: int, n_envs: int, discount: float):
        self.discount = discount
        self.returns = np.full((buffer_size, n_envs), np.nan, dtype=np.float32)
        self.episode_lengths = np.zeros(n_envs, dtype=np.int64)  # stored steps of each sub-env's current episode

    def start_episodes(self) -> None:
        """Every sub-env starts a new episode (its env was reset): the running episodes' returns stay unknown."""
        self.episode_lengths[:] = 0

    def record(self, pos: int, rewards: np.ndarray, done: np.ndarray, infos: list[dict[str, Any]]) -> None:
        """
        After row ``pos`` was written: at a terminal step, fill in the returns of its episode's stored steps.

        :param rewards: the buffer's ``r_o`` ``[buffer_size, n_envs]``
        """
        buffer_size = len(self.returns)
        self.returns[pos] = np.nan
        self.episode_lengths = np.minimum(self.episode_lengths + 1, buffer_size)
        for env in np.flatnonzero(done):
            if not infos[env].get("TimeLimit.truncated", False):
                rows = (pos - np.arange(self.episode_lengths[env])) % buffer_size  # the terminal step first
                discounted = 0.0
                for row in rows:
                    discounted = float(rewards[row, env]) + self.discount * discounted
                    self.returns[row, env] = discounted
            self.episode_lengths[env] = 0

    def sample(self, batch_inds: np.ndarray, env_indices: np.ndarray, env: VecNormalize | None) -> np.ndarray:
        """
        The returns of the sampled rows ``[batch]``; under ``VecNormalize(norm_reward=True)`` divided by its return
        std, as each reward is (not clipped: a return is not a reward).
        """
        returns = self.returns[batch_inds, env_indices]  # [batch]
        if env is not None and env.norm_reward:
            returns = returns / np.sqrt(env.ret_rms.var + env.epsilon)
        return returns.astype(np.float32)


class MultiRewardReplayBuffer(ReplayBuffer):
    """
    SB3's ``ReplayBuffer`` that also stores the ``n`` shaping rewards of every transition.

    The original reward ``r_o`` stays in ``rewards``; ``shaping_rewards[pos, env]`` holds the vector the
    environment put in ``info["shaping_rewards"]``, so the buffer costs ``4 * n`` bytes per transition more
    than SB3's. Terminal steps, time-limit truncations, ``optimize_memory_usage`` and ``n_envs > 1`` are
    handled by the parent, and the shaping rewards follow the same ``(pos, env)`` rows.

    With ``VecNormalize(norm_reward=True)`` each auxiliary component's reward ``r_o + f_i`` is normalised as a
    whole by its own running return statistics (``ComponentReturnNormalizer``, shared with the VecNormalize by
    ``normalize_components_with``): the sample's ``rewards`` are ``r_o`` as VecNormalize normalises it, and its
    ``shaping_rewards`` are what ``rewards + shaping_rewards`` needs to be the normalised component reward.

    :param n_shaping: ``n``, the number of shaping rewards
    :param return_discount: record each terminated episode's discounted return on ``r_o`` with this ``gamma``
        (``EpisodeReturns``, for MRF's ``episode_return_bound``); None records none
    (every other parameter is ``ReplayBuffer``'s)
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        device: th.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        n_shaping: int = 0,
        return_discount: float | None = None,
    ):
        super().__init__(
            buffer_size,
            observation_space,
            action_space,
            device=device,
            n_envs=n_envs,
            optimize_memory_usage=optimize_memory_usage,
            handle_timeout_termination=handle_timeout_termination,
        )
        self.n_shaping = n_shaping
        self.shaping_rewards = np.zeros((self.buffer_size, self.n_envs, n_shaping), dtype=np.float32)
        self.component_returns: ComponentReturnNormalizer | None = None
        self.episode_returns = (
            None if return_discount is None else EpisodeReturns(self.buffer_size, self.n_envs, return_discount)
        )

    def normalize_components_with(
        self, vec_normalize: VecNormalize, shaping_names: Sequence[str], reset_returns: bool = True
    ) -> None:
        """
        Normalise each component's reward by its own statistics, kept on ``vec_normalize`` itself, so that
        ``VecNormalize.save`` and ``VecNormalize.load`` keep them with its own ``ret_rms``. A VecNormalize that
        holds none yet takes this buffer's (a loaded replay buffer's), or new ones.

        :param reset_returns: whether the env was reset, so that the running returns start again (as VecNormalize's)
        """
        normalizer = vec_normalize.__dict__.get(COMPONENT_RETURNS_ATTR) or self.component_returns
        if normalizer is None or normalizer.shaping_names != tuple(shaping_names):
            normalizer = ComponentReturnNormalizer(shaping_names, vec_normalize.num_envs)
        normalizer.follow(vec_normalize, reset_returns)
        setattr(vec_normalize, COMPONENT_RETURNS_ATTR, normalizer)
        self.component_returns = normalizer

    def add(
        self,
        obs: np.ndarray,
        next_obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        # Read and check before the parent moves `pos` on.
        n_earlier_steps = self.buffer_size if self.full else self.pos
        shaping_rewards = shaping_rewards_from_infos(infos, self.n_shaping, n_earlier_steps)  # [n_envs, n]
        self.shaping_rewards[self.pos] = shaping_rewards
        if self.component_returns is not None:
            self.component_returns.update(reward, shaping_rewards, done)
        pos = self.pos
        super().add(obs, next_obs, action, reward, done, infos)
        if self.episode_returns is not None:
            self.episode_returns.record(pos, self.rewards, np.asarray(done, dtype=bool), infos)

    def latest_shaping_rewards(self) -> np.ndarray:
        """The raw shaping rewards of the row ``add`` wrote last ``[n_envs, n]``."""
        return self.shaping_rewards[(self.pos - 1) % self.buffer_size]

    def _get_samples(self, batch_inds: np.ndarray, env: VecNormalize | None = None) -> MultiRewardReplayBufferSamples:
        # The parent draws the env index inside `_get_samples`; the shaping rewards need the same one,
        # so the sampling is written out here with the parent's helpers.
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))
        if self.optimize_memory_usage:
            next_obs = self.observations[(batch_inds + 1) % self.buffer_size, env_indices, :]
        else:
            next_obs = self.next_observations[batch_inds, env_indices, :]
        # Only terminations stop the bootstrap: time-limit truncations bootstrap, as in SB3.
        dones = self.dones[batch_inds, env_indices] * (1 - self.timeouts[batch_inds, env_indices])
        data = (
            self._normalize_obs(self.observations[batch_inds, env_indices, :], env),
            self.actions[batch_inds, env_indices, :],
            self._normalize_obs(next_obs, env),
            dones.reshape(-1, 1),
            self._normalize_reward(self.rewards[batch_inds, env_indices].reshape(-1, 1), env),
        )
        return MultiRewardReplayBufferSamples(
            *tuple(map(self.to_torch, data)),
            self._sample_shaping_rewards(batch_inds, env_indices, env),
            episode_returns=self._sample_episode_returns(batch_inds, env_indices, env),
        )

    def _sample_episode_returns(
        self, batch_inds: np.ndarray, env_indices: np.ndarray, env: VecNormalize | None
    ) -> th.Tensor | None:
        """The sampled rows' episode returns ``[batch]`` (NaN where not known), or None when none are recorded."""
        if self.episode_returns is None:
            return None
        return self.to_torch(self.episode_returns.sample(batch_inds, env_indices, env))

    def _sample_shaping_rewards(
        self, batch_inds: np.ndarray, env_indices: np.ndarray, env: VecNormalize | None
    ) -> th.Tensor:
        """
        The shaping rewards of the sampled rows ``[batch, n]``: raw, or under ``VecNormalize(norm_reward=True)`` the
        difference between each component's normalised reward ``r_o + f_i`` and the normalised ``r_o``.
        """
        shaping_rewards = self.shaping_rewards[batch_inds, env_indices, :]  # [batch, n]
        if env is None or not env.norm_reward:
            return self.to_torch(shaping_rewards)
        if self.component_returns is None:
            raise ValueError(
                "This buffer has no component statistics to normalise r_o + f_i with: call "
                "buffer.normalize_components_with(vec_normalize, shaping_names) first (MRF.learn does)."
            )
        rewards = self.rewards[batch_inds, env_indices].reshape(-1, 1)  # [batch, 1]
        component_rewards = self.component_returns.normalize(rewards + shaping_rewards)  # [batch, n]
        return self.to_torch((component_rewards - self._normalize_reward(rewards, env)).astype(np.float32))


class MultiRewardDictReplayBuffer(MultiRewardReplayBuffer, DictReplayBuffer):
    """
    SB3's ``DictReplayBuffer`` that also stores the ``n`` shaping rewards of every transition, for Dict observations.

    Storage and ``add`` are ``DictReplayBuffer``'s and ``MultiRewardReplayBuffer``'s; sampling is
    ``DictReplayBuffer``'s, plus the shaping rewards of the same rows. ``optimize_memory_usage`` is not supported,
    as in SB3.
    """

    def _get_samples(  # type: ignore[override]
        self, batch_inds: np.ndarray, env: VecNormalize | None = None
    ) -> MultiRewardReplayBufferSamples:
        # The parent's first and only draw is the env index of each row: replay it to read the same rows' shaping.
        # tests/test_extractors.py checks that shaping rewards still match their transitions with several envs.
        random_state = np.random.get_state()
        samples = DictReplayBuffer._get_samples(self, batch_inds, env)
        np.random.set_state(random_state)
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))
        shaping_rewards = self._sample_shaping_rewards(batch_inds, env_indices, env)
        return MultiRewardReplayBufferSamples(
            **samples._asdict(),
            shaping_rewards=shaping_rewards,
            episode_returns=self._sample_episode_returns(batch_inds, env_indices, env),
        )
