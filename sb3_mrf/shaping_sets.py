"""Shaping sets and potentials for gymnasium's standard continuous tasks, named by the RL Zoo's yml files.

MRF needs an env that emits shaping rewards (see :mod:`sb3_mrf.wrappers`). The shipped envs
(:mod:`sb3_mrf.envs`) already do; the zoo's standard tasks do not, so ``hyperparams/mrf.yml`` wraps
them in the classes below through ``env_wrapper:``. Each class fixes one set of shaping functions,
so a yml can name it without Python code. The reward stays gymnasium's, ``r_o``.

``PotentialShaping`` is the potential-based baseline (``hyperparams/sac_potential.yml``), with the
potential named by a dotted path to one of the ``*_potential`` functions here (or any other).

All functions are module-level, so the wrapped envs pickle for ``SubprocVecEnv``.
"""

import pkgutil
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from sb3_mrf.wrappers import PotentialShapingWrapper, ShapingRewardWrapper

# Pendulum-v1: obs = [cos(theta), sin(theta), theta_dot], theta = 0 upright, theta_dot in [-8, 8], torque in [-2, 2]


def pendulum_upright(obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray, info: dict[str, Any]) -> float:
    """Height of the pendulum's tip, ``cos(theta')`` in [-1, 1]."""
    return float(next_obs[0])


def pendulum_still(obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray, info: dict[str, Any]) -> float:
    """Minus the normalised angular speed, ``-|theta_dot'| / 8`` in [-1, 0]."""
    return -abs(float(next_obs[2])) / 8.0


def pendulum_effort(obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray, info: dict[str, Any]) -> float:
    """Minus the normalised torque, ``-|u| / 2`` in [-1, 0]."""
    return -abs(float(np.asarray(action).reshape(-1)[0])) / 2.0


class PendulumShaping(ShapingRewardWrapper):
    """``Pendulum-v1`` shaping: ``upright``, ``still``, ``effort``, the three terms of its cost, rescaled to [-1, 1]."""

    def __init__(self, env: gym.Env):
        gym.utils.RecordConstructorArgs.__init__(self)
        super().__init__(env, {"upright": pendulum_upright, "still": pendulum_still, "effort": pendulum_effort})


def pendulum_potential(obs: np.ndarray) -> float:
    """``Phi = cos(theta)``, the tip's height."""
    return float(obs[0])


# MountainCarContinuous-v0: obs = [position in [-1.2, 0.6], velocity in [-0.07, 0.07]], goal at 0.45
_CAR_GOAL = 0.45


def mountain_car_speed(obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray, info: dict[str, Any]) -> float:
    """Normalised speed, ``|v'| / 0.07`` in [0, 1]: rewards pumping energy into the swing."""
    return abs(float(next_obs[1])) / 0.07


def mountain_car_approach(obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray, info: dict[str, Any]) -> float:
    """Minus the distance to the goal, ``-|0.45 - x'|`` in [-1.65, 0]."""
    return -abs(_CAR_GOAL - float(next_obs[0]))


class MountainCarContinuousShaping(ShapingRewardWrapper):
    """
    ``MountainCarContinuous-v0`` shaping: ``speed`` and ``approach``.

    ``speed`` rewards the swing's energy, which is how the goal is reached; ``approach`` is the distance
    term of the paper's Sec. 4.1, which in Mountain Car leads to the classic trap of pushing right only.
    """

    def __init__(self, env: gym.Env):
        gym.utils.RecordConstructorArgs.__init__(self)
        super().__init__(env, {"speed": mountain_car_speed, "approach": mountain_car_approach})


def mountain_car_potential(obs: np.ndarray) -> float:
    """``Phi = -|0.45 - x|``, minus the distance to the goal (also fits ``MountainCarContinuousShaped-v1``)."""
    return -abs(_CAR_GOAL - float(obs[0]))


# LunarLanderContinuous-v3: obs = [x, y, vx, vy, angle, angular velocity, leg1 contact, leg2 contact],
# positions and speeds normalised by the viewport, (0, 0) the helipad


