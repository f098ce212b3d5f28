# The fleet for scenarios/gate.yaml, in Crazyswarm2's crazyflies.yaml shape (fileversion 3).
# One Crazyradio (dongle 0) on channel 80 at 2 Mbit/s; each Crazyflie's address is its own.
# initial_position: where each drone stands before take-off [m, world]: its formation slot at the start.
fileversion: 3
robots:
  cf1: {enabled: true, uri: radio://0/80/2M/E7E7E7E701, initial_position: [-3.6, 1.5, 0.0], type: cf21}
  cf2: {enabled: true, uri: radio://0/80/2M/E7E7E7E702, initial_position: [-3.0, 2.1, 0.0], type: cf21}
  cf3: {enabled: true, uri: radio://0/80/2M/E7E7E7E703, initial_position: [-2.4, 1.5, 0.0], type: cf21}
  cf4: {enabled: true, uri: radio://0/80/2M/E7E7E7E704, initial_position: [-3.0, 0.9, 0.0], type: cf21}
robot_types:
  cf21:
    motion_capture: {marker: default_single_marker, dynamics: default}
    battery: {voltage_warning: 3.8, voltage_critical: 3.7}
all:
  firmware_params:
    stabilizer: {estimator: 2}          # Kalman
    commander: {enHighLevel: 1}
    locSrv: {extPosStdDev: 0.001, extQuatStdDev: 0.05}
