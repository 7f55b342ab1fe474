# A hundred differential drives (urdf/diff_drive) cross a 20 m square: 25 start
# on each side, evenly spaced 0.77 m apart, and each drives to the mirror
# point on the opposite side, so the four streams meet in the middle.
#
# Avoidance (docs/theory.md §10.11): as swap_8_ddr.yaml, each robot's goal
# force is turned toward an ORCA velocity among the robots within 2 m (its 10
# nearest), a shaped reference inside the IDA-PBC law paid from a 100 J tank
# per robot; Khatib's field on the real geometry (FCL distances, k-d tree
# broad phase, η 0.2, ρ₀ 0.3 m) stays on near contact. Same law as the swap
# (capped goal force 43.2 N, B_s 48 N s/m, so the robots follow the safe
# velocities closely). tie_break 0.2 rad: in four dense streams a larger
# turn (0.5, the swap's) bends them into a slow vortex (86 of 100 in 50 s,
# measured), a smaller one leaves the crossing to ORCA. neighbour_distance
# 2 m: all 100 in by 44.9 s, closest 0.068 m; the default 3 m took 48.0 s
# (closest 0.0585 m). The outcome is sensitive to it (1.8 m: last at 49.1 s,
# closest 0.030 m; 2.2 m: 92 of 100 in 55 s, 0.032 m): docs/known_limits.md.
#
# This is the scale case of benchmarks/bench_avoidance.py. Measured (this
# file): see scenarios/README.md and benchmarks/results/crowd_peers.json.
name: swarm_100_ddr
description: a hundred differential drives cross a square in four streams, avoiding each other
duration: 90.0
control_rate: 100
log_rate: 10
integrator: {substeps: 1}
tolerances: {position: 0.05, rest_speed: 0.01}
avoidance:
  gain: 0.2
  influence_distance: 0.3
  safety_margin: 0.05
  report_distance: 0.5
  reciprocal: {tank: 100.0, tie_break: 0.2, neighbour_distance: 2.0}
