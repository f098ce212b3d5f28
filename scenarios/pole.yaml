# Two drones past one pole: the smallest swarm that breaks a leader link and reconnects (swarmpath sitl).
name: pole
drones: 2
altitude: 0.8
start: [-2.0, 0.0]
goal: [2.0, 0.0]
formation: {radius: 0.4, rotation_deg: 90}
obstacles:
  - {name: pole, center: [0.0, 0.15], radius: 0.05, r_apf: 0.32, r_imp: 0.26}
arena: {min: [-3.0, -2.0, 0.0], max: [3.0, 2.0, 1.8]}
