"""Wrappers that put shaping rewards into ``info``.

The contract every MRF environment follows:

- ``info[SHAPING_INFO_KEY]`` holds a float32 vector of length ``n`` after every ``step``;
- ``env.get_wrapper_attr(SHAPING_NAMES_ATTR)`` is a tuple of ``n`` component names.

The step's own scalar reward stays the original reward ``r_o``.
"""

from collections.abc import Callable, Mapping, Sequence
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium.core import ActType, ObsType

SHAPING_INFO_KEY = "shaping_rewards"
SHAPING_NAMES_ATTR = "shaping_names"
ORIGINAL_REWARD_INFO_KEY = "original_reward"

# f_i(obs, action, next_obs, info) -> float, with ``obs`` the observation before the step
ShapingFn = Callable[[Any, Any, Any, dict[str, Any]], SupportsFloat]
# NumPy's dtype kinds of the real numbers: signed and unsigned integers, floats (not bools, not complex numbers)
REAL_KINDS = "iuf"


class ShapingInfoError(ValueError):
    """An environment's shaping rewards are missing, unnamed or not finite real numbers."""


def get_shaping_names(env: gym.Env) -> tuple[str, ...]:
    """
    Names of the shaping components an env already emits.

    :param env: The (possibly wrapped) environment
    :return: The component names, an empty tuple when the env emits none
    """
    if env.has_wrapper_attr(SHAPING_NAMES_ATTR):
        return tuple(env.get_wrapper_attr(SHAPING_NAMES_ATTR))
    return ()


def get_shaping_rewards(info: dict[str, Any], names: Sequence[str]) -> np.ndarray:
    """
    Read the shaping vector of one step from ``info`` and check it matches ``names``.

    :param info: The ``info`` dict returned by ``step``
    :param names: The component names the env declares (see ``get_shaping_names``)
    :return: The float32 shaping vector, of shape ``(len(names),)``
    """
    if len(names) == 0:
        return np.zeros(0, dtype=np.float32)
    if SHAPING_INFO_KEY not in info:
        raise KeyError(
            f"The env declares shaping components {tuple(names)} but its step info has no {SHAPING_INFO_KEY!r} "
            f"key (keys: {sorted(info)}). Every step must write it, see sb3_mrf.wrappers."
        )
    rewards = real_array(info[SHAPING_INFO_KEY], f"info[{SHAPING_INFO_KEY!r}]", names).astype(np.float32)
    if rewards.shape != (len(names),):
        raise ValueError(
            f"info[{SHAPING_INFO_KEY!r}] has shape {rewards.shape} but the env declares {len(names)} shaping "
            f"components {tuple(names)}."
        )
    return rewards


def _is_real(entry: Any) -> bool:
    """Whether ``entry`` is a real number (a Python or NumPy int or float, or an array of them)."""
    try:
        return np.asarray(entry).dtype.kind in REAL_KINDS
    except (TypeError, ValueError):  # a ragged nesting of lists, a tensor on a GPU
        return False


def real_array(value: Any, source: str, names: Sequence[str] = ()) -> np.ndarray:
    """
    ``value`` as a float64 array, where it holds real numbers only: a string (even ``"0.1"``), bytes, a bool, a
    complex number, None or a dict, alone or as an entry, is refused.

    :param value: A shaping value, or a vector of them
    :param source: Where ``value`` comes from, for the error, e.g. ``"info['shaping_rewards'] of env 0"``
    :param names: The names of the vector's entries, for the error
    :raises ShapingInfoError: naming ``source``, the entry at fault and the fix
    """
    if not isinstance(value, list | tuple) and _is_real(value):  # an array has one dtype for all its entries
        return np.asarray(value, dtype=np.float64)
    entries = np.asarray(value, dtype=object)
    for index, entry in np.ndenumerate(entries):
        if not _is_real(entry):
            where = source
            if entries.ndim > 0:
                position = ", ".join(map(str, index))
                label = f" ({names[index[0]]!r})" if entries.ndim == 1 and index[0] < len(names) else ""
                where = f"{source}, entry {position}{label}"
            fix = (
                "a bool is no reward: give float(flag) where the flag is meant as a 0/1 reward"
                if isinstance(entry, bool | np.bool_)
                else "give a float (or an int), e.g. float(x)"
            )
            raise ShapingInfoError(f"{where}: {entry!r} (a {type(entry).__name__}) is not a real number: {fix}.")
    try:
        return np.asarray(value, dtype=np.float64)
    except ValueError as error:  # entries of different lengths
        raise ShapingInfoError(
            f"{source}: {value!r} is not an array of real numbers: give one float per term."
        ) from error


