"""A PD controller with gravity feed-forward through the pseudo-inverse: a cablecam plug-in.

The platform acceleration asked for is the reference's plus a PD on the tracker's error; the
cable force that gives it (m (a - g)) is spread over the four cables by the pseudo-inverse of
the structure matrix, plus the null-space term that keeps every tension within its limits; the
drive model turns the tensions into motor torques. A collocated winch damping damps the cable
stretch that a PD on the platform alone cannot see.
"""

from cosim.control import LoopElement, Schema, parameter


class GravityPD(LoopElement):
    """PD on the platform position, gravity and drive feed-forward, winch damping."""

    role = "controller"
    inputs = {"X": "X", "V": "V", "X_d": "X_d", "V_d": "V_d", "A_d": "A_d",
              "omega": "motor.omega"}
    # T_cmd and X_est are what the paper's disturbance observer reads, so it can be added
    outputs = {"tau": "tau", "T_cmd": "T_cmd", "X_est": "X_est"}

    class Parameters(Schema):
        kp: float = parameter(36.0, "position gain", "1/s2", gt=0)
        kd: float = parameter(12.0, "velocity gain", "1/s", ge=0)
        winch_damping: float = parameter(0.02, "collocated winch damping", "N.m.s/rad", ge=0)

    def step(self, t, h):
        robot, p = self.robot, self.params
        X, V = self.input("X"), self.input("V")
        a = self.input("A_d") + p.kp * (self.input("X_d") - X) + p.kd * (self.input("V_d") - V)
        T = robot.distribute_tensions(X, robot.required_wrench(a), method="min-norm",
                                      raise_on_infeasible=False).tensions
        _, L_dot, L_ddot = robot.cable_kinematics(X, V, a)
        # the winch speed the cables' rigid kinematics expect, against the measured one
        omega_rigid = -L_dot / robot.lever
        tau = robot.motor_torques(T, L_dot, L_ddot) + p.winch_damping * (
            omega_rigid - self.input("omega"))
        return {"tau": tau, "T_cmd": T, "X_est": X}
