"""The Clearpath Jackal in a pybullet client: skid-steer twist control, traction, odometry, contacts.

    robot = Jackal(client, RobotConfig())
    robot.reset((x, y, yaw))
    robot.command(v, w, traction=1.0)   # before every physics step
    p.stepSimulation(physicsClientId=client)
    robot.pose(), robot.velocity(), robot.contacts()

Skid-steer: a twist (v, w) becomes left/right wheel speeds (v -/+ w * track / 2) / r, driven by
velocity motors. Bullet's friction makes a skid-steer turn slip a lot and unevenly (the achieved
yaw rate was ~0.25-0.5 of the command and oscillated with the wheel angle), so the wheels use a
reduced friction along the axle (anisotropic friction, isotropic cone friction off) and a PI loop
on the achieved yaw rate corrects the wheel-speed difference (measured: within ~5 % of the
command on flat ground, tests/sim/test_robot.py).

Traction (sim/classes.py) scales the wheel speeds the robot can realise on its ground; the wheel
odometry integrates the *commanded* wheel speeds, so it drifts where the wheels slip (mud).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as p

from ..errors import UserError

JACKAL_URDF = Path(__file__).resolve().parents[2] / "assets" / "jackal" / "jackal.urdf"
WHEEL_JOINTS = ("front_left_wheel_joint", "front_right_wheel_joint",
                "rear_left_wheel_joint", "rear_right_wheel_joint")
LEFT = (True, False, True, False)   # which of WHEEL_JOINTS are on the left side


@dataclass(frozen=True)
class RobotConfig:
    max_speed: float = 1.0          # [m/s] |v| limit
    max_yaw_rate: float = 2.0       # [rad/s] |w| limit
    wheel_radius: float = 0.098     # [m]
    track: float = 0.37             # [m] left-right wheel distance
    wheel_torque: float = 40.0      # [N m] motor limit per wheel
    wheel_friction: float = 1.0     # lateral friction coefficient of the tyres
    axle_friction_ratio: float = 0.3  # friction along the axle relative to rolling direction
    yaw_kp: float = 1.0             # yaw-rate PI: proportional gain [-]
    yaw_ki: float = 5.0             # integral gain [1/s]
    yaw_i_limit: float = 2.0        # integrator clamp [rad]

    def __post_init__(self):
        for name in ("max_speed", "max_yaw_rate", "wheel_radius", "track", "wheel_torque"):
            if not getattr(self, name) > 0:
                raise UserError(f"robot config: {name} must be positive, got {getattr(self, name)}")
        if not 0 < self.axle_friction_ratio <= 1:
            raise UserError("robot config: axle_friction_ratio must be in (0, 1]")


def twist_to_wheels(v: float, w: float, track: float, wheel_radius: float) -> tuple[float, float]:
    """Skid-steer kinematics: (v [m/s], w [rad/s]) -> (left, right) wheel speeds [rad/s]."""
    return (v - w * track / 2) / wheel_radius, (v + w * track / 2) / wheel_radius


def wrap_angle(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class Odometry:
    """Wheel odometry: integrates the twist the wheels were commanded to turn (unicycle, midpoint)."""

    def __init__(self, pose=(0.0, 0.0, 0.0)):
        self.pose = np.array(pose, dtype=float)

    def update(self, v: float, w: float, dt: float) -> np.ndarray:
        x, y, yaw = self.pose
        mid = yaw + 0.5 * w * dt
        self.pose = np.array([x + v * dt * math.cos(mid), y + v * dt * math.sin(mid),
                              wrap_angle(yaw + w * dt)])
        return self.pose


class Jackal:
    """One Jackal body in `client`; every call names the client."""

    def __init__(self, client: int, config: RobotConfig = RobotConfig(), urdf: str | Path = JACKAL_URDF):
        self.client = client
        self.config = config
        urdf = Path(urdf)
        if not urdf.is_file():
            raise UserError(f"Jackal URDF {str(urdf)!r} is missing (run tools/make_jackal.py)")
        self.uid = p.loadURDF(str(urdf), [0, 0, config.wheel_radius + 0.002], [0, 0, 0, 1],
                              physicsClientId=client)
        names = {}
        for j in range(p.getNumJoints(self.uid, physicsClientId=client)):
            info = p.getJointInfo(self.uid, j, physicsClientId=client)
            names[info[1].decode()] = j
            names[info[12].decode()] = j        # link name -> same index
        self.wheels = [names[n] for n in WHEEL_JOINTS]
        self.link_index = names                  # "camera_link", "lidar_link", ...
        self.num_links = p.getNumJoints(self.uid, physicsClientId=client)
        p.setPhysicsEngineParameter(enableConeFriction=0, physicsClientId=client)
        k = config.axle_friction_ratio
        for j in self.wheels:
            p.changeDynamics(self.uid, j, lateralFriction=config.wheel_friction, rollingFriction=0.0,
                             spinningFriction=0.0, anisotropicFriction=[1.0, k, 1.0],
                             physicsClientId=client)
        for j in self.wheels:  # release the default velocity motors before we drive them
            p.setJointMotorControl2(self.uid, j, p.VELOCITY_CONTROL, targetVelocity=0, force=0,
                                    physicsClientId=client)
        self._yaw_i = 0.0
        self.wheel_targets = (0.0, 0.0)

    # ------------------------------------------------------------------ pose and velocity
    def reset(self, pose, z: float = 0.0) -> None:
        """Place the robot at (x, y, yaw) with its wheels on ground height `z`, at rest."""
        x, y, yaw = (float(v) for v in pose)
        q = p.getQuaternionFromEuler([0, 0, yaw])
        p.resetBasePositionAndOrientation(self.uid, [x, y, z + self.config.wheel_radius + 0.001], q,
                                          physicsClientId=self.client)
        p.resetBaseVelocity(self.uid, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)
        for j in self.wheels:
            p.resetJointState(self.uid, j, 0.0, 0.0, physicsClientId=self.client)
        self._yaw_i = 0.0
        self.command(0.0, 0.0)

    def position(self) -> np.ndarray:
        pos, _ = p.getBasePositionAndOrientation(self.uid, physicsClientId=self.client)
        return np.array(pos)

    def pose(self) -> np.ndarray:
        """Ground-truth (x, y, yaw)."""
        pos, q = p.getBasePositionAndOrientation(self.uid, physicsClientId=self.client)
        yaw = p.getEulerFromQuaternion(q)[2]
        return np.array([pos[0], pos[1], yaw])

    def velocity(self) -> np.ndarray:
        """Achieved (v, w) in the body frame: forward speed [m/s], yaw rate [rad/s]."""
        lin, ang = p.getBaseVelocity(self.uid, physicsClientId=self.client)
        _, q = p.getBasePositionAndOrientation(self.uid, physicsClientId=self.client)
        yaw = p.getEulerFromQuaternion(q)[2]
        return np.array([lin[0] * math.cos(yaw) + lin[1] * math.sin(yaw), ang[2]])

    def link_pose(self, link: str) -> np.ndarray:
        """4x4 world transform of a link frame (URDF frame, x forward, z up)."""
        st = p.getLinkState(self.uid, self.link_index[link], computeForwardKinematics=True,
                            physicsClientId=self.client)
        T = np.eye(4)
        T[:3, :3] = np.array(p.getMatrixFromQuaternion(st[5])).reshape(3, 3)
        T[:3, 3] = st[4]
        return T

    # ------------------------------------------------------------------ control
    def clamp(self, v: float, w: float) -> tuple[float, float]:
        c = self.config
        return (float(np.clip(v, -c.max_speed, c.max_speed)),
                float(np.clip(w, -c.max_yaw_rate, c.max_yaw_rate)))

    def command(self, v: float, w: float, traction: float = 1.0, dt: float = 0.0) -> None:
        """Set the wheel motors for the twist (v, w) on ground of `traction`; call every physics
        step with its dt so the yaw-rate PI loop runs (dt = 0 sets the feed-forward only)."""
        c = self.config
        traction = float(np.clip(traction, 0.0, 1.0))
        v_t, w_t = traction * v, traction * w
        if traction <= 0.0 or dt <= 0.0:
            self._yaw_i = 0.0 if traction <= 0.0 else self._yaw_i
            w_eff = w_t + (c.yaw_ki * self._yaw_i if traction > 0 else 0.0)
        else:
            err = w_t - self.velocity()[1]
            self._yaw_i = float(np.clip(self._yaw_i + err * dt, -c.yaw_i_limit, c.yaw_i_limit))
            w_eff = w_t + c.yaw_kp * err + c.yaw_ki * self._yaw_i
        left, right = twist_to_wheels(v_t, w_eff, c.track, c.wheel_radius)
        self.wheel_targets = (left, right)
        for j, is_left in zip(self.wheels, LEFT):
            p.setJointMotorControl2(self.uid, j, p.VELOCITY_CONTROL,
                                    targetVelocity=left if is_left else right,
                                    force=c.wheel_torque, physicsClientId=self.client)

    # ------------------------------------------------------------------ contacts
    def contacts(self) -> list[int]:
        """Uids of the other bodies touching the robot now (sorted, unique)."""
        pts = p.getContactPoints(bodyA=self.uid, physicsClientId=self.client)
        return sorted({pt[2] for pt in pts if pt[2] != self.uid})

    def ignore_collisions_with(self, body_uid: int) -> None:
        """Let the robot drive through `body_uid` (tall grass); rays still hit it."""
        for link in range(-1, self.num_links):
            p.setCollisionFilterPair(self.uid, body_uid, link, -1, 0, physicsClientId=self.client)
