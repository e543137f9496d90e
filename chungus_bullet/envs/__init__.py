"""Gymnasium environments (registered on `import chungus_bullet`): chungus_bullet/JackalNav-v0
(envs/jackal_nav.py, the one definition of an episode; its endings in envs/endings.py) and the
TraversabilityMap and NormalizedActions wrappers (envs/wrappers.py)."""
from .jackal_nav import JackalNavEnv, Sensors
from .wrappers import NormalizedActions, TraversabilityMap

__all__ = ["JackalNavEnv", "NormalizedActions", "Sensors", "TraversabilityMap"]
