"""A sensor_msgs/LaserScan, the robot's pose, the goal and the previous command -> the
observation the policy was trained on (`observation`), built by the simulator's own
`irm_nav.envs.observation.build`.

The sectors. A ray at index i of the scan points at angle_min + i * angle_increment in the
scanner's frame, and at that plus `mount_yaw` (the scanner's yaw on the base, positive to the
left) in the robot's; 0 is straight ahead. Rays inside the policy's field of view
[-fov/2, fov/2] fall into its n_bins equal sectors exactly as the training beams do
(sensors.make_lidar's assignment, `sector_of`), and each sector reads the minimum over its
rays. Increasing and decreasing scans (a negative increment) are the same rays in another
order. The scan must cover the whole field of view: no angle of it further than one
increment from a ray, and every sector holding a ray; otherwise `ScanError`, one line.

The readings (REP 117's conventions for LaserScan):
  +inf, NaN, a value below range_min or above range_max   a lost return: the training
      lidar's max range, as a beam that hit nothing or dropped out read in training
      (NaN is REP 117's erroneous detection, and drivers report an invalid echo below range_min)
  -inf (REP 117: an object too close to measure)           range_min: the nearest distance
      the scanner resolves, so that a touching obstacle reads near, not free
  any other value                                          the value, clipped to [0, max range]
and then, as the training lidar loses returns nearer than its lidar_min_range (the LDS-01's
0.12 m), a reading below the contract's lidar_min_range is lost too: it reads max range.
A scanner whose range_max lies below the training max range never reads between the two.

Where the rays sit: the training lidar's beams are centred in equal slices of its fov
(sensors.beam_angles: 1 degree apart at -89.5, ..., 89.5 for 180 beams over 180 degrees). A
scan whose rays sit at those angles (a 1-degree scanner whose rays are centred in 1-degree
slices, e.g. angle_min = -134.5 deg over 270 degrees) gives the training sectors exactly.
Rays at other angles give the minimum over other rays: a scan holding the training angles and
more (0.5 degrees from -135) reads each sector at most what training read, and at least the
range of the nearest-reading ray's neighbour at a training angle less the step between them.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import numpy as np
from jax import numpy as jp

from irm_nav.envs import observation as training_observation
from irm_nav.deploy.contract import Contract


class ScanError(ValueError):
    """A scan the policy cannot read (one line: what is wrong and what it needs)."""


class Scan(NamedTuple):
    """The fields of a sensor_msgs/LaserScan that the observation reads (angles in rad, ranges in m)."""

    angle_min: float
    angle_max: float
    angle_increment: float
    range_min: float
    range_max: float
    ranges: np.ndarray


def from_msg(msg) -> Scan:
    """A LaserScan message (rclpy's or rosbags') as a Scan."""
    return Scan(float(msg.angle_min), float(msg.angle_max), float(msg.angle_increment), float(msg.range_min), float(msg.range_max),
                np.asarray(msg.ranges, np.float64))


def wrap(angle: np.ndarray) -> np.ndarray:
    """Angles in [-pi, pi)."""
    return (np.asarray(angle, np.float64) + math.pi) % (2.0 * math.pi) - math.pi


def ray_angles(scan: Scan, mount_yaw: float = 0.0) -> np.ndarray:
    """Each ray's angle in the robot's frame (rad, in [-pi, pi)); checks the scan's geometry."""
    n, inc = len(scan.ranges), scan.angle_increment
    if n == 0:
        raise ScanError("the scan has no ranges")
    if inc == 0.0 or not math.isfinite(inc):
        raise ScanError(f"angle_increment is {inc}; it must be a nonzero number of radians between rays")
    last = scan.angle_min + (n - 1) * inc
    if abs(last - scan.angle_max) > abs(inc) * 1.01:
        raise ScanError(f"the scan has {n} ranges from angle_min {math.degrees(scan.angle_min):.3f} deg in steps of "
                        f"{math.degrees(inc):.4f} deg, ending at {math.degrees(last):.3f} deg, but angle_max is {math.degrees(scan.angle_max):.3f} deg")
    return wrap(scan.angle_min + np.arange(n) * inc + mount_yaw)


