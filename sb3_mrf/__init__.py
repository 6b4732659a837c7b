"""sb3-mrf: Multi-Reward Fusion (MRF) for Stable-Baselines3.

Importing the package registers its environments with gymnasium (``sb3_mrf.envs``).
"""

from sb3_mrf import envs  # noqa: F401  (registers the environment ids)
from sb3_mrf.buffers import MultiRewardDictReplayBuffer, MultiRewardReplayBuffer, ShapingInfoError
from sb3_mrf.callbacks import LambdaLoggerCallback
from sb3_mrf.mrf import MRF, CnnPolicy, MlpPolicy, MRFPolicy, MultiInputPolicy, NonFiniteTrainingError, TransferConfig
from sb3_mrf.wrappers import (
    InfoRewardTermsWrapper,
    PotentialShapingWrapper,
    ShapingRewardWrapper,
    SingleShapingWrapper,
    SummedShapingTerm,
    SummedShapingWrapper,
    VectorRewardAdapter,
)

__version__ = "0.1.0"

__all__ = [
    "MRF",
    "CnnPolicy",
    "InfoRewardTermsWrapper",
    "LambdaLoggerCallback",
    "MRFPolicy",
    "MlpPolicy",
    "MultiInputPolicy",
    "MultiRewardDictReplayBuffer",
    "MultiRewardReplayBuffer",
    "NonFiniteTrainingError",
    "PotentialShapingWrapper",
    "ShapingInfoError",
    "ShapingRewardWrapper",
    "SingleShapingWrapper",
    "SummedShapingTerm",
    "SummedShapingWrapper",
    "TransferConfig",
    "VectorRewardAdapter",
]
