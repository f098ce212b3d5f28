# One drone along a straight line, no obstacle: the shortest flight against the real firmware (swarmpath sitl).
name: line
drones: 1
altitude: 0.5
start: [-1.0, 0.0]
goal: [1.0, 0.0]
formation: {radius: 0.3, rotation_deg: 180}   # its slot 0.3 m ahead of the leader
arena: {min: [-2.5, -1.5, 0.0], max: [2.5, 1.5, 1.5]}