def sector_of(angles: np.ndarray, fov: float, n_bins: int) -> np.ndarray:
    """The sector of each angle (rad, robot frame), -1 outside [-fov/2, fov/2]: sensors.make_lidar's assignment."""
    angles = np.asarray(angles, np.float64)
    inside = (angles >= -0.5 * fov) & (angles <= 0.5 * fov)
    sector = np.minimum(((angles + 0.5 * fov) / (fov / n_bins)).astype(int), n_bins - 1)
    return np.where(inside, sector, -1)


def check_coverage(angles: np.ndarray, sector: np.ndarray, contract: Contract, increment: float) -> None:
    """ScanError unless every angle of the field of view lies within one increment of a ray
    and every sector holds a ray."""
    fov, step = contract.fov, abs(increment)
    inside = np.sort(angles[sector >= 0])
    if len(inside) == 0:
        raise ScanError(f"no ray of the scan falls inside the policy's field of view of {contract.lidar_fov_deg:g} deg about the heading")
    if contract.lidar_fov_deg >= 360.0:
        points = np.concatenate([inside, [inside[0] + 2.0 * math.pi]])
    else:
        points = np.concatenate([[-0.5 * fov], inside, [0.5 * fov]])
    gaps = np.diff(points)
    worst = int(np.argmax(gaps))
    if gaps[worst] > step * (1.0 + 1e-4) + 1e-9:
        lo, hi = math.degrees(points[worst]), math.degrees(points[worst + 1])
        raise ScanError(f"the scan leaves {lo:.2f}..{hi:.2f} deg (robot frame) of the policy's {contract.lidar_fov_deg:g}-degree field of view "
                        f"without a ray (its rays are {math.degrees(step):.3f} deg apart); the policy needs a lidar covering "
                        f"{-contract.lidar_fov_deg / 2:g}..{contract.lidar_fov_deg / 2:g} deg about the heading (check mount_yaw)")
    empty = np.setdiff1d(np.arange(contract.n_bins), sector)
    if len(empty):
        raise ScanError(f"the scan's rays, {math.degrees(step):.3f} deg apart, leave sector {int(empty[0])} of the policy's {contract.n_bins} "
                        f"({contract.lidar_fov_deg / contract.n_bins:g} deg each) without a ray; the policy needs a finer scan")


def readings(scan: Scan, max_range: float, min_range: float = 0.0) -> np.ndarray:
    """Each ray's reading in metres under the conventions of the module docstring;
    `min_range` is the training lidar's (returns nearer than it are lost)."""
    r = np.asarray(scan.ranges, np.float64)
    near = r == -np.inf
    lost = np.isnan(r) | (r == np.inf) | (r < scan.range_min) | (r > scan.range_max)
    r = np.clip(np.where(near, scan.range_min, np.where(lost, max_range, r)), 0.0, max_range)
    return np.where(r < min_range, max_range, r)


def sectors(contract: Contract, scan: Scan, mount_yaw: float = 0.0) -> np.ndarray:
    """The n_bins min-pooled sectors (m) of a scan."""
    angles = ray_angles(scan, mount_yaw)
    sector = sector_of(angles, contract.fov, contract.n_bins)
    check_coverage(angles, sector, contract, scan.angle_increment)
    out = np.full(contract.n_bins, contract.lidar_max_range, np.float64)
    keep = sector >= 0
    np.minimum.at(out, sector[keep], readings(scan, contract.lidar_max_range, contract.lidar_min_range)[keep])
    return out


def observation(contract: Contract, scan: Scan, pose: Sequence[float], goal: Sequence[float], command: Sequence[float],
                   mount_yaw: float = 0.0) -> np.ndarray:
    """The raw observation (metres and radians, float32): the policy's input.
    `pose` (x, y, yaw) of the base and `goal` (x, y) in one frame; `command` the previous (v, w)."""
    pooled = jp.asarray(sectors(contract, scan, mount_yaw), jp.float32)
    raw, _ = training_observation.build(contract.raw(), pooled, jp.asarray(pose[:2], jp.float32), jp.float32(pose[2]), jp.asarray(goal, jp.float32),
                               jp.asarray(command, jp.float32), contract.arena_diagonal)
    return np.asarray(raw, np.float32)


def normalized(contract: Contract, raw: np.ndarray) -> np.ndarray:
    """A raw observation as the network reads it (training's normalisation, where the run had it on)."""
    if not contract.normalize_obs:
        return np.asarray(raw, np.float32)
    return np.asarray(training_observation.normalize(contract, jp.asarray(raw, jp.float32), contract.arena_diagonal), np.float32)
