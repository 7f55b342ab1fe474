# The crowded swap (scenarios/swap_8_ddr.yaml) over the APF gain eta
# (avoidance.gain, ±20 % around the shipped 0.05) and the control rate
# (issue 13's robustness target: all 8 arrive within 15 s everywhere on this
# grid). 5 x 3 = 15 runs of 60 s simulated each.
#
#   nhpbc sweep sweeps/swap_eta_rate.yaml -o out/swap_eta_rate
name: swap_eta_rate
description: swap_8_ddr over the APF gain eta and the control rate
base: ../scenarios/swap_8_ddr.yaml
parameters:
  - path: avoidance.gain
    values: [0.04, 0.045, 0.05, 0.055, 0.06]
  - path: control_rate
    values: [100, 150, 200]
design: grid
timeout: 600
