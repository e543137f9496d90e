"""The application around the algorithms: the config tree, the episode loop, its result, its
pictures and the `run` command (docs/ARCHITECTURE.md).

    from chungus_bullet.run import RunConfig, run_episode
    result = run_episode(RunConfig(world="forest", method="lidar", seed=3))
"""
from .config import RunConfig, load_config, to_toml
from .episode import run_episode
from .result import EpisodeResult

__all__ = ["RunConfig", "EpisodeResult", "load_config", "run_episode", "to_toml"]
