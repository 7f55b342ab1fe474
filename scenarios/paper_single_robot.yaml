# The paper's single-robot comparison (Tsolakis & Keviczky 2021, §5, and the
# thesis figure "State comparison with PBSC"): two non-interacting
# differential-drive robots, both from q0 = (1, 1, 0) to (4, 4, theta free),
# one under the proposed law (first branch only), one under PBSC.
#
# The paper does not publish parameters or gains. m = 1 kg and I0 = 1 kg m^2
# match the momenta of the thesis figure; the gains of the proposed law were
# fitted (Nelder-Mead) so that the robot behaves like that figure: x reaches
# 4 at about 3 s, y at about 4 s, no overshoot. These gains are FRAGILE:
# changed by +-10 % most of them leave the robot at rest a few cm to tens of
# cm from the goal, abeam of it (the spurious equilibria of docs/theory.md §6.1);
# nhpbc reports such runs as "stalled" (tests/test_paper_scenario.py).
# PBSC uses the same navigation stiffness and translational damping.
# See docs/tutorial_single_robot.md.
name: paper_single_robot
description: proposed IDA-PBC + PCD law vs the PBSC baseline, q0 = (1, 1, 0) to (4, 4, free)
duration: 20.0
log_rate: 100
integrator: {method: DOP853, rtol: 1.0e-9, atol: 1.0e-11}
tolerances: {position: 0.01, settle_position: 0.05}
agents:
  - name: proposed
    model: &robot
      type: differential_drive
      mass: 1.0
      inertia: 1.0
      com_offset: 0.0
      wheel_radius: 0.05
      half_track: 0.2
    initial: {q: [1.0, 1.0, 0.0], nu: [0.0, 0.0]}
    controller:
      type: pcd_ida_pbc
      goal: {s: [4.0, 4.0], r: null}
      Q_s: 4.892
      Q_r: 0.01922
      reduced_damping: [4.588, 1.974]
      stall_escape: false  # the paper's law as published (the remedy is on by default)
  - name: pbsc
    model: *robot
    initial: {q: [1.0, 1.0, 0.0], nu: [0.0, 0.0]}
    controller:
      type: pbsc
      goal: {s: [4.0, 4.0]}
      K_s: 4.892
      K_r: 4.0
      r_sequence: [[0.0], [-1.5707963267948966]]
      reduced_damping: [4.588, 1.974]
      switching: {velocity_threshold: 0.02, gradient_threshold: 0.02, dwell_time: 0.5}
