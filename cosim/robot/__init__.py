"""The camera robot: geometry, kinematics, statics and the tension distribution
(:mod:`cosim.robot.camera_robot`), path planners (:mod:`cosim.robot.trajectory`) and time
scaling (:mod:`cosim.robot.time_scaling`). Imports nothing of the loop or its elements."""

from cosim.robot.camera_robot import CameraRobot, InfeasibleWrench, TensionDistribution

__all__ = ["CameraRobot", "InfeasibleWrench", "TensionDistribution"]