def _as_finite_float(value: Any, name: str) -> float:
    """Convert one shaping value to a float, or say which component is broken and how to fix it."""
    array = real_array(value, f"Shaping component {name!r}")
    if array.ndim != 0:
        raise ShapingInfoError(
            f"Shaping component {name!r} gave {value!r} of shape {array.shape}, expected a scalar: return one float "
            f"per step, e.g. reduce it with float(np.sum(...)) or split it into several components."
        )
    if not np.isfinite(array):
        raise ShapingInfoError(
            f"Shaping component {name!r} gave {value!r}, expected a finite float: look for a division by zero, "
            f"a log of zero or an overflow in it, or clip its output."
        )
    return float(array)


class _AppendShapingWrapper(gym.Wrapper[ObsType, ActType, ObsType, ActType]):
    """
    Base for wrappers that add shaping components after those the inner env already emits.

    :param env: The environment to wrap
    :param names: Names of the components this wrapper adds
    """

    def __init__(self, env: gym.Env, names: Sequence[str]):
        super().__init__(env)
        self._inner_names = get_shaping_names(env)
        self._inner_declares_names = env.has_wrapper_attr(SHAPING_NAMES_ATTR)
        for name in names:
            if not isinstance(name, str) or name == "":
                raise ValueError(f"Shaping component names must be non-empty strings, got {name!r}.")
        seen = set()
        for name in (*self._inner_names, *names):
            if name in seen:
                raise ValueError(
                    f"Duplicate shaping component name {name!r} (inner env: {self._inner_names}, added: "
                    f"{tuple(names)}): give every component a unique name."
                )
            seen.add(name)
        self.shaping_names: tuple[str, ...] = (*self._inner_names, *names)

    def _write_shaping_rewards(self, info: dict[str, Any], rewards: Sequence[float] | np.ndarray) -> None:
        """Append this wrapper's components to the inner ones in ``info``."""
        if SHAPING_INFO_KEY in info and not self._inner_declares_names:
            # Without their names the inner env's terms cannot be kept: raise rather than overwrite them.
            in_info = (
                f" Its info[{SHAPING_NAMES_ATTR!r}] is not read: the names belong on the env, as an attribute."
                if SHAPING_NAMES_ATTR in info
                else ""
            )
            raise ShapingInfoError(
                f"The inner env {self.env} writes info[{SHAPING_INFO_KEY!r}] but declares no {SHAPING_NAMES_ATTR!r} "
                f"attribute, so {type(self).__name__} cannot keep those shaping rewards.{in_info} Name them as an "
                f"attribute of the inner env, one per entry, e.g. self.{SHAPING_NAMES_ATTR} = ('a', 'b') in its "
                "__init__: the wrapper then appends its own terms after them."
            )
        inner = get_shaping_rewards(info, self._inner_names)
        info[SHAPING_INFO_KEY] = np.concatenate([inner, np.asarray(rewards, dtype=np.float32)])


