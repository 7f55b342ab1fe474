# Eight differential drives (urdf/diff_drive) start on a circle of radius 2.5 m
# and swap to the antipodal points, so every straight path crosses the centre.
# Each robot runs the proposed law to its own goal (heading free) and reacts
# to the others through Khatib's field on the FCL distance between the real
# collision geometry (chassis box, wheels, caster, plate): the repulsion enters
# g, so the heading turns away (docs/theory.md §10). Starts are perturbed by a
# few centimetres and degrees (seeded), as real robots never stand perfectly
# symmetric; a perfectly symmetric swap is a saddle of the summed fields.
#
# Why these parameters. Pure APF (steering_rotation 0) jams all eight in the
# centre: the summed fields balance the goal pulls. steering_rotation 1.4 rad
# (about 80°) rotates the repulsion the steering term sees, so a robot heading
# into another's field turns to one side ("keep right") instead of stopping
# head-on; steering_force 20 N caps the repulsion the steering term sees, so
# the heading loop (stiffness ~ Q_r |g|²) stays bounded near contact. A wide
# field (η 0.3, ρ₀ 0.8 m) makes the robots feel each other early. Q_r 0.2 with
# heading damping B_r 3 keeps the heading loop stable under the 100 Hz
# zero-order hold (Q_r 0.5, B_r 1 chattered and, in crowds, diverged). Robots
# that come to rest abeam of their goal after the crowd has passed re-aim
# (stall_escape, docs/theory.md §6.1).
# Measured (this file): all eight converge, settling within 5 cm between 21.9
# and 48.1 s; closest approach 0.086 m (r6--r7 at 15.9 s), above the 0.05 m
# safety margin; 6.9 s wall for 60 s simulated (batched; with
# integrator.batch: never, round-off sends the crowd another way: all
# converge, 0.070 m, r1--r5 at 9.9 s, 32 s wall). It is one working point of a
# chaotic crowd, not a design with a margin: with η 0.27 / 0.33 (±10 %), 6/8
# and 4/8 converge at 100 Hz (0.33 came within 0.031 m, below the margin),
# and at 200 Hz 6/8, 5/8 and 6/8 converge for η 0.27, 0.30, 0.33
# (docs/known_limits.md).
#
# The URDF's actuator limits (2 N m and 20 rad/s per wheel) apply by default
# (docs/theory.md §12); measured with them: 4 of 8 converge within 60 s, the
# limits acting 2.9-7.0 s per robot (scenarios/README.md). The numbers above
# were measured before the limits were applied.
#
# Set avoidance.enabled to false to watch them collide (the run then fails:
# status collided, exit 1).
name: swap_8_ddr
description: eight differential drives swap to antipodal points on a circle, avoiding each other
duration: 60.0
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
    initial: {q: [2.5486, -0.0265, 3.1235]}
    controller:
      &law {type: pcd_ida_pbc, goal: {s: [-2.5000, -0.0000]}, Q_s: 4.0, Q_r: 0.2, reduced_damping: [8.0, 3.0], stall_escape: {velocity_threshold: 0.01}}
  - name: r1
    model: *ddr
    initial: {q: [1.7626, 1.8247, 3.9161]}
    controller: {<<: *law, goal: {s: [-1.7678, -1.7678]}}
  - name: r2
    model: *ddr
    initial: {q: [0.0093, 2.4873, 4.6731]}
    controller: {<<: *law, goal: {s: [-0.0000, -2.5000]}}
  - name: r3
    model: *ddr
    initial: {q: [-1.7473, 1.7517, 5.4735]}
    controller: {<<: *law, goal: {s: [1.7678, -1.7678]}}
  - name: r4
    model: *ddr
    initial: {q: [-2.4689, 0.0467, 6.3146]}
    controller: {<<: *law, goal: {s: [2.5000, -0.0000]}}
  - name: r5
    model: *ddr
    initial: {q: [-1.7586, -1.7424, 7.0777]}
    controller: {<<: *law, goal: {s: [1.7678, 1.7678]}}
  - name: r6
    model: *ddr
    initial: {q: [0.0157, -2.5146, 7.8951]}
    controller: {<<: *law, goal: {s: [0.0000, 2.5000]}}
  - name: r7
    model: *ddr
    initial: {q: [1.7214, -1.7952, 8.6178]}
    controller: {<<: *law, goal: {s: [-1.7678, 1.7678]}}
