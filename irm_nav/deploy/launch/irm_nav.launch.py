"""Launches the irm_nav policy node (irm_nav/deploy/ros2_node.py) with its parameters.

    ros2 launch irm_nav/deploy/launch/irm_nav.launch.py export_dir:=runs/<run>/export [mount_yaw:=0.0] [v_limit:=0.5]

The node is a Python module of this package (not an ament package), started with the Python
that has irm_nav and its deploy extra installed (`python` below, or python:=<path>)."""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess
from launch.substitutions import LaunchConfiguration

ARGUMENTS = {
    "python": ("python3", "the interpreter with irm_nav installed"),
    "export_dir": ("", "the folder python -m experiments.export wrote"),
    "backend": ("onnx", "onnx (onnxruntime) or npz (numpy)"),
    "scan_timeout": ("0.3", "s: an older scan stops the robot"),
    "odom_timeout": ("0.3", "s: older odometry stops the robot"),
    "mount_yaw": ("0.0", "rad: the scanner's yaw on the base, positive to the left"),
    "v_limit": ("-1.0", "m/s: the robot's top speed where below the policy's (negative: the policy's)"),
    "w_limit": ("-1.0", "rad/s: the robot's top turn rate where below the policy's (negative: the policy's)"),
    "scan_topic": ("/scan", "sensor_msgs/LaserScan"),
    "odom_topic": ("/odom", "nav_msgs/Odometry in the goal's frame"),
    "goal_topic": ("/goal_pose", "geometry_msgs/PoseStamped"),
    "cmd_topic": ("/cmd_vel", "geometry_msgs/Twist out"),
}


def generate_launch_description():
    declared = [DeclareLaunchArgument(name, default_value=default, description=text) for name, (default, text) in ARGUMENTS.items()]
    params = []
    for name in ARGUMENTS:
        if name != "python":
            params += ["-p", [f"{name}:=", LaunchConfiguration(name)]]
    node = ExecuteProcess(cmd=[LaunchConfiguration("python"), "-m", "irm_nav.deploy.ros2_node", "--ros-args", *params], output="screen")
    return LaunchDescription([*declared, node])