class ShapingRewardWrapper(_AppendShapingWrapper[ObsType, ActType], gym.utils.RecordConstructorArgs):
    """
    Compute shaping rewards from functions of the transition and put them into ``info``.

    Each function is called as ``fn(obs, action, next_obs, info)``, where ``obs`` is the observation
    before the step, and must return a finite float. The reward stays the original one.
    Components are appended after those the inner env already emits.
    An empty mapping is allowed: it asks for no shaping components (MRF then reduces to SAC).

    Example: ``ShapingRewardWrapper(gym.make("Pendulum-v1"), {"upright": lambda o, a, o2, i: o2[0]})``

    :param env: The environment to wrap
    :param shaping_fns: Component name -> shaping function, in the order of the shaping vector
    """

    def __init__(self, env: gym.Env, shaping_fns: Mapping[str, ShapingFn]):
        gym.utils.RecordConstructorArgs.__init__(self, shaping_fns=shaping_fns)
        super().__init__(env, names=list(shaping_fns))
        self.shaping_fns = dict(shaping_fns)
        self._last_obs: ObsType | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[ObsType, dict]:
        obs, info = self.env.reset(seed=seed, options=options)
        self._last_obs = obs
        return obs, info

    def step(self, action: ActType) -> tuple[ObsType, SupportsFloat, bool, bool, dict[str, Any]]:
        if self._last_obs is None:
            raise gym.error.ResetNeeded("Call reset() before step(): the shaping functions need the previous obs.")
        next_obs, reward, terminated, truncated, info = self.env.step(action)
        rewards = [
            _as_finite_float(fn(self._last_obs, action, next_obs, info), name) for name, fn in self.shaping_fns.items()
        ]
        self._write_shaping_rewards(info, rewards)
        self._last_obs = next_obs
        return next_obs, reward, terminated, truncated, info


class InfoRewardTermsWrapper(_AppendShapingWrapper[ObsType, ActType], gym.utils.RecordConstructorArgs):
    """
    Use reward terms the env already writes into ``info`` as shaping rewards.

    MuJoCo envs split their reward this way, e.g. Hopper-v5 emits ``reward_forward``, ``reward_ctrl``
    (already negative) and ``reward_survive``, which sum to the step reward.
    The components are named after their keys and appended after those the inner env already emits.

    Example: ``InfoRewardTermsWrapper(gym.make("Hopper-v5"), ["reward_forward", "reward_ctrl"])``

    :param env: The environment to wrap
    :param keys: The ``info`` keys to read, in the order of the shaping vector
    """

    def __init__(self, env: gym.Env, keys: Sequence[str]):
        gym.utils.RecordConstructorArgs.__init__(self, keys=keys)
        if len(keys) == 0:
            # An empty list is more likely a config slip than a request for plain SAC
            raise ValueError("keys is empty: to ask for no shaping components use ShapingRewardWrapper(env, {}).")
        super().__init__(env, names=keys)
        self.keys = tuple(keys)

    def step(self, action: ActType) -> tuple[ObsType, SupportsFloat, bool, bool, dict[str, Any]]:
        next_obs, reward, terminated, truncated, info = self.env.step(action)
        missing = [key for key in self.keys if key not in info]
        if missing:
            raise KeyError(f"The step info has no key(s) {missing}; the keys it has are {sorted(info)}.")
        self._write_shaping_rewards(info, [_as_finite_float(info[key], key) for key in self.keys])
        return next_obs, reward, terminated, truncated, info


