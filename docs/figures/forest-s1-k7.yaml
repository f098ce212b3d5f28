# random forest, seed 1, 7 poles (swarmpath forest)
name: forest-s1-k7
description: random forest, seed 1, 7 poles (swarmpath forest)
drones: 4
altitude: 1.0
start: [-3.5, 0.0]
goal: [3.5, 0.0]
formation: {radius: 0.6, rotation_deg: 0}
obstacles:
- name: pole1
  center: [0.054, 1.441]
  radius: 0.05
  r_apf: 0.45
  r_imp: 0.28
- name: pole2
  center: [-1.637, 1.436]
  radius: 0.05
  r_apf: 0.45
  r_imp: 0.28
- name: pole3
  center: [-0.866, -0.245]
  radius: 0.05
  r_apf: 0.45
  r_imp: 0.28
- name: pole4
  center: [1.507, -0.291]
  radius: 0.05
  r_apf: 0.45
  r_imp: 0.28
- name: pole5
  center: [0.228, -1.512]
  radius: 0.05
  r_apf: 0.45
  r_imp: 0.28
- name: pole6
  center: [2.124, 0.719]
  radius: 0.05
  r_apf: 0.45
  r_imp: 0.28
- name: pole7
  center: [-2.118, 0.091]
  radius: 0.05
  r_apf: 0.45
  r_imp: 0.28
arena:
  min: [-5.0, -3.0, 0.0]
  max: [5.0, 3.0, 2.0]
