# pybullet is imported here first, quietly (sim/quiet.py): its import prints its build time
from .quiet import quiet_c_output as _quiet

with _quiet():
    import pybullet  # noqa: F401