class VectorRewardAdapter(_AppendShapingWrapper[ObsType, ActType], gym.utils.RecordConstructorArgs):
    """
    Split the reward vector of a multi-objective env (MO-Gymnasium style) into ``r_o`` and shaping rewards.

    The scalar reward becomes ``vec[original_index]``; the other entries, in order, become the shaping
    components (appended after those the inner env already emits, if any).

    Example: ``VectorRewardAdapter(mo_gym.make("mo-hopper-v5"), original_index=0)``

    :param env: The environment to wrap, whose ``step`` returns a 1-D reward vector
    :param original_index: Index of the original (target) reward in the vector
    :param names: Names of the other entries, in order. Default: ``objective_<i>`` with ``i`` their
        index in the vector, which needs the env's ``reward_space`` to know the vector length.
    """

    def __init__(self, env: gym.Env, original_index: int = 0, names: Sequence[str] | None = None):
        gym.utils.RecordConstructorArgs.__init__(self, original_index=original_index, names=names)
        if names is None:
            if not env.has_wrapper_attr("reward_space"):
                raise ValueError(
                    f"Cannot infer the reward vector length: {env} has no reward_space. Pass names=[...] for the "
                    f"entries other than original_index={original_index}."
                )
            reward_dim = _reward_dim(env)
            _check_original_index(original_index, reward_dim)
            names = [f"objective_{i}" for i in range(reward_dim) if i != original_index]
        else:
            reward_dim = len(names) + 1
            _check_original_index(original_index, reward_dim)
            if env.has_wrapper_attr("reward_space") and _reward_dim(env) != reward_dim:
                raise ValueError(
                    f"The env's reward_space has {_reward_dim(env)} entries but {len(names)} names plus the original "
                    f"reward make {reward_dim}: pass one name per entry other than original_index={original_index}."
                )
        super().__init__(env, names=names)
        self.original_index = original_index
        self.reward_dim = reward_dim

    def step(self, action: ActType) -> tuple[ObsType, SupportsFloat, bool, bool, dict[str, Any]]:
        next_obs, reward, terminated, truncated, info = self.env.step(action)
        reward_vec = np.asarray(reward, dtype=np.float32)
        if reward_vec.shape != (self.reward_dim,):
            n_inner = len(self._inner_names)
            raise ValueError(
                f"The env returned a reward of shape {reward_vec.shape}, expected ({self.reward_dim},): the original "
                f"reward at index {self.original_index} plus shaping components {self.shaping_names[n_inner:]}."
            )
        if not np.all(np.isfinite(reward_vec)):
            raise ValueError(
                f"The env returned a non-finite reward vector {reward_vec}: look for a division by zero, a log of "
                "zero or an overflow in its reward, or clip it."
            )
        self._write_shaping_rewards(info, np.delete(reward_vec, self.original_index))
        return next_obs, float(reward_vec[self.original_index]), terminated, truncated, info


def _reward_dim(env: gym.Env) -> int:
    """Length of the reward vector declared by an MO env's ``reward_space``."""
    shape = env.get_wrapper_attr("reward_space").shape
    if shape is None or len(shape) != 1:
        raise ValueError(
            f"Expected a 1-D reward_space, one entry per objective, got shape {shape}: flatten the env's reward "
            "vector (and its reward_space) first."
        )
    return shape[0]


def _check_original_index(original_index: int, reward_dim: int) -> None:
    """Fail early on an ``original_index`` that cannot point into the reward vector."""
    if not 0 <= original_index < reward_dim:
        raise ValueError(f"original_index={original_index} is out of range for a reward vector of length {reward_dim}.")


def _nothing_to_sum(env: gym.Env, use: str = "sum") -> ValueError:
    """The error of a wrapper that sums (or adds) shaping rewards, on an env that emits none."""
    return ValueError(
        f"{env} emits no shaping rewards to {use}: wrap it in ShapingRewardWrapper or InfoRewardTermsWrapper first "
        f"(an env that writes info[{SHAPING_INFO_KEY!r}] itself declares their names as its {SHAPING_NAMES_ATTR!r} "
        "attribute)."
    )


class SummedShapingWrapper(gym.Wrapper[ObsType, ActType, ObsType, ActType], gym.utils.RecordConstructorArgs):
    """
    Baseline "traditional reward shaping": add the weighted shaping rewards to the reward.

    The reward becomes ``r_o + sum_i w_i f_i``, with ``f`` the shaping vector the inner env emits, for a
    plain SAC agent. The unshaped reward goes to ``info[ORIGINAL_REWARD_INFO_KEY]`` for evaluation,
    the shaping info is left untouched.

    Example: ``SummedShapingWrapper(ShapingRewardWrapper(env, fns), weights=[0.5, 1.0])``

    :param env: An environment that emits shaping rewards (e.g. wrapped in ``ShapingRewardWrapper``)
    :param weights: One weight per shaping component. Default: all ones.
    """

    def __init__(self, env: gym.Env, weights: Sequence[float] | None = None):
        gym.utils.RecordConstructorArgs.__init__(self, weights=weights)
        gym.Wrapper.__init__(self, env)
        if not env.has_wrapper_attr(SHAPING_NAMES_ATTR):
            raise _nothing_to_sum(env)
        self._inner_names = get_shaping_names(env)
        n = len(self._inner_names)
        self.weights = np.ones(n, dtype=np.float32) if weights is None else np.asarray(weights, dtype=np.float32)
        if self.weights.shape != (n,):
            raise ValueError(
                f"Got {self.weights.size} weights for {n} shaping components {self._inner_names}: pass one per "
                f"component."
            )

    def step(self, action: ActType) -> tuple[ObsType, SupportsFloat, bool, bool, dict[str, Any]]:
        next_obs, reward, terminated, truncated, info = self.env.step(action)
        shaping = get_shaping_rewards(info, self._inner_names)
        info[ORIGINAL_REWARD_INFO_KEY] = reward
        return next_obs, float(reward) + float(self.weights @ shaping), terminated, truncated, info