agents:
  - name: r000
    model: &ddr {type: urdf_wheeled, urdf: ../urdf/diff_drive/diff_drive.urdf}
    initial: {q: [-10.000, -9.200, 0.0335]}
    controller: &law {type: pcd_ida_pbc, goal: {s: [10.000, -9.200]}, Q_s: 48.0, Q_r: 0.05, goal_force_limit: 43.2, reduced_damping: [48.0, 3.0], stall_escape: {velocity_threshold: 0.01, weight: 10.0}}
  - name: r001
    model: *ddr
    initial: {q: [-10.000, -8.433, 0.0097]}
    controller: {<<: *law, goal: {s: [10.000, -8.433]}}
  - name: r002
    model: *ddr
    initial: {q: [-10.000, -7.667, -0.0211]}
    controller: {<<: *law, goal: {s: [10.000, -7.667]}}
  - name: r003
    model: *ddr
    initial: {q: [-10.000, -6.900, -0.0457]}
    controller: {<<: *law, goal: {s: [10.000, -6.900]}}
  - name: r004
    model: *ddr
    initial: {q: [-10.000, -6.133, 0.0474]}
    controller: {<<: *law, goal: {s: [10.000, -6.133]}}
  - name: r005
    model: *ddr
    initial: {q: [-10.000, -5.367, 0.0096]}
    controller: {<<: *law, goal: {s: [10.000, -5.367]}}
  - name: r006
    model: *ddr
    initial: {q: [-10.000, -4.600, 0.0290]}
    controller: {<<: *law, goal: {s: [10.000, -4.600]}}
  - name: r007
    model: *ddr
    initial: {q: [-10.000, -3.833, 0.0410]}
    controller: {<<: *law, goal: {s: [10.000, -3.833]}}
  - name: r008
    model: *ddr
    initial: {q: [-10.000, -3.067, 0.0188]}
    controller: {<<: *law, goal: {s: [10.000, -3.067]}}
  - name: r009
    model: *ddr
    initial: {q: [-10.000, -2.300, -0.0310]}
    controller: {<<: *law, goal: {s: [10.000, -2.300]}}
  - name: r010
    model: *ddr
    initial: {q: [-10.000, -1.533, 0.0481]}
    controller: {<<: *law, goal: {s: [10.000, -1.533]}}
  - name: r011
    model: *ddr
    initial: {q: [-10.000, -0.767, -0.0215]}
    controller: {<<: *law, goal: {s: [10.000, -0.767]}}
  - name: r012
    model: *ddr
    initial: {q: [-10.000, 0.000, 0.0129]}
    controller: {<<: *law, goal: {s: [10.000, 0.000]}}
  - name: r013
    model: *ddr
    initial: {q: [-10.000, 0.767, 0.0081]}
    controller: {<<: *law, goal: {s: [10.000, 0.767]}}
  - name: r014
    model: *ddr
    initial: {q: [-10.000, 1.533, 0.0100]}
    controller: {<<: *law, goal: {s: [10.000, 1.533]}}
  - name: r015
    model: *ddr
    initial: {q: [-10.000, 2.300, 0.0035]}
    controller: {<<: *law, goal: {s: [10.000, 2.300]}}
  - name: r016
    model: *ddr
    initial: {q: [-10.000, 3.067, 0.0496]}
    controller: {<<: *law, goal: {s: [10.000, 3.067]}}
  - name: r017
    model: *ddr
    initial: {q: [-10.000, 3.833, 0.0002]}
    controller: {<<: *law, goal: {s: [10.000, 3.833]}}
  - name: r018
    model: *ddr
    initial: {q: [-10.000, 4.600, 0.0271]}
    controller: {<<: *law, goal: {s: [10.000, 4.600]}}
  - name: r019
    model: *ddr
    initial: {q: [-10.000, 5.367, -0.0006]}
    controller: {<<: *law, goal: {s: [10.000, 5.367]}}
  - name: r020
    model: *ddr
    initial: {q: [-10.000, 6.133, 0.0498]}
    controller: {<<: *law, goal: {s: [10.000, 6.133]}}
  - name: r021
    model: *ddr
    initial: {q: [-10.000, 6.900, 0.0479]}
    controller: {<<: *law, goal: {s: [10.000, 6.900]}}
  - name: r022
    model: *ddr
    initial: {q: [-10.000, 7.667, -0.0106]}
    controller: {<<: *law, goal: {s: [10.000, 7.667]}}
  - name: r023
    model: *ddr
    initial: {q: [-10.000, 8.433, -0.0178]}
    controller: {<<: *law, goal: {s: [10.000, 8.433]}}
  - name: r024
    model: *ddr
    initial: {q: [-10.000, 9.200, 0.0362]}
    controller: {<<: *law, goal: {s: [10.000, 9.200]}}
  - name: r025
    model: *ddr
    initial: {q: [10.000, 9.200, 3.1715]}
    controller: {<<: *law, goal: {s: [-10.000, 9.200]}}
  - name: r026
    model: *ddr
    initial: {q: [10.000, 8.433, 3.1607]}
    controller: {<<: *law, goal: {s: [-10.000, 8.433]}}
  - name: r027
    model: *ddr
    initial: {q: [10.000, 7.667, 3.1324]}
    controller: {<<: *law, goal: {s: [-10.000, 7.667]}}
  - name: r028
    model: *ddr
    initial: {q: [10.000, 6.900, 3.1306]}
    controller: {<<: *law, goal: {s: [-10.000, 6.900]}}
  - name: r029
    model: *ddr
    initial: {q: [10.000, 6.133, 3.1048]}
    controller: {<<: *law, goal: {s: [-10.000, 6.133]}}
  - name: r030
    model: *ddr
    initial: {q: [10.000, 5.367, 3.1541]}
    controller: {<<: *law, goal: {s: [-10.000, 5.367]}}
  - name: r031
    model: *ddr
    initial: {q: [10.000, 4.600, 3.0998]}
    controller: {<<: *law, goal: {s: [-10.000, 4.600]}}
  - name: r032
    model: *ddr
    initial: {q: [10.000, 3.833, 3.1190]}
    controller: {<<: *law, goal: {s: [-10.000, 3.833]}}
  - name: r033
    model: *ddr
    initial: {q: [10.000, 3.067, 3.1572]}
    controller: {<<: *law, goal: {s: [-10.000, 3.067]}}
  - name: r034
    model: *ddr
    initial: {q: [10.000, 2.300, 3.0931]}
    controller: {<<: *law, goal: {s: [-10.000, 2.300]}}
  - name: r035
    model: *ddr
    initial: {q: [10.000, 1.533, 3.1750]}
    controller: {<<: *law, goal: {s: [-10.000, 1.533]}}
  - name: r036
    model: *ddr
    initial: {q: [10.000, 0.767, 3.0988]}
    controller: {<<: *law, goal: {s: [-10.000, 0.767]}}
  - name: r037
    model: *ddr
    initial: {q: [10.000, -0.000, 3.1440]}
    controller: {<<: *law, goal: {s: [-10.000, -0.000]}}
  - name: r038
    model: *ddr
    initial: {q: [10.000, -0.767, 3.1462]}
    controller: {<<: *law, goal: {s: [-10.000, -0.767]}}
  - name: r039
    model: *ddr
    initial: {q: [10.000, -1.533, 3.1143]}
    controller: {<<: *law, goal: {s: [-10.000, -1.533]}}
  - name: r040
    model: *ddr
    initial: {q: [10.000, -2.300, 3.1872]}
    controller: {<<: *law, goal: {s: [-10.000, -2.300]}}
  - name: r041
    model: *ddr
    initial: {q: [10.000, -3.067, 3.1257]}
    controller: {<<: *law, goal: {s: [-10.000, -3.067]}}
  - name: r042
    model: *ddr
    initial: {q: [10.000, -3.833, 3.1421]}
    controller: {<<: *law, goal: {s: [-10.000, -3.833]}}
  - name: r043
    model: *ddr
    initial: {q: [10.000, -4.600, 3.1783]}
    controller: {<<: *law, goal: {s: [-10.000, -4.600]}}
  - name: r044
    model: *ddr
    initial: {q: [10.000, -5.367, 3.1573]}
    controller: {<<: *law, goal: {s: [-10.000, -5.367]}}
  - name: r045
    model: *ddr
    initial: {q: [10.000, -6.133, 3.1301]}
    controller: {<<: *law, goal: {s: [-10.000, -6.133]}}
  - name: r046
    model: *ddr
    initial: {q: [10.000, -6.900, 3.1012]}
    controller: {<<: *law, goal: {s: [-10.000, -6.900]}}
  - name: r047
    model: *ddr
    initial: {q: [10.000, -7.667, 3.1872]}
    controller: {<<: *law, goal: {s: [-10.000, -7.667]}}
  - name: r048
    model: *ddr
    initial: {q: [10.000, -8.433, 3.1505]}
    controller: {<<: *law, goal: {s: [-10.000, -8.433]}}
  - name: r049
    model: *ddr
    initial: {q: [10.000, -9.200, 3.1498]}
    controller: {<<: *law, goal: {s: [-10.000, -9.200]}}
  - name: r050
    model: *ddr
    initial: {q: [-8.820, -10.000, 1.5805]}
    controller: {<<: *law, goal: {s: [-8.820, 10.000]}}
  - name: r051
    model: *ddr
    initial: {q: [-8.053, -10.000, 1.5357]}
    controller: {<<: *law, goal: {s: [-8.053, 10.000]}}
  - name: r052
    model: *ddr
    initial: {q: [-7.287, -10.000, 1.5768]}
    controller: {<<: *law, goal: {s: [-7.287, 10.000]}}
  - name: r053
    model: *ddr
    initial: {q: [-6.520, -10.000, 1.5771]}
    controller: {<<: *law, goal: {s: [-6.520, 10.000]}}
  - name: r054
    model: *ddr
    initial: {q: [-5.753, -10.000, 1.5789]}
    controller: {<<: *law, goal: {s: [-5.753, 10.000]}}
  - name: r055
    model: *ddr
    initial: {q: [-4.987, -10.000, 1.5393]}
    controller: {<<: *law, goal: {s: [-4.987, 10.000]}}
  - name: r056
    model: *ddr
    initial: {q: [-4.220, -10.000, 1.5918]}
    controller: {<<: *law, goal: {s: [-4.220, 10.000]}}
  - name: r057
    model: *ddr
    initial: {q: [-3.453, -10.000, 1.5278]}
    controller: {<<: *law, goal: {s: [-3.453, 10.000]}}
  - name: r058
    model: *ddr
    initial: {q: [-2.687, -10.000, 1.5533]}
    controller: {<<: *law, goal: {s: [-2.687, 10.000]}}
  - name: r059
    model: *ddr
    initial: {q: [-1.920, -10.000, 1.5315]}
    controller: {<<: *law, goal: {s: [-1.920, 10.000]}}
  - name: r060
    model: *ddr
    initial: {q: [-1.153, -10.000, 1.5956]}
    controller: {<<: *law, goal: {s: [-1.153, 10.000]}}
  - name: r061
    model: *ddr
    initial: {q: [-0.387, -10.000, 1.5710]}
    controller: {<<: *law, goal: {s: [-0.387, 10.000]}}
  - name: r062
    model: *ddr
    initial: {q: [0.380, -10.000, 1.5674]}
    controller: {<<: *law, goal: {s: [0.380, 10.000]}}
  - name: r063
    model: *ddr
    initial: {q: [1.147, -10.000, 1.5282]}
    controller: {<<: *law, goal: {s: [1.147, 10.000]}}
  - name: r064
    model: *ddr
    initial: {q: [1.913, -10.000, 1.5650]}
    controller: {<<: *law, goal: {s: [1.913, 10.000]}}
  - name: r065
    model: *ddr
    initial: {q: [2.680, -10.000, 1.5431]}
    controller: {<<: *law, goal: {s: [2.680, 10.000]}}
  - name: r066
    model: *ddr
    initial: {q: [3.447, -10.000, 1.5511]}
    controller: {<<: *law, goal: {s: [3.447, 10.000]}}
  - name: r067
    model: *ddr
    initial: {q: [4.213, -10.000, 1.5602]}
    controller: {<<: *law, goal: {s: [4.213, 10.000]}}
  - name: r068
    model: *ddr
    initial: {q: [4.980, -10.000, 1.5915]}
    controller: {<<: *law, goal: {s: [4.980, 10.000]}}
  - name: r069
    model: *ddr
    initial: {q: [5.747, -10.000, 1.5994]}
    controller: {<<: *law, goal: {s: [5.747, 10.000]}}
  - name: r070
    model: *ddr
    initial: {q: [6.513, -10.000, 1.5565]}
    controller: {<<: *law, goal: {s: [6.513, 10.000]}}
  - name: r071
    model: *ddr
    initial: {q: [7.280, -10.000, 1.5878]}
    controller: {<<: *law, goal: {s: [7.280, 10.000]}}
  - name: r072
    model: *ddr
    initial: {q: [8.047, -10.000, 1.5718]}
    controller: {<<: *law, goal: {s: [8.047, 10.000]}}
  - name: r073
    model: *ddr
    initial: {q: [8.813, -10.000, 1.5879]}
    controller: {<<: *law, goal: {s: [8.813, 10.000]}}
  - name: r074
    model: *ddr
    initial: {q: [9.580, -10.000, 1.5538]}
    controller: {<<: *law, goal: {s: [9.580, 10.000]}}
  - name: r075
    model: *ddr
    initial: {q: [8.820, 10.000, -1.5310]}
    controller: {<<: *law, goal: {s: [8.820, -10.000]}}
  - name: r076
    model: *ddr
    initial: {q: [8.053, 10.000, -1.5545]}
    controller: {<<: *law, goal: {s: [8.053, -10.000]}}
  - name: r077
    model: *ddr
    initial: {q: [7.287, 10.000, -1.6016]}
    controller: {<<: *law, goal: {s: [7.287, -10.000]}}
  - name: r078
    model: *ddr
    initial: {q: [6.520, 10.000, -1.5633]}
    controller: {<<: *law, goal: {s: [6.520, -10.000]}}
  - name: r079
    model: *ddr
    initial: {q: [5.753, 10.000, -1.5459]}
    controller: {<<: *law, goal: {s: [5.753, -10.000]}}
  - name: r080
    model: *ddr
    initial: {q: [4.987, 10.000, -1.5428]}
    controller: {<<: *law, goal: {s: [4.987, -10.000]}}
  - name: r081
    model: *ddr
    initial: {q: [4.220, 10.000, -1.5770]}
    controller: {<<: *law, goal: {s: [4.220, -10.000]}}
  - name: r082
    model: *ddr
    initial: {q: [3.453, 10.000, -1.5930]}
    controller: {<<: *law, goal: {s: [3.453, -10.000]}}
  - name: r083
    model: *ddr
    initial: {q: [2.687, 10.000, -1.5592]}
    controller: {<<: *law, goal: {s: [2.687, -10.000]}}
  - name: r084
    model: *ddr
    initial: {q: [1.920, 10.000, -1.5478]}
    controller: {<<: *law, goal: {s: [1.920, -10.000]}}
  - name: r085
    model: *ddr
    initial: {q: [1.153, 10.000, -1.5701]}
    controller: {<<: *law, goal: {s: [1.153, -10.000]}}
  - name: r086
    model: *ddr
    initial: {q: [0.387, 10.000, -1.6023]}
    controller: {<<: *law, goal: {s: [0.387, -10.000]}}
  - name: r087
    model: *ddr
    initial: {q: [-0.380, 10.000, -1.5594]}
    controller: {<<: *law, goal: {s: [-0.380, -10.000]}}
  - name: r088
    model: *ddr
    initial: {q: [-1.147, 10.000, -1.5448]}
    controller: {<<: *law, goal: {s: [-1.147, -10.000]}}
  - name: r089
    model: *ddr
    initial: {q: [-1.913, 10.000, -1.5293]}
    controller: {<<: *law, goal: {s: [-1.913, -10.000]}}
  - name: r090
    model: *ddr
    initial: {q: [-2.680, 10.000, -1.5214]}
    controller: {<<: *law, goal: {s: [-2.680, -10.000]}}
  - name: r091
    model: *ddr
    initial: {q: [-3.447, 10.000, -1.5840]}
    controller: {<<: *law, goal: {s: [-3.447, -10.000]}}
  - name: r092
    model: *ddr
    initial: {q: [-4.213, 10.000, -1.5402]}
    controller: {<<: *law, goal: {s: [-4.213, -10.000]}}
  - name: r093
    model: *ddr
    initial: {q: [-4.980, 10.000, -1.5518]}
    controller: {<<: *law, goal: {s: [-4.980, -10.000]}}
  - name: r094
    model: *ddr
    initial: {q: [-5.747, 10.000, -1.5235]}
    controller: {<<: *law, goal: {s: [-5.747, -10.000]}}
  - name: r095
    model: *ddr
    initial: {q: [-6.513, 10.000, -1.5699]}
    controller: {<<: *law, goal: {s: [-6.513, -10.000]}}
  - name: r096
    model: *ddr
    initial: {q: [-7.280, 10.000, -1.5347]}
    controller: {<<: *law, goal: {s: [-7.280, -10.000]}}
  - name: r097
    model: *ddr
    initial: {q: [-8.047, 10.000, -1.5704]}
    controller: {<<: *law, goal: {s: [-8.047, -10.000]}}
  - name: r098
    model: *ddr
    initial: {q: [-8.813, 10.000, -1.5920]}
    controller: {<<: *law, goal: {s: [-8.813, -10.000]}}
  - name: r099
    model: *ddr
    initial: {q: [-9.580, 10.000, -1.5248]}
    controller: {<<: *law, goal: {s: [-9.580, -10.000]}}
