"""chungus-bullet: headless PyBullet simulator and toolkit for CHUNGUS, human-in-the-loop
traversability learning (docs/ARCHITECTURE.md; the paper: CHUNGUS, RA-L 2025).

    from chungus_bullet import RunConfig, run_episode
    result = run_episode(RunConfig(world="forest", method="chungus").updated({"hil.annotator": "oracle"}))

Importing the package registers the Gymnasium environment chungus_bullet/JackalNav-v0.
"""

__version__ = "0.1.0"

_LAZY = {"RunConfig": "chungus_bullet.run.config", "load_config": "chungus_bullet.run.config",
         "run_episode": "chungus_bullet.run.episode", "EpisodeResult": "chungus_bullet.run.result",
         "ScriptedAnnotator": "chungus_bullet.hil.annotators", "PairRequest": "chungus_bullet.hil.annotators",
         "SKIP": "chungus_bullet.hil.annotators", "JackalNavEnv": "chungus_bullet.envs.jackal_nav",
         "TraversabilityMap": "chungus_bullet.envs.wrappers"}
__all__ = sorted(_LAZY)


def __getattr__(name):
    """The public API, imported when first used (the command line stays quick to start)."""
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'chungus_bullet' has no attribute {name!r}")


def _register_envs() -> None:
    import gymnasium

    if "chungus_bullet/JackalNav-v0" not in gymnasium.registry:
        gymnasium.register(id="chungus_bullet/JackalNav-v0", entry_point="chungus_bullet.envs.jackal_nav:JackalNavEnv",
                           disable_env_checker=False)


_register_envs()