class SingleShapingWrapper(gym.Wrapper[ObsType, ActType, ObsType, ActType], gym.utils.RecordConstructorArgs):
    """
    Baseline "the oracle single term": add one of the shaping rewards to the reward, and hide them all.

    The reward becomes ``r_o + f_term``, with ``f`` the shaping vector the inner env emits, for a plain SAC agent: one
    run per term, the best term picked afterwards, is what a user who already knew which term helps would run. The
    unshaped reward goes to ``info[ORIGINAL_REWARD_INFO_KEY]``; the shaping info is emptied, as by
    ``EmptyShapingWrapper``, so that MRF on top trains with n = 0 (discrete SAC on ``r_o + f_term``).

    Example: ``SingleShapingWrapper(gym.make("MountainCarContinuousShaped-v1"), term=0)`` learns from
    ``r_o + approach``.

    :param env: An environment that emits shaping rewards (e.g. wrapped in ``ShapingRewardWrapper``)
    :param term: The index of the term in the inner env's shaping vector, from 0
    """

    def __init__(self, env: gym.Env, term: int):
        gym.utils.RecordConstructorArgs.__init__(self, term=term)
        gym.Wrapper.__init__(self, env)
        self._inner_names = get_shaping_names(env)
        if not self._inner_names:
            raise _nothing_to_sum(env, use="add")
        n = len(self._inner_names)
        # bools are ints to Python, and a negative index would pick a term from the end without saying so
        if isinstance(term, bool) or not isinstance(term, int | np.integer) or not 0 <= term < n:
            raise ValueError(
                f"term={term!r} is not a shaping term of {env}: it emits {n} shaping terms {self._inner_names}, "
                f"give term an index from 0 to {n - 1}."
            )
        self.term = int(term)
        setattr(self, SHAPING_NAMES_ATTR, ())

    def step(self, action: ActType) -> tuple[ObsType, SupportsFloat, bool, bool, dict[str, Any]]:
        next_obs, reward, terminated, truncated, info = self.env.step(action)
        shaping = get_shaping_rewards(info, self._inner_names)
        info[ORIGINAL_REWARD_INFO_KEY] = reward
        info[SHAPING_INFO_KEY] = np.zeros(0, dtype=np.float32)
        return next_obs, float(reward) + float(shaping[self.term]), terminated, truncated, info


