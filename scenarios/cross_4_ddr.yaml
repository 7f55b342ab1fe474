# Four differential drives (urdf/diff_drive) start at the corners of a 4 m
# square and drive to the opposite corners, every straight path through the
# centre, every heading pointing straight at it: an exactly symmetric start,
# the hardest case for potential fields (the summed fields balance the goal
# pulls in the middle, and symmetry gives no side to pass on). Same law and
# field as swap_8_ddr.
#
# Why these parameters. With swap_8_ddr's avoidance as it is (steering
# rotation 1.4 rad, no circulation) the four stop in the centre, axles
# 0.77 m apart, and are still there at 30 s (all unfinished, closest approach
# 0.264 m). Here the steering term sees the saturated field unrotated but
# capped in norm (steering_limit auto: 16.7 N at 100 Hz, docs/theory.md
# §10.6), and a circulation force of the saturated field turned 90° (gain 1,
# each robot's tank 20 J, §10.8) pushes every robot to pass the others on
# the right: the jam becomes a roundabout.
# Measured (this file): all four converge, the last within tolerance for good
# at 8.4 s; closest approach 0.188 m (r1--r2 at 2.72 s), above the 0.05 m
# margin; the tanks keep 0.6-8.9 J of their 20 J. ORCA tracked by a unicycle
# jams here (benchmarks/crowd_peers.py).
name: cross_4_ddr
description: four differential drives cross a square through its centre, from exactly symmetric starts
duration: 20.0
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
  steering_limit: auto
  circulation: {gain: 1.0, tank: 20.0}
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
