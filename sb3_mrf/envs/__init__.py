"""The paper's environments and the generated shaping tasks, each emitting its shaping rewards, registered.

Every env follows the contract of :mod:`sb3_mrf.wrappers`: the step's scalar reward is the original
reward ``r_o``, ``info["shaping_rewards"]`` holds the float32 vector of shaping rewards ``f_1..f_n``
after every ``step`` and ``env.get_wrapper_attr("shaping_names")`` names them.

Entry points are strings, so importing this package imports neither Box2D nor MuJoCo.
"""

import gymnasium as gym

# id -> (entry point, max_episode_steps)
_ENVS = {
    # Sec. 4.1: "The maximal length of an episode is 10"
    "RandomWalk-v0": ("sb3_mrf.envs.random_walk:RandomWalkEnv", 10),
    # Sec. 4.2: "The maximal episode length is set as 200"
    "HungryThirsty-v0": ("sb3_mrf.envs.hungry_thirsty:HungryThirstyEnv", 200),
    # Sec. 4.3, with the time limits of the gymnasium envs they are built on
    "MountainCarContinuousShaped-v1": ("sb3_mrf.envs.mountain_car:make_mountain_car_shaped", 999),
    "LunarLanderContinuousSparse-v3": ("sb3_mrf.envs.lunar_lander:make_lunar_lander_sparse", 1000),
    "HopperShaped-v5": ("sb3_mrf.envs.hopper:make_hopper_shaped", 1000),
}

for _env_id, (_entry_point, _max_episode_steps) in _ENVS.items():
    if _env_id not in gym.registry:
        gym.register(id=_env_id, entry_point=_entry_point, max_episode_steps=_max_episode_steps)

ENV_IDS = tuple(_ENVS)

# Generated tasks whose terms' kinds are known (sb3_mrf.envs.shaping_tasks): ground truth for the shaping report and
# the transfer, not one of the paper's envs. Their time limit depends on the action space, so the factory sets it.
SHAPING_TASK_ID = "ShapingTask-v0"
if SHAPING_TASK_ID not in gym.registry:
    gym.register(id=SHAPING_TASK_ID, entry_point="sb3_mrf.envs.shaping_tasks:make_shaping_task")

__all__ = ["ENV_IDS", "SHAPING_TASK_ID"]
