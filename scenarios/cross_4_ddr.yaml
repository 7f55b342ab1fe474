# Four differential drives (urdf/diff_drive) start at the corners of a 4 m
# square and drive to the opposite corners, every straight path through the
# centre, every heading pointing straight at it: an exactly symmetric start,
# the hardest case for potential fields (the summed fields balance the goal
# pulls in the middle, and symmetry gives no side to pass on). Same law and
# field as swap_8_ddr.
#
# Measured (this file, 30 s): the four stop in the centre with their axles
# 0.77-0.78 m apart (adjacent) and stay there: all four unfinished, exit 1;
# nobody collides (closest approach 0.264 m, r0--r3 at 1.63 s, above the
# 0.05 m margin). The target of issue 13 is 4/4 within 20 s; this design does
# not reach it (docs/known_limits.md). ORCA tracked by a unicycle jams here
# too (benchmarks/crowd_peers.py).
name: cross_4_ddr
description: four differential drives cross a square through its centre, from exactly symmetric starts
duration: 30.0
control_rate: 100
log_rate: 20
integrator: {substeps: 2}
tolerances: {position: 0.02}
avoidance:
  backend: coal
  gain: 0.3
  influence_distance: 0.8
  safety_margin: 0.05
  steering_force: 20.0
  steering_rotation: 1.4
agents:
  - name: r0
    model: &ddr {type: urdf_wheeled, urdf: ../urdf/diff_drive/diff_drive.urdf}
    initial: {q: [2.0, 2.0, -2.356194490192345]}
    controller:
      &law {type: pcd_ida_pbc, goal: {s: [-2.0, -2.0]}, Q_s: 4.0, Q_r: 0.2, reduced_damping: [8.0, 3.0], stall_escape: {velocity_threshold: 0.01}}
  - name: r1
    model: *ddr
    initial: {q: [-2.0, 2.0, -0.7853981633974483]}
    controller: {<<: *law, goal: {s: [2.0, -2.0]}}
  - name: r2
    model: *ddr
    initial: {q: [-2.0, -2.0, 0.7853981633974483]}
    controller: {<<: *law, goal: {s: [2.0, 2.0]}}
  - name: r3
    model: *ddr
    initial: {q: [2.0, -2.0, 2.356194490192345]}
    controller: {<<: *law, goal: {s: [-2.0, 2.0]}}
