from sb3_mrf.mrf.mrf import MRF, NonFiniteTrainingError
from sb3_mrf.mrf.policies import MlpPolicy, MRFPolicy

__all__ = ["MRF", "MRFPolicy", "MlpPolicy", "NonFiniteTrainingError"]
