# Eight differential drives (urdf/diff_drive) start on a circle of radius 2.5 m
# and swap to the antipodal points, so every straight path crosses the centre.
# Starts are perturbed by a few centimetres and degrees (seeded); the exactly
# symmetric swap is tested as well (tests/test_crowds.py).
#
# Avoidance (docs/theory.md §10.11): each robot's goal force is turned toward
# a reciprocal-collision-avoidance (ORCA) velocity among the others, a shaped
# reference inside the IDA-PBC law (avoidance.reciprocal), paid from an energy
# tank per robot; Khatib's field on the real geometry (η 0.05, ρ₀ 0.3 m) stays
# on as the last resort near contact. The law's goal potential is capped
# (goal_force_limit 43.2 N = B_s × 0.9 m/s, the top speed), and the
# translation is stiff (B_s 48 N s/m, Q_s 48 N/m): the robot follows the safe
# velocity within 0.1 s, which ORCA's reciprocity needs (B_s 8 came within
# 0.05 m in the swarm). Q_r 0.05 keeps the heading loop's stiffness Q_r |g|²
# ≤ 93 N m/rad, natural frequency × period 0.26 at 100 Hz. tie_break 0.5 rad:
# a blocked robot aims 29° right of its preferred velocity, so the jam in the
# centre becomes a roundabout (β 0.2: 16 s; 0.8: 12 s, measured).
#
# Measured (this file, limits on: 2 N m and 20 rad/s per wheel): all eight
# converge, the last within tolerance for good at 11.35 s; closest approach
# 0.149 m (r0--r7 at 3.0 s); η 0.04 / 0.06 and 200 Hz: see scenarios/README.md.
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
  gain: 0.05
  influence_distance: 0.3
  safety_margin: 0.05
  report_distance: 1.0
  reciprocal: {tank: 100.0, tie_break: 0.5}
agents:
  - name: r0
    model: &ddr {type: urdf_wheeled, urdf: ../urdf/diff_drive/diff_drive.urdf}
    initial: {q: [2.5486, -0.0265, 3.1235]}
    controller:
      &law {type: pcd_ida_pbc, goal: {s: [-2.5000, -0.0000]}, Q_s: 48.0, Q_r: 0.05, goal_force_limit: 43.2, reduced_damping: [48.0, 3.0], stall_escape: {velocity_threshold: 0.01, weight: 10.0}}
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
