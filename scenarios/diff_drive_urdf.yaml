# The paper's single-robot run with the robot from URDF (urdf/diff_drive):
# Pinocchio gives m = 5 kg, I0 = 0.1394 kg m^2 about the axle midpoint and
# d = 0.05 m; the wheel joints give R_w = 0.05 m and b = 0.2 m. The
# nonholonomic constraint is declared here as expressions in theta.
#
# The gains are those of scenarios/paper_single_robot.yaml rescaled to this
# robot, so that its closed loop is the same ODE (M_d = M_t = diag(m, I0)):
#   Q_s = 4.892 m,  B_s = 4.588 m,  Q_r = 0.01922 I0 / m^2,  B_w = 1.974 I0.
# tests/test_urdf_wheeled.py checks that both runs give the same trajectory.
# To stay the paper's run, the URDF's actuator limits (2 N m, 20 rad/s per
# wheel) are off and so is the stall remedy: with the limits on (and the
# paper's law) the wheels run at their 20 rad/s limit, the limits act for
# 3.4 s, and the robot comes to rest abeam 1.46 m from the goal ('stalled').
name: diff_drive_urdf
description: the paper's proposed law on the differential drive built from URDF
duration: 20.0
log_rate: 100
agents:
  - name: robot
    model:
      type: urdf_wheeled
      urdf: ../urdf/diff_drive/diff_drive.urdf
      wheels: [left_wheel_joint, right_wheel_joint]
      constraints:
        split: {s: [x, y], r: [theta]}
        A_s: [["sin(theta)"], ["-cos(theta)"]]
      actuation: differential
      limits: false  # the paper's run: no actuator limits (the URDF declares them)
    initial: {q: [1.0, 1.0, 0.0], nu: [0.0, 0.0]}
    controller:
      type: pcd_ida_pbc
      goal: {s: [4.0, 4.0], r: null}
      Q_s: 24.46
      Q_r: 1.0714253066666663e-4
      reduced_damping: [22.94, 0.27510322]
      stall_escape: false  # the paper's law as published