def lunar_lander_position(obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray, info: dict[str, Any]) -> float:
    """Minus the distance to the helipad, ``-|(x', y')|``."""
    return -float(np.hypot(next_obs[0], next_obs[1]))


def lunar_lander_velocity(obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray, info: dict[str, Any]) -> float:
    """Minus the speed, ``-|(vx', vy')|``."""
    return -float(np.hypot(next_obs[2], next_obs[3]))


def lunar_lander_angle(obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray, info: dict[str, Any]) -> float:
    """Minus the tilt, ``-|angle'|``."""
    return -abs(float(next_obs[4]))


def lunar_lander_legs(obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray, info: dict[str, Any]) -> float:
    """Number of legs touching the ground, in {0, 1, 2}."""
    return float(next_obs[6] + next_obs[7])


class LunarLanderContinuousShaping(ShapingRewardWrapper):
    """
    ``LunarLanderContinuous-v3`` shaping: ``position``, ``velocity``, ``angle``, ``legs``.

    These are the terms of gymnasium's own potential, as state values, one component each;
    gymnasium's reward (already shaped with their weighted differences) stays ``r_o``.
    """

    def __init__(self, env: gym.Env):
        gym.utils.RecordConstructorArgs.__init__(self)
        super().__init__(
            env,
            {
                "position": lunar_lander_position,
                "velocity": lunar_lander_velocity,
                "angle": lunar_lander_angle,
                "legs": lunar_lander_legs,
            },
        )


def lunar_lander_potential(obs: np.ndarray) -> float:
    """Gymnasium's lander potential ``-100 |(x, y)| - 100 |(vx, vy)| - 100 |angle| + 10 (leg1 + leg2)``."""
    return float(
        -100.0 * np.hypot(obs[0], obs[1])
        - 100.0 * np.hypot(obs[2], obs[3])
        - 100.0 * abs(obs[4])
        + 10.0 * (obs[6] + obs[7])
    )


# Hopper-v5 (default obs, x excluded): obs[0] torso height z, obs[1] torso angle, obs[5] forward velocity


def hopper_forward(obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray, info: dict[str, Any]) -> float:
    """Forward velocity of the torso, ``info["x_velocity"]``."""
    return float(info["x_velocity"])


def hopper_upright(obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray, info: dict[str, Any]) -> float:
    """Minus the torso's tilt, ``-|angle'|`` (Hopper-v5 falls, i.e. stops being healthy, past 0.2 rad)."""
    return -abs(float(next_obs[1]))


def hopper_ctrl(obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray, info: dict[str, Any]) -> float:
    """Minus the control cost, ``-1e-3 |a|^2``, Hopper-v5's ``reward_ctrl``."""
    return -1e-3 * float(np.sum(np.square(action)))


class HopperShaping(ShapingRewardWrapper):
    """``Hopper-v5`` shaping: ``forward`` velocity, ``upright`` torso, ``ctrl`` cost."""

    def __init__(self, env: gym.Env):
        gym.utils.RecordConstructorArgs.__init__(self)
        super().__init__(env, {"forward": hopper_forward, "upright": hopper_upright, "ctrl": hopper_ctrl})


def hopper_potential(obs: np.ndarray) -> float:
    """``Phi = -10 |angle|``: upright is better (also fits ``HopperShaped-v5``)."""
    return -10.0 * abs(float(obs[1]))


# Exploration as a shaping term


