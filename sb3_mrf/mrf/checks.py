"""The checks of what MRF is given, each failing with an error that names the problem and the fix."""

import io
import json
import pathlib
import zipfile

from gymnasium import spaces
from stable_baselines3.common.save_util import open_path
from stable_baselines3.common.vec_env import VecEnv

from sb3_mrf.buffers import ShapingInfoError
from sb3_mrf.wrappers import SHAPING_NAMES_ATTR


def read_shaping_names(env: VecEnv) -> tuple[str, ...]:
    """
    The shaping reward names every sub-env declares in ``shaping_names``.

    :raises ShapingInfoError: if an env declares none, or the sub-envs disagree
    """
    try:
        per_env = [tuple(names) for names in env.get_attr(SHAPING_NAMES_ATTR)]
    except AttributeError as error:
        raise ShapingInfoError(
            f"The environment declares no '{SHAPING_NAMES_ATTR}' attribute. MRF reads the names of the shaping "
            "rewards from that attribute of the env, not from info: an env whose step writes "
            "info['shaping_rewards'] names them itself, e.g. self.shaping_names = ('a', 'b') in its __init__. "
            "Otherwise wrap the env with sb3_mrf.ShapingRewardWrapper(env, {name: fn, ...}), or with "
            "ShapingRewardWrapper(env, {}) to ask for plain SAC (n = 0)."
        ) from error
    if any(names != per_env[0] for names in per_env):
        raise ShapingInfoError(
            f"The sub-envs name their shaping rewards differently: {per_env}. Every sub-env must emit the same "
            "components in the same order."
        )
    return per_env[0]


def check_observation_space(observation_space: spaces.Space | None) -> None:
    """Reject Tuple observations, which SB3's extractors do not read, naming the fix."""
    if isinstance(observation_space, spaces.Tuple):
        raise ValueError(
            "MRF supports Box (images included), Discrete, MultiDiscrete, MultiBinary and Dict observations, got "
            "Tuple. Make it a Dict (MultiInputPolicy), or flatten it with gymnasium.wrappers.FlattenObservation."
        )


def check_saved_by_mrf(path: str | pathlib.Path | io.BufferedIOBase) -> None:
    """
    Refuse a model file that another algorithm saved, naming it, before SB3's load fails on what MRF lacks.

    :raises ValueError: if the file's policy class comes from another package's algorithm (SAC, TQC, ...)
    """
    file = open_path(path, "r", verbose=0, suffix="zip")
    start = file.tell()
    try:
        with zipfile.ZipFile(file) as archive:
            policy_module = json.loads(archive.read("data")).get("policy_class", {}).get("__module__", "")
    except (zipfile.BadZipFile, KeyError, ValueError, AttributeError):
        return  # not a readable SB3 file: SB3's own load says what is wrong
    finally:
        if file is path:
            file.seek(start)  # the caller's stream, for SB3's load to read again
        else:
            file.close()
    if policy_module and not policy_module.startswith("sb3_mrf."):
        algorithm = policy_module.split(".")[-2].upper() if "." in policy_module else policy_module
        raise ValueError(
            f"This file holds a {algorithm} model (its policy class is from {policy_module}), not an MRF one: load it "
            f"with {algorithm}'s own load. MRF cannot start from another algorithm's weights, since it trains one "
            "actor and critic per shaping term: train MRF('MlpPolicy', env) instead (with no shaping term, it is SAC)."
        )


# What to try when a quantity turns NaN or infinite (docs/mrf.md, "No silent failure").
_SCALE_FIX = "scale the shaping term down, or normalise the rewards with VecNormalize(norm_reward=True)"
_RATE_FIX = "lower learning_rate"
DEFAULT_NON_FINITE_FIX = f"{_SCALE_FIX}, or {_RATE_FIX}"
NON_FINITE_FIXES = {
    "reward r_o + f_c": _SCALE_FIX,
    "temperature alpha_c": f"{_RATE_FIX}, or set a fixed ent_coef",
    "critic value Q_c(s, a)": f"{_SCALE_FIX}, or {_RATE_FIX}",
    "target critic value": f"{_SCALE_FIX}, or {_RATE_FIX}",
    "policy output": _RATE_FIX,
    "advantage scale": f"{_SCALE_FIX}, or {_RATE_FIX}",
    "lambda": f"{_RATE_FIX} (the lambda calculator's), or {_SCALE_FIX}",
}


class NonFiniteTrainingError(RuntimeError):
    """A loss of ``MRF.train`` is NaN or infinite; the message names the component, the quantity and the step."""
