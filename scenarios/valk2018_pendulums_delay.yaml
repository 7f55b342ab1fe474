# The example of Valk & Keviczky 2018 (valk2018_pendulums.yaml) over a
# network with a constant delay of 0.2 s on every link, through the
# scattering channel (docs/theory.md §9.7): each edge is a pair of springs
# joined by a wave-variable line of impedance b = 10, so the team stays
# passive for any constant delay and Σ H_d + V_c plus the channel's energy
# never rises. Sampled at 200 Hz (the network is stepped with the control
# loop). Measured: docs/teams.md, networks.
name: valk2018_pendulums_delay
description: the Valk 2018 pendulums and leader with 0.2 s delays through a scattering channel
duration: 60.0
control_rate: 200.0
log_rate: 20
agents:
  - name: D
    model: {type: cart_pendulum, length: 1.0}
    initial: {q: [0.5, 1.0], nu: [0.1, 0.0]}
    controller: {type: cart_pendulum_ida_pbc, K_v: 0.08, K_d: 0.0, k: 0.05, m22: 0.01}
  - name: E
    model: {type: cart_pendulum, length: 2.0}
    initial: {q: [-0.25, 0.0], nu: [0.1, 0.0]}
    controller: {type: cart_pendulum_ida_pbc, K_v: 0.08, K_d: 0.0, k: 0.05, m22: 0.01}
  - name: F
    model: {type: point_mass, mass: 15.0, dim: 1}
    initial: {q: [-1.0], nu: [0.0]}
    controller: {type: passive, K_v: 15.0}
graph:
  edges:
    - {tail: D, head: E, weight: 20.0, offset: 0.5}
    - {tail: E, head: F, weight: 30.0, offset: 0.5}
  leaders:
    - {agent: F, gain: 50.0, target: 2.0}
network:
  delay: 0.2
  channel: scattering
  impedance: 10.0
  timeout: 1.0
