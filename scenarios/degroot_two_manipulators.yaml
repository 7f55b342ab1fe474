# The two planar three-link arms of de Groot, Valk & Keviczky (2023) and of
# their MATLAB code (Simulation_Discrete/Scenarios/Two_Manipulators.m): links
# 0.5 m, 2 kg, I = 0.05 kg m^2 mid-link (urdf/planar3, mass matrix from
# Pinocchio), bases at (0.5, -1) and (-1.5, 0.5) in the paper's plane (the
# world's x-z plane here, gravity along -z), joint angles from the vertical,
# positive towards +x (the paper's clockwise), so the end effectors start at
# (1.9975, -0.9501) and (-1.9800, 1.8878). They meet: z = (x, z) of the end
# effector, one edge, offset 0. The first arm carries the posture term
# 2 (q1 + pi/4)^2. Sampled at 100 Hz over a network without delay through
# the scattering channel (gain 6: W = 6 and impedance 6).
# Not the paper's law: each arm runs nhpbc's IDA-PBC arm law (gravity
# compensation, damping) with the network on its passive (u, z-dot) port; the
# paper's r-passivity law (lambda = 1) is not implemented. Measured and
# compared with the paper: docs/teams.md, networks.
name: degroot_two_manipulators
description: two planar 3-link arms meet through a scattering channel (de Groot et al. 2023)
duration: 20.0
control_rate: 100.0
log_rate: 20
agents:
  - name: arm1
    model:
      type: urdf
      urdf: ../urdf/planar3/planar3.urdf
      world: {position: [0.5, 0.0, -1.0]}
    initial: {q: [1.5707963267948966, -0.1, 0.1]}
    controller:
      type: ida_pbc
      K_v: 3.0
      posture_weight: [[4.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
      posture: [-0.7853981633974483, 0.0, 0.0]
    cooperative: {frame: ee_link, components: [0, 2]}
  - name: arm2
    model:
      type: urdf
      urdf: ../urdf/planar3/planar3.urdf
      world: {position: [-1.5, 0.0, 0.5]}
    initial: {q: [-0.1, -0.2, -0.3]}
    controller: {type: ida_pbc, K_v: 3.0}
    cooperative: {frame: ee_link, components: [0, 2]}
graph:
  edges:
    - {tail: arm1, head: arm2, weight: 6.0, offset: [0.0, 0.0]}
network:
  delay: 0.0
  channel: scattering
  impedance: 6.0
