"""From simulation to a robot: a trained policy exported with its observation contract, and
the pieces that feed it a real robot's sensors.

- `contract`: what the policy expects (lidar, observation layout and scale, command limits),
  read from an env (export) or from the exported card (a robot).
- `export`: the deterministic actor as ONNX and as a numpy `.npz`, with a JSON card.
- `runner`: the `.npz` policy in numpy alone; `policy` loads either file behind one interface.
- `scan`: a LaserScan, the robot's pose, the goal and the previous command -> the observation.
- `twist`: an action -> the (linear.x, angular.z) command, and back.
- `controller`: messages and a clock in, a command or a stop out (the ROS node's whole logic).
- `bag`: ROS 2 bags of an episode (rosbags, no ROS install); `replay`: a bag through the controller.
- `ros2_node`: the rclpy node around `controller` (the only module that imports rclpy).

docs/DEPLOY.md is the guide.
"""
