# The crowded swap (scenarios/swap_8_ddr.yaml) over the APF gain eta
# (avoidance.gain) and the control rate: the shipped file converges at
# eta = 0.3 and 100 Hz, and docs/known_limits.md reports that its neighbours
# do not all converge. 5 x 3 = 15 runs of 60 s simulated each.
#
#   nhpbc sweep sweeps/swap_eta_rate.yaml -o out/swap_eta_rate
name: swap_eta_rate
description: swap_8_ddr over the APF gain eta and the control rate
base: ../scenarios/swap_8_ddr.yaml
parameters:
  - path: avoidance.gain
    values: [0.24, 0.27, 0.30, 0.33, 0.36]
  - path: control_rate
    values: [100, 150, 200]
design: grid
timeout: 600
