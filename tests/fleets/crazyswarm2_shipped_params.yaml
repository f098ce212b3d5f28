# The gate's four drones with the firmware parameters Crazyswarm2's shipped crazyflies.yaml sets for all
# robots (crazyflie/config/crazyflies.yaml, `all.firmware_params`: 15 parameters in five groups), as a lab
# copies them. The tests point the URIs at fake Crazyflies and misspell one parameter.
fileversion: 3
robots:
  cf1: {enabled: true, uri: radio://0/80/2M/E7E7E7E701, initial_position: [-3.6, 1.5, 0.0], type: cf21}
  cf2: {enabled: true, uri: radio://0/80/2M/E7E7E7E702, initial_position: [-3.0, 2.1, 0.0], type: cf21}
  cf3: {enabled: true, uri: radio://0/80/2M/E7E7E7E703, initial_position: [-2.4, 1.5, 0.0], type: cf21}
  cf4: {enabled: true, uri: radio://0/80/2M/E7E7E7E704, initial_position: [-3.0, 0.9, 0.0], type: cf21}
robot_types:
  cf21:
    motion_capture: {enabled: true, marker: default_single_marker, dynamics: default}
    battery: {voltage_warning: 3.8, voltage_critical: 3.7}
all:
  firmware_params:
    commander:
      enHighLevel: 1
    stabilizer:
      estimator: 2 # 1: complementary, 2: kalman
      controller: 1 # 1: PID, 2: mellinger
    pid_attitude:
      pitch_kd: 0.0
      pitch_ki: 3.0
      pitch_kp: 6.0
      roll_kd: 0.0
      roll_ki: 3.0
      roll_kp: 6.0
      yaw_kd: 0.35
      yaw_ki: 1.0
      yaw_kp: 6.0
    locSrv:
      extPosStdDev: 1e-3
      extQuatStdDev: 0.5e-1
    kalman:
      resetEstimation: 1
