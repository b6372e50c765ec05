# A full custom scenario (no base): 4 point masses in the plane, mixed convex sets,
# a ring graph and control1. X_0 = [0, 1] x [0, 1].
name: custom-pointmass
description: four point masses, a ball and three boxes, ring graph, control1
dynamics:
  type: point_mass
  dim: 2
  mass: [1.0, 2.0, 1.0, 0.5]
sets:
  - {type: ball, center: [0.5, 0.5], radius: 2.0}
  - {type: box, lo: [0.0, -1.0], hi: [3.0, 1.0]}
  - {type: box, lo: [-2.0, 0.0], hi: [1.0, 2.0]}
  - {type: box, lo: [-1.0, -1.0], hi: [1.0, 1.0]}
graph:
  type: ring
  n: 4
q0: [[-5.0, 4.0], [6.0, 3.0], [5.0, -6.0], [-4.0, -5.0]]
qd0: [[0.5, 0.0], [0.0, -0.5], [0.0, 0.0], [1.0, 1.0]]
law: {type: control1, k: 1.5}
t_final: 60.0
dt: 0.02
