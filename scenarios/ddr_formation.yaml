# Five differential-drive robots (built-in model, m = 2 kg, I0 = 0.1 kg m^2):
# four hold the corners of a square (1 m from the centre) around robot c,
# the leader, which is pulled to (2, 1); the offsets are held through spokes
# and a ring. Each robot uses the proposed law with the network potential in
# place of V_ds (docs/theory.md §9) and reads only its neighbours' z = (x, y).
name: ddr_formation
description: four differential drives hold a square around a leader robot that goes to its target
duration: 40.0
log_rate: 20
integrator: {method: DOP853, rtol: 1.0e-8, atol: 1.0e-10}
agents:
  - name: c
    model: &ddr {type: differential_drive, mass: 2.0, inertia: 0.1, wheel_radius: 0.05, half_track: 0.2}
    initial: {q: [0.0, 0.0, 0.0]}
    controller: &law {type: pcd_ida_pbc, Q_r: 5.0, reduced_damping: [4.0, 0.8]}
    cooperative: {point: [0.0, 0.0]}
  - name: a1
    model: *ddr
    initial: {q: [-1.0, 1.5, 0.5]}
    controller: *law
    cooperative: {point: [0.0, 0.0]}
  - name: a2
    model: *ddr
    initial: {q: [-2.0, -0.5, -1.0]}
    controller: *law
    cooperative: {point: [0.0, 0.0]}
  - name: a3
    model: *ddr
    initial: {q: [0.5, -2.0, 2.0]}
    controller: *law
    cooperative: {point: [0.0, 0.0]}
  - name: a4
    model: *ddr
    initial: {q: [1.5, 2.0, -2.5]}
    controller: *law
    cooperative: {point: [0.0, 0.0]}
graph:
  edges:
    # spokes: z_ai - z_c = (cos, sin) of 45, 135, 225, 315 degrees
    - {tail: c, head: a1, weight: 2.0, offset: [0.7071068, 0.7071068]}
    - {tail: c, head: a2, weight: 2.0, offset: [-0.7071068, 0.7071068]}
    - {tail: c, head: a3, weight: 2.0, offset: [-0.7071068, -0.7071068]}
    - {tail: c, head: a4, weight: 2.0, offset: [0.7071068, -0.7071068]}
    # ring between neighbours on the square
    - {tail: a1, head: a2, weight: 1.0, offset: [-1.4142136, 0.0]}
    - {tail: a2, head: a3, weight: 1.0, offset: [0.0, -1.4142136]}
    - {tail: a3, head: a4, weight: 1.0, offset: [1.4142136, 0.0]}
    - {tail: a4, head: a1, weight: 1.0, offset: [0.0, 1.4142136]}
  leaders:
    - {agent: c, gain: 10.0, target: [2.0, 1.0]}
# Measured: every edge within 0.55 mm at 40 s and Σ H_d + V_c never rises
# (698.9 -> 1.1e-4): each robot sends its steering vector with z (the
# one-hop law, docs/theory.md §9.6). graph.wheeled_law: neighbours_frozen
# (the earlier law, not passive) rises by 1.96. With a weak steering gain
# (Q_r = 0.1) the robots stall instead, tens of cm short (the spurious
# equilibria of docs/theory.md §6.1).
