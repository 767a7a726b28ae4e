"""`python -m experiments.replay`: a recorded ROS 2 bag through the exported policy.

    python -m experiments.replay BAG=<bag folder> RUN=runs/<run> [EXPORT=<RUN>/export] [BACKEND=onnx|npz]
        [SCAN_TIMEOUT=0.3] [ODOM_TIMEOUT=0.3] [MOUNT_YAW=0] [OUT=<file>.csv]

The bag holds /scan (sensor_msgs/msg/LaserScan), /odom (nav_msgs/msg/Odometry), /goal_pose
(geometry_msgs/msg/PoseStamped) and /cmd_vel (geometry_msgs/msg/Twist). Its scans, odometry
and goal go through the robot-side controller (irm_nav/deploy/controller.py, the ROS node's
logic) at their recorded times, with a control step at each recorded /cmd_vel; the command
recorded there is compared with the replayed one. RUN's export is read from EXPORT (written
there first, with python -m experiments.export's defaults, where missing). OUT writes one row
per command: time, recorded v and w, replayed v and w, the reason of a stop.
"""

from __future__ import annotations

import sys
import typing
from pathlib import Path

import numpy as np

from irm_nav import cli, records
from irm_nav.deploy import bag, export, policy as policies, replay as replays
from irm_nav.training.checkpoint import load_config
from irm_nav.typed_config import ConfigError, coerce

COMMAND = cli.Command(
    usage="python -m experiments.replay BAG=<bag folder> RUN=<run folder> [EXPORT=<RUN>/export] [BACKEND=onnx|npz] [OUT=<file>.csv]",
    doc=__doc__,
    options={
        "BAG": cli.Option("a ROS 2 bag folder (metadata.yaml and its storage)"),
        "RUN": cli.Option("a run folder of python -m irm_nav.train"),
        "EXPORT": cli.Option("the run's export folder (default RUN/export; written first where missing)"),
        "BACKEND": cli.Option("onnx (default) or npz: the file that runs the policy"),
        "SCAN_TIMEOUT": cli.Option("s: an older scan stops the robot (default 0.3)"),
        "ODOM_TIMEOUT": cli.Option("s: older odometry stops the robot (default 0.3)"),
        "MOUNT_YAW": cli.Option("rad: the scanner's yaw on the base, positive to the left (default 0)"),
        "OUT": cli.Option("a CSV of every command: time, recorded and replayed (v, w), stop reason"),
    },
)


def main(argv: list[str]) -> dict:
    def replay_main(parsed: cli.Parsed) -> dict:
        o = parsed.options
        missing = [k for k in ("BAG", "RUN") if k not in o]
        if missing:
            raise ConfigError(f"give {missing[0]}=; replay needs BAG=<bag folder> and RUN=<run folder>")
        backend = coerce("BACKEND", o.get("BACKEND", "onnx"), typing.Literal["onnx", "npz"])
        timeouts = [coerce(k, o.get(k, "0.3"), float) for k in ("SCAN_TIMEOUT", "ODOM_TIMEOUT")]
        mount_yaw = coerce("MOUNT_YAW", o.get("MOUNT_YAW", "0"), float)
        load_config(Path(o["RUN"]))  # a folder that is not a run stops here
        bag.read(o["BAG"])  # so does a bag without the topics
        folder = Path(o.get("EXPORT") or Path(o["RUN"]) / "export")
        if not (folder / policies.CARD).is_file():
            export.export(o["RUN"], folder)
            print(f"exported {o['RUN']} to {folder}")
        result = replays.replay(o["BAG"], policies.load(folder, backend), *timeouts, mount_yaw)
        diff = np.abs(result.recorded - result.replayed)
        stops = sum(r is not None for r in result.reasons)
        print(f"{len(result.times)} commands in {o['BAG']}; replayed through {folder / policies.FILES[backend]}: "
              f"max |dv| {diff[:, 0].max(initial=0):.2e} m/s, max |dw| {diff[:, 1].max(initial=0):.2e} rad/s; {stops} stops")
        if o.get("OUT"):
            rows = ["time_s,recorded_v,recorded_w,replayed_v,replayed_w,stop_reason"]
            rows += [f"{t:.6f},{a[0]:.7g},{a[1]:.7g},{b[0]:.7g},{b[1]:.7g},{(r or '').replace(',', ';')}"
                     for t, a, b, r in zip(result.times, result.recorded, result.replayed, result.reasons)]
            print(f"wrote {records.write_text(o['OUT'], chr(10).join(rows) + chr(10))}")
        return {"commands": len(result.times), "max_abs_v": float(diff[:, 0].max(initial=0)), "max_abs_w": float(diff[:, 1].max(initial=0)),
                "stops": stops, "replay": result}

    return cli.run(COMMAND, argv, replay_main, errors=(bag.BagError, export.ExportError)) or {}


if __name__ == "__main__":
    main(sys.argv[1:])
