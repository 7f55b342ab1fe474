# Basin of attraction of the proposed law with the paper's fitted gains
# (scenarios/paper_single_robot.yaml): start poses on a 21 x 21 grid of
# 0.4 m around the goal (4, 4), x0 and y0 from 0 to 8 m, times 8 start
# headings (k pi/4): 3528 runs. Each run holds two robots that do not
# interact (no graph, no avoidance), one with stall_escape off and one with
# it on, set explicitly both ways, so one run compares the two from the same
# start. docs/theory.md: abeam rest points closer than
# rho_c = sqrt(B_r / (Q_r Q_s B_s)) = 2.14 m to the goal attract; this sweep
# measures how many starts end there (docs/gallery.md, "Sweeps").
#
#   nhpbc sweep sweeps/paper_basin.yaml -o out/paper_basin
#
# A coarser grid for a quick look: change the two ranges' num to 11.
name: paper_basin
description: start poses around the goal x 8 headings, paper gains, stall_escape off and on
base:
  name: paper_basin
  duration: 30.0
  log_rate: 20
  integrator: {method: DOP853, rtol: 1.0e-9, atol: 1.0e-11}
  tolerances: {position: 0.01, settle_position: 0.05}
  agents:
    - name: plain
      model: &robot
        type: differential_drive
        mass: 1.0
        inertia: 1.0
        com_offset: 0.0
        wheel_radius: 0.05
        half_track: 0.2
      initial: {q: [1.0, 1.0, 0.0], nu: [0.0, 0.0]}
      controller: &law
        type: pcd_ida_pbc
        goal: {s: [4.0, 4.0], r: null}
        Q_s: 4.892
        Q_r: 0.01922
        reduced_damping: [4.588, 1.974]
        stall_escape: false
    - name: escape
      model: *robot
      initial: {q: [1.0, 1.0, 0.0], nu: [0.0, 0.0]}
      controller: {<<: *law, stall_escape: true}
parameters:
  - path: agents[*].initial.q[0]
    range: {start: 0.0, stop: 8.0, num: 21}
  - path: agents[*].initial.q[1]
    range: {start: 0.0, stop: 8.0, num: 21}
  - path: agents[*].initial.q[2]
    values: [0.0, 0.7853981633974483, 1.5707963267948966, 2.356194490192345,
             3.141592653589793, 3.9269908169872414, 4.71238898038469, 5.497787143782138]
design: grid
timeout: 120
