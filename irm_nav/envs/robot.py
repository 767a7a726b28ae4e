"""The robots: each one's constants in one table (`ROBOTS`), the action -> (v, w) map,
differential-drive kinematics, and the two dynamics modes built from a robot's MJCF file.

`wheeled` is the model as written in the XML (free base, wheel hinges on velocity servos,
wheel-floor contacts). `planar` replaces the free base with slide-x / slide-y / hinge-yaw
joints on velocity servos whose set-points are re-aimed along the robot's heading at every
physics step, so the base can only move where it points: the differential-drive (no side
slip) constraint, without contacts.

Every robot's MJCF file uses the same names (body `base`, joint `base_free`, wheel hinges and
servos `wheel_left` / `wheel_right`, their contact geoms, sites `footprint` and `lidar`), so
the code below and the environment drive any of them from its `RobotSpec`.
"""

from __future__ import annotations

import dataclasses
from typing import Literal, get_args

import mujoco
import numpy as np
from jax import numpy as jp

from irm_nav.typed_config import ConfigError

RobotName = Literal["p3dx", "turtlebot3"]
ROBOT_NAMES = get_args(RobotName)
PLANAR_JOINTS = ("base_x", "base_y", "base_yaw")
WHEEL_JOINTS = ("wheel_left", "wheel_right")

# Velocity-servo gains of the planar base: force = kv * (set-point - velocity). With the
# implicitfast integrator these are integrated implicitly, so a 10 ms time constant
# (kv = inertia / 0.01 s) is stable at any of our physics steps, for either robot's inertia.
SERVO_TIME_CONSTANT = 0.01  # s


@dataclasses.dataclass(frozen=True)
class RobotSpec:
    """One robot: its MJCF file under assets/ and the dimensions the code reads (the same
    numbers as the file, whose header gives their sources), and `defaults`: the environment
    fields (NavConfig) whose values are the robot's own, its speed and acceleration limits,
    its lidar, the start and goal clearances its footprint needs, and the goal distances
    its speed covers in an episode."""

    name: str
    mjcf: str  # the robot's file under assets/, included by the scenes in place of p3dx.xml
    wheel_radius: float  # m
    wheel_separation: float  # m, between wheel centres
    footprint_center: tuple[float, float]  # m, in the body frame (axle midpoint at the origin)
    footprint_half: tuple[float, float]  # m, half length and half width
    defaults: dict = dataclasses.field(hash=False, compare=False)  # NavConfig field -> the robot's value

    @property
    def reach(self) -> float:
        """Distance (m) from the axle midpoint to the footprint's farthest corner: what a turn
        on the spot sweeps."""
        return float(np.hypot(abs(self.footprint_center[0]) + self.footprint_half[0], abs(self.footprint_center[1]) + self.footprint_half[1]))


# Pioneer 3-DX (assets/p3dx.xml). Its defaults are the paper's: v in [0, 1] m/s, w in
# [-1, 1] rad/s, a SICK LMS200-like 180-degree 10 m lidar at 1 degree.
P3DX = RobotSpec(
    name="p3dx",
    mjcf="p3dx.xml",
    wheel_radius=0.0975,
    wheel_separation=0.33,
    footprint_center=(-0.04, 0.0),
    footprint_half=(0.2275, 0.1905),  # 0.455 x 0.381 m
    defaults=dict(
        v_max=1.0, w_max=1.0, accel_max=2.5, alpha_max=10.0,
        lidar_beams=180, lidar_fov_deg=180.0, lidar_max_range=10.0, lidar_min_range=0.0,
        start_clearance=0.45, goal_clearance=0.45,  # reach 0.33 m + 0.12 m
        goal_dist_max=6.0,
    ),
)

# TurtleBot3 Burger (assets/turtlebot3_burger.xml). Speeds are its published maxima (0.22 m/s,
# 2.84 rad/s); accelerations those of ROBOTIS's navigation parameters for the Burger
# (turtlebot3_navigation2, burger.yaml: acc_lim_x 2.5, acc_lim_theta 3.2); the lidar is the
# LDS-01: 360 beams over 360 degrees, 0.12-3.5 m (returns nearer than 0.12 m are lost).
# At 0.22 m/s a 300-step (30 s) episode drives at most 6.6 m, so goals are drawn at most
# 3 m away (2.2x that reach for the detours and turns of a maze; the P3DX's 6 m would be
# out of reach for most pairs that need a detour). docs/ROBOTS.md.
TURTLEBOT3 = RobotSpec(
    name="turtlebot3",
    mjcf="turtlebot3_burger.xml",
    wheel_radius=0.033,
    wheel_separation=0.160,
    footprint_center=(-0.032, 0.0),
    footprint_half=(0.069, 0.089),  # 0.138 x 0.178 m
    defaults=dict(
        v_max=0.22, w_max=2.84, accel_max=2.5, alpha_max=3.2,
        lidar_beams=360, lidar_fov_deg=360.0, lidar_max_range=3.5, lidar_min_range=0.12,
        start_clearance=0.25, goal_clearance=0.25,  # reach 0.135 m + 0.115 m
        goal_dist_max=3.0,
    ),
)

ROBOTS: dict[str, RobotSpec] = {spec.name: spec for spec in (P3DX, TURTLEBOT3)}
assert tuple(ROBOTS) == ROBOT_NAMES, "RobotName lists the robots of ROBOTS"
FOLLOWING = tuple(P3DX.defaults)  # the NavConfig fields whose defaults are the robot's
assert all(tuple(spec.defaults) == FOLLOWING for spec in ROBOTS.values()), "every robot gives every following field"


