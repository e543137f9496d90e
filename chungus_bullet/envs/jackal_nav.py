"""The Jackal in a chungus-bullet world as a Gymnasium environment: drive through a task's waypoints.

    import gymnasium as gym
    import chungus_bullet                                   # registers chungus_bullet/JackalNav-v0
    env = gym.make("chungus_bullet/JackalNav-v0", world="forest")
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

World: a preset or a world .json (`world`), or a procedural world made from the reset's seed
(`kind` = forest | warehouse | lot | dark_lot: every seed a new world); `task`: one of its tasks
(default: its first). `reset(options={"world": ..., "task": ..., "kind": ...})` switches.

Action: the Jackal's command (v [m/s], w [rad/s]) within `sim.max_speed` / `sim.max_yaw_rate` of
`config` (run/config.py), clipped; one step is `sim.control_dt` (0.1 s) of simulated time.
Observation (a Dict): `rgb` (H, W, 3) uint8 and `depth` (H, W) float32 [m] of the front camera,
`lidar` (N,) float32 ranges [m] of the 2-D LiDAR (270 deg, CCW from the right), `pose` (x, y, yaw)
and `velocity` (v, w) achieved, `goal` (x, y) of the current waypoint, all in the world frame;
with `gt_traversability=True` also `traversability` (H, W) float32, the ground truth of each
pixel. Reward: the metres of progress towards the current waypoint, + REACH_BONUS per waypoint
reached, - CRASH_PENALTY for a collision. Terminated: every waypoint reached, or a crash;
truncated: the time limit (`limits.timeout_s`, else 60 s + 3 x the straight-line route at
max_speed). `render_mode="rgb_array"`: `render()` is the camera image.

One seed is split into named streams (the simulator's sensor noise; a generated world), so the
same seed gives the same world and the same observations.
"""
from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..run.config import RunConfig
from ..seeding import SeedTree

REACH_BONUS = 10.0          # reward per waypoint reached
CRASH_PENALTY = 10.0        # reward lost in a collision
WORLD_EXTENT = 1000.0       # [m] |x|, |y| bound of the pose and goal spaces (worlds are ~100 m)
MAX_VELOCITY = 10.0         # [m/s, rad/s] bound of the achieved-velocity space


class JackalNavEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, world: str = "lot", task: str | None = None, kind: str | None = None,
                 config: RunConfig | None = None, gt_traversability: bool = False, render_mode: str | None = None):
        from ..sim.sensors import CameraConfig, LidarConfig
        from ..sim.simulator import SimConfig

        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.config = config or RunConfig()
        self.world, self.task_name, self.kind = world, task, kind
        self.gt_traversability = bool(gt_traversability)
        self.render_mode = render_mode
        sc = self.config.sim
        H, W = SimConfig().image_size
        cam, lid = CameraConfig(height=H, width=W), LidarConfig()
        self.action_space = spaces.Box(low=np.array([-sc.max_speed, -sc.max_yaw_rate], np.float32),
                                       high=np.array([sc.max_speed, sc.max_yaw_rate], np.float32), dtype=np.float32)
        far = np.float32(WORLD_EXTENT)
        obs = {"rgb": spaces.Box(0, 255, (H, W, 3), np.uint8),
               "depth": spaces.Box(0.0, np.float32(cam.far), (H, W), np.float32),
               "lidar": spaces.Box(0.0, np.float32(lid.max_range), (lid.num_rays,), np.float32),
               "pose": spaces.Box(np.array([-far, -far, -np.pi], np.float32), np.array([far, far, np.pi], np.float32),
                                  dtype=np.float32),
               "velocity": spaces.Box(-MAX_VELOCITY, MAX_VELOCITY, (2,), np.float32),
               "goal": spaces.Box(-far, far, (2,), np.float32)}
        if self.gt_traversability:
            obs["traversability"] = spaces.Box(0.0, 1.0, (H, W), np.float32)
        self.observation_space = spaces.Dict(obs)
        self._far, self._max_range = float(cam.far), float(lid.max_range)
        self.sim = None                 # the Simulator (sim/simulator.py) of the current world
        self.world_spec = None
        self.task = None
        self.state = None               # the RobotState after the last step
        self.frame = None               # the CameraFrame of the last observation
        self.scan = None                # ... and its LidarScan
        self._key = None                # (world, kind, seed) the simulator was built for

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        opts = dict(options or {})
        unknown = set(opts) - {"world", "task", "kind"}
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)} (known: world, task, kind)")
        if "world" in opts or "kind" in opts:
            self.world, self.kind = opts.get("world", self.world), opts.get("kind")
        if "task" in opts:
            self.task_name = opts["task"]
        if seed is not None or self.sim is None or self._key[:2] != (self.world, self.kind):
            self._build(seed if seed is not None else int(self.np_random.integers(2 ** 31 - 1)))
        self.task = self.world_spec.task(self.task_name)
        self.state = self.sim.reset(self.task.start)
        self.t0 = float(self.state.t)
        self.index = 0
        self.dist = self._distance()
        sc = self.config.sim
        self.time_limit = (self.config.limits.timeout_s if self.config.limits.timeout_s is not None
                           else 60.0 + 3.0 * self.task.length() / sc.max_speed)
        return self._observe(), self._info()

    def step(self, action):
        a = np.clip(np.asarray(action, np.float64).reshape(2), self.action_space.low, self.action_space.high)
        self.state = self.sim.step(float(a[0]), float(a[1]), self.config.sim.control_dt)
        reward = self.dist - self._distance()
        wps, tol = self.task.waypoints, self.task.reach_tolerance
        while self.index < len(wps) and self._distance() <= tol:
            self.index += 1
            reward += REACH_BONUS
        self.dist = self._distance()
        success = self.index >= len(wps)
        crashed = bool(self.state.crashed)
        if crashed:
            reward -= CRASH_PENALTY
        truncated = not (success or crashed) and float(self.state.t) - self.t0 >= self.time_limit - 1e-6
        return self._observe(), float(reward), bool(success or crashed), bool(truncated), self._info()

    def render(self):
        if self.render_mode == "rgb_array" and self.frame is not None:
            return np.asarray(self.frame.rgb, np.uint8).copy()
        return None

    def close(self):
        if self.sim is not None:
            self.sim.close()
            self.sim = None

    # ------------------------------------------------------------------ internals
    def _build(self, seed: int) -> None:
        from ..sim.presets import resolve_world
        from ..sim.simulator import SimConfig, Simulator

        self.close()
        seeds = SeedTree(seed)
        if self.kind is not None:
            from ..sim.generate import generate_world

            self.world_spec = generate_world(self.kind, seeds.int_seed("world"))
        else:
            self.world_spec = resolve_world(self.world)
        sc = self.config.sim
        self.sim = Simulator(self.world_spec, SimConfig(renderer=sc.renderer, max_speed=sc.max_speed,
                                                  max_yaw_rate=max(sc.max_yaw_rate, 0.1)), seed=seeds.int_seed("sim"))
        self._key = (self.world, self.kind, seed)

    def _goal(self) -> np.ndarray:
        wps = self.task.waypoints
        return np.asarray(wps[min(self.index, len(wps) - 1)], float)

    def _distance(self) -> float:
        return float(np.hypot(*(np.asarray(self.state.pose[:2], float) - self._goal())))

    def _observe(self) -> dict:
        self.frame = f = self.sim.camera()
        self.scan = scan = self.sim.lidar()
        st = self.state
        obs = {"rgb": np.asarray(f.rgb, np.uint8),
               "depth": np.clip(np.asarray(f.depth, np.float32), 0.0, self._far),
               "lidar": np.clip(np.asarray(scan.ranges, np.float32), 0.0, self._max_range),
               "pose": np.array([st.pose[0], st.pose[1], math.remainder(float(st.pose[2]), 2 * math.pi)], np.float32),
               "velocity": np.clip(np.asarray(st.vel[:2], np.float32), -MAX_VELOCITY, MAX_VELOCITY),
               "goal": self._goal().astype(np.float32)}
        if self.gt_traversability:
            obs["traversability"] = np.clip(np.asarray(f.traversability, np.float32), 0.0, 1.0)
        return obs

    def _info(self) -> dict:
        st = self.state
        return {"t": float(st.t) - self.t0, "waypoint": self.index, "waypoints": len(self.task.waypoints),
                "distance": self.dist, "crashed": bool(st.crashed), "crash_with": st.crash_with,
                "terrain": st.terrain, "world": self.world_spec.name, "task": self.task.name}
