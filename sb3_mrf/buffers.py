"""The vector-reward replay buffer: SB3's ``ReplayBuffer`` plus the shaping rewards of every transition."""

from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import DictReplayBuffer, ReplayBuffer
from stable_baselines3.common.vec_env import VecNormalize

from sb3_mrf.wrappers import SHAPING_INFO_KEY


class ShapingInfoError(ValueError):
    """An environment's step info lacks valid shaping rewards."""


class MultiRewardReplayBufferSamples(NamedTuple):
    """SB3's ``ReplayBufferSamples`` fields, plus the shaping rewards ``[batch, n]``."""

    observations: th.Tensor
    actions: th.Tensor
    next_observations: th.Tensor
    dones: th.Tensor
    rewards: th.Tensor
    shaping_rewards: th.Tensor
    discounts: th.Tensor | None = None


def shaping_rewards_from_infos(infos: list[dict[str, Any]], n_shaping: int) -> np.ndarray:
    """
    Read ``info["shaping_rewards"]`` of every sub-env into an ``[n_envs, n]`` float32 array.

    :raises ShapingInfoError: on a missing key, a wrong length, or a non-finite value, naming the fix
    """
    rows = []
    for env_idx, info in enumerate(infos):
        if SHAPING_INFO_KEY not in info:
            raise ShapingInfoError(
                f"The step info of env {env_idx} has no '{SHAPING_INFO_KEY}' key. MRF needs the shaping rewards "
                "in info: wrap the env with sb3_mrf.ShapingRewardWrapper(env, {name: fn, ...}), or with "
                "ShapingRewardWrapper(env, {}) to ask for plain SAC (n = 0)."
            )
        row = np.asarray(info[SHAPING_INFO_KEY], dtype=np.float32).reshape(-1)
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


class MultiRewardReplayBuffer(ReplayBuffer):
    """
    SB3's ``ReplayBuffer`` that also stores the ``n`` shaping rewards of every transition.

    The original reward ``r_o`` stays in ``rewards``; ``shaping_rewards[pos, env]`` holds the vector the
    environment put in ``info["shaping_rewards"]``, so the buffer costs ``4 * n`` bytes per transition more
    than SB3's. Terminal steps, time-limit truncations, ``optimize_memory_usage`` and ``n_envs > 1`` are
    handled by the parent, and the shaping rewards follow the same ``(pos, env)`` rows.

    With ``VecNormalize``, the sample's shaping rewards are normalised like the reward (divided by the
    same running return std and clipped to the same bound), so that ``r_o + f_i`` keeps one scale.

    :param n_shaping: ``n``, the number of shaping rewards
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
        self.shaping_rewards[self.pos] = shaping_rewards_from_infos(infos, self.n_shaping)
        super().add(obs, next_obs, action, reward, done, infos)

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
            *tuple(map(self.to_torch, data)), self._sample_shaping_rewards(batch_inds, env_indices, env)
        )

    def _sample_shaping_rewards(
        self, batch_inds: np.ndarray, env_indices: np.ndarray, env: VecNormalize | None
    ) -> th.Tensor:
        """The shaping rewards of the sampled rows ``[batch, n]``, normalised like the reward."""
        return self.to_torch(self._normalize_reward(self.shaping_rewards[batch_inds, env_indices, :], env))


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
        return MultiRewardReplayBufferSamples(**samples._asdict(), shaping_rewards=shaping_rewards)
