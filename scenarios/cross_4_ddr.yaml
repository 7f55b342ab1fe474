# Four differential drives (urdf/diff_drive) start at the corners of a 4 m
# square and drive to the opposite corners, every straight path through the
# centre, every heading pointing straight at it: an exactly symmetric start,
# the hardest case for potential fields (the summed fields balance the goal
# pulls in the middle, and symmetry gives no side to pass on).
#
# Avoidance and law as swap_8_ddr.yaml (docs/theory.md §10.11): the goal force
# turned toward an ORCA velocity (avoidance.reciprocal), Khatib's field kept
# near contact. ORCA alone has the symmetric optimum "all stop" here; the
# tie-break (0.5 rad) makes every blocked robot aim to its right, so the four
# pass round the centre like a roundabout, the symmetry kept exactly.
# Measured (this file): see scenarios/README.md. The potential-field design
# this file shipped before (steering limit and circulation, §10.8) converged
# by 8.4 s.
name: cross_4_ddr
description: four differential drives cross a square through its centre, from exactly symmetric starts
duration: 20.0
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
    initial: {q: [2.0, 2.0, -2.356194490192345]}
    controller:
      &law {type: pcd_ida_pbc, goal: {s: [-2.0, -2.0]}, Q_s: 48.0, Q_r: 0.05, goal_force_limit: 43.2, reduced_damping: [48.0, 3.0], stall_escape: {velocity_threshold: 0.01, weight: 10.0}}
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
