"""Simulator: the one object later stages use (docs/ARCHITECTURE.md, "Simulator API").

    sim = Simulator(load_world("worlds/lot.json"), SimConfig(renderer="auto"), seed=0)
    state = sim.reset()                 # the first task's start
    state = sim.step(0.5, 0.2, dt=0.1)  # twist for one control period
    frame = sim.camera()                # rgb, depth, segmentation, class_ids, traversability, sky, K, T
    scan = sim.lidar()
    sim.close()

One headless pybullet client (p.DIRECT) per Simulator; every pybullet call names it. The
physics runs at `physics_hz`; a control period `dt` must be a whole number of physics steps.
Same spec + seed + commands -> same trajectory and same images (the sensor noise draws from a
generator seeded by `seed`, restarted by `reset`).

Beyond the contract, read-only for the other stages: `sim.client` (pybullet client id),
`sim.world` (sim/world.py's WorldHandle), `sim.robot` (sim/robot.py's Jackal), `sim.terrain`
(TerrainMap), `sim.body_class` (object uid -> class name), `sim.renderer.active` ("egl" or
"tiny"), `sim.camera_model` / `sim.lidar_model` (sim/sensors.py), `RobotState.contacts` (class
names touching the robot during the last step) and `LidarScan.T_world_lidar` / `.t`.

Physics (sim/robot.py): skid-steer with a yaw-rate PI loop; the terrain's traction under the
robot's centre scales the wheel speeds (mud slows, deep mud / water: traction 0, stuck); grass
tufts (the world's passable bodies) do not collide with the robot but stop LiDAR rays; touching
any body of a solid class is a crash (latched until reset; the physics keeps running).
`stuck`: a non-zero command with under 10 % of it achieved for `stuck_after` seconds.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pybullet as p

from ..errors import UserError
from ..seeding import SeedTree
from .classes import CLASSES, CLASSES_BY_ID, ROBOT_ID, SKY_ID, traction_lut, traversability_lut
from .quiet import quiet_c_output
from .render import Lighting, NoiseSource, Renderer, night_pass, noisy_day_image, paint_sky
from .robot import Jackal, Odometry, RobotConfig
from .sensors import Camera, CameraConfig, Lidar2D, LidarConfig, LidarScan, pixels_to_world
from .world import build_world
from .worldspec import TerrainMap, WorldSpec


@dataclass(frozen=True)
class SimConfig:
    renderer: str = "auto"          # auto | egl | tiny
    physics_hz: float = 240.0       # physics rate; control dt must be a multiple of 1/physics_hz
    max_speed: float = 1.0          # [m/s]
    max_yaw_rate: float = 2.0       # [rad/s]
    image_size: tuple = (240, 424)  # (H, W)
    stuck_after: float = 1.0        # [s] commanded motion without progress before `stuck`

    def __post_init__(self):
        if self.renderer not in ("auto", "egl", "tiny"):
            raise UserError(f"unknown renderer {self.renderer!r} (choose from auto, egl, tiny)")
        if not (isinstance(self.physics_hz, (int, float)) and 30.0 <= self.physics_hz <= 2000.0):
            raise UserError(f"physics_hz must be in [30, 2000], got {self.physics_hz}")
        if not self.max_speed > 0 or not self.max_yaw_rate > 0:
            raise UserError("max_speed and max_yaw_rate must be positive")
        if len(self.image_size) != 2:
            raise UserError(f"image_size must be (H, W), got {self.image_size}")
        if not self.stuck_after > 0:
            raise UserError("stuck_after must be positive")


@dataclass
class CameraFrame:
    rgb: np.ndarray            # (H, W, 3) uint8
    depth: np.ndarray          # (H, W) float32 z-depth [m]; sky = far plane value
    segmentation: np.ndarray   # (H, W) int32 body uid, -1 background/sky
    class_ids: np.ndarray      # (H, W) uint8 class id per pixel (terrain, object class, SKY_ID)
    traversability: np.ndarray # (H, W) float32 ground truth in [0, 1] (sky 0)
    sky: np.ndarray            # (H, W) bool
    K: np.ndarray              # (3, 3)
    T_world_cam: np.ndarray    # (4, 4) OpenCV camera frame -> world
    t: float                   # sim time [s]
    noise: tuple = (0.0, 0.0)  # the camera's noise model (shot, read_std): per-pixel variance
                               # shot * L + read_std^2 of a signal L in [0, 1] (its gain calibration)


@dataclass
class RobotState:
    t: float                   # sim time [s]
    pose: np.ndarray           # (x, y, yaw) ground truth
    odom: np.ndarray           # (x, y, yaw) wheel odometry (drifts where the wheels slip)
    cmd: np.ndarray            # (v, w) commanded, after the speed limits
    vel: np.ndarray            # (v, w) achieved, body frame
    crashed: bool              # touched a solid object since reset (latched)
    crash_with: str | None     # class of the first solid object touched
    stuck: bool                # commanded motion without progress for stuck_after seconds
    terrain: str               # terrain class under the robot's centre
    contacts: list = field(default_factory=list)   # class names touching the robot now


# ----------------------------------------------------------------------------- the simulator

class Simulator:
    def __init__(self, spec: WorldSpec, config: SimConfig = SimConfig(), seed: int = 0):
        if not isinstance(seed, (int, np.integer)) or seed < 0:
            raise UserError(f"seed must be a non-negative integer, got {seed!r}")
        self.spec = spec
        self.config = config
        self.seed = int(seed)
        with quiet_c_output():                   # (sim/quiet.py)
            self.client = p.connect(p.DIRECT)
        if self.client < 0:
            raise RuntimeError("pybullet could not open a DIRECT client")
        try:
            self._setup()
        except BaseException:
            self.close()
            raise

    def _setup(self) -> None:
        c, cfg = self.client, self.config
        self.lighting = Lighting.from_spec(self.spec.lighting)
        self.renderer = Renderer(c, cfg.renderer)
        p.setGravity(0, 0, -9.81, physicsClientId=c)
        p.setTimeStep(1.0 / cfg.physics_hz, physicsClientId=c)
        p.setPhysicsEngineParameter(deterministicOverlappingPairs=1, physicsClientId=c)
        self.world = build_world(c, self.spec)          # sim/world.py (static bodies)
        self.terrain: TerrainMap = self.world.terrain
        # object bodies -> class name; ground tiles ("ground") are looked up in the TerrainMap
        self.body_class: dict[int, str] = {u: k for u, k in self.world.body_class.items() if k in CLASSES}
        self.robot = Jackal(c, RobotConfig(max_speed=cfg.max_speed, max_yaw_rate=cfg.max_yaw_rate))
        self.passable = set(self.world.passable_uids)
        for uid in sorted(self.passable):
            self.robot.ignore_collisions_with(uid)
        H, W = (int(v) for v in cfg.image_size)
        self.camera_model = Camera(CameraConfig(height=H, width=W))
        self.lidar_model = Lidar2D(LidarConfig())
        # per-uid lookup tables for the ground truth: class id; ground (terrain) bodies = 255
        n = max([self.robot.uid, *self.body_class]) + 1
        self._uid_class = np.full(n, 255, np.uint8)
        for uid, name in self.body_class.items():
            self._uid_class[uid] = CLASSES[name].id
        self._uid_class[self.robot.uid] = ROBOT_ID
        self._trav_lut = np.asarray(traversability_lut(), np.float32)
        self._traction_lut = np.asarray(traction_lut(), np.float32)
        self._substeps_cache: dict[float, int] = {}
        self.reset()

    # ------------------------------------------------------------------ episode
    def reset(self, pose=None) -> RobotState:
        """Robot at `pose` (x, y, yaw), default the first task's start; clocks and flags cleared."""
        if pose is None:
            pose = self.spec.task().start
        pose = self._check_pose(pose)
        self.robot.reset(pose, z=0.0)
        for _ in range(2):   # settle the wheels on the ground
            p.stepSimulation(physicsClientId=self.client)
        self.t = 0.0
        self.odometry = Odometry(pose)
        self.cmd = np.zeros(2)
        self.crashed = False
        self.crash_with: str | None = None
        self._stuck_time = 0.0
        self._contacts: list[str] = []
        self._noise = NoiseSource(SeedTree(self.seed).generator("sim/camera_noise"))
        return self.state()

    def snapshot(self) -> dict:
        """Everything needed to go on from here in another process (docs/ARCHITECTURE.md, "Resume"):
        pybullet's own state as a .bullet file (positions, velocities and the contact cache the
        solver warm-starts from, so a restored world steps bit for bit as this one would), the
        clocks, the odometry, the latched flags, the yaw loop and the camera noise generator."""
        import os
        import tempfile

        fd, tmp = tempfile.mkstemp(suffix=".bullet")
        os.close(fd)
        try:
            p.saveBullet(tmp, physicsClientId=self.client)
            with open(tmp, "rb") as f:
                bullet = f.read()
        finally:
            os.unlink(tmp)
        return {"bullet": bullet, "t": self.t, "odometry": self.odometry, "cmd": self.cmd.copy(),
                "crashed": self.crashed, "crash_with": self.crash_with, "stuck_time": self._stuck_time,
                "contacts": list(self._contacts), "noise": self._noise, "yaw_i": self.robot._yaw_i,
                "wheel_targets": tuple(self.robot.wheel_targets)}

    def restore(self, snap: dict) -> RobotState:
        """Put this simulator (same spec and config) in the state `snapshot` saved; the state there."""
        import os
        import tempfile

        fd, tmp = tempfile.mkstemp(suffix=".bullet")
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(snap["bullet"])
            p.restoreState(fileName=tmp, physicsClientId=self.client)
        finally:
            os.unlink(tmp)
        self.t = float(snap["t"])
        self.odometry = snap["odometry"]
        self.cmd = np.array(snap["cmd"], float)
        self.crashed, self.crash_with = bool(snap["crashed"]), snap["crash_with"]
        self._stuck_time = float(snap["stuck_time"])
        self._contacts = list(snap["contacts"])
        self._noise = snap["noise"]
        self.robot._yaw_i = float(snap["yaw_i"])
        self.robot.wheel_targets = tuple(snap["wheel_targets"])
        return self.state()

    def _check_pose(self, pose) -> tuple[float, float, float]:
        try:
            x, y, yaw = (float(v) for v in pose)
        except (TypeError, ValueError):
            raise UserError(f"a pose is (x, y, yaw), got {pose!r}") from None
        if not all(math.isfinite(v) for v in (x, y, yaw)):
            raise UserError(f"pose must be finite, got {pose!r}")
        return x, y, yaw

    def substeps(self, dt: float) -> int:
        """Physics steps per control period dt; UserError unless dt is a whole number of them."""
        if dt in self._substeps_cache:
            return self._substeps_cache[dt]
        n = dt * self.config.physics_hz
        if not (dt > 0 and abs(n - round(n)) < 1e-6 and round(n) >= 1):
            raise UserError(f"control dt {dt} s is not a multiple of the physics step "
                            f"1/{self.config.physics_hz:g} s")
        self._substeps_cache[dt] = int(round(n))
        return self._substeps_cache[dt]

    def traction_here(self) -> tuple[str, float]:
        x, y = self.robot.position()[:2]
        cid = int(self.terrain.class_at(x, y))
        return CLASSES_BY_ID[cid].name, float(self._traction_lut[cid])

    def step(self, v: float, w: float, dt: float = 0.1) -> RobotState:
        """Drive with twist (v [m/s], w [rad/s]) for dt seconds; returns the state after it."""
        n = self.substeps(dt)
        if not (math.isfinite(v) and math.isfinite(w)):
            raise UserError(f"twist must be finite, got ({v}, {w})")
        v, w = self.robot.clamp(v, w)
        self.cmd = np.array([v, w])
        h = 1.0 / self.config.physics_hz
        touching: set[str] = set()
        for _ in range(n):
            _, traction = self.traction_here()
            self.robot.command(v, w, traction, h)
            p.stepSimulation(physicsClientId=self.client)
            self.odometry.update(v, w, h)
            for uid in self.robot.contacts():
                name = self.body_class.get(uid)
                if name is None:
                    continue
                touching.add(name)
                if CLASSES[name].solid and not self.crashed:
                    self.crashed, self.crash_with = True, name
        self.t += n * h
        self._contacts = sorted(touching)
        vel = self.robot.velocity()
        commanded = abs(v) > 0.05 or abs(w) > 0.1
        progress = abs(vel[0]) > 0.1 * abs(v) + 0.01 or abs(vel[1]) > 0.1 * abs(w) + 0.02
        self._stuck_time = self._stuck_time + n * h if (commanded and not progress) else 0.0
        return self.state()

    def state(self) -> RobotState:
        terrain, _ = self.traction_here()
        return RobotState(
            t=self.t, pose=self.robot.pose(), odom=self.odometry.pose.copy(), cmd=self.cmd.copy(),
            vel=self.robot.velocity(), crashed=self.crashed, crash_with=self.crash_with,
            stuck=self._stuck_time >= self.config.stuck_after - 1e-9, terrain=terrain,
            contacts=list(self._contacts),
        )

    # ------------------------------------------------------------------ sensors
    def camera(self) -> CameraFrame:
        T_world_cam = Camera.T_world_cam_from_link(self.robot.link_pose("camera_link"))
        return self._render(T_world_cam)

    def camera_at(self, pose) -> CameraFrame:
        """The camera frame with the robot teleported to `pose` (x, y, yaw). The robot's pose,
        velocity and wheel states are put back before anything steps: a drive continues as if
        nothing happened up to round-off (~1e-11 m over 2 s, tests/sim/test_simulator.py), and
        the same calls give the same trajectory bit for bit. (saveState/restoreState would be
        exact but costs ~12 ms per frame on the lot world.)"""
        x, y, yaw = self._check_pose(pose)
        c, uid = self.client, self.robot.uid
        pos, orn = p.getBasePositionAndOrientation(uid, physicsClientId=c)
        lin, ang = p.getBaseVelocity(uid, physicsClientId=c)
        joints = [p.getJointState(uid, j, physicsClientId=c)[:2] for j in self.robot.wheels]
        try:
            p.resetBasePositionAndOrientation(uid, [x, y, self.robot.config.wheel_radius + 0.001],
                                              p.getQuaternionFromEuler([0, 0, yaw]), physicsClientId=c)
            T_world_cam = Camera.T_world_cam_from_link(self.robot.link_pose("camera_link"))
            frame = self._render(T_world_cam)
        finally:
            p.resetBasePositionAndOrientation(uid, pos, orn, physicsClientId=c)
            p.resetBaseVelocity(uid, lin, ang, physicsClientId=c)
            for j, (q, qd) in zip(self.robot.wheels, joints):
                p.resetJointState(uid, j, q, qd, physicsClientId=c)
        return frame

    def _render(self, T_world_cam: np.ndarray) -> CameraFrame:
        cam = self.camera_model
        H, W = cam.shape
        rgb, zbuf, raw = self.renderer.render(W, H, cam.view_matrix(T_world_cam), cam.projection_matrix,
                                              self.lighting.pybullet_light())
        depth = cam.depth_from_zbuffer(zbuf)
        seg = np.where(raw >= 0, raw & 0xFFFFFF, -1).astype(np.int32)
        sky = seg < 0
        P = cam.points_world(depth, T_world_cam)
        # class per pixel: object classes from the segmentation, terrain under ground pixels
        lut = self._uid_class
        cls = lut[np.clip(seg, 0, len(lut) - 1)]
        cls[seg >= len(lut)] = 255
        ground = (cls == 255) & ~sky
        cls[ground] = self.terrain.class_at(P[..., 0][ground], P[..., 1][ground])
        cls[sky] = SKY_ID
        trav = self._trav_lut[cls]
        trav[sky] = 0.0
        if self.lighting.night:
            cam_pos, cam_axis = T_world_cam[:3, 3], T_world_cam[:3, 2]
            rgb = night_pass(rgb, depth, sky, P, cam_pos, cam_axis, self.lighting, self._noise)
        else:
            paint_sky(rgb, sky, P - T_world_cam[:3, 3], self.lighting.sky_color)
            rgb = noisy_day_image(rgb, self.lighting, self._noise)
        return CameraFrame(rgb=rgb, depth=depth, segmentation=seg, class_ids=cls.astype(np.uint8),
                           traversability=trav.astype(np.float32), sky=sky, K=cam.K.copy(),
                           T_world_cam=T_world_cam, t=self.t,
                           noise=(self.lighting.shot, self.lighting.read_std) if self._noise is not None else (0.0, 0.0))

    def lidar(self) -> LidarScan:
        return self.lidar_model.scan(self.client, self.robot.link_pose("lidar_link"),
                                     ignore_uid=self.robot.uid, t=self.t)

    def pixel_to_world(self, frame: CameraFrame, x, y) -> np.ndarray:
        """World points (N, 3) of pixels (x = column, y = row) of `frame`; NaN outside the image."""
        return pixels_to_world(frame.depth, frame.K, frame.T_world_cam, x, y)

    # ------------------------------------------------------------------ lifetime
    def close(self) -> None:
        if getattr(self, "client", -1) < 0:
            return
        if getattr(self, "renderer", None) is not None:
            self.renderer.close()
        try:
            with quiet_c_output():
                p.disconnect(physicsClientId=self.client)
        except Exception:  # noqa: BLE001 - already disconnected
            pass
        self.client = -1

    def __enter__(self) -> Simulator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001
            pass