def get(name: str) -> RobotSpec:
    """The robot `name`; a one-line ConfigError naming the robots otherwise."""
    if name not in ROBOTS:
        raise ConfigError(f"unknown robot {name!r}; choose one of: {', '.join(ROBOTS)}")
    return ROBOTS[name]


def action_to_command(action: jp.ndarray, v_max: float, w_max: float) -> tuple[jp.ndarray, jp.ndarray]:
    """Maps an action in [-1, 1]^2 to (v, w): v in [0, v_max] (never backwards), w in [-w_max, w_max]."""
    action = jp.clip(action, -1.0, 1.0)
    v = (action[..., 0] + 1.0) * 0.5 * v_max
    w = action[..., 1] * w_max
    return v, w


def ramp(setpoint: jp.ndarray, target: jp.ndarray, max_step: jp.ndarray) -> jp.ndarray:
    """Moves a (v, w) set-point toward the command by at most `max_step` per component:
    the acceleration limits a robot's motor controller applies to every command."""
    return setpoint + jp.clip(target - setpoint, -max_step, max_step)


def wheel_speeds(v: jp.ndarray, w: jp.ndarray, robot: RobotSpec) -> jp.ndarray:
    """Differential-drive inverse kinematics: body (v, w) -> (left, right) wheel speeds in rad/s."""
    half = 0.5 * robot.wheel_separation
    return jp.stack([(v - w * half) / robot.wheel_radius, (v + w * half) / robot.wheel_radius], axis=-1)


def unicycle_pose(x0: float, y0: float, yaw0: float, v: float, w: float, t: float) -> np.ndarray:
    """Exact differential-drive (unicycle) pose after driving (v, w) for t seconds from a pose."""
    if abs(w) < 1e-12:
        return np.array([x0 + v * t * np.cos(yaw0), y0 + v * t * np.sin(yaw0), yaw0])
    yaw = yaw0 + w * t
    return np.array([x0 + v / w * (np.sin(yaw) - np.sin(yaw0)), y0 - v / w * (np.cos(yaw) - np.cos(yaw0)), yaw])


def make_planar(spec: mujoco.MjSpec, robot: RobotSpec) -> None:
    """Edits a scene spec in place: free base -> planar base on velocity servos, no contacts.

    The servos' force and torque bounds are what the two wheel servos can give together, so
    both modes accelerate alike."""
    wheel_torque = float(spec.actuator(WHEEL_JOINTS[0]).forcerange[1])
    force = 2.0 * wheel_torque / robot.wheel_radius
    limits = (force, force, force * 0.5 * robot.wheel_separation)
    for name in WHEEL_JOINTS:
        spec.delete(spec.actuator(name))
        spec.delete(spec.joint(name))
    spec.delete(spec.joint("base_free"))
    base = spec.body("base")
    for name, kind, axis in zip(
        PLANAR_JOINTS,
        (mujoco.mjtJoint.mjJNT_SLIDE, mujoco.mjtJoint.mjJNT_SLIDE, mujoco.mjtJoint.mjJNT_HINGE),
        ([1, 0, 0], [0, 1, 0], [0, 0, 1]),
    ):
        base.add_joint(name=name, type=kind, axis=axis)
    # Gains need the compiled mass and yaw inertia of the robot. The base's own mass is
    # moved onto the yaw axis: with the centre of mass off the axis, the inertial coupling
    # between the slides and the hinge turned the servos' chase of a rotating velocity
    # set-point into a 0.7 % yaw-rate error. The planar model keeps mass and yaw inertia;
    # the wheeled model keeps the true mass distribution.
    model = spec.compile()
    body = model.body("base").id
    mass = model.body_subtreemass[body]
    yaw_inertia = _subtree_yaw_inertia(model, body)
    base.explicitinertial = True
    base.mass = float(model.body_mass[body])
    base.ipos = [0.0, 0.0, float(model.body_ipos[body][2])]
    base.iquat = [1.0, 0.0, 0.0, 0.0]
    own_yaw = yaw_inertia - _subtree_yaw_inertia(model, body, own=False)
    base.inertia = [float(model.body_inertia[body].max()), float(model.body_inertia[body].max()), float(own_yaw)]
    for name, inertia, limit in zip(PLANAR_JOINTS, (mass, mass, yaw_inertia), limits):
        actuator = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        actuator.set_to_velocity(kv=float(inertia / SERVO_TIME_CONSTANT))
        actuator.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        actuator.forcerange = [-limit, limit]
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT


def _subtree_yaw_inertia(model: mujoco.MjModel, root: int, own: bool = True) -> float:
    """Moment of inertia about the world z axis through the root body's origin, at the zero
    pose, of the root's subtree (without the root body itself if not `own`)."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    origin = data.xpos[root]
    total = 0.0
    for body in range(model.nbody):
        b, inside = body, False
        while b > 0:
            inside |= b == root
            b = model.body_parentid[b]
        if not inside or (body == root and not own):
            continue
        rot = data.ximat[body].reshape(3, 3)
        inertia = rot @ np.diag(model.body_inertia[body]) @ rot.T
        offset = data.xipos[body][:2] - origin[:2]
        total += inertia[2, 2] + model.body_mass[body] * float(offset @ offset)
    return total
