"""The camera robot: geometry, kinematics, statics and the tension distribution
(:mod:`cosim.robot.camera_robot`), the plant's own heavy-cable statics
(:mod:`cosim.robot.cable_statics`), path planners (:mod:`cosim.robot.trajectory`) and time
scaling (:mod:`cosim.robot.time_scaling`). Imports nothing of the loop or its elements."""

from cosim.robot.cable_statics import (
    CableStatics,
    InfeasibleStatics,
    StaticsRates,
    StaticsSolution,
)
from cosim.robot.camera_robot import CameraRobot, InfeasibleWrench, TensionDistribution

__all__ = ["CableStatics", "CameraRobot", "InfeasibleStatics", "InfeasibleWrench",
           "StaticsRates", "StaticsSolution", "TensionDistribution"]
