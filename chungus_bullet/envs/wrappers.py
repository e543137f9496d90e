"""A traversability method's BEV map in the observation, so a policy can learn on the learned map.

    env = TraversabilityMap(gym.make("chungus_bullet/JackalNav-v0"), method="chungus", annotator="oracle")
    obs, info = env.reset(seed=0)       # obs["map"]: (n, n) float32 in [0, 1] around the robot

The wrapper runs the method of the episode runner (run/factory.make_method: CHUNGUS learning from
an annotator, Big CHUNGUS, LiDAR, ...) on the env's own sensor frames (`env.unwrapped.sensors`),
at the method's own cadence (a camera method every `sim.perception_every` steps). A CHUNGUS ask happens
between two steps: the simulated clock stands still while the annotator answers (the episode
runner brakes first; here the policy decides how to drive) and `info["asked"]` says so.
`obs["map"]` is the method's map (the controller's input: eroded by the robot's radius; 0.5
where it knows nothing), `size` cells of `map.resolution` centred on the robot, world-aligned
(row 0 at the largest y, column 0 at the smallest x), cells off the map 0.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class TraversabilityMap(gym.Wrapper):
    def __init__(self, env: gym.Env, method: str = "chungus", annotator="oracle", config=None, size: int = 128):
        super().__init__(env)
        from ..run.config import RunConfig

        base = config or env.unwrapped.config or RunConfig()
        values = {"method": method, "output.status": False}
        if isinstance(annotator, str):
            values["hil.annotator"] = annotator
        self.run_config = base.updated(values)
        self.annotator = None if isinstance(annotator, str) else annotator
        self.size = int(size)
        self.observation_space = spaces.Dict({**env.observation_space.spaces,
                                              "map": spaces.Box(0.0, 1.0, (self.size, self.size), np.float32)})
        self.method = None
        self.learner = None

    def reset(self, *, seed=None, options=None):
        from ..run.factory import make_method

        obs, info = self.env.reset(seed=seed, options=options)
        base = self.env.unwrapped
        cfg = self.run_config.updated({"seed": base.seed_used % (2 ** 31)})
        self.method, _, self.learner = make_method(cfg, base.world_spec, None, lambda msg: None, annotator=self.annotator)
        info["asked"] = self._update()
        return self._with_map(obs), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["asked"] = self._update()
        return self._with_map(obs), reward, terminated, truncated, info

    def _update(self):
        """The method's sensors on this step; a CHUNGUS ask answered at once. The MethodEvent, or None."""
        base = self.env.unwrapped
        ask = self.method.update(base.sensors, base.state)
        return None if ask is None else self.method.answer(ask)

    def _with_map(self, obs: dict) -> dict:
        trav, origin, res = self.method.bev()
        x, y = (float(v) for v in self.env.unwrapped.state.pose[:2])
        n = self.size
        cols = np.floor((x - origin[0]) / res).astype(int) + np.arange(n) - n // 2
        rows = np.floor((y - origin[1]) / res).astype(int) - np.arange(n) + n // 2      # row 0: the largest y
        H, W = trav.shape
        inside = (rows[:, None] >= 0) & (rows[:, None] < H) & (cols[None, :] >= 0) & (cols[None, :] < W)
        crop = np.asarray(trav, np.float32)[np.clip(rows, 0, H - 1)[:, None], np.clip(cols, 0, W - 1)[None, :]]
        return {**obs, "map": np.where(inside, np.clip(crop, 0.0, 1.0), np.float32(0.0)).astype(np.float32)}


class NormalizedActions(gym.ActionWrapper):
    """The action as [-1, 1]^2 (what RL libraries expect, e.g. Stable-Baselines3's policies):
    -1 .. 1 maps linearly onto the env's (v, w) box."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        box = env.action_space
        self._low, self._high = np.asarray(box.low, np.float64), np.asarray(box.high, np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, box.shape, np.float32)

    def action(self, action):
        a = np.clip(np.asarray(action, np.float64), -1.0, 1.0)
        return (self._low + 0.5 * (a + 1.0) * (self._high - self._low)).astype(np.float32)
