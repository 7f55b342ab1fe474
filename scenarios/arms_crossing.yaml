# Two arm3 manipulators (urdf/arm3) face each other 1.5 m apart. Each moves
# its end effector along a straight line that crosses the other's: arm a from
# (0.5, 0.5, 1.2) to (1.0, -0.5, 1.2), arm b from (0.5, -0.5, 1.25) to
# (1.0, 0.5, 1.25), an X whose two strokes meet above (0.75, 0).
# Without avoidance the forearms hit each other (set avoidance.enabled to false:
# the run reports collided and exits 1). With it, Khatib's field on the FCL
# distance between the links' collision cylinders enters each law as
# -J(p)ᵀ n U'(ρ) at the witness point (docs/theory.md §10): the forearms part
# vertically and pass.
name: arms_crossing
description: two arm3 arms whose end-effector paths cross; APF on the links' real geometry
duration: 8.0
log_rate: 100
tolerances: {position: 0.002}
avoidance:
  backend: coal
  gain: 0.1
  influence_distance: 0.3
  safety_margin: 0.02
agents:
  - name: a
    model:
      type: urdf
      urdf: ../urdf/arm3/arm3.urdf
      armature: [0.1, 0.0, 0.0]
      world: {position: [0.0, 0.0, 0.0], yaw: 0.0}
    initial: {q: [0.7854, 1.0746, -2.0705]}
    controller:
      type: ida_pbc
      goal: {frame: ee_link, position: [1.0, -0.5, 1.2]}
      K_p: 60.0
      K_v: [12.0, 12.0, 6.0]
  - name: b
    model:
      type: urdf
      urdf: ../urdf/arm3/arm3.urdf
      armature: [0.1, 0.0, 0.0]
      world: {position: [1.5, 0.0, 0.0], yaw: 3.14159265358979}
    initial: {q: [0.4636, 0.7381, -1.2392]}
    controller:
      type: ida_pbc
      goal: {frame: ee_link, position: [1.0, 0.5, 1.25]}
      K_p: 60.0
      K_v: [12.0, 12.0, 6.0]