class StateVisitCounts:
    """
    ``beta / sqrt(N(s'))``, with ``N(s')`` the visits to the reached state so far, this one included.

    A state is keyed by its observation's bytes: exact for one-hot and other discrete observations. With
    ``bin_size`` the observation is discretised first, ``floor(obs / bin_size)``, for Box observations: one
    width for every dimension, or one per dimension where their scales differ (Mountain Car's position spans
    1.8, its velocity 0.14). The counts live in this object, one table per env instance (so per sub-env of a
    vector env), and grow over the whole of training: the reward is non-stationary by design, and falls as
    states become familiar.

    :param beta: the bonus of a state never seen before
    :param bin_size: the width of a discretisation cell, one for all dimensions or one per dimension, or None to
        key the observation as it is
    """

    def __init__(self, beta: float = 1.0, bin_size: float | Sequence[float] | None = None):
        if not beta > 0:
            raise ValueError(f"beta must be positive, got {beta!r}")
        widths = None if bin_size is None else np.asarray(bin_size, dtype=np.float64)
        if widths is not None and not (widths.ndim <= 1 and widths.size > 0 and np.all(widths > 0)):
            raise ValueError(
                f"bin_size must be positive, one width or one per observation dimension (or None for discrete "
                f"observations), got {bin_size!r}"
            )
        self.beta = beta
        self.bin_size = widths
        self.counts: dict[bytes, int] = {}

    def key(self, obs: np.ndarray) -> bytes:
        """The hashable state of ``obs``."""
        obs = np.asarray(obs)
        return (obs if self.bin_size is None else np.floor(obs / self.bin_size).astype(np.int64)).tobytes()

    def __call__(self, obs: Any, action: Any, next_obs: np.ndarray, info: dict[str, Any]) -> float:
        key = self.key(next_obs)
        self.counts[key] = self.counts.get(key, 0) + 1
        return self.beta / np.sqrt(self.counts[key])


class CountNoveltyShaping(ShapingRewardWrapper):
    """
    Append a count-based novelty term, ``novelty = beta / sqrt(N(s'))`` (``StateVisitCounts``), to any env.

    MRF's answer to exploration: its auxiliary policy seeks unfamiliar states, and with scheduled behaviour
    (``TransferConfig(behaviour="scheduled")``) it explores for ``pi_o`` while ``pi_o`` still learns ``r_o`` alone. The
    term is non-stationary (it fades as states are visited), so no fixed policy is optimal for it.

    :param env: the environment to wrap (with hashable observations, or Box ones and ``bin_size``)
    :param beta: the bonus of a state never seen before
    :param bin_size: the width of a discretisation cell for Box observations, one for all dimensions or one per
        dimension (None: key the observation as is)
    """

    def __init__(self, env: gym.Env, beta: float = 1.0, bin_size: float | Sequence[float] | None = None):
        gym.utils.RecordConstructorArgs.__init__(self, beta=beta, bin_size=bin_size)
        counts = StateVisitCounts(beta, bin_size)
        shape = env.observation_space.shape
        if counts.bin_size is not None and counts.bin_size.size not in (1, shape[-1] if shape else 1):
            raise ValueError(
                f"bin_size has {counts.bin_size.size} widths, but the observations have shape {shape}: give one "
                "width, or one per observation dimension (the last axis)"
            )
        super().__init__(env, {"novelty": counts})


# Shipped discrete envs, for the potential baseline


def random_walk_potential(obs: np.ndarray) -> float:
    """``Phi = -|S_G - s|`` on ``RandomWalk-v0``'s one-hot chain (its ``approach`` term as a potential)."""
    return -float(len(obs) - 1 - int(np.argmax(obs)))


class PotentialShaping(PotentialShapingWrapper):
    """
    ``PotentialShapingWrapper`` with the potential given by name, so that a yml can configure it.

    Example yml: ``env_wrapper: [{sb3_mrf.shaping_sets.PotentialShaping: {potential:
    sb3_mrf.shaping_sets.pendulum_potential, gamma: 0.98}}]``

    :param env: The environment to wrap
    :param potential: Dotted path of ``Phi(obs) -> float``, ``pkg.mod.fn`` or ``pkg.mod:fn``
    :param gamma: Discount of the shaping term; the agent's ``gamma`` keeps the optimal policy unchanged
    :param scale: Multiplies the potential
    """

    def __init__(self, env: gym.Env, potential: str, gamma: float = 0.99, scale: float = 1.0):
        gym.utils.RecordConstructorArgs.__init__(self, potential=potential, gamma=gamma, scale=scale)
        fn = pkgutil.resolve_name(potential)
        super().__init__(env, potential=_ScaledPotential(fn, scale), gamma=gamma)


class _ScaledPotential:
    """``scale * fn(obs)``, picklable (a lambda would not be)."""

    def __init__(self, fn: Any, scale: float):
        self.fn = fn
        self.scale = scale

    def __call__(self, obs: Any) -> float:
        return self.scale * float(self.fn(obs))
