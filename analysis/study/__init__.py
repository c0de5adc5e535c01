"""Studies of closed-loop runs: metrics, figures, one run on disk, the paper's experiment matrix,
sweeps on Dask, the robustness study (a controller on plants that are not its model), the robot
view, the workspace and the statics report."""
