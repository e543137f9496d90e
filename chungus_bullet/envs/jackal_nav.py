"""The Jackal in a chungus-bullet world as a Gymnasium environment: drive through a task's waypoints.

    import gymnasium as gym
    import chungus_bullet                                   # registers chungus_bullet/JackalNav-v0
    env = gym.make("chungus_bullet/JackalNav-v0", world="forest")
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

This is the one definition of an episode: `chungus-bullet run` (run/episode.py) steps this env
with its navigation policy, as an RL agent would with its own (docs/ARCHITECTURE.md, "One episode").

World: a preset or a world .json (`world`), a WorldSpec (`world_spec`), or a procedural world made
from the reset's seed (`kind` = forest | warehouse | lot | dark_lot: every seed a new world);
`task`: one of its tasks (default: its first). `reset(options={"world": ..., "task": ..., "kind":
...})` switches; `options={"endings": False}` drives without the task's endings (a demonstration).

Action: the Jackal's command (v [m/s], w [rad/s]) within `sim.max_speed` / `sim.max_yaw_rate` of
`config` (run/config.py), clipped; one step is `sim.control_dt` (0.1 s) of simulated time.
Observation (a Dict): `rgb` (H, W, 3) uint8 and `depth` (H, W, 1) float32 [m] of the front
camera, `lidar` (N,) float32 ranges [m] of the 2-D LiDAR (270 deg, CCW from the right), `pose`
(x, y, yaw) and `velocity` (v, w) achieved, `goal` (x, y) of the current waypoint, all in the
world frame; with `gt_traversability=True` also `traversability` (H, W) float32, the ground truth
of each pixel. `sensors`: how often each sensor renders ({"camera": 3, "lidar": 1}: every 3rd and
every step; a sensor left out never renders); default every step. Between two renders the
observation holds the last image, as a camera's latest message would; `env.unwrapped.sensors`
says what was rendered on this step (CameraFrame / LidarScan objects, with the camera's K and pose).
Reward: the metres of progress towards the current waypoint, + REACH_BONUS per waypoint reached,
- CRASH_PENALTY for a collision. Endings (envs/endings.py): terminated on success or a crash,
truncated when stuck or at the timeout; `info["outcome"]` and `info["reason"]` say which.
`render_mode="rgb_array"`: `render()` is the camera image.

One seed is split into named streams (the simulator's sensor noise; a generated world), so the
same seed gives the same world and the same observations.
"""
from __future__ import annotations

import math
import time
from typing import NamedTuple

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .. import timing
from ..run.config import RunConfig
from ..seeding import SeedTree
from .endings import TERMINAL, StuckRule, shortest_feasible_length, time_limit

REACH_BONUS = 10.0          # reward per waypoint reached
CRASH_PENALTY = 10.0        # reward lost in a collision
WORLD_EXTENT = 1000.0       # [m] |x|, |y| bound of the pose and goal spaces (worlds are ~100 m)
MAX_VELOCITY = 10.0         # [m/s, rad/s] bound of the achieved-velocity space
BRAKE_STEPS = 10            # physics steps a brake takes at most
STILL = (0.05, 0.1)         # [m/s, rad/s] a robot slower than this stands still


class Sensors(NamedTuple):
    """What the sensors gave on one control tick: None for a sensor that did not render."""
    tick: int
    t: float = 0.0               # [s] of driving since the reset
    camera: object = None        # sim.sensors.CameraFrame
    lidar: object = None         # sim.sensors.LidarScan


class JackalNavEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, world: str = "lot", task: str | None = None, kind: str | None = None,
                 config: RunConfig | None = None, gt_traversability: bool = False, render_mode: str | None = None,
                 world_spec=None, sensors: dict | None = None, sim_factory=None):
        from ..sim.sensors import CameraConfig, LidarConfig
        from ..sim.simulator import SimConfig

        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.config = config or RunConfig()
        self.world, self.task_name, self.kind = world, task, kind
        self.given_spec = world_spec    # a WorldSpec given instead of `world`
        self.sim_factory = sim_factory  # (spec, config) -> a simulator (tests: a kinematic stand-in)
        self.rates = {"camera": 1, "lidar": 1} if sensors is None else {k: int(v) for k, v in sensors.items() if v}
        unknown = set(self.rates) - {"camera", "lidar"}
        if unknown:
            raise ValueError(f"unknown sensors {sorted(unknown)} (known: camera, lidar)")
        self.gt_traversability = bool(gt_traversability)
        self.render_mode = render_mode
        sc = self.config.sim
        H, W = SimConfig().image_size
        cam, lid = CameraConfig(height=H, width=W), LidarConfig()
        self.action_space = spaces.Box(low=np.array([-sc.max_speed, -sc.max_yaw_rate], np.float32),
                                       high=np.array([sc.max_speed, sc.max_yaw_rate], np.float32), dtype=np.float32)
        self._limit = np.array([sc.max_speed, sc.max_yaw_rate], np.float64)    # the clip, exactly the config's
        far = np.float32(WORLD_EXTENT)
        obs = {"rgb": spaces.Box(0, 255, (H, W, 3), np.uint8),
               "depth": spaces.Box(0.0, np.float32(cam.far), (H, W, 1), np.float32),
               "lidar": spaces.Box(0.0, np.float32(lid.max_range), (lid.num_rays,), np.float32),
               "pose": spaces.Box(np.array([-far, -far, -np.pi], np.float32), np.array([far, far, np.pi], np.float32),
                                  dtype=np.float32),
               "velocity": spaces.Box(-MAX_VELOCITY, MAX_VELOCITY, (2,), np.float32),
               "goal": spaces.Box(-far, far, (2,), np.float32)}
        if self.gt_traversability:
            obs["traversability"] = spaces.Box(0.0, 1.0, (H, W), np.float32)
        self.observation_space = spaces.Dict(obs)
        self._far, self._max_range = float(cam.far), float(lid.max_range)
        self._held = {k: np.zeros(s.shape, s.dtype) for k, s in obs.items() if k in ("rgb", "depth", "lidar",
                                                                                    "traversability")}
        self.sim = None                 # the Simulator (sim/simulator.py) of the current world
        self.world_spec = None          # the WorldSpec of the current world
        self.task = None
        self.state = None               # the RobotState after the last step
        self.frame = None               # the last CameraFrame rendered
        self.scan = None                # ... and LidarScan
        self.sensors = Sensors(0)       # what rendered on this step
        self.seed_used = None           # the seed the current world and simulator were made from
        self.outcome = self.reason = None
        self._built_for = None          # (world, kind, seed) the simulator was built for
        self._limits: dict = {}         # (world, task) -> (route length, shortest feasible route)

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        from ..nav.mppi import WaypointFollower

        opts = dict(options or {})
        unknown = set(opts) - {"world", "task", "kind", "endings"}
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)} (known: world, task, kind, endings)")
        if "world" in opts or "kind" in opts:
            self.world, self.kind, self.given_spec = opts.get("world", self.world), opts.get("kind"), None
        if "task" in opts:
            self.task_name = opts["task"]
        if seed is not None or self.sim is None or self._built_for[:2] != (self.world, self.kind):
            self._build(seed if seed is not None else int(self.np_random.integers(2 ** 31 - 1)))
        self.endings = bool(opts.get("endings", True))
        self.task = self.world_spec.task(self.task_name)
        self.state = self.sim.reset(self.task.start)
        self.t0 = float(self.state.t)
        self.tick = 0
        self.outcome = self.reason = None
        self.follower = WaypointFollower(np.array(self.task.waypoints), self.task.reach_tolerance)
        lim = self.config.limits
        self.stuck = StuckRule(lim.stuck_time, lim.stuck_radius, self.config.sim.control_dt)
        self.stuck.record(self.state.pose)
        self.route_length, self.shortest = self._route_lengths()
        self.time_limit = time_limit(lim, self.config.sim, self.route_length, self.shortest)
        self.follower.update(self.state.pose[:2], self.state.t)
        self.dist = self._distance()
        self.physics = [self._row(self.state, 0.0, 0.0)]
        self._sense()
        return self._observe(), self._info()

    def step(self, action):
        a = np.clip(np.asarray(action, np.float64).reshape(2), -self._limit, self._limit)
        self.physics = []
        self._physics_step(float(a[0]), float(a[1]))
        self.tick += 1
        reward = self.dist - self._distance()
        before = self.follower.index
        self._end_of_step()
        reward += REACH_BONUS * (self.follower.index - before)
        self.dist = self._distance()
        if self.state.crashed:
            reward -= CRASH_PENALTY
        if self.outcome is None:
            self._sense()
        else:
            self.sensors = Sensors(self.tick, self.drive_time)
        terminated = self.outcome in TERMINAL
        truncated = self.outcome is not None and not terminated
        return self._observe(), float(reward), terminated, truncated, self._info()

    def render(self):
        if self.render_mode == "rgb_array" and self.frame is not None:
            return np.asarray(self.frame.rgb, np.uint8).copy()
        return None

    def close(self):
        if self.sim is not None:
            self.sim.close()
            self.sim = None

    # ------------------------------------------------------------------ beyond gymnasium
    def brake(self):
        """Zero twist until the robot stands still (at most BRAKE_STEPS physics steps), as the
        robot stops before a person is asked. Not control steps: the tick, the sensors' schedule
        and the waypoints stay; a collision while braking ends the episode (`outcome`).
        (obs, info), `info["physics"]` holding the braking steps."""
        self.physics = []
        for _ in range(BRAKE_STEPS):
            if abs(float(self.state.vel[0])) < STILL[0] and abs(float(self.state.vel[1])) < STILL[1]:
                break
            self._physics_step(0.0, 0.0)
        if self.outcome is None and self.endings and self.state.crashed:
            self.outcome, self.reason = "crash", f"collision with {self.state.crash_with or 'an obstacle'}"
        return self._observe(), self._info()

    @property
    def drive_time(self) -> float:
        """[s] of simulated driving since the reset."""
        return float(self.state.t) - self.t0

    def snapshot(self) -> dict:
        """What `restore` needs to go on from this step (the simulator's own snapshot inside)."""
        return {"tick": self.tick, "t0": self.t0, "follower": self.follower, "stuck": self.stuck,
                "outcome": self.outcome, "reason": self.reason, "endings": self.endings, "dist": self.dist,
                "sim": self.sim.snapshot()}

    def restore(self, snap: dict):
        """Go on from `snapshot`'s step in this env (reset first: the same world); (obs, info).
        Nothing renders: the next step's sensors are the next a drive would have had."""
        self.tick, self.t0, self.follower, self.stuck = snap["tick"], snap["t0"], snap["follower"], snap["stuck"]
        self.outcome, self.reason, self.endings, self.dist = snap["outcome"], snap["reason"], snap["endings"], snap["dist"]
        self.state = self.sim.restore(snap["sim"])
        self.physics = []
        self.sensors = Sensors(self.tick, self.drive_time)
        return self._observe(), self._info()

    # ------------------------------------------------------------------ internals
    def _build(self, seed: int) -> None:
        from ..sim.presets import resolve_world
        from ..sim.simulator import SimConfig, Simulator

        self.close()
        seeds = SeedTree(seed)
        if self.given_spec is not None:
            self.world_spec = self.given_spec
        elif self.kind is not None:
            from ..sim.generate import generate_world

            self.world_spec = generate_world(self.kind, seeds.int_seed("world"))
        else:
            self.world_spec = resolve_world(self.world)
        sc = self.config.sim
        if self.sim_factory is not None:
            self.sim = self.sim_factory(self.world_spec, self.config)
        else:
            self.sim = Simulator(self.world_spec, SimConfig(renderer=sc.renderer, max_speed=sc.max_speed,
                                                            max_yaw_rate=max(sc.max_yaw_rate, 0.1)),
                                 seed=seeds.int_seed("sim"))
        self._built_for = (self.world, self.kind, seed)
        self.seed_used = seed

    def _route_lengths(self) -> tuple[float, float | None]:
        key = (id(self.world_spec), self.task.name)
        if key not in self._limits:
            self._limits = {key: (self.task.length(), shortest_feasible_length(self.world_spec, self.task))}
        return self._limits[key]

    def _physics_step(self, v: float, w: float) -> None:
        t0 = time.perf_counter()
        self.state = self.sim.step(v, w, self.config.sim.control_dt)
        timing.add("physics", time.perf_counter() - t0)
        self.stuck.record(self.state.pose)
        self.physics.append(self._row(self.state, v, w))

    @staticmethod
    def _row(st, v: float, w: float) -> list[float]:
        """One physics step of the trajectory: t, x, y, yaw, commanded v, w, achieved v, w."""
        p = st.pose
        return [round(float(st.t), 3), float(p[0]), float(p[1]), float(p[2]), float(v), float(w),
                float(st.vel[0]), float(st.vel[1])]

    def _end_of_step(self) -> None:
        """The endings, in order: success, crash, stuck, timeout (envs/endings.py)."""
        st = self.state
        done = self.follower.update(st.pose[:2], st.t)
        if not self.endings or self.outcome is not None:
            return
        if done:
            self.outcome = "success"
        elif st.crashed:
            self.outcome, self.reason = "crash", f"collision with {st.crash_with or 'an obstacle'}"
        elif (why := self.stuck.check(st, self.t0, self.tick)) is not None:
            self.outcome, self.reason = "stuck", why
        elif self.drive_time > self.time_limit:
            self.outcome, self.reason = "timeout", f"timeout after {self.time_limit:.0f} s"

    def _sense(self) -> None:
        """Render the sensors due on this tick."""
        camera = lidar = None
        every = self.rates.get("camera")
        if every and self.tick % every == 0:
            with timing.stage("render"):
                camera = self.frame = self.sim.camera()
        every = self.rates.get("lidar")
        if every and self.tick % every == 0:
            with timing.stage("render"):
                lidar = self.scan = self.sim.lidar()
        self.sensors = Sensors(self.tick, self.drive_time, camera, lidar)

    def _goal(self) -> np.ndarray:
        return np.asarray(self.follower.current, float)

    def _distance(self) -> float:
        return float(np.hypot(*(np.asarray(self.state.pose[:2], float) - self._goal())))

    def _observe(self) -> dict:
        f, scan, st, held = self.sensors.camera, self.sensors.lidar, self.state, self._held
        if f is not None:
            held["rgb"] = np.asarray(f.rgb, np.uint8)
            held["depth"] = np.clip(np.asarray(f.depth, np.float32), 0.0, self._far)[..., None]
            if self.gt_traversability:
                held["traversability"] = np.clip(np.asarray(f.traversability, np.float32), 0.0, 1.0)
        if scan is not None:
            held["lidar"] = np.clip(np.asarray(scan.ranges, np.float32), 0.0, self._max_range)
        obs = {"rgb": held["rgb"], "depth": held["depth"], "lidar": held["lidar"],
               "pose": np.array([st.pose[0], st.pose[1], math.remainder(float(st.pose[2]), 2 * math.pi)], np.float32),
               "velocity": np.clip(np.asarray(st.vel[:2], np.float32), -MAX_VELOCITY, MAX_VELOCITY),
               "goal": self._goal().astype(np.float32)}
        if self.gt_traversability:
            obs["traversability"] = held["traversability"]
        return obs

    def _info(self) -> dict:
        st = self.state
        return {"t": self.drive_time, "tick": self.tick, "waypoint": self.follower.index,
                "waypoints": len(self.follower.waypoints), "distance": self.dist, "crashed": bool(st.crashed),
                "crash_with": st.crash_with, "terrain": st.terrain, "world": self.world_spec.name,
                "task": self.task.name, "outcome": self.outcome, "reason": self.reason, "physics": self.physics}
