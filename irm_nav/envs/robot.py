"""The Pioneer 3-DX: its dimensions, the action -> (v, w) map, differential-drive kinematics,
and the two dynamics modes built from assets/p3dx.xml.

`wheeled` is the model as written in the XML (free base, wheel hinges on velocity servos,
wheel-floor contacts). `planar` replaces the free base with slide-x / slide-y / hinge-yaw
joints on velocity servos whose set-points are re-aimed along the robot's heading at every
physics step, so the base can only move where it points: the differential-drive (no side
slip) constraint, without contacts.
"""

from __future__ import annotations

import mujoco
import numpy as np
from jax import numpy as jp

# Dimensions shared with assets/p3dx.xml (sources in its header comment).
WHEEL_RADIUS = 0.0975  # m
WHEEL_SEPARATION = 0.33  # m, between wheel centres
FOOTPRINT_CENTER = (-0.04, 0.0)  # m, in the body frame (axle midpoint at the origin)
FOOTPRINT_HALF = (0.2275, 0.1905)  # m, half length and half width: 0.455 x 0.381 m
PLANAR_JOINTS = ("base_x", "base_y", "base_yaw")
WHEEL_JOINTS = ("wheel_left", "wheel_right")

# Velocity-servo gains of the planar base: force = kv * (set-point - velocity). With the
# implicitfast integrator these are integrated implicitly, so a 10 ms time constant
# (kv = inertia / 0.01 s) is stable at any of our physics steps.
SERVO_TIME_CONSTANT = 0.01  # s


def action_to_command(action: jp.ndarray, v_max: float, w_max: float) -> tuple[jp.ndarray, jp.ndarray]:
    """Maps an action in [-1, 1]^2 to (v, w): v in [0, v_max] (never backwards), w in [-w_max, w_max]."""
    action = jp.clip(action, -1.0, 1.0)
    v = (action[..., 0] + 1.0) * 0.5 * v_max
    w = action[..., 1] * w_max
    return v, w


def ramp(setpoint: jp.ndarray, target: jp.ndarray, max_step: jp.ndarray) -> jp.ndarray:
    """Moves a (v, w) set-point toward the command by at most `max_step` per component:
    the acceleration limits a P3DX's motor controller applies to every command."""
    return setpoint + jp.clip(target - setpoint, -max_step, max_step)


def wheel_speeds(v: jp.ndarray, w: jp.ndarray) -> jp.ndarray:
    """Differential-drive inverse kinematics: body (v, w) -> (left, right) wheel speeds in rad/s."""
    half = 0.5 * WHEEL_SEPARATION
    return jp.stack([(v - w * half) / WHEEL_RADIUS, (v + w * half) / WHEEL_RADIUS], axis=-1)


def unicycle_pose(x0: float, y0: float, yaw0: float, v: float, w: float, t: float) -> np.ndarray:
    """Exact differential-drive (unicycle) pose after driving (v, w) for t seconds from a pose."""
    if abs(w) < 1e-12:
        return np.array([x0 + v * t * np.cos(yaw0), y0 + v * t * np.sin(yaw0), yaw0])
    yaw = yaw0 + w * t
    return np.array([x0 + v / w * (np.sin(yaw) - np.sin(yaw0)), y0 - v / w * (np.cos(yaw) - np.cos(yaw0)), yaw])


def make_planar(spec: mujoco.MjSpec) -> None:
    """Edits a scene spec in place: free base -> planar base on velocity servos, no contacts.

    The servos' force and torque bounds are what the two wheel servos can give together, so
    both modes accelerate alike."""
    wheel_torque = float(spec.actuator(WHEEL_JOINTS[0]).forcerange[1])
    force = 2.0 * wheel_torque / WHEEL_RADIUS
    limits = (force, force, force * 0.5 * WHEEL_SEPARATION)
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
