"""Modified Dynamic Movement Primitives (paper eq. 1 and 5) with a state-dependent forcing term."""

from dmp_recognition.dmp.dynamics import DEFAULT_D, DEFAULT_K, dmp_acceleration, forcing_targets
from dmp_recognition.dmp.library import BehaviourLibrary, ModelFormatError
from dmp_recognition.dmp.rollout import rollout

__all__ = [
    "DEFAULT_D",
    "DEFAULT_K",
    "BehaviourLibrary",
    "ModelFormatError",
    "dmp_acceleration",
    "forcing_targets",
    "rollout",
]
