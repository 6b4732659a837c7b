from sb3_mrf.mrf.mrf import MRF, NonFiniteTrainingError
from sb3_mrf.mrf.policies import CnnPolicy, MlpPolicy, MRFPolicy, MultiInputPolicy
from sb3_mrf.mrf.transfer import TransferConfig

__all__ = ["MRF", "CnnPolicy", "MRFPolicy", "MlpPolicy", "MultiInputPolicy", "NonFiniteTrainingError", "TransferConfig"]
