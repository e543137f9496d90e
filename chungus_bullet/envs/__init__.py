"""Gymnasium environments (registered on `import chungus_bullet`): chungus_bullet/JackalNav-v0
(envs/jackal_nav.py) and the TraversabilityMap wrapper (envs/wrappers.py)."""
from .jackal_nav import JackalNavEnv
from .wrappers import TraversabilityMap

__all__ = ["JackalNavEnv", "TraversabilityMap"]
