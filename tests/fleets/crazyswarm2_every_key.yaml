# A lab's Crazyswarm2 crazyflies.yaml, in the shape Crazyswarm2 ships (crazyflie/config/crazyflies.yaml),
# carrying every key Crazyswarm2 defines, with its comments' meaning. Four robots renamed to the gate
# scenario's ids and put on its start slots; the tests point their URIs at fake Crazyflies.
# (No fileversion: older copies of the file have none; the tests also add fileversion: 3.)

# named list of all robots
robots:
  cf1:
    enabled: true
    uri: radio://0/80/2M/E7E7E7E701
    initial_position: [-3.6, 1.5, 0.0]   # [m, world]
    type: C10X # see robot_types
    role: None                            # an application's own label (Crazyswarm2 passes it through)
  cf2:
    enabled: true
    uri: radio://0/80/2M/E7E7E7E702
    initial_position: [-3.0, 2.1, 0.0]
    type: C10X # see robot_types
    role: evader
    firmware_params:                      # this robot only: wins over its type and over all
      stabilizer:
        controller: 3
      kalman:
        pNAcc_xy: 0.8 # default 0.5
    firmware_logging:
      enabled: true
      custom_topics:
        topic_name3:
          frequency: 1
          vars: ["acc.x", "acc.y"]
    reference_frame: world
  cf3:
    enabled: true
    uri: radio://0/80/2M/E7E7E7E703
    initial_position: [-2.4, 1.5, 0.0]
    type: C10X # see robot_types
  cf4:
    enabled: true
    uri: radio://0/80/2M/E7E7E7E704
    initial_position: [-3.0, 0.9, 0.0]
    type: c10x_mocap_deck
  C05:                                    # a robot of the lab's the scenario does not fly
    enabled: false
    uri: radio://0/80/1M/E7E7E7E705
    initial_position: [0.0, 0.0, 0.0]
    type: C10X # see robot_types

# Definition of the various robot types
robot_types:
  C10X:
    connection: crazyflie                 # a real Crazyflie (Crazyswarm2's default; "none": a tracked object)
    motion_capture:
      enabled: true
      tracking: "librigidbodytracker" # one of "vendor", "librigidbodytracker"
      # only if enabled; see motion_capture.yaml
      marker: C10X
      dynamics: default
    big_quad: false
    battery:
      voltage_warning: 3.8  # V
      voltage_critical: 3.7 # V
    firmware_params:                      # every robot of this type: wins over all
      kalman:
        pNAcc_xy: 1.0 # default 0.5
      stabilizer:
        controller: 2 # 1: PID, 2: mellinger
    firmware_logging:
      enabled: true
      default_topics:
        pose:
          frequency: 1 # Hz
      custom_topics:
        topic_name3:
          frequency: 1
          vars: ["acc.x", "acc.y", "acc.z"]
    reference_frame: world

  c10x_mocap_deck:
    motion_capture:
      enabled: true
      # only if enabled; see motion_capture.yaml
      marker: mocap_deck
      dynamics: default
    big_quad: false
    battery:
      voltage_warning: 3.6  # V
      voltage_critical: 3.4 # V
    firmware_params:
      ring:
        effect: 7 # 6: double spinner, 7: solid color, 16: packetRate

# global settings for all robots
all:
  # firmware logging for all drones (use robot_types/type_name to set per type, or
  # robots/drone_name to set per drone)
  firmware_logging:
    enabled: true
    default_topics:
     # remove to disable default topic
      pose:
        frequency: 10 # Hz
      status:
        frequency: 1 # Hz
      odom:
        frequency: 10
      scan:
        frequency: 10
    custom_topics:
      topic_name1:
        frequency: 10 # Hz
        vars: ["stateEstimateZ.x", "stateEstimateZ.y", "stateEstimateZ.z", "pm.vbat"]
  # firmware parameters for all drones (use robot_types/type_name to set per type, or
  # robots/drone_name to set per drone)
  firmware_params:
    commander:
      enHighLevel: 1
    stabilizer:
      estimator: 2 # 1: complementary, 2: kalman
      controller: 1 # 1: PID, 2: mellinger
    ring:
      effect: 16 # 6: double spinner, 7: solid color, 16: packetRate
    locSrv:
      extPosStdDev: 1e-3      # YAML reads this as a string: a number all the same
      extQuatStdDev: 0.5e-1
  broadcasts:
    num_repeats: 15 # number of times broadcast commands are repeated
    delay_between_repeats_ms: 1 # delay in milliseconds between individual repeats
  reference_frame: world
relative: false
