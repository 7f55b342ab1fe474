# The paper's multi-agent simulation (THEORY §11, the cargo-unloading run):
# two differential-drive robots (urdf/diff_drive) and two three-joint arms
# (urdf/arm3). Each arm's end effector and "its" robot's top plate reach
# consensus in xyz (edges arm--robot, offset 0): the robots drive under the
# arms while the arms reach down to the plates. The plate height, 0.14 m
# above the floor, is a component the robots cannot move; the arms take it.
# The two pairs agree separately (require_connected: false).
#
# Robots and arms share the floor: every pair senses the others' collision
# geometry (FCL distances on the URDF pieces) and is repelled by Khatib's
# field, except the two docking pairs, whose contact is the goal. The run
# reports the closest approach in summary.json (avoidance.min_distance); on
# these paths no pair comes within the 0.4 m influence distance, so the fields
# stay silent and the run is the one without avoidance.
#
# Wheeled agents use the proposed law with the network potential in place of
# V_ds (docs/theory.md §9); arms use M_d = M with gravity compensation and no
# potential of their own. Gains are ours (the paper gives none).
name: paper_heterogeneous
description: two differential drives and two arm3 manipulators; end effectors meet the robots' top plates
duration: 16.0
log_rate: 50
integrator: {method: DOP853, rtol: 1.0e-8, atol: 1.0e-10}
avoidance:
  gain: 0.05
  influence_distance: 0.4
  safety_margin: 0.05
  gyroscopic: 5.0
  report_distance: 3.0  # log the closest approach even when no field acts
  exclude: [[arm1, robot1], [arm2, robot2]]
agents:
  - name: robot1
    model: &ddr {type: urdf_wheeled, urdf: ../urdf/diff_drive/diff_drive.urdf}
    initial: {q: [2.0, 1.5, 0.0]}
    controller: &team_ddr {type: pcd_ida_pbc, Q_r: 0.5, reduced_damping: [15.0, 1.0]}
    cooperative: {point: [0.0, 0.0, 0.14]}
  - name: robot2
    model: *ddr
    initial: {q: [-2.5, -1.0, 1.5707963]}
    controller: *team_ddr
    cooperative: {point: [0.0, 0.0, 0.14]}
  - name: arm1
    model:
      type: urdf
      urdf: ../urdf/arm3/arm3.urdf
      armature: [0.1, 0.0, 0.0]
      world: {position: [0.0, 0.0, 0.0], yaw: 0.0}
    initial: {q: [0.0, 0.3, -0.6]}
    controller: &team_arm {type: ida_pbc, K_p: 1.0, K_v: [12.0, 12.0, 6.0]}
    cooperative: {frame: ee_link}
  - name: arm2
    model:
      type: urdf
      urdf: ../urdf/arm3/arm3.urdf
      armature: [0.1, 0.0, 0.0]
      world: {position: [-1.0, -2.0, 0.0], yaw: 1.5707963}
    initial: {q: [0.0, 0.3, -0.6]}
    controller: *team_arm
    cooperative: {frame: ee_link}
graph:
  require_connected: false
  edges:
    - {tail: arm1, head: robot1, weight: 20.0, offset: 0.0}
    - {tail: arm2, head: robot2, weight: 20.0, offset: 0.0}
  K_d: {arm1: 2.0, arm2: 2.0}