class SummedShapingTerm(_AppendShapingWrapper[ObsType, ActType], gym.utils.RecordConstructorArgs):
    """
    Append the sum of the inner env's shaping terms, ``sum_i f_i``, as one more term, or with ``keep_terms=False``
    put it in their place.

    Its auxiliary policy is SAC on ``r_o + sum_i f_i``, summed shaping's own learner, trained inside MRF: where
    the terms are useful only together (Lunar Lander's position, velocity, angle and leg contact), no single-term
    auxiliary has the skill, and this one can. ``pi_o`` still learns ``r_o`` alone and follows it only where
    ``Q_o`` rates its actions higher, and the shaping report says whether the sum helped.

    Example: ``SummedShapingTerm(gym.make("LunarLanderContinuousSparse-v3"))`` has the terms
    ``position, velocity, angle, leg_contact, summed``; with ``keep_terms=False``, ``summed`` alone.

    :param env: An environment that emits shaping rewards (e.g. wrapped in ``ShapingRewardWrapper``)
    :param name: The new term's name
    :param keep_terms: Keep the inner terms before the sum (False: the sum is the only term)
    """

    def __init__(self, env: gym.Env, name: str = "summed", keep_terms: bool = True):
        gym.utils.RecordConstructorArgs.__init__(self, name=name, keep_terms=keep_terms)
        super().__init__(env, names=[name])
        if not self._inner_names:
            raise _nothing_to_sum(env)
        self.keep_terms = keep_terms
        if not keep_terms:
            self.shaping_names = (name,)

    def step(self, action: ActType) -> tuple[ObsType, SupportsFloat, bool, bool, dict[str, Any]]:
        next_obs, reward, terminated, truncated, info = self.env.step(action)
        inner = get_shaping_rewards(info, self._inner_names)
        info[SHAPING_INFO_KEY] = np.append(inner, inner.sum()) if self.keep_terms else inner.sum(keepdims=True)
        return next_obs, reward, terminated, truncated, info


class PotentialShapingWrapper(gym.Wrapper[ObsType, ActType, ObsType, ActType], gym.utils.RecordConstructorArgs):
    """
    Baseline potential-based reward shaping (Ng et al. 1999), which keeps the optimal policy unchanged.

    The reward becomes ``r_o + gamma * Phi(s') - Phi(s)``, with ``Phi(s') := 0`` when the episode
    terminates, but not when it is truncated (the state after a time limit is not terminal).
    The unshaped reward goes to ``info[ORIGINAL_REWARD_INFO_KEY]``, the shaping info is left untouched.

    Paper: Ng, Harada and Russell, "Policy invariance under reward transformations", ICML 1999.

    Example: ``PotentialShapingWrapper(gym.make("Pendulum-v1"), potential=lambda obs: obs[0], gamma=0.99)``

    :param env: The environment to wrap
    :param potential: The potential ``Phi(obs) -> float``
    :param gamma: Discount factor of the shaping term; use the agent's own ``gamma`` for the
        policy invariance to hold
    """

    def __init__(self, env: gym.Env, potential: Callable[[Any], SupportsFloat], gamma: float = 0.99):
        gym.utils.RecordConstructorArgs.__init__(self, potential=potential, gamma=gamma)
        gym.Wrapper.__init__(self, env)
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(f"gamma must be in [0, 1], got {gamma}.")
        self.potential = potential
        self.gamma = gamma
        self._last_potential: float | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[ObsType, dict]:
        obs, info = self.env.reset(seed=seed, options=options)
        self._last_potential = _as_finite_float(self.potential(obs), "potential")
        return obs, info

    def step(self, action: ActType) -> tuple[ObsType, SupportsFloat, bool, bool, dict[str, Any]]:
        if self._last_potential is None:
            raise gym.error.ResetNeeded("Call reset() before step(): the shaping term needs Phi of the first obs.")
        next_obs, reward, terminated, truncated, info = self.env.step(action)
        next_potential = 0.0 if terminated else _as_finite_float(self.potential(next_obs), "potential")
        shaping = self.gamma * next_potential - self._last_potential
        self._last_potential = next_potential
        info[ORIGINAL_REWARD_INFO_KEY] = reward
        return next_obs, float(reward) + shaping, terminated, truncated, info


class EmptyShapingWrapper(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """
    Hide the env's shaping rewards from MRF, so that MRF trains with n = 0: discrete SAC on the reward.

    Put it last: a ``SummedShapingWrapper`` or ``PotentialShaping`` before it has already used the terms.
    """

    def __init__(self, env: gym.Env):
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.Wrapper.__init__(self, env)
        setattr(self, SHAPING_NAMES_ATTR, ())

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        info[SHAPING_INFO_KEY] = np.zeros(0, dtype=np.float32)
        return obs, reward, terminated, truncated, info
